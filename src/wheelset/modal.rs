//! Modal description of the wheelset at the wheel (eq 18): receptances, Green's functions,
//! and an exact recursive time stepper for the contact solver.
//!
//! A symmetric pair of forces F (each wheel, positive downwards like the displacement) drives
//! the rigid translation with 1/M and each bending mode i with 1/M_i:
//! `z = q_0 + sum_i q_i`, `q_0'' = F/M`, `q_i'' + 2 zeta w_i q_i' + w_i^2 q_i = F/M_i`.
//! The axle box moves as `q_0 + sum_i r_i q_i` with r_i the axle-box ratio of mode i.

use super::SymmetricMode;
use nalgebra::{Matrix2, Matrix4, Vector2};
use num_complex::Complex64;
use std::f64::consts::PI;

/// The wheelset as the contact sees it: half mass, symmetric modes, modal damping.
#[derive(Debug, Clone, PartialEq)]
pub struct ModalWheelset {
    /// M of eq 18: half the wheelset mass [kg].
    pub half_mass: f64,
    /// Symmetric bending modes, ascending.
    pub modes: Vec<SymmetricMode>,
    /// Modal damping ratio zeta_i, the same for every mode [-].
    pub damping: f64,
}

impl ModalWheelset {
    /// A rigid wheelset: the half mass alone.
    pub fn rigid(half_mass: f64) -> Self {
        Self {
            half_mass,
            modes: Vec::new(),
            damping: 0.0,
        }
    }

    fn modal_term(&self, mode: &SymmetricMode, omega: f64) -> Complex64 {
        let wi = 2.0 * PI * mode.frequency_hz;
        1.0 / (mode.modal_mass
            * Complex64::new(wi * wi - omega * omega, 2.0 * self.damping * wi * omega))
    }

    /// Wheel receptance [m/N]: wheel displacement per unit force on each wheel (the Fourier
    /// transform of eq 18). Infinite at omega = 0 (free rigid translation).
    pub fn wheel_receptance(&self, omega: f64) -> Complex64 {
        let rigid = Complex64::new(-1.0 / (self.half_mass * omega * omega), 0.0);
        self.modes
            .iter()
            .fold(rigid, |acc, m| acc + self.modal_term(m, omega))
    }

    /// Axle-box receptance [m/N]: axle-box displacement per unit force on each wheel.
    pub fn axle_box_receptance(&self, omega: f64) -> Complex64 {
        let rigid = Complex64::new(-1.0 / (self.half_mass * omega * omega), 0.0);
        self.modes.iter().fold(rigid, |acc, m| {
            acc + self.modal_term(m, omega) * m.axle_box_ratio
        })
    }

    /// Elastic part of eq 18 for mode i at time t >= 0, per unit impulse.
    fn modal_impulse(&self, mode: &SymmetricMode, t: f64) -> f64 {
        let wi = 2.0 * PI * mode.frequency_hz;
        let wd = wi * (1.0 - self.damping * self.damping).sqrt();
        (-self.damping * wi * t).exp() * (wd * t).sin() / (mode.modal_mass * wd)
    }

    /// h(t) of eq 18: wheel displacement after unit impulses on both wheels at t = 0 [m/(N s)].
    pub fn wheel_green(&self, t: f64) -> f64 {
        if t < 0.0 {
            return 0.0;
        }
        t / self.half_mass
            + self
                .modes
                .iter()
                .map(|m| self.modal_impulse(m, t))
                .sum::<f64>()
    }

    /// The axle-box cross Green's function: axle-box displacement after unit impulses on both
    /// wheels at t = 0 [m/(N s)].
    pub fn axle_box_green(&self, t: f64) -> f64 {
        if t < 0.0 {
            return 0.0;
        }
        t / self.half_mass
            + self
                .modes
                .iter()
                .map(|m| m.axle_box_ratio * self.modal_impulse(m, t))
                .sum::<f64>()
    }

    /// Elastic part of h(t) (eq 18 without the rigid term t/M).
    pub fn wheel_green_elastic(&self, t: f64) -> f64 {
        self.wheel_green(t) - t.max(0.0) / self.half_mass
    }
}

/// One mode (or the rigid translation) stepped exactly over a time step with the force
/// linear within the step: x_{n+1} = Phi x_n + G0 F_n + G1 F_{n+1}, x = [q, q'].
struct ModeFilter {
    phi: Matrix2<f64>,
    g0: Vector2<f64>,
    g1: Vector2<f64>,
    omega: f64,
    zeta: f64,
    mass: f64,
    axle_box_ratio: f64,
}

impl ModeFilter {
    fn new(omega: f64, zeta: f64, mass: f64, axle_box_ratio: f64, dt: f64) -> Self {
        // Augmented state [q, q', F, F'] with F' constant over the step (Van Loan 1978).
        let mut a = Matrix4::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -omega * omega;
        a[(1, 1)] = -2.0 * zeta * omega;
        a[(1, 2)] = 1.0 / mass;
        a[(2, 3)] = 1.0;
        let e = (a * dt).exp();
        let ramp = Vector2::new(e[(0, 3)], e[(1, 3)]) / dt;
        let step = Vector2::new(e[(0, 2)], e[(1, 2)]);
        Self {
            phi: Matrix2::new(e[(0, 0)], e[(0, 1)], e[(1, 0)], e[(1, 1)]),
            g0: step - ramp,
            g1: ramp,
            omega,
            zeta,
            mass,
            axle_box_ratio,
        }
    }
}

/// Exact recursive stepping of the wheelset under the wheel force F = Q0 - Q (eq 19):
/// equivalent to the convolution with h(t) of eq 18 but O(modes) per step. An optional force
/// on the axle boxes (a primary suspension's) drives mode i with its axle-box ratio r_i and
/// is held constant over a step.
///
/// The modes (the rigid translation first) are kept as a structure of arrays, one array per
/// coefficient of their filters, so that each pass over them is a vector loop.
#[derive(Debug, Clone)]
pub struct WheelsetStepper {
    /// The filters' coefficients, [`LANES`] modes per block (the last block padded with
    /// modes whose coefficients are all zero, so they stay at rest and add nothing).
    blocks: Vec<ModeBlock>,
    /// Modal displacements and velocities, in the same blocks.
    state: Vec<ModeState>,
    sums: StateSums,
    weights: ForceWeights,
    force: f64,
    axle_box_force: f64,
    compliance: f64,
}

/// Modes per block: the stepper's sums run in this many independent lanes (one 256-bit
/// vector of f64).
const LANES: usize = 4;

/// The coefficients of [`LANES`] modal filters, field by field; each field one AVX2 vector,
/// on a 32-byte boundary so that no load of it spans two cache lines.
#[derive(Debug, Clone, Copy, Default)]
#[repr(align(32))]
struct ModeBlock {
    /// Phi, row by row: q' = phi_qq q + phi_qv v + ..., v' = phi_vq q + phi_vv v + ...
    phi_qq: [f64; LANES],
    phi_qv: [f64; LANES],
    phi_vq: [f64; LANES],
    phi_vv: [f64; LANES],
    /// G0 and G1: the weights of the force at the start and at the end of the step.
    g0_q: [f64; LANES],
    g0_v: [f64; LANES],
    g1_q: [f64; LANES],
    g1_v: [f64; LANES],
    axle_box_ratio: [f64; LANES],
    /// r omega^2 and r 2 zeta omega of each mode (0 for the rigid translation): the weights of
    /// q and q' in the axle box's restoring sum.
    restoring_q: [f64; LANES],
    restoring_v: [f64; LANES],
    /// Row 0 of Phi applied to Phi, G0 and G1 (`free_q`, `free_v`: Phi's row times its two
    /// columns): the next step's free displacement from the state and forces of this step's
    /// start, without the force at its end (see [`StateSums::free_state`]).
    free_q: [f64; LANES],
    free_v: [f64; LANES],
    free_f0: [f64; LANES],
    free_f1: [f64; LANES],
}

/// The displacements and velocities of a block's [`LANES`] modes, each on a 32-byte boundary
/// (like [`ModeBlock`]'s fields).
#[derive(Debug, Clone, Copy, Default)]
#[repr(align(32))]
struct ModeState {
    q: [f64; LANES],
    v: [f64; LANES],
}

impl WheelsetStepper {
    /// At rest, under zero force, for the time step `dt`.
    pub fn new(model: &ModalWheelset, dt: f64) -> Self {
        // The rigid translation, then the modes.
        let filters: Vec<ModeFilter> =
            std::iter::once(ModeFilter::new(0.0, 0.0, model.half_mass, 1.0, dt))
                .chain(model.modes.iter().map(|m| {
                    ModeFilter::new(
                        2.0 * PI * m.frequency_hz,
                        model.damping,
                        m.modal_mass,
                        m.axle_box_ratio,
                        dt,
                    )
                }))
                .collect();
        let blocks: Vec<ModeBlock> = filters
            .chunks(LANES)
            .map(|chunk| {
                let mut b = ModeBlock::default();
                for (k, f) in chunk.iter().enumerate() {
                    b.phi_qq[k] = f.phi[(0, 0)];
                    b.phi_qv[k] = f.phi[(0, 1)];
                    b.phi_vq[k] = f.phi[(1, 0)];
                    b.phi_vv[k] = f.phi[(1, 1)];
                    b.g0_q[k] = f.g0[0];
                    b.g0_v[k] = f.g0[1];
                    b.g1_q[k] = f.g1[0];
                    b.g1_v[k] = f.g1[1];
                    b.axle_box_ratio[k] = f.axle_box_ratio;
                    b.restoring_q[k] = f.axle_box_ratio * (f.omega * f.omega);
                    b.restoring_v[k] = f.axle_box_ratio * (2.0 * f.zeta * f.omega);
                    let (p, g0, g1) = (&f.phi, &f.g0, &f.g1);
                    b.free_q[k] = p[(0, 0)] * p[(0, 0)] + p[(0, 1)] * p[(1, 0)];
                    b.free_v[k] = p[(0, 0)] * p[(0, 1)] + p[(0, 1)] * p[(1, 1)];
                    b.free_f0[k] = p[(0, 0)] * g0[0] + p[(0, 1)] * g0[1];
                    b.free_f1[k] = p[(0, 0)] * g1[0] + p[(0, 1)] * g1[1];
                }
                b
            })
            .collect();
        Self {
            state: vec![ModeState::default(); blocks.len()],
            blocks,
            sums: StateSums::default(),
            weights: ForceWeights {
                start: filters
                    .iter()
                    .map(|f| f.g0[0] + (f.phi[(0, 0)] * f.g1[0] + f.phi[(0, 1)] * f.g1[1]))
                    .sum(),
                axle_box: filters
                    .iter()
                    .map(|f| f.axle_box_ratio * (f.g0[0] + f.g1[0]))
                    .sum(),
                accelerance: filters.iter().map(|f| f.axle_box_ratio / f.mass).sum(),
                axle_box_accelerance: filters
                    .iter()
                    .map(|f| f.axle_box_ratio * f.axle_box_ratio / f.mass)
                    .sum(),
            },
            force: 0.0,
            axle_box_force: 0.0,
            compliance: filters.iter().map(|f| f.g1[0]).sum(),
        }
    }

    /// The force on each axle box [N] (downwards) from now on, until changed.
    pub fn set_axle_box_force(&mut self, force: f64) {
        self.axle_box_force = force;
    }

    /// Wheel displacement at the next step per unit force at the next step [m/N]
    /// (the current-step weight of the convolution, eq 19).
    pub fn compliance(&self) -> f64 {
        self.compliance
    }

    /// Wheel displacement the next step would have if the wheel force there were zero [m]:
    /// the part of the last step's start and the axle-box force, then the last step's end
    /// force's, which alone waits on the contact solve (one product and one sum after it).
    pub fn free_displacement(&self) -> f64 {
        let w = &self.weights;
        self.sums.free_state + self.axle_box_force * w.axle_box + w.start * self.force
    }

    /// Advances one step, the wheel force going linearly from the current value to
    /// `next_force`, and sums what the outputs and the next step read of the new state.
    /// With AVX2 the mode blocks go one 256-bit vector at a time: the same products and sums in
    /// the same order as the portable code, each product fused with its sum (so within a few
    /// units of the last place of it: unit test `avx2_step_matches_the_portable_step`);
    /// `WHEELRAIL_SIMD=scalar` keeps the portable code.
    pub fn advance(&mut self, next_force: f64) {
        self.advance_on(next_force, crate::kernel::RunTime);
    }

    /// [`Self::advance`] from a loop of dispatch `D`: the AVX2 path called directly when the
    /// loop runs with AVX2 (inlined into it).
    #[inline(always)]
    pub fn advance_on<D: crate::kernel::Dispatch>(&mut self, next_force: f64, _: D) {
        #[cfg(target_arch = "x86_64")]
        if D::AVX2 || crate::kernel::avx2_selected() {
            // SAFETY: `D::AVX2` holds only for a dispatch had where the CPU has AVX2 and FMA,
            // `avx2_selected` only on such a CPU.
            unsafe { self.pass_avx2::<true, true>(0.0, next_force) };
            return;
        }
        self.pass_lanes::<true, true>(0.0, next_force);
    }

    /// The first part of [`Self::advance_on`]: what the step gives the next step's free
    /// displacement ([`Self::free_displacement`]) from the state and forces at its start
    /// alone. The step's end force is not needed, so a loop works this out before that
    /// force is solved, and leaves the rest, which waits on it, until the force's other
    /// work is under way (`GreensMatrixSolver`'s one-wheelset loop, 3.5 % faster so).
    #[inline(always)]
    pub fn prepare_on<D: crate::kernel::Dispatch>(&mut self, _: D) -> FreeState {
        #[cfg(target_arch = "x86_64")]
        if D::AVX2 || crate::kernel::avx2_selected() {
            // SAFETY: as in `advance_on`.
            return FreeState(unsafe { self.pass_avx2::<true, false>(0.0, 0.0) });
        }
        FreeState(self.pass_lanes::<true, false>(0.0, 0.0))
    }

    /// The rest of [`Self::advance_on`], from its first part taken of this state
    /// ([`Self::prepare_on`], on the same dispatch).
    #[inline(always)]
    pub fn advance_prepared_on<D: crate::kernel::Dispatch>(
        &mut self,
        free: FreeState,
        next_force: f64,
        _: D,
    ) {
        #[cfg(target_arch = "x86_64")]
        if D::AVX2 || crate::kernel::avx2_selected() {
            // SAFETY: as in `advance_on`.
            unsafe { self.pass_avx2::<false, true>(free.0, next_force) };
            return;
        }
        self.pass_lanes::<false, true>(free.0, next_force);
    }

    /// One pass over the mode blocks, one 256-bit vector of modes at a time, each product
    /// fused with the sum before it: with `FREE`, the next step's free state from the step's
    /// start (returned); with `STATE`, the step to `next_force` (the new state and the
    /// outputs' sums, with the free state worked out here, or `free` where not `FREE`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn pass_avx2<const FREE: bool, const STATE: bool>(
        &mut self,
        free: f64,
        next_force: f64,
    ) -> f64 {
        use std::arch::x86_64::*;
        let (mul, add, fma) = (_mm256_mul_pd, _mm256_add_pd, _mm256_fmadd_pd);
        let (force, next, a) = (
            _mm256_set1_pd(self.force),
            _mm256_set1_pd(next_force),
            _mm256_set1_pd(self.axle_box_force),
        );
        // wheel, axle box, axle-box velocity, axle-box restoring (see StateSums); free state.
        let (mut lanes, mut free_lanes) = ([_mm256_setzero_pd(); 4], _mm256_setzero_pd());
        for (b, ModeState { q, v }) in self.blocks.iter().zip(&mut self.state) {
            // SAFETY: every pointer is that of a [f64; 4] (LANES = 4).
            let load = |x: &[f64; LANES]| unsafe { _mm256_loadu_pd(x.as_ptr()) };
            let ratio = load(&b.axle_box_ratio);
            let r = mul(ratio, a);
            let f0 = add(force, r);
            let (qi, vi) = (load(q), load(v));
            // Four weighted terms summed in the portable order (the force at the step's
            // end last), each product fused with the sum before it.
            let sum4 = |w: [&[f64; LANES]; 4], x: [__m256d; 4]| {
                let first = mul(load(w[0]), x[0]);
                fma(
                    load(w[3]),
                    x[3],
                    fma(load(w[2]), x[2], fma(load(w[1]), x[1], first)),
                )
            };
            if FREE {
                let free = sum4(
                    [&b.free_q, &b.free_v, &b.free_f0, &b.free_f1],
                    [qi, vi, f0, r],
                );
                free_lanes = add(free_lanes, free);
            }
            if STATE {
                let f1 = add(next, r);
                let qn = sum4([&b.phi_qq, &b.phi_qv, &b.g0_q, &b.g1_q], [qi, vi, f0, f1]);
                let vn = sum4([&b.phi_vq, &b.phi_vv, &b.g0_v, &b.g1_v], [qi, vi, f0, f1]);
                unsafe {
                    _mm256_storeu_pd(q.as_mut_ptr(), qn);
                    _mm256_storeu_pd(v.as_mut_ptr(), vn);
                }
                lanes[0] = add(lanes[0], qn);
                lanes[1] = fma(ratio, qn, lanes[1]);
                lanes[2] = fma(ratio, vn, lanes[2]);
                let restoring = fma(load(&b.restoring_v), vn, mul(load(&b.restoring_q), qn));
                lanes[3] = add(lanes[3], restoring);
            }
        }
        let free = if FREE {
            let mut each = [0.0; LANES];
            // SAFETY: `each` is a [f64; 4].
            unsafe { _mm256_storeu_pd(each.as_mut_ptr(), free_lanes) };
            each.iter().sum()
        } else {
            free
        };
        if STATE {
            // The four sums in one transpose (column k: lane k of each), each summed in the
            // lanes' order as the portable code sums it.
            let (low01, high01) = (
                _mm256_unpacklo_pd(lanes[0], lanes[1]),
                _mm256_unpackhi_pd(lanes[0], lanes[1]),
            );
            let (low23, high23) = (
                _mm256_unpacklo_pd(lanes[2], lanes[3]),
                _mm256_unpackhi_pd(lanes[2], lanes[3]),
            );
            let columns = [
                _mm256_permute2f128_pd(low01, low23, 0x20),
                _mm256_permute2f128_pd(high01, high23, 0x20),
                _mm256_permute2f128_pd(low01, low23, 0x31),
                _mm256_permute2f128_pd(high01, high23, 0x31),
            ];
            let sums = add(add(add(columns[0], columns[1]), columns[2]), columns[3]);
            let mut four = [0.0; LANES];
            // SAFETY: `four` is a [f64; 4].
            unsafe { _mm256_storeu_pd(four.as_mut_ptr(), sums) };
            self.finish_step(four, free, next_force);
        }
        free
    }

    /// [`Self::pass_avx2`] in [`LANES`] independent lanes (the portable step).
    fn pass_lanes<const FREE: bool, const STATE: bool>(
        &mut self,
        free: f64,
        next_force: f64,
    ) -> f64 {
        let (force, a) = (self.force, self.axle_box_force);
        // wheel, axle box, axle-box velocity, axle-box restoring (see StateSums); free state.
        let (mut lanes, mut free_lanes) = ([[0.0; LANES]; 4], [0.0; LANES]);
        for (b, ModeState { q, v }) in self.blocks.iter().zip(&mut self.state) {
            for k in 0..LANES {
                let r = b.axle_box_ratio[k] * a;
                let f0 = force + r;
                let (qi, vi) = (q[k], v[k]);
                if FREE {
                    free_lanes[k] +=
                        b.free_q[k] * qi + b.free_v[k] * vi + b.free_f0[k] * f0 + b.free_f1[k] * r;
                }
                if STATE {
                    let f1 = next_force + r;
                    let qn = b.phi_qq[k] * qi + b.phi_qv[k] * vi + b.g0_q[k] * f0 + b.g1_q[k] * f1;
                    let vn = b.phi_vq[k] * qi + b.phi_vv[k] * vi + b.g0_v[k] * f0 + b.g1_v[k] * f1;
                    q[k] = qn;
                    v[k] = vn;
                    lanes[0][k] += qn;
                    lanes[1][k] += b.axle_box_ratio[k] * qn;
                    lanes[2][k] += b.axle_box_ratio[k] * vn;
                    lanes[3][k] += b.restoring_q[k] * qn + b.restoring_v[k] * vn;
                }
            }
        }
        let free = if FREE { free_lanes.iter().sum() } else { free };
        if STATE {
            let total = |l: [f64; LANES]| l.iter().sum::<f64>();
            self.finish_step(lanes.map(total), free, next_force);
        }
        free
    }

    /// The state sums (wheel, axle box, axle-box velocity, axle-box restoring) and the
    /// next step's free state, and the force carried to the next step.
    fn finish_step(
        &mut self,
        [wheel, axle_box, velocity, restoring]: [f64; 4],
        free_state: f64,
        next_force: f64,
    ) {
        self.sums = StateSums {
            wheel,
            axle_box,
            axle_box_velocity: velocity,
            axle_box_restoring: restoring,
            free_state,
        };
        self.force = next_force;
    }

    /// Wheel displacement z [m].
    pub fn wheel_displacement(&self) -> f64 {
        self.sums.wheel
    }

    /// Axle-box displacement [m].
    pub fn axle_box_displacement(&self) -> f64 {
        self.sums.axle_box
    }

    /// Axle-box velocity [m/s].
    pub fn axle_box_velocity(&self) -> f64 {
        self.sums.axle_box_velocity
    }

    /// Axle-box acceleration [m/s^2] (downwards positive):
    /// `sum r_i ((F + r_i F_box) / M_i - 2 zeta w_i q_i' - w_i^2 q_i)`.
    pub fn axle_box_acceleration(&self) -> f64 {
        let w = &self.weights;
        self.force * w.accelerance + self.axle_box_force * w.axle_box_accelerance
            - self.sums.axle_box_restoring
    }
}

/// The next step's free state as one step works it out from its start
/// ([`WheelsetStepper::prepare_on`]), for the rest of that step
/// ([`WheelsetStepper::advance_prepared_on`]).
#[derive(Debug)]
#[must_use]
pub struct FreeState(f64);

/// Sums over the modes of the state that the outputs and the next step need (renewed each
/// step).
#[derive(Debug, Clone, Copy, Default)]
struct StateSums {
    /// sum q_i, sum r_i q_i, sum r_i q_i'.
    wheel: f64,
    axle_box: f64,
    axle_box_velocity: f64,
    /// sum (r_i w_i^2 q_i + r_i 2 zeta w_i q_i').
    axle_box_restoring: f64,
    /// sum (Phi x_i)[0] of the new state x_i, less its part from the force at the step's
    /// end: `sum (Phi (Phi x_i + G0 f0_i + G1 r_i))[0]` from the step's start (f0_i its
    /// force, r_i the axle-box force's share), so that it does not wait on the contact solve
    /// ([`WheelsetStepper::free_displacement`] adds the rest).
    free_state: f64,
}

/// Sums over the modes of the filters' force weights (constant).
#[derive(Debug, Clone, Copy)]
struct ForceWeights {
    /// sum (G0_i[0] + (Phi_i G1_i)[0]) and sum r_i (G0_i + G1_i)[0]: the next wheel
    /// displacement per unit wheel force now (directly, and through the state it ended the
    /// step with) and per unit axle-box force.
    start: f64,
    axle_box: f64,
    /// sum r_i / M_i and sum r_i^2 / M_i: axle-box acceleration per unit wheel and axle-box
    /// force.
    accelerance: f64,
    axle_box_accelerance: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`two_mode`] with a third mode (1500 Hz).
    fn three_mode() -> ModalWheelset {
        let mut three = two_mode();
        three.modes.push(SymmetricMode {
            frequency_hz: 1500.0,
            modal_mass: 300.0,
            axle_box_ratio: 1.2,
        });
        three
    }

    fn two_mode() -> ModalWheelset {
        ModalWheelset {
            half_mass: 726.7,
            modes: vec![
                SymmetricMode {
                    frequency_hz: 60.0,
                    modal_mass: 500.0,
                    axle_box_ratio: -0.5,
                },
                SymmetricMode {
                    frequency_hz: 400.0,
                    modal_mass: 900.0,
                    axle_box_ratio: 0.3,
                },
            ],
            damping: 0.02,
        }
    }

    /// The recursive stepper is the convolution with h(t): under a force that is linear
    /// between samples, both must agree to rounding (the stepper is exact, the convolution is
    /// integrated here with a fine sub-grid).
    #[test]
    fn stepper_equals_convolution_with_green_function() {
        let model = two_mode();
        let dt = 5e-5;
        let mut stepper = WheelsetStepper::new(&model, dt);
        let force = |n: usize| ((n as f64) * 0.01).sin() * 1000.0;
        let steps = 400;
        for n in 1..=steps {
            stepper.advance(force(n));
        }
        // z(t) = int_0^t h(t - tau) F(tau) d tau with F piecewise linear, F(0) = 0.
        let t_end = steps as f64 * dt;
        let sub = 40;
        let mut z = 0.0;
        for n in 0..steps {
            for s in 0..sub {
                let frac = (s as f64 + 0.5) / sub as f64;
                let tau = (n as f64 + frac) * dt;
                let f = force(n) * (1.0 - frac) + force(n + 1) * frac;
                z += model.wheel_green(t_end - tau) * f * dt / sub as f64;
            }
        }
        let zs = stepper.wheel_displacement();
        assert!((zs - z).abs() < 1e-4 * z.abs(), "{zs} vs {z}");
    }

    /// A step in two parts (`prepare_on`, then `advance_prepared_on`, the one-wheelset
    /// loop's) gives the bits of the step in one pass, on the portable path and on AVX2, the
    /// axle-box force changing every step.
    #[test]
    fn a_step_in_two_parts_is_the_step_in_one() {
        let three = three_mode();
        fn check<D: crate::kernel::Dispatch>(model: &ModalWheelset, d: D, portable: bool) {
            let mut whole = WheelsetStepper::new(model, 5e-5);
            let mut parts = whole.clone();
            let bits = |s: &WheelsetStepper| {
                [
                    s.wheel_displacement(),
                    s.axle_box_displacement(),
                    s.axle_box_velocity(),
                    s.axle_box_acceleration(),
                    s.free_displacement(),
                ]
                .map(f64::to_bits)
            };
            for n in 1..=300 {
                let force = 7e4 + 3e3 * (n as f64 * 0.37).sin();
                let axle_box = -0.1 * force + 50.0 * (n as f64 * 0.11).cos();
                whole.set_axle_box_force(axle_box);
                parts.set_axle_box_force(axle_box);
                if portable {
                    whole.pass_lanes::<true, true>(0.0, force);
                    let free = parts.pass_lanes::<true, false>(0.0, 0.0);
                    parts.pass_lanes::<false, true>(free, force);
                } else {
                    whole.advance_on(force, d);
                    let free_state = parts.prepare_on(d);
                    parts.advance_prepared_on(free_state, force, d);
                }
                assert_eq!(bits(&whole), bits(&parts), "step {n}");
            }
        }
        for model in [two_mode(), three] {
            check(&model, crate::kernel::RunTime, true);
            check(&model, crate::kernel::RunTime, false);
            #[cfg(target_arch = "x86_64")]
            {
                if let Some(avx2) = crate::kernel::Avx2::available() {
                    check(&model, avx2, false);
                }
                if let Some(avx512) = crate::kernel::Avx512::available() {
                    check(&model, avx512, false);
                }
            }
        }
    }

    /// The AVX2 step (fused multiply-adds) and the portable step agree to rounding, for a
    /// model whose modes do not fill the last block and one that does: every output within
    /// 1e-13 of the largest it reaches over the run (each product's rounding is 1.1e-16 of
    /// it, and 500 steps of an integrator (the rigid translation) add them up; measured here
    /// 4e-16 .. 1.7e-15). A coefficient off by one part in a million fails it (1.7e-5).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_step_matches_the_portable_step() {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            eprintln!("no AVX2 here: nothing to compare");
            return;
        }
        let three = three_mode();
        for model in [two_mode(), three] {
            let mut portable = WheelsetStepper::new(&model, 5e-5);
            let mut vector = portable.clone();
            let outputs = |s: &WheelsetStepper| {
                [
                    s.wheel_displacement(),
                    s.axle_box_displacement(),
                    s.axle_box_velocity(),
                    s.axle_box_acceleration(),
                    s.free_displacement(),
                ]
            };
            let (mut largest, mut worst) = ([0.0f64; 5], [0.0f64; 5]);
            for n in 1..=500 {
                let force = 7e4 + 3e3 * (n as f64 * 0.37).sin();
                portable.set_axle_box_force(-0.1 * force);
                vector.set_axle_box_force(-0.1 * force);
                portable.pass_lanes::<true, true>(0.0, force);
                // SAFETY: the CPU has AVX2 and FMA (checked above).
                unsafe { vector.pass_avx2::<true, true>(0.0, force) };
                for (k, (p, v)) in outputs(&portable).iter().zip(outputs(&vector)).enumerate() {
                    largest[k] = largest[k].max(p.abs());
                    worst[k] = worst[k].max((p - v).abs());
                }
            }
            for k in 0..5 {
                assert!(
                    worst[k] <= 1e-13 * largest[k],
                    "output {k}: {} apart, {} at most",
                    worst[k],
                    largest[k]
                );
            }
        }
    }

    /// What `free_displacement` and `compliance` promise (eq 19's split of the next step):
    /// the wheel displacement after the next step is `free + compliance * F` for the force F
    /// at its end, whatever the state, the forces before and the axle-box force; on the
    /// selected path and the portable one, to rounding (1e-12 of the displacement: the
    /// free part sums the modes in another grouping than the step does).
    #[test]
    fn free_displacement_and_compliance_give_the_next_step() {
        let three = three_mode();
        for portable in [false, true] {
            let mut s = WheelsetStepper::new(&three, 5e-5);
            for n in 1..=300 {
                let force = 7e4 + 3e3 * (n as f64 * 0.37).sin();
                s.set_axle_box_force(-0.1 * force + 50.0 * (n as f64 * 0.11).cos());
                let predicted = s.free_displacement() + s.compliance() * force;
                if portable {
                    s.pass_lanes::<true, true>(0.0, force);
                } else {
                    s.advance(force);
                }
                let z = s.wheel_displacement();
                assert!(
                    (z - predicted).abs() <= 1e-12 * z.abs(),
                    "step {n}: {z} against {predicted}"
                );
            }
        }
    }

    /// Rigid wheelset: a constant force F for time t moves the wheel by F t^2 / (2 M).
    #[test]
    fn rigid_wheelset_is_newtonian() {
        let model = ModalWheelset::rigid(700.0);
        let dt = 1e-4;
        let mut s = WheelsetStepper::new(&model, dt);
        for _ in 0..1000 {
            s.advance(70.0);
        }
        // The force ramps from 0 to 70 N over the first step: z = F t^2/(2M) - F dt t/(2M) + F dt^2/(6M)
        let t = 0.1;
        let expected = 70.0 * t * t / (2.0 * 700.0) - 70.0 * dt * t / (2.0 * 700.0)
            + 70.0 * dt * dt / (6.0 * 700.0);
        assert!((s.wheel_displacement() - expected).abs() < 1e-12 * expected.abs().max(1e-9));
        assert!((s.axle_box_acceleration() - 0.1).abs() < 1e-12);
    }
}
