//! `wheelrail simulate` (also the default command for now)

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use wheelrail::analysis::{
    amplitude_spectrum, common_wavelength, defect_events, summarize, DefectEvent, DefectLog,
    RunAnalysis, Summary, WindowAnalysis,
};
use wheelrail::config::excitation_from_config;
use wheelrail::config::{check_harmonic, check_range, Config, FilterKind};
use wheelrail::engine::finite_element::FiniteElementSettings;
use wheelrail::engine::{run_constant_speed, stream_constant_speed, Chunk, Model, SolverKind};
use wheelrail::excitation::{
    Excitation, Flat, FlatShape, Harmonic, RailDefect, RailDefectKind, RoughnessSpec, Spectrum,
};
use wheelrail::plot::{write_figure, Panel, Series, Style};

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
    /// Polygon amplitude [m] (with --order, or replacing the config's first harmonic); 0
    /// leaves the polygon out.
    #[arg(long)]
    pub amplitude: Option<f64>,
    /// Polygon phase [rad].
    #[arg(long)]
    pub phase: Option<f64>,
    /// Measured radius-deviation profile: CSV of angle_rad, deviation_m, interpolated in
    /// angle (added to the harmonics; replaces the config's excitation.profile_csv).
    #[arg(long, value_name = "CSV")]
    pub profile: Option<PathBuf>,
    /// A wheel flat: length, depth and start arc [m] (repeatable; replaces the config's
    /// flats). A new flat's depth may be 0: its chord's sagitta.
    #[arg(long, value_name = "L,D,S")]
    pub flat: Vec<String>,
    /// Shape of the --flat flats.
    #[arg(long, value_name = "rounded|new", default_value = "rounded")]
    pub flat_shape: String,
    /// Measured rail profile: CSV with a header, position_m,height_m (replaces the config's
    /// excitation.rail.profile_csv); zero outside its samples.
    #[arg(long, value_name = "CSV")]
    pub rail_profile: Option<PathBuf>,
    /// Repeat the measured rail profile with the period of its extent.
    #[arg(long)]
    pub rail_profile_periodic: bool,
    /// Random rail roughness from published spectra, comma-separated: iso3095 (short waves,
    /// 3 mm-28 cm), german-low, german-high (track irregularity, 1-100 m). Replaces the
    /// config's.
    #[arg(long, value_name = "SPECTRA")]
    pub roughness: Option<String>,
    /// Seed of the roughness realisation of --roughness (the same seed, the same rail;
    /// default 1).
    #[arg(long)]
    pub roughness_seed: Option<u64>,
    /// Level offset of the spectra of --roughness [dB] (default 0).
    #[arg(long)]
    pub roughness_offset: Option<f64>,
    /// A dipped joint (V-shaped dip) at X with depth D over length L [m] (repeatable).
    #[arg(long, value_name = "X,D,L")]
    pub joint: Vec<String>,
    /// A dipped weld (cosine dip) at X, depth D, length L [m] (repeatable).
    #[arg(long, value_name = "X,D,L")]
    pub weld: Vec<String>,
    /// A squat (short cosine dip) at X, depth D, length L [m] (repeatable).
    #[arg(long, value_name = "X,D,L")]
    pub squat: Vec<String>,
    /// A bump (cosine) at X, height H, length L [m] (repeatable).
    #[arg(long, value_name = "X,H,L")]
    pub bump: Vec<String>,
    /// Contact filter: none (point contact) or hertz (pressure-weighted averaging over the
    /// Hertz patch) [contact.filter].
    #[arg(long, value_enum)]
    pub contact_filter: Option<FilterKind>,
    /// Wheelsets on the rail, the first leading [vehicle.wheelsets].
    #[arg(long, value_name = "N")]
    pub wheelsets: Option<usize>,
    /// Distance between successive wheelsets [m] [vehicle.spacing].
    #[arg(long, value_name = "M")]
    pub spacing: Option<f64>,
    /// The wheel defects (polygon flags, --flat, --profile) go to wheelset K (1-based) only;
    /// the others are perfectly round. Without it they go to every wheelset.
    #[arg(long, value_name = "K")]
    pub defect_on: Option<usize>,
    /// A bogie frame on primary suspensions above the wheelsets [vehicle.bogie].
    #[arg(long)]
    pub bogie: bool,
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
    /// The defects given (wheel and rail).
    pub excitation: Excitation,
    /// The wheelset (0-based) that has the wheel defects; None: every wheelset.
    pub defect_on: Option<usize>,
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
        if let Some(f) = self.contact_filter {
            config.contact.filter = f;
        }
        let v = &mut config.vehicle;
        if let Some(n) = self.wheelsets {
            v.wheelsets = n;
        }
        if let Some(m) = self.spacing {
            v.spacing = m;
        }
        if let Some(k) = self.defect_on {
            v.defect_on = k;
            anyhow::ensure!(
                (1..=v.wheelsets).contains(&k),
                "--defect-on {k}: wheelset {k} does not exist: allowed 1..={}",
                v.wheelsets
            );
        }
        v.bogie.enabled |= self.bogie;
        config
            .vehicle
            .validate(config.wheel.radius)
            .context("--wheelsets / --spacing / --defect-on / --bogie")?;
        let profile = super::load_profile(&config, self.profile.as_deref())?;
        let rail_profile = super::load_rail_profile(&config, self.rail_profile.as_deref())?;
        if self.rail_profile_periodic {
            config.excitation.rail.profile_periodic = true;
        }
        let mut excitation =
            excitation_from_config(&config, profile.as_deref(), rail_profile.as_deref())?;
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
            excitation.wheel.harmonics = if h.amplitude > 0.0 { vec![h] } else { vec![] };
        }
        self.apply_defect_flags(&mut excitation, config.wheel.radius)?;
        let mut model = Model::from_config(&config);
        let preroll_travel = speed * model.preroll_samples(speed) as f64 * model.time_step();
        excitation
            .rail
            .check_within(-preroll_travel, speed * duration, "rail defects")?;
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
            defect_on: config.vehicle.defect_on.checked_sub(1),
            speed,
            duration,
            settle,
            solver,
            solver_name,
            lines_up_to: self.lines_up_to,
        })
    }
}

/// `a,b,c` as three numbers, naming the flag.
fn triple(flag: &str, text: &str) -> Result<[f64; 3]> {
    let v = super::parse_list(flag, text)?;
    anyhow::ensure!(
        v.len() == 3,
        "{flag} {text}: expected three comma-separated numbers"
    );
    Ok([v[0], v[1], v[2]])
}

impl CaseArgs {
    /// Flats, roughness and rail defects from the flags (each list given replaces the
    /// config's), checked.
    fn apply_defect_flags(&self, e: &mut Excitation, radius: f64) -> Result<()> {
        let shape = match self.flat_shape.as_str() {
            "rounded" => FlatShape::Rounded,
            "new" => FlatShape::New,
            other => anyhow::bail!("--flat-shape {other}: allowed rounded or new"),
        };
        if !self.flat.is_empty() {
            e.wheel.flats = self
                .flat
                .iter()
                .map(|t| {
                    let [length, depth, start] = triple("--flat", t)?;
                    let depth = if shape == FlatShape::New && depth == 0.0 {
                        wheelrail::excitation::sagitta(radius, length)
                    } else {
                        depth
                    };
                    Ok(Flat {
                        length,
                        depth,
                        start,
                        shape,
                    })
                })
                .collect::<Result<_>>()?;
        }
        e.wheel.validate(radius, "--flat")?;
        if self.roughness.is_none() {
            // They describe the spectra of --roughness; the config's roughness has its own.
            let given = [
                self.roughness_seed
                    .map(|v| ("--roughness-seed", v.to_string())),
                self.roughness_offset
                    .map(|v| ("--roughness-offset", v.to_string())),
            ];
            if let Some((flag, value)) = given.into_iter().flatten().next() {
                anyhow::bail!(
                    "{flag} = {value} needs --roughness SPECTRA (it applies to those spectra; \
                     the config's rail_irregularity.roughness keeps its own seed and offset_db)"
                );
            }
        }
        if let Some(list) = &self.roughness {
            let (seed, offset_db) = (
                self.roughness_seed.unwrap_or(1),
                self.roughness_offset.unwrap_or(0.0),
            );
            let (min, max) = RoughnessSpec::OFFSET_DB_RANGE;
            check_range("--roughness-offset", offset_db, min, max)?;
            e.rail.roughness = list
                .split(',')
                .map(|name| {
                    let spectrum = Spectrum::parse(name).ok_or_else(|| {
                        anyhow::anyhow!(
                            "--roughness {name}: allowed iso3095, german-low, german-high"
                        )
                    })?;
                    Ok(RoughnessSpec {
                        spectrum,
                        seed,
                        offset_db,
                    })
                })
                .collect::<Result<_>>()?;
        }
        let mut defects = Vec::new();
        for (flag, kind, list) in [
            ("--joint", RailDefectKind::Joint, &self.joint),
            ("--weld", RailDefectKind::Weld, &self.weld),
            ("--squat", RailDefectKind::Squat, &self.squat),
            ("--bump", RailDefectKind::Bump, &self.bump),
        ] {
            for t in list {
                let [position, depth, length] = triple(flag, t)?;
                defects.push(RailDefect {
                    kind,
                    position,
                    depth,
                    length,
                });
            }
        }
        if !defects.is_empty() {
            e.rail.defects = defects;
        }
        e.rail.validate("rail defects", "--roughness")?;
        Ok(())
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
    /// Draw what a monitoring engineer looks at to FILE (.png or .svg): the axle-box
    /// acceleration with the discrete defects marked, its order spectrum (wheel-locked
    /// content on whole orders) and its envelope spectrum.
    #[arg(long, value_name = "FILE")]
    pub monitor_plot: Option<PathBuf>,
    /// Write the rail irregularity the run saw (after the contact filter) to FILE (CSV of
    /// position_m,height_m, one row per sample).
    #[arg(long, value_name = "FILE")]
    pub rail_profile_out: Option<PathBuf>,
}

/// The `simulate --json` object: the leading wheelset's figures at the top level.
#[derive(Serialize)]
pub struct CaseJson {
    #[serde(flatten)]
    pub summary: Summary,
    /// Every wheelset, leading first, with the same fields.
    pub wheelsets: Vec<WheelsetJson>,
    pub spacing_m: f64,
    pub bogie: bool,
    pub solver: &'static str,
    pub rigid_wheelset: bool,
    pub modal_damping: f64,
    pub harmonics: Vec<HarmonicJson>,
    pub flats: Vec<FlatJson>,
    pub rail_defects: Vec<RailDefectJson>,
    pub roughness: Vec<String>,
    pub contact_filter: &'static str,
    /// Whether the analysis window holds whole common periods (no rail irregularity).
    pub periodic: bool,
    /// Every entry of a flat or rail defect into the contact, in time order.
    pub events: Vec<DefectEvent>,
    pub compute_seconds: f64,
}

#[derive(Serialize)]
pub struct WheelsetJson {
    pub wheelset: usize,
    /// Position at t = 0 [m].
    pub position_m: f64,
    /// Whether this wheelset's wheel has the defects (`--defect-on`).
    pub wheel_defects: bool,
    #[serde(flatten)]
    pub summary: Summary,
}

#[derive(Serialize)]
pub struct FlatJson {
    pub shape: &'static str,
    pub length_m: f64,
    pub depth_m: f64,
    pub start_m: f64,
}

#[derive(Serialize)]
pub struct RailDefectJson {
    pub kind: &'static str,
    pub position_m: f64,
    pub depth_m: f64,
    pub length_m: f64,
}

#[derive(Serialize)]
pub struct HarmonicJson {
    pub order: u32,
    pub amplitude_m: f64,
    pub phase_rad: f64,
}

impl Case {
    /// Each wheelset's excitation: the wheel defects on `defect_on` (or all), the same rail.
    pub fn excitations(&self) -> Vec<Excitation> {
        wheelrail::engine::excitations_for(self.model.axles.len(), &self.excitation, self.defect_on)
    }
}

/// A case's result: one summary per wheelset (leading first), the defects' entries into
/// the contacts in time order, the compute time [s], and with [`Keep::Signals`] one chunk
/// per wheelset.
pub struct CaseRun {
    /// Empty unless the run kept its signals.
    pub chunks: Vec<Chunk>,
    pub summaries: Vec<Summary>,
    pub events: Vec<DefectEvent>,
    pub seconds: f64,
}

impl CaseRun {
    /// The leading wheelset's chunk and summary, and the compute time (a run that kept its
    /// signals).
    pub fn leading(mut self) -> (Chunk, Summary, f64) {
        (
            self.chunks.swap_remove(0),
            self.summaries.swap_remove(0),
            self.seconds,
        )
    }
}

/// What a run keeps beside its figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Every channel of every sample (plots, CSV, Python's signals).
    Signals,
    /// What the figures and the defects' entries read (force, axle-box acceleration,
    /// contact), the run solved [`STREAM_BLOCK`] samples at a time and the rest of each
    /// block dropped: 17 bytes a sample and wheelset instead of ~120 (a 100 s run holds
    /// ~35 MB instead of ~250 MB, and its pages are not all new); analysed after the solve
    /// (one FFT per signal, the least work: for runs that share the cores, as a sweep's).
    Figures,
    /// Only the figures, analysed on a second thread while the run is solved
    /// ([`WindowAnalysis`]: the window's statistics and its lines' DFT bins from each block
    /// as it comes, no signals kept, nothing left to do after the solve): for a run with a
    /// core to spare (`simulate`). More work than [`Keep::Figures`] (a multiply and three
    /// adds per line, sample and signal), so with more than [`ALONGSIDE_MAX_LINES`] lines a
    /// wheelset it is [`Keep::Figures`].
    FiguresAlongside,
}

/// Lines a wheelset up to which [`Keep::FiguresAlongside`] analyses alongside the solve.
/// Measured on the *EPYC* (two cores, AVX2; 100 s runs less 2 s runs, the better of six
/// alternated rounds each): the default case's 77 lines 0.43 -> 0.40 s (the analysis
/// thread's work, timed alone, ~0.06 s of the solve's ~0.39 s); with a flat, 232 lines,
/// 0.45 -> 0.47 s: the busier analysis thread slows the solver's core more than the FFT
/// after it costs.
pub const ALONGSIDE_MAX_LINES: usize = 128;

/// Blocks in flight between the solver and the analysis thread.
const ALONGSIDE_QUEUE: usize = 4;

/// Samples per wheelset solved at a time by a run that keeps only its figures (~0.5 MB of
/// channels: the block's memory is reused while it is in the caches).
pub const STREAM_BLOCK: usize = 4096;

/// The signals of a case, one chunk per wheelset (leading first), without the analysis.
pub fn run_signals(
    case: &Case,
    grid: Option<std::sync::Arc<wheelrail::track::RailGreenGrid>>,
) -> Result<Vec<Chunk>> {
    Ok(run_constant_speed(
        case.solver,
        &case.model,
        &case.excitations(),
        case.speed,
        case.duration,
        grid,
    )?)
}

/// A case's run as `keep` says: its signals, only what its figures read, or its figures.
enum Solved {
    Signals(Vec<Chunk>),
    Figures(Vec<RunAnalysis>),
    Analysed(Vec<Summary>, Vec<DefectEvent>),
}

/// [`Keep::Figures`]: the run solved in blocks, each block's figure channels kept.
fn solve_keeping_figures(
    case: &Case,
    grid: Option<std::sync::Arc<wheelrail::track::RailGreenGrid>>,
) -> Result<Solved> {
    let excitations = case.excitations();
    let samples = (case.duration * case.model.numerics.sample_rate).round() as usize;
    let mut analyses: Vec<RunAnalysis> = (1..=excitations.len())
        .map(|k| RunAnalysis::new(k, samples))
        .collect();
    stream_case(case, &excitations, grid, |chunks| {
        for ((a, c), e) in analyses.iter_mut().zip(&chunks).zip(&excitations) {
            a.append(c, e);
        }
        Ok(())
    })?;
    Ok(Solved::Figures(analyses))
}

/// The case's run with these `excitations` solved [`STREAM_BLOCK`] samples at a time, each
/// block's chunks (one per wheelset) handed to `sink`.
fn stream_case(
    case: &Case,
    excitations: &[Excitation],
    grid: Option<std::sync::Arc<wheelrail::track::RailGreenGrid>>,
    sink: impl FnMut(Vec<Chunk>) -> Result<()>,
) -> Result<()> {
    stream_constant_speed(
        case.solver,
        &case.model,
        excitations,
        case.speed,
        case.duration,
        grid,
        STREAM_BLOCK,
        sink,
    )
}

/// The channels of a block the figures read, sent to the analysis thread.
struct FigureSamples {
    first_index: u64,
    force: Vec<f64>,
    acceleration: Vec<f64>,
    in_contact: Vec<bool>,
}

/// [`Keep::FiguresAlongside`]: the run solved in blocks, each block's figure channels sent
/// to a thread that feeds `windows` (one per wheelset); the defects' entries gathered here.
fn solve_alongside(
    case: &Case,
    grid: Option<std::sync::Arc<wheelrail::track::RailGreenGrid>>,
    mut windows: Vec<WindowAnalysis>,
) -> Result<Solved> {
    let excitations = case.excitations();
    let mut logs: Vec<DefectLog> = (1..=excitations.len()).map(DefectLog::new).collect();
    std::thread::scope(|scope| {
        let (blocks, received) =
            std::sync::mpsc::sync_channel::<Vec<FigureSamples>>(ALONGSIDE_QUEUE);
        let analysis = scope.spawn(move || {
            for block in received {
                for (w, b) in windows.iter_mut().zip(&block) {
                    w.push(b.first_index, &b.force, &b.acceleration, &b.in_contact);
                }
            }
            windows
        });
        let solved = stream_case(case, &excitations, grid, |chunks| {
            for ((log, c), e) in logs.iter_mut().zip(&chunks).zip(&excitations) {
                log.append(c, e);
            }
            let block = chunks
                .into_iter()
                .map(|c| FigureSamples {
                    first_index: c.first_index,
                    force: c.force,
                    acceleration: c.axle_box_acceleration,
                    in_contact: c.in_contact,
                })
                .collect();
            blocks
                .send(block)
                .map_err(|_| anyhow::anyhow!("the analysis thread stopped"))
        });
        drop(blocks);
        let windows = analysis
            .join()
            .map_err(|_| anyhow::anyhow!("the analysis thread panicked"))?;
        solved?;
        let summaries = windows
            .iter()
            .map(WindowAnalysis::summary)
            .collect::<Result<_, _>>()?;
        let events = logs.into_iter().flat_map(|l| l.events).collect();
        Ok(Solved::Analysed(summaries, events))
    })
}

/// Runs a case, keeping what `keep` says.
pub fn run_case(
    case: &Case,
    grid: Option<std::sync::Arc<wheelrail::track::RailGreenGrid>>,
    keep: Keep,
) -> Result<CaseRun> {
    // Every wheel is round or has the given defects: one common wavelength for all.
    let lc = common_wavelength(
        case.model.track.spacing,
        case.model.leading().wheel_radius,
        &case.excitation.wheel,
    );
    // The analysis window: its chunks start at sample 1 and keep the case's speed.
    let window = wheelrail::analysis::WindowSpec {
        len: (case.duration * case.model.numerics.sample_rate).round() as usize,
        first_index: 1,
        sample_rate: case.model.numerics.sample_rate,
        speed: case.speed,
        settle_s: case.settle,
        common_wavelength_m: lc,
        periodic: case.excitation.is_periodic(),
    };
    // Alongside: a window per wheelset, known before the solve (their lines the same); with
    // too many lines, after the solve.
    let alongside = match keep {
        Keep::FiguresAlongside => Some(WindowAnalysis::new(&window, case.lines_up_to)?)
            .filter(|w| w.line_count() <= ALONGSIDE_MAX_LINES),
        _ => None,
    };
    let started = std::time::Instant::now();
    let solved = match (keep, alongside) {
        (Keep::Signals, _) => run_signals(case, grid).map(Solved::Signals),
        (_, Some(first)) => solve_alongside(case, grid, vec![first; case.model.axles.len()]),
        // The analysis FFT is planned while the run is solved (a long window's plan costs
        // more than its transforms).
        (_, None) => rayon::join(|| solve_keeping_figures(case, grid), || window.plan_ahead()).0,
    };
    let seconds = started.elapsed().as_secs_f64();
    let periodic = case.excitation.is_periodic();
    let (settle, max_hz) = (case.settle, case.lines_up_to);
    let (chunks, summaries, mut events) = match solved? {
        Solved::Signals(chunks) => {
            let summaries = chunks
                .iter()
                .map(|c| summarize(c, settle, lc, periodic, max_hz))
                .collect::<Result<_, _>>()?;
            let events: Vec<DefectEvent> = chunks
                .iter()
                .zip(&case.excitations())
                .enumerate()
                .flat_map(|(k, (c, e))| defect_events(c, e, k + 1, None))
                .collect();
            (chunks, summaries, events)
        }
        Solved::Figures(analyses) => {
            let summaries = analyses
                .iter()
                .map(|a| a.summarize(settle, lc, periodic, max_hz))
                .collect::<Result<_, _>>()?;
            let events = analyses
                .into_iter()
                .flat_map(|a| a.defects.events)
                .collect();
            (Vec::new(), summaries, events)
        }
        Solved::Analysed(summaries, events) => (Vec::new(), summaries, events),
    };
    events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    Ok(CaseRun {
        chunks,
        summaries,
        events,
        seconds,
    })
}

/// The JSON of a case; with `events`, the list of defects entering the contacts.
pub fn case_json(case: &Case, run: &CaseRun, events: bool) -> CaseJson {
    let e = &case.excitation;
    let excitations = case.excitations();
    CaseJson {
        summary: run.summaries[0].clone(),
        wheelsets: run
            .summaries
            .iter()
            .enumerate()
            .map(|(k, s)| WheelsetJson {
                wheelset: k + 1,
                position_m: -case.model.lag(k),
                wheel_defects: !excitations[k].wheel.is_round(),
                summary: s.clone(),
            })
            .collect(),
        spacing_m: case.model.spacing,
        bogie: case.model.bogie.is_some(),
        compute_seconds: run.seconds,
        flats: e
            .wheel
            .flats
            .iter()
            .map(|f| FlatJson {
                shape: wheelrail::excitation::DefectKind::of_flat(f.shape).name(),
                length_m: f.length,
                depth_m: f.depth,
                start_m: f.start,
            })
            .collect(),
        rail_defects: e
            .rail
            .defects
            .iter()
            .map(|d| RailDefectJson {
                kind: d.kind.name(),
                position_m: d.position,
                depth_m: d.depth,
                length_m: d.length,
            })
            .collect(),
        roughness: e
            .rail
            .roughness
            .iter()
            .map(|r| format!("{} seed {} {:+} dB", r.spectrum.name(), r.seed, r.offset_db))
            .collect(),
        contact_filter: case.model.leading().filter.name(),
        periodic: e.is_periodic(),
        events: if events {
            run.events.clone()
        } else {
            Vec::new()
        },
        solver: case.solver_name,
        rigid_wheelset: case.model.leading().wheelset.modes.is_empty(),
        modal_damping: case.model.leading().wheelset.damping,
        harmonics: case
            .excitation
            .wheel
            .harmonics
            .iter()
            .map(|h| HarmonicJson {
                order: h.order,
                amplitude_m: h.amplitude,
                phase_rad: h.phase,
            })
            .collect(),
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
    // Only the outputs that draw or write samples need every channel.
    let keep = if args.csv.is_some()
        || args.plot.is_some()
        || args.monitor_plot.is_some()
        || args.rail_profile_out.is_some()
    {
        Keep::Signals
    } else {
        Keep::FiguresAlongside
    };
    let run = run_case(&case, None, keep)?;
    if let Some(path) = &args.csv {
        write_csv(path, &run.chunks, &case.excitations())?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        plot_case(path, &run.chunks[0], &run.summaries[0])?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.monitor_plot {
        let settle = args.case.settle.unwrap_or(case.settle);
        plot_monitoring(path, &case, &run.chunks[0], settle)?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.rail_profile_out {
        write_rail_profile(path, &run.chunks[0])?;
        eprintln!("wrote {}", path.display());
    }
    if args.json {
        super::print_json(&case_json(&case, &run, true))?;
    } else {
        for (k, s) in run.summaries.iter().enumerate() {
            if run.summaries.len() > 1 {
                println!("wheelset {} of {}:", k + 1, run.summaries.len());
            }
            print_summary(&case, s, run.seconds);
        }
    }
    Ok(())
}

pub fn print_summary(case: &Case, s: &Summary, seconds: f64) {
    println!(
        "speed {:.2} m/s, {} solver, {} wheelset, window {:.3} s ({} periods of {:.2} m), {:.2} s compute",
        s.speed_m_per_s,
        case.solver_name,
        if case.model.leading().wheelset.modes.is_empty() { "rigid" } else { "elastic" },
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

fn write_rail_profile(path: &std::path::Path, c: &Chunk) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "position_m,height_m")?;
    for (x, h) in c.position.iter().zip(&c.rail_irregularity) {
        writeln!(w, "{x:.6},{h:.6e}")?;
    }
    w.flush()?;
    Ok(())
}

/// The time series, one row per sample and wheelset (the last column, 1 = leading).
fn write_csv(path: &std::path::Path, chunks: &[Chunk], excitations: &[Excitation]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "time_s,position_m,speed_m_per_s,force_n,wheel_displacement_m,rail_displacement_m,deflection_m,in_contact,axle_box_displacement_m,axle_box_velocity_m_per_s,axle_box_acceleration_m_per_s2,wheel_angle_rad,revolution,wheel_irregularity_m,rail_irregularity_m,defect_in_contact,wheelset"
    )?;
    for (k, (c, e)) in chunks.iter().zip(excitations).enumerate() {
        let label = |i: usize| -> String {
            let mut parts = Vec::new();
            if let Some(f) = c.wheel_defect[i]
                .checked_sub(1)
                .map(|k| &e.wheel.flats[k as usize])
            {
                let k = c.wheel_defect[i] - 1;
                parts.push(format!(
                    "{}:{k}",
                    wheelrail::excitation::DefectKind::of_flat(f.shape).name()
                ));
            }
            if let Some(d) = c.rail_defect[i]
                .checked_sub(1)
                .map(|k| &e.rail.defects[k as usize])
            {
                parts.push(format!("{}:{}", d.kind.name(), c.rail_defect[i] - 1));
            }
            parts.join("+")
        };
        for i in 0..c.len() {
            writeln!(
            w,
            "{:.8},{:.6},{:.6},{:.3},{:.6e},{:.6e},{:.6e},{},{:.6e},{:.6e},{:.6e},{:.6},{},{:.6e},{:.6e},{},{}",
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
            c.axle_box_acceleration[i],
            c.wheel_angle[i],
            c.revolution[i],
            c.wheel_irregularity[i],
            c.rail_irregularity[i],
            label(i),
            k + 1
        )?;
        }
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
                        style: Style::Line,
                    },
                    Series {
                        name: "wheel",
                        points: series(&c.wheel_displacement, 1e3),
                        style: Style::Line,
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
                    style: Style::Line,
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
                    style: Style::Stems,
                }],
                markers: vec![],
            },
        ],
    )?;
    Ok(())
}

/// The monitoring figure: axle-box acceleration (defects marked), order spectrum, envelope
/// spectrum (band 500 Hz - 5 kHz), over the samples after `settle` seconds.
pub fn plot_monitoring(path: &std::path::Path, case: &Case, c: &Chunk, settle: f64) -> Result<()> {
    let first = ((settle * c.sample_rate) as usize).min(c.len().saturating_sub(2));
    let acc = &c.axle_box_acceleration[first..];
    let angle: Vec<f64> = (first..c.len())
        .map(|i| c.revolution[i] as f64 * std::f64::consts::TAU + c.wheel_angle[i])
        .collect();
    // Rail defects marked (the flats recur every revolution: see the order spectrum).
    let markers: Vec<(f64, String)> = defect_events(c, &case.excitation, 1, None)
        .iter()
        .filter(|e| e.time_s >= settle && !e.kind.ends_with("flat"))
        .map(|e| (e.time_s, format!("{} {}", e.kind, e.id)))
        .collect();
    // Min and max per bucket of ~ one pixel column keep every peak without 60k line pieces.
    let bucket = (acc.len() / 1500).max(1);
    let trace: Vec<(f64, f64)> = (first..c.len())
        .step_by(bucket)
        .flat_map(|i| {
            let end = (i + bucket).min(c.len());
            let part = &c.axle_box_acceleration[i..end];
            let lo = part.iter().copied().fold(f64::MAX, f64::min);
            let hi = part.iter().copied().fold(f64::MIN, f64::max);
            [(c.time(i), lo), (c.time(i), hi)]
        })
        .collect();
    let orders = wheelrail::analysis::order_spectrum(acc, &angle, 256, 12.0);
    let envelope = wheelrail::analysis::envelope_spectrum(acc, c.sample_rate, 500.0, 5000.0, 60.0);
    let v = case.speed;
    let circumference = std::f64::consts::TAU * case.model.leading().wheel_radius;
    let rotation = v / circumference;
    let mut env_markers = vec![(rotation, "wheel rotation".to_string())];
    env_markers.extend((2..=4).map(|k| (k as f64 * rotation, format!("{k}x"))));
    env_markers.push((v / case.model.track.spacing, "sleeper passing".to_string()));
    let title = format!("{v:.1} m/s");
    write_figure(
        path,
        &[
            Panel {
                title: &format!("Axle-box acceleration, {title} (downwards, no gravity)"),
                x_label: "time [s]",
                y_label: "acceleration [m/s^2]",
                log_x: false,
                log_y: false,
                series: vec![Series {
                    name: "axle box",
                    points: trace,
                    style: Style::Line,
                }],
                markers,
            },
            Panel {
                title: "Order spectrum (resampled to the wheel angle): the wheel's defects on whole orders",
                x_label: "order [cycles per wheel revolution]",
                y_label: "amplitude [m/s^2]",
                log_x: false,
                log_y: false,
                series: vec![Series {
                    name: "order spectrum",
                    points: orders,
                    style: Style::Stems,
                }],
                markers: (1..=12).map(|k| (k as f64, format!("{k}"))).collect(),
            },
            Panel {
                title: "Envelope spectrum (500 Hz - 5 kHz band)",
                x_label: "frequency [Hz]",
                y_label: "envelope amplitude [m/s^2]",
                log_x: false,
                log_y: false,
                series: vec![Series {
                    name: "envelope spectrum",
                    points: envelope,
                    style: Style::Stems,
                }],
                markers: env_markers,
            },
        ],
    )?;
    Ok(())
}
