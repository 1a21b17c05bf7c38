//! The independent oracle: the same vehicle and track integrated directly in time, without
//! Green's functions and without the Green's-matrix solver's modal steppers and contact step.
//!
//! - Rail: a finite FE model ([`crate::track::fe::FiniteTrack`]) with every support DOF, long
//!   enough for the whole run plus a margin at each end where the damped track forgets its
//!   free ends.
//! - Vehicle: each wheelset meshed on its own (the half axle of [`crate::wheelset::fe`], 5 cm
//!   elements, its bodies as nodal masses; modal damping zeta on the modes of the model's
//!   band and critical damping above it, through C = M Phi diag(2 zeta_i w_i) Phi^T M; a rigid
//!   wheelset is its half mass), and the bogie frame
//!   with its primary suspensions when there is one, all in one dense system.
//! - The rail stepped with Newmark's average-acceleration rule (unconditionally stable,
//!   second order), the vehicle exactly (see [`VehicleFe`]); the contact forces act through the rail's shape functions at the moving contact
//!   points and are solved together each step by a Newton iteration on the vector of
//!   deflections with the full Jacobian (per step: one band solve for the rail's load history
//!   and one per contact point).

use super::{check_speed, per_axle, Chunk, ChunkWriter, EngineError, Kinematics, Model, Sample};
use crate::banded::{BandLdl, SymmetricBand};
use crate::excitation::{ContactInput, Excitation, RailIrregularity, WheelDefects};
use crate::track::fe::{FiniteTrack, FiniteTrackError, RailPoint};
use crate::wheelset::fe::HalfAxle;
use nalgebra::{DMatrix, DVector};

/// Mesh and extent of the oracle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FiniteElementSettings {
    /// Rail elements per sleeper bay.
    pub elements_per_bay: usize,
    /// Bays of rail before the start and after the end of the run.
    pub margin_bays: usize,
}

impl Default for FiniteElementSettings {
    fn default() -> Self {
        Self {
            // 48: the extremes converge slowly with the mesh (the contact point between nodes
            // misses the shear kink under the load): at 62 m/s the maximum force is 2.4 %,
            // 1.1 % and 0.6 % above the Green's-matrix result with 12, 24 and 48 elements.
            elements_per_bay: 48,
            margin_bays: 30,
        }
    }
}

/// Longest element of the oracle's wheelset meshes [m].
const WHEELSET_ELEMENT: f64 = 0.05;

const BETA: f64 = 0.25;
const GAMMA: f64 = 0.5;

/// Newmark coefficients for the time step.
#[derive(Debug, Clone, Copy)]
struct Newmark {
    c0: f64,
    c1: f64,
    c2: f64,
    c3: f64,
    c4: f64,
    c5: f64,
    dt: f64,
}

impl Newmark {
    fn new(dt: f64) -> Self {
        Self {
            c0: 1.0 / (BETA * dt * dt),
            c1: GAMMA / (BETA * dt),
            c2: 1.0 / (BETA * dt),
            c3: 1.0 / (2.0 * BETA) - 1.0,
            c4: GAMMA / BETA - 1.0,
            c5: dt * (GAMMA / (2.0 * BETA) - 1.0),
            dt,
        }
    }

    /// New acceleration and velocity from the new displacement.
    fn update(&self, u_new: f64, u: &mut f64, v: &mut f64, a: &mut f64) {
        let a_new = self.c0 * (u_new - *u) - self.c2 * *v - self.c3 * *a;
        *v += self.dt * ((1.0 - GAMMA) * *a + GAMMA * a_new);
        *a = a_new;
        *u = u_new;
    }
}

/// The vehicle's dense FE system (every wheelset's half axle and the frame) as a state space
/// x = [u, u'], x' = A x + B F with A = [[0, I], [-M^-1 K, -M^-1 C]] and the wheel forces F
/// (Q0 - Q on each wheel) entering through B = [0; M^-1 e_wheel]. Stepped exactly with the
/// forces linear within the step (the matrix exponential of the system augmented by F and F',
/// Van Loan 1978): x_{n+1} = Phi x_n + G0 F_n + G1 F_{n+1}. An implicit integrator (Newmark)
/// would not do here: its period error at 20 kHz reaches 20 % at the 5 kHz top of the
/// wheelset's modal band, and an impact's axle-box peaks live up there.
struct VehicleFe {
    /// M^-1 K and M^-1 C (the acceleration of a state).
    stiffness_over_mass: DMatrix<f64>,
    damping_over_mass: DMatrix<f64>,
    /// M^-1 e_wheel for each wheel.
    inverse_mass_wheels: DMatrix<f64>,
    phi: DMatrix<f64>,
    g0: DMatrix<f64>,
    g1: DMatrix<f64>,
    wheel_dofs: Vec<usize>,
    axle_box_dofs: Vec<usize>,
    /// [u, u'].
    x: DVector<f64>,
    /// The wheel forces at the last step.
    forces: DVector<f64>,
}

impl VehicleFe {
    fn new(model: &Model, nm: &Newmark) -> Result<Self, EngineError> {
        let mut blocks = Vec::new();
        for axle in &model.axles {
            blocks.push(match &axle.structure {
                Some(ws) => {
                    let half = HalfAxle::new(ws, WHEELSET_ELEMENT);
                    let modes = half
                        .modes()
                        .map_err(|e| EngineError::Wheelsets(e.to_string()))?;
                    // C = M Phi diag(2 zeta_i w_i) Phi^T M: the model's zeta on the modes it
                    // keeps (those of the modal band), critical damping on the mesh's modes
                    // above it, which the model leaves out (they are not a wheelset's modes
                    // any more, and Newmark integrates them with no damping of its own).
                    let zeta = axle.wheelset.damping;
                    let band = axle
                        .wheelset
                        .modes
                        .last()
                        .map_or(0.0, |m| 2.0 * std::f64::consts::PI * m.frequency_hz * 1.01);
                    let mp = &half.mass * &modes.shapes;
                    let diag = DVector::from_iterator(
                        modes.omega_squared.len(),
                        modes.omega_squared.iter().map(|w2| {
                            let w = w2.sqrt();
                            2.0 * if w <= band { zeta } else { 1.0 } * w
                        }),
                    );
                    let damping = &mp * DMatrix::from_diagonal(&diag) * mp.transpose();
                    (
                        half.stiffness,
                        half.mass,
                        damping,
                        half.wheel_dof,
                        half.axle_box_dof,
                    )
                }
                None => {
                    let m = DMatrix::from_element(1, 1, axle.wheelset.half_mass);
                    (DMatrix::zeros(1, 1), m, DMatrix::zeros(1, 1), 0, 0)
                }
            });
        }
        let frame_dofs = if model.bogie.is_some() { 2 } else { 0 };
        let n: usize = blocks.iter().map(|b| b.1.nrows()).sum::<usize>() + frame_dofs;
        let (mut k, mut m, mut c) = (
            DMatrix::zeros(n, n),
            DMatrix::zeros(n, n),
            DMatrix::zeros(n, n),
        );
        let (mut wheel_dofs, mut axle_box_dofs) = (Vec::new(), Vec::new());
        let mut first = 0;
        for (kb, mb, cb, w, ab) in &blocks {
            let size = mb.nrows();
            k.view_mut((first, first), (size, size)).copy_from(kb);
            m.view_mut((first, first), (size, size)).copy_from(mb);
            c.view_mut((first, first), (size, size)).copy_from(cb);
            wheel_dofs.push(first + w);
            axle_box_dofs.push(first + ab);
            first += size;
        }
        if let Some(b) = model.bogie {
            // Frame bounce z and pitch beta; above wheelset i it moves z + l_i beta.
            let (z, beta) = (first, first + 1);
            m[(z, z)] = b.mass;
            m[(beta, beta)] = b.pitch_inertia;
            let centre = 0.5 * model.lag(model.axles.len() - 1);
            for (i, &ab) in axle_box_dofs.iter().enumerate() {
                let l = centre - model.lag(i);
                let combo = [(ab, -1.0), (z, 1.0), (beta, l)];
                for &(p, cp) in &combo {
                    for &(q, cq) in &combo {
                        k[(p, q)] += b.stiffness * cp * cq;
                        c[(p, q)] += b.damping * cp * cq;
                    }
                }
            }
        }
        let m_inv = m.clone().try_inverse().ok_or_else(|| {
            EngineError::Wheelsets("the vehicle's mass matrix is singular".into())
        })?;
        let nw = wheel_dofs.len();
        let mut inverse_mass_wheels = DMatrix::zeros(n, nw);
        for (j, &w) in wheel_dofs.iter().enumerate() {
            inverse_mass_wheels.set_column(j, &m_inv.column(w));
        }
        let (km, cm) = (&m_inv * &k, &m_inv * &c);
        // Augmented state [u, u', F, F']: F' constant over the step.
        let size = 2 * n + 2 * nw;
        let mut aug = DMatrix::zeros(size, size);
        for i in 0..n {
            aug[(i, n + i)] = 1.0;
        }
        aug.view_mut((n, 0), (n, n)).copy_from(&(-&km));
        aug.view_mut((n, n), (n, n)).copy_from(&(-&cm));
        aug.view_mut((n, 2 * n), (n, nw))
            .copy_from(&inverse_mass_wheels);
        for j in 0..nw {
            aug[(2 * n + j, 2 * n + nw + j)] = 1.0;
        }
        let e = (aug * nm.dt).exp();
        let phi = e.view((0, 0), (2 * n, 2 * n)).into_owned();
        let step = e.view((0, 2 * n), (2 * n, nw)).into_owned();
        let ramp = e.view((0, 2 * n + nw), (2 * n, nw)).into_owned() / nm.dt;
        Ok(Self {
            stiffness_over_mass: km,
            damping_over_mass: cm,
            inverse_mass_wheels,
            phi,
            g0: &step - &ramp,
            g1: ramp,
            wheel_dofs,
            axle_box_dofs,
            x: DVector::zeros(2 * n),
            forces: DVector::zeros(nw),
        })
    }

    fn dofs(&self) -> usize {
        self.x.len() / 2
    }

    /// Acceleration of DOF `i` in the current state.
    fn acceleration(&self, i: usize) -> f64 {
        let n = self.dofs();
        let (u, v) = (self.x.rows(0, n), self.x.rows(n, n));
        self.inverse_mass_wheels
            .row(i)
            .dot(&self.forces.transpose())
            - self.stiffness_over_mass.row(i).dot(&u.transpose())
            - self.damping_over_mass.row(i).dot(&v.transpose())
    }
}

/// The direct FE time integration.
pub struct FiniteElementSolver {
    model: Model,
    rail: FiniteTrack,
    effective: BandLdl<f64>,
    /// x = 0 of the run on the finite rail [m].
    start: f64,
    u: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    work: Vec<f64>,
    rhs: Vec<f64>,
    /// The rail's response to a unit force at each contact point.
    units: Vec<Vec<f64>>,
    vehicle: VehicleFe,
    newmark: Newmark,
    kinematics: Kinematics,
    inputs: Vec<ContactInput>,
    wheel_offsets: Vec<f64>,
    deflections: Vec<f64>,
    index: u64,
}

fn dot_point(p: &RailPoint, x: &[f64]) -> f64 {
    (0..4).map(|k| p.shape[k] * x[p.dofs[k]]).sum()
}

impl FiniteElementSolver {
    /// A rail long enough for `travel` metres of running at `speed` (and any later speed up to
    /// that distance). `excitations`: one per wheelset, or one for all.
    pub fn new(
        model: Model,
        excitations: &[Excitation],
        speed: f64,
        travel: f64,
        settings: FiniteElementSettings,
    ) -> Result<Self, EngineError> {
        check_speed(speed, model.numerics.max_speed)?;
        let excitations = per_axle(&model, excitations)?;
        let d = model.track.spacing;
        let dt = model.time_step();
        let nm = Newmark::new(dt);
        let preroll = model.preroll_samples(speed);
        let preroll_travel = speed * dt * preroll as f64;
        let last_lag = model.lag(model.axles.len() - 1);
        let bays = ((travel + preroll_travel + last_lag) / d).ceil() as usize
            + 2 * settings.margin_bays
            + 1;
        let rail = FiniteTrack::new(&model.track, bays, settings.elements_per_bay)?;
        let n = rail.dofs();
        let bw = 8;
        let mut eff = SymmetricBand::<f64>::zeros(n, bw);
        for i in 0..n {
            for j in i.saturating_sub(bw)..=i {
                let value = rail.stiffness.get(i, j)
                    + nm.c1 * rail.damping.get(i, j)
                    + nm.c0 * rail.mass.get(i, j);
                if value != 0.0 {
                    eff.add(i, j, value);
                }
            }
        }
        let effective = eff.factor().map_err(FiniteTrackError::from)?;
        // x = 0 of the run (a support) lies the pre-roll's travel and the last wheelset's lag
        // after the margin.
        let start = (settings.margin_bays as f64 + ((preroll_travel + last_lag) / d).ceil()) * d;
        // Static equilibrium under every Q0 where the pre-roll begins.
        let kinematics = Kinematics::new(&model, speed, preroll);
        let points: Vec<RailPoint> = (0..model.axles.len())
            .map(|i| rail.rail_point(start + kinematics.position - model.lag(i)))
            .collect::<Result<_, _>>()?;
        let mut u = vec![0.0; n];
        for (p, axle) in points.iter().zip(&model.axles) {
            for k in 0..4 {
                u[p.dofs[k]] += p.shape[k] * axle.static_load;
            }
        }
        rail.stiffness
            .factor()
            .map_err(FiniteTrackError::from)?
            .solve_in_place(&mut u);
        let wheel_offsets: Vec<f64> = points
            .iter()
            .zip(&model.axles)
            .map(|(p, axle)| model.contact.deflection(axle.static_load) + dot_point(p, &u))
            .collect();
        let deflections = model
            .axles
            .iter()
            .map(|a| model.contact.deflection(a.static_load))
            .collect();
        let inputs = super::contact_inputs(&model, &excitations, kinematics.position, preroll);
        let mut solver = Self {
            vehicle: VehicleFe::new(&model, &nm)?,
            units: vec![vec![0.0; n]; model.axles.len()],
            newmark: nm,
            kinematics,
            inputs,
            model,
            effective,
            start,
            v: vec![0.0; n],
            a: vec![0.0; n],
            work: vec![0.0; n],
            rhs: vec![0.0; n],
            u,
            rail,
            wheel_offsets,
            deflections,
            index: 0,
        };
        solver.advance(preroll)?;
        solver.kinematics.position = 0.0;
        solver
            .inputs
            .iter_mut()
            .for_each(|i| i.set_rolled_angle(0.0));
        solver.index = 0;
        Ok(solver)
    }

    /// Number of DOFs of the rail model.
    pub fn dofs(&self) -> usize {
        self.rail.dofs()
    }

    pub fn set_target_speed(&mut self, speed: f64) -> Result<(), EngineError> {
        check_speed(speed, self.model.numerics.max_speed)?;
        self.kinematics.target = speed;
        Ok(())
    }

    /// A new wheel for wheelset `k` (0-based) and, if given, a new rolling radius [m].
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

    /// The rail's free response (no current forces) in `rhs` and its response to a unit force
    /// at each contact point in `units`.
    fn rail_step(&mut self, points: &[RailPoint]) {
        let nm = self.newmark;
        let n = self.u.len();
        for i in 0..n {
            self.work[i] = nm.c0 * self.u[i] + nm.c2 * self.v[i] + nm.c3 * self.a[i];
        }
        self.rail.mass.mul_vec(&self.work, &mut self.rhs);
        for i in 0..n {
            self.work[i] = nm.c1 * self.u[i] + nm.c4 * self.v[i] + nm.c5 * self.a[i];
        }
        let unit = &mut self.units[0];
        self.rail.damping.mul_vec(&self.work, unit);
        for (r, u) in self.rhs.iter_mut().zip(unit.iter()) {
            *r += u;
        }
        self.effective.solve_in_place(&mut self.rhs);
        for (unit, p) in self.units.iter_mut().zip(points) {
            unit.iter_mut().for_each(|v| *v = 0.0);
            for k in 0..4 {
                unit[p.dofs[k]] += p.shape[k];
            }
            self.effective.solve_in_place(unit);
        }
    }

    /// Advances `n` samples: one chunk per wheelset, leading first.
    pub fn advance(&mut self, n: usize) -> Result<Vec<Chunk>, EngineError> {
        let nm = self.newmark;
        let axles = self.model.axles.len();
        let mut chunks: Vec<ChunkWriter> = (0..axles)
            .map(|_| ChunkWriter::new(self.index + 1, 1.0 / nm.dt, n))
            .collect();
        let nv = self.vehicle.dofs();
        let static_loads =
            DVector::from_iterator(axles, self.model.axles.iter().map(|a| a.static_load));
        let mut forces = DVector::zeros(axles);
        for _ in 0..n {
            let ds = self.kinematics.step();
            let x0 = self.kinematics.position;
            let mut inputs = Vec::with_capacity(axles);
            for (i, input) in self.inputs.iter_mut().enumerate() {
                inputs.push(input.advance(ds, x0 - self.model.lag(i)));
            }
            let points: Vec<RailPoint> = (0..axles)
                .map(|i| self.rail.rail_point(self.start + x0 - self.model.lag(i)))
                .collect::<Result<_, _>>()?;
            self.rail_step(&points);
            // Vehicle: the state the step would reach with the wheel forces at Q0 - 0; each
            // contact force Q_j takes G1 column j off it.
            let veh = &self.vehicle;
            let x_free = &veh.phi * &veh.x + &veh.g0 * &veh.forces + &veh.g1 * &static_loads;
            // Deflections d = a - C Q: C_ij = wheel i's motion under a unit force on wheel j
            // plus the rail's at i under a unit force at j.
            let mut a = DVector::zeros(axles);
            let mut c = DMatrix::zeros(axles, axles);
            for i in 0..axles {
                let w_free = dot_point(&points[i], &self.rhs);
                let wi = veh.wheel_dofs[i];
                let input = inputs[i].input;
                a[i] = self.wheel_offsets[i] + x_free[wi] - w_free + input.wheel + input.rail;
                for j in 0..axles {
                    c[(i, j)] = veh.g1[(wi, j)] + dot_point(&points[i], &self.units[j]);
                }
            }
            let d = self.solve_contacts(&a, &c, &mut forces);
            // States after the step.
            let veh = &mut self.vehicle;
            veh.x = x_free - &veh.g1 * &forces;
            veh.forces = &static_loads - &forces;
            for i in 0..self.u.len() {
                let mut u_rail = self.rhs[i];
                for (j, unit) in self.units.iter().enumerate() {
                    u_rail += unit[i] * forces[j];
                }
                nm.update(u_rail, &mut self.u[i], &mut self.v[i], &mut self.a[i]);
            }
            self.index += 1;
            let veh = &self.vehicle;
            for (i, chunk) in chunks.iter_mut().enumerate() {
                let ab = veh.axle_box_dofs[i];
                chunk.push(Sample {
                    position: x0 - self.model.lag(i),
                    speed: self.kinematics.speed,
                    force: forces[i],
                    wheel: self.wheel_offsets[i] + veh.x[veh.wheel_dofs[i]],
                    rail: dot_point(&points[i], &self.u),
                    deflection: d[i],
                    axle_box: [
                        self.wheel_offsets[i] + veh.x[ab],
                        veh.x[nv + ab],
                        veh.acceleration(ab),
                    ],
                    roll: inputs[i],
                });
            }
        }
        Ok(chunks.into_iter().map(ChunkWriter::finish).collect())
    }

    /// Solves d = a - C Q(d), Q_i = C_H max(d_i, 0)^1.5, by Newton's method on the vector of
    /// deflections (Jacobian I + C diag(dQ/dd)) from the last step's deflections. Returns d.
    fn solve_contacts(
        &mut self,
        a: &DVector<f64>,
        c: &DMatrix<f64>,
        forces: &mut DVector<f64>,
    ) -> DVector<f64> {
        let n = a.len();
        let h = self.model.contact;
        let mut d = DVector::from_iterator(n, self.deflections.iter().copied());
        let scale = a.amax().max(1e-12);
        for _ in 0..100 {
            let q = d.map(|x| h.force(x));
            let dq = d.map(|x| {
                if x > 0.0 {
                    1.5 * h.constant * x.sqrt()
                } else {
                    0.0
                }
            });
            let residual = &d - a + c * &q;
            if residual.amax() <= 1e-13 * scale {
                break;
            }
            let jacobian = DMatrix::identity(n, n) + c * DMatrix::from_diagonal(&dq);
            let Some(step) = jacobian.lu().solve(&residual) else {
                break;
            };
            d -= step;
        }
        *forces = d.map(|x| h.force(x));
        self.deflections = d.iter().copied().collect();
        d
    }
}
