//! The track model against what physics knows independently.

use num_complex::Complex64;
use std::f64::consts::PI;
use wheelrail::config::Config;
use wheelrail::track::fe::FiniteTrack;
use wheelrail::track::green::{GreenSettings, RailGreenGrid};
use wheelrail::track::periodic::FloquetWaves;
use wheelrail::track::{ForceHistory, PeriodicTrack, SupportModel, SupportStiffness, Track};

fn track() -> Track {
    Track::from_config(&Config::paper_default().track)
}

fn rel(a: Complex64, b: Complex64) -> f64 {
    (a - b).norm() / b.norm()
}

/// Static limit: the Floquet receptance at 0 Hz under 70 kN against a separate static
/// calculation: a 200-bay FE rail (exact static Timoshenko elements, so nodally exact) on
/// supports whose static stiffness is written out here by hand: vertical 1/(1/k_r + 1/k_b +
/// 1/k_s) (the Maxwell spring carries nothing at 0 Hz), rotational from the free-body of the
/// sleeper's x-alpha chain.
#[test]
fn static_deflection_matches_a_separate_static_calculation() {
    let c = Config::paper_default();
    let t = track();
    let p = &c.track;
    let kv =
        1.0 / (1.0 / p.pad.k_vertical + 1.0 / p.ballast.k_vertical + 1.0 / p.subgrade.k_kelvin);
    // x-alpha chain: [kx + kl, h1 kx; h1 kx, ka + kb + h1^2 kx] [x; a] = [-h kx; ka - h h1 kx] phi
    let (h, h1) = (p.rail.foot_distance, p.sleeper.pad_height);
    let (kx, ka, kl, kb) = (
        p.pad.k_longitudinal,
        p.pad.k_rotational,
        p.ballast.k_longitudinal,
        p.ballast.k_rotational,
    );
    let (a11, a12, a22) = (kx + kl, h1 * kx, ka + kb + h1 * h1 * kx);
    let (b1, b2) = (-h * kx, ka - h * h1 * kx);
    let det = a11 * a22 - a12 * a12;
    let (x, a) = ((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det);
    let kr = ka + h * h * kx - (b1 * x + b2 * a);
    let fixed = Track {
        support: SupportModel::Fixed(SupportStiffness {
            vertical: Complex64::new(kv, 0.0),
            rotational: Complex64::new(kr, 0.0),
        }),
        ..t
    };
    // The hand-written static support equals the model's at 0 Hz.
    let model = t.support.stiffness(0.0);
    assert!((model.vertical.re - kv).abs() < 1e-9 * kv);
    assert!((model.rotational.re - kr).abs() < 1e-9 * kr);
    // FE static solve (the FE needs the ballasted model; at 0 Hz it reduces to the springs).
    let fe = FiniteTrack::new(&t, 200, 4).unwrap();
    let q0 = c.wheelset.static_load;
    let d = t.spacing;
    let centre = 100.0 * d;
    let periodic = PeriodicTrack::new(fixed);
    for (x, name) in [(0.0, "above support"), (0.5 * d, "mid-span")] {
        let static_fe = fe
            .harmonic_receptance(centre + x, &[centre + x], 0.0)
            .unwrap()[0]
            .re
            * q0;
        let floquet = periodic.receptance(x, x, 1e-6).unwrap().re * q0;
        assert!(
            (floquet - static_fe).abs() < 5e-3 * static_fe,
            "{name}: {floquet} vs {static_fe}"
        );
    }
}

/// Continuous-foundation and Euler-Bernoulli limit: supports 2 cm apart carrying k d each,
/// shear stiffness x 1e4 and no rotary inertia, against the closed form for an infinite
/// Euler-Bernoulli beam on a Winkler foundation, w(0)/F = 1/(8 E I beta^3),
/// beta^4 = (k - m w^2 + i w c)/(4 E I) (Hetenyi 1946), below the track resonance.
#[test]
fn continuous_foundation_euler_bernoulli_limit() {
    let mut t = track();
    t.rail.shear_modulus *= 1e4;
    t.rail.rotary_inertia = 0.0;
    let (k, c) = (60e6, 40e3); // N/m^2, N s/m^2
    let d = 0.02;
    for f in [0.0, 50.0, 120.0] {
        let w = 2.0 * PI * f;
        let tr = Track {
            spacing: d,
            support: SupportModel::Fixed(SupportStiffness {
                vertical: Complex64::new(k * d, w * c * d),
                rotational: Complex64::new(0.0, 0.0),
            }),
            ..t
        };
        let ei = tr.rail.bending_stiffness();
        let beta =
            (Complex64::new(k - tr.rail.mass_per_length * w * w, w * c) / (4.0 * ei)).powf(0.25);
        let closed = 1.0 / (8.0 * ei * beta * beta * beta);
        let h = PeriodicTrack::new(tr)
            .receptance(0.5 * d, 0.5 * d, w)
            .unwrap();
        assert!(rel(h, closed) < 2e-3, "{f} Hz: {h} vs {closed}");
    }
}

/// The pinned-pinned frequency: on rigid supports (no rotational restraint) the first
/// propagation band of the periodic Timoshenko rail starts at the frequency of one bay
/// simply supported (Mead 1996): the Floquet multipliers leave |lambda| < 1 there.
#[test]
fn pinned_pinned_frequency_bounds_the_first_pass_band() {
    let mut t = track();
    t.support = SupportModel::Fixed(SupportStiffness {
        vertical: Complex64::new(1e12, 1.0),
        rotational: Complex64::new(0.0, 1e-3),
    });
    let fpp = t.pinned_pinned_frequency();
    // E-B estimate (pi/d)^2 sqrt(EI/m)/(2 pi) = 1427 Hz; shear and rotary inertia lower it.
    assert!(fpp > 900.0 && fpp < 1427.0, "{fpp}");
    let propagating = |f: f64| {
        let waves = FloquetWaves::new(&t, 2.0 * PI * f).unwrap();
        waves
            .multipliers()
            .iter()
            .any(|l| (l.norm() - 1.0).abs() < 1e-3)
    };
    assert!(!propagating(0.99 * fpp));
    assert!(propagating(1.01 * fpp));
}

/// Convergence: the finite FE track approaches the infinite periodic one; doubling the number
/// of bays (N -> 2N supports) and the mesh (n -> 2n elements per bay) changes the receptance
/// by less than 0.1 %, and the converged FE agrees with Floquet.
#[test]
fn receptance_converges_with_supports_and_mesh() {
    let t = track();
    let periodic = PeriodicTrack::new(t);
    let d = t.spacing;
    for f in [10.0, 64.58, 300.0] {
        let w = 2.0 * PI * f;
        let at = |bays: usize, n: usize, x: f64| {
            let fe = FiniteTrack::new(&t, bays, n).unwrap();
            let c = (bays / 2) as f64 * d + x;
            fe.harmonic_receptance(c, &[c], w).unwrap()[0]
        };
        for x in [0.0, 0.5 * d] {
            let n40 = at(40, 12, x);
            let n80 = at(80, 12, x);
            let m24 = at(80, 24, x);
            assert!(rel(n40, n80) < 1e-3, "{f} Hz, x {x}: N");
            assert!(rel(n80, m24) < 1e-3, "{f} Hz, x {x}: mesh");
            let h = periodic.receptance(x, x, w).unwrap();
            assert!(rel(m24, h) < 1e-3, "{f} Hz, x {x}: FE {m24} vs Floquet {h}");
        }
    }
}

/// Reciprocity g(x, xi) = g(xi, x), periodicity g(x + d, xi + d) = g(x, xi) and the mirror
/// symmetry about a support g(-x, -xi) = g(x, xi) of the infinite-track receptance (different
/// cells and wave directions are used on each side). The grid stores one of each mirror pair
/// on the strength of the last two.
#[test]
fn receptance_is_reciprocal_and_periodic() {
    let periodic = PeriodicTrack::new(track());
    for f in [0.0, 80.0, 700.0, 2500.0] {
        let w = 2.0 * PI * f;
        for (x, xi) in [(0.1, 0.45), (0.05, 1.3), (0.3, -0.9), (0.0, 2.4)] {
            let a = periodic.receptance(xi, x, w).unwrap();
            let b = periodic.receptance(x, xi, w).unwrap();
            let c = periodic.receptance(xi + 0.6, x + 0.6, w).unwrap();
            let mirror = periodic.receptance(-xi, -x, w).unwrap();
            assert!(rel(a, b) < 1e-6, "{f} Hz ({x}, {xi}): {a} vs {b}");
            assert!(rel(a, c) < 1e-6, "{f} Hz periodicity: {a} vs {c}");
            assert!(rel(a, mirror) < 1e-6, "{f} Hz mirror: {a} vs {mirror}");
        }
    }
}

/// The time-domain Green's functions: causal and integrating to the static compliance; the
/// grid holds one of each mirror pair (g(a, b, m) = g(P - b, P - a, m), tested on the
/// receptance above), about half of the pairs with the receiver ahead of the source.
#[test]
fn rail_green_functions_are_causal_and_static_in_the_mean() {
    let c = Config::paper_default();
    let mut settings = GreenSettings::from_config(&c.numerics);
    settings.points_per_bay = 12;
    settings.max_speed = 30.0;
    let g = RailGreenGrid::build(&track(), settings).unwrap();
    assert!(
        g.causality_error < 5e-3,
        "g(t < 0) / max g = {}",
        g.causality_error
    );
    let s = g.static_compliance_support;
    assert!(
        (g.integral_support - s).abs() < 1e-6 * s,
        "{} vs {s}",
        g.integral_support
    );
    let p = g.points_per_bay();
    // P^2 pairs per bay ahead (P(P+1)/2 in bay 0), each with its taps, 4 bytes a weight.
    let all = ((g.bays() - 1) * p * p + p * (p + 1) / 2) * g.taps() * 4;
    let ratio = g.memory_bytes() as f64 / all as f64;
    assert!((0.5..0.56).contains(&ratio), "{ratio}");
}

/// The Green's matrix is periodic in the sleeper bay: the rail response to the same force
/// history is the same at x and x + d, and changes along the bay.
#[test]
fn greens_matrix_is_periodic_in_the_bay() {
    let c = Config::paper_default();
    let mut settings = GreenSettings::from_config(&c.numerics);
    settings.points_per_bay = 24;
    let g = RailGreenGrid::build(&track(), settings).unwrap();
    let gm = g.greens_matrix(62.0, 0.0).unwrap();
    // A force of 70 kN +- 10 kN: the deviations from the static load go in separately.
    let mut history = ForceHistory::new(gm.layout());
    for k in 0..gm.taps() - 1 {
        history.push(1e4 * (k as f64 * 0.02).sin());
    }
    for x in [0.0, 0.13, 0.31, 0.597] {
        let a = gm.response(x, &history, 7e4);
        let b = gm.response(x + 0.6, &history, 7e4);
        let c = gm.response(x + 6.0, &history, 7e4);
        assert!((a.0 - b.0).abs() < 1e-12 * a.0.abs() && (a.1 - c.1).abs() < 1e-12 * a.1.abs());
    }
    let support = gm.response(0.0, &history, 7e4).0;
    let mid = gm.response(0.3, &history, 7e4).0;
    assert!((mid - support) / support > 0.01, "{mid} vs {support}");
}
