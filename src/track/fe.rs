//! A finite track: the rail as exact-stiffness Timoshenko elements, every support with all its
//! DOFs (sleeper x, z, alpha, ballast u, Maxwell v) as in eqs 1-7. It serves two purposes:
//! an independent check of the Floquet receptance (harmonic solve of K + i w C - w^2 M) and
//! the direct time integration of the oracle solver (`engine::fe`).
//!
//! The support's matrices are assembled from the potential energy written in
//! [`super::support`], with the paper's sign of x:
//! `2U = k_x (h phi + x + h_1 alpha)^2 + k_alpha (phi - alpha)^2 + k_r (w - z)^2 + k_l x^2
//!      + k_beta alpha^2 + k_b (z - u)^2 + k_s u^2 + k_s1 (u - v)^2`,
//! the same form with the dampers (plus c_s1 v^2), and the masses M_s (x, z), J_s (alpha),
//! M_b (u).

use super::{SupportModel, Track};
use crate::banded::{SingularPivot, SymmetricBand};
use nalgebra::Vector4;
use num_complex::Complex64;

/// Errors of the finite track.
#[derive(Debug, thiserror::Error)]
pub enum FiniteTrackError {
    #[error("finite track: the support must be the ballasted model of eqs 5-7")]
    NotBallasted,
    #[error(transparent)]
    Singular(#[from] SingularPivot),
    #[error("finite track: position {position} m is outside the rail [0, {length}] m")]
    OutsideRail { position: f64, length: f64 },
}

/// The assembled finite track.
#[derive(Debug, Clone)]
pub struct FiniteTrack {
    pub track: Track,
    pub bays: usize,
    pub elements_per_bay: usize,
    /// First DOF (w) of every rail node; phi is the next one.
    rail_dof: Vec<usize>,
    pub stiffness: SymmetricBand<f64>,
    pub damping: SymmetricBand<f64>,
    pub mass: SymmetricBand<f64>,
}

/// Where a point of the rail falls in the mesh: the element's four DOFs and the shape
/// functions of w there.
#[derive(Debug, Clone, Copy)]
pub struct RailPoint {
    pub dofs: [usize; 4],
    pub shape: Vector4<f64>,
}

/// Adds `k * c c^T` for a spring acting on the combination sum c_i q_i.
fn add_spring(m: &mut SymmetricBand<f64>, combo: &[(usize, f64)], k: f64) {
    for &(i, ci) in combo {
        for &(j, cj) in combo {
            // `add` stores the symmetric pair once: visit each unordered pair once.
            if i >= j {
                m.add(i, j, k * ci * cj);
            }
        }
    }
}

impl FiniteTrack {
    /// A rail of `bays` sleeper bays with `bays + 1` supports (one at each end) and
    /// `elements_per_bay` elements per bay.
    pub fn new(
        track: &Track,
        bays: usize,
        elements_per_bay: usize,
    ) -> Result<Self, FiniteTrackError> {
        let p = match track.support {
            SupportModel::Ballasted(p) => p,
            SupportModel::Fixed(_) => return Err(FiniteTrackError::NotBallasted),
        };
        let nodes = bays * elements_per_bay + 1;
        let mut rail_dof = Vec::with_capacity(nodes);
        let mut support_dof = Vec::with_capacity(nodes);
        let mut next = 0;
        for i in 0..nodes {
            rail_dof.push(next);
            next += 2;
            if i % elements_per_bay == 0 {
                support_dof.push(Some(next));
                next += 5;
            } else {
                support_dof.push(None);
            }
        }
        let n = next;
        // Widest coupling: a rail node to the next rail node across a support block (2 + 5 + 1).
        let bw = 8;
        let mut k = SymmetricBand::zeros(n, bw);
        let mut c = SymmetricBand::zeros(n, bw);
        let mut m = SymmetricBand::zeros(n, bw);
        let le = track.spacing / elements_per_bay as f64;
        let ke = track.rail.element_stiffness(le);
        let me = track.rail.element_mass(le);
        for e in 0..nodes - 1 {
            let dofs = [
                rail_dof[e],
                rail_dof[e] + 1,
                rail_dof[e + 1],
                rail_dof[e + 1] + 1,
            ];
            for a in 0..4 {
                for b in 0..=a {
                    k.add(dofs[a], dofs[b], ke[(a, b)]);
                    m.add(dofs[a], dofs[b], me[(a, b)]);
                }
            }
        }
        let (h, h1) = (p.foot_distance, p.pad_height);
        for (i, s) in support_dof.iter().enumerate() {
            let Some(s) = *s else { continue };
            let (w, phi) = (rail_dof[i], rail_dof[i] + 1);
            let (x, z, alpha, u, v) = (s, s + 1, s + 2, s + 3, s + 4);
            let lever = [(phi, h), (x, 1.0), (alpha, h1)];
            let rot = [(phi, 1.0), (alpha, -1.0)];
            let vert = [(w, 1.0), (z, -1.0)];
            let ball = [(z, 1.0), (u, -1.0)];
            let maxw = [(u, 1.0), (v, -1.0)];
            for (mat, kx, ka, kr, kl, kbeta, kb, ks) in [
                (
                    &mut k,
                    p.pad_k_longitudinal,
                    p.pad_k_rotational,
                    p.pad_k_vertical,
                    p.ballast_k_longitudinal,
                    p.ballast_k_rotational,
                    p.ballast_k_vertical,
                    p.subgrade_k_kelvin,
                ),
                (
                    &mut c,
                    p.pad_c_longitudinal,
                    p.pad_c_rotational,
                    p.pad_c_vertical,
                    p.ballast_c_longitudinal,
                    p.ballast_c_rotational,
                    p.ballast_c_vertical,
                    p.subgrade_c_kelvin,
                ),
            ] {
                add_spring(mat, &lever, kx);
                add_spring(mat, &rot, ka);
                add_spring(mat, &vert, kr);
                add_spring(mat, &[(x, 1.0)], kl);
                add_spring(mat, &[(alpha, 1.0)], kbeta);
                add_spring(mat, &ball, kb);
                add_spring(mat, &[(u, 1.0)], ks);
            }
            add_spring(&mut k, &maxw, p.subgrade_k_maxwell);
            add_spring(&mut c, &[(v, 1.0)], p.subgrade_c_maxwell);
            m.add(x, x, p.sleeper_mass);
            m.add(z, z, p.sleeper_mass);
            m.add(alpha, alpha, p.sleeper_inertia);
            m.add(u, u, p.ballast_mass);
        }
        Ok(Self {
            track: *track,
            bays,
            elements_per_bay,
            rail_dof,
            stiffness: k,
            damping: c,
            mass: m,
        })
    }

    /// Number of DOFs.
    pub fn dofs(&self) -> usize {
        self.stiffness.size()
    }

    /// Rail length [m].
    pub fn length(&self) -> f64 {
        self.bays as f64 * self.track.spacing
    }

    /// The w DOF of the rail node nearest to `position`.
    pub fn rail_node_dof(&self, position: f64) -> usize {
        let le = self.track.spacing / self.elements_per_bay as f64;
        let i = (position / le)
            .round()
            .clamp(0.0, (self.rail_dof.len() - 1) as f64) as usize;
        self.rail_dof[i]
    }

    /// The element and shape functions at a point of the rail.
    pub fn rail_point(&self, position: f64) -> Result<RailPoint, FiniteTrackError> {
        let length = self.length();
        if !(0.0..=length).contains(&position) {
            return Err(FiniteTrackError::OutsideRail { position, length });
        }
        let le = self.track.spacing / self.elements_per_bay as f64;
        let e = ((position / le).floor() as usize).min(self.rail_dof.len() - 2);
        let xi = (position - e as f64 * le) / le;
        let (shape, _) = self.track.rail.shape_functions(le, xi);
        let (a, b) = (self.rail_dof[e], self.rail_dof[e + 1]);
        Ok(RailPoint {
            dofs: [a, a + 1, b, b + 1],
            shape,
        })
    }

    /// Harmonic rail displacement at the nodes nearest to `receivers` per unit downward force
    /// at the node nearest to `source` [m/N].
    pub fn harmonic_receptance(
        &self,
        source: f64,
        receivers: &[f64],
        omega: f64,
    ) -> Result<Vec<Complex64>, FiniteTrackError> {
        let n = self.dofs();
        let mut d = SymmetricBand::<Complex64>::zeros(n, 8);
        for i in 0..n {
            for j in i.saturating_sub(8)..=i {
                let v = Complex64::new(
                    self.stiffness.get(i, j) - omega * omega * self.mass.get(i, j),
                    omega * self.damping.get(i, j),
                );
                if v != Complex64::new(0.0, 0.0) {
                    d.add(i, j, v);
                }
            }
        }
        let mut f = vec![Complex64::new(0.0, 0.0); n];
        f[self.rail_node_dof(source)] = Complex64::new(1.0, 0.0);
        d.factor()?.solve_in_place(&mut f);
        Ok(receivers
            .iter()
            .map(|&r| f[self.rail_node_dof(r)])
            .collect())
    }
}
