//! `wheelrail receptance`

use super::modes::log_space;
use anyhow::Result;
use clap::Args;
use num_complex::Complex64;
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;
use std::path::PathBuf;
use wheelrail::config::Config;
use wheelrail::track::periodic::FloquetWaves;
use wheelrail::track::{PeriodicTrack, Track};
use wheelrail::wheelset::Wheelset;

#[derive(Args, Default)]
pub struct ReceptanceArgs {
    /// Frequencies [Hz], comma separated (default: 200 points log-spaced over --fmin..--fmax).
    #[arg(long, value_name = "LIST")]
    pub freqs: Option<String>,
    /// Lowest frequency of the default grid [Hz].
    #[arg(long, default_value_t = 10.0)]
    pub fmin: f64,
    /// Highest frequency of the default grid [Hz].
    #[arg(long, default_value_t = 5000.0)]
    pub fmax: f64,
    /// Points of the default grid.
    #[arg(long, default_value_t = 200)]
    pub points: usize,
    /// Print JSON (SI units) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Draw magnitude and phase to FILE (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

#[derive(Serialize)]
struct Curve {
    magnitude_m_per_n: Vec<f64>,
    phase_deg: Vec<f64>,
}

impl Curve {
    fn from(values: &[Complex64]) -> Self {
        Self {
            magnitude_m_per_n: values.iter().map(|v| v.norm()).collect(),
            phase_deg: values.iter().map(|v| v.arg().to_degrees()).collect(),
        }
    }
}

#[derive(Serialize)]
struct StaticDeflection {
    mid_span: f64,
    above_support: f64,
}

#[derive(Serialize)]
struct ReceptanceJson {
    frequency_hz: Vec<f64>,
    mid_span: Curve,
    above_support: Curve,
    wheel: Curve,
    static_deflection_m: StaticDeflection,
    load_n: f64,
    pinned_pinned_hz: f64,
    sleeper_spacing_m: f64,
}

pub fn run(config: &Config, args: &ReceptanceArgs) -> Result<()> {
    let freqs = match &args.freqs {
        Some(list) => super::parse_list("--freqs", list)?,
        None => {
            anyhow::ensure!(
                args.fmin > 0.0 && args.fmax > args.fmin && args.fmax <= 1e5,
                "--fmin {} / --fmax {} Hz: need 0 < fmin < fmax <= 100000",
                args.fmin,
                args.fmax
            );
            anyhow::ensure!(
                (2..=100_000).contains(&args.points),
                "--points = {}: allowed [2, 100000]",
                args.points
            );
            log_space(args.fmin, args.fmax, args.points)
        }
    };
    for &f in &freqs {
        anyhow::ensure!(
            (0.0..=1e5).contains(&f),
            "--freqs: {f} Hz is out of range: allowed [0, 100000]"
        );
    }
    let track = Track::from_config(&config.track);
    let periodic = PeriodicTrack::new(track);
    let d = track.spacing;
    let wheelset = Wheelset::from_config(&config.wheelset)
        .modal(config.wheelset.modal_damping, config.wheelset.mode_band);
    let rows: Vec<(Complex64, Complex64, Complex64)> = freqs
        .par_iter()
        .map(|&f| -> Result<_> {
            let omega = 2.0 * PI * f;
            let waves = FloquetWaves::new(&track, omega)?;
            let mid = periodic.receptance_with(&waves, 0.5 * d, 0.5 * d)?;
            let sup = periodic.receptance_with(&waves, 0.0, 0.0)?;
            let wheel = if f > 0.0 {
                wheelset.wheel_receptance(omega)
            } else {
                Complex64::new(f64::INFINITY, 0.0)
            };
            Ok((mid, sup, wheel))
        })
        .collect::<Result<_>>()?;
    let q0 = config.wheelset.static_load;
    let static_mid = periodic.receptance(0.5 * d, 0.5 * d, 0.0)?.re * q0;
    let static_sup = periodic.receptance(0.0, 0.0, 0.0)?.re * q0;
    let f_pp = track.pinned_pinned_frequency();
    let mids: Vec<Complex64> = rows.iter().map(|r| r.0).collect();
    let sups: Vec<Complex64> = rows.iter().map(|r| r.1).collect();
    let wheels: Vec<Complex64> = rows.iter().map(|r| r.2).collect();
    if args.json {
        super::print_json(&ReceptanceJson {
            frequency_hz: freqs.clone(),
            mid_span: Curve::from(&mids),
            above_support: Curve::from(&sups),
            wheel: Curve::from(&wheels),
            static_deflection_m: StaticDeflection {
                mid_span: static_mid,
                above_support: static_sup,
            },
            load_n: q0,
            pinned_pinned_hz: f_pp,
            sleeper_spacing_m: d,
        })?;
    } else {
        println!(
            "Rail receptance of the infinite periodic track (Floquet), vertical force on the rail"
        );
        println!(
            "static deflection under Q0 = {:.0} N: mid-span {:.4} mm, above a support {:.4} mm; \
             pinned-pinned frequency {:.1} Hz",
            q0,
            static_mid * 1e3,
            static_sup * 1e3,
            f_pp
        );
        println!(
            "{:>10} {:>13} {:>9} {:>13} {:>9} {:>13} {:>9}",
            "f [Hz]", "mid [m/N]", "[deg]", "support [m/N]", "[deg]", "wheel [m/N]", "[deg]"
        );
        for (i, f) in freqs.iter().enumerate() {
            println!(
                "{:>10.2} {:>13.4e} {:>9.1} {:>13.4e} {:>9.1} {:>13.4e} {:>9.1}",
                f,
                mids[i].norm(),
                mids[i].arg().to_degrees(),
                sups[i].norm(),
                sups[i].arg().to_degrees(),
                wheels[i].norm(),
                wheels[i].arg().to_degrees()
            );
        }
    }
    if let Some(path) = &args.plot {
        use wheelrail::plot::{write_figure, Panel, Series, Style};
        let pts = |v: &[Complex64], g: &dyn Fn(&Complex64) -> f64| -> Vec<(f64, f64)> {
            freqs
                .iter()
                .zip(v)
                .filter(|(f, _)| **f > 0.0)
                .map(|(f, c)| (*f, g(c)))
                .collect()
        };
        let marker = vec![(f_pp, format!("pinned-pinned {f_pp:.0} Hz"))];
        write_figure(
            path,
            &[
                Panel {
                    title: "Receptance magnitude",
                    x_label: "frequency [Hz]",
                    y_label: "|receptance| [m/N]",
                    log_x: true,
                    log_y: true,
                    series: vec![
                        Series {
                            name: "rail, mid-span",
                            points: pts(&mids, &|c| c.norm()),
                            style: Style::Line,
                        },
                        Series {
                            name: "rail, above support",
                            points: pts(&sups, &|c| c.norm()),
                            style: Style::Line,
                        },
                        Series {
                            name: "wheel",
                            points: pts(&wheels, &|c| c.norm()),
                            style: Style::Line,
                        },
                    ],
                    markers: marker.clone(),
                },
                Panel {
                    title: "Receptance phase",
                    x_label: "frequency [Hz]",
                    y_label: "phase [deg]",
                    log_x: true,
                    log_y: false,
                    series: vec![
                        Series {
                            name: "rail, mid-span",
                            points: pts(&mids, &|c| c.arg().to_degrees()),
                            style: Style::Line,
                        },
                        Series {
                            name: "rail, above support",
                            points: pts(&sups, &|c| c.arg().to_degrees()),
                            style: Style::Line,
                        },
                        Series {
                            name: "wheel",
                            points: pts(&wheels, &|c| c.arg().to_degrees()),
                            style: Style::Line,
                        },
                    ],
                    markers: marker,
                },
            ],
        )?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
