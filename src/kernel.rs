//! The hot loop's arithmetic: the dot products of eq 20 per wheel pair and step (the kernel
//! rows of the two receiver phases around the wheel, [`dot2`], or the row of the nearest half
//! phase, [`dot1`], against the force history; for a bogie, [`Dispatch::dot1_pair`] and
//! [`Dispatch::dot2_dot1`] read one history once for a wheel's own rows and its
//! neighbour's, each row with its own kernel's bits), with
//! the fastest SIMD path of the CPU chosen at run time; and the f64 dot product of the node's
//! anti-alias FIR ([`dot`]; ~1000 taps per decimated output sample). The build targets
//! baseline x86-64, so the AVX2+FMA and AVX-512 paths are compiled with `target_feature` and
//! only called after `is_x86_feature_detected!` said yes. The solver's constant-speed loops
//! reach the kernels through a [`Dispatch`] type: [`RunTime`] (the choice above, at every
//! call), or [`Avx2`] or [`Avx512`] (a copy of the loop compiled for that path, into which
//! the kernels inline; on an AVX-512 machine its copy is 13-16 % faster per step than the
//! run-time calls, a bogie's 17-22 %).
//!
//! The solver's kernels and history are f32 (the history holds deviations from the static
//! load, so its values are small and f32 keeps them to 2 mN); each SIMD lane accumulates in
//! f32 and the lanes are summed in f64 (the rows are short since the history went multi-rate,
//! a few hundred taps, so the merge of the lanes is kept to a few vector instructions). The
//! error against the plain reference (every product summed in f64, exact for f32 inputs) is
//! bounded by `(n / lanes + lanes) * 2^-24 * sum |a_i h_i|` ([`error_bound`]; for [`dot`],
//! [`dot_error_bound`] against a compensated reference); `tests/kernel.rs` pins every path the
//! machine has to it on random inputs. `WHEELRAIL_SIMD=scalar|avx2|avx512` forces a path (for
//! tests and comparisons).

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
            SimdPath::Scalar | SimdPath::Avx2 => 8,
            SimdPath::Avx512 => 16,
        }
    }
}

/// The paths this CPU can run, slowest first.
pub fn available() -> Vec<SimdPath> {
    let mut paths = vec![SimdPath::Scalar];
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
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

/// Kernel rows as the dot products read them: f32 values whose first lies on a 64-byte
/// cache line, so that rows of a multiple of 8 values (32 bytes) are whole vectors that never
/// straddle two lines. (A `Vec<f32>` starts wherever the allocator puts it, 16-byte aligned:
/// half of such a row's 32-byte loads then span two lines. Measured on the *EPYC*, solvers
/// in one process with their matrix rows placed on purpose: one wheelset and a bogie 4.1-5.0 %
/// slower with the rows at 16 or 48 bytes past a line than at 0 or 32.) A clone is aligned
/// afresh; it prints as its values.
pub struct LineAligned {
    /// Zeros up to the line, then the values.
    buffer: Vec<f32>,
    start: usize,
}

impl LineAligned {
    const LINE_VALUES: usize = 64 / std::mem::size_of::<f32>();

    pub fn new(values: &[f32]) -> Self {
        let mut buffer: Vec<f32> = Vec::with_capacity(values.len() + Self::LINE_VALUES - 1);
        // At most LINE_VALUES - 1 values to the line (an f32 pointer is 4-byte aligned).
        let start = buffer.as_ptr().align_offset(64).min(Self::LINE_VALUES - 1);
        buffer.resize(start, 0.0);
        buffer.extend_from_slice(values);
        Self { buffer, start }
    }
}

impl std::ops::Deref for LineAligned {
    type Target = [f32];

    #[inline(always)]
    fn deref(&self) -> &[f32] {
        // SAFETY: `new` put the values after start, to the buffer's end (it never changes);
        // unchecked because every step reads rows through it.
        unsafe { self.buffer.get_unchecked(self.start..) }
    }
}

impl std::fmt::Debug for LineAligned {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(&**self, f)
    }
}

impl Clone for LineAligned {
    fn clone(&self) -> Self {
        Self::new(self)
    }
}

/// `(sum a_i h_i, sum b_i h_i)` on the selected path; the slices have equal lengths.
#[inline]
pub fn dot2(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
    assert!(a.len() == h.len() && b.len() == h.len(), "equal lengths");
    selected_dot2()(a, b, h)
}

/// `sum a_i h_i`: one kernel row against the history on the selected path (the parts of a
/// response read at one receiver phase); the same lanes and error bound as [`dot2`]'s rows.
#[inline]
pub fn dot1(a: &[f32], h: &[f32]) -> f64 {
    assert_eq!(a.len(), h.len(), "equal lengths");
    selected_dot1()(a, h)
}

/// How a hot loop reaches the SIMD code: through the run-time choice at every call
/// ([`RunTime`]), or directly ([`Avx2`]: a loop compiled with AVX2 and FMA enabled, where the
/// kernels inline into it). Both give the same bits on the same path.
pub trait Dispatch: Copy {
    /// Whether the caller runs with AVX2 and FMA (the modal stepper's vector path is then
    /// called directly).
    const AVX2: bool;
    /// [`dot2`] on this dispatch's path.
    fn dot2(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64);
    /// [`dot1`] on this dispatch's path.
    fn dot1(self, a: &[f32], h: &[f32]) -> f64;
    /// `(dot1(a, h), dot1(b, h))` with the same bits, in one pass over `h` where the path
    /// has a kernel for it (AVX2: two rows against one history, each summed in `dot1`'s
    /// order); else the two calls.
    #[inline(always)]
    fn dot1_pair(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        (self.dot1(a, h), self.dot1(b, h))
    }
    /// `(dot2(a, b, h), dot1(c, h))` with the same bits, in one pass over `h` where the path
    /// has a kernel for it (AVX2); else the two calls.
    #[inline(always)]
    fn dot2_dot1(self, (a, b, c): (&[f32], &[f32], &[f32]), h: &[f32]) -> ((f64, f64), f64) {
        (self.dot2(a, b, h), self.dot1(c, h))
    }
    /// floor(x), exact: one rounding instruction where the caller runs with AVX2 (which
    /// implies SSE4.1), [`crate::wrap::floor`] otherwise (baseline x86-64 has no rounding
    /// instruction). The same value either way, NaN and |x| >= 2^52 included.
    fn floor(self, x: f64) -> f64;
}

/// The run-time choice at every call ([`selected`]).
#[derive(Debug, Clone, Copy)]
pub struct RunTime;

impl Dispatch for RunTime {
    const AVX2: bool = false;
    #[inline(always)]
    fn dot2(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        dot2(a, b, h)
    }
    #[inline(always)]
    fn dot1(self, a: &[f32], h: &[f32]) -> f64 {
        dot1(a, h)
    }
    #[inline(always)]
    fn floor(self, x: f64) -> f64 {
        crate::wrap::floor(x)
    }
}

/// The AVX2 path, called directly: only to be had where the CPU has AVX2 and FMA (the
/// solver's loops take it where it is the selected path).
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub struct Avx2(());

#[cfg(target_arch = "x86_64")]
impl Avx2 {
    /// The token, if AVX2 is the selected path.
    pub fn selected() -> Option<Self> {
        Self::available().filter(|_| selected() == SimdPath::Avx2)
    }

    /// The token, if the CPU has AVX2 and FMA (whatever path is selected: for tests and
    /// comparisons of this path against the others).
    pub fn available() -> Option<Self> {
        avx2_fma().then_some(Self(()))
    }
}

#[cfg(target_arch = "x86_64")]
impl Dispatch for Avx2 {
    const AVX2: bool = true;
    #[inline(always)]
    fn dot2(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        assert!(a.len() == h.len() && b.len() == h.len(), "equal lengths");
        // SAFETY: an `Avx2` exists only where the CPU has AVX2 and FMA.
        unsafe { x86::dot2_avx2_inlined(a, b, h) }
    }
    #[inline(always)]
    fn dot1(self, a: &[f32], h: &[f32]) -> f64 {
        assert_eq!(a.len(), h.len(), "equal lengths");
        // SAFETY: as above.
        unsafe { x86::dot1_avx2(a, h) }
    }
    #[inline(always)]
    fn dot1_pair(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        assert!(a.len() == h.len() && b.len() == h.len(), "equal lengths");
        // SAFETY: as above.
        unsafe { x86::dot1_pair_avx2(a, b, h) }
    }
    #[inline(always)]
    fn dot2_dot1(self, (a, b, c): (&[f32], &[f32], &[f32]), h: &[f32]) -> ((f64, f64), f64) {
        assert!(
            a.len() == h.len() && b.len() == h.len() && c.len() == h.len(),
            "equal lengths"
        );
        // SAFETY: as above.
        unsafe { x86::dot2_dot1_avx2((a, b, c), h) }
    }
    #[inline(always)]
    fn floor(self, x: f64) -> f64 {
        // SAFETY: as above (AVX2 implies SSE4.1).
        unsafe { x86::floor_sse41(x) }
    }
}

/// The AVX-512 path, called directly: only to be had where the CPU has AVX-512F, and AVX2
/// and FMA as well (the modal stepper's and the wrap's vector code is AVX2's); the solver's
/// loops take it where it is the selected path.
///
/// The dot products are [`dot2`]'s and [`dot1`]'s AVX-512 kernels inlined, so the same bits
/// as [`RunTime`] on that path; a bogie's fused reads are the same kernel over three rows.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub struct Avx512(());

#[cfg(target_arch = "x86_64")]
impl Avx512 {
    /// The token, if AVX-512 is the selected path (and AVX2 and FMA are there).
    pub fn selected() -> Option<Self> {
        Self::available().filter(|_| selected() == SimdPath::Avx512)
    }

    /// The token, if the CPU has AVX-512F, AVX2 and FMA (whatever path is selected).
    pub fn available() -> Option<Self> {
        (is_x86_feature_detected!("avx512f") && avx2_fma()).then_some(Self(()))
    }
}

#[cfg(target_arch = "x86_64")]
impl Dispatch for Avx512 {
    const AVX2: bool = true;
    #[inline(always)]
    fn dot2(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        assert!(a.len() == h.len() && b.len() == h.len(), "equal lengths");
        // SAFETY: an `Avx512` exists only where the CPU has AVX-512F, AVX2 and FMA.
        let [sa, sb] = unsafe { x86::rows_avx512([a, b], h) };
        (sa, sb)
    }
    #[inline(always)]
    fn dot1(self, a: &[f32], h: &[f32]) -> f64 {
        assert_eq!(a.len(), h.len(), "equal lengths");
        // SAFETY: as above.
        unsafe { x86::rows_avx512([a], h)[0] }
    }
    #[inline(always)]
    fn dot1_pair(self, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        // A row's bits are dot1's in any number of rows (`rows_avx512`).
        self.dot2(a, b, h)
    }
    #[inline(always)]
    fn dot2_dot1(self, (a, b, c): (&[f32], &[f32], &[f32]), h: &[f32]) -> ((f64, f64), f64) {
        assert!(
            a.len() == h.len() && b.len() == h.len() && c.len() == h.len(),
            "equal lengths"
        );
        // SAFETY: as above.
        let [sa, sb, sc] = unsafe { x86::rows_avx512([a, b, c], h) };
        ((sa, sb), sc)
    }
    #[inline(always)]
    fn floor(self, x: f64) -> f64 {
        // SAFETY: as above (AVX2 implies SSE4.1).
        unsafe { x86::floor_sse41(x) }
    }
}

/// A dot-product pair behind the length check.
type Dot2 = fn(&[f32], &[f32], &[f32]) -> (f64, f64);

/// The function of the selected path, resolved once (the hot loop calls it twice per wheel
/// pair and step: no feature tests per call).
fn selected_dot2() -> Dot2 {
    static DOT2: OnceLock<Dot2> = OnceLock::new();
    *DOT2.get_or_init(|| dot2_function(selected()))
}

/// `(sum a_i h_i, sum b_i h_i)` on a given path (falls back to scalar where the CPU lacks it).
pub fn dot2_on(path: SimdPath, a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
    assert!(a.len() == h.len() && b.len() == h.len(), "equal lengths");
    dot2_function(path)(a, b, h)
}

/// The function of `path`, or the scalar one where the CPU lacks the path's features.
fn dot2_function(path: SimdPath) -> Dot2 {
    #[cfg(target_arch = "x86_64")]
    {
        if path == SimdPath::Avx512 && is_x86_feature_detected!("avx512f") {
            return |a, b, h| {
                // SAFETY: chosen only where the CPU reports AVX-512F.
                unsafe { x86::dot2_avx512(a, b, h) }
            };
        }
        if path == SimdPath::Avx2 && avx2_fma() {
            return |a, b, h| {
                // SAFETY: chosen only where the CPU reports AVX2 and FMA.
                unsafe { x86::dot2_avx2(a, b, h) }
            };
        }
    }
    let _ = path;
    dot2_scalar
}

/// [`dot1`]'s kernel behind its length check.
type Dot1 = fn(&[f32], &[f32]) -> f64;

fn selected_dot1() -> Dot1 {
    static DOT1: OnceLock<Dot1> = OnceLock::new();
    *DOT1.get_or_init(|| dot1_function(selected()))
}

/// [`dot1`] on a given path (falls back to scalar where the CPU lacks it).
pub fn dot1_on(path: SimdPath, a: &[f32], h: &[f32]) -> f64 {
    assert_eq!(a.len(), h.len(), "equal lengths");
    dot1_function(path)(a, h)
}

fn dot1_function(path: SimdPath) -> Dot1 {
    #[cfg(target_arch = "x86_64")]
    {
        if path == SimdPath::Avx512 && is_x86_feature_detected!("avx512f") {
            // SAFETY: chosen only where the CPU reports AVX-512F.
            return |a, h| unsafe { x86::dot1_avx512(a, h) };
        }
        if path == SimdPath::Avx2 && avx2_fma() {
            // SAFETY: chosen only where the CPU reports AVX2 and FMA.
            return |a, h| unsafe { x86::dot1_avx2(a, h) };
        }
    }
    let _ = path;
    dot1_scalar
}

/// Whether the selected path is not the scalar one and the CPU has AVX2 and FMA: what the
/// other hand-vectorised parts of the hot loop (the modal stepper) need.
pub fn avx2_selected() -> bool {
    static AVX2: OnceLock<bool> = OnceLock::new();
    *AVX2.get_or_init(|| selected() != SimdPath::Scalar && avx2_fma())
}

fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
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

/// The plain reference of [`dot1`]: every product in f64, summed in order.
pub fn dot1_reference(a: &[f32], h: &[f32]) -> f64 {
    a.iter().zip(h).map(|(&x, &y)| x as f64 * y as f64).sum()
}

fn dot1_scalar(a: &[f32], h: &[f32]) -> f64 {
    const LANES: usize = 8;
    let mut acc = [0.0f32; LANES];
    let n = h.len() / LANES * LANES;
    for i in (0..n).step_by(LANES) {
        let (x, z) = (&a[i..i + LANES], &h[i..i + LANES]);
        for k in 0..LANES {
            acc[k] += x[k] * z[k];
        }
    }
    finish(&acc, &acc, a, a, h, n).0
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

/// Asks for the cache line of `data[at]` (a hint: it neither reads nor faults, whatever
/// the address, so `at` may lie beyond the slice).
#[inline(always)]
pub fn prefetch<T>(data: &[T], at: usize) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch only hints the cache and never faults; SSE is part of baseline
    // x86-64.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
            data.as_ptr().wrapping_add(at).cast(),
        )
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (data, at);
}

/// `sum a_i b_i` of two f64 slices of equal length on the selected path: the anti-alias FIR
/// of the node's decimated outputs. AVX2 with FMA where the CPU has it (AVX-512 machines run
/// the AVX2 code too: the filter is a small part of the node's work), else portable code with
/// eight accumulators.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "equal lengths");
    selected_dot()(a, b)
}

/// [`dot`] on a given path (falls back to scalar where the CPU lacks it).
pub fn dot_on(path: SimdPath, a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "equal lengths");
    dot_function(path)(a, b)
}

/// An f64 dot product behind the length check.
type Dot = fn(&[f64], &[f64]) -> f64;

fn selected_dot() -> Dot {
    static DOT: OnceLock<Dot> = OnceLock::new();
    *DOT.get_or_init(|| dot_function(selected()))
}

fn dot_function(path: SimdPath) -> Dot {
    #[cfg(target_arch = "x86_64")]
    {
        if path != SimdPath::Scalar && avx2_fma() {
            return |a, b| {
                // SAFETY: chosen only where the CPU reports AVX2 and FMA.
                unsafe { x86::dot_avx2(a, b) }
            };
        }
    }
    let _ = path;
    dot_scalar
}

/// Independent f64 partial sums of a path's [`dot`] (for its error bound).
fn dot_lanes(path: SimdPath) -> usize {
    match path {
        SimdPath::Scalar => 8,
        SimdPath::Avx2 | SimdPath::Avx512 => 16,
    }
}

/// The reference for [`dot`]: the products and the running sum kept exactly by error-free
/// transformations (TwoProduct by a fused multiply-add, TwoSum), i.e. the sum as if in twice
/// the working precision, rounded once at the end (Ogita, Rump and Oishi 2005, "Accurate sum
/// and dot product", algorithm Dot2).
pub fn dot_reference(a: &[f64], b: &[f64]) -> f64 {
    let (mut sum, mut compensation) = (0.0f64, 0.0f64);
    for (&x, &y) in a.iter().zip(b) {
        let product = x * y;
        let product_error = x.mul_add(y, -product);
        let total = sum + product;
        let z = total - sum;
        let sum_error = (sum - (total - z)) + (product - z);
        sum = total;
        compensation += sum_error + product_error;
    }
    sum + compensation
}

/// Bound of |path - reference| for [`dot`]: `(n / lanes + lanes + 2) * 2^-53 * sum |a_i b_i|`
/// (each partial sum of about n / lanes products, then the partial sums and the tail, then the
/// reference's own rounding).
pub fn dot_error_bound(path: SimdPath, a: &[f64], b: &[f64]) -> f64 {
    let magnitude: f64 = a.iter().zip(b).map(|(x, y)| (x * y).abs()).sum();
    let lanes = dot_lanes(path);
    (a.len() / lanes + lanes + 2) as f64 * f64::EPSILON * 0.5 * magnitude
}

fn dot_scalar(a: &[f64], b: &[f64]) -> f64 {
    const LANES: usize = 8;
    let mut acc = [0.0; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..LANES {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// floor(x) by `roundsd` (round towards minus infinity, no precision exception).
    #[target_feature(enable = "sse4.1")]
    #[inline]
    pub unsafe fn floor_sse41(x: f64) -> f64 {
        let v = _mm_set_sd(x);
        _mm_cvtsd_f64(_mm_round_sd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(v, v))
    }

    /// Two rows, two 8-lane accumulators each (16 taps per iteration), then one 8-tap step;
    /// the accumulators are merged in f32 and the 8 lanes summed in f64, the last < 8 taps
    /// added in f64.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn dot2_avx2(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        // SAFETY: this function's own target features.
        unsafe { dot2_avx2_inlined(a, b, h) }
    }

    /// The body of [`dot2_avx2`], inlined into loops compiled for AVX2 (the function itself
    /// is not: `#[inline(always)]` is refused with `#[target_feature]`, and the compiler
    /// left it a call, with the loop's registers saved around it).
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA; fast only where the caller is compiled with them.
    #[inline(always)]
    pub unsafe fn dot2_avx2_inlined(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        let len = h.len();
        let (pa, pb, ph) = (a.as_ptr(), b.as_ptr(), h.as_ptr());
        let (mut a0, mut a1, mut b0, mut b1) = (
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
        );
        let mut i = 0;
        // SAFETY (every load below): i + width <= len, the length of all three slices.
        // 32 taps per iteration into the same two accumulators per row as 16 would (the
        // compiler's own unrolling of a 16-tap loop, written out: it leaves a loop whose
        // start varies rolled up); `i < end32` is `i + 32 <= len` with one induction
        // variable (the compiler kept `i + 32` in a second one).
        let end32 = len.saturating_sub(31);
        while i < end32 {
            unsafe {
                let h0 = _mm256_loadu_ps(ph.add(i));
                let h1 = _mm256_loadu_ps(ph.add(i + 8));
                let h2 = _mm256_loadu_ps(ph.add(i + 16));
                let h3 = _mm256_loadu_ps(ph.add(i + 24));
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), h0, a0);
                a1 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 8)), h1, a1);
                b0 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i)), h0, b0);
                b1 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i + 8)), h1, b1);
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 16)), h2, a0);
                a1 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 24)), h3, a1);
                b0 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i + 16)), h2, b0);
                b1 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i + 24)), h3, b1);
            }
            i += 32;
        }
        if i + 16 <= len {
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
        if i + 8 <= len {
            unsafe {
                let h0 = _mm256_loadu_ps(ph.add(i));
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), h0, a0);
                b0 = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i)), h0, b0);
            }
            i += 8;
        }
        let (mut sa, mut sb) = (
            lanes_sum_avx2(_mm256_add_ps(a0, a1)),
            lanes_sum_avx2(_mm256_add_ps(b0, b1)),
        );
        // The last < 8 taps.
        for k in i..len {
            sa += a[k] as f64 * h[k] as f64;
            sb += b[k] as f64 * h[k] as f64;
        }
        (sa, sb)
    }

    /// The 8 f32 lanes of `v` summed in f64.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn lanes_sum_avx2(v: __m256) -> f64 {
        let wide = _mm256_add_pd(
            _mm256_cvtps_pd(_mm256_castps256_ps128(v)),
            _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1)),
        );
        let pair = _mm_add_pd(_mm256_castpd256_pd128(wide), _mm256_extractf128_pd(wide, 1));
        _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)))
    }

    /// A row's four accumulators merged pairwise in f32, then their lanes summed in f64
    /// (`dot1`'s merge, shared by the kernels that must give its bits).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn lanes_sum4_avx2(r: [__m256; 4]) -> f64 {
        lanes_sum_avx2(_mm256_add_ps(
            _mm256_add_ps(r[0], r[1]),
            _mm256_add_ps(r[2], r[3]),
        ))
    }

    /// One row, four 8-lane accumulators (32 taps per iteration: the same multiply-adds in
    /// flight as [`dot2_avx2`]'s two rows), 8-tap steps into the first, the last < 8 taps in
    /// f64; the accumulators are merged in f32 and the lanes summed in f64.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn dot1_avx2(a: &[f32], h: &[f32]) -> f64 {
        let len = h.len();
        let (pa, ph) = (a.as_ptr(), h.as_ptr());
        let z = _mm256_setzero_ps();
        let (mut a0, mut a1, mut a2, mut a3) = (z, z, z, z);
        let mut i = 0;
        // SAFETY (every load below): i + width <= len, the length of both slices
        // (`end32` as in `dot2_avx2`).
        let end32 = len.saturating_sub(31);
        while i < end32 {
            unsafe {
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), _mm256_loadu_ps(ph.add(i)), a0);
                let (x, y) = (pa.add(i + 8), ph.add(i + 8));
                a1 = _mm256_fmadd_ps(_mm256_loadu_ps(x), _mm256_loadu_ps(y), a1);
                let (x, y) = (pa.add(i + 16), ph.add(i + 16));
                a2 = _mm256_fmadd_ps(_mm256_loadu_ps(x), _mm256_loadu_ps(y), a2);
                let (x, y) = (pa.add(i + 24), ph.add(i + 24));
                a3 = _mm256_fmadd_ps(_mm256_loadu_ps(x), _mm256_loadu_ps(y), a3);
            }
            i += 32;
        }
        while i + 8 <= len {
            unsafe {
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), _mm256_loadu_ps(ph.add(i)), a0);
            }
            i += 8;
        }
        let mut sum = lanes_sum4_avx2([a0, a1, a2, a3]);
        // The last < 8 taps.
        for k in i..len {
            sum += a[k] as f64 * h[k] as f64;
        }
        sum
    }

    /// [`dot1_avx2`] of two rows against one history in one pass (the history loaded once
    /// for both): each row's accumulators, their order and their merge as `dot1_avx2`'s, so
    /// the same bits. Inlined into the loops compiled for AVX2 that call it (the bogie's),
    /// like [`dot2_avx2_inlined`]: as `#[target_feature]` functions, the compiler had left
    /// both it and [`dot2_dot1_avx2`] calls, their slices passed through memory (the
    /// bogie's step 3 % slower).
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA; fast only where the caller is compiled with them.
    #[inline(always)]
    pub unsafe fn dot1_pair_avx2(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        let len = h.len();
        let (pa, pb, ph) = (a.as_ptr(), b.as_ptr(), h.as_ptr());
        let z = _mm256_setzero_ps();
        let (mut ra, mut rb) = ([z; 4], [z; 4]);
        let mut i = 0;
        // SAFETY (every load below): i + width <= len, the length of all three slices.
        let end32 = len.saturating_sub(31);
        while i < end32 {
            for k in 0..4 {
                unsafe {
                    let hk = _mm256_loadu_ps(ph.add(i + 8 * k));
                    ra[k] = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 8 * k)), hk, ra[k]);
                    rb[k] = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i + 8 * k)), hk, rb[k]);
                }
            }
            i += 32;
        }
        while i + 8 <= len {
            unsafe {
                let h0 = _mm256_loadu_ps(ph.add(i));
                ra[0] = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), h0, ra[0]);
                rb[0] = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i)), h0, rb[0]);
            }
            i += 8;
        }
        let (mut sa, mut sb) = (lanes_sum4_avx2(ra), lanes_sum4_avx2(rb));
        for k in i..len {
            sa += a[k] as f64 * h[k] as f64;
            sb += b[k] as f64 * h[k] as f64;
        }
        (sa, sb)
    }

    /// [`dot2_avx2`] of rows `a`, `b` and [`dot1_avx2`] of row `c` against one history in
    /// one pass (the history loaded once for the three): each row's accumulators, their
    /// order and their merge as in its own kernel, so the same bits. Inlined into the loops
    /// compiled for AVX2 that call it, as [`dot1_pair_avx2`].
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA; fast only where the caller is compiled with them.
    #[inline(always)]
    pub unsafe fn dot2_dot1_avx2(
        (a, b, c): (&[f32], &[f32], &[f32]),
        h: &[f32],
    ) -> ((f64, f64), f64) {
        let len = h.len();
        let (pa, pb, pc, ph) = (a.as_ptr(), b.as_ptr(), c.as_ptr(), h.as_ptr());
        let z = _mm256_setzero_ps();
        // dot2's two accumulators per row, dot1's four.
        let (mut ra, mut rb, mut rc) = ([z; 2], [z; 2], [z; 4]);
        let mut i = 0;
        // SAFETY (every load below): i + width <= len, the length of all four slices.
        let end32 = len.saturating_sub(31);
        while i < end32 {
            for k in 0..4 {
                unsafe {
                    let hk = _mm256_loadu_ps(ph.add(i + 8 * k));
                    // dot2: taps i and i + 16 into the first, i + 8 and i + 24 the second.
                    ra[k % 2] = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 8 * k)), hk, ra[k % 2]);
                    rb[k % 2] = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i + 8 * k)), hk, rb[k % 2]);
                    rc[k] = _mm256_fmadd_ps(_mm256_loadu_ps(pc.add(i + 8 * k)), hk, rc[k]);
                }
            }
            i += 32;
        }
        // The last < 32 taps in 8-tap vectors: dot2 takes 16 then 8 (first, second, first
        // accumulator), dot1 all of them into its first.
        let mut k = 0;
        while i + 8 <= len {
            unsafe {
                let h0 = _mm256_loadu_ps(ph.add(i));
                ra[k % 2] = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), h0, ra[k % 2]);
                rb[k % 2] = _mm256_fmadd_ps(_mm256_loadu_ps(pb.add(i)), h0, rb[k % 2]);
                rc[0] = _mm256_fmadd_ps(_mm256_loadu_ps(pc.add(i)), h0, rc[0]);
            }
            i += 8;
            k += 1;
        }
        let (mut sa, mut sb) = (
            lanes_sum_avx2(_mm256_add_ps(ra[0], ra[1])),
            lanes_sum_avx2(_mm256_add_ps(rb[0], rb[1])),
        );
        let mut sc = lanes_sum4_avx2(rc);
        for k in i..len {
            sa += a[k] as f64 * h[k] as f64;
            sb += b[k] as f64 * h[k] as f64;
            sc += c[k] as f64 * h[k] as f64;
        }
        ((sa, sb), sc)
    }

    /// Four 4-lane f64 accumulators (16 products per iteration), then 4-wide steps into the
    /// first, the last < 4 products in scalar; the accumulators are summed pairwise.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn dot_avx2(a: &[f64], b: &[f64]) -> f64 {
        let len = a.len().min(b.len());
        let (pa, pb) = (a.as_ptr(), b.as_ptr());
        let mut acc = [_mm256_setzero_pd(); 4];
        let mut i = 0;
        // SAFETY (every load below): i + width <= len, the length of both slices.
        while i + 16 <= len {
            for (k, sum) in acc.iter_mut().enumerate() {
                let at = i + 4 * k;
                unsafe {
                    *sum = _mm256_fmadd_pd(
                        _mm256_loadu_pd(pa.add(at)),
                        _mm256_loadu_pd(pb.add(at)),
                        *sum,
                    );
                }
            }
            i += 16;
        }
        while i + 4 <= len {
            unsafe {
                acc[0] = _mm256_fmadd_pd(
                    _mm256_loadu_pd(pa.add(i)),
                    _mm256_loadu_pd(pb.add(i)),
                    acc[0],
                );
            }
            i += 4;
        }
        let wide = _mm256_add_pd(_mm256_add_pd(acc[0], acc[1]), _mm256_add_pd(acc[2], acc[3]));
        let pair = _mm_add_pd(_mm256_castpd256_pd128(wide), _mm256_extractf128_pd(wide, 1));
        let mut sum = _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)));
        for k in i..len {
            sum += a[k] * b[k];
        }
        sum
    }

    /// Two rows, two 16-lane accumulators each (32 taps per iteration), then one 16-tap step
    /// and the last < 16 taps by masked loads; the accumulators are merged in f32 and the 16
    /// lanes summed in f64 ([`rows_avx512`] of two rows).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn dot2_avx512(a: &[f32], b: &[f32], h: &[f32]) -> (f64, f64) {
        // SAFETY: this function's own target feature.
        let [sa, sb] = unsafe { rows_avx512([a, b], h) };
        (sa, sb)
    }

    /// One row: [`dot2_avx512`] for one row ([`rows_avx512`] of one).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn dot1_avx512(a: &[f32], h: &[f32]) -> f64 {
        // SAFETY: this function's own target feature.
        unsafe { rows_avx512([a], h)[0] }
    }

    /// `N` rows against one history in one pass (the history loaded once for all), each row
    /// with two 16-lane accumulators: taps `i .. i + 16` of each 32 into the first, `i + 16
    /// .. i + 32` into the second, then one 16-tap step into the first and the last < 16
    /// taps by masked loads into the second; the two merged in f32, the 16 lanes summed in
    /// f64. Each row's arithmetic is the same whatever `N`, so [`dot1_avx512`],
    /// [`dot2_avx512`] and the bogie's fused reads give a row the same bits. Inlined into
    /// the loops compiled for AVX-512 (as [`dot2_avx2_inlined`]).
    ///
    /// # Safety
    /// The CPU has AVX-512F; fast only where the caller is compiled with it. Every row is as
    /// long as `h`.
    #[inline(always)]
    pub unsafe fn rows_avx512<const N: usize>(rows: [&[f32]; N], h: &[f32]) -> [f64; N] {
        let len = h.len();
        let ph = h.as_ptr();
        let p = rows.map(<[f32]>::as_ptr);
        let (mut first, mut second) = ([_mm512_setzero_ps(); N], [_mm512_setzero_ps(); N]);
        let mut i = 0;
        // SAFETY (every load below): i + width <= len, the length of every slice; the
        // masked loads touch only the lanes below len.
        while i + 32 <= len {
            unsafe {
                let h0 = _mm512_loadu_ps(ph.add(i));
                let h1 = _mm512_loadu_ps(ph.add(i + 16));
                for r in 0..N {
                    first[r] = _mm512_fmadd_ps(_mm512_loadu_ps(p[r].add(i)), h0, first[r]);
                    second[r] = _mm512_fmadd_ps(_mm512_loadu_ps(p[r].add(i + 16)), h1, second[r]);
                }
            }
            i += 32;
        }
        if i + 16 <= len {
            unsafe {
                let h0 = _mm512_loadu_ps(ph.add(i));
                for r in 0..N {
                    first[r] = _mm512_fmadd_ps(_mm512_loadu_ps(p[r].add(i)), h0, first[r]);
                }
            }
            i += 16;
        }
        if i < len {
            let mask: __mmask16 = (1u16 << (len - i)) - 1;
            unsafe {
                let h1 = _mm512_maskz_loadu_ps(mask, ph.add(i));
                for r in 0..N {
                    let x = _mm512_maskz_loadu_ps(mask, p[r].add(i));
                    second[r] = _mm512_fmadd_ps(x, h1, second[r]);
                }
            }
        }
        let mut sums = [0.0; N];
        for r in 0..N {
            sums[r] = lanes_sum_avx512(_mm512_add_ps(first[r], second[r]));
        }
        sums
    }

    /// The 16 f32 lanes of `v` summed in f64.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn lanes_sum_avx512(v: __m512) -> f64 {
        let low = _mm512_cvtps_pd(_mm512_castps512_ps256(v));
        let high = _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd(
            _mm512_castps_pd(v),
            1,
        )));
        _mm512_reduce_add_pd(_mm512_add_pd(low, high))
    }
}

#[cfg(test)]
mod tests {
    use super::LineAligned;

    /// The values as given, from a 64-byte boundary, in the aligned copy and in its clone,
    /// whatever the allocator's placement (many sizes, kept alive, so that the allocations
    /// land at different offsets).
    #[test]
    fn line_aligned_rows_start_on_a_cache_line() {
        let rows: Vec<LineAligned> = (0..64)
            .map(|n| {
                let values: Vec<f32> = (0..n * 13).map(|k| k as f32 * 0.5 - 3.0).collect();
                let aligned = LineAligned::new(&values);
                assert_eq!(&*aligned, values.as_slice());
                aligned
            })
            .collect();
        for row in rows.iter().chain(rows.clone().iter()) {
            assert_eq!(row.as_ptr() as usize % 64, 0, "a row of {}", row.len());
        }
    }
}
