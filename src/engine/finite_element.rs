//! The independent oracle: the same wheelset and track, integrated directly in time without
//! Green's functions. The rail is a finite FE model ([`crate::track::fe::FiniteTrack`]) with
//! every support DOF, long enough for the whole run plus a margin at each end where the
//! damped track forgets its free ends; it is stepped with Newmark's average-acceleration rule
//! (unconditionally stable, second order). The contact force is applied through the element
//! shape functions at the moving contact point and solved implicitly with the same scalar
//! Hertz iteration: per step, one band solve for the load history and one for the unit force
//! at the contact point.

use super::{check_speed, Chunk, EngineError, Model, Rolling, Sample};
use crate::banded::{BandLdl, SymmetricBand};
use crate::excitation::{Excitation, RailIrregularity, WheelDefects};
use crate::track::fe::{FiniteTrack, FiniteTrackError, RailPoint};
use crate::wheelset::WheelsetStepper;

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

/// The direct FE time integration.
pub struct FiniteElementSolver {
    model: Model,
    rail: FiniteTrack,
    effective: BandLdl<f64>,
    start: f64,
    u: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    work: Vec<f64>,
    rhs: Vec<f64>,
    unit: Vec<f64>,
    rolling: Rolling,
    wheelset: WheelsetStepper,
    wheel_offset: f64,
    deflection: f64,
    index: u64,
}

const BETA: f64 = 0.25;
const GAMMA: f64 = 0.5;

fn dot_point(p: &RailPoint, x: &[f64]) -> f64 {
    (0..4).map(|k| p.shape[k] * x[p.dofs[k]]).sum()
}

impl FiniteElementSolver {
    /// A rail long enough for `travel` metres of running at `speed` (and any later speed up to
    /// that distance).
    pub fn new(
        model: Model,
        excitation: Excitation,
        speed: f64,
        travel: f64,
        settings: FiniteElementSettings,
    ) -> Result<Self, EngineError> {
        check_speed(speed, model.numerics.max_speed)?;
        let d = model.track.spacing;
        let dt = model.time_step();
        let preroll = model.preroll_samples(speed);
        let preroll_travel = speed * dt * preroll as f64;
        let bays = ((travel + preroll_travel) / d).ceil() as usize + 2 * settings.margin_bays + 1;
        let rail = FiniteTrack::new(&model.track, bays, settings.elements_per_bay)?;
        let n = rail.dofs();
        let bw = 8;
        let mut eff = SymmetricBand::<f64>::zeros(n, bw);
        let (c0, c1) = (1.0 / (BETA * dt * dt), GAMMA / (BETA * dt));
        for i in 0..n {
            for j in i.saturating_sub(bw)..=i {
                let value = rail.stiffness.get(i, j)
                    + c1 * rail.damping.get(i, j)
                    + c0 * rail.mass.get(i, j);
                if value != 0.0 {
                    eff.add(i, j, value);
                }
            }
        }
        let effective = eff.factor().map_err(FiniteTrackError::from)?;
        // x = 0 of the run (a support) lies the pre-roll's travel after the margin.
        let start = (settings.margin_bays as f64 + (preroll_travel / d).ceil()) * d;
        // Static equilibrium under Q0 where the pre-roll begins.
        let q0 = model.static_load;
        let point = rail.rail_point(start - preroll_travel)?;
        let mut u = vec![0.0; n];
        for k in 0..4 {
            u[point.dofs[k]] += point.shape[k] * q0;
        }
        rail.stiffness
            .factor()
            .map_err(FiniteTrackError::from)?
            .solve_in_place(&mut u);
        let static_deflection = model.contact.deflection(q0);
        let wheel_offset = static_deflection + dot_point(&point, &u);
        let mut solver = Self {
            wheelset: WheelsetStepper::new(&model.wheelset, dt),
            rolling: Rolling::new(&model, &excitation, speed, preroll),
            model,
            effective,
            start,
            v: vec![0.0; n],
            a: vec![0.0; n],
            work: vec![0.0; n],
            rhs: vec![0.0; n],
            unit: vec![0.0; n],
            u,
            rail,
            wheel_offset,
            deflection: static_deflection,
            index: 0,
        };
        solver.advance(preroll)?;
        solver.rolling.start_clock();
        solver.index = 0;
        Ok(solver)
    }

    /// Number of DOFs of the rail model.
    pub fn dofs(&self) -> usize {
        self.rail.dofs()
    }

    pub fn set_target_speed(&mut self, speed: f64) -> Result<(), EngineError> {
        check_speed(speed, self.model.numerics.max_speed)?;
        self.rolling.target = speed;
        Ok(())
    }

    /// A new wheel and, if given, a new nominal rolling radius [m] (cross-faded).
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

    /// Advances `n` samples and returns them.
    pub fn advance(&mut self, n: usize) -> Result<Chunk, EngineError> {
        let dt = self.model.time_step();
        let q0 = self.model.static_load;
        let (c0, c1, c2) = (
            1.0 / (BETA * dt * dt),
            GAMMA / (BETA * dt),
            1.0 / (BETA * dt),
        );
        let (c3, c4, c5) = (
            1.0 / (2.0 * BETA) - 1.0,
            GAMMA / BETA - 1.0,
            dt * (GAMMA / (2.0 * BETA) - 1.0),
        );
        let mut chunk = Chunk::with_capacity(self.index + 1, 1.0 / dt, n);
        for _ in 0..n {
            let input = self.rolling.step();
            let x = self.rolling.position;
            let point = self.rail.rail_point(self.start + x)?;
            // Load of the known state: M (c0 u + c2 v + c3 a) + C (c1 u + c4 v + c5 a).
            for i in 0..self.u.len() {
                self.work[i] = c0 * self.u[i] + c2 * self.v[i] + c3 * self.a[i];
            }
            self.rail.mass.mul_vec(&self.work, &mut self.rhs);
            for i in 0..self.u.len() {
                self.work[i] = c1 * self.u[i] + c4 * self.v[i] + c5 * self.a[i];
            }
            self.rail.damping.mul_vec(&self.work, &mut self.unit);
            for i in 0..self.u.len() {
                self.rhs[i] += self.unit[i];
            }
            self.effective.solve_in_place(&mut self.rhs);
            self.unit.iter_mut().for_each(|v| *v = 0.0);
            for k in 0..4 {
                self.unit[point.dofs[k]] += point.shape[k];
            }
            self.effective.solve_in_place(&mut self.unit);
            let w_past = dot_point(&point, &self.rhs);
            let w_now = dot_point(&point, &self.unit);

            let alpha_w = self.wheelset.compliance();
            let z_free = self.wheel_offset + self.wheelset.free_displacement() + alpha_w * q0;
            let (q, deflection) = self.model.contact.solve_step(
                z_free - w_past + input.wheel + input.rail,
                alpha_w + w_now,
                self.deflection,
            );
            self.deflection = deflection.max(0.0);
            self.wheelset.advance(q0 - q);
            for i in 0..self.u.len() {
                let u_new = self.rhs[i] + self.unit[i] * q;
                let a_new = c0 * (u_new - self.u[i]) - c2 * self.v[i] - c3 * self.a[i];
                self.v[i] += dt * ((1.0 - GAMMA) * self.a[i] + GAMMA * a_new);
                self.a[i] = a_new;
                self.u[i] = u_new;
            }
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
