//! `wheelrail simulate` (also the default command for now)

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use wheelrail::analysis::{amplitude_spectrum, common_wavelength, summarize, Summary};
use wheelrail::config::{check_harmonic, check_range, Config};
use wheelrail::engine::finite_element::FiniteElementSettings;
use wheelrail::engine::{excitation_from_config, run_constant_speed, Chunk, Model, SolverKind};
use wheelrail::excitation::{Excitation, Harmonic};
use wheelrail::plot::{write_figure, Panel, Series};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum SolverChoice {
    /// Green's matrix of the track (eqs 19-21).
    #[default]
    Gm,
    /// Direct FE time integration of the same model (oracle).
    Fe,
}

/// What defines one case; every flag overrides the config.
#[derive(Args, Clone, Debug)]
pub struct CaseArgs {
    /// Speed [m/s].
    #[arg(long)]
    pub speed: Option<f64>,
    /// Polygon order n (replaces the config's harmonics by this single one).
    #[arg(long)]
    pub order: Option<u32>,
    /// Polygon amplitude [m] (with --order, or scaling the config's single harmonic).
    #[arg(long)]
    pub amplitude: Option<f64>,
    /// Polygon phase [rad].
    #[arg(long)]
    pub phase: Option<f64>,
    /// Measured radius-deviation profile: CSV of angle_rad, deviation_m (added to the
    /// harmonics; replaces the config's excitation.profile_csv).
    #[arg(long, value_name = "CSV")]
    pub profile: Option<PathBuf>,
    /// Simulated time [s].
    #[arg(long)]
    pub duration: Option<f64>,
    /// Time discarded before the analysis [s].
    #[arg(long)]
    pub settle: Option<f64>,
    /// Switch the bending modes off (rigid wheelset of half mass M).
    #[arg(long)]
    pub rigid_wheelset: bool,
    /// Modal damping ratio of the wheelset modes.
    #[arg(long)]
    pub zeta: Option<f64>,
    /// Solver.
    #[arg(long, value_enum, default_value_t = SolverChoice::Gm)]
    pub solver: SolverChoice,
    /// FE solver: rail elements per sleeper bay.
    #[arg(long, default_value_t = FiniteElementSettings::default().elements_per_bay)]
    pub fe_elements: usize,
    /// Spectral lines up to this frequency [Hz].
    #[arg(long, default_value_t = 1000.0)]
    pub lines_up_to: f64,
}

/// The flags' defaults, as clap sets them.
impl Default for CaseArgs {
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Wrapper {
            #[command(flatten)]
            case: CaseArgs,
        }
        <Wrapper as clap::Parser>::parse_from(["wheelrail"]).case
    }
}

/// A case resolved against the config.
pub struct Case {
    pub model: Model,
    pub excitation: Excitation,
    pub speed: f64,
    pub duration: f64,
    pub settle: f64,
    pub solver: SolverKind,
    pub solver_name: &'static str,
    pub lines_up_to: f64,
}

impl CaseArgs {
    pub fn resolve(&self, config: &Config) -> Result<Case> {
        let mut config = config.clone();
        if let Some(z) = self.zeta {
            check_range("--zeta", z, 0.0, 0.99)?;
            config.wheelset.modal_damping = z;
        }
        let speed = self.speed.unwrap_or(config.run.speed);
        check_range("--speed", speed, 0.0, config.numerics.max_speed)?;
        let duration = self.duration.unwrap_or(config.run.duration);
        check_range("--duration", duration, 1e-3, 1e5)?;
        let settle = self.settle.unwrap_or(config.run.settle_time.min(duration));
        check_range("--settle", settle, 0.0, duration)?;
        check_range(
            "--lines-up-to",
            self.lines_up_to,
            1.0,
            config.numerics.sample_rate / 2.0,
        )?;
        let profile = super::load_profile(&config, self.profile.as_deref())?;
        let mut excitation = excitation_from_config(&config, profile.as_deref())?;
        if self.order.is_some() || self.amplitude.is_some() || self.phase.is_some() {
            let base = config.excitation.harmonics.first();
            let h = Harmonic {
                order: self.order.or(base.map(|b| b.order)).unwrap_or(3),
                amplitude: self
                    .amplitude
                    .or(base.map(|b| b.amplitude))
                    .unwrap_or(100e-6),
                phase: self.phase.or(base.map(|b| b.phase)).unwrap_or(0.0),
            };
            check_harmonic("--order/--amplitude/--phase", h.order, h.amplitude, h.phase)?;
            let mut harmonics = vec![h];
            if let Some(samples) = profile.as_deref() {
                harmonics.extend(
                    Excitation::from_profile(samples, config.excitation.profile_max_order)?
                        .harmonics,
                );
            }
            excitation = Excitation::new(harmonics)?;
        }
        let mut model = Model::from_config(&config);
        if self.rigid_wheelset {
            model = model.with_rigid_wheelset();
        }
        let (solver, solver_name) = match self.solver {
            SolverChoice::Gm => (SolverKind::GreensMatrix, "greens-matrix"),
            SolverChoice::Fe => {
                check_range("--fe-elements", self.fe_elements as f64, 1.0, 400.0)?;
                (
                    SolverKind::FiniteElement(FiniteElementSettings {
                        elements_per_bay: self.fe_elements,
                        ..Default::default()
                    }),
                    "finite-element",
                )
            }
        };
        Ok(Case {
            model,
            excitation,
            speed,
            duration,
            settle,
            solver,
            solver_name,
            lines_up_to: self.lines_up_to,
        })
    }
}

#[derive(Args, Default)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub case: CaseArgs,
    /// Print JSON (SI units) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the time series to FILE (CSV, SI units).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Draw displacements, force and spectrum to FILE (.png or .svg), like the paper's
    /// figures 3, 4 and 6.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// The `simulate --json` object.
#[derive(Serialize)]
pub struct CaseJson {
    #[serde(flatten)]
    pub summary: Summary,
    pub solver: &'static str,
    pub rigid_wheelset: bool,
    pub modal_damping: f64,
    pub harmonics: Vec<HarmonicJson>,
    pub compute_seconds: f64,
}

#[derive(Serialize)]
pub struct HarmonicJson {
    pub order: u32,
    pub amplitude_m: f64,
    pub phase_rad: f64,
}

/// Runs a case: returns every sample, the summary, and the compute time.
pub fn run_case(
    case: &Case,
    grid: Option<std::sync::Arc<wheelrail::track::RailGreenGrid>>,
) -> Result<(Chunk, Summary, f64)> {
    let started = std::time::Instant::now();
    let chunk = run_constant_speed(
        case.solver,
        &case.model,
        &case.excitation,
        case.speed,
        case.duration,
        grid,
    )?;
    let seconds = started.elapsed().as_secs_f64();
    let lc = common_wavelength(
        case.model.track.spacing,
        case.model.wheel_radius,
        &case.excitation,
    );
    let summary = summarize(&chunk, case.settle, lc, case.lines_up_to)?;
    Ok((chunk, summary, seconds))
}

pub fn case_json(case: &Case, summary: Summary, seconds: f64) -> CaseJson {
    CaseJson {
        summary,
        solver: case.solver_name,
        rigid_wheelset: case.model.wheelset.modes.is_empty(),
        modal_damping: case.model.wheelset.damping,
        harmonics: case
            .excitation
            .harmonics
            .iter()
            .map(|h| HarmonicJson {
                order: h.order,
                amplitude_m: h.amplitude,
                phase_rad: h.phase,
            })
            .collect(),
        compute_seconds: seconds,
    }
}

pub fn run(config: &Config, args: &SimulateArgs) -> Result<()> {
    let case = args.case.resolve(config)?;
    if !args.json {
        eprintln!(
            "simulating {:.2} s at {} m/s ({} solver)...",
            case.duration, case.speed, case.solver_name
        );
    }
    let (chunk, summary, seconds) = run_case(&case, None)?;
    if let Some(path) = &args.csv {
        write_csv(path, &chunk)?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        plot_case(path, &chunk, &summary)?;
        eprintln!("wrote {}", path.display());
    }
    if args.json {
        super::print_json(&case_json(&case, summary, seconds))?;
    } else {
        print_summary(&case, &summary, seconds);
    }
    Ok(())
}

pub fn print_summary(case: &Case, s: &Summary, seconds: f64) {
    println!(
        "speed {:.2} m/s, {} solver, {} wheelset, window {:.3} s ({} periods of {:.2} m), {:.2} s compute",
        s.speed_m_per_s,
        case.solver_name,
        if case.model.wheelset.modes.is_empty() { "rigid" } else { "elastic" },
        s.window_s,
        s.periods,
        s.common_wavelength_m,
        seconds
    );
    println!(
        "  contact force   max {:9.2} kN   min {:9.2} kN   mean {:9.2} kN",
        s.max_force_n / 1e3,
        s.min_force_n / 1e3,
        s.mean_force_n / 1e3
    );
    println!(
        "  effective force {:9.2} kN   contact loss {:.2} % of the time",
        s.effective_force_n / 1e3,
        100.0 * s.contact_loss_fraction
    );
    println!(
        "  axle box        rms {:9.2} m/s^2  max {:9.2} m/s^2  min {:9.2} m/s^2",
        s.axle_box.rms_m_per_s2, s.axle_box.max_m_per_s2, s.axle_box.min_m_per_s2
    );
    let mut strongest: Vec<_> = s.lines.clone();
    strongest.sort_by(|a, b| b.amplitude_n.total_cmp(&a.amplitude_n));
    println!("  strongest lines of the contact force:");
    for l in strongest.iter().take(6) {
        println!(
            "    {:9.2} Hz  {:9.3} kN",
            l.frequency_hz,
            l.amplitude_n / 1e3
        );
    }
}

fn write_csv(path: &std::path::Path, c: &Chunk) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "time_s,position_m,speed_m_per_s,force_n,wheel_displacement_m,rail_displacement_m,deflection_m,in_contact,axle_box_displacement_m,axle_box_velocity_m_per_s,axle_box_acceleration_m_per_s2"
    )?;
    for i in 0..c.len() {
        writeln!(
            w,
            "{:.8},{:.6},{:.6},{:.3},{:.6e},{:.6e},{:.6e},{},{:.6e},{:.6e},{:.6e}",
            c.time(i),
            c.position[i],
            c.speed[i],
            c.force[i],
            c.wheel_displacement[i],
            c.rail_displacement[i],
            c.deflection[i],
            u8::from(c.in_contact[i]),
            c.axle_box_displacement[i],
            c.axle_box_velocity[i],
            c.axle_box_acceleration[i]
        )?;
    }
    w.flush()?;
    Ok(())
}

/// Figures 3, 4 and 6 of the paper: displacements and force over the last 0.2 s, and the
/// force spectrum over the analysis window.
pub fn plot_case(path: &std::path::Path, c: &Chunk, s: &Summary) -> Result<()> {
    let n = c.len();
    let shown = ((0.2 * c.sample_rate) as usize).min(n);
    let window = (s.window_s * c.sample_rate).round() as usize;
    let t0 = c.time(n - shown);
    let series = |v: &[f64], scale: f64| -> Vec<(f64, f64)> {
        (n - shown..n)
            .map(|i| (c.time(i) - t0, v[i] * scale))
            .collect()
    };
    let spectrum = amplitude_spectrum(&c.force[n - window.min(n)..], c.sample_rate, 500.0)
        .into_iter()
        .map(|(f, a)| (f, a / 1e3))
        .collect();
    let title = format!("{:.1} m/s", s.speed_m_per_s);
    write_figure(
        path,
        &[
            Panel {
                title: &format!("Wheel and rail displacement, {title}"),
                x_label: "time [s]",
                y_label: "displacement [mm]",
                log_x: false,
                log_y: false,
                series: vec![
                    Series {
                        name: "rail at contact point",
                        points: series(&c.rail_displacement, 1e3),
                        stems: false,
                    },
                    Series {
                        name: "wheel",
                        points: series(&c.wheel_displacement, 1e3),
                        stems: false,
                    },
                ],
                markers: vec![],
            },
            Panel {
                title: &format!("Contact force, {title}"),
                x_label: "time [s]",
                y_label: "Q [kN]",
                log_x: false,
                log_y: false,
                series: vec![Series {
                    name: "contact force",
                    points: series(&c.force, 1e-3),
                    stems: false,
                }],
                markers: vec![],
            },
            Panel {
                title: &format!(
                    "Contact-force spectrum, {title} ({:.3} s window)",
                    s.window_s
                ),
                x_label: "frequency [Hz]",
                y_label: "amplitude [kN]",
                log_x: false,
                log_y: false,
                series: vec![Series {
                    name: "single-sided amplitude",
                    points: spectrum,
                    stems: true,
                }],
                markers: vec![],
            },
        ],
    )?;
    Ok(())
}
