//! A height profile sampled on a uniform grid and read by linear interpolation: the form in
//! which every excitation reaches the solvers (one table lookup per step, whatever the
//! defect), and on which the contact filter acts.

use crate::wrap::{index_f64, Period};

/// Uniformly sampled profile. Periodic profiles repeat every `values.len() * spacing`;
/// others are zero outside `[origin, origin + (len - 1) spacing]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledProfile {
    pub origin: f64,
    pub spacing: f64,
    pub values: Vec<f64>,
    pub periodic: bool,
}

impl SampledProfile {
    /// Samples `f` at `origin + i spacing`, i = 0..n.
    pub fn sample(
        origin: f64,
        spacing: f64,
        n: usize,
        periodic: bool,
        f: impl Fn(f64) -> f64,
    ) -> Self {
        Self {
            origin,
            spacing,
            values: (0..n).map(|i| f(origin + i as f64 * spacing)).collect(),
            periodic,
        }
    }

    /// Period of a periodic profile, extent of the others [m].
    pub fn length(&self) -> f64 {
        let n = self.values.len();
        if self.periodic {
            index_f64(n) * self.spacing
        } else {
            index_f64(n.saturating_sub(1)) * self.spacing
        }
    }

    /// End of a non-periodic profile (beyond it the profile is zero) [m].
    pub fn end(&self) -> f64 {
        self.origin + self.length()
    }

    /// Linear interpolation at `x`.
    pub fn value_at(&self, x: f64) -> f64 {
        let n = self.values.len();
        if n == 0 {
            return 0.0;
        }
        let mut u = (x - self.origin) / self.spacing;
        if self.periodic {
            // The wheel's arc comes in already within one revolution: no division then.
            if !(0.0..index_f64(n)).contains(&u) {
                u = crate::wrap::wrap(u, index_f64(n));
            }
        } else if !(0.0..=index_f64(n - 1)).contains(&u) {
            return 0.0;
        }
        // u >= 0 here (a NaN gives a NaN either way).
        let i = crate::wrap::index_below(u, n);
        let f = u - index_f64(i);
        let j = if i + 1 == n {
            if self.periodic {
                0
            } else {
                return self.values[i];
            }
        } else {
            i + 1
        };
        self.values[i] + f * (self.values[j] - self.values[i])
    }

    /// The profile convolved with symmetric `weights` (odd length, centred, summing to 1):
    /// periodic profiles wrap around; others grow by the half-width at both ends.
    pub fn filtered(&self, weights: &[f64]) -> Self {
        let half = weights.len() / 2;
        if half == 0 || self.values.is_empty() {
            return self.clone();
        }
        let n = self.values.len();
        if self.periodic {
            // The table with `half` wrapped samples at both ends, so that every window is one
            // contiguous slice (a 2^20-sample roughness table through a 50-sample patch:
            // 0.1 s with a remainder per product, a few ms like this).
            let wrapped: Vec<f64> = if half < n {
                let mut w = Vec::with_capacity(n + 2 * half);
                w.extend_from_slice(&self.values[n - half..]);
                w.extend_from_slice(&self.values);
                w.extend_from_slice(&self.values[..half]);
                w
            } else {
                (0..n + 2 * half)
                    .map(|i| self.values[(i + n - half % n) % n])
                    .collect()
            };
            return Self {
                values: convolve_valid(&wrapped, weights),
                ..self.clone()
            };
        }
        let padded = |i: isize| -> f64 {
            if i < 0 || i >= n as isize {
                0.0
            } else {
                self.values[i as usize]
            }
        };
        let values = (0..n + 2 * half)
            .map(|i| {
                weights
                    .iter()
                    .enumerate()
                    .map(|(k, w)| w * padded(i as isize + k as isize - 2 * half as isize))
                    .sum()
            })
            .collect();
        Self {
            origin: self.origin - half as f64 * self.spacing,
            spacing: self.spacing,
            values,
            periodic: false,
        }
    }
}

/// Tables of at most this many samples (64 kB) are left to the cache as they are
/// ([`ProfileLookup::prefetch`]).
const PREFETCHED_ABOVE: usize = 8192;

/// f64 samples in a 64-byte cache line.
const SAMPLES_PER_LINE: usize = 8;

/// [`prefetch`] of every cache line that `values` lies in.
#[inline(always)]
fn prefetch_lines(values: &[f64]) {
    let mut k = 0;
    while k < values.len() {
        prefetch(&values[k]);
        k += SAMPLES_PER_LINE;
    }
    // The last line, where the slice starts within a line and ends within another.
    if let Some(last) = values.last() {
        prefetch(last);
    }
}

/// A hint to bring `value`'s cache line into the first-level cache only (non-temporal;
/// none but on x86-64).
#[inline(always)]
fn prefetch(value: &f64) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing and the pointer is a reference's (SSE, part of
    // baseline x86-64).
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_NTA};
        _mm_prefetch::<_MM_HINT_NTA>((value as *const f64).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

/// A [`SampledProfile`] as the solvers read it at every step: its values with one more
/// appended (the first again for a periodic profile, the last for the others), so that the
/// interpolation's second sample needs no test; the same values as
/// [`SampledProfile::value_at`] (its reference; unit test
/// `lookup_gives_the_bits_of_the_profile`).
#[derive(Debug, Clone)]
pub struct ProfileLookup {
    origin: f64,
    spacing: f64,
    /// The samples' count (periodic) or the last sample's index (the others), as f64.
    limit: f64,
    /// `limit` with its reciprocal, for a periodic profile's wrap (a division per lookup
    /// otherwise: a rail's position leaves the first period and never comes back).
    turn: Period,
    /// The samples and the one appended (an empty profile: two zeros, not periodic).
    values: Vec<f64>,
    periodic: bool,
}

impl From<&SampledProfile> for ProfileLookup {
    fn from(p: &SampledProfile) -> Self {
        let (Some(&first), Some(&last)) = (p.values.first(), p.values.last()) else {
            return Self {
                origin: 0.0,
                spacing: 1.0,
                limit: 0.0,
                turn: Period::new(1.0),
                values: vec![0.0; 2],
                periodic: false,
            };
        };
        let n = p.values.len();
        let mut values = Vec::with_capacity(n + 1);
        values.extend_from_slice(&p.values);
        values.push(if p.periodic { first } else { last });
        let limit = index_f64(if p.periodic { n } else { n - 1 });
        Self {
            origin: p.origin,
            spacing: p.spacing,
            limit,
            turn: Period::new(limit),
            values,
            periodic: p.periodic,
        }
    }
}

impl ProfileLookup {
    /// Linear interpolation at `x`, as [`SampledProfile::value_at`].
    #[inline(always)]
    pub fn value_at(&self, x: f64) -> f64 {
        let mut u = (x - self.origin) / self.spacing;
        if self.periodic {
            if !(0.0..self.limit).contains(&u) {
                u = self.turn.wrap_counted_by(u, crate::wrap::floor).0;
            }
        } else if !(0.0..=self.limit).contains(&u) {
            return 0.0;
        }
        // u >= 0 here (a NaN gives a NaN either way).
        let i = crate::wrap::index_below(u, self.values.len() - 1);
        let f = u - index_f64(i);
        // SAFETY: i <= len - 2 (`index_below`; len >= 2 by construction), so i + 1 < len:
        // the appended sample at most.
        let (a, b) = unsafe {
            (
                *self.values.get_unchecked(i),
                *self.values.get_unchecked(i + 1),
            )
        };
        a + f * (b - a)
    }

    /// Asks the CPU to bring the samples that `value_at` reads between `from` and `to`
    /// (`to >= from`, less than a period apart) into its first-level cache, without keeping
    /// them in the others, where the table is larger than [`PREFETCHED_ABOVE`] samples. A
    /// rail's table (2^20 samples for roughness) is read a few samples a step apart, a new
    /// cache line every step: streamed through the second-level cache, it had pushed out the
    /// Green's matrix rows that the step reads (a 300 m table cost the solver's step +15 %,
    /// a 1 m one +5 %; with this, +9 %). Nothing where the range is not finite; no effect on
    /// any value.
    pub fn prefetch(&self, from: f64, to: f64) {
        let n = self.values.len();
        if n <= PREFETCHED_ABOVE {
            return;
        }
        let mut u = (from - self.origin) / self.spacing;
        if self.periodic && !(0.0..self.limit).contains(&u) {
            u = self.turn.wrap_counted_by(u, crate::wrap::floor).0;
        }
        let span = (to - from) / self.spacing;
        if !((0.0..self.limit).contains(&u) && (0.0..self.limit).contains(&span)) {
            return;
        }
        // `value_at` reads samples floor(v) and floor(v) + 1 for v in [u, u + span]: up to
        // first + floor(span) + 2. From the first to the table's end, then (a periodic
        // table) on from its start.
        let first = crate::wrap::index_below(u, n);
        let end = first + crate::wrap::index_below(span, n) + 3;
        prefetch_lines(&self.values[first..end.min(n)]);
        if self.periodic && end > n {
            prefetch_lines(&self.values[..(end - n + 1).min(n)]);
        }
    }

    /// Whether [`Self::values_at_avx2`] reads it (its indices fit a gather's 32-bit lanes).
    pub fn has_lanes(&self) -> bool {
        self.values.len() <= i32::MAX as usize
    }

    /// [`Self::value_at`] in four lanes: the same operations lane by lane (the wrap's floor
    /// by the rounding instruction, the same values), so the same bits (unit test
    /// `lanes_give_the_bits_of_the_lookup`).
    ///
    /// # Safety
    /// The CPU must have AVX2, and [`Self::has_lanes`] must hold.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn values_at_avx2(
        &self,
        x: std::arch::x86_64::__m256d,
    ) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::*;
        let limit = _mm256_set1_pd(self.limit);
        let u = _mm256_div_pd(
            _mm256_sub_pd(x, _mm256_set1_pd(self.origin)),
            _mm256_set1_pd(self.spacing),
        );
        let from_start = _mm256_cmp_pd::<_CMP_GE_OQ>(u, _mm256_setzero_pd());
        let (u, within) = if self.periodic {
            let inside = _mm256_and_pd(from_start, _mm256_cmp_pd::<_CMP_LT_OQ>(u, limit));
            if _mm256_movemask_pd(inside) == 0b1111 {
                (u, None)
            } else {
                let wrapped = self.turn.wrap_counted_avx2(u).0;
                (_mm256_blendv_pd(wrapped, u, inside), None)
            }
        } else {
            let inside = _mm256_and_pd(from_start, _mm256_cmp_pd::<_CMP_LE_OQ>(u, limit));
            (u, Some(inside))
        };
        // `index_below`: the truncation's "indefinite" (NaN, |u| >= 2^31) and negative values
        // are above len - 2 < 2^31 unsigned, as in 64 bits.
        let last = _mm_set1_epi32((self.values.len() - 2) as i32);
        let i = _mm_min_epu32(_mm256_cvttpd_epi32(u), last);
        let f = _mm256_sub_pd(u, _mm256_cvtepi32_pd(i));
        let at = self.values.as_ptr();
        // SAFETY: every index <= len - 2, so the next sample is within the values.
        let (a, b) = unsafe {
            (
                _mm256_i32gather_pd::<8>(at, i),
                _mm256_i32gather_pd::<8>(at.add(1), i),
            )
        };
        let value = _mm256_add_pd(a, _mm256_mul_pd(f, _mm256_sub_pd(b, a)));
        // Beyond a profile that does not repeat: +0.0, as `value_at`'s.
        within.map_or(value, |inside| _mm256_and_pd(value, inside))
    }
}

/// What [`SampledProfile::filtered`] with symmetric `weights` does to a cosine of `theta`
/// radians per sample (wavenumber times spacing): it scales it by
/// `w_h + 2 sum_m w_(h+m) cos(m theta)` (h the centre; real, the weights being symmetric),
/// summed by Clenshaw's recurrence (one cosine, three flops per weight).
pub fn filter_response(weights: &[f64], theta: f64) -> f64 {
    let mut response = [0.0];
    filter_responses(weights, &[theta], &mut response);
    response[0]
}

/// [`filter_response`] at every angle of `thetas`, into `responses`: eight at a time, so
/// that eight independent recurrences fill the pipeline (one alone waits on its own
/// latency at every weight); the same arithmetic per angle, so the same bits.
pub fn filter_responses(weights: &[f64], thetas: &[f64], responses: &mut [f64]) {
    const LANES: usize = 8;
    let half = weights.len() / 2;
    let tail = &weights[half + 1..];
    let one_group = |thetas: &[f64], out: &mut [f64]| {
        let mut x = [0.0; LANES];
        for (x, theta) in x.iter_mut().zip(thetas) {
            *x = theta.cos();
        }
        let (mut b1, mut b2) = ([0.0; LANES], [0.0; LANES]);
        for &w in tail.iter().rev() {
            for lane in 0..LANES {
                (b1[lane], b2[lane]) = (2.0 * w + 2.0 * x[lane] * b1[lane] - b2[lane], b1[lane]);
            }
        }
        for (lane, out) in out.iter_mut().enumerate() {
            *out = weights[half] + x[lane] * b1[lane] - b2[lane];
        }
    };
    for (thetas, out) in thetas.chunks(LANES).zip(responses.chunks_mut(LANES)) {
        one_group(thetas, out);
    }
}

/// [`SampledProfile::filtered`]'s values for a periodic table that is zero but for a few
/// stretches (a wheel's flats): only the outputs whose window meets a non-zero sample are
/// summed, each as `filtered` sums it (in the order of the weights, from -0.0: the same
/// bits); the others are 0.
pub(crate) fn convolve_periodic_sparse(values: &[f64], weights: &[f64]) -> Vec<f64> {
    let n = values.len();
    let half = weights.len() / 2;
    // Output i reads values[(i + k - half) mod n], k = 0 .. weights.len(); so sample j is
    // read by the outputs (j + half - k) mod n.
    let at = |i: usize, k: usize| (i + k + n * (half / n + 1) - half) % n;
    let mut reached = vec![false; n];
    for (j, _) in values.iter().enumerate().filter(|(_, v)| **v != 0.0) {
        for k in 0..weights.len().min(n) {
            reached[at(j + 2 * half, n - k)] = true;
        }
    }
    let mut out = vec![0.0; n];
    for (i, o) in out.iter_mut().enumerate().filter(|(i, _)| reached[*i]) {
        *o = weights
            .iter()
            .enumerate()
            .map(|(k, w)| w * values[at(i, k)])
            .sum();
    }
    out
}

/// `out[i] = sum over k of weights[k] * input[i + k]` for every full window, each sum taken
/// in the order of k from -0.0 (as `Iterator::sum` does: the same bits), eight outputs at a
/// time so that the products vectorise across outputs: with AVX or AVX-512 where the CPU has
/// it (chosen at run time; multiplies and adds stay separate, no FMA, so every path gives the
/// same bits).
fn convolve_valid(input: &[f64], weights: &[f64]) -> Vec<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F.
            return unsafe { convolve_valid_avx512(input, weights) };
        }
        if is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX.
            return unsafe { convolve_valid_avx(input, weights) };
        }
    }
    convolve_valid_generic(input, weights)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn convolve_valid_avx512(input: &[f64], weights: &[f64]) -> Vec<f64> {
    convolve_valid_generic(input, weights)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn convolve_valid_avx(input: &[f64], weights: &[f64]) -> Vec<f64> {
    convolve_valid_generic(input, weights)
}

#[inline(always)]
fn convolve_valid_generic(input: &[f64], weights: &[f64]) -> Vec<f64> {
    const LANES: usize = 8;
    let n = input.len() + 1 - weights.len();
    let mut out = vec![0.0; n];
    let mut blocks = out.chunks_exact_mut(LANES);
    let mut start = 0;
    for block in &mut blocks {
        let mut acc = [-0.0f64; LANES];
        for (k, &w) in weights.iter().enumerate() {
            let x = &input[start + k..start + k + LANES];
            for l in 0..LANES {
                acc[l] += w * x[l];
            }
        }
        block.copy_from_slice(&acc);
        start += LANES;
    }
    for (l, o) in blocks.into_remainder().iter_mut().enumerate() {
        let i = start + l;
        *o = weights.iter().zip(&input[i..]).map(|(w, x)| w * x).sum();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_filter_gives_the_bits_of_the_plain_sum_on_every_path() {
        // A periodic table of 1003 samples (not a multiple of the 8 lanes) through 49 weights.
        let values: Vec<f64> = (0..1003).map(|i| (i as f64 * 0.37).sin() * 1e-5).collect();
        let weights: Vec<f64> = (0..49).map(|k| (1.0 + k as f64).recip()).collect();
        let n = values.len();
        let half = weights.len() / 2;
        // The definition, as the filter was written before it was vectorised.
        let plain: Vec<f64> = (0..n)
            .map(|i| {
                weights
                    .iter()
                    .enumerate()
                    .map(|(k, w)| w * values[(i + k + n - half) % n])
                    .sum()
            })
            .collect();
        let p = SampledProfile {
            origin: 0.0,
            spacing: 1e-3,
            values: values.clone(),
            periodic: true,
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&p.filtered(&weights).values), bits(&plain));
        let mut wrapped = values[n - half..].to_vec();
        wrapped.extend_from_slice(&values);
        wrapped.extend_from_slice(&values[..half]);
        assert_eq!(
            bits(&convolve_valid_generic(&wrapped, &weights)),
            bits(&plain)
        );
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx") {
                let avx = unsafe { convolve_valid_avx(&wrapped, &weights) };
                assert_eq!(bits(&avx), bits(&plain));
            }
            if is_x86_feature_detected!("avx512f") {
                let avx512 = unsafe { convolve_valid_avx512(&wrapped, &weights) };
                assert_eq!(bits(&avx512), bits(&plain));
            }
        }
    }

    #[test]
    fn interpolation_periodic_and_bounded() {
        let p = SampledProfile {
            origin: 1.0,
            spacing: 0.5,
            values: vec![0.0, 1.0, 3.0],
            periodic: false,
        };
        assert_eq!(p.value_at(1.25), 0.5);
        assert_eq!(p.value_at(2.0), 3.0);
        assert_eq!(p.value_at(0.9), 0.0);
        assert_eq!(p.value_at(2.1), 0.0);
        let q = SampledProfile {
            periodic: true,
            ..p.clone()
        };
        assert_eq!(q.length(), 1.5);
        assert_eq!(q.value_at(2.25), 1.5); // between the last sample and the first again
        assert_eq!(q.value_at(1.25 - 1.5), 0.5);
    }

    /// The lookup gives `value_at`'s bits everywhere: within, between the last sample and
    /// the first again, at and beyond the ends, far outside (a periodic profile wrapped), and
    /// for an empty profile.
    #[test]
    fn lookup_gives_the_bits_of_the_profile() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for (n, periodic) in [
            (0, false),
            (0, true),
            (1, false),
            (1, true),
            (2, false),
            (97, true),
            (97, false),
        ] {
            let p = SampledProfile {
                origin: -0.3,
                spacing: 0.0125,
                values: (0..n).map(|_| rng.random_range(-1e-3..1e-3)).collect(),
                periodic,
            };
            let lookup = ProfileLookup::from(&p);
            let end = p.origin + p.length();
            let mut xs = vec![
                p.origin,
                end,
                end - 1e-12,
                p.origin - 1e-12,
                end + 1e-12,
                f64::NAN,
            ];
            xs.extend((0..n).map(|i| p.origin + i as f64 * p.spacing));
            xs.extend((0..2000).map(|_| rng.random_range(-3.0..3.0)));
            for &x in &xs {
                let (got, want) = (lookup.value_at(x), p.value_at(x));
                assert!(
                    got.to_bits() == want.to_bits() || (got == 0.0 && want == 0.0),
                    "n {n}, periodic {periodic}, x {x}: {got} against {want}"
                );
            }
            #[cfg(target_arch = "x86_64")]
            lanes_give_the_bits_of_the_lookup(&lookup, &xs);
        }
    }

    /// A prefetch reads only within the table, for any range: within, across a periodic
    /// table's end, beyond a table's ends, reversed, not finite.
    #[test]
    fn prefetches_stay_within_the_table() {
        for periodic in [true, false] {
            let n = PREFETCHED_ABOVE + 3;
            let p = SampledProfile {
                origin: -0.3,
                spacing: 0.25e-3,
                values: (0..n).map(|i| i as f64).collect(),
                periodic,
            };
            let lookup = ProfileLookup::from(&p);
            let (start, end) = (p.origin, p.origin + p.length());
            let ranges = [
                (start, start + 0.2),
                (end - 0.1, end + 0.1),
                (end - 1e-9, end),
                (end, end + 0.2),
                (start - 0.1, start + 0.1),
                (start - 5.0, start - 4.9),
                (start + 1.0, start),
                (start, start + 10.0 * p.length()),
                (f64::NAN, 0.0),
                (0.0, f64::INFINITY),
                (-1e300, 1e300),
            ];
            for (from, to) in ranges {
                lookup.prefetch(from, to);
                for k in 0..64 {
                    let x = from + k as f64 * 7.3e-3;
                    lookup.prefetch(x, x + 0.2);
                }
            }
        }
    }

    /// [`ProfileLookup::values_at_avx2`] gives [`ProfileLookup::value_at`]'s bits at every
    /// one of `xs` (where the CPU has AVX2).
    #[cfg(target_arch = "x86_64")]
    fn lanes_give_the_bits_of_the_lookup(lookup: &ProfileLookup, xs: &[f64]) {
        use std::arch::x86_64::*;
        if crate::kernel::Avx2::selected().is_none() {
            return;
        }
        assert!(lookup.has_lanes());
        for x in xs.chunks(4) {
            let mut lanes = [f64::NAN; 4];
            lanes[..x.len()].copy_from_slice(x);
            let mut got = [0.0; 4];
            // SAFETY: `Avx2::selected` found AVX2; the lookup has lanes.
            unsafe {
                let v = lookup.values_at_avx2(_mm256_loadu_pd(lanes.as_ptr()));
                _mm256_storeu_pd(got.as_mut_ptr(), v);
            }
            for (g, &x) in got.iter().zip(&lanes) {
                let want = lookup.value_at(x);
                assert_eq!(g.to_bits(), want.to_bits(), "x {x}: {g} against {want}");
            }
        }
    }

    /// The three-point filter's response is 0.5 + 0.5 cos(theta) (its transform), and a
    /// sampled cosine through `filtered` comes out scaled by exactly that.
    #[test]
    fn filter_response_is_the_weights_transform() {
        let weights = [0.25, 0.5, 0.25];
        for theta in [1e-4, 0.3, 1.0, 2.5] {
            let want = 0.5 + 0.5 * f64::cos(theta);
            assert!((filter_response(&weights, theta) - want).abs() < 1e-15);
        }
        let n = 64;
        let theta = 2.0 * std::f64::consts::PI * 5.0 / n as f64;
        let p = SampledProfile::sample(0.0, 1.0, n, true, |x| (theta * x).cos());
        let f = p.filtered(&weights);
        let h = filter_response(&weights, theta);
        for (a, b) in f.values.iter().zip(&p.values) {
            assert!((a - h * b).abs() < 1e-15);
        }
    }

    #[test]
    fn filter_keeps_the_mean_and_spreads_a_spike() {
        let p = SampledProfile {
            origin: 0.0,
            spacing: 1.0,
            values: vec![0.0, 0.0, 4.0, 0.0, 0.0],
            periodic: false,
        };
        let f = p.filtered(&[0.25, 0.5, 0.25]);
        assert_eq!(f.origin, -1.0);
        assert_eq!(f.values, vec![0.0, 0.0, 1.0, 2.0, 1.0, 0.0, 0.0]);
        let q = SampledProfile {
            periodic: true,
            ..p
        };
        let g = q.filtered(&[0.25, 0.5, 0.25]);
        assert_eq!(g.values, vec![0.0, 1.0, 2.0, 1.0, 0.0]);
    }
}
