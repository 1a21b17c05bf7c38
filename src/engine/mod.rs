//! The wheel/rail interaction solvers and what they share.
//!
//! - [`greens`]: the Green's-matrix solver of eq 21, chunked and resumable (the product);
//! - [`finite_element`]: the same wheelset and track integrated directly in time on a finite FE
//!   rail (Newmark), an independent oracle and performance baseline.
//!
//! Both start from the static equilibrium under Q0, follow a target speed with a bounded
//! acceleration, blend a new wheel profile in smoothly, and return [`Chunk`]s of per-sample
//! channels.

pub mod finite_element;
pub mod greens;

use crate::config::Config;
use crate::contact::HertzContact;
use crate::excitation::{Excitation, ExcitationError, Harmonic};
use crate::track::green::GreenSettings;
use crate::track::Track;
use crate::wheelset::{ModalWheelset, Wheelset};

pub use finite_element::FiniteElementSolver;
pub use greens::GreensMatrixSolver;

/// Everything the solvers need, as plain data (built from a [`Config`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub wheelset: ModalWheelset,
    pub track: Track,
    pub contact: HertzContact,
    /// Nominal wheel radius R_0 [m].
    pub wheel_radius: f64,
    /// Static wheel load Q_0 [N].
    pub static_load: f64,
    pub numerics: GreenSettings,
    /// Largest rate of speed change when following a new target [m/s^2].
    pub max_acceleration: f64,
}

impl Model {
    pub fn from_config(c: &Config) -> Self {
        let ws = Wheelset::from_config(&c.wheelset);
        Self {
            wheelset: ws.modal(c.wheelset.modal_damping, c.wheelset.mode_band),
            track: Track::from_config(&c.track),
            contact: HertzContact {
                constant: c.contact.hertz_constant,
            },
            wheel_radius: c.wheel.radius,
            static_load: c.wheelset.static_load,
            numerics: GreenSettings::from_config(&c.numerics),
            max_acceleration: c.run.max_acceleration,
        }
    }

    /// The same model with the bending modes switched off (rigid wheelset, half mass only).
    pub fn with_rigid_wheelset(mut self) -> Self {
        self.wheelset = ModalWheelset::rigid(self.wheelset.half_mass);
        self
    }

    /// Time step [s].
    pub fn time_step(&self) -> f64 {
        self.numerics.time_step()
    }
}

/// The excitation of a config: its harmonics (a measured profile is read by the caller and
/// passed as samples).
pub fn excitation_from_config(
    c: &Config,
    profile: Option<&[(f64, f64)]>,
) -> Result<Excitation, ExcitationError> {
    let mut harmonics: Vec<Harmonic> = c
        .excitation
        .harmonics
        .iter()
        .map(|h| Harmonic {
            order: h.order,
            amplitude: h.amplitude,
            phase: h.phase,
        })
        .collect();
    if let Some(samples) = profile {
        harmonics
            .extend(Excitation::from_profile(samples, c.excitation.profile_max_order)?.harmonics);
    }
    Excitation::new(harmonics)
}

/// Errors of the solvers' inputs.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error("speed = {value} m/s is out of range: allowed [0, {max}] m/s")]
    Speed { value: f64, max: f64 },
    #[error(transparent)]
    Green(#[from] crate::track::green::GreenError),
    #[error(transparent)]
    FiniteTrack(#[from] crate::track::fe::FiniteTrackError),
    #[error(transparent)]
    Invalid(#[from] crate::config::ConfigError),
}

/// Refuses a rolling radius outside the range the config accepts for `wheel.radius`.
fn check_wheel_radius(radius: f64) -> Result<(), EngineError> {
    crate::config::check_range(
        "wheel_radius",
        radius,
        WHEEL_RADIUS_RANGE.0,
        WHEEL_RADIUS_RANGE.1,
    )?;
    Ok(())
}

/// Accepted nominal rolling radii [m] (also the range of the config's `wheel.radius`).
pub const WHEEL_RADIUS_RANGE: (f64, f64) = (0.1, 2.0);

/// Refuses a speed outside [0, max_speed] (or not finite), naming the value and the range.
fn check_speed(speed: f64, max: f64) -> Result<(), EngineError> {
    if speed.is_finite() && (0.0..=max).contains(&speed) {
        Ok(())
    } else {
        Err(EngineError::Speed { value: speed, max })
    }
}

/// Per-sample channels of a stretch of simulation. Displacements are downwards positive and
/// include the static deflection; the wheel's is that of its centre.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Chunk {
    /// Index of the first sample since the start (sample 0 is the static state at t = 0).
    pub first_index: u64,
    /// Sample rate [Hz].
    pub sample_rate: f64,
    /// Wheel position along the track [m] (a support at 0).
    pub position: Vec<f64>,
    /// Actual speed [m/s].
    pub speed: Vec<f64>,
    /// Contact force Q [N].
    pub force: Vec<f64>,
    /// Wheel displacement z [m].
    pub wheel_displacement: Vec<f64>,
    /// Rail displacement at the contact point w [m].
    pub rail_displacement: Vec<f64>,
    /// Contact deflection z_delta [m] (negative when out of contact).
    pub deflection: Vec<f64>,
    /// Whether wheel and rail touch.
    pub in_contact: Vec<bool>,
    /// Axle-box vertical displacement [m].
    pub axle_box_displacement: Vec<f64>,
    /// Axle-box vertical velocity [m/s].
    pub axle_box_velocity: Vec<f64>,
    /// Axle-box vertical acceleration [m/s^2].
    pub axle_box_acceleration: Vec<f64>,
}

impl Chunk {
    fn with_capacity(first_index: u64, sample_rate: f64, n: usize) -> Self {
        let v = || Vec::with_capacity(n);
        Self {
            first_index,
            sample_rate,
            position: v(),
            speed: v(),
            force: v(),
            wheel_displacement: v(),
            rail_displacement: v(),
            deflection: v(),
            in_contact: Vec::with_capacity(n),
            axle_box_displacement: v(),
            axle_box_velocity: v(),
            axle_box_acceleration: v(),
        }
    }

    pub fn len(&self) -> usize {
        self.force.len()
    }

    pub fn is_empty(&self) -> bool {
        self.force.is_empty()
    }

    /// Time of sample i of the chunk [s].
    pub fn time(&self, i: usize) -> f64 {
        (self.first_index + i as u64) as f64 / self.sample_rate
    }
}

/// One sample of all channels, as a solver produces it.
#[derive(Debug, Clone, Copy)]
struct Sample {
    position: f64,
    speed: f64,
    force: f64,
    wheel: f64,
    rail: f64,
    deflection: f64,
    axle_box: [f64; 3],
}

impl Chunk {
    fn push(&mut self, s: Sample) {
        self.position.push(s.position);
        self.speed.push(s.speed);
        self.force.push(s.force);
        self.wheel_displacement.push(s.wheel);
        self.rail_displacement.push(s.rail);
        self.deflection.push(s.deflection);
        self.in_contact.push(s.force > 0.0);
        self.axle_box_displacement.push(s.axle_box[0]);
        self.axle_box_velocity.push(s.axle_box[1]);
        self.axle_box_acceleration.push(s.axle_box[2]);
    }
}

/// Position, speed and rolled angle of the wheelset: follows a target speed with a bounded
/// acceleration; rolls without slip on its nominal radius.
#[derive(Debug, Clone, Copy)]
struct Kinematics {
    position: f64,
    speed: f64,
    target: f64,
    max_acceleration: f64,
    dt: f64,
    radius: f64,
    /// Rolled angle at `radius_since` (the angle stays continuous when the radius changes).
    angle_at_change: f64,
    radius_since: f64,
}

impl Kinematics {
    fn new(speed: f64, max_acceleration: f64, dt: f64, radius: f64) -> Self {
        Self {
            position: 0.0,
            speed,
            target: speed,
            max_acceleration,
            dt,
            radius,
            angle_at_change: 0.0,
            radius_since: 0.0,
        }
    }

    /// Rolled angle of the wheel [rad]: x / R0 for a radius that never changed.
    fn rolled_angle(&self) -> f64 {
        self.angle_at_change + (self.position - self.radius_since) / self.radius
    }

    /// A new nominal rolling radius from the current position on.
    fn set_radius(&mut self, radius: f64) {
        self.angle_at_change = self.rolled_angle();
        self.radius_since = self.position;
        self.radius = radius;
    }

    /// Moves one time step: the speed approaches the target, the position advances with the
    /// mean speed of the step.
    fn step(&mut self) {
        let dv = (self.target - self.speed).clamp(
            -self.max_acceleration * self.dt,
            self.max_acceleration * self.dt,
        );
        let v0 = self.speed;
        self.speed += dv;
        self.position += 0.5 * (v0 + self.speed) * self.dt;
    }
}

/// The wheel profile in use, with a linear cross-fade from the previous one after a change
/// (a wheel cannot change its shape between two samples; a jump would be an impact).
#[derive(Debug, Clone)]
struct Profile {
    current: Excitation,
    previous: Excitation,
    /// Remaining cross-fade, as a fraction of the fade (1 -> 0).
    fade: f64,
    fade_step: f64,
}

/// Length of the cross-fade between two wheel profiles [s].
pub const PROFILE_FADE_TIME: f64 = 0.05;

impl Profile {
    fn new(excitation: Excitation, dt: f64) -> Self {
        Self {
            current: excitation.clone(),
            previous: excitation,
            fade: 0.0,
            fade_step: dt / PROFILE_FADE_TIME,
        }
    }

    fn set(&mut self, excitation: Excitation) {
        // Freeze the blend in progress as the old profile (exact when no fade is running).
        if self.fade > 0.0 {
            let f = self.fade;
            let mut blended = self.current.harmonics.clone();
            blended.iter_mut().for_each(|h| h.amplitude *= 1.0 - f);
            blended.extend(self.previous.harmonics.iter().map(|h| Harmonic {
                amplitude: h.amplitude * f,
                ..*h
            }));
            self.previous = Excitation { harmonics: blended };
        } else {
            self.previous = std::mem::take(&mut self.current);
        }
        self.current = excitation;
        self.fade = 1.0;
    }

    /// Radius deviation at the rolled angle theta, advancing the fade by one sample.
    fn deviation(&mut self, theta: f64) -> f64 {
        let now = self.current.radius_deviation(theta);
        if self.fade <= 0.0 {
            return now;
        }
        let value = (1.0 - self.fade) * now + self.fade * self.previous.radius_deviation(theta);
        self.fade = (self.fade - self.fade_step).max(0.0);
        value
    }
}

/// Which solver integrates the interaction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    /// The Green's matrix of the track (eqs 19-21).
    GreensMatrix,
    /// Direct FE time integration (the oracle).
    FiniteElement(finite_element::FiniteElementSettings),
}

/// Either solver behind one interface.
pub enum Solver {
    GreensMatrix(Box<GreensMatrixSolver>),
    FiniteElement(Box<FiniteElementSolver>),
}

impl Solver {
    /// A solver for a run of at most `travel` metres (the FE rail is sized by it); `grid`
    /// shares a Green's function grid between Green's-matrix solvers.
    pub fn new(
        kind: SolverKind,
        model: Model,
        excitation: Excitation,
        speed: f64,
        travel: f64,
        grid: Option<std::sync::Arc<crate::track::RailGreenGrid>>,
    ) -> Result<Self, EngineError> {
        Ok(match kind {
            SolverKind::GreensMatrix => Solver::GreensMatrix(Box::new(match grid {
                Some(g) => GreensMatrixSolver::with_grid(model, g, excitation, speed)?,
                None => GreensMatrixSolver::new(model, excitation, speed)?,
            })),
            SolverKind::FiniteElement(settings) => Solver::FiniteElement(Box::new(
                FiniteElementSolver::new(model, excitation, speed, travel, settings)?,
            )),
        })
    }

    pub fn advance(&mut self, n: usize) -> Result<Chunk, EngineError> {
        match self {
            Solver::GreensMatrix(s) => s.advance(n),
            Solver::FiniteElement(s) => s.advance(n),
        }
    }

    pub fn set_target_speed(&mut self, speed: f64) -> Result<(), EngineError> {
        match self {
            Solver::GreensMatrix(s) => s.set_target_speed(speed),
            Solver::FiniteElement(s) => s.set_target_speed(speed),
        }
    }

    pub fn set_excitation(&mut self, excitation: Excitation) {
        match self {
            Solver::GreensMatrix(s) => s.set_excitation(excitation),
            Solver::FiniteElement(s) => s.set_excitation(excitation),
        }
    }

    pub fn set_wheel_radius(&mut self, radius: f64) -> Result<(), EngineError> {
        match self {
            Solver::GreensMatrix(s) => s.set_wheel_radius(radius),
            Solver::FiniteElement(s) => s.set_wheel_radius(radius),
        }
    }
}

/// Runs a constant-speed case for `duration` seconds and returns every sample.
pub fn run_constant_speed(
    kind: SolverKind,
    model: &Model,
    excitation: &Excitation,
    speed: f64,
    duration: f64,
    grid: Option<std::sync::Arc<crate::track::RailGreenGrid>>,
) -> Result<Chunk, EngineError> {
    let samples = (duration * model.numerics.sample_rate).round() as usize;
    let travel = speed * duration + model.track.spacing;
    let mut solver = Solver::new(kind, model.clone(), excitation.clone(), speed, travel, grid)?;
    solver.advance(samples)
}
