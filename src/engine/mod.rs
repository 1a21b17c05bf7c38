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
pub mod vehicle;

use crate::contact::{ContactFilter, HertzContact};
use crate::excitation::{
    ContactInput, Excitation, ExcitationError, RailIrregularity, Roll, WheelDefects,
};
use crate::track::green::GreenSettings;
use crate::track::Track;
use crate::wheelset::{ModalWheelset, Wheelset};

pub use finite_element::FiniteElementSolver;
pub use greens::GreensMatrixSolver;

/// One wheelset of the vehicle as the contact sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Axle {
    pub wheelset: ModalWheelset,
    /// The wheelset's structure (axle and bodies), which the FE oracle meshes itself; None
    /// for a rigid wheelset.
    pub structure: Option<Wheelset>,
    /// Nominal wheel radius R_0 [m].
    pub wheel_radius: f64,
    /// Static wheel load Q_0 [N].
    pub static_load: f64,
    /// How the contact patch filters the irregularities (its patch is this axle's).
    pub filter: ContactFilter,
}

/// Everything the solvers need, as plain data (built from a config by `Model::from_config`).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The wheelsets, leading first; wheelset k runs `(k - 1) spacing` behind the first.
    pub axles: Vec<Axle>,
    /// Distance between successive wheelsets [m].
    pub spacing: f64,
    /// The bogie frame on primary suspensions (None: every wheelset carries its static load).
    pub bogie: Option<BogieFrame>,
    pub track: Track,
    pub contact: HertzContact,
    pub numerics: GreenSettings,
    /// Largest rate of speed change when following a new target [m/s^2].
    pub max_acceleration: f64,
    /// Simulated time before t = 0, during which the excitation is faded in [s].
    pub preroll: f64,
}

impl Model {
    /// The same model with the bending modes switched off (rigid wheelsets, half mass only).
    pub fn with_rigid_wheelset(mut self) -> Self {
        for a in &mut self.axles {
            a.wheelset = ModalWheelset::rigid(a.wheelset.half_mass);
            a.structure = None;
        }
        self
    }

    /// The same model with `n` wheelsets like the first, `spacing` metres apart.
    pub fn with_wheelsets(mut self, n: usize, spacing: f64) -> Self {
        let first = self.axles[0].clone();
        self.axles = vec![first; n];
        self.spacing = spacing;
        self.numerics.reach = spacing * (n.max(1) - 1) as f64;
        self
    }

    /// The leading wheelset.
    pub fn leading(&self) -> &Axle {
        &self.axles[0]
    }

    /// Distance of wheelset `k` (0-based) behind the leading one [m].
    pub fn lag(&self, k: usize) -> f64 {
        k as f64 * self.spacing
    }

    /// Time step [s].
    pub fn time_step(&self) -> f64 {
        self.numerics.time_step()
    }

    /// Samples of the pre-roll at `speed` (none at standstill).
    pub fn preroll_samples(&self, speed: f64) -> usize {
        if speed > 0.0 {
            (self.preroll * self.numerics.sample_rate).round() as usize
        } else {
            0
        }
    }
}

/// A bogie frame (half of it: one side's axle boxes) on the primary suspensions, in bounce and
/// pitch about its centre, which lies midway between its first and last wheelset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BogieFrame {
    /// Half the frame's mass [kg].
    pub mass: f64,
    /// Half the frame's pitch inertia [kg m^2].
    pub pitch_inertia: f64,
    /// Primary suspension per axle box, vertical: stiffness [N/m] and damping [N s/m].
    pub stiffness: f64,
    pub damping: f64,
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
    Range(#[from] crate::range::OutOfRange),
    #[error(transparent)]
    Excitation(#[from] ExcitationError),
    #[error("{0}")]
    Wheelsets(String),
    #[error(
        "the simulation diverged at t = {time:.6} s on wheelset {wheelset}: {what} is not finite \
         (stopped before it reached an output)"
    )]
    NonFinite {
        time: f64,
        wheelset: usize,
        what: &'static str,
    },
}

/// Refuses a rolling radius outside the range the config accepts for `wheel.radius`.
fn check_wheel_radius(radius: f64) -> Result<(), EngineError> {
    crate::range::check_range(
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
    /// Index of the first sample since the start (sample 0 is the state at t = 0).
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
    /// Rolled angle of the wheel within its revolution [rad], in [0, 2 pi).
    pub wheel_angle: Vec<f64>,
    /// Revolutions completed since t = 0 (negative during nothing recorded).
    pub revolution: Vec<i64>,
    /// Wheel radius deviation at the contact, through the contact filter [m].
    pub wheel_irregularity: Vec<f64>,
    /// Rail surface height at the contact, through the contact filter [m].
    pub rail_irregularity: Vec<f64>,
    /// 1 + index of the wheel flat in contact (0: none).
    pub wheel_defect: Vec<u16>,
    /// 1 + index of the rail defect in contact (0: none).
    pub rail_defect: Vec<u16>,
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
            wheel_angle: v(),
            revolution: Vec::with_capacity(n),
            wheel_irregularity: v(),
            rail_irregularity: v(),
            wheel_defect: Vec::with_capacity(n),
            rail_defect: Vec::with_capacity(n),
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

    /// Every channel's name with its unit (the Python module's signals and the dataset's
    /// columns), in this order.
    pub const CHANNELS: [&'static str; 17] = [
        "time_s",
        "contact_force_n",
        "wheel_displacement_m",
        "rail_displacement_m",
        "deflection_m",
        "in_contact",
        "axle_box_displacement_m",
        "axle_box_velocity_m_per_s",
        "axle_box_acceleration_m_per_s2",
        "speed_m_per_s",
        "position_m",
        "wheel_angle_rad",
        "revolution",
        "wheel_irregularity_m",
        "rail_irregularity_m",
        "wheel_defect",
        "rail_defect",
    ];

    /// The channel `name` (one of [`Chunk::CHANNELS`]) as f64 values (flags as 0/1, indices
    /// and counts as whole numbers); None for an unknown name.
    pub fn channel(&self, name: &str) -> Option<Vec<f64>> {
        fn f64s<T: Copy>(v: &[T], f: impl Fn(T) -> f64) -> Vec<f64> {
            v.iter().map(|&x| f(x)).collect()
        }
        Some(match name {
            "time_s" => (0..self.len()).map(|i| self.time(i)).collect(),
            "contact_force_n" => self.force.clone(),
            "wheel_displacement_m" => self.wheel_displacement.clone(),
            "rail_displacement_m" => self.rail_displacement.clone(),
            "deflection_m" => self.deflection.clone(),
            "in_contact" => f64s(&self.in_contact, |b| f64::from(u8::from(b))),
            "axle_box_displacement_m" => self.axle_box_displacement.clone(),
            "axle_box_velocity_m_per_s" => self.axle_box_velocity.clone(),
            "axle_box_acceleration_m_per_s2" => self.axle_box_acceleration.clone(),
            "speed_m_per_s" => self.speed.clone(),
            "position_m" => self.position.clone(),
            "wheel_angle_rad" => self.wheel_angle.clone(),
            "revolution" => f64s(&self.revolution, |r| r as f64),
            "wheel_irregularity_m" => self.wheel_irregularity.clone(),
            "rail_irregularity_m" => self.rail_irregularity.clone(),
            "wheel_defect" => f64s(&self.wheel_defect, f64::from),
            "rail_defect" => f64s(&self.rail_defect, f64::from),
            _ => return None,
        })
    }
}

/// What a sample's contact solve gives: its channels beside those the kinematics give
/// ([`ChunkWriter::roll_into`]).
#[derive(Debug, Clone, Copy)]
struct Solved {
    force: f64,
    wheel: f64,
    rail: f64,
    deflection: f64,
    axle_box: [f64; 3],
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
    roll: Roll,
}

/// Samples gathered [`BLOCK`] at a time, channel by channel, then appended to a chunk's
/// vectors: one copy per channel and block instead of 17 capacity checks per sample (the
/// channels were an eighth of a step's instructions when pushed one by one).
struct ChunkWriter {
    chunk: Chunk,
    block: Box<SampleBlock>,
    /// Samples in `block`.
    filled: usize,
}

/// Samples a [`ChunkWriter`] gathers before it appends them.
const BLOCK: usize = 64;

/// [`BLOCK`] samples of every channel.
struct SampleBlock {
    position: [f64; BLOCK],
    speed: [f64; BLOCK],
    force: [f64; BLOCK],
    wheel: [f64; BLOCK],
    rail: [f64; BLOCK],
    deflection: [f64; BLOCK],
    in_contact: [bool; BLOCK],
    axle_box: [[f64; BLOCK]; 3],
    wheel_angle: [f64; BLOCK],
    revolution: [i64; BLOCK],
    wheel_irregularity: [f64; BLOCK],
    rail_irregularity: [f64; BLOCK],
    wheel_defect: [u16; BLOCK],
    rail_defect: [u16; BLOCK],
}

impl ChunkWriter {
    /// A writer of up to `n` samples from sample `first_index` on.
    fn new(first_index: u64, sample_rate: f64, n: usize) -> Self {
        let zeros = [0.0; BLOCK];
        Self {
            chunk: Chunk::with_capacity(first_index, sample_rate, n),
            block: Box::new(SampleBlock {
                position: zeros,
                speed: zeros,
                force: zeros,
                wheel: zeros,
                rail: zeros,
                deflection: zeros,
                in_contact: [false; BLOCK],
                axle_box: [zeros; 3],
                wheel_angle: zeros,
                revolution: [0; BLOCK],
                wheel_irregularity: zeros,
                rail_irregularity: zeros,
                wheel_defect: [0; BLOCK],
                rail_defect: [0; BLOCK],
            }),
            filled: 0,
        }
    }

    /// Appends a whole sample.
    #[inline(always)]
    fn push(&mut self, s: Sample) {
        self.roll_into(0, s.position, s.speed, &s.roll);
        self.push_solved(Solved {
            force: s.force,
            wheel: s.wheel,
            rail: s.rail,
            deflection: s.deflection,
            axle_box: s.axle_box,
        });
    }

    /// Samples the block takes before it is appended (at least 1).
    fn room(&self) -> usize {
        BLOCK - self.filled
    }

    /// The channels the kinematics give (position, speed, the wheel's roll and the two
    /// irregularities with their labels) of the sample `ahead` places after the next one to
    /// complete (0: that one), `ahead <` [`Self::room`]: the solver writes them for a block
    /// of steps rolled ahead before it solves them, so that a step stores only what its
    /// contact solve gives (the step's stores hold its loop back: -3 .. -5 % of the step with
    /// half of them out of it). A sample is complete, and counted, once
    /// [`Self::push_solved`] has added the rest.
    #[inline(always)]
    fn roll_into(&mut self, ahead: usize, position: f64, speed: f64, roll: &Roll) {
        // `filled + ahead` is below BLOCK (the room); the remainder says so to the compiler,
        // which then checks no index below.
        let k = (self.filled + ahead) % BLOCK;
        let b = &mut *self.block;
        b.position[k] = position;
        b.speed[k] = speed;
        b.wheel_angle[k] = roll.angle;
        // A whole number far below 2^63.
        b.revolution[k] = crate::wrap::truncate(roll.revolutions);
        b.wheel_irregularity[k] = roll.input.wheel;
        b.rail_irregularity[k] = roll.input.rail;
        b.wheel_defect[k] = roll.input.wheel_defect;
        b.rail_defect[k] = roll.input.rail_defect;
    }

    /// Completes the next sample, whose kinematic channels [`Self::roll_into`] wrote.
    #[inline(always)]
    fn push_solved(&mut self, s: Solved) {
        // `filled` is below BLOCK (a full block is appended at once).
        let k = self.filled % BLOCK;
        let b = &mut *self.block;
        b.force[k] = s.force;
        b.wheel[k] = s.wheel;
        b.rail[k] = s.rail;
        b.deflection[k] = s.deflection;
        b.in_contact[k] = s.force > 0.0;
        for (channel, value) in b.axle_box.iter_mut().zip(s.axle_box) {
            channel[k] = value;
        }
        self.filled = k + 1;
        if self.filled == BLOCK {
            self.append();
        }
    }

    /// Appends the gathered samples to the chunk.
    fn append(&mut self) {
        let (c, b, k) = (&mut self.chunk, &*self.block, self.filled);
        c.position.extend_from_slice(&b.position[..k]);
        c.speed.extend_from_slice(&b.speed[..k]);
        c.force.extend_from_slice(&b.force[..k]);
        c.wheel_displacement.extend_from_slice(&b.wheel[..k]);
        c.rail_displacement.extend_from_slice(&b.rail[..k]);
        c.deflection.extend_from_slice(&b.deflection[..k]);
        c.in_contact.extend_from_slice(&b.in_contact[..k]);
        c.axle_box_displacement
            .extend_from_slice(&b.axle_box[0][..k]);
        c.axle_box_velocity.extend_from_slice(&b.axle_box[1][..k]);
        c.axle_box_acceleration
            .extend_from_slice(&b.axle_box[2][..k]);
        c.wheel_angle.extend_from_slice(&b.wheel_angle[..k]);
        c.revolution.extend_from_slice(&b.revolution[..k]);
        c.wheel_irregularity
            .extend_from_slice(&b.wheel_irregularity[..k]);
        c.rail_irregularity
            .extend_from_slice(&b.rail_irregularity[..k]);
        c.wheel_defect.extend_from_slice(&b.wheel_defect[..k]);
        c.rail_defect.extend_from_slice(&b.rail_defect[..k]);
        self.filled = 0;
    }

    /// The chunk of every sample pushed.
    fn finish(mut self) -> Chunk {
        self.append();
        self.chunk
    }
}

/// Position and speed of the vehicle (its leading wheelset), following a target speed with
/// a bounded acceleration.
#[derive(Debug, Clone)]
struct Kinematics {
    position: f64,
    speed: f64,
    target: f64,
    max_acceleration: f64,
    dt: f64,
}

impl Kinematics {
    /// At `speed`, `preroll` samples before t = 0.
    fn new(model: &Model, speed: f64, preroll: usize) -> Self {
        let dt = model.time_step();
        Self {
            position: -speed * dt * preroll as f64,
            speed,
            target: speed,
            max_acceleration: model.max_acceleration,
            dt,
        }
    }

    /// Moves one time step: the speed approaches the target, the position advances with the
    /// mean speed of the step. Returns the distance rolled [m].
    fn step(&mut self) -> f64 {
        let dv = (self.target - self.speed).clamp(
            -self.max_acceleration * self.dt,
            self.max_acceleration * self.dt,
        );
        let v0 = self.speed;
        self.speed += dv;
        let ds = 0.5 * (v0 + self.speed) * self.dt;
        self.position += ds;
        ds
    }
}

/// One excitation per wheelset: as given, or the single one given for all.
fn per_axle(model: &Model, excitations: &[Excitation]) -> Result<Vec<Excitation>, EngineError> {
    let n = model.axles.len();
    match excitations.len() {
        1 => Ok(vec![excitations[0].clone(); n]),
        k if k == n => Ok(excitations.to_vec()),
        k => Err(EngineError::Wheelsets(format!(
            "{k} excitations for {n} wheelsets: give one for all or one per wheelset"
        ))),
    }
}

/// Each of `wheelsets` wheelsets' excitation: the wheel defects of `excitation` on wheelset
/// `defect_on` (0-based) only, or on all (None); the rail is the same for all.
pub fn excitations_for(
    wheelsets: usize,
    excitation: &Excitation,
    defect_on: Option<usize>,
) -> Vec<Excitation> {
    (0..wheelsets)
        .map(|k| {
            if defect_on.is_none_or(|d| d == k) {
                excitation.clone()
            } else {
                Excitation {
                    wheel: WheelDefects::default(),
                    rail: excitation.rail.clone(),
                }
            }
        })
        .collect()
}

/// Wheelset `k` (0-based) of the model, or an error naming the range.
fn axle_mut(model: &mut Model, k: usize) -> Result<&mut Axle, EngineError> {
    let n = model.axles.len();
    model.axles.get_mut(k).ok_or_else(|| {
        EngineError::Wheelsets(format!(
            "wheelset {} does not exist: allowed 1..={n}",
            k + 1
        ))
    })
}

/// A new wheel for wheelset `k` (0-based) and, if given, a new nominal rolling radius [m]:
/// checked, and cross-faded into its contact input over
/// [`crate::excitation::CHANGE_FADE_TIME`] (the rolled angle stays continuous; the Hertz
/// constant and the contact filter are not changed). Both solvers share it.
fn change_wheel(
    model: &mut Model,
    inputs: &mut [ContactInput],
    k: usize,
    wheel: &WheelDefects,
    radius: Option<f64>,
) -> Result<(), EngineError> {
    let axle = axle_mut(model, k)?;
    let radius = radius.unwrap_or(axle.wheel_radius);
    check_wheel_radius(radius)?;
    wheel.validate(radius, "flats")?;
    axle.wheel_radius = radius;
    inputs[k].set_wheel(wheel, radius);
    Ok(())
}

/// A new rail irregularity, checked and cross-faded into every contact input.
fn change_rail(inputs: &mut [ContactInput], rail: &RailIrregularity) -> Result<(), EngineError> {
    rail.validate("rail.defects", "rail.roughness")?;
    inputs.iter_mut().for_each(|i| i.set_rail(rail));
    Ok(())
}

/// Each wheelset's contact inputs, the leading one at `position` (the others behind it), the
/// excitation fading in over `preroll` samples; every rolled arc is 0 at t = 0.
fn contact_inputs(
    model: &Model,
    excitations: &[Excitation],
    position: f64,
    preroll: usize,
) -> Vec<ContactInput> {
    model
        .axles
        .iter()
        .zip(excitations)
        .map(|(axle, e)| {
            let mut input = ContactInput::new(
                e,
                axle.wheel_radius,
                axle.filter,
                model.time_step(),
                position / axle.wheel_radius,
            );
            input.fade_in(preroll);
            input
        })
        .collect()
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
        excitations: &[Excitation],
        speed: f64,
        travel: f64,
        grid: Option<std::sync::Arc<crate::track::RailGreenGrid>>,
    ) -> Result<Self, EngineError> {
        Ok(match kind {
            SolverKind::GreensMatrix => Solver::GreensMatrix(Box::new(match grid {
                Some(g) => GreensMatrixSolver::with_grid(model, g, excitations, speed)?,
                None => GreensMatrixSolver::new(model, excitations, speed)?,
            })),
            SolverKind::FiniteElement(settings) => Solver::FiniteElement(Box::new(
                FiniteElementSolver::new(model, excitations, speed, travel, settings)?,
            )),
        })
    }

    /// Advances `n` samples: one chunk per wheelset, leading first.
    pub fn advance(&mut self, n: usize) -> Result<Vec<Chunk>, EngineError> {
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

    /// A new wheel for wheelset `k` (0-based).
    pub fn set_wheel(
        &mut self,
        k: usize,
        wheel: &WheelDefects,
        radius: Option<f64>,
    ) -> Result<(), EngineError> {
        match self {
            Solver::GreensMatrix(s) => s.set_wheel(k, wheel, radius),
            Solver::FiniteElement(s) => s.set_wheel(k, wheel, radius),
        }
    }

    pub fn set_rail(&mut self, rail: &RailIrregularity) -> Result<(), EngineError> {
        match self {
            Solver::GreensMatrix(s) => s.set_rail(rail),
            Solver::FiniteElement(s) => s.set_rail(rail),
        }
    }
}

/// Runs a constant-speed case for `duration` seconds and returns every sample, one chunk per
/// wheelset (leading first). `excitations`: one per wheelset, or one for all.
pub fn run_constant_speed(
    kind: SolverKind,
    model: &Model,
    excitations: &[Excitation],
    speed: f64,
    duration: f64,
    grid: Option<std::sync::Arc<crate::track::RailGreenGrid>>,
) -> Result<Vec<Chunk>, EngineError> {
    let (mut solver, samples) =
        constant_speed_solver(kind, model, excitations, speed, duration, grid)?;
    solver.advance(samples)
}

/// [`run_constant_speed`] handed to `sink` as it is solved, at most `block` samples per
/// wheelset at a time (the same samples, to the bit): what a long run holds is up to `sink`.
#[allow(clippy::too_many_arguments)]
pub fn stream_constant_speed<E: From<EngineError>>(
    kind: SolverKind,
    model: &Model,
    excitations: &[Excitation],
    speed: f64,
    duration: f64,
    grid: Option<std::sync::Arc<crate::track::RailGreenGrid>>,
    block: usize,
    mut sink: impl FnMut(Vec<Chunk>) -> Result<(), E>,
) -> Result<(), E> {
    let (mut solver, samples) =
        constant_speed_solver(kind, model, excitations, speed, duration, grid)?;
    let mut done = 0;
    while done < samples {
        let n = block.max(1).min(samples - done);
        sink(solver.advance(n)?)?;
        done += n;
    }
    Ok(())
}

/// The solver of a constant-speed run of `duration` seconds and the run's sample count.
fn constant_speed_solver(
    kind: SolverKind,
    model: &Model,
    excitations: &[Excitation],
    speed: f64,
    duration: f64,
    grid: Option<std::sync::Arc<crate::track::RailGreenGrid>>,
) -> Result<(Solver, usize), EngineError> {
    let samples = (duration * model.numerics.sample_rate).round() as usize;
    let travel =
        speed * (duration + model.preroll) + model.lag(model.axles.len() - 1) + model.track.spacing;
    let solver = Solver::new(kind, model.clone(), excitations, speed, travel, grid)?;
    Ok((solver, samples))
}
