//! Symmetric modes of the wheelset from a finite-element model of the left half axle:
//! exact-stiffness Timoshenko elements with consistent mass, the bodies as nodal masses and
//! inertias, and the symmetry condition phi = 0 at mid-length.

use super::{SymmetricMode, Wheelset};
use nalgebra::{DMatrix, SymmetricEigen};

/// Errors of the FE modal analysis.
#[derive(Debug, thiserror::Error)]
pub enum FeModesError {
    #[error("wheelset FE: the mass matrix is not positive definite")]
    MassNotPositive,
}

/// The left half of the wheelset as finite elements: stiffness and mass matrices over
/// (u, phi) of every node, with the mid-length rotation (zero in symmetric motion) dropped.
#[derive(Debug, Clone)]
pub struct HalfAxle {
    pub stiffness: DMatrix<f64>,
    pub mass: DMatrix<f64>,
    /// The u DOF of the wheel and of the axle box.
    pub wheel_dof: usize,
    pub axle_box_dof: usize,
}

/// Symmetric modes of a [`HalfAxle`]: squared angular frequencies (ascending, the rigid
/// translation first) and mode shapes normalised to unit modal mass on the half model.
pub struct HalfAxleModes {
    pub omega_squared: Vec<f64>,
    pub shapes: DMatrix<f64>,
}

impl HalfAxle {
    /// The mesh has elements no longer than `max_element_length` [m], a node at every body.
    pub fn new(wheelset: &Wheelset, max_element_length: f64) -> Self {
        let mid = 0.5 * wheelset.length;
        let bodies = wheelset.left_half_bodies();
        // Key points: the free end, every body, mid-length.
        let mut keys: Vec<f64> = vec![0.0];
        keys.extend(bodies.iter().map(|b| b.position));
        keys.push(mid);
        keys.sort_by(f64::total_cmp);
        keys.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let mut nodes = vec![0.0];
        for pair in keys.windows(2) {
            let span = pair[1] - pair[0];
            let count = (span / max_element_length).ceil().max(1.0) as usize;
            for k in 1..=count {
                nodes.push(pair[0] + span * k as f64 / count as f64);
            }
        }
        let n_dof = 2 * nodes.len();
        let mut k = DMatrix::<f64>::zeros(n_dof, n_dof);
        let mut m = DMatrix::<f64>::zeros(n_dof, n_dof);
        for e in 0..nodes.len() - 1 {
            let le = nodes[e + 1] - nodes[e];
            let ke = wheelset.axle.element_stiffness(le);
            let me = wheelset.axle.element_mass(le);
            for a in 0..4 {
                for b in 0..4 {
                    k[(2 * e + a, 2 * e + b)] += ke[(a, b)];
                    m[(2 * e + a, 2 * e + b)] += me[(a, b)];
                }
            }
        }
        let node_at = |x: f64| {
            nodes
                .iter()
                .position(|&y| (y - x).abs() < 1e-9)
                .expect("every body sits on a node")
        };
        for b in &bodies {
            let i = node_at(b.position);
            m[(2 * i, 2 * i)] += b.mass;
            m[(2 * i + 1, 2 * i + 1)] += b.inertia;
        }
        // Symmetry at mid-length: drop the rotation DOF of the last node.
        let keep = n_dof - 1;
        Self {
            stiffness: k.view((0, 0), (keep, keep)).into_owned(),
            mass: m.view((0, 0), (keep, keep)).into_owned(),
            wheel_dof: 2 * node_at(wheelset.wheel_position()),
            axle_box_dof: 2 * node_at(wheelset.axle_box_position()),
        }
    }

    /// All modes: K x = w^2 M x  ->  (L^-1 K L^-T) y = w^2 y, x = L^-T y, with M = L L^T.
    pub fn modes(&self) -> Result<HalfAxleModes, FeModesError> {
        let chol = self
            .mass
            .clone()
            .cholesky()
            .ok_or(FeModesError::MassNotPositive)?;
        let l_inv = chol
            .l()
            .try_inverse()
            .ok_or(FeModesError::MassNotPositive)?;
        let a = &l_inv * &self.stiffness * l_inv.transpose();
        let a = 0.5 * (&a + a.transpose());
        let eig = SymmetricEigen::new(a);
        let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        let shapes = l_inv.transpose() * eig.eigenvectors.select_columns(&order);
        Ok(HalfAxleModes {
            omega_squared: order.iter().map(|&i| eig.eigenvalues[i].max(0.0)).collect(),
            shapes,
        })
    }
}

/// Symmetric modes (rigid translation excluded) below `max_frequency_hz`, ascending, from a
/// mesh with elements no longer than `max_element_length` [m].
pub fn symmetric_modes(
    wheelset: &Wheelset,
    max_element_length: f64,
    max_frequency_hz: f64,
) -> Result<Vec<SymmetricMode>, FeModesError> {
    let half = HalfAxle::new(wheelset, max_element_length);
    let modes = half.modes()?;
    Ok(modes
        .omega_squared
        .iter()
        .enumerate()
        .filter_map(|(i, &w2)| {
            let f = w2.sqrt() / (2.0 * std::f64::consts::PI);
            if f < 1.0 || f > max_frequency_hz {
                return None; // rigid translation, or beyond the band
            }
            // Mass-normalised on the half model: x^T M x = 1.
            let wheel_disp = modes.shapes[(half.wheel_dof, i)];
            Some(SymmetricMode {
                frequency_hz: f,
                modal_mass: 1.0 / (wheel_disp * wheel_disp),
                axle_box_ratio: modes.shapes[(half.axle_box_dof, i)] / wheel_disp,
            })
        })
        .collect())
}
