//! `wheelrail modes`

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use std::f64::consts::PI;
use std::path::PathBuf;
use wheelrail::config::Config;
use wheelrail::plot::{write_figure, Panel, Series, Style};
use wheelrail::wheelset::{fe, Wheelset};

#[derive(Args, Default)]
pub struct ModesArgs {
    /// Print JSON (SI units) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Draw the wheel and axle-box receptances to FILE (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Highest frequency [Hz]; default: the config's wheelset.mode_band.
    #[arg(long, value_name = "HZ")]
    pub band: Option<f64>,
}

#[derive(Serialize)]
struct ModeRow {
    frequency_hz: f64,
    modal_mass_kg: f64,
    axle_box_ratio: f64,
    /// The same mode from the independent FE model.
    fe_frequency_hz: Option<f64>,
}

#[derive(Serialize)]
struct ModesJson {
    half_mass_kg: f64,
    modal_damping: f64,
    method: &'static str,
    modes: Vec<ModeRow>,
}

pub fn run(config: &Config, args: &ModesArgs) -> Result<()> {
    let band = args.band.unwrap_or(config.wheelset.mode_band);
    anyhow::ensure!(
        band.is_finite() && band > 0.0 && band <= 1e5,
        "--band = {band} Hz is out of range: allowed (0, 100000]"
    );
    let ws = Wheelset::from_config(&config.wheelset);
    let modal = ws.modal(config.wheelset.modal_damping, band);
    let fe_modes = fe::symmetric_modes(&ws, 0.01, band * 1.01)?;
    let rows: Vec<ModeRow> = modal
        .modes
        .iter()
        .map(|m| ModeRow {
            frequency_hz: m.frequency_hz,
            modal_mass_kg: m.modal_mass,
            axle_box_ratio: m.axle_box_ratio,
            fe_frequency_hz: fe_modes.iter().map(|f| f.frequency_hz).min_by(|a, b| {
                (a - m.frequency_hz)
                    .abs()
                    .total_cmp(&(b - m.frequency_hz).abs())
            }),
        })
        .collect();
    if args.json {
        super::print_json(&ModesJson {
            half_mass_kg: modal.half_mass,
            modal_damping: modal.damping,
            method: "exact transfer matrix of the Timoshenko axle (FE check in fe_frequency_hz)",
            modes: rows,
        })?;
    } else {
        println!("Wheelset: symmetric bending modes (equal forces on both wheels, eq 18)");
        println!(
            "half mass M = {:.1} kg, modal damping zeta = {}",
            modal.half_mass, modal.damping
        );
        println!(
            "{:>4} {:>14} {:>14} {:>16} {:>14}",
            "mode", "f [Hz]", "f FE [Hz]", "M_i at wheel [kg]", "axle box/wheel"
        );
        for (i, r) in rows.iter().enumerate() {
            println!(
                "{:>4} {:>14.3} {:>14.3} {:>16.1} {:>14.4}",
                i + 1,
                r.frequency_hz,
                r.fe_frequency_hz.unwrap_or(f64::NAN),
                r.modal_mass_kg,
                r.axle_box_ratio
            );
        }
    }
    if let Some(path) = &args.plot {
        let freqs = log_space(5.0, band, 600);
        let curve = |f: &dyn Fn(f64) -> f64| freqs.iter().map(|&x| (x, f(x))).collect();
        write_figure(
            path,
            &[Panel {
                title: "Wheelset receptance (unit force on each wheel)",
                x_label: "frequency [Hz]",
                y_label: "|receptance| [m/N]",
                log_x: true,
                log_y: true,
                series: vec![
                    Series {
                        name: "wheel",
                        points: curve(&|f| modal.wheel_receptance(2.0 * PI * f).norm()),
                        style: Style::Line,
                    },
                    Series {
                        name: "axle box",
                        points: curve(&|f| modal.axle_box_receptance(2.0 * PI * f).norm()),
                        style: Style::Line,
                    },
                ],
                markers: modal
                    .modes
                    .iter()
                    .map(|m| (m.frequency_hz, format!("{:.0} Hz", m.frequency_hz)))
                    .collect(),
            }],
        )?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// `n` points logarithmically spaced from `a` to `b`.
pub fn log_space(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| a * (b / a).powf(i as f64 / (n - 1).max(1) as f64))
        .collect()
}
