//! The SIMD dot products against the plain reference kernels, on random inputs, on every path
//! this CPU has (each called directly; `WHEELRAIL_SIMD` forces one for whole runs), within the
//! bounds the kernel states: the solver's f32 pair and single row (and the one-pass kernels
//! to those, bit for bit), and the f64 dot of the anti-alias FIR.

use rand::{rngs::StdRng, RngExt, SeedableRng};
use wheelrail::kernel::{
    available, dot1_on, dot1_reference, dot2_on, dot2_reference, dot_error_bound, dot_on,
    dot_reference, error_bound, selected, Dispatch, RunTime, SimdPath,
};

/// Two kernel-like rows (1e-12 .. 1e-9 m/N, both signs) and a history of force deviations
/// (kN), `n` values each.
fn kernel_rows(rng: &mut StdRng, n: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let a = (0..n)
        .map(|_| (rng.random::<f64>() - 0.3) as f32 * 1e-9)
        .collect();
    let b = (0..n)
        .map(|_| (rng.random::<f64>() - 0.7) as f32 * 1e-10)
        .collect();
    let h = (0..n)
        .map(|_| ((rng.random::<f64>() - 0.5) * 3e4) as f32)
        .collect();
    (a, b, h)
}

#[test]
fn every_path_matches_the_reference_within_its_bound() {
    let paths = available();
    eprintln!("SIMD paths on this CPU: {paths:?}");
    assert_eq!(paths[0], SimdPath::Scalar);
    let mut rng = StdRng::seed_from_u64(42);
    for n in [0usize, 1, 7, 15, 16, 17, 31, 33, 100, 999, 1000, 1999, 4096] {
        for _ in 0..20 {
            let (a, b, h) = kernel_rows(&mut rng, n);
            let (ra, rb) = dot2_reference(&a, &b, &h);
            for &p in &paths {
                let (fa, fb) = dot2_on(p, &a, &b, &h);
                let (ba, bb) = (error_bound(p, &a, &h), error_bound(p, &b, &h));
                assert!(
                    (fa - ra).abs() <= ba,
                    "{p:?}, n {n}: {fa} vs {ra} (bound {ba})"
                );
                assert!(
                    (fb - rb).abs() <= bb,
                    "{p:?}, n {n}: {fb} vs {rb} (bound {bb})"
                );
                // One row: the same lanes, the same bound.
                let (one, reference) = (dot1_on(p, &b, &h), dot1_reference(&b, &h));
                assert_eq!(reference, rb, "the references agree");
                assert!(
                    (one - rb).abs() <= bb,
                    "{p:?}, n {n}, one row: {one} vs {rb} (bound {bb})"
                );
            }
        }
    }
}

/// The hot loops' dispatch types reach the same kernels as the path they stand for, to the
/// bit: `RunTime` the selected path, `Avx2` and `Avx512` (where the CPU has them) theirs.
#[test]
fn dispatch_types_give_the_bits_of_their_path() {
    let mut rng = StdRng::seed_from_u64(7);
    for n in [0usize, 5, 16, 203, 1000] {
        let row = |rng: &mut StdRng| -> Vec<f32> {
            (0..n).map(|_| (rng.random::<f64>() - 0.4) as f32).collect()
        };
        let (a, b, h) = (row(&mut rng), row(&mut rng), row(&mut rng));
        let bits = |(x, y): (f64, f64)| (x.to_bits(), y.to_bits());
        let selected = bits(dot2_on(selected(), &a, &b, &h));
        assert_eq!(bits(RunTime.dot2(&a, &b, &h)), selected, "run time, n {n}");
        let one = dot1_on(wheelrail::kernel::selected(), &a, &h).to_bits();
        assert_eq!(
            RunTime.dot1(&a, &h).to_bits(),
            one,
            "run time, one row, n {n}"
        );
        /// A token's kernels against its path's, called through the run-time choice.
        fn check<D: Dispatch>(d: D, path: SimdPath, (a, b, h): (&[f32], &[f32], &[f32])) {
            let bits = |(x, y): (f64, f64)| (x.to_bits(), y.to_bits());
            let n = h.len();
            let one = dot1_on(path, a, h).to_bits();
            assert_eq!(d.dot1(a, h).to_bits(), one, "{path:?}, one row, n {n}");
            let two = bits(dot2_on(path, a, b, h));
            assert_eq!(bits(d.dot2(a, b, h)), two, "{path:?}, n {n}");
        }
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(avx2) = wheelrail::kernel::Avx2::available() {
                check(avx2, SimdPath::Avx2, (&a, &b, &h));
            }
            if let Some(avx512) = wheelrail::kernel::Avx512::available() {
                check(avx512, SimdPath::Avx512, (&a, &b, &h));
            }
        }
    }
}

/// The one-pass kernels (several rows against one history, the bogie's own and cross rows)
/// give each row the bits of its own kernel on the same dispatch, for lengths around the
/// vector widths and their tails: the solver's results do not depend on which is used.
#[test]
fn one_pass_kernels_give_the_bits_of_the_separate_ones() {
    let mut rng = StdRng::seed_from_u64(11);
    fn check<D: Dispatch>(d: D, what: &str, rows: (&[f32], &[f32], &[f32]), h: &[f32]) {
        let bits = |(x, y): (f64, f64)| (x.to_bits(), y.to_bits());
        let (a, b, c) = rows;
        let n = h.len();
        let pair = bits(d.dot1_pair(a, b, h));
        assert_eq!(
            pair,
            bits((d.dot1(a, h), d.dot1(b, h))),
            "{what}, pair, n {n}"
        );
        let (two, one) = d.dot2_dot1((a, b, c), h);
        let (two_alone, one_alone) = (d.dot2(a, b, h), d.dot1(c, h));
        assert_eq!(bits(two), bits(two_alone), "{what}, rows a b, n {n}");
        assert_eq!(one.to_bits(), one_alone.to_bits(), "{what}, row c, n {n}");
    }
    for n in [
        0usize, 1, 7, 8, 15, 16, 24, 31, 32, 33, 40, 48, 56, 63, 64, 200, 203, 208, 1000,
    ] {
        let (a, b, h) = kernel_rows(&mut rng, n);
        let (c, _, _) = kernel_rows(&mut rng, n);
        check(RunTime, "run time", (&a, &b, &c), &h);
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(avx2) = wheelrail::kernel::Avx2::available() {
                check(avx2, "avx2", (&a, &b, &c), &h);
            }
            if let Some(avx512) = wheelrail::kernel::Avx512::available() {
                check(avx512, "avx512", (&a, &b, &c), &h);
            }
        }
    }
}

/// The bound is not vacuous: for 1000 taps it is below 1e-5 of the magnitude (a few hundred
/// f32 ulps), so a path that lost a term or a lane would fail the test above.
#[test]
fn the_bound_is_tight() {
    let n = 1000;
    let a = vec![0.1f32; n];
    let h = vec![1.0f32 / 3.0; n];
    let bound = error_bound(SimdPath::Scalar, &a, &h);
    let magnitude = n as f64 * 0.1f32 as f64 * (1.0f32 / 3.0) as f64;
    assert!(bound < 1e-5 * magnitude, "{bound} of {magnitude}");
}

/// The f64 dot of the node's anti-alias FIR (taps of a Kaiser low-pass: both signs, summing to
/// one; signals around a static load of tens of kN or an acceleration of a few g).
#[test]
fn every_f64_path_matches_the_reference_within_its_bound() {
    let paths = available();
    let mut rng = StdRng::seed_from_u64(7);
    for n in [0usize, 1, 3, 4, 5, 15, 16, 17, 19, 63, 100, 1003, 2001] {
        for _ in 0..20 {
            let taps: Vec<f64> = (0..n).map(|_| (rng.random::<f64>() - 0.4) * 2e-3).collect();
            let signal: Vec<f64> = (0..n)
                .map(|_| 8e4 + (rng.random::<f64>() - 0.5) * 3e4)
                .collect();
            let reference = dot_reference(&taps, &signal);
            for &p in &paths {
                let value = dot_on(p, &taps, &signal);
                let bound = dot_error_bound(p, &taps, &signal);
                assert!(
                    (value - reference).abs() <= bound,
                    "{p:?}, n {n}: {value} vs {reference} (bound {bound})"
                );
            }
        }
    }
}

/// The reference is what it claims: exact where plain f64 summation loses everything
/// (1e16 + 1 - 1e16), and the f64 bound is below 1e-12 of the magnitude for 1000 taps.
#[test]
fn the_f64_reference_is_exact_and_its_bound_tight() {
    let (a, b) = ([1e16, 1.0, -1e16], [1.0, 1.0, 1.0]);
    assert_eq!(a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>(), 0.0);
    assert_eq!(dot_reference(&a, &b), 1.0);
    let n = 1000;
    let (taps, signal) = (vec![0.1; n], vec![1.0 / 3.0; n]);
    let bound = dot_error_bound(SimdPath::Scalar, &taps, &signal);
    assert!(bound < 1e-12 * n as f64 * 0.1 / 3.0, "{bound}");
}
