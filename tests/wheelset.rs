//! The wheelset model against what physics knows independently.

use std::f64::consts::PI;
use wheelrail::config::Config;
use wheelrail::wheelset::{fe, transfer, Wheelset};

fn wheelset() -> Wheelset {
    Wheelset::from_config(&Config::paper_default().wheelset)
}

/// Two independent methods (exact transfer-matrix determinant, FE with 1 cm Timoshenko
/// elements) agree on the symmetric modes below 1.6 kHz to 0.1 % in frequency and modal mass.
#[test]
fn transfer_matrix_and_fe_modes_agree() {
    let ws = wheelset();
    let tm = transfer::symmetric_modes(&ws, 1600.0, 2.0);
    let fem = fe::symmetric_modes(&ws, 0.01, 1600.0).unwrap();
    assert!(tm.len() >= 6, "{tm:?}");
    assert_eq!(tm.len(), fem.len());
    for (a, b) in tm.iter().zip(&fem) {
        assert!(
            (a.frequency_hz - b.frequency_hz).abs() < 1e-3 * a.frequency_hz,
            "{a:?} {b:?}"
        );
        assert!(
            (a.modal_mass - b.modal_mass).abs() < 1e-3 * a.modal_mass,
            "{a:?} {b:?}"
        );
        assert!(
            (a.axle_box_ratio - b.axle_box_ratio).abs() < 1e-3 * a.axle_box_ratio.abs().max(0.1)
        );
    }
    // The first symmetric bending mode lies just below the 64.58 Hz defect frequency of the
    // paper's 62 m/s case (3 x 62 / 2.88 Hz): the reason that case is so sensitive.
    assert!(
        tm[0].frequency_hz > 60.0 && tm[0].frequency_hz < 70.0,
        "{:?}",
        tm[0]
    );
}

/// FE convergence: halving the element size moves the first modes by less than 0.1 %.
#[test]
fn fe_modes_converge_with_the_mesh() {
    let ws = wheelset();
    let coarse = fe::symmetric_modes(&ws, 0.04, 1600.0).unwrap();
    let fine = fe::symmetric_modes(&ws, 0.02, 1600.0).unwrap();
    for (a, b) in coarse.iter().zip(&fine) {
        assert!((a.frequency_hz - b.frequency_hz).abs() < 1e-3 * b.frequency_hz);
    }
}

/// The rigid term of eq 18 carries exactly the half mass of Table 1:
/// (157 kg/m x 2.2 m + 2 x 80 + 2 x 334 + 4 x 70 kg) / 2 = 726.7 kg.
#[test]
fn rigid_term_is_the_half_mass_of_table_1() {
    let ws = wheelset();
    assert!((ws.half_mass() - 726.7).abs() < 1e-9);
    let modal = ws.modal(0.02, 2000.0);
    // Far below the first mode the wheelset is a rigid mass: alpha -> -1/(M w^2) + static
    // flexibility, whose mass term dominates at 1 Hz by more than 1e3.
    let w = 2.0 * PI * 1.0;
    let alpha = modal.wheel_receptance(w);
    assert!((alpha.re * -726.7 * w * w - 1.0).abs() < 1e-3, "{alpha}");
}

/// Euler-Bernoulli limit of the axle: with a huge shear stiffness and no rotary inertia the
/// free-free bare beam (bodies removed) has its first symmetric mode at
/// beta L = 4.7300 (Blevins, Formulas for natural frequency and mode shape, table 8-1).
#[test]
fn bare_axle_euler_bernoulli_limit() {
    let mut ws = wheelset();
    ws.bodies.iter_mut().for_each(|b| {
        b.mass = 0.0;
        b.inertia = 0.0;
    });
    ws.axle.shear_modulus *= 1e6;
    ws.axle.rotary_inertia = 0.0;
    let modes = transfer::symmetric_modes(&ws, 3000.0, 2.0);
    let l = ws.length;
    let ei = ws.axle.bending_stiffness();
    let expected =
        4.730_04_f64.powi(2) / (2.0 * PI * l * l) * (ei / ws.axle.mass_per_length).sqrt();
    assert!(
        (modes[0].frequency_hz - expected).abs() < 1e-4 * expected,
        "{} vs {expected}",
        modes[0].frequency_hz
    );
}

/// h(t) of eq 18 reproduces the receptance: the discrete Fourier transform of the elastic part
/// of h equals the elastic part of the wheel receptance.
#[test]
fn green_function_transforms_to_the_receptance() {
    let modal = wheelset().modal(0.02, 2000.0);
    let dt = 1e-5;
    let n = 800_000; // 8 s: the 64 Hz mode has decayed by exp(-0.02 * 405 * 8) = 1e-28
    let h: Vec<f64> = (0..n)
        .map(|k| modal.wheel_green_elastic(k as f64 * dt))
        .collect();
    for f in [20.0, 64.0, 150.0, 300.0, 900.0] {
        let w = 2.0 * PI * f;
        let mut acc = num_complex::Complex64::new(0.0, 0.0);
        for (k, v) in h.iter().enumerate() {
            acc += num_complex::Complex64::from_polar(*v * dt, -w * k as f64 * dt);
        }
        let rigid = -1.0 / (modal.half_mass * w * w);
        let elastic = modal.wheel_receptance(w) - rigid;
        assert!(
            (acc - elastic).norm() < 2e-3 * elastic.norm(),
            "{f} Hz: {acc} vs {elastic}"
        );
    }
}

/// The axle-box cross Green's function transforms to the axle-box receptance (the virtual
/// accelerometer's transfer function), and the exact stepper's axle-box displacement equals
/// its convolution with a force that is linear between samples.
#[test]
fn axle_box_green_function_matches_receptance_and_stepper() {
    let modal = wheelset().modal(0.02, 2000.0);
    let dt = 1e-5;
    let n = 800_000;
    for f in [30.0, 64.0, 400.0] {
        let w = 2.0 * PI * f;
        let mut acc = num_complex::Complex64::new(0.0, 0.0);
        for k in 0..n {
            let t = k as f64 * dt;
            let elastic = modal.axle_box_green(t) - t / modal.half_mass;
            acc += num_complex::Complex64::from_polar(elastic * dt, -w * t);
        }
        let elastic = modal.axle_box_receptance(w) + 1.0 / (modal.half_mass * w * w);
        assert!(
            (acc - elastic).norm() < 2e-3 * elastic.norm(),
            "{f} Hz: {acc} vs {elastic}"
        );
    }
    let step = 5e-5;
    let mut s = wheelrail::wheelset::WheelsetStepper::new(&modal, step);
    let force = |k: usize| 1000.0 * (k as f64 * 0.05).sin();
    let steps = 600;
    for k in 1..=steps {
        s.advance(force(k));
    }
    let t_end = steps as f64 * step;
    let sub = 20;
    let mut z = 0.0;
    for k in 0..steps {
        for j in 0..sub {
            let frac = (j as f64 + 0.5) / sub as f64;
            let q = force(k) * (1.0 - frac) + force(k + 1) * frac;
            z += modal.axle_box_green(t_end - (k as f64 + frac) * step) * q * step / sub as f64;
        }
    }
    assert!(
        (s.axle_box_displacement() - z).abs() < 1e-3 * z.abs(),
        "{} vs {z}",
        s.axle_box_displacement()
    );
}
