//! The Green's-matrix contact solver (eqs 19-21), chunked and resumable.
//!
//! Per time step n -> n+1:
//! 1. the wheelset moves (speed ramps towards its target, position advances);
//! 2. wheel: z_{n+1} = z_free + alpha_w (Q0 - Q_{n+1}) from the exact modal stepper (eq 19);
//! 3. rail: w_{n+1} = w_past + W_0 Q_{n+1} from the Green's matrix of the current speed (eq 20);
//! 4. deflection z_delta = z - w + (r - R0) = D - (alpha_w + W_0) Q_{n+1}, and Q_{n+1} from the
//!    Hertz law (eq 15) by a scalar Newton iteration: implicit in the current force, so the
//!    ~1.3 GN/m contact stiffness costs no stability;
//! 5. history and wheelset state move on.
//!
//! The start is the static equilibrium: a history of Q = Q0, the wheelset at rest, the wheel
//! centre placed so that the deflection is the static Hertz deflection. When the speed changes,
//! the Green's matrix of the new speed (quantised to [`SPEED_QUANTUM`]) is taken from a cache or
//! built from the speed-independent grid in milliseconds, and the force history carries over.

use super::{check_speed, Chunk, EngineError, Model, Rolling, Sample};
use crate::excitation::{Excitation, RailIrregularity, WheelDefects};
use crate::track::green::{GreensMatrix, RailGreenGrid};
use crate::wheelset::WheelsetStepper;
use std::collections::HashMap;
use std::sync::Arc;

/// Speed resolution of the Green's-matrix cache [m/s]: during a ramp the matrix is renewed
/// whenever the speed has moved this much.
pub const SPEED_QUANTUM: f64 = 0.01;

/// Matrices kept in the cache (about 0.4 MB each at the defaults).
const CACHE_CAPACITY: usize = 128;

/// The Green's-matrix solver.
pub struct GreensMatrixSolver {
    model: Model,
    grid: Arc<RailGreenGrid>,
    cache: HashMap<i64, Arc<GreensMatrix>>,
    /// The matrix at constant speed.
    matrix: Arc<GreensMatrix>,
    /// During a ramp: the matrices of the two nearest multiples of the ramp speed step and the
    /// weight of the upper one.
    blend: Option<(Arc<GreensMatrix>, Arc<GreensMatrix>, f64)>,
    rolling: Rolling,
    wheelset: WheelsetStepper,
    /// Static offset of the wheel centre [m]: z = offset + wheelset motion.
    wheel_offset: f64,
    /// Last taps-1 forces, twice, so that a contiguous window is always available.
    history: Vec<f64>,
    head: usize,
    deflection: f64,
    index: u64,
    /// Time spent building Green's matrices [s].
    pub build_seconds: f64,
}

impl GreensMatrixSolver {
    /// Builds the speed-independent grid for the model, then the solver.
    pub fn new(model: Model, excitation: Excitation, speed: f64) -> Result<Self, EngineError> {
        let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics)?);
        Self::with_grid(model, grid, excitation, speed)
    }

    /// A solver sharing an existing grid (built for the same track and numerics).
    pub fn with_grid(
        model: Model,
        grid: Arc<RailGreenGrid>,
        excitation: Excitation,
        speed: f64,
    ) -> Result<Self, EngineError> {
        check_speed(speed, model.numerics.max_speed)?;
        let dt = model.time_step();
        let started = std::time::Instant::now();
        let matrix = Arc::new(grid.greens_matrix(speed)?);
        let build_seconds = started.elapsed().as_secs_f64();
        let taps = matrix.taps();
        let q0 = model.static_load;
        let history = vec![q0; 2 * (taps - 1)];
        let mut cache = HashMap::new();
        cache.insert(speed_key(speed), matrix.clone());
        let (w_past, w_now) = matrix.response(0.0, &history[..taps - 1]);
        let static_deflection = model.contact.deflection(q0);
        let preroll = model.preroll_samples(speed);
        // Static equilibrium on a smooth rail and a round wheel (the excitation fades in over
        // the pre-roll): the wheel centre sits the static deflection below the loaded rail.
        let wheel_offset = static_deflection + w_past + w_now * q0;
        let mut solver = Self {
            wheelset: WheelsetStepper::new(&model.wheelset, dt),
            rolling: Rolling::new(&model, &excitation, speed, preroll),
            model,
            grid,
            cache,
            matrix,
            blend: None,
            wheel_offset,
            history,
            head: 0,
            deflection: static_deflection,
            index: 0,
            build_seconds,
        };
        solver.advance(preroll)?;
        solver.rolling.start_clock();
        solver.index = 0;
        Ok(solver)
    }

    /// The speed-independent grid (shareable with other solvers).
    pub fn grid(&self) -> &Arc<RailGreenGrid> {
        &self.grid
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Sets the speed to follow from now on (with the model's maximum acceleration).
    pub fn set_target_speed(&mut self, speed: f64) -> Result<(), EngineError> {
        check_speed(speed, self.model.numerics.max_speed)?;
        self.rolling.target = speed;
        Ok(())
    }

    /// A new wheel and, if given, a new nominal rolling radius [m] (cross-faded over
    /// [`crate::excitation::CHANGE_FADE_TIME`]; the rolled angle stays continuous; the Hertz
    /// constant and the contact filter are not changed).
    pub fn set_wheel(
        &mut self,
        wheel: &WheelDefects,
        radius: Option<f64>,
    ) -> Result<(), EngineError> {
        let radius = radius.unwrap_or(self.model.wheel_radius);
        super::check_wheel_radius(radius)?;
        wheel.validate(radius, "flats")?;
        self.rolling.input.set_wheel(wheel, radius);
        self.model.wheel_radius = radius;
        Ok(())
    }

    /// A new rail irregularity (cross-faded).
    pub fn set_rail(&mut self, rail: &RailIrregularity) -> Result<(), EngineError> {
        rail.validate("rail.defects")?;
        self.rolling.input.set_rail(rail);
        Ok(())
    }

    /// Current speed [m/s].
    pub fn speed(&self) -> f64 {
        self.rolling.speed
    }

    /// Target speed [m/s].
    pub fn target_speed(&self) -> f64 {
        self.rolling.target
    }

    /// Current position [m].
    pub fn position(&self) -> f64 {
        self.rolling.position
    }

    /// Samples produced so far.
    pub fn sample_index(&self) -> u64 {
        self.index
    }

    /// Number of cached Green's matrices.
    pub fn cached_matrices(&self) -> usize {
        self.cache.len()
    }

    /// The matrix (or the blend of two) for the current speed. At constant speed: the exact
    /// matrix of the speed quantised to [`SPEED_QUANTUM`]; during a ramp (with a non-zero
    /// `ramp_speed_step`): linear interpolation in speed between the two nearest multiples of
    /// the step, so that a fast ramp costs a build per step instead of one per quantum.
    fn update_matrix(&mut self) -> Result<(), EngineError> {
        let v = self.rolling.speed;
        let step = self.model.numerics.ramp_speed_step;
        let ramping = self.rolling.target != v;
        if ramping && step > 0.0 {
            let below = (v / step).floor() * step;
            let weight = (v - below) / step;
            let low = self.cached_matrix(speed_key(below))?;
            let high = self.cached_matrix(speed_key(below + step))?;
            self.blend = Some((low, high, weight));
            return Ok(());
        }
        self.blend = None;
        if (v - self.matrix.speed).abs() < SPEED_QUANTUM {
            return Ok(());
        }
        self.matrix = self.cached_matrix(speed_key(v))?;
        Ok(())
    }

    /// The matrix of speed `key * SPEED_QUANTUM`, from the cache or built.
    fn cached_matrix(&mut self, key: i64) -> Result<Arc<GreensMatrix>, EngineError> {
        if let Some(m) = self.cache.get(&key) {
            return Ok(m.clone());
        }
        let speed = (key as f64 * SPEED_QUANTUM).min(self.model.numerics.max_speed);
        let started = std::time::Instant::now();
        let m = Arc::new(self.grid.greens_matrix(speed)?);
        self.build_seconds += started.elapsed().as_secs_f64();
        if self.cache.len() >= CACHE_CAPACITY {
            // Forget the matrix furthest from the current speed.
            if let Some(&far) = self.cache.keys().max_by_key(|&&k| (k - key).abs()) {
                self.cache.remove(&far);
            }
        }
        self.cache.insert(key, m.clone());
        Ok(m)
    }

    /// Advances `n` samples and returns them.
    pub fn advance(&mut self, n: usize) -> Result<Chunk, EngineError> {
        let dt = self.model.time_step();
        let mut chunk = Chunk::with_capacity(self.index + 1, 1.0 / dt, n);
        let q0 = self.model.static_load;
        let taps1 = self.matrix.taps() - 1;
        for _ in 0..n {
            let input = self.rolling.step();
            self.update_matrix()?;
            let x = self.rolling.position;
            let window = &self.history[self.head..self.head + taps1];
            let (w_past, w_now) = match &self.blend {
                None => self.matrix.response(x, window),
                Some((low, high, weight)) => {
                    let (pl, cl) = low.response(x, window);
                    let (ph, ch) = high.response(x, window);
                    (pl + weight * (ph - pl), cl + weight * (ch - cl))
                }
            };
            let alpha_w = self.wheelset.compliance();
            let z_free = self.wheel_offset + self.wheelset.free_displacement() + alpha_w * q0;
            let free = z_free - w_past + input.wheel + input.rail;
            let (q, deflection) =
                self.model
                    .contact
                    .solve_step(free, alpha_w + w_now, self.deflection);
            self.deflection = deflection.max(0.0);
            self.wheelset.advance(q0 - q);
            self.history[self.head] = q;
            self.history[self.head + taps1] = q;
            self.head = (self.head + 1) % taps1;
            self.index += 1;
            chunk.push(Sample {
                position: x,
                speed: self.rolling.speed,
                force: q,
                wheel: self.wheel_offset + self.wheelset.wheel_displacement(),
                rail: w_past + w_now * q,
                deflection,
                axle_box: [
                    self.wheel_offset + self.wheelset.axle_box_displacement(),
                    self.wheelset.axle_box_velocity(),
                    self.wheelset.axle_box_acceleration(),
                ],
                rolled_angle: self.rolling.input.rolled_angle(),
                input,
            });
        }
        Ok(chunk)
    }
}

fn speed_key(speed: f64) -> i64 {
    (speed / SPEED_QUANTUM).round() as i64
}
