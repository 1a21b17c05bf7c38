//! A height profile sampled on a uniform grid and read by linear interpolation: the form in
//! which every excitation reaches the solvers (one table lookup per step, whatever the
//! defect), and on which the contact filter acts.

use crate::wrap::index_f64;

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

    /// The profile with every value rounded to the nearest f32 (kept as f64; a value
    /// beyond f32's range stays as it is): a [`ProfileLookup`] of it keeps its samples in
    /// single precision, at the same bits.
    pub fn rounded_to_f32(mut self) -> Self {
        for v in self
            .values
            .iter_mut()
            .filter(|v| v.abs() <= f64::from(f32::MAX))
        {
            *v = f64::from(*v as f32);
        }
        self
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
    /// The samples and the one appended (an empty profile: two zeros, not periodic).
    values: Samples,
    periodic: bool,
}

/// A lookup's samples: in single precision where every one of them is an f32 (widened
/// exactly: the same values, half the memory), else in double.
#[derive(Debug, Clone)]
enum Samples {
    Single(Vec<f32>),
    Double(Vec<f64>),
}

impl Samples {
    fn new(values: Vec<f64>) -> Self {
        if values
            .iter()
            .all(|&v| f64::from(v as f32).to_bits() == v.to_bits())
        {
            Self::Single(values.iter().map(|&v| v as f32).collect())
        } else {
            Self::Double(values)
        }
    }

    fn len(&self) -> usize {
        match self {
            Self::Single(v) => v.len(),
            Self::Double(v) => v.len(),
        }
    }
}

impl From<&SampledProfile> for ProfileLookup {
    fn from(p: &SampledProfile) -> Self {
        let (Some(&first), Some(&last)) = (p.values.first(), p.values.last()) else {
            return Self {
                origin: 0.0,
                spacing: 1.0,
                limit: 0.0,
                values: Samples::new(vec![0.0; 2]),
                periodic: false,
            };
        };
        let n = p.values.len();
        let mut values = Vec::with_capacity(n + 1);
        values.extend_from_slice(&p.values);
        values.push(if p.periodic { first } else { last });
        Self {
            origin: p.origin,
            spacing: p.spacing,
            limit: index_f64(if p.periodic { n } else { n - 1 }),
            values: Samples::new(values),
            periodic: p.periodic,
        }
    }
}

impl ProfileLookup {
    /// Linear interpolation at `x`, as [`SampledProfile::value_at`].
    #[inline(always)]
    pub fn value_at(&self, x: f64) -> f64 {
        self.value_at_by(x, crate::wrap::floor)
    }

    /// [`Self::value_at`] with the floor of the periodic wrap given: [`crate::wrap::floor`]
    /// or another exact one (the solver's loops pass `kernel::Dispatch::floor`, a rounding
    /// instruction), so the same values.
    #[inline(always)]
    pub fn value_at_by(&self, x: f64, floor: impl Fn(f64) -> f64) -> f64 {
        let mut u = (x - self.origin) / self.spacing;
        if self.periodic {
            if !(0.0..self.limit).contains(&u) {
                u = crate::wrap::wrap_counted_by(u, self.limit, floor).0;
            }
        } else if !(0.0..=self.limit).contains(&u) {
            return 0.0;
        }
        // u >= 0 here (a NaN gives a NaN either way).
        let i = crate::wrap::index_below(u, self.values.len() - 1);
        let f = u - index_f64(i);
        // SAFETY: i <= len - 2 (`index_below`; len >= 2 by construction), so i + 1 < len:
        // the appended sample at most.
        let (a, b) = match &self.values {
            Samples::Single(v) => unsafe {
                (
                    f64::from(*v.get_unchecked(i)),
                    f64::from(*v.get_unchecked(i + 1)),
                )
            },
            Samples::Double(v) => unsafe { (*v.get_unchecked(i), *v.get_unchecked(i + 1)) },
        };
        a + f * (b - a)
    }

    /// Asks the CPU to bring the samples read for `x` in `[from, to]` into its cache (a
    /// hint: nothing is read and no value changes). The rail's tables are read one block of
    /// steps at a time, and a random roughness's table is 4 MB: without the hint, most of a
    /// block's cache lines of it came from memory, one at a time (`perf`: the table's load
    /// was 11 % of the step).
    #[inline(always)]
    pub fn prefetch_span(&self, from: f64, to: f64) {
        const LINE: usize = 64;
        let (first, last) = (
            (from - self.origin) / self.spacing,
            (to - self.origin) / self.spacing,
        );
        // Also no NaN; a span of more than a few thousand samples is not one block's.
        if !(last >= first && last - first < 4096.0) {
            return;
        }
        let n = self.values.len();
        let start = if self.periodic {
            crate::wrap::wrap(first, self.limit)
        } else {
            first.clamp(0.0, self.limit)
        };
        let start = crate::wrap::index_below(start, n);
        let count = (last - first) as usize + 2;
        let per_line = LINE
            / match &self.values {
                Samples::Single(_) => 4,
                Samples::Double(_) => 8,
            };
        // A periodic table goes on at its start (the appended sample aside), the others end
        // at their last sample.
        let period = n - 1;
        for k in (0..count + per_line).step_by(per_line) {
            let mut i = start + k;
            if self.periodic {
                while i >= period {
                    i -= period;
                }
            } else {
                i = i.min(n - 1);
            }
            match &self.values {
                Samples::Single(v) => crate::kernel::prefetch(v, i),
                Samples::Double(v) => crate::kernel::prefetch(v, i),
            }
        }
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
    /// for an empty profile; with its samples in double precision and, for a profile rounded
    /// to f32, in single.
    #[test]
    fn lookup_gives_the_bits_of_the_profile() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for (n, periodic, single) in [
            (0, false, false),
            (0, true, false),
            (1, false, false),
            (1, true, true),
            (2, false, false),
            (97, true, false),
            (97, false, false),
            (97, true, true),
            (97, false, true),
        ] {
            let p = SampledProfile {
                origin: -0.3,
                spacing: 0.0125,
                values: (0..n).map(|_| rng.random_range(-1e-3..1e-3)).collect(),
                periodic,
            };
            let p = if single { p.rounded_to_f32() } else { p };
            // Beyond f32's range a value stays, and so do the lookup's doubles.
            let huge = SampledProfile {
                values: vec![1e39, -2.0],
                ..p.clone()
            };
            assert_eq!(huge.clone().rounded_to_f32(), huge);
            assert!(matches!(
                ProfileLookup::from(&huge).values,
                Samples::Double(_)
            ));
            let lookup = ProfileLookup::from(&p);
            // An empty profile's two zeros are f32s too.
            let stored_single = matches!(lookup.values, Samples::Single(_));
            assert_eq!(
                stored_single,
                single || n == 0,
                "n {n}, periodic {periodic}"
            );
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
            for x in xs {
                let (got, want) = (lookup.value_at(x), p.value_at(x));
                assert!(
                    got.to_bits() == want.to_bits() || (got == 0.0 && want == 0.0),
                    "n {n}, periodic {periodic}, x {x}: {got} against {want}"
                );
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
