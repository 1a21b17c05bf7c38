//! The periodic rail support (eqs 5-7): rail pad, semi-sleeper, ballast block and subgrade,
//! reduced to the 2x2 dynamic stiffness that acts on the rail's (w, phi) above a sleeper.
//!
//! ## Free-body check of the paper's matrices
//! The support DOFs are q_s = [x, z, alpha, u, v]: sleeper longitudinal translation, sleeper
//! vertical displacement, sleeper rotation, ballast-block displacement and the hidden Maxwell
//! displacement. With the rail rotation phi and the sleeper rotation alpha positive in the same
//! sense, the rail foot (a distance h below the neutral fibre) moves longitudinally by h phi
//! and the pad seat (h_1 above the sleeper centroid) by x' - h_1 alpha, with x' the sleeper
//! translation in the direction of travel. The potential energy of the support is
//!
//! `2U = k_x (h phi - x' + h_1 alpha)^2 + k_alpha (phi - alpha)^2 + k_r (w - z)^2
//!      + k_l x'^2 + k_beta alpha^2 + k_b (z - u)^2 + k_s u^2 + k_s1 (u - v)^2`
//!
//! (and the same with the dampers; the Maxwell dashpot c_s1 ties v to the ground). Its
//! derivatives give exactly eqs 5-7 with x = -x' (the paper counts the sleeper's longitudinal
//! translation against the direction in which h phi is positive; a consistent convention, so
//! the -h k_x of B and the +h_1 k_x of C agree with each other), and with the undefined
//! k_theta, c_theta of eq 5 read as k_0 = k_alpha + h^2 k_x, c_0 = c_alpha + h^2 c_x, the
//! symbols defined under eq 7. In particular the rail sees the rotational pad stiffness plus the
//! longitudinal pad stiffness acting through the lever h, not k_alpha alone.
//! At 0 Hz the Maxwell element carries no load (v = u), so the static vertical stiffness is the
//! series connection of k_r, k_b and k_s.

use super::SupportParameters;
use nalgebra::{Matrix5, Vector5};
use num_complex::Complex64;

/// Dynamic stiffness of one support as seen by the rail at angular frequency omega: the
/// vertical force per unit rail displacement and the moment per unit rail rotation. The
/// vertical and rotational chains are uncoupled (eqs 6-7), so the 2x2 matrix is diagonal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportStiffness {
    pub vertical: Complex64,
    pub rotational: Complex64,
}

impl SupportParameters {
    /// K_s(omega) = A - B C^-1 B^T (eqs 1-2 with q_s eliminated).
    pub fn dynamic_stiffness(&self, omega: f64) -> SupportStiffness {
        let s = Complex64::new(0.0, omega);
        let kc = |k: f64, c: f64| Complex64::new(k, 0.0) + s * c;
        let p = self;
        let (h, h1) = (p.foot_distance, p.pad_height);
        let kx = kc(p.pad_k_longitudinal, p.pad_c_longitudinal);
        let kr = kc(p.pad_k_vertical, p.pad_c_vertical);
        let ka = kc(p.pad_k_rotational, p.pad_c_rotational);
        let kl = kc(p.ballast_k_longitudinal, p.ballast_c_longitudinal);
        let kb = kc(p.ballast_k_vertical, p.ballast_c_vertical);
        let kbeta = kc(p.ballast_k_rotational, p.ballast_c_rotational);
        let ks = kc(p.subgrade_k_kelvin, p.subgrade_c_kelvin);
        let ks1 = Complex64::new(p.subgrade_k_maxwell, 0.0);
        let cs1 = s * p.subgrade_c_maxwell;
        let w2 = omega * omega;

        // eq 5, with k_theta = k_0 = k_alpha + h^2 k_x.
        let a_w = kr;
        let a_phi = ka + kx * (h * h);
        // eq 6: rows (w, phi), columns (x, z, alpha, u, v).
        let dka = ka - kx * (h * h1);
        let b_w = Vector5::new(0.0.into(), kr, 0.0.into(), 0.0.into(), 0.0.into());
        let b_phi = Vector5::new(-kx * h, 0.0.into(), dka, 0.0.into(), 0.0.into());
        // eq 7.
        let dx = Complex64::new(-p.sleeper_mass * w2, 0.0) + kx + kl;
        let dz = Complex64::new(-p.sleeper_mass * w2, 0.0) + kr + kb;
        let da = Complex64::new(-p.sleeper_inertia * w2, 0.0) + ka + kbeta + kx * (h1 * h1);
        let du = Complex64::new(-p.ballast_mass * w2, 0.0) + kb + ks + ks1;
        let dv = cs1 + ks1;
        let z = Complex64::new(0.0, 0.0);
        #[rustfmt::skip]
        let c = Matrix5::new(
            dx,      z,   kx * h1, z,    z,
            z,       dz,  z,       -kb,  z,
            kx * h1, z,   da,      z,    z,
            z,       -kb, z,       du,   -ks1,
            z,       z,   z,       -ks1, dv,
        );
        let lu = c.lu();
        let reduce = |a: Complex64, b: &Vector5<Complex64>| {
            let y = lu
                .solve(b)
                .expect("support matrix C is regular for omega >= 0");
            a - b.dot(&y)
        };
        SupportStiffness {
            vertical: reduce(a_w, &b_w),
            rotational: reduce(a_phi, &b_phi),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;
    use crate::track::SupportParameters;

    /// At 0 Hz the vertical chain is pad, ballast and Kelvin subgrade in series; the Maxwell
    /// spring carries nothing (its dashpot has no static stiffness). Table 2 values:
    /// 1 / (1/280 + 1/120 + 1/60) MN/m = 35 MN/m.
    #[test]
    fn static_vertical_stiffness_is_the_series_connection() {
        let p = SupportParameters::from_config(&Config::paper_default().track);
        let k = p.dynamic_stiffness(0.0);
        assert!(
            (k.vertical.re - 35.0e6).abs() < 1e-6 * 35.0e6,
            "{}",
            k.vertical
        );
        assert!(k.vertical.im.abs() < 1e-9);
    }
}
