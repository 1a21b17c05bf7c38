//! The Green's matrix against an independent direct integration: a constant unit force moving
//! at constant speed over the finite FE track (Newmark, 24 elements per bay, 160 bays) reaches
//! a steady state whose deflection under the load, along a bay, must equal the Green's
//! matrix's response to a constant force history.

use wheelrail::banded::SymmetricBand;
use wheelrail::config::Config;
use wheelrail::track::fe::FiniteTrack;
use wheelrail::track::green::{GreenSettings, RailGreenGrid};
use wheelrail::track::{ForceHistory, Track};

/// Deflection under a unit force moving at `speed` [m/s], sampled along one bay after 40 m of
/// travel: (distance travelled from a support [m], FE deflection [m/N]).
fn fe_moving_load(track: &Track, speed: f64, dt: f64) -> Vec<(f64, f64)> {
    let fe = FiniteTrack::new(track, 160, 24).unwrap();
    let n = fe.dofs();
    let (beta, gamma) = (0.25, 0.5);
    let (c0, c1, c2) = (
        1.0 / (beta * dt * dt),
        gamma / (beta * dt),
        1.0 / (beta * dt),
    );
    let mut eff = SymmetricBand::<f64>::zeros(n, 8);
    for i in 0..n {
        for j in i.saturating_sub(8)..=i {
            let v = fe.stiffness.get(i, j) + c1 * fe.damping.get(i, j) + c0 * fe.mass.get(i, j);
            if v != 0.0 {
                eff.add(i, j, v);
            }
        }
    }
    let eff = eff.factor().unwrap();
    let (mut u, mut v, mut a) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut w1, mut w2, mut rhs) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let x0 = 30.0 * track.spacing;
    let mut out = Vec::new();
    let mut step = 0usize;
    loop {
        step += 1;
        let travelled = speed * dt * step as f64;
        if travelled > 40.0 + track.spacing {
            break;
        }
        let p = fe.rail_point(x0 + travelled).unwrap();
        for i in 0..n {
            w1[i] = c0 * u[i] + c2 * v[i] + a[i];
            w2[i] = c1 * u[i] + v[i];
        }
        fe.mass.mul_vec(&w1, &mut rhs);
        fe.damping.mul_vec(&w2, &mut w1);
        for i in 0..n {
            rhs[i] += w1[i];
        }
        for k in 0..4 {
            rhs[p.dofs[k]] += p.shape[k];
        }
        eff.solve_in_place(&mut rhs);
        for i in 0..n {
            let an = c0 * (rhs[i] - u[i]) - c2 * v[i] - a[i];
            v[i] += dt * 0.5 * (a[i] + an);
            a[i] = an;
            u[i] = rhs[i];
        }
        if travelled >= 40.0 {
            let w: f64 = (0..4).map(|k| p.shape[k] * u[p.dofs[k]]).sum();
            out.push((travelled, w));
        }
    }
    out
}

/// Measured (largest difference over a bay): 0.22 % at 62 m/s and 0.46 % at 20 m/s (what the
/// 50 ms memory leaves out grows as the load slows down); the variation along the bay agrees
/// to 1.8 % and 2.9 % (the FE's 24 elements per bay are part of that).
#[test]
fn moving_load_deflection_matches_direct_integration() {
    let c = Config::paper_default();
    let track = Track::from_config(&c.track);
    let mut settings = GreenSettings::from_config(&c.numerics);
    settings.max_speed = 62.0;
    let grid = RailGreenGrid::build(&track, settings).unwrap();
    for (speed, tol) in [(62.0, 3e-3), (20.0, 6e-3)] {
        let gm = grid.greens_matrix(speed, 0.0).unwrap();
        // A constant unit force: the static load 1 N, no deviations.
        let history = ForceHistory::new(gm.layout());
        let fe = fe_moving_load(&track, speed, settings.time_step());
        let mut spread = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, w_fe) in &fe {
            let (past, now) = gm.response(x, &history, 1.0);
            let w_gm = past + now;
            assert!(
                (w_gm - w_fe).abs() < tol * w_fe,
                "{speed} m/s at {x:.3} m: {w_gm} vs {w_fe}"
            );
            spread = (
                spread.0.min(w_gm),
                spread.1.max(w_gm),
                spread.2.min(w_fe),
                spread.3.max(w_fe),
            );
        }
        let (range_gm, range_fe) = (spread.1 - spread.0, spread.3 - spread.2);
        assert!(
            range_fe > 0.02 * spread.2,
            "the deflection varies along the bay"
        );
        assert!(
            (range_gm - range_fe).abs() < 0.05 * range_fe,
            "{speed} m/s: variation {range_gm} vs {range_fe}"
        );
    }
}
