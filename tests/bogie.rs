//! Several wheelsets on one rail, coupled through the track (and optionally a bogie frame):
//! the Green's-matrix solver with cross Green's matrices against the FE oracle (which meshes
//! and integrates the wheelsets and the frame itself), the coupling where physics says it is
//! and is not, reciprocity, and one wheelset reproduced exactly.

mod common;
use common::max_abs_difference;
use std::sync::Arc;
use wheelrail::analysis::{common_wavelength, summarize, Summary};
use wheelrail::config::Config;
use wheelrail::engine::finite_element::FiniteElementSettings;
use wheelrail::engine::{run_constant_speed, BogieFrame, Chunk, Model, SolverKind};
use wheelrail::excitation::{Excitation, Flat, FlatShape, Harmonic, WheelDefects};
use wheelrail::track::{ForceHistory, RailGreenGrid};

fn polygon() -> Excitation {
    Excitation::new(vec![Harmonic {
        order: 3,
        amplitude: 100e-6,
        phase: 0.0,
    }])
    .unwrap()
}

fn flat() -> Excitation {
    Excitation {
        wheel: WheelDefects {
            flats: vec![Flat {
                length: 0.05,
                depth: 0.3e-3,
                start: 0.3,
                shape: FlatShape::Rounded,
            }],
            ..Default::default()
        },
        ..Default::default()
    }
}

fn bogie(n: usize, spacing: f64) -> Model {
    let mut m = Model::from_config(&Config::paper_default()).with_wheelsets(n, spacing);
    m.preroll = 0.1;
    m
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol * b.abs(),
        "{what}: {a} vs {b} ({:+.2} %)",
        100.0 * (a / b - 1.0)
    );
}

fn summary(m: &Model, c: &Chunk, wheel: &WheelDefects, settle: f64) -> Summary {
    let lc = common_wavelength(m.track.spacing, m.leading().wheel_radius, wheel);
    summarize(c, settle, lc, true, 500.0).unwrap()
}

/// GM vs FE within 2 % per wheelset (max, min, effective force, main lines, axle-box rms):
/// two polygonal wheelsets 2.5 m apart at 62 and 76 m/s, the same with the bogie frame on,
/// and a flat on the leading wheelset only (the trailing one round).
#[test]
fn two_wheelsets_agree_with_the_fe_oracle() {
    let m = bogie(2, 2.5);
    let grid = Arc::new(RailGreenGrid::build(&m.track, m.numerics).unwrap());
    let fe = SolverKind::FiniteElement(FiniteElementSettings::default());
    let mut framed = m.clone();
    framed.bogie = Some(BogieFrame {
        mass: 0.5 * 2615.0,
        pitch_inertia: 0.5 * 1476.0,
        stiffness: 1.22e6,
        damping: 4e3,
    });
    let flat_leading = [flat(), Excitation::round()];
    let polygons = [polygon()];
    // The round wheel behind the flat has a small dynamic force (2.7 kN rms) that the FE rail
    // resolves slowly with its mesh (measured: 2772 N with 48 elements per bay, 2751 N with
    // 96; the GM 2715 N): that case runs on the finer mesh.
    let fine = SolverKind::FiniteElement(FiniteElementSettings {
        elements_per_bay: 96,
        ..Default::default()
    });
    for (name, model, excitations, speed, wheel, fe) in [
        (
            "polygons 62 m/s",
            &m,
            &polygons[..],
            62.0,
            polygon().wheel,
            fe,
        ),
        (
            "polygons 76 m/s",
            &m,
            &polygons[..],
            76.0,
            polygon().wheel,
            fe,
        ),
        (
            "polygons 62 m/s, bogie frame",
            &framed,
            &polygons[..],
            62.0,
            polygon().wheel,
            fe,
        ),
        (
            "flat on the leading wheelset 40 m/s",
            &m,
            &flat_leading[..],
            40.0,
            flat().wheel,
            fine,
        ),
    ] {
        let lc = common_wavelength(m.track.spacing, m.leading().wheel_radius, &wheel);
        let settle = 0.1;
        let duration = settle + lc / speed + 0.002;
        let g = run_constant_speed(
            SolverKind::GreensMatrix,
            model,
            excitations,
            speed,
            duration,
            Some(grid.clone()),
        )
        .unwrap();
        let f = run_constant_speed(fe, model, excitations, speed, duration, None).unwrap();
        for k in 0..2 {
            let (a, b) = (
                summary(model, &g[k], &wheel, settle),
                summary(model, &f[k], &wheel, settle),
            );
            let what = format!("{name}, wheelset {}", k + 1);
            eprintln!(
                "{what}: max {:.0}/{:.0} min {:.0}/{:.0} eff {:.1}/{:.1} N, axle box rms {:.2}/{:.2}",
                a.max_force_n, b.max_force_n, a.min_force_n, b.min_force_n,
                a.effective_force_n, b.effective_force_n, a.axle_box.rms_m_per_s2, b.axle_box.rms_m_per_s2
            );
            close(a.max_force_n, b.max_force_n, 0.02, &format!("{what}: max"));
            close(
                a.min_force_n.max(1e3),
                b.min_force_n.max(1e3),
                0.02,
                &format!("{what}: min"),
            );
            close(
                a.effective_force_n,
                b.effective_force_n,
                0.02,
                &format!("{what}: effective"),
            );
            close(
                a.axle_box.rms_m_per_s2,
                b.axle_box.rms_m_per_s2,
                0.02,
                &format!("{what}: axle box rms"),
            );
            // The main lines: the strongest three of the FE run.
            let mut lines = b.lines.clone();
            lines.sort_by(|x, y| y.amplitude_n.total_cmp(&x.amplitude_n));
            for line in lines.iter().take(3) {
                let l = a.line_near(line.frequency_hz).unwrap();
                close(
                    l.amplitude_n,
                    line.amplitude_n,
                    0.02,
                    &format!("{what}: line {:.2} Hz", line.frequency_hz),
                );
            }
        }
    }
}

/// The coupling is real: with a flat on the leading wheel only, the round trailing wheel 2.5 m
/// behind feels it (its force differs from a lone round wheelset's by kilonewtons), and the
/// leading wheel's force differs from a lone flat wheel's. At 30 m the rail has forgotten it:
/// the trailing wheel's force is the lone wheel's within 0.2 % of the difference at 2.5 m.
#[test]
fn the_rail_couples_the_wheelsets_where_physics_says_so() {
    let mut m = bogie(1, 2.5);
    m.numerics.points_per_bay = 24;
    m.numerics.max_speed = 30.0;
    let speed = 20.0;
    let lone_round = {
        let c = run_constant_speed(
            SolverKind::GreensMatrix,
            &m,
            &[Excitation::round()],
            speed,
            0.5,
            None,
        )
        .unwrap();
        c[0].force.clone()
    };
    let lone_flat = {
        let c =
            run_constant_speed(SolverKind::GreensMatrix, &m, &[flat()], speed, 0.5, None).unwrap();
        c[0].force.clone()
    };
    let mut spread = Vec::new();
    for spacing in [2.5, 30.0] {
        let pair = m.clone().with_wheelsets(2, spacing);
        let c = run_constant_speed(
            SolverKind::GreensMatrix,
            &pair,
            &[flat(), Excitation::round()],
            speed,
            0.5,
            None,
        )
        .unwrap();
        let trailing = max_abs_difference(&c[1].force, &lone_round);
        let leading = max_abs_difference(&c[0].force, &lone_flat);
        eprintln!(
            "spacing {spacing} m: trailing differs by {trailing:.1} N, leading by {leading:.1} N"
        );
        spread.push((trailing, leading));
    }
    assert!(
        spread[0].0 > 1e3,
        "the trailing wheel feels the flat 2.5 m ahead: {spread:?}"
    );
    assert!(
        spread[0].1 > 100.0,
        "the leading wheel feels the trailing one: {spread:?}"
    );
    assert!(
        spread[1].0 < 2e-3 * spread[0].0,
        "30 m apart the coupling vanishes: {spread:?}"
    );
}

/// Reciprocity g(x, xi, t) = g(xi, x, t): at standstill, the kernel from a wheel 2.5 m ahead
/// (read through the grid's receiver slot) equals the kernel seen from the other side (the
/// source 2.5 m behind, read the ordinary way), for every receiver phase on the grid.
#[test]
fn cross_green_functions_are_reciprocal() {
    let m = bogie(2, 2.5);
    let grid = RailGreenGrid::build(&m.track, m.numerics).unwrap();
    let ahead = grid.greens_matrix(0.0, -2.5).unwrap();
    let behind = grid.greens_matrix(0.0, 2.5).unwrap();
    let d = m.track.spacing;
    let p = grid.points_per_bay();
    let h = d / p as f64;
    // A unit force j steps back: response(x, history) picks kernel tap j.
    for a in [0, 5, 17, 31] {
        let x = a as f64 * h;
        let x_other = (x + 2.5).rem_euclid(d);
        for j in [1usize, 30, 200, 900] {
            let mut history = ForceHistory::new(ahead.layout());
            history.push(1.0);
            (1..j).for_each(|_| history.push(0.0));
            let (g1, _) = ahead.response(x, &history, 0.0);
            let (g2, _) = behind.response(x_other, &history, 0.0);
            assert!(
                (g1 - g2).abs() <= 1e-6 * g1.abs().max(1e-12),
                "phase {a}, tap {j}: {g1} vs {g2}"
            );
        }
    }
}

/// One wheelset is reproduced exactly: a model of one wheelset built as a "bogie" of one
/// equals the default bit for bit, and the leading wheelset of a pair whose cross Green's
/// matrices are zero (a grid built without reach, the wheels 60 m apart) equals it too.
#[test]
fn one_wheelset_is_reproduced_exactly() {
    let single = bogie(1, 2.5);
    let grid = Arc::new(RailGreenGrid::build(&single.track, single.numerics).unwrap());
    let reference = run_constant_speed(
        SolverKind::GreensMatrix,
        &single,
        &[polygon()],
        62.0,
        0.3,
        Some(grid.clone()),
    )
    .unwrap();
    let again = single.clone().with_wheelsets(1, 4.0);
    let c = run_constant_speed(
        SolverKind::GreensMatrix,
        &again,
        &[polygon()],
        62.0,
        0.3,
        Some(grid.clone()),
    )
    .unwrap();
    assert_eq!(c[0].force, reference[0].force);
    let apart = single.with_wheelsets(2, 60.0);
    let c = run_constant_speed(
        SolverKind::GreensMatrix,
        &apart,
        &[polygon()],
        62.0,
        0.3,
        Some(grid),
    )
    .unwrap();
    assert_eq!(c[0].force, reference[0].force);
    assert_eq!(
        c[0].axle_box_acceleration,
        reference[0].axle_box_acceleration
    );
}

/// The cross Green's matrices of wheelsets 2.5 m apart act through the history's nodes
/// beyond the full-rate memory, as each wheel's own matrix does (the shear front from the neighbour
/// arrives after ~1.2 ms, inside the 10 ms at full rate), and read at the nearest half phase
/// (the neighbour's force lands no nearer than 1.5 m within the full-rate memory): against
/// every tap at full rate, interpolated between the receiver phases, each wheel's force
/// extremes and effective force move by less than 0.1 % (the bar every multi-rate change is
/// held to, `tests/solver.rs`), a polygon on both wheels at 20, 62 and 76 m/s and a flat on
/// the leading wheel at 30 and 80 m/s. (30 m apart they keep every tap: the test above.)
#[test]
fn cross_matrices_on_nodes_match_every_tap() {
    let blocks = bogie(2, 2.5);
    assert!(blocks.numerics.tail_block > 1, "the default is multi-rate");
    let mut every_tap = blocks.clone();
    every_tap.numerics.tail_block = 1;
    every_tap.numerics.full_rate_memory = every_tap.numerics.memory;
    let cases = [
        (polygon(), polygon(), 20.0),
        (polygon(), polygon(), 62.0),
        (polygon(), polygon(), 76.0),
        (flat(), Excitation::round(), 30.0),
        (flat(), Excitation::round(), 80.0),
    ];
    for (leading, trailing, speed) in cases {
        let excitations = [leading.clone(), trailing];
        let run = |m: &Model| {
            run_constant_speed(SolverKind::GreensMatrix, m, &excitations, speed, 0.6, None).unwrap()
        };
        let (a, b) = (run(&blocks), run(&every_tap));
        for w in 0..2 {
            let (sa, sb) = (
                summary(&blocks, &a[w], &leading.wheel, 0.1),
                summary(&every_tap, &b[w], &leading.wheel, 0.1),
            );
            let what = |q: &str| format!("{speed} m/s, wheelset {}: {q}", w + 1);
            close(sa.max_force_n, sb.max_force_n, 1e-3, &what("max"));
            // Against the range: a flat's impact may lift the wheel off (min 0).
            let range = sb.max_force_n - sb.min_force_n;
            assert!(
                (sa.min_force_n - sb.min_force_n).abs() <= 1e-3 * range,
                "{}: {} vs {}",
                what("min"),
                sa.min_force_n,
                sb.min_force_n
            );
            close(
                sa.effective_force_n,
                sb.effective_force_n,
                1e-3,
                &what("effective"),
            );
        }
    }
}
