//! `wheelrail paper`: the section-4 cases of the paper, our figures beside the paper's, the
//! sensitivity of the 62 m/s case to the wheelset model, and the paper's five figures.

use super::simulate::{plot_case, run_case, CaseArgs, Keep};
use super::sweep::{plot_sweep, sweep, Parameter};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use wheelrail::config::Config;
use wheelrail::track::RailGreenGrid;

#[derive(Args)]
pub struct PaperArgs {
    /// Directory for the figures.
    #[arg(long, default_value = "out/paper")]
    pub out: PathBuf,
    /// Skip the two sweeps (Figs 5 and 7).
    #[arg(long)]
    pub no_sweeps: bool,
    /// Run every case with this many wheelsets (the figures are the leading one's).
    #[arg(long, value_name = "N")]
    pub wheelsets: Option<usize>,
    /// Distance between successive wheelsets [m].
    #[arg(long, value_name = "M")]
    pub spacing: Option<f64>,
}

/// One compared quantity.
struct Row {
    what: &'static str,
    paper: f64,
    ours: f64,
    rigid: f64,
    unit: &'static str,
}

pub fn run(config: &Config, args: &PaperArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let fig = |name: &str| args.out.join(name);
    let base = CaseArgs {
        speed: Some(62.0),
        order: Some(3),
        amplitude: Some(100e-6),
        wheelsets: args.wheelsets,
        spacing: args.spacing,
        ..CaseArgs::default()
    };
    let elastic = base.resolve(config)?;
    let rigid = CaseArgs {
        rigid_wheelset: true,
        ..base.clone()
    }
    .resolve(config)?;
    eprintln!("62 m/s, 3rd-order polygon, 100 um: elastic and rigid wheelset...");
    let grid = Some(std::sync::Arc::new(RailGreenGrid::build(
        &elastic.model.track,
        elastic.model.numerics,
    )?));
    let (chunk, s, _) = run_case(&elastic, grid.clone(), Keep::Signals)?.leading();
    let (_, r, _) = run_case(&rigid, grid.clone(), Keep::Signals)?.leading();
    plot_case(&fig("fig3_fig4_62ms_100um.png"), &chunk, &s)?;
    let line = |x: &wheelrail::analysis::Summary, f: f64| {
        x.line_near(f).map_or(f64::NAN, |l| l.amplitude_n / 1e3)
    };
    let rows = [
        Row {
            what: "maximum contact force",
            paper: 102.0,
            ours: s.max_force_n / 1e3,
            rigid: r.max_force_n / 1e3,
            unit: "kN",
        },
        Row {
            what: "minimum contact force",
            paper: 39.7,
            ours: s.min_force_n / 1e3,
            rigid: r.min_force_n / 1e3,
            unit: "kN",
        },
        Row {
            what: "effective contact force",
            paper: 20.16,
            ours: s.effective_force_n / 1e3,
            rigid: r.effective_force_n / 1e3,
            unit: "kN",
        },
        Row {
            what: "line at 64.58 Hz (polygon, 3V/(2 pi R0))",
            paper: 28.4,
            ours: line(&s, 64.58),
            rigid: line(&r, 64.58),
            unit: "kN",
        },
        Row {
            what: "line at 103.33 Hz (sleepers, V/d)",
            paper: 2.53,
            ours: line(&s, 103.33),
            rigid: line(&r, 103.33),
            unit: "kN",
        },
        Row {
            what: "line at 206.7 Hz (sleepers, 2V/d)",
            paper: 0.96,
            ours: line(&s, 206.67),
            rigid: line(&r, 206.67),
            unit: "kN",
        },
        Row {
            what: "modulation frequency V/4.8 m",
            paper: 12.92,
            ours: s.modulation_frequency_hz,
            rigid: r.modulation_frequency_hz,
            unit: "Hz",
        },
    ];
    println!("The paper's case (section 4): 62 m/s, 3rd-order polygon, 100 um");
    println!(
        "{:<44} {:>10} {:>12} {:>12} {:>6}",
        "quantity", "paper", "ours", "ours rigid", ""
    );
    for row in &rows {
        println!(
            "{:<44} {:>10.2} {:>12.2} {:>12.2} {:>6}",
            row.what, row.paper, row.ours, row.rigid, row.unit
        );
    }

    // Sensitivity of the 62 m/s case to the wheelset's first bending mode.
    println!("\nSensitivity at 62 m/s, 100 um (the first symmetric bending mode sits near the 64.58 Hz excitation):");
    println!(
        "{:<34} {:>10} {:>10} {:>10} {:>12}",
        "wheelset", "max [kN]", "min [kN]", "eff [kN]", "64.58 Hz [kN]"
    );
    for zeta in [0.005, 0.01, 0.02, 0.05, 0.1] {
        let case = CaseArgs {
            zeta: Some(zeta),
            ..base.clone()
        }
        .resolve(config)?;
        let (_, x, _) = run_case(&case, grid.clone(), Keep::Signals)?.leading();
        println!(
            "{:<34} {:>10.2} {:>10.2} {:>10.3} {:>12.2}",
            format!("elastic, zeta = {zeta}"),
            x.max_force_n / 1e3,
            x.min_force_n / 1e3,
            x.effective_force_n / 1e3,
            line(&x, 64.58)
        );
    }
    println!(
        "{:<34} {:>10.2} {:>10.2} {:>10.3} {:>12.2}",
        "rigid (half mass only)",
        r.max_force_n / 1e3,
        r.min_force_n / 1e3,
        r.effective_force_n / 1e3,
        line(&r, 64.58)
    );

    // Fig 6: 260 um, contact loss.
    let big = CaseArgs {
        amplitude: Some(260e-6),
        ..base.clone()
    }
    .resolve(config)?;
    let (chunk6, s6, _) = run_case(&big, grid, Keep::Signals)?.leading();
    plot_case(&fig("fig6_62ms_260um.png"), &chunk6, &s6)?;
    println!("\n62 m/s, 260 um (Fig. 6): paper: periodic shocks, maximum about twice the static load (140 kN)");
    println!(
        "  ours: max {:.1} kN ({:.2} x Q0), min {:.1} kN, contact lost {:.1} % of the time",
        s6.max_force_n / 1e3,
        s6.max_force_n / config.wheelset.static_load,
        s6.min_force_n / 1e3,
        100.0 * s6.contact_loss_fraction
    );

    if !args.no_sweeps {
        eprintln!("Fig. 5: speed sweep 20..100 m/s...");
        let speeds: Vec<f64> = (20..=100).map(f64::from).collect();
        let v = sweep(config, Parameter::Speed, &speeds, &base, true)?;
        plot_sweep(
            &fig("fig5_effective_force_vs_speed.png"),
            Parameter::Speed,
            &speeds,
            &v,
        )?;
        let peaks: Vec<String> = (1..v.len() - 1)
            .filter(|&i| {
                let e = |j: usize| v[j].summary.effective_force_n;
                e(i) > e(i - 1) && e(i) > e(i + 1)
            })
            .map(|i| {
                format!(
                    "{} m/s ({:.2} kN)",
                    speeds[i],
                    v[i].summary.effective_force_n / 1e3
                )
            })
            .collect();
        println!("\nFig. 5, effective force vs speed: paper: peaks at 62 and 76 m/s");
        println!("  ours: local maxima at {}", peaks.join(", "));

        eprintln!("Fig. 7: amplitude sweep 0..400 um at 62 m/s...");
        let amps: Vec<f64> = (0..=40).map(|k| k as f64 * 10e-6).collect();
        let a = sweep(config, Parameter::Amplitude, &amps, &base, true)?;
        plot_sweep(
            &fig("fig7_extreme_force_vs_amplitude.png"),
            Parameter::Amplitude,
            &amps,
            &a,
        )?;
        let onset = amps
            .iter()
            .zip(&a)
            .find(|(_, r)| r.summary.contact_loss_fraction > 0.0)
            .map(|(x, _)| format!("{:.0} um", x * 1e6))
            .unwrap_or_else(|| "none up to 400 um".into());
        println!(
            "\nFig. 7, extreme forces vs amplitude at 62 m/s: paper: contact loss above 250 um"
        );
        println!("  ours: contact loss from {onset}");
    }
    println!(
        "\nWhere we differ, and why: see README, section 'Comparison with the paper'. Figures in {}",
        args.out.display()
    );
    Ok(())
}
