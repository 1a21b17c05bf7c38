//! `wheelrail bogie`: what two wheelsets on one rail do to each other. A figure of the force
//! on a round trailing wheel when the leading wheel has a flat (beside a lone round
//! wheelset's), and of the effective force against speed for one wheelset and for a bogie.

use super::simulate::{run_case, CaseArgs, Keep};
use super::sweep::{sweep, Parameter};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use wheelrail::config::Config;
use wheelrail::plot::{write_figure, Panel, Series, Style};

#[derive(Args)]
pub struct BogieArgs {
    /// The figure (.png or .svg).
    #[arg(long, value_name = "FILE", default_value = "docs/bogie.png")]
    pub plot: PathBuf,
    /// Distance between the wheelsets [m].
    #[arg(long, default_value_t = 2.5)]
    pub spacing: f64,
    /// Speed of the flat case [m/s].
    #[arg(long, default_value_t = 20.0)]
    pub speed: f64,
    /// The leading wheel's rounded flat: length, depth, start arc [m].
    #[arg(long, value_name = "L,D,S", default_value = "0.05,0.3e-3,1.0")]
    pub flat: String,
    /// Speeds of the effective-force sweep: start:stop:step [m/s].
    #[arg(long, default_value = "20:100:2")]
    pub speeds: String,
}

pub fn run(config: &Config, args: &BogieArgs) -> Result<()> {
    let flat_case = |wheelsets: usize| CaseArgs {
        speed: Some(args.speed),
        amplitude: Some(0.0),
        flat: vec![args.flat.clone()],
        wheelsets: Some(wheelsets),
        spacing: Some(args.spacing),
        defect_on: Some(1),
        duration: Some(1.0),
        ..CaseArgs::default()
    };
    eprintln!("flat on the leading wheel of a bogie, and a lone round wheelset...");
    let bogie = run_case(&flat_case(2).resolve(config)?, None, Keep::Signals)?;
    let lone = run_case(
        &CaseArgs {
            flat: Vec::new(),
            wheelsets: Some(1),
            defect_on: None,
            ..flat_case(1)
        }
        .resolve(config)?,
        None,
        Keep::Signals,
    )?;
    let trace = |c: &wheelrail::engine::Chunk| -> Vec<(f64, f64)> {
        let from = (0.3 * c.sample_rate) as usize;
        (from..c.len())
            .map(|i| (c.time(i), c.force[i] / 1e3))
            .collect()
    };
    let speeds = super::parse_range("--speeds", &args.speeds)?;
    let polygon = |wheelsets: usize| CaseArgs {
        wheelsets: Some(wheelsets),
        spacing: Some(args.spacing),
        ..CaseArgs::default()
    };
    eprintln!("effective force against speed, one wheelset and a bogie...");
    let one = sweep(config, Parameter::Speed, &speeds, &polygon(1), true)?;
    let two = sweep(config, Parameter::Speed, &speeds, &polygon(2), true)?;
    let curve = |r: &[super::simulate::CaseJson], k: usize| -> Vec<(f64, f64)> {
        speeds
            .iter()
            .zip(r)
            .map(|(v, c)| (*v, c.wheelsets[k].summary.effective_force_n / 1e3))
            .collect()
    };
    let flat_title = format!(
        "Contact force at {} m/s: round trailing wheel {} m behind a flat wheel, and a lone round wheelset",
        args.speed, args.spacing
    );
    let sweep_title = format!(
        "Effective contact force vs speed, 3rd-order polygon of 100 um: one wheelset and a bogie ({} m)",
        args.spacing
    );
    write_figure(
        &args.plot,
        &[
            Panel {
                title: &flat_title,
                x_label: "time [s]",
                y_label: "Q [kN]",
                log_x: false,
                log_y: false,
                series: vec![
                    Series {
                        name: "trailing wheel (round), leading wheel flat",
                        points: trace(&bogie.chunks[1]),
                        style: Style::Line,
                    },
                    Series {
                        name: "lone round wheelset",
                        points: trace(&lone.chunks[0]),
                        style: Style::Line,
                    },
                ],
                markers: vec![],
            },
            Panel {
                title: &sweep_title,
                x_label: "speed [m/s]",
                y_label: "effective force [kN]",
                log_x: false,
                log_y: false,
                series: vec![
                    Series {
                        name: "one wheelset",
                        points: curve(&one, 0),
                        style: Style::Line,
                    },
                    Series {
                        name: "bogie, leading wheelset",
                        points: curve(&two, 0),
                        style: Style::Line,
                    },
                    Series {
                        name: "bogie, trailing wheelset",
                        points: curve(&two, 1),
                        style: Style::Line,
                    },
                ],
                markers: vec![],
            },
        ],
    )?;
    let max = |c: &wheelrail::engine::Chunk| c.force.iter().copied().fold(f64::MIN, f64::max);
    println!(
        "trailing round wheel behind the flat: max {:.1} kN (lone round wheelset {:.1} kN); leading flat wheel max {:.1} kN",
        max(&bogie.chunks[1]) / 1e3,
        max(&lone.chunks[0]) / 1e3,
        max(&bogie.chunks[0]) / 1e3
    );
    let peak = |c: &[(f64, f64)]| {
        c.iter()
            .copied()
            .fold((0.0, 0.0), |b, x| if x.1 > b.1 { x } else { b })
    };
    let (p1, p2a, p2b) = (
        peak(&curve(&one, 0)),
        peak(&curve(&two, 0)),
        peak(&curve(&two, 1)),
    );
    println!(
        "effective force peaks: one wheelset {:.2} kN at {} m/s; bogie leading {:.2} kN at {} m/s, trailing {:.2} kN at {} m/s",
        p1.1, p1.0, p2a.1, p2a.0, p2b.1, p2b.0
    );
    eprintln!("wrote {}", args.plot.display());
    Ok(())
}
