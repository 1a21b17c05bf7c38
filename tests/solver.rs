//! The contact solvers: kinematics of the spectrum, Green's matrix against the independent FE
//! oracle, convergence, the linear limit, contact loss, speed changes.

mod common;
use common::{largest_jump, max_abs_difference, run_one};
use std::f64::consts::PI;
use std::sync::Arc;
use wheelrail::analysis::{common_wavelength, summarize, Summary};
use wheelrail::config::Config;
use wheelrail::engine::finite_element::FiniteElementSettings;
use wheelrail::engine::{GreensMatrixSolver, Model, SolverKind};
use wheelrail::excitation::{Excitation, Flat, FlatShape, Harmonic};
use wheelrail::track::{PeriodicTrack, RailGreenGrid};

fn polygon(amplitude: f64) -> Excitation {
    Excitation::new(vec![Harmonic {
        order: 3,
        amplitude,
        phase: 0.0,
    }])
    .unwrap()
}

fn run(
    model: &Model,
    kind: SolverKind,
    speed: f64,
    amplitude: f64,
    duration: f64,
    grid: Option<Arc<RailGreenGrid>>,
) -> Summary {
    let e = polygon(amplitude);
    let chunk = run_one(kind, model, &e, speed, duration, grid);
    assert!(chunk.force.iter().all(|q| q.is_finite() && *q >= 0.0));
    let lc = common_wavelength(model.track.spacing, model.leading().wheel_radius, &e.wheel);
    summarize(&chunk, 0.25, lc, true, 1000.0).unwrap()
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol * b.abs(),
        "{what}: {a} vs {b} ({:.2} %)",
        100.0 * (a / b - 1.0)
    );
}

/// Section 4: at 62 m/s the lines sit at 64.58 Hz (3 V / (2 pi R0)), 103.33 Hz (V/d),
/// 206.7 Hz (2 V/d) and the modulation at 12.92 Hz (V / 4.8 m), to the resolution.
#[test]
fn spectral_lines_sit_at_the_kinematic_frequencies() {
    let model = Model::from_config(&Config::paper_default());
    let s = run(&model, SolverKind::GreensMatrix, 62.0, 100e-6, 1.0, None);
    let resolution = 1.0 / s.window_s;
    close(s.modulation_frequency_hz, 12.92, 1e-3, "modulation");
    // The strongest line is the polygon; the next two are the sleepers.
    let mut lines = s.lines.clone();
    lines.sort_by(|a, b| b.amplitude_n.total_cmp(&a.amplitude_n));
    for (line, f) in lines.iter().zip([64.58, 103.33, 206.67]) {
        assert!(
            (line.frequency_hz - f).abs() < resolution,
            "{line:?} vs {f}"
        );
    }
}

/// The Green's-matrix solver agrees with the direct FE integration (48 elements per bay,
/// Newmark) within 2 % on the extremes, the effective force and the main lines.
#[test]
fn greens_matrix_agrees_with_the_fe_oracle() {
    let config = Config::paper_default();
    let elastic = Model::from_config(&config);
    let rigid = elastic.clone().with_rigid_wheelset();
    let grid = Arc::new(RailGreenGrid::build(&elastic.track, elastic.numerics).unwrap());
    let fe = SolverKind::FiniteElement(FiniteElementSettings::default());
    for (model, speed, amp, name) in [
        (&elastic, 62.0, 100e-6, "62 m/s 100 um"),
        (&elastic, 76.0, 100e-6, "76 m/s 100 um"),
        (&elastic, 62.0, 260e-6, "62 m/s 260 um"),
        (&rigid, 62.0, 100e-6, "rigid 62 m/s 100 um"),
    ] {
        // Settle time plus two periods of the 4.8 m common wavelength.
        let duration = 0.25 + 2.0 * 4.8 / speed + 0.002;
        let g = run(
            model,
            SolverKind::GreensMatrix,
            speed,
            amp,
            duration,
            Some(grid.clone()),
        );
        let f = run(model, fe, speed, amp, duration, None);
        close(g.max_force_n, f.max_force_n, 0.02, &format!("{name} max"));
        close(
            g.min_force_n.max(1e3),
            f.min_force_n.max(1e3),
            0.02,
            &format!("{name} min"),
        );
        close(
            g.effective_force_n,
            f.effective_force_n,
            0.02,
            &format!("{name} effective"),
        );
        for fr in [3.0 * speed / 2.88, speed / 0.6] {
            let (a, b) = (g.line_near(fr).unwrap(), f.line_near(fr).unwrap());
            close(
                a.amplitude_n,
                b.amplitude_n,
                0.02,
                &format!("{name} line {fr:.2} Hz"),
            );
        }
        // The paper's case: its small lines of 500-950 Hz (1-2 % of the largest) hang on the
        // band limit. With the receptance cut at the 10 kHz Nyquist frequency they were up
        // to +7 % and -4 % off the FE (README, Numerics); folded from 20 kHz, within 2.7 %
        // here (measured: 517-930 Hz -2.4, -1.9, -2.6, -2.1, -0.9 %).
        if name != "62 m/s 100 um" {
            continue;
        }
        let largest = f.lines.iter().map(|l| l.amplitude_n).fold(0.0, f64::max);
        let small: Vec<_> = f
            .lines
            .iter()
            .filter(|l| {
                (500.0..=950.0).contains(&l.frequency_hz) && l.amplitude_n >= 0.01 * largest
            })
            .collect();
        assert!(
            !small.is_empty(),
            "{name}: no line of 500-950 Hz to compare"
        );
        for line in small {
            let g_line = g.line_near(line.frequency_hz).unwrap();
            eprintln!(
                "{name} {:.0} Hz: {:.1} vs FE {:.1} N",
                line.frequency_hz, g_line.amplitude_n, line.amplitude_n
            );
            close(
                g_line.amplitude_n,
                line.amplitude_n,
                0.035,
                &format!("{name} small line {:.0} Hz", line.frequency_hz),
            );
        }
    }
}

/// Convergence of the Green's-matrix figures: halving the time step, doubling the memory or
/// doubling the grid points per bay changes max/min/effective and the main lines by < 0.5 %.
#[test]
fn greens_matrix_converges() {
    let config = Config::paper_default();
    let base = Model::from_config(&config);
    let reference = run(&base, SolverKind::GreensMatrix, 62.0, 100e-6, 0.6, None);
    type Change = fn(&mut Model);
    let variants: [(&str, Change); 3] = [
        ("time step / 2", |m: &mut Model| {
            m.numerics.sample_rate = 40_000.0;
            m.numerics.band_limit = 20_000.0;
        }),
        ("memory x 2", |m: &mut Model| m.numerics.memory = 0.1),
        ("points per bay x 2", |m: &mut Model| {
            m.numerics.points_per_bay = 96
        }),
    ];
    for (name, change) in variants {
        let mut m = base.clone();
        m.numerics.max_speed = 70.0;
        change(&mut m);
        let s = run(&m, SolverKind::GreensMatrix, 62.0, 100e-6, 0.6, None);
        close(
            s.max_force_n,
            reference.max_force_n,
            0.005,
            &format!("{name}: max"),
        );
        close(
            s.min_force_n,
            reference.min_force_n,
            0.005,
            &format!("{name}: min"),
        );
        close(
            s.effective_force_n,
            reference.effective_force_n,
            0.005,
            &format!("{name}: effective"),
        );
        for f in [64.58, 103.33, 206.67] {
            let (a, b) = (s.line_near(f).unwrap(), reference.line_near(f).unwrap());
            close(
                a.amplitude_n,
                b.amplitude_n,
                0.005,
                &format!("{name}: line {f}"),
            );
        }
    }
}

/// The multi-rate force history (taps beyond `numerics.full_rate_memory` through nodes
/// `numerics.tail_block` lags apart, read at the nearest half phase) against every tap at
/// full rate, interpolated between the receiver phases: extremes, effective force and the
/// main lines within 0.1 % (measured with block sums, the nodes' forerunner: at most 0.03 %
/// here, 0.085 % for the rigid wheelset's minimum, 0.08 % for lines at 95 m/s; 20 m/s added
/// with the half phases, where the older sources lie within the bay).
#[test]
fn multi_rate_history_matches_every_tap_at_full_rate() {
    let base = Model::from_config(&Config::paper_default());
    assert!(base.numerics.tail_block > 1, "the default is multi-rate");
    for (name, model, speed) in [
        ("elastic, 20 m/s", base.clone(), 20.0),
        ("elastic, 62 m/s", base.clone(), 62.0),
        ("rigid, 62 m/s", base.clone().with_rigid_wheelset(), 62.0),
        ("elastic, 95 m/s", base.clone(), 95.0),
    ] {
        let mut full_rate = model.clone();
        full_rate.numerics.tail_block = 1;
        full_rate.numerics.full_rate_memory = full_rate.numerics.memory;
        let s = run(&model, SolverKind::GreensMatrix, speed, 100e-6, 0.6, None);
        let r = run(
            &full_rate,
            SolverKind::GreensMatrix,
            speed,
            100e-6,
            0.6,
            None,
        );
        close(s.max_force_n, r.max_force_n, 1e-3, &format!("{name}: max"));
        close(s.min_force_n, r.min_force_n, 1e-3, &format!("{name}: min"));
        close(
            s.effective_force_n,
            r.effective_force_n,
            1e-3,
            &format!("{name}: effective"),
        );
        let f = 3.0 * speed / (2.0 * PI * model.leading().wheel_radius);
        for f in [f, speed / model.track.spacing] {
            let (a, b) = (s.line_near(f).unwrap(), r.line_near(f).unwrap());
            close(
                a.amplitude_n,
                b.amplitude_n,
                1e-3,
                &format!("{name}: line {f:.1} Hz"),
            );
        }
    }
}

/// The multi-rate history under a wheel flat's impacts (50 mm long, 0.3 mm deep, 80 m/s)
/// against every tap: the extremes and effective force within 0.1 %. The lines at 0.9-1 kHz
/// (below the rail's pinned-pinned frequency, 1072 Hz; 4 lags between nodes are a fifth of
/// their period) are where it shows most: measured 0.30 % on the force lines of at least 5 %
/// of the largest and 0.18 % on the axle-box lines (block sums, the nodes' forerunner:
/// 2.82 % and 0.38 %); held to 0.6 % and 0.3 %, so that coarser nodes fail here (measured:
/// 5 lags apart 13 % and 0.39 %, 6 lags 1.65 % and 0.33 %, 8 lags the maximum off by more
/// than 0.1 %; 2 lags 0.09 % and 0.22 %, 10 ms full rate cut to 8 ms 0.48 % and 0.15 %).
#[test]
fn multi_rate_history_under_flat_impacts() {
    let model = Model::from_config(&Config::paper_default());
    let mut full_rate = model.clone();
    full_rate.numerics.tail_block = 1;
    full_rate.numerics.full_rate_memory = full_rate.numerics.memory;
    let mut flat = Excitation::new(Vec::new()).unwrap();
    flat.wheel.flats.push(Flat {
        length: 0.05,
        depth: 0.3e-3,
        start: 0.0,
        shape: FlatShape::Rounded,
    });
    let summary = |model: &Model| {
        let chunk = run_one(SolverKind::GreensMatrix, model, &flat, 80.0, 1.0, None);
        let lc = common_wavelength(
            model.track.spacing,
            model.leading().wheel_radius,
            &flat.wheel,
        );
        summarize(&chunk, 0.25, lc, true, 1000.0).unwrap()
    };
    let (s, r) = (summary(&model), summary(&full_rate));
    close(s.max_force_n, r.max_force_n, 1e-3, "max");
    close(s.effective_force_n, r.effective_force_n, 1e-3, "effective");
    assert_eq!(s.lines.len(), r.lines.len());
    let force = |s: &Summary| s.lines.iter().map(|l| l.amplitude_n).collect::<Vec<_>>();
    let axle_box = |s: &Summary| {
        let lines = s.axle_box.lines.iter();
        lines.map(|l| l.amplitude_m_per_s2).collect::<Vec<_>>()
    };
    let worst_force = worst_line_change(&force(&s), &force(&r));
    let worst_axle_box = worst_line_change(&axle_box(&s), &axle_box(&r));
    eprintln!(
        "flat at 80 m/s, nodes against every tap: force lines {:.2} %, axle-box lines {:.2} %",
        100.0 * worst_force,
        100.0 * worst_axle_box
    );
    assert!(
        worst_force > 0.0 && worst_force <= 0.006,
        "force lines {worst_force}"
    );
    assert!(worst_axle_box <= 0.003, "axle-box lines {worst_axle_box}");
}

/// The largest relative change of the lines of `reference` that reach 5 % of its largest line.
fn worst_line_change(lines: &[f64], reference: &[f64]) -> f64 {
    let largest = reference.iter().copied().fold(0.0, f64::max);
    lines
        .iter()
        .zip(reference)
        .filter(|(_, &b)| b >= 0.05 * largest)
        .map(|(a, b)| (a / b - 1.0).abs())
        .fold(0.0, f64::max)
}

/// Linear limit: for small defects the dynamic force scales with the amplitude and matches
/// the frequency-domain estimate |dr / (alpha_wheel + alpha_rail + alpha_contact)|, with the
/// rail receptance averaged along the bay (the wheel samples every phase). At 15 m/s the
/// load moves little during the rail's response; at 40 m/s the moving-load receptance already
/// departs from the stationary one by 4.6 % (measured), so the estimate holds only slowly.
#[test]
fn small_defects_follow_the_linear_frequency_domain_estimate() {
    let config = Config::paper_default();
    let model = Model::from_config(&config);
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
    let speed = 15.0;
    let a1 = run(
        &model,
        SolverKind::GreensMatrix,
        speed,
        2e-6,
        1.0,
        Some(grid.clone()),
    );
    let a2 = run(
        &model,
        SolverKind::GreensMatrix,
        speed,
        4e-6,
        1.0,
        Some(grid),
    );
    let f = 3.0 * speed / (2.0 * PI * model.leading().wheel_radius);
    let l1 = a1.line_near(f).unwrap().amplitude_n;
    let l2 = a2.line_near(f).unwrap().amplitude_n;
    close(l2 / l1, 2.0, 1e-3, "scaling with amplitude");
    let w = 2.0 * PI * f;
    let periodic = PeriodicTrack::new(model.track);
    let n = 24;
    let rail = (0..n)
        .map(|k| {
            let x = k as f64 * model.track.spacing / n as f64;
            periodic.receptance(x, x, w).unwrap()
        })
        .sum::<num_complex::Complex64>()
        / n as f64;
    let contact = 1.0 / model.contact.stiffness(model.leading().static_load);
    let estimate = 2e-6 / (model.leading().wheelset.wheel_receptance(w) + rail + contact).norm();
    close(l1, estimate, 0.02, "linear estimate");
}

/// Contact loss appears once the dynamic force would exceed the static load, and only then;
/// the force never goes negative (checked in `run`).
#[test]
fn contact_loss_only_when_the_dynamic_force_exceeds_the_static_load() {
    let model = Model::from_config(&Config::paper_default()).with_rigid_wheelset();
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
    let small = run(
        &model,
        SolverKind::GreensMatrix,
        62.0,
        100e-6,
        0.6,
        Some(grid.clone()),
    );
    assert!(small.min_force_n > 0.0 && small.contact_loss_fraction == 0.0);
    let big = run(
        &model,
        SolverKind::GreensMatrix,
        62.0,
        400e-6,
        0.6,
        Some(grid),
    );
    assert!(big.contact_loss_fraction > 0.0, "{big:?}");
    assert_eq!(big.min_force_n, 0.0);
    assert!(big.max_force_n > 1.5 * model.leading().static_load);
}

/// A speed step 62 -> 62.5 m/s (followed at 1 m/s^2, with new Green's matrices on the way)
/// leaves no spike: the largest sample-to-sample change of the force during the ramp is no
/// larger than at constant speed (+10 %), and the history carries over.
#[test]
fn speed_change_has_no_spike() {
    let model = Model::from_config(&Config::paper_default());
    let mut s = GreensMatrixSolver::new(model, &[polygon(100e-6)], 62.0).unwrap();
    let steady = s.advance(10_000).unwrap().remove(0);
    s.set_target_speed(62.5).unwrap();
    let ramp = s.advance(12_000).unwrap().remove(0);
    let before = largest_jump(&steady.force[5000..]);
    let during = largest_jump(&ramp.force);
    assert!(
        during <= 1.1 * before,
        "ramp {during} N/step vs steady {before} N/step"
    );
    let across = (ramp.force[0] - steady.force[steady.len() - 1]).abs();
    assert!(across <= 1.1 * before);
    assert!((ramp.speed[ramp.len() - 1] - 62.5).abs() < 1e-9);
    // Blended ramp: the matrices of 62, 62.25 and 62.5 m/s, not one per 0.01 m/s.
    assert!(s.cached_matrices() <= 4, "{}", s.cached_matrices());
}

/// A fast ramp (62 -> 55.1 m/s at 50 m/s^2, ending off the blending grid) with blended
/// Green's matrices (0.25 m/s apart) against exact matrices at every 0.01 m/s: the contact
/// forces agree within 0.1 % of the dynamic force range (measured 0.016 %), and leaving the blend for the exact
/// matrix at the end of the ramp makes no spike.
#[test]
fn blended_ramp_matches_exact_matrices() {
    let run = |step: f64| {
        let mut config = Config::paper_default();
        config.run.max_acceleration = 50.0;
        config.numerics.ramp_speed_step = step;
        let model = Model::from_config(&config);
        let mut s = GreensMatrixSolver::new(model, &[polygon(100e-6)], 62.0).unwrap();
        let steady = s.advance(4_000).unwrap().remove(0);
        s.set_target_speed(55.1).unwrap();
        (steady, s.advance(8_000).unwrap().remove(0))
    };
    let (steady, blended) = run(0.25);
    let (_, exact) = run(0.0);
    let range = blended.force.iter().copied().fold(f64::MIN, f64::max)
        - blended.force.iter().copied().fold(f64::MAX, f64::min);
    let worst = max_abs_difference(&blended.force, &exact.force);
    eprintln!("blended vs exact ramp: worst {worst:.1} N of a range {range:.0} N");
    assert!(worst < 1e-3 * range, "worst {worst} N of a range {range} N");
    // The ramp lasts 0.138 s = 2760 samples; look around its end.
    let end = &blended.force[2600..3000];
    let exact_end = &exact.force[2600..3000];
    assert!(
        largest_jump(end)
            <= 1.05 * largest_jump(exact_end).max(largest_jump(&steady.force[2000..])),
        "{} vs {}",
        largest_jump(end),
        largest_jump(exact_end)
    );
}

/// `reset` (the node's `~/reset`): back to the steady state of the current speed without a
/// start transient (the excitation fades in again over a hidden pre-roll), time, sample
/// index, position and wheel angle continuing. Against a solver that was never reset, after
/// a disturbance (three times the polygon, reset in the middle of the cross-fade back): the
/// forces agree within 3 % of the dynamic range in the first 50 ms (measured 2.4 %: the tail
/// of the 0.5 s raised-cosine fade-in, which a fresh start has too) and within 0.5 % 150 ms
/// later (measured 0.15 %); without the pre-roll the difference would be of the order of the
/// range itself.
#[test]
fn reset_returns_to_the_steady_state_and_time_goes_on() {
    let model = Model::from_config(&Config::paper_default());
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
    let solver = || {
        GreensMatrixSolver::with_grid(model.clone(), grid.clone(), &[polygon(100e-6)], 62.0)
            .unwrap()
    };
    let (mut reset, mut kept) = (solver(), solver());
    // Disturbed: three times the polygon for 0.6 s, then back, and reset in the cross-fade.
    reset.set_wheel(0, &polygon(300e-6).wheel, None).unwrap();
    let before = reset.advance(12_000).unwrap().remove(0);
    reset.set_wheel(0, &polygon(100e-6).wheel, None).unwrap();
    kept.advance(12_000).unwrap();
    reset.reset().unwrap();
    let after = reset.advance(4_000).unwrap().remove(0);
    let reference = kept.advance(4_000).unwrap().remove(0);
    let last = before.len() - 1;
    assert_eq!(after.first_index, before.first_index + before.len() as u64);
    let dt = 1.0 / 20_000.0;
    close(
        after.position[0] - before.position[last],
        62.0 * dt,
        1e-9,
        "position step",
    );
    let range = reference.force.iter().copied().fold(f64::MIN, f64::max)
        - reference.force.iter().copied().fold(f64::MAX, f64::min);
    let worst = |from: usize, to: usize| {
        max_abs_difference(&after.force[from..to], &reference.force[from..to])
    };
    let (first, last) = (worst(0, 1000), worst(3000, 4000));
    eprintln!("reset vs never reset: worst {first:.1} N in the first 50 ms, {last:.1} N 150 ms later, of a range {range:.0} N");
    assert!(first < 0.03 * range, "worst {first} N of a range {range} N");
    assert!(last < 0.005 * range, "worst {last} N of a range {range} N");
    assert_eq!(
        after.wheel_angle[0].to_bits(),
        reference.wheel_angle[0].to_bits()
    );
}
