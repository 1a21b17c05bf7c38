//! The uniform Timoshenko beam shared by the axle (eq 12) and the rail (eq 4): section
//! properties, the harmonic field transfer matrix, and a two-node finite element.
//!
//! Sign conventions (used everywhere in the crate): the displacement `w` is positive downwards,
//! the cross-section rotation `phi` is positive in the sense of `dw/dx` (so `phi = w'` in the
//! Euler-Bernoulli limit), the shear force is `V = kappa G A (w' - phi)` and the bending moment
//! `M = E I phi'`. For a harmonic motion `exp(i omega t)` the state `s = [w, phi, M, V]` obeys
//! `s' = A(omega) s` with
//! `w' = phi + V / (kappa G A)`, `phi' = M / (E I)`, `M' = -V - rho I omega^2 phi`,
//! `V' = -m omega^2 w` (eq 4 and eq 12 with the loads moved to point jumps).

use nalgebra::{Matrix4, Vector4};

/// Section and material of a uniform Timoshenko beam.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamSection {
    /// Young's modulus E [Pa].
    pub youngs_modulus: f64,
    /// Shear modulus mu (G) [Pa].
    pub shear_modulus: f64,
    /// Shear coefficient kappa [-].
    pub shear_coefficient: f64,
    /// Cross-section area S [m^2].
    pub area: f64,
    /// Area moment of inertia I [m^4].
    pub second_moment: f64,
    /// Mass per unit length m [kg/m].
    pub mass_per_length: f64,
    /// Rotary inertia per unit length rho I [kg m].
    pub rotary_inertia: f64,
}

impl BeamSection {
    /// Bending stiffness E I [N m^2].
    pub fn bending_stiffness(&self) -> f64 {
        self.youngs_modulus * self.second_moment
    }

    /// Shear stiffness kappa G S [N].
    pub fn shear_stiffness(&self) -> f64 {
        self.shear_coefficient * self.shear_modulus * self.area
    }

    /// Speed of the shear wave, sqrt(kappa G S / m) [m/s]: the high-frequency front.
    pub fn shear_wave_speed(&self) -> f64 {
        (self.shear_stiffness() / self.mass_per_length).sqrt()
    }

    /// Speed of the rotation (bending-moment) wave, sqrt(E I / rho I) [m/s]: the other
    /// characteristic speed of eq 4 (the bar speed sqrt(E / rho) for a rotary inertia rho I).
    pub fn rotation_wave_speed(&self) -> f64 {
        (self.bending_stiffness() / self.rotary_inertia).sqrt()
    }

    /// The faster of the two wave fronts [m/s]: nothing a force does reaches a point `d`
    /// away along the beam before `d` over this speed.
    pub fn fastest_front(&self) -> f64 {
        self.shear_wave_speed().max(self.rotation_wave_speed())
    }

    /// Shear-wave impedance of an infinite beam seen by a point force, 2 sqrt(m kappa G S)
    /// [N s/m]: the point receptance tends to 1/(i omega Z_s) at high frequency.
    pub fn shear_impedance(&self) -> f64 {
        2.0 * (self.mass_per_length * self.shear_stiffness()).sqrt()
    }

    /// The field matrix A(omega) of `s' = A s`, s = [w, phi, M, V].
    pub fn field_matrix(&self, omega: f64) -> Matrix4<f64> {
        let w2 = omega * omega;
        Matrix4::new(
            0.0,
            1.0,
            0.0,
            1.0 / self.shear_stiffness(),
            0.0,
            0.0,
            1.0 / self.bending_stiffness(),
            0.0,
            0.0,
            -self.rotary_inertia * w2,
            0.0,
            -1.0,
            -self.mass_per_length * w2,
            0.0,
            0.0,
            0.0,
        )
    }

    /// Field transfer matrix over a length: s(x + length) = T s(x), T = exp(A length).
    pub fn field_transfer(&self, omega: f64, length: f64) -> Matrix4<f64> {
        (self.field_matrix(omega) * length).exp()
    }

    /// Shear parameter Phi = 12 E I / (kappa G S L^2) of an element of length L.
    fn shear_parameter(&self, length: f64) -> f64 {
        12.0 * self.bending_stiffness() / (self.shear_stiffness() * length * length)
    }

    /// Exact stiffness matrix of a two-node element, DOFs [w1, phi1, w2, phi2]
    /// (Przemieniecki, Theory of Matrix Structural Analysis, 1968, eq 5.116).
    pub fn element_stiffness(&self, length: f64) -> Matrix4<f64> {
        let l = length;
        let p = self.shear_parameter(l);
        let c = self.bending_stiffness() / (l * l * l * (1.0 + p));
        c * Matrix4::new(
            12.0,
            6.0 * l,
            -12.0,
            6.0 * l,
            6.0 * l,
            (4.0 + p) * l * l,
            -6.0 * l,
            (2.0 - p) * l * l,
            -12.0,
            -6.0 * l,
            12.0,
            -6.0 * l,
            6.0 * l,
            (2.0 - p) * l * l,
            -6.0 * l,
            (4.0 + p) * l * l,
        )
    }

    /// Interdependent shape functions of the element at xi = x/L in [0, 1]:
    /// (N_w, N_phi) with w(x) = N_w . q and phi(x) = N_phi . q
    /// (Friedman and Kosmatka, Computers & Structures 47 (1993) 473-481).
    pub fn shape_functions(&self, length: f64, xi: f64) -> (Vector4<f64>, Vector4<f64>) {
        let l = length;
        let p = self.shear_parameter(l);
        let d = 1.0 / (1.0 + p);
        let (x1, x2, x3) = (xi, xi * xi, xi * xi * xi);
        let nw = Vector4::new(
            d * (2.0 * x3 - 3.0 * x2 - p * x1 + 1.0 + p),
            d * l * (x3 - (2.0 + p / 2.0) * x2 + (1.0 + p / 2.0) * x1),
            -d * (2.0 * x3 - 3.0 * x2 - p * x1),
            d * l * (x3 - (1.0 - p / 2.0) * x2 - (p / 2.0) * x1),
        );
        let nphi = Vector4::new(
            d * 6.0 / l * (x2 - x1),
            d * (3.0 * x2 - (4.0 + p) * x1 + 1.0 + p),
            -d * 6.0 / l * (x2 - x1),
            d * (3.0 * x2 - (2.0 - p) * x1),
        );
        (nw, nphi)
    }

    /// Consistent mass matrix of the element (translational and rotary inertia integrated
    /// exactly with the shape functions above; 5-point Gauss is exact for their degree 6).
    pub fn element_mass(&self, length: f64) -> Matrix4<f64> {
        let mut mass = Matrix4::zeros();
        for (xg, wg) in GAUSS5 {
            let xi = 0.5 * (xg + 1.0);
            let (nw, nphi) = self.shape_functions(length, xi);
            mass += (nw * nw.transpose() * self.mass_per_length
                + nphi * nphi.transpose() * self.rotary_inertia)
                * (0.5 * wg * length);
        }
        mass
    }
}

/// Gauss-Legendre points and weights on [-1, 1].
pub const GAUSS5: [(f64, f64); 5] = [
    (0.0, 0.568_888_888_888_888_9),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn steel_rail() -> BeamSection {
        BeamSection {
            youngs_modulus: 210e9,
            shear_modulus: 81e9,
            shear_coefficient: 0.4,
            area: 7.69e-3,
            second_moment: 30.55e-6,
            mass_per_length: 60.0,
            rotary_inertia: 7850.0 * 30.55e-6,
        }
    }

    /// The field transfer over a h is the a-th power of the one over h (exp(A(s + t)) =
    /// exp(A s) exp(A t), the rail being uniform), which the Green's-function grid uses
    /// instead of an exponential per point: within 1e-10 of the exponential (in the
    /// Frobenius norm) up to 40 kHz and 96 points per bay (measured: at most 1.1e-11).
    #[test]
    fn transfer_over_a_steps_is_the_power_of_one_step() {
        let b = steel_rail();
        for f in [0.0, 100.0, 1e3, 5e3, 1e4, 2e4, 4e4] {
            let omega = 2.0 * std::f64::consts::PI * f;
            for points in [48, 96] {
                let h = 0.6 / points as f64;
                let step = b.field_transfer(omega, h);
                let mut power = Matrix4::identity();
                for a in 1..=points {
                    power *= step;
                    let exact = b.field_transfer(omega, a as f64 * h);
                    let error = (power - exact).norm() / exact.norm();
                    assert!(error < 1e-10, "{f} Hz, {a} of {points} steps: {error:e}");
                }
            }
        }
    }

    /// The static field transfer must reproduce the exact element stiffness: a cantilever of
    /// length L with a tip force F deflects F L^3/(3EI) + F L/(kappa G S) (Timoshenko 1921).
    #[test]
    fn static_transfer_matches_cantilever_formula() {
        let b = steel_rail();
        let l = 0.6;
        let t = b.field_transfer(0.0, l);
        // Start at the clamp: w = phi = 0, unknown M0, V0. Tip (x = l): M = 0, V = -F (force
        // F downward at the tip means V(l-) = F with V(l+) = 0 and the jump -F).
        // Solve for M0, V0 with M(l) = 0, V(l) = F.
        let f = 1000.0;
        let a = nalgebra::Matrix2::new(t[(2, 2)], t[(2, 3)], t[(3, 2)], t[(3, 3)]);
        let rhs = nalgebra::Vector2::new(0.0, f);
        let mv = a.lu().solve(&rhs).unwrap();
        let tip = t * Vector4::new(0.0, 0.0, mv[0], mv[1]);
        let expected = f * l.powi(3) / (3.0 * b.bending_stiffness()) + f * l / b.shear_stiffness();
        assert!(
            (tip[0] - expected).abs() < 1e-9 * expected,
            "{} vs {}",
            tip[0],
            expected
        );
    }

    /// The element's rigid-body translation carries the element mass m L.
    #[test]
    fn element_mass_rigid_translation() {
        let b = steel_rail();
        let l = 0.05;
        let m = b.element_mass(l);
        let u = Vector4::new(1.0, 0.0, 1.0, 0.0);
        let total = (u.transpose() * m * u)[0];
        assert!((total - b.mass_per_length * l).abs() < 1e-12 * total);
        // Rigid motions cost no strain energy.
        let k = b.element_stiffness(l);
        assert!((k * u).norm() < 1e-6);
        let rot = Vector4::new(0.0, 1.0, l, 1.0);
        assert!((k * rot).norm() < 1e-3);
    }
}
