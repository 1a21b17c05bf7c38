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

/// Symmetric modes (rigid translation excluded) below `max_frequency_hz`, ascending, from a
/// mesh with elements no longer than `max_element_length` [m].
pub fn symmetric_modes(
    wheelset: &Wheelset,
    max_element_length: f64,
    max_frequency_hz: f64,
) -> Result<Vec<SymmetricMode>, FeModesError> {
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
    let k = k.view((0, 0), (keep, keep)).into_owned();
    let m = m.view((0, 0), (keep, keep)).into_owned();

    // K x = w^2 M x  ->  (L^-1 K L^-T) y = w^2 y, x = L^-T y, with M = L L^T.
    let chol = m.cholesky().ok_or(FeModesError::MassNotPositive)?;
    let l = chol.l();
    let l_inv = l
        .clone()
        .try_inverse()
        .ok_or(FeModesError::MassNotPositive)?;
    let a = &l_inv * &k * l_inv.transpose();
    let a = 0.5 * (&a + a.transpose());
    let eig = SymmetricEigen::new(a);
    let wheel = 2 * node_at(wheelset.wheel_position());
    let axle_box = 2 * node_at(wheelset.axle_box_position());
    let mut modes: Vec<SymmetricMode> = (0..keep)
        .filter_map(|i| {
            let lambda = eig.eigenvalues[i];
            let f = lambda.max(0.0).sqrt() / (2.0 * std::f64::consts::PI);
            if f < 1.0 || f > max_frequency_hz {
                return None; // rigid translation, or beyond the band
            }
            // x = L^-T y is mass-normalised on the half model: x^T M x = 1.
            let x = l_inv.transpose() * eig.eigenvectors.column(i);
            let wheel_disp = x[wheel];
            Some(SymmetricMode {
                frequency_hz: f,
                modal_mass: 1.0 / (wheel_disp * wheel_disp),
                axle_box_ratio: x[axle_box] / wheel_disp,
            })
        })
        .collect();
    modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    Ok(modes)
}
