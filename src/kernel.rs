//! The hot loop's arithmetic: the two dot products of eq 20 per wheel pair and step (the
//! kernel rows of the two receiver phases around the wheel, against the force history), with
//! the fastest SIMD path of the CPU chosen at run time. The build targets baseline x86-64, so
//! the AVX2+FMA and AVX-512 paths are compiled with `target_feature` and only called after
//! `is_x86_feature_detected!` said yes.
//!
//! Kernels and history are f32 (the history holds deviations from the static load, so its
//! values are small and f32 keeps them to 2 mN); each SIMD lane accumulates in f32 and the
//! lanes are summed in f64. The error against the plain reference (every product summed in
//! f64, exact for f32 inputs) is bounded by `(n / lanes + lanes) * 2^-24 * sum |a_i h_i|`
//! ([`error_bound`]); `tests/kernel.rs` pins every path the machine has to it on random
//! inputs. `WHEELRAIL_SIMD=scalar|avx2|avx512` forces a path (for tests and comparisons).

use std::sync::OnceLock;

/// A code path of the dot products.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdPath {
    /// Portable code (eight f32 accumulators per row; the compiler vectorises it for SSE2).
    Scalar,
    /// 256-bit AVX2 with fused multiply-add.
    Avx2,
    /// 512-bit AVX-512F.
    Avx512,
}

impl SimdPath {
    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Scalar => "scalar",
            SimdPath::Avx2 => "avx2",
            SimdPath::Avx512 => "avx512",
        }
    }

    /// f32 lanes summed independently (for the error bound).
    fn lanes(self) -> usize {
        match self {
            SimdPath::Scalar => 8,
            SimdPath::Avx2 => 16,
            SimdPath::Avx512 => 32,
        }
    }
}

/// The paths this CPU can run, slowest first.
pub fn available() -> Vec<SimdPath> {
    let mut paths = vec![SimdPath::Scalar];
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            paths.push(SimdPath::Avx2);
        }
        if is_x86_feature_detected!("avx512f") {
            paths.push(SimdPath::Avx512);
        }
    }
    paths
}

/// The path in use: the fastest available, or the one `WHEELRAIL_SIMD` names (if available;
/// otherwise the fastest, with a warning on stderr).
pub fn selected() -> SimdPath {
    static PATH: OnceLock<SimdPath> = OnceLock::new();
    *PATH.get_or_init(|| {
        let paths = available();
        let best = *paths.last().expect("scalar is always there");
        match std::env::var("WHEELRAIL_SIMD") {
            Ok(want) => paths
                .iter()
                .copied()
                .find(|p| p.name() == want.trim())
                .unwrap_or_else(|| {
                    eprintln!(
                        "warning: WHEELRAIL_SIMD={want} is not available here (available: {}); using {}",
                        paths.iter().map(|p| p.name()).collect::<Vec<_>>().join(", "),
                        best.name()
                    );
                    best
                }),
            Err(_) => best,
        }
    })
}

/// `(sum a_i h_i, sum b_i h_i)` on the selected path; the slices have equal lengths.
#[inline]
pub fn dot2(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
    dot2_on(selected(), a, b, h)
}

/// `(sum a_i h_i, sum b_i h_i)` on a given path (falls back to scalar where the CPU lacks it).
pub fn dot2_on(path: SimdPath, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
    assert!(a.len() == h.len() && b.len() == h.len(), "equal lengths");
    #[cfg(target_arch = "x86_64")]
    {
        match path {
            // SAFETY: each path is taken only when the CPU reports its features.
            SimdPath::Avx512 if is_x86_feature_detected!("avx512f") => unsafe {
                return x86::dot2_avx512(a, b, h);
            },
            SimdPath::Avx2
                if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") =>
            unsafe {
                return x86::dot2_avx2(a, b, h);
            },
            _ => {}
        }
    }
    let _ = path;
    dot2_scalar(a, b, h)
}

/// The plain reference: every product in f64 (exact for f32 inputs), summed in order.
pub fn dot2_reference(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
    let mut s = (0.0, 0.0);
    for i in 0..h.len() {
        s.0 += a[i] as f64 * h[i] as f64;
        s.1 += b[i] as f64 * h[i] as f64;
    }
    s
}

/// Bound of |path - reference| for one row: `(n / lanes + lanes) * 2^-24 * sum |a_i h_i|`
/// (each lane's f32 sum of about n / lanes terms, then the lanes and the tail).
pub fn error_bound(path: SimdPath, a: &[f32], h: &[f32]) -> f64 {
    let magnitude: f64 = a
        .iter()
        .zip(h)
        .map(|(x, y)| (*x as f64 * *y as f64).abs())
        .sum();
    let n = h.len();
    let lanes = path.lanes();
    (n / lanes + lanes) as f64 * f32::EPSILON as f64 * 0.5 * magnitude
}

fn dot2_scalar(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
    const LANES: usize = 8;
    let mut acc_a = [0.0f32; LANES];
    let mut acc_b = [0.0f32; LANES];
    let n = h.len() / LANES * LANES;
    for i in (0..n).step_by(LANES) {
        let (x, y, z) = (&a[i..i + LANES], &b[i..i + LANES], &h[i..i + LANES]);
        for k in 0..LANES {
            acc_a[k] += x[k] * z[k];
            acc_b[k] += y[k] * z[k];
        }
    }
    finish(&acc_a, &acc_b, a, b, h, n)
}

/// Sums the lanes in f64 and adds the tail `n..` in f64.
fn finish(acc_a: &[f32], acc_b: &[f32], a: &[f32], b: &[f32], h: &[f32], n: usize) -> (f64, f64) {
    let mut sa: f64 = acc_a.iter().map(|&v| v as f64).sum();
    let mut sb: f64 = acc_b.iter().map(|&v| v as f64).sum();
    for i in n..h.len() {
        sa += a[i] as f64 * h[i] as f64;
        sb += b[i] as f64 * h[i] as f64;
    }
    (sa, sb)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// Two rows, two 8-lane accumulators each (16 taps per iteration).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn dot2_avx2(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        let n = h.len() / 16 * 16;
        let (pa, pb, ph) = (a.as_ptr(), b.as_ptr(), h.as_ptr());
        let (mut a0, mut a1, mut b0, mut b1) = (
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
        );
        let mut i = 0;
        while i < n {
            // SAFETY: i + 16 <= n <= len of all three slices.
            unsafe {
                let h0 = _mm256_loadu_ps(ph.add(i));
                let h1 = _mm256_loadu_ps(ph.add(i + 8));
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), h0, a0);
                a1 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 8)), h1, a1);
                b0 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i)), h0, b0);
                b1 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i + 8)), h1, b1);
            }
            i += 16;
        }
        let mut la = [0.0f32; 16];
        let mut lb = [0.0f32; 16];
        // SAFETY: the arrays hold 16 floats each.
        unsafe {
            _mm256_storeu_ps(la.as_mut_ptr(), a0);
            _mm256_storeu_ps(la.as_mut_ptr().add(8), a1);
            _mm256_storeu_ps(lb.as_mut_ptr(), b0);
            _mm256_storeu_ps(lb.as_mut_ptr().add(8), b1);
        }
        super::finish(&la, &lb, a, b, h, n)
    }

    /// Two rows, two 16-lane accumulators each (32 taps per iteration).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn dot2_avx512(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        let n = h.len() / 32 * 32;
        let (pa, pb, ph) = (a.as_ptr(), b.as_ptr(), h.as_ptr());
        let (mut a0, mut a1, mut b0, mut b1) = (
            _mm512_setzero_ps(),
            _mm512_setzero_ps(),
            _mm512_setzero_ps(),
            _mm512_setzero_ps(),
        );
        let mut i = 0;
        while i < n {
            // SAFETY: i + 32 <= n <= len of all three slices.
            unsafe {
                let h0 = _mm512_loadu_ps(ph.add(i));
                let h1 = _mm512_loadu_ps(ph.add(i + 16));
                a0 = _mm512_fmadd_ps(_mm512_loadu_ps(pa.add(i)), h0, a0);
                a1 = _mm512_fmadd_ps(_mm512_loadu_ps(pa.add(i + 16)), h1, a1);
                b0 = _mm512_fmadd_ps(_mm512_loadu_ps(pb.add(i)), h0, b0);
                b1 = _mm512_fmadd_ps(_mm512_loadu_ps(pb.add(i + 16)), h1, b1);
            }
            i += 32;
        }
        let mut la = [0.0f32; 32];
        let mut lb = [0.0f32; 32];
        // SAFETY: the arrays hold 32 floats each.
        unsafe {
            _mm512_storeu_ps(la.as_mut_ptr(), a0);
            _mm512_storeu_ps(la.as_mut_ptr().add(16), a1);
            _mm512_storeu_ps(lb.as_mut_ptr(), b0);
            _mm512_storeu_ps(lb.as_mut_ptr().add(16), b1);
        }
        super::finish(&la, &lb, a, b, h, n)
    }
}
