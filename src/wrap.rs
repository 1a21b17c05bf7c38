//! `floor`, `rem_euclid` and index conversions for the hot loop. The build targets baseline
//! x86-64, which has no rounding instruction: `f64::floor` is a library call and
//! `f64::rem_euclid` a software `fmod` (a loop over the exponent difference), and the solver
//! needs several per step (wheel angle, flat labels, bay phase). These use the
//! truncating conversion instead, or, in the solver's AVX2 loops, SSE4.1's rounding
//! instruction (`kernel::Dispatch::floor`; the same values).

/// A count or index as f64, exact below 2^53: through i64, one conversion instruction
/// (`usize as f64` takes five on x86-64 without AVX-512).
#[inline(always)]
pub fn index_f64(n: usize) -> f64 {
    n as i64 as f64
}

/// x truncated towards zero, as the one conversion instruction gives it: `x as i64` for
/// |x| < 2^63, i64::MIN for NaN and beyond (`x as i64` saturates instead, and its fix-ups
/// take six more instructions).
#[inline(always)]
pub fn truncate(x: f64) -> i64 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvttsd_si64, _mm_set_sd};
        // SAFETY: SSE2, part of baseline x86-64.
        unsafe { _mm_cvttsd_si64(_mm_set_sd(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        // The instruction's "integer indefinite" for NaN and |x| >= 2^63.
        if x.is_nan() || x.abs() >= 9.223_372_036_854_775_808e18 {
            i64::MIN
        } else {
            x as i64
        }
    }
}

/// trunc(x) as an index below `n` (n >= 1): exact for 0 <= x < n, `n - 1` at and beyond
/// it, for x < -1 and for NaN.
#[inline(always)]
pub fn index_below(x: f64, n: usize) -> usize {
    (truncate(x) as usize).min(n - 1)
}

/// floor(x); exact for |x| < 2^52, the library's beyond (and for NaN).
#[inline]
pub fn floor(x: f64) -> f64 {
    if x.abs() < 4.0e15 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x.floor()
    }
}

/// x modulo `period` in [0, period) (period > 0), within an ulp of x of `rem_euclid`. The
/// quotient is taken with the reciprocal (a constant when `period` is, as 2 pi is), an
/// ulp off at worst, which the two corrections below absorb.
#[inline]
pub fn wrap(x: f64, period: f64) -> f64 {
    wrap_counted(x, period).0
}

/// [`wrap`] and the number of whole periods taken off: `x = count * period + remainder`
/// (to rounding), the count consistent with the remainder's corrections.
#[inline]
pub fn wrap_counted(x: f64, period: f64) -> (f64, f64) {
    wrap_counted_by(x, period, floor)
}

/// [`wrap_counted`] with the floor given: [`floor`] or another exact one (the solver's
/// AVX2 loops pass `kernel::Dispatch::floor`, a rounding instruction), so the same values.
#[inline(always)]
pub fn wrap_counted_by(x: f64, period: f64, floor: impl Fn(f64) -> f64) -> (f64, f64) {
    Period::new(period).wrap_counted_by(x, floor)
}

/// A period with its reciprocal, taken once for the many values wrapped by it (a division
/// per value otherwise, where the period is not a constant).
#[derive(Debug, Clone, Copy)]
pub struct Period {
    length: f64,
    inverse: f64,
}

impl Period {
    #[inline(always)]
    pub fn new(length: f64) -> Self {
        Self {
            length,
            inverse: 1.0 / length,
        }
    }

    /// [`wrap_counted_by`] by this period (the same values).
    #[inline(always)]
    pub fn wrap_counted_by(self, x: f64, floor: impl Fn(f64) -> f64) -> (f64, f64) {
        let period = self.length;
        let count = floor(x * self.inverse);
        let r = x - period * count;
        if r >= period {
            (r - period, count + 1.0)
        } else if r < 0.0 {
            (r + period, count - 1.0)
        } else {
            (r, count)
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl Period {
    /// [`Self::wrap_counted_by`] in four lanes, the floor by the rounding instruction (as
    /// `kernel::Dispatch::floor` on the AVX2 path): the same operations lane by lane, so the
    /// same values.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn wrap_counted_avx2(
        self,
        x: std::arch::x86_64::__m256d,
    ) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
        use std::arch::x86_64::*;
        let period = _mm256_set1_pd(self.length);
        let count = _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(
            _mm256_mul_pd(x, _mm256_set1_pd(self.inverse)),
        );
        let r = _mm256_sub_pd(x, _mm256_mul_pd(period, count));
        // r >= period and r < 0 exclude each other (NaN: neither).
        let above = _mm256_cmp_pd::<_CMP_GE_OQ>(r, period);
        let below = _mm256_cmp_pd::<_CMP_LT_OQ>(r, _mm256_setzero_pd());
        let one = _mm256_set1_pd(1.0);
        let pick =
            |same, up, down| _mm256_blendv_pd(_mm256_blendv_pd(same, down, below), up, above);
        (
            pick(r, _mm256_sub_pd(r, period), _mm256_add_pd(r, period)),
            pick(count, _mm256_add_pd(count, one), _mm256_sub_pd(count, one)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `truncate` is `as i64` where that is exact, and `index_below` keeps every value it is
    /// given below n.
    #[test]
    fn truncations_and_indices() {
        for k in -5000..5000 {
            let x = k as f64 * 0.0371;
            assert_eq!(truncate(x), x as i64, "{x}");
            let i = index_below(x, 48);
            if (0.0..48.0).contains(&x) {
                assert_eq!(i, x as usize, "{x}");
            } else if !(-1.0..48.0).contains(&x) {
                assert_eq!(i, 47, "{x}");
            }
        }
        assert_eq!(truncate(-0.999), 0);
        assert_eq!(index_below(-0.5, 48), 0);
        for x in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300] {
            assert_eq!(index_below(x, 48), 47, "{x}");
        }
        assert_eq!(truncate(f64::NAN), i64::MIN);
        assert_eq!(truncate(1e19), i64::MIN);
    }

    #[test]
    fn floor_and_wrap_agree_with_the_library() {
        let period = std::f64::consts::TAU;
        for k in -20_000..20_000 {
            let x = k as f64 * 0.01234567 + 1e-3 * (k as f64).sin();
            assert_eq!(floor(x), x.floor(), "{x}");
            let (w, r) = (wrap(x, period), x.rem_euclid(period));
            assert!((0.0..period).contains(&w), "{x}: {w}");
            assert!(
                (w - r).abs() <= 4.0 * f64::EPSILON * x.abs().max(1.0),
                "{x}: {w} vs {r}"
            );
        }
        for x in [-0.0, 0.0, -1.0, 1.0, -1e-300, 5e15, -5e15, 0.5, -0.5] {
            assert_eq!(floor(x), x.floor(), "{x}");
        }
        assert!(floor(f64::NAN).is_nan());
        // Just below a multiple of the period: still in [0, period).
        let w = wrap(-1e-18, 0.6);
        assert!((0.0..0.6).contains(&w), "{w}");
    }

    /// The count goes with the remainder: x = count * period + remainder, also where the
    /// reciprocal's quotient was an ulp off and the remainder was corrected.
    #[test]
    fn wrap_counts_the_periods_it_takes_off() {
        let period = std::f64::consts::TAU;
        for k in -20_000i64..20_000 {
            for x in [
                k as f64 * period,
                k as f64 * 0.01234567 + 1e-3 * (k as f64).sin(),
            ] {
                let (r, count) = wrap_counted(x, period);
                assert!((0.0..period).contains(&r), "{x}: {r}");
                assert!(
                    (count * period + r - x).abs() <= 4.0 * f64::EPSILON * x.abs().max(1.0),
                    "{x}: {count} periods + {r}"
                );
            }
        }
        // -1e-18 + 0.6 rounds to 0.6: corrected to remainder 0, and so no period taken off.
        assert_eq!(wrap_counted(-1e-18, 0.6), (0.0, 0.0));
    }

    /// The four-lane wrap gives the bits of the one-lane wrap with the AVX2 path's floor,
    /// value by value, the corrections and NaN included.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lanes_wrap_as_one_lane_does() {
        use crate::kernel::{Avx2, Dispatch};
        use std::arch::x86_64::*;
        let Some(avx2) = Avx2::available() else {
            eprintln!("no AVX2 here: the lanes are not tested");
            return;
        };
        let mut xs: Vec<f64> = (-5000i64..5000)
            .flat_map(|k| {
                [
                    k as f64 * 0.6,
                    k as f64 * 0.01234567 + 1e-3 * (k as f64).sin(),
                ]
            })
            .collect();
        xs.extend([
            -1e-18,
            1e-18,
            -0.0,
            0.0,
            0.6,
            -0.6,
            5e15,
            -5e15,
            1e300,
            f64::NAN,
        ]);
        xs.extend([f64::INFINITY, f64::NEG_INFINITY]);
        for period in [0.6, std::f64::consts::TAU, 4096.0] {
            let p = Period::new(period);
            for x in xs.chunks_exact(4) {
                let mut lanes = ([0.0; 4], [0.0; 4]);
                // SAFETY: `Avx2::available` found AVX2.
                unsafe {
                    let (r, c) = p.wrap_counted_avx2(_mm256_loadu_pd(x.as_ptr()));
                    _mm256_storeu_pd(lanes.0.as_mut_ptr(), r);
                    _mm256_storeu_pd(lanes.1.as_mut_ptr(), c);
                }
                for (k, &x) in x.iter().enumerate() {
                    let (r, c) = p.wrap_counted_by(x, |u| avx2.floor(u));
                    assert_eq!(lanes.0[k].to_bits(), r.to_bits(), "{x} mod {period}");
                    assert_eq!(lanes.1[k].to_bits(), c.to_bits(), "{x} mod {period}");
                }
            }
        }
    }
}
