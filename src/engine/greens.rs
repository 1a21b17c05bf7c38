//! The Green's-matrix contact solver (eqs 19-21), chunked and resumable, for one wheelset or
//! several on the same rail.
//!
//! Per time step n -> n+1:
//! 1. the vehicle moves (speed ramps towards its target, position advances);
//! 2. wheels: z_k = z_free,k + alpha_k (Q0_k - Q_k) from the exact modal steppers (eq 19);
//! 3. rail under wheel i: w_i = sum over every wheel j of its past forces through the cross
//!    Green's matrix of their distance, plus the current-step weights C_ij Q_j (eq 20);
//! 4. deflections z_delta,i = z_i - w_i + (r - R0)_i + eta_i, and the forces Q_i from the
//!    Hertz law (eq 15): implicit in the current forces (one scalar solve per wheel; the
//!    cross weights C_ij are zero for wheels further apart than two steps' travel of the
//!    rail's fastest wave, 0.52 m at 20 kHz, so a bogie's wheels are solved apart; closer
//!    wheels go through Gauss-Seidel sweeps over them);
//! 5. histories and vehicle states move on.
//!
//! At constant speed, step 1 and what follows from it alone (each wheel's roll: its angle
//! and what its tables give; its place in the sleeper bay) are worked out a block of steps
//! ahead, since no force enters them; the steps then only read them.
//!
//! The start is the static equilibrium: histories of Q = Q0, the wheelsets at rest, each wheel
//! centre placed so that its deflection is the static Hertz deflection; the excitation then
//! fades in over the pre-roll. When the speed changes, the Green's matrices of the new speed
//! (quantised to [`SPEED_QUANTUM`]) come from a cache or are built from the speed-independent
//! grid in milliseconds, and the force histories carry over.

use super::vehicle::Vehicle;
use super::{check_speed, Chunk, ChunkWriter, EngineError, Kinematics, Model, Solved};
use crate::excitation::{ContactInput, Excitation, RailIrregularity, Roll, RollMark, WheelDefects};
#[cfg(target_arch = "x86_64")]
use crate::kernel::{Avx2, Avx512};
use crate::kernel::{Dispatch, RunTime};
use crate::track::green::{BayPhase, GreensMatrix, MatrixSet, RailGreenGrid};
use crate::track::ForceHistory;
use std::collections::HashMap;
use std::sync::Arc;

/// Speed resolution of the Green's-matrix cache [m/s]: during a ramp the matrix is renewed
/// whenever the speed has moved this much.
pub const SPEED_QUANTUM: f64 = 0.01;

/// The constant-speed loops' check that every matrix reads every history.
const LAYOUTS: &str = "a force history of another Green's matrix layout";

/// Matrix sets kept in the cache (at the defaults about 0.12 MB for a wheel's own matrix,
/// 0.16 MB for a neighbour's on the history's nodes, 0.38 MB for one on every tap).
const CACHE_CAPACITY: usize = 128;

/// Most Gauss-Seidel sweeps over the wheels' current-step coupling.
const MAX_SWEEPS: usize = 50;

/// The Green's-matrix solver.
pub struct GreensMatrixSolver {
    model: Model,
    grid: Arc<RailGreenGrid>,
    cache: HashMap<i64, Arc<MatrixSet>>,
    /// The matrices at constant speed.
    matrices: Arc<MatrixSet>,
    /// During a ramp: the matrix sets of the two nearest multiples of the ramp speed step and
    /// the weight of the upper one.
    blend: Option<(Arc<MatrixSet>, Arc<MatrixSet>, f64)>,
    kinematics: Kinematics,
    inputs: Vec<ContactInput>,
    vehicle: Vehicle,
    /// Static offset of each wheel centre [m]: z = offset + wheelset motion.
    wheel_offsets: Vec<f64>,
    /// Each wheel's past forces as deviations from its static load.
    histories: Vec<ForceHistory>,
    deflections: Vec<f64>,
    /// sqrt of each wheel's deflection at the last two steps (older first), from which the
    /// contact solve's first guess is extrapolated.
    roots: Vec<[f64; 2]>,
    /// Each wheel's root during a step's Gauss-Seidel sweeps.
    sweep_roots: Vec<f64>,
    /// What each wheel's contact solve last saw within a step (see `solve_contacts`).
    seen: Vec<f64>,
    buffers: StepBuffers,
    index: u64,
    /// Time spent building Green's matrices [s].
    pub build_seconds: f64,
}

impl GreensMatrixSolver {
    /// Builds the speed-independent grid for the model, then the solver.
    pub fn new(model: Model, excitations: &[Excitation], speed: f64) -> Result<Self, EngineError> {
        let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics)?);
        Self::with_grid(model, grid, excitations, speed)
    }

    /// A solver sharing an existing grid (built for the same track and numerics, reaching
    /// at least as far as this model's wheels are apart; the Green's matrices, and so the
    /// force history's layout, follow the grid's settings). `excitations` holds one entry per
    /// wheelset (their rails are the same rail), or one for all.
    pub fn with_grid(
        model: Model,
        grid: Arc<RailGreenGrid>,
        excitations: &[Excitation],
        speed: f64,
    ) -> Result<Self, EngineError> {
        check_speed(speed, model.numerics.max_speed)?;
        let excitations = super::per_axle(&model, excitations)?;
        let started = std::time::Instant::now();
        let matrices = build_set(&grid, &model, speed)?;
        let build_seconds = started.elapsed().as_secs_f64();
        let n = model.axles.len();
        let histories = vec![ForceHistory::new(matrices[0].layout()); n];
        let mut cache = HashMap::new();
        cache.insert(speed_key(speed), matrices.clone());
        let preroll = model.preroll_samples(speed);
        let kinematics = Kinematics::new(&model, speed, preroll);
        let inputs = super::contact_inputs(&model, &excitations, kinematics.position, preroll);
        let mut solver = Self {
            vehicle: Vehicle::new(&model),
            kinematics,
            inputs,
            model,
            grid,
            cache,
            matrices,
            blend: None,
            wheel_offsets: vec![0.0; n],
            histories,
            seen: vec![0.0; n],
            buffers: StepBuffers::new(n),
            deflections: vec![0.0; n],
            roots: vec![[0.0; 2]; n],
            sweep_roots: vec![0.0; n],
            index: 0,
            build_seconds,
        };
        solver.static_equilibrium();
        solver.advance(preroll)?;
        solver.kinematics.position = 0.0;
        solver
            .inputs
            .iter_mut()
            .for_each(|i| i.set_rolled_angle(0.0));
        solver.index = 0;
        Ok(solver)
    }

    /// Static equilibrium at the current speed on a smooth rail and round wheels: no force
    /// history beyond the static loads, wheelsets at rest, each wheel centre its static
    /// deflection below the loaded rail.
    fn static_equilibrium(&mut self) {
        let model = &self.model;
        let n = model.axles.len();
        let matrices = &self.matrices;
        self.histories.iter_mut().for_each(ForceHistory::clear);
        self.vehicle = Vehicle::new(model);
        self.blend = None;
        for (force, axle) in self.buffers.forces.iter_mut().zip(&model.axles) {
            *force = axle.static_load;
        }
        for (i, axle) in model.axles.iter().enumerate() {
            let x = self.kinematics.position - model.lag(i);
            let rail = |j: usize| {
                let q0 = model.axles[j].static_load;
                let (past, now) = matrices[j + n - 1 - i].response(x, &self.histories[j], q0);
                (past, now * q0)
            };
            let cross: f64 = (0..n)
                .filter(|&j| j != i)
                .map(|j| rail(j).0 + rail(j).1)
                .sum();
            let (past, now) = rail(i);
            let static_deflection = model.contact.deflection(axle.static_load);
            self.wheel_offsets[i] = static_deflection + past + now + cross;
            self.deflections[i] = static_deflection;
            self.roots[i] = [static_deflection.sqrt(); 2];
        }
    }

    /// Back to static equilibrium at the current speed (`~/reset`): the wheelsets' motion and
    /// the force histories are cleared and the excitation fades in again over a pre-roll that
    /// is solved but not returned, as at the start of a run. Position, rolled angles, speed,
    /// target and sample index continue from where they were.
    pub fn reset(&mut self) -> Result<(), EngineError> {
        let (position, index, target) =
            (self.kinematics.position, self.index, self.kinematics.target);
        let angles: Vec<f64> = self.inputs.iter().map(|i| i.rolled_angle()).collect();
        let speed = self.kinematics.speed;
        let preroll = self.model.preroll_samples(speed);
        self.kinematics = Kinematics::new(&self.model, speed, preroll);
        self.kinematics.position += position;
        self.matrices = self.cached_set(speed_key(speed))?;
        self.static_equilibrium();
        let back = position - self.kinematics.position;
        for (input, (&theta, axle)) in self
            .inputs
            .iter_mut()
            .zip(angles.iter().zip(&self.model.axles))
        {
            input.set_rolled_angle(theta - back / axle.wheel_radius);
            input.fade_in(preroll);
        }
        self.advance(preroll)?;
        self.kinematics.position = position;
        self.kinematics.target = target;
        for (input, theta) in self.inputs.iter_mut().zip(angles) {
            input.set_rolled_angle(theta);
        }
        self.index = index;
        Ok(())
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
        self.kinematics.target = speed;
        Ok(())
    }

    /// A new wheel for wheelset `k` (0-based) and, if given, a new nominal rolling radius [m]
    /// (cross-faded; see [`super::change_wheel`]).
    pub fn set_wheel(
        &mut self,
        k: usize,
        wheel: &WheelDefects,
        radius: Option<f64>,
    ) -> Result<(), EngineError> {
        super::change_wheel(&mut self.model, &mut self.inputs, k, wheel, radius)
    }

    /// A new rail irregularity (cross-faded).
    pub fn set_rail(&mut self, rail: &RailIrregularity) -> Result<(), EngineError> {
        super::change_rail(&mut self.inputs, rail)
    }

    /// Current speed [m/s].
    pub fn speed(&self) -> f64 {
        self.kinematics.speed
    }

    /// Target speed [m/s].
    pub fn target_speed(&self) -> f64 {
        self.kinematics.target
    }

    /// Current position of the leading wheelset [m].
    pub fn position(&self) -> f64 {
        self.kinematics.position
    }

    /// Samples produced so far.
    pub fn sample_index(&self) -> u64 {
        self.index
    }

    /// Number of cached Green's-matrix sets.
    pub fn cached_matrices(&self) -> usize {
        self.cache.len()
    }

    /// The matrices (or the blend of two sets) for the current speed. At constant speed: the
    /// exact matrices of the speed quantised to [`SPEED_QUANTUM`]; during a ramp (with a
    /// non-zero `ramp_speed_step`): linear interpolation in speed between the two nearest
    /// multiples of the step, so that a fast ramp costs a build per step instead of one per
    /// quantum.
    fn update_matrices(&mut self) -> Result<(), EngineError> {
        let v = self.kinematics.speed;
        let step = self.model.numerics.ramp_speed_step;
        let ramping = self.kinematics.target != v;
        if ramping && step > 0.0 {
            let below = (v / step).floor() * step;
            let weight = (v - below) / step;
            let low = self.cached_set(speed_key(below))?;
            let high = self.cached_set(speed_key(below + step))?;
            self.blend = Some((low, high, weight));
            return Ok(());
        }
        self.blend = None;
        if (v - self.matrices[0].speed).abs() < SPEED_QUANTUM {
            return Ok(());
        }
        self.matrices = self.cached_set(speed_key(v))?;
        Ok(())
    }

    /// The matrices of speed `key * SPEED_QUANTUM`, from the cache or built.
    fn cached_set(&mut self, key: i64) -> Result<Arc<MatrixSet>, EngineError> {
        if let Some(m) = self.cache.get(&key) {
            return Ok(m.clone());
        }
        let speed = (key as f64 * SPEED_QUANTUM).min(self.model.numerics.max_speed);
        let started = std::time::Instant::now();
        let m = build_set(&self.grid, &self.model, speed)?;
        self.build_seconds += started.elapsed().as_secs_f64();
        if self.cache.len() >= CACHE_CAPACITY {
            // Forget the set furthest from the current speed.
            if let Some(&far) = self.cache.keys().max_by_key(|&&k| (k - key).abs()) {
                self.cache.remove(&far);
            }
        }
        self.cache.insert(key, m.clone());
        Ok(m)
    }

    /// The rail under wheel i, at `phase` in its bay, from the history of wheel j:
    /// (past forces, current weight).
    #[inline(always)]
    fn response<D: Dispatch>(
        &self,
        axles: usize,
        (i, j): (usize, usize),
        phase: BayPhase,
        dispatch: D,
    ) -> (f64, f64) {
        let m = j + axles - 1 - i;
        let q0 = self.model.axles[j].static_load;
        let history = &self.histories[j];
        match &self.blend {
            None => self.matrices[m].response_on(phase, history, q0, dispatch),
            Some((low, high, weight)) => {
                let (pl, cl) = low[m].response_on(phase, history, q0, dispatch);
                let (ph, ch) = high[m].response_on(phase, history, q0, dispatch);
                (pl + weight * (ph - pl), cl + weight * (ch - cl))
            }
        }
    }

    /// Advances `n` samples and returns them, one chunk per wheelset (leading first).
    pub fn advance(&mut self, n: usize) -> Result<Vec<Chunk>, EngineError> {
        self.advance_steps(n, true)
    }

    /// Every step through the general loop (the reference of the constant-speed loops).
    #[cfg(test)]
    fn advance_general(&mut self, n: usize) -> Result<Vec<Chunk>, EngineError> {
        self.advance_steps(n, false)
    }

    /// `n` steps; with `constant_speed_loops`, the steps at constant speed go through
    /// [`Self::advance_one_wheelset`] or [`Self::advance_wheelsets`].
    fn advance_steps(
        &mut self,
        n: usize,
        constant_speed_loops: bool,
    ) -> Result<Vec<Chunk>, EngineError> {
        let dt = self.model.time_step();
        let axles = self.model.axles.len();
        let mut chunks: Vec<ChunkWriter> = (0..axles)
            .map(|_| ChunkWriter::new(self.index + 1, 1.0 / dt, n))
            .collect();
        let mut buffers = std::mem::replace(&mut self.buffers, StepBuffers::new(0));
        let steps = self.advance_steps_with(n, constant_speed_loops, &mut chunks, &mut buffers);
        self.buffers = buffers;
        steps?;
        Ok(chunks.into_iter().map(ChunkWriter::finish).collect())
    }

    /// The steps of [`Self::advance_steps`] into `chunks`, with the solver's scratch lent.
    fn advance_steps_with(
        &mut self,
        n: usize,
        constant_speed_loops: bool,
        chunks: &mut [ChunkWriter],
        buffers: &mut StepBuffers,
    ) -> Result<(), EngineError> {
        for done in 0..n {
            // At constant speed the speed stays (only `set_target_speed` moves the target).
            if constant_speed_loops && self.kinematics.target == self.kinematics.speed {
                self.update_matrices()?;
                match chunks.len() {
                    // (A wheelset with a frame: the general loop, as a bogie's.)
                    1 if !self.vehicle.has_frame() => {
                        self.advance_one_wheelset(n - done, &mut chunks[0], buffers)?
                    }
                    2 => self.advance_wheelsets::<2>(n - done, chunks, buffers)?,
                    _ => self.advance_wheelsets::<0>(n - done, chunks, buffers)?,
                }
                break;
            }
            self.step(chunks, buffers)?;
        }
        Ok(())
    }

    /// One step of any number of wheelsets, at any speed (steps 1-5 of the module's list).
    fn step(&mut self, chunks: &mut [ChunkWriter], b: &mut StepBuffers) -> Result<(), EngineError> {
        let ds = self.kinematics.step();
        self.update_matrices()?;
        self.roll_one(ds, &mut b.ahead, RunTime);
        self.roll_into(&b.ahead, 1, chunks);
        self.solve_step::<0, _>(0, chunks, b, RunTime)
    }

    /// The block ahead as the one step to the vehicle's position now, each wheel's input
    /// rolled by [`ContactInput::advance`] (a step of the general loop, or one during a fade).
    #[inline(always)]
    fn roll_one<D: Dispatch>(&mut self, ds: f64, ahead: &mut Ahead, dispatch: D) {
        let x0 = self.kinematics.position;
        ahead.positions[0] = x0;
        ahead.steady = false;
        for (i, input) in self.inputs.iter_mut().enumerate() {
            let x = x0 - self.model.lag(i);
            ahead.rolls[i][0] = input.advance(ds, x);
            // Every matrix of the grid resolves the bay the same way: once per wheel.
            ahead.phases[i][0] = self.matrices[0].bay_phase_on(x, dispatch);
        }
    }

    /// The next `k <= n` steps of `ds` each (constant speed) into the block ahead: up to
    /// [`AHEAD`] where every wheel's input is steady (the positions, rolls and bay phases in
    /// loops of their own), else one by [`Self::roll_one`]. Returns k; the steps' positions
    /// are the vehicle's to be (`Kinematics::step` at its target speed).
    #[inline(always)]
    fn roll_ahead<D: Dispatch>(&mut self, ds: f64, n: usize, ahead: &mut Ahead, d: D) -> usize {
        if !self.inputs.iter().all(ContactInput::is_steady) {
            self.kinematics.position += ds;
            self.roll_one(ds, ahead, d);
            return 1;
        }
        let k = n.min(AHEAD);
        let mut x0 = self.kinematics.position;
        for position in &mut ahead.positions[..k] {
            x0 += ds;
            *position = x0;
        }
        ahead.steady = true;
        let (positions, matrix) = (&ahead.positions[..k], &self.matrices[0]);
        for (i, input) in self.inputs.iter_mut().enumerate() {
            let lag = self.model.lag(i);
            ahead.marks[i] = input.mark();
            input.roll_ahead(ds, positions, lag, &mut ahead.rolls[i][..k], d);
            matrix.bay_phases_on(positions, lag, &mut ahead.phases[i][..k], d);
        }
        k
    }

    /// After step `at` of a block ahead failed: each wheel's input back to where it stood
    /// after that step, as if it had been rolled step by step.
    #[cold]
    fn unroll(&mut self, ds: f64, at: usize, ahead: &Ahead) {
        if !ahead.steady {
            return;
        }
        for (i, input) in self.inputs.iter_mut().enumerate() {
            input.rewind(ahead.marks[i]);
            for &x0 in &ahead.positions[..=at] {
                input.advance(ds, x0 - self.model.lag(i));
            }
        }
    }

    /// The step loop of several wheelsets at constant speed (a bogie between speed
    /// commands): [`Self::step`] without the speed ramp and the matrices' renewal, so the
    /// same bits (unit test `constant_speed_loops_equal_the_general_step`). `AXLES` is the
    /// number of wheelsets when it is known at compile time (a bogie: 2, its loops unrolled),
    /// 0 for any.
    fn advance_wheelsets<const AXLES: usize>(
        &mut self,
        n: usize,
        chunks: &mut [ChunkWriter],
        b: &mut StepBuffers,
    ) -> Result<(), EngineError> {
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(avx512) = Avx512::selected() {
                // SAFETY: an `Avx512` exists only where the CPU has AVX-512F, AVX2 and FMA.
                return unsafe { self.advance_wheelsets_avx512::<AXLES>(n, chunks, b, avx512) };
            }
            if let Some(avx2) = Avx2::selected() {
                // SAFETY: an `Avx2` exists only where the CPU has AVX2 and FMA.
                return unsafe { self.advance_wheelsets_avx2::<AXLES>(n, chunks, b, avx2) };
            }
        }
        self.wheelsets_steps::<AXLES, _>(n, chunks, b, RunTime)
    }

    /// [`Self::wheelsets_steps`] compiled with AVX-512F, AVX2 and FMA (see
    /// [`Self::advance_one_wheelset_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn advance_wheelsets_avx512<const AXLES: usize>(
        &mut self,
        n: usize,
        chunks: &mut [ChunkWriter],
        b: &mut StepBuffers,
        avx512: Avx512,
    ) -> Result<(), EngineError> {
        self.wheelsets_steps::<AXLES, _>(n, chunks, b, avx512)
    }

    /// [`Self::wheelsets_steps`] compiled with AVX2 and FMA (see
    /// [`Self::advance_one_wheelset_avx2`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn advance_wheelsets_avx2<const AXLES: usize>(
        &mut self,
        n: usize,
        chunks: &mut [ChunkWriter],
        b: &mut StepBuffers,
        avx2: Avx2,
    ) -> Result<(), EngineError> {
        self.wheelsets_steps::<AXLES, _>(n, chunks, b, avx2)
    }

    /// The loop of [`Self::advance_wheelsets`], its SIMD code reached through `dispatch`.
    #[inline(always)]
    fn wheelsets_steps<const AXLES: usize, D: Dispatch>(
        &mut self,
        n: usize,
        chunks: &mut [ChunkWriter],
        b: &mut StepBuffers,
        dispatch: D,
    ) -> Result<(), EngineError> {
        // Kinematics::step at its target speed.
        let v = self.kinematics.speed;
        let ds = 0.5 * (v + v) * self.kinematics.dt;
        let matrices = Arc::clone(&self.matrices);
        let own = self.model.axles.len() - 1;
        let apart = matrices
            .iter()
            .enumerate()
            .all(|(m, matrix)| m == own || !matrix.acts_within_step());
        let read = |m: &GreensMatrix| self.histories.iter().all(|h| m.reads(h));
        assert!(matrices.iter().all(read), "{LAYOUTS}");
        // Two wheelsets: whether wheel j's history is read once for its own response (the
        // middle matrix) and the other wheel's (matrix 2 j; see `solve_step_apart`).
        let fused: [bool; 2] = if matrices.len() == 3 {
            std::array::from_fn(|j| matrices[1].fuses_with(&matrices[2 * j]))
        } else {
            [false; 2]
        };
        let mut done = 0;
        while done < n {
            let k = self.roll_ahead(ds, (n - done).min(chunks[0].room()), &mut b.ahead, dispatch);
            self.roll_into(&b.ahead, k, chunks);
            for at in 0..k {
                self.kinematics.position = b.ahead.positions[at];
                let step = if apart {
                    self.solve_step_apart::<AXLES, _>(&matrices, fused, at, chunks, b, dispatch)
                } else {
                    self.solve_step::<AXLES, _>(at, chunks, b, dispatch)
                };
                if let Err(e) = step {
                    self.unroll(ds, at, &b.ahead);
                    return Err(e);
                }
            }
            done += k;
        }
        Ok(())
    }

    /// Steps 2-5 of the module's list for step `at` of the block ahead, the vehicle having
    /// rolled there with the matrices of its speed in place (`AXLES`: as in
    /// [`Self::advance_wheelsets`]; the SIMD code reached through `dispatch`).
    #[inline(always)]
    fn solve_step<const AXLES: usize, D: Dispatch>(
        &mut self,
        at: usize,
        chunks: &mut [ChunkWriter],
        b: &mut StepBuffers,
        dispatch: D,
    ) -> Result<(), EngineError> {
        debug_assert!(
            AXLES == 0 || AXLES == self.model.axles.len(),
            "a loop compiled for {AXLES} wheelsets on a model of {}",
            self.model.axles.len()
        );
        let axles = if AXLES == 0 {
            self.model.axles.len()
        } else {
            AXLES
        };
        for i in 0..axles {
            let phase = b.ahead.phases[i][at];
            let mut past = 0.0;
            for j in 0..axles {
                let (p, c) = self.response(axles, (i, j), phase, dispatch);
                past += p;
                b.current[i * axles + j] = c;
            }
            b.rail_past[i] = past;
            let stepper = &self.vehicle.steppers[i];
            let alpha = stepper.compliance();
            let q0 = self.model.axles[i].static_load;
            let z_free = self.wheel_offsets[i] + stepper.free_displacement() + alpha * q0;
            let input = b.ahead.rolls[i][at].input;
            b.free[i] = z_free - past + input.wheel + input.rail;
        }
        self.solve_contacts(
            &b.free[..axles],
            &b.current[..axles * axles],
            &mut b.forces[..axles],
        );
        for (w, (a, q)) in b.wheel_forces[..axles]
            .iter_mut()
            .zip(self.model.axles[..axles].iter().zip(&b.forces[..axles]))
        {
            *w = a.static_load - q;
        }
        self.vehicle.advance(&b.wheel_forces[..axles], dispatch);
        for (i, chunk) in chunks[..axles].iter_mut().enumerate() {
            let q = b.forces[i];
            self.histories[i].push(q - self.model.axles[i].static_load);
            let rail = b.rail_past[i]
                + (0..axles)
                    .map(|j| b.current[i * axles + j] * b.forces[j])
                    .sum::<f64>();
            self.record(chunk, i, q, rail)?;
        }
        self.index += 1;
        Ok(())
    }

    /// [`Self::solve_step`] for wheels whose contacts do not act on each other within a step
    /// (no current weight between them: [`Self::solve_contacts`]), at constant speed (the
    /// matrices of the speed, no blend): each wheel's response, contact and sample as one
    /// wheelset's. The Gauss-Seidel sweeps' first sweep is their solution then, and this is
    /// its arithmetic in its order, so the same bits. `fused[j]`: whether wheel j's history is
    /// read once for both its responses, as `GreensMatrix::fuses_with` gives it.
    #[inline(always)]
    fn solve_step_apart<const AXLES: usize, D: Dispatch>(
        &mut self,
        matrices: &MatrixSet,
        fused: [bool; 2],
        at: usize,
        chunks: &mut [ChunkWriter],
        b: &mut StepBuffers,
        dispatch: D,
    ) -> Result<(), EngineError> {
        let axles = if AXLES == 0 {
            self.model.axles.len()
        } else {
            AXLES
        };
        let contact = self.model.contact;
        let (forces, rails) = (&mut b.forces[..axles], &mut b.rail_past[..axles]);
        // Two wheelsets: each history read once for the wheel's own response and the other
        // wheel's (`GreensMatrix::response_pair_on`); `pairs[i][j]` is wheel i's from wheel j.
        let two = axles == 2;
        let mut pairs = [[(0.0, 0.0); 2]; 2];
        if two {
            let phases = [b.ahead.phases[0][at], b.ahead.phases[1][at]];
            for j in 0..2 {
                let other = 1 - j;
                let cross = (&matrices[j + 1 - other], phases[other]);
                let q0 = self.model.axles[j].static_load;
                // SAFETY: `fused` from `fuses_with` (`wheelsets_steps`).
                let (own, from_j) = unsafe {
                    matrices[1].response_pair_read(
                        phases[j],
                        cross,
                        (self.histories[j].read(), self.histories[j].newest()),
                        q0,
                        fused[j],
                        dispatch,
                    )
                };
                pairs[j][j] = own;
                pairs[other][j] = from_j;
            }
        }
        for i in 0..axles {
            let phase = b.ahead.phases[i][at];
            let (mut past, mut current) = (0.0, 0.0);
            for j in 0..axles {
                let (p, c) = if two {
                    pairs[i][j]
                } else {
                    let matrix = &matrices[j + axles - 1 - i];
                    let q0 = self.model.axles[j].static_load;
                    let history = &self.histories[j];
                    matrix.response_read(phase, (history.read(), history.newest()), q0, dispatch)
                };
                past += p;
                if j == i {
                    current = c;
                }
            }
            let stepper = &self.vehicle.steppers[i];
            let alpha = stepper.compliance();
            let q0 = self.model.axles[i].static_load;
            let z_free = self.wheel_offsets[i] + stepper.free_displacement() + alpha * q0;
            let input = b.ahead.rolls[i][at].input;
            let free = z_free - past + input.wheel + input.rail;
            let roots = self.roots[i];
            let (q, d, s) =
                contact.solve_step_from_root(free, alpha + current, predicted_root(&roots));
            forces[i] = q;
            self.deflections[i] = d;
            self.roots[i] = [roots[1], s];
            rails[i] = past + current * q;
        }
        for (w, (a, q)) in b.wheel_forces[..axles]
            .iter_mut()
            .zip(self.model.axles[..axles].iter().zip(forces.iter()))
        {
            *w = a.static_load - q;
        }
        self.vehicle.advance(&b.wheel_forces[..axles], dispatch);
        for (i, chunk) in chunks[..axles].iter_mut().enumerate() {
            let q = forces[i];
            self.histories[i].push(q - self.model.axles[i].static_load);
            self.record(chunk, i, q, rails[i])?;
        }
        self.index += 1;
        Ok(())
    }

    /// The step loop of one wheelset at constant speed (the default case, a dataset's
    /// samples, the node between speed commands): [`Self::step`] without the loops over
    /// wheelsets and matrices, the speed ramp and the Gauss-Seidel sweeps. The same
    /// arithmetic, so the same bits (unit test `constant_speed_loops_equal_the_general_step`),
    /// in another order, which puts as little as can be between one step's force and the
    /// next: the stepper's part that needs only the step's start first
    /// (`WheelsetStepper::prepare_on`), then the contact, then the next step's dot products
    /// (they read the history as it will be once this force is pushed, lag 1 apart:
    /// `ForceHistory::read_next`), and only after them what waits on the force: the
    /// stepper's rest, the push and the record. Reading the response there rather than at
    /// the step's start: -6 %; the stepper's and the push's work after the dot products:
    /// -3.5 % more (not so for a bogie, whose loop got 7 % slower with the response read
    /// within the step before).
    fn advance_one_wheelset(
        &mut self,
        n: usize,
        chunk: &mut ChunkWriter,
        b: &mut StepBuffers,
    ) -> Result<(), EngineError> {
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(avx512) = Avx512::selected() {
                // SAFETY: an `Avx512` exists only where the CPU has AVX-512F, AVX2 and FMA.
                return unsafe { self.advance_one_wheelset_avx512(n, chunk, b, avx512) };
            }
            if let Some(avx2) = Avx2::selected() {
                // SAFETY: an `Avx2` exists only where the CPU has AVX2 and FMA.
                return unsafe { self.advance_one_wheelset_avx2(n, chunk, b, avx2) };
            }
        }
        self.one_wheelset_steps(n, chunk, b, RunTime)
    }

    /// [`Self::one_wheelset_steps`] compiled with AVX-512F, AVX2 and FMA: as
    /// [`Self::advance_one_wheelset_avx2`], with the dot products' AVX-512 kernels.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn advance_one_wheelset_avx512(
        &mut self,
        n: usize,
        chunk: &mut ChunkWriter,
        b: &mut StepBuffers,
        avx512: Avx512,
    ) -> Result<(), EngineError> {
        self.one_wheelset_steps(n, chunk, b, avx512)
    }

    /// [`Self::one_wheelset_steps`] compiled with AVX2 and FMA: the dot products and the modal
    /// stepper inline into the loop, and its scalar arithmetic is VEX-encoded (the same
    /// operations, so the same bits: no fused multiply-adds are formed from Rust's `a * b + c`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn advance_one_wheelset_avx2(
        &mut self,
        n: usize,
        chunk: &mut ChunkWriter,
        b: &mut StepBuffers,
        avx2: Avx2,
    ) -> Result<(), EngineError> {
        self.one_wheelset_steps(n, chunk, b, avx2)
    }

    /// The loop of [`Self::advance_one_wheelset`], its SIMD code reached through `dispatch`.
    #[inline(always)]
    fn one_wheelset_steps<D: Dispatch>(
        &mut self,
        n: usize,
        chunk: &mut ChunkWriter,
        b: &mut StepBuffers,
        dispatch: D,
    ) -> Result<(), EngineError> {
        let matrices = Arc::clone(&self.matrices);
        let matrix = &matrices[0];
        assert!(matrix.reads(&self.histories[0]), "{LAYOUTS}");
        // Its stepper alone: a frame is stepped by `Vehicle::advance` (the general loops).
        assert!(
            !self.vehicle.has_frame(),
            "the one-wheelset loop of a vehicle with a frame"
        );
        let q0 = self.model.axles[0].static_load;
        let offset = self.wheel_offsets[0];
        let contact = self.model.contact;
        // Kinematics::step at its target speed.
        let v = self.kinematics.speed;
        let ds = 0.5 * (v + v) * self.kinematics.dt;
        let ahead = &mut *b.ahead;
        let mut done = 0;
        while done < n {
            let k = self.roll_ahead(ds, (n - done).min(chunk.room()), ahead, dispatch);
            self.roll_into(ahead, k, std::slice::from_mut(chunk));
            let steps = ahead.positions[..k].iter().zip(&ahead.rolls[0][..k]);
            let phases = &ahead.phases[0][..k];
            let history = &self.histories[0];
            let mut response =
                matrix.response_read(phases[0], (history.read(), history.newest()), q0, dispatch);
            for (at, (&x, &roll)) in steps.enumerate() {
                self.kinematics.position = x;
                let (past, current) = response;
                // What the stepper's step needs of the state at its start alone, first.
                let free_state = self.vehicle.steppers[0].prepare_on(dispatch);
                let stepper = &self.vehicle.steppers[0];
                let alpha = stepper.compliance();
                let z_free = offset + stepper.free_displacement() + alpha * q0;
                let free = z_free - past + roll.input.wheel + roll.input.rail;
                let roots = self.roots[0];
                let (q, d, s) =
                    contact.solve_step_from_root(free, alpha + current, predicted_root(&roots));
                self.deflections[0] = d;
                self.roots[0] = [roots[1], s];
                let history = &mut self.histories[0];
                if let Some(&next) = phases.get(at + 1) {
                    response = matrix
                        .dots_read(next, history.read_next(), dispatch)
                        .response(q - q0, q0);
                }
                self.vehicle.steppers[0].advance_prepared_on(free_state, q0 - q, dispatch);
                history.push(q - q0);
                if let Err(e) = self.record(chunk, 0, q, past + current * q) {
                    self.unroll(ds, at, ahead);
                    return Err(e);
                }
                self.index += 1;
            }
            done += k;
        }
        Ok(())
    }

    /// Each wheelset's kinematic channels of the `k` steps ahead into its chunk, before they
    /// are solved ([`ChunkWriter::roll_into`]; `k` within the chunks' room).
    #[inline(always)]
    fn roll_into(&self, ahead: &Ahead, k: usize, chunks: &mut [ChunkWriter]) {
        let speed = self.kinematics.speed;
        for (i, chunk) in chunks.iter_mut().enumerate() {
            let lag = self.model.lag(i);
            let rolled = ahead.positions[..k].iter().zip(&ahead.rolls[i][..k]);
            for (at, (&x0, roll)) in rolled.enumerate() {
                chunk.roll_into(at, x0 - lag, speed, roll);
            }
        }
    }

    /// Completes wheelset `i`'s sample of the step just solved in its chunk (its kinematic
    /// channels written by [`Self::roll_into`]), or stops the run if the force, the rail
    /// displacement or the axle-box acceleration is not finite.
    #[inline(always)]
    fn record(
        &self,
        chunk: &mut ChunkWriter,
        i: usize,
        force: f64,
        rail: f64,
    ) -> Result<(), EngineError> {
        let s = &self.vehicle.steppers[i];
        let offset = self.wheel_offsets[i];
        let acceleration = s.axle_box_acceleration();
        // One test per step: the sum of finite values is finite (a sum that overflows,
        // values near 1e308 that no physical run reaches, is reported as the force).
        if !(force + rail + acceleration).is_finite() {
            let (_, what) = [
                (force, "the contact force"),
                (rail, "the rail displacement"),
                (acceleration, "the axle-box acceleration"),
            ]
            .into_iter()
            .find(|(value, _)| !value.is_finite())
            .unwrap_or((force, "the contact force"));
            return Err(EngineError::NonFinite {
                time: (self.index + 1) as f64 * self.model.time_step(),
                wheelset: i + 1,
                what,
            });
        }
        chunk.push_solved(Solved {
            force,
            wheel: offset + s.wheel_displacement(),
            rail,
            deflection: self.deflections[i],
            axle_box: [
                offset + s.axle_box_displacement(),
                s.axle_box_velocity(),
                acceleration,
            ],
        });
        Ok(())
    }

    /// The contact forces of the step: each wheel's deflection is `free_i - sum_j C_ij Q_j`
    /// (C_ii includes the wheel's own compliance) and Q_i follows eq 15.
    #[inline(always)]
    fn solve_contacts(&mut self, free: &[f64], current: &[f64], forces: &mut [f64]) {
        let n = free.len();
        let contact = self.model.contact;
        if n == 1 {
            let (q, d, s) = contact.solve_step_from_root(
                free[0],
                self.vehicle.steppers[0].compliance() + current[0],
                predicted_root(&self.roots[0]),
            );
            forces[0] = q;
            self.deflections[0] = d;
            self.roots[0] = [self.roots[0][1], s];
            return;
        }
        // What each wheel's solve last saw: a wheel whose input moved so little that its
        // force could not move by the sweeps' tolerance keeps its solution (dQ/d input is
        // below 1 / compliance); uncoupled wheels come out exactly as they would alone.
        let tolerance = 1e-9 * self.model.axles[0].static_load;
        let steppers = &self.vehicle.steppers[..n];
        let (seen, roots) = (&mut self.seen[..n], &mut self.sweep_roots[..n]);
        let (deflections, forces) = (&mut self.deflections[..n], &mut forces[..n]);
        let (free, current) = (&free[..n], &current[..n * n]);
        for (root, history) in roots.iter_mut().zip(&self.roots) {
            *root = predicted_root(history);
        }
        // Wheels further apart than two steps' travel of the rail's fastest wave have no
        // current weight on each other (`RailGreenGrid::greens_matrix`): then the first sweep
        // is the solution.
        let coupled = (0..n * n).any(|k| k % (n + 1) != 0 && current[k] != 0.0);
        for sweep in 0..MAX_SWEEPS {
            let mut change: f64 = 0.0;
            for i in 0..n {
                let row = &current[i * n..i * n + n];
                // In the order and from the -0.0 of `Iterator::sum`.
                let mut coupled = -0.0;
                for j in (0..n).filter(|&j| j != i) {
                    coupled += row[j] * forces[j];
                }
                let input = free[i] - coupled;
                let compliance = steppers[i].compliance() + row[i];
                // The first sweep solves every wheel.
                if sweep > 0 && (input - seen[i]).abs() <= tolerance * compliance {
                    continue;
                }
                seen[i] = input;
                let (q, d, s) = contact.solve_step_from_root(input, compliance, roots[i]);
                change = change.max((q - forces[i]).abs());
                forces[i] = q;
                deflections[i] = d;
                roots[i] = s;
            }
            if !coupled || (sweep > 0 && change <= tolerance) {
                break;
            }
        }
        for (history, &root) in self.roots.iter_mut().zip(roots.iter()) {
            *history = [history[1], root];
        }
    }
}

/// A wheel's first guess of the contact solve: its root extrapolated linearly from the last
/// two steps (near enough for the solve's one step at every step of the default case and at
/// ~95 % of them under ISO 3095 roughness with a flat and joints; see
/// `HertzContact::solve_step_from_root`).
fn predicted_root(&[older, last]: &[f64; 2]) -> f64 {
    if older > 0.0 && last > 0.0 {
        2.0 * last - older
    } else {
        last
    }
}

/// Scratch of the general step, one entry per wheelset (`current`: one per pair), kept by
/// the solver: `forces` holds the last step's forces, where the next step's Gauss-Seidel
/// sweeps start (the static loads at equilibrium), so that a run's samples do not depend on
/// the chunks it is advanced in.
struct StepBuffers {
    free: Vec<f64>,
    rail_past: Vec<f64>,
    current: Vec<f64>,
    forces: Vec<f64>,
    wheel_forces: Vec<f64>,
    ahead: Box<Ahead>,
}

impl StepBuffers {
    fn new(axles: usize) -> Self {
        Self {
            free: vec![0.0; axles],
            rail_past: vec![0.0; axles],
            current: vec![0.0; axles * axles],
            forces: vec![0.0; axles],
            wheel_forces: vec![0.0; axles],
            ahead: Box::new(Ahead {
                positions: [0.0; AHEAD],
                rolls: vec![[Roll::default(); AHEAD]; axles],
                phases: vec![[BayPhase::default(); AHEAD]; axles],
                marks: vec![RollMark::default(); axles],
                steady: false,
            }),
        }
    }
}

/// Steps worked out ahead at constant speed, at most [`AHEAD`]: a step's positions, wheel
/// rolls and bay phases follow from the kinematics alone (no force enters), so they are made
/// a block at a time in tight loops of their own and the step's loop only reads them.
struct Ahead {
    /// The vehicle's position after each step [m].
    positions: [f64; AHEAD],
    /// Per wheelset: its roll and its place in the sleeper bay at each step.
    rolls: Vec<[Roll; AHEAD]>,
    phases: Vec<[BayPhase; AHEAD]>,
    /// Per wheelset: where its input stood before a steady block.
    marks: Vec<RollMark>,
    /// Whether the block was rolled ahead (the marks hold), not step by step.
    steady: bool,
}

/// Steps in a block ahead.
const AHEAD: usize = 64;

/// The matrices of one speed for every distance between two of the model's wheels (shared
/// with the other solvers on the grid that asked for them lately).
fn build_set(
    grid: &RailGreenGrid,
    model: &Model,
    speed: f64,
) -> Result<Arc<MatrixSet>, EngineError> {
    let n = model.axles.len() as i64;
    let offsets: Vec<f64> = ((1 - n)..n).map(|d| d as f64 * model.spacing).collect();
    Ok(grid.matrix_set(speed, &offsets)?)
}

fn speed_key(speed: f64) -> i64 {
    (speed / SPEED_QUANTUM).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{excitation_from_config, Config};
    use crate::excitation::{Flat, FlatShape, RailDefect, RailDefectKind};

    /// The constant-speed loops take the general step's arithmetic in the same order, so every
    /// channel of every sample has the same bits: a polygon with a flat and a dipped joint
    /// where the loops run (every table of the contact input in use); one wheelset elastic
    /// and rigid, two on a bogie frame, three on the rail alone (the loops' contacts solved
    /// apart: `solve_step_apart`), two 0.3 m apart (coupled within a step: the Gauss-Seidel
    /// sweeps in the loops too); advanced in chunks of uneven
    /// length (the channels are gathered in blocks of 64), after a speed ramp. Where AVX2 is
    /// the selected path the loops are their AVX2-compiled copies and the general step goes
    /// through the run-time dispatch, so this also pins the one to the other.
    #[test]
    fn constant_speed_loops_equal_the_general_step() {
        let mut config = Config::paper_default();
        config.vehicle.bogie.enabled = true;
        let mut excitation = excitation_from_config(&config, None, None).unwrap();
        excitation.wheel.flats.push(Flat {
            length: 0.04,
            depth: 0.5e-3,
            start: 0.3,
            shape: FlatShape::Rounded,
        });
        excitation.rail.defects.push(RailDefect {
            kind: RailDefectKind::Joint,
            position: 7.0,
            depth: 1e-3,
            length: 0.4,
        });
        let framed = Model::from_config(&config);
        assert!(framed.bogie.is_some());
        let elastic = Model {
            bogie: None,
            ..framed.clone()
        };
        // One grid reaching the 5 m between the first and the third wheelset serves all.
        let reach = elastic.clone().with_wheelsets(3, 2.5).numerics;
        let grid = Arc::new(RailGreenGrid::build(&elastic.track, reach).unwrap());
        for model in [
            elastic.clone(),
            elastic.clone().with_rigid_wheelset(),
            // One wheelset under a frame (a model the configuration does not make): the
            // loop of several wheelsets, the one-wheelset loop stepping no frame.
            framed.clone(),
            framed.with_wheelsets(2, 2.5),
            elastic.clone().with_wheelsets(3, 2.5),
            // Within a step's reach of each other: the Gauss-Seidel sweeps in every loop.
            elastic.with_wheelsets(2, 0.3),
        ] {
            let axles = model.axles.len();
            let solver = || solver_on(&model, &grid, &excitation, 55.0);
            let (mut fast, mut general) = (solver(), solver());
            // 0.1 s of ramp at 1 m/s^2 (config/default.toml), then constant speed.
            fast.set_target_speed(55.1).unwrap();
            general.set_target_speed(55.1).unwrap();
            for n in [1, 63, 64, 1000, 130, 2500] {
                let (a, b) = (
                    fast.advance(n).unwrap(),
                    general.advance_general(n).unwrap(),
                );
                assert_eq!(a.len(), axles);
                assert_eq!(a[0].len(), n);
                assert_same_bits(&a, &b, &format!("{axles} wheelsets, chunk of {n}"));
            }
            // The last chunk ran at the target speed, through a constant-speed loop.
            assert_eq!(fast.kinematics.speed, fast.kinematics.target);
        }
    }

    /// The test above on every SIMD path the CPU has, each forced (`WHEELRAIL_SIMD`, read
    /// once per process) in a run of this test binary of its own: each path's loop copy
    /// (AVX-512's, AVX2's, the run-time calls on the portable kernels) against the general
    /// step on the same path.
    #[test]
    fn constant_speed_loops_equal_the_general_step_on_every_path() {
        if std::env::var_os("WHEELRAIL_SIMD").is_some() {
            return; // a forced run: the test above is its check
        }
        let name = "engine::greens::tests::constant_speed_loops_equal_the_general_step";
        for path in crate::kernel::available() {
            let out = std::process::Command::new(std::env::current_exe().unwrap())
                .args([name, "--exact", "--test-threads=1"])
                .env("WHEELRAIL_SIMD", path.name())
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success() && text.contains("1 passed"),
                "{}: {text}{}",
                path.name(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }

    /// A step that diverges in a block rolled ahead stops the run with the wheel's input
    /// where it would stand had it been rolled step by step: a `reset` goes on from the
    /// failed step's rolled angle and rail defects as after a run that had stopped there.
    #[test]
    fn a_diverged_step_leaves_the_input_at_that_step() {
        let config = Config::paper_default();
        let mut excitation = excitation_from_config(&config, None, None).unwrap();
        excitation.rail.defects.push(RailDefect {
            kind: RailDefectKind::Joint,
            position: 0.8,
            depth: 0.5e-3,
            length: 0.4,
        });
        let model = Model::from_config(&config);
        let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
        let solver = || solver_on(&model, &grid, &excitation, 62.0);
        let (mut failing, mut stopped) = (solver(), solver());
        // Past the joint's end (1.2 m at 3.1 mm per step), so its table is passed over.
        failing.advance(500).unwrap();
        stopped.advance(501).unwrap();
        assert!(failing.inputs[0].is_steady());
        failing.wheel_offsets[0] = f64::NAN;
        let error = failing.advance(100).unwrap_err();
        assert!(
            matches!(error, EngineError::NonFinite { time, .. } if time == 501.0 * 5e-5),
            "{error}"
        );
        let angle = |s: &GreensMatrixSolver| s.inputs[0].rolled_angle().to_bits();
        assert_eq!(angle(&failing), angle(&stopped));
        assert_eq!(
            failing.kinematics.position.to_bits(),
            stopped.kinematics.position.to_bits()
        );
        failing.reset().unwrap();
        stopped.reset().unwrap();
        // The failed step was not counted: the clocks differ by it, nothing else.
        let (a, b) = (failing.advance(300).unwrap(), stopped.advance(300).unwrap());
        assert_eq!(a[0].first_index + 1, b[0].first_index);
        for name in Chunk::CHANNELS.iter().filter(|&&name| name != "time_s") {
            let bits = |c: &Chunk| -> Vec<u64> {
                c.channel(name)
                    .unwrap()
                    .into_iter()
                    .map(f64::to_bits)
                    .collect()
            };
            assert_eq!(bits(&a[0]), bits(&b[0]), "{name} after the reset");
        }
    }

    /// A run's samples do not depend on the chunks it is advanced in (the node's chunks, a
    /// stream's blocks): a bogie, whose Gauss-Seidel sweeps start from the last step's forces,
    /// and one wheelset in chunks across the writer's blocks of 64 samples, whose kinematic
    /// channels are written a block of steps ahead (`ChunkWriter::roll_into`).
    #[test]
    fn samples_do_not_depend_on_the_chunks() {
        let config = Config::paper_default();
        let excitation = excitation_from_config(&config, None, None).unwrap();
        for (wheelsets, parts) in [(2, vec![1, 999, 2000]), (1, vec![1, 63, 65, 64, 7, 2800])] {
            let model = Model::from_config(&config).with_wheelsets(wheelsets, 2.5);
            let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
            let solver = || solver_on(&model, &grid, &excitation, 62.0);
            let whole = solver().advance(parts.iter().sum()).unwrap();
            let mut chunked = solver();
            let parts: Vec<Vec<Chunk>> = parts
                .into_iter()
                .map(|n| chunked.advance(n).unwrap())
                .collect();
            assert_joined_equal(&whole, &parts);
        }
    }

    /// Each wheelset's channels of `parts`, joined, are those of `whole`, to the bit.
    fn assert_joined_equal(whole: &[Chunk], parts: &[Vec<Chunk>]) {
        for (k, whole) in whole.iter().enumerate() {
            let mut joined = Vec::new();
            for name in Chunk::CHANNELS {
                let all: Vec<f64> = parts
                    .iter()
                    .flat_map(|p| p[k].channel(name).unwrap())
                    .collect();
                joined.push((name, all));
            }
            for (name, all) in joined {
                let one = whole.channel(name).unwrap();
                assert_eq!(all.len(), one.len());
                let differs = all
                    .iter()
                    .zip(&one)
                    .position(|(p, q)| p.to_bits() != q.to_bits());
                assert_eq!(
                    differs, None,
                    "wheelset {k}, {name}: first sample that differs"
                );
            }
        }
    }

    /// Solvers on one grid at one speed share their matrices (a dataset's samples at one
    /// speed build them once); a solver on a clone of the grid builds its own, and its run
    /// has the same bits: a bogie, whose set holds three matrices. Another speed is another
    /// set.
    #[test]
    fn solvers_at_one_speed_share_their_matrices() {
        let config = Config::paper_default();
        let excitation = excitation_from_config(&config, None, None).unwrap();
        let mut model = Model::from_config(&config).with_wheelsets(2, 2.5);
        model.numerics.memory = 0.02;
        let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
        let first = solver_on(&model, &grid, &excitation, 62.0);
        let second = solver_on(&model, &grid, &excitation, 62.0);
        assert!(Arc::ptr_eq(&first.matrices, &second.matrices));
        assert_eq!(first.matrices.len(), 3);
        let other = solver_on(&model, &grid, &excitation, 61.0);
        assert!(!Arc::ptr_eq(&first.matrices, &other.matrices));
        let mut fresh = solver_on(&model, &Arc::new((*grid).clone()), &excitation, 62.0);
        assert!(!Arc::ptr_eq(&first.matrices, &fresh.matrices));
        let mut shared = second;
        assert_same_bits(
            &shared.advance(2000).unwrap(),
            &fresh.advance(2000).unwrap(),
            "shared against built",
        );
    }

    /// A solver of `model` on the shared `grid` at `speed`, `excitation` on every wheelset.
    fn solver_on(
        model: &Model,
        grid: &Arc<RailGreenGrid>,
        excitation: &Excitation,
        speed: f64,
    ) -> GreensMatrixSolver {
        let excitations = std::slice::from_ref(excitation);
        GreensMatrixSolver::with_grid(model.clone(), grid.clone(), excitations, speed).unwrap()
    }

    /// Every channel of every wheelset's chunk the same, to the bit.
    fn assert_same_bits(a: &[Chunk], b: &[Chunk], what: &str) {
        for (k, (a, b)) in a.iter().zip(b).enumerate() {
            for name in Chunk::CHANNELS {
                let (x, y) = (a.channel(name).unwrap(), b.channel(name).unwrap());
                let differs = x
                    .iter()
                    .zip(&y)
                    .position(|(p, q)| p.to_bits() != q.to_bits());
                assert_eq!(
                    differs, None,
                    "{what}, wheelset {k}, {name}: first sample that differs"
                );
            }
        }
    }
}
