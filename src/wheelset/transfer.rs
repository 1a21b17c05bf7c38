//! Symmetric modes of the wheelset from the exact transfer matrix of the Timoshenko axle
//! (eqs 12-14): the state [u, phi, M, V] runs from the free end (M = V = 0, eq 14) through the
//! field and the bodies (point jumps of V and M, eq 13) to mid-length, where a symmetric mode
//! has phi = 0 and V = 0. The 2x2 determinant of that condition vanishes at the natural
//! frequencies; roots are bracketed on a frequency scan and refined by bisection.

use super::{Body, SymmetricMode, Wheelset};
use crate::timoshenko::GAUSS5;
use nalgebra::{Matrix4, Vector4};
use std::f64::consts::PI;

/// The transfer matrix from the free end (x = 0) to `x`, at angular frequency `omega`.
fn transfer_to(wheelset: &Wheelset, bodies: &[Body], omega: f64, x: f64) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    let mut at = 0.0;
    for b in bodies.iter().filter(|b| b.position <= x) {
        t = wheelset.axle.field_transfer(omega, b.position - at) * t;
        t = body_jump(b, omega) * t;
        at = b.position;
    }
    wheelset.axle.field_transfer(omega, x - at) * t
}

/// Point jump across a rigid body: V+ = V- - M_i w^2 u, M+ = M- - J_i w^2 phi (eq 13).
fn body_jump(b: &Body, omega: f64) -> Matrix4<f64> {
    let mut j = Matrix4::identity();
    j[(3, 0)] = -b.mass * omega * omega;
    j[(2, 1)] = -b.inertia * omega * omega;
    j
}

/// det of the symmetry condition [phi; V](l/2) = 0 for the free-end unknowns [u0, phi0].
fn characteristic(wheelset: &Wheelset, bodies: &[Body], omega: f64) -> f64 {
    let t = transfer_to(wheelset, bodies, omega, 0.5 * wheelset.length);
    t[(1, 0)] * t[(3, 1)] - t[(1, 1)] * t[(3, 0)]
}

/// Symmetric natural frequencies and modal data below `max_frequency_hz`, ascending.
/// `scan_step_hz` must be finer than the closest pair of modes.
pub fn symmetric_modes(
    wheelset: &Wheelset,
    max_frequency_hz: f64,
    scan_step_hz: f64,
) -> Vec<SymmetricMode> {
    let bodies = wheelset.left_half_bodies();
    let d = |f: f64| characteristic(wheelset, &bodies, 2.0 * PI * f);
    let mut modes = Vec::new();
    let mut f0 = 1.0;
    let mut d0 = d(f0);
    while f0 < max_frequency_hz {
        let f1 = (f0 + scan_step_hz).min(max_frequency_hz);
        let d1 = d(f1);
        if d0 == 0.0 || d0.signum() != d1.signum() {
            let f = bisect(&d, f0, f1);
            modes.push(mode_at(wheelset, &bodies, f));
        }
        f0 = f1;
        d0 = d1;
    }
    modes
}

fn bisect(d: &dyn Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let mut dlo = d(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let dm = d(mid);
        if dm == 0.0 {
            return mid;
        }
        if dm.signum() == dlo.signum() {
            lo = mid;
            dlo = dm;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Mode shape at a root, normalised by the kinetic energy of the half axle (eq 18's M_i).
fn mode_at(wheelset: &Wheelset, bodies: &[Body], f: f64) -> SymmetricMode {
    let omega = 2.0 * PI * f;
    let mid = 0.5 * wheelset.length;
    let t = transfer_to(wheelset, bodies, omega, mid);
    // Null vector of [[t10, t11], [t30, t31]]: take the row with the larger norm.
    let (a, b) = if t[(1, 0)].hypot(t[(1, 1)]) > t[(3, 0)].hypot(t[(3, 1)]) {
        (t[(1, 0)], t[(1, 1)])
    } else {
        (t[(3, 0)], t[(3, 1)])
    };
    let s0 = Vector4::new(b, -a, 0.0, 0.0);
    let state = |x: f64| transfer_to(wheelset, bodies, omega, x) * s0;

    // Generalised mass of the half: the axle by Gauss quadrature over sub-intervals between
    // the bodies, plus the bodies.
    let mut keys: Vec<f64> = vec![0.0];
    keys.extend(bodies.iter().map(|b| b.position));
    keys.push(mid);
    keys.sort_by(f64::total_cmp);
    let mut mass = 0.0;
    for pair in keys.windows(2) {
        let pieces = 16;
        let h = (pair[1] - pair[0]) / pieces as f64;
        if h <= 0.0 {
            continue;
        }
        for p in 0..pieces {
            let x0 = pair[0] + p as f64 * h;
            for (xg, wg) in GAUSS5 {
                let s = state(x0 + 0.5 * h * (xg + 1.0));
                mass += 0.5
                    * h
                    * wg
                    * (wheelset.axle.mass_per_length * s[0] * s[0]
                        + wheelset.axle.rotary_inertia * s[1] * s[1]);
            }
        }
    }
    for b in bodies {
        let s = state(b.position);
        mass += b.mass * s[0] * s[0] + b.inertia * s[1] * s[1];
    }
    let wheel = state(wheelset.wheel_position())[0];
    let axle_box = state(wheelset.axle_box_position())[0];
    SymmetricMode {
        frequency_hz: f,
        modal_mass: mass / (wheel * wheel),
        axle_box_ratio: axle_box / wheel,
    }
}
