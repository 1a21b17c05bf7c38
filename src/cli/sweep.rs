//! `wheelrail sweep speed A:B:STEP` and `wheelrail sweep amplitude A:B:STEP`

use super::simulate::{case_json, run_case, CaseArgs, CaseJson, Keep};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use wheelrail::config::Config;
use wheelrail::engine::SolverKind;
use wheelrail::plot::{write_figure, Panel, Series, Style};
use wheelrail::track::RailGreenGrid;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Parameter {
    /// Speed [m/s].
    Speed,
    /// Amplitude of the (first) polygon harmonic [m].
    Amplitude,
}

#[derive(Args)]
pub struct SweepArgs {
    /// What to sweep.
    #[arg(value_enum)]
    pub parameter: Parameter,
    /// start:stop:step, inclusive (e.g. 20:100:1 for speed, 0:400e-6:10e-6 for amplitude).
    pub range: String,
    #[command(flatten)]
    pub case: CaseArgs,
    /// Print JSON (one `simulate --json` object per point).
    #[arg(long)]
    pub json: bool,
    /// Write one CSV row per point to FILE.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Draw the sweep to FILE (.png or .svg): effective force vs speed (Fig. 5) or extreme
    /// forces vs amplitude (Fig. 7).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the sweep's points in parallel; the Green's function grid is built once and shared.
pub fn sweep(
    config: &Config,
    parameter: Parameter,
    values: &[f64],
    case: &CaseArgs,
    progress: bool,
) -> Result<Vec<CaseJson>> {
    let base = case.resolve(config)?;
    let grid = match base.solver {
        SolverKind::GreensMatrix => Some(Arc::new(RailGreenGrid::build(
            &base.model.track,
            base.model.numerics,
        )?)),
        SolverKind::FiniteElement(_) => None,
    };
    let bar = if progress {
        let b = ProgressBar::new(values.len() as u64);
        b.set_style(
            ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} points, {elapsed} elapsed, ETA {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_message(format!("sweep {parameter:?}"));
        b
    } else {
        ProgressBar::hidden()
    };
    let results: Vec<CaseJson> = values
        .par_iter()
        .map(|&v| -> Result<CaseJson> {
            let mut args = case.clone();
            match parameter {
                Parameter::Speed => args.speed = Some(v),
                Parameter::Amplitude => args.amplitude = Some(v),
            }
            let point = args
                .resolve(config)
                .with_context(|| format!("sweep point {v}"))?;
            let run = run_case(&point, grid.clone(), Keep::Figures)?;
            bar.inc(1);
            Ok(case_json(&point, &run, false))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    Ok(results)
}

pub fn run(config: &Config, args: &SweepArgs) -> Result<()> {
    let values = super::parse_range("range", &args.range)?;
    let results = sweep(
        config,
        args.parameter,
        &values,
        &args.case,
        !args.quiet && !args.json,
    )?;
    if args.json {
        super::print_json(&results)?;
    } else {
        println!(
            "{:>12} {:>12} {:>12} {:>12} {:>12} {:>10} {:>14}",
            "speed [m/s]",
            "amp [um]",
            "max [kN]",
            "min [kN]",
            "eff [kN]",
            "loss [%]",
            "axle box rms"
        );
        for (v, r) in values.iter().zip(&results) {
            let amp = if args.parameter == Parameter::Amplitude {
                *v
            } else {
                r.harmonics.first().map_or(0.0, |h| h.amplitude_m)
            };
            println!(
                "{:>12.2} {:>12.1} {:>12.2} {:>12.2} {:>12.3} {:>10.2} {:>14.2}",
                r.summary.speed_m_per_s,
                amp * 1e6,
                r.summary.max_force_n / 1e3,
                r.summary.min_force_n / 1e3,
                r.summary.effective_force_n / 1e3,
                100.0 * r.summary.contact_loss_fraction,
                r.summary.axle_box.rms_m_per_s2
            );
        }
    }
    if let Some(path) = &args.csv {
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        );
        writeln!(w, "parameter_value,speed_m_per_s,max_force_n,min_force_n,mean_force_n,effective_force_n,contact_loss_fraction,axle_box_rms_m_per_s2")?;
        for (v, r) in values.iter().zip(&results) {
            let s = &r.summary;
            writeln!(
                w,
                "{v},{},{},{},{},{},{},{}",
                s.speed_m_per_s,
                s.max_force_n,
                s.min_force_n,
                s.mean_force_n,
                s.effective_force_n,
                s.contact_loss_fraction,
                s.axle_box.rms_m_per_s2
            )?;
        }
        w.flush()?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        plot_sweep(path, args.parameter, &values, &results)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

pub fn plot_sweep(
    path: &std::path::Path,
    parameter: Parameter,
    values: &[f64],
    results: &[CaseJson],
) -> Result<()> {
    let pts = |f: &dyn Fn(&CaseJson) -> f64, scale: f64| -> Vec<(f64, f64)> {
        values
            .iter()
            .zip(results)
            .map(|(v, r)| (v * scale, f(r) / 1e3))
            .collect()
    };
    let panel = match parameter {
        Parameter::Speed => Panel {
            title: "Effective contact force vs speed (Fig. 5)",
            x_label: "speed [m/s]",
            y_label: "effective force [kN]",
            log_x: false,
            log_y: false,
            series: vec![Series {
                name: "effective force",
                points: pts(&|r| r.summary.effective_force_n, 1.0),
                style: Style::Line,
            }],
            markers: vec![],
        },
        Parameter::Amplitude => Panel {
            title: "Extreme contact forces vs defect amplitude (Fig. 7)",
            x_label: "amplitude [um]",
            y_label: "force [kN]",
            log_x: false,
            log_y: false,
            series: vec![
                Series {
                    name: "maximum",
                    points: pts(&|r| r.summary.max_force_n, 1e6),
                    style: Style::Line,
                },
                Series {
                    name: "minimum",
                    points: pts(&|r| r.summary.min_force_n, 1e6),
                    style: Style::Line,
                },
            ],
            markers: vec![],
        },
    };
    write_figure(path, &[panel])?;
    Ok(())
}
