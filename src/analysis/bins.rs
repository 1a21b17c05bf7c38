//! The discrete Fourier transform of a window at a few chosen bins, accumulated as the
//! window's samples arrive: X_k = sum_j x_j exp(-2 pi i b_k j / n) over the window's n
//! samples, the same sum a whole-window FFT gives at bin b_k, to rounding.
//!
//! The window is cut into blocks of [`BLOCK`] samples from its start. Within a block each
//! line's sum comes from Goertzel's second-order recurrence in Reinsch's form, which carries
//! the state's difference instead of the state before (a multiply and three adds per line
//! and sample, no table): plain Goertzel loses digits as cos w nears +-1, the low lines of
//! a long window, by cancelling two large states; Reinsch's form does not (Goertzel 1958;
//! Reinsch's modification, in Stoer and Bulirsch, *Introduction to Numerical Analysis*,
//! section 2.3.3). Each block's sum is turned by the phase of its start and added up.
//! Angles are reduced in integers (b_k j mod n) before `sin_cos`, so the phases are exact
//! to rounding at any window length; they advance by a product per block, set exactly
//! again every [`PHASE_RESET`] blocks. The blocks are fixed by the window, not by how its
//! samples are handed over: the result is the same to the bit whatever the pieces. Each
//! signal's first sample is taken off all its samples (a constant adds only to bin 0;
//! without most of the mean the sums round less).

use rustfft::num_complex::Complex64;
use std::f64::consts::TAU;

/// Lines per register block of the recurrence (eight lines' two states of each signal stay
/// in registers over a block's samples).
const GROUP: usize = 8;

/// Samples per block.
const BLOCK: usize = 4096;

/// Blocks between exact phases (in between, a product per block: rounding grows by an ulp
/// or so a block).
const PHASE_RESET: usize = 16;

/// The recurrence's state and its difference (Reinsch) for a group of lines.
type States = [[f64; GROUP]; 2];

/// Lines with cos w >= 0 (Reinsch's form with the difference s_j - s_(j-1)) and those with
/// cos w < 0 (with the sum s_j + s_(j-1)) go in separate groups.
#[derive(Debug, Clone)]
struct Group {
    /// -4 sin^2(w/2) for the low lines, +4 cos^2(w/2) for the high ones.
    coefficients: [f64; GROUP],
    high: bool,
}

/// One line: its bin, where it sits in the groups, and what its block sums are made of.
#[derive(Debug, Clone, Copy)]
struct Line {
    bin: usize,
    group: usize,
    lane: usize,
    /// |coefficient| / 2, cos w, sin w; the sign of the form (+1 low, -1 high).
    half: f64,
    cos: f64,
    sin: f64,
    sign: f64,
}

/// The DFT at chosen bins of `S` signals sampled together over one window.
#[derive(Debug, Clone)]
pub struct BinDft<const S: usize> {
    n: usize,
    lines: Vec<Line>,
    groups: Vec<Group>,
    /// Samples of the window so far.
    seen: usize,
    /// Each signal's first sample, taken off its samples.
    offsets: Option<[f64; S]>,
    /// Per group, per signal: the recurrence's states in the current block.
    states: Vec<[States; S]>,
    /// Per signal, per line: the sums of the finished blocks.
    total: [Vec<Complex64>; S],
    /// Per line: exp(-2 pi i b_k start / n) of the current block, its advance a block, and
    /// exp(-i w_k (BLOCK - 1)) (a finished block's sum from its end to its start).
    phase: Vec<Complex64>,
    phase_step: Vec<Complex64>,
    to_block_start: Vec<Complex64>,
}

impl<const S: usize> BinDft<S> {
    /// The transform of an `n`-sample window at `bins` (each < n).
    pub fn new(n: usize, bins: &[usize]) -> Self {
        assert!(bins.iter().all(|&b| b < n.max(1)), "bins within the window");
        // The low lines fill the first groups, the high ones the rest.
        let high = |bin: usize| angle(bin, 1, n).cos() < 0.0;
        let low_groups = bins.iter().filter(|&&b| !high(b)).count().div_ceil(GROUP);
        let high_groups = bins.iter().filter(|&&b| high(b)).count().div_ceil(GROUP);
        let mut groups: Vec<Group> = (0..low_groups + high_groups)
            .map(|g| Group {
                coefficients: [0.0; GROUP],
                high: g >= low_groups,
            })
            .collect();
        let mut next = [0, low_groups * GROUP];
        let lines: Vec<Line> = bins
            .iter()
            .map(|&bin| {
                let high = high(bin);
                let slot = &mut next[high as usize];
                let (group, lane) = (*slot / GROUP, *slot % GROUP);
                *slot += 1;
                let w = angle(bin, 1, n);
                let coefficient = if high {
                    4.0 * (w / 2.0).cos().powi(2)
                } else {
                    -4.0 * (w / 2.0).sin().powi(2)
                };
                groups[group].coefficients[lane] = coefficient;
                Line {
                    bin,
                    group,
                    lane,
                    half: coefficient.abs() / 2.0,
                    cos: w.cos(),
                    sin: w.sin(),
                    sign: if high { -1.0 } else { 1.0 },
                }
            })
            .collect();
        let groups_len = groups.len();
        Self {
            n,
            phase: phases(bins, 0, n),
            phase_step: phases(bins, BLOCK, n),
            to_block_start: phases(bins, BLOCK - 1, n),
            lines,
            groups,
            seen: 0,
            offsets: None,
            states: vec![[[[0.0; GROUP]; 2]; S]; groups_len],
            total: std::array::from_fn(|_| vec![Complex64::new(0.0, 0.0); bins.len()]),
        }
    }

    /// The window's next samples, the same count of each signal (those beyond the window's
    /// end are ignored).
    pub fn push(&mut self, signals: [&[f64]; S]) {
        let len = signals.iter().map(|s| s.len()).min().unwrap_or(0);
        if len > 0 && self.offsets.is_none() {
            self.offsets = Some(std::array::from_fn(|s| signals[s][0]));
        }
        let offsets = self.offsets();
        let mut done = 0;
        while done < len && self.seen < self.n {
            let take = (BLOCK - self.seen % BLOCK)
                .min(len - done)
                .min(self.n - self.seen);
            let x: [&[f64]; S] = std::array::from_fn(|s| &signals[s][done..done + take]);
            for (states, group) in self.states.iter_mut().zip(&self.groups) {
                recur(x, offsets, group, states);
            }
            done += take;
            self.seen += take;
            if self.seen.is_multiple_of(BLOCK) {
                self.close_block();
            }
        }
    }

    /// The constant taken off each signal (its first sample; 0 before any): X at bin 0 is
    /// short of n times it.
    pub fn offsets(&self) -> [f64; S] {
        self.offsets.unwrap_or([0.0; S])
    }

    /// Per signal, X_k at each bin of the signal less its [`offsets`](Self::offsets) (the
    /// window's samples so far; the rest count as zeros).
    pub fn spectrum(&self) -> [Vec<Complex64>; S] {
        let mut out = self.total.clone();
        let open = self.seen % BLOCK;
        if open > 0 {
            for (s, out) in out.iter_mut().enumerate() {
                for (k, x) in out.iter_mut().enumerate() {
                    let to_start =
                        Complex64::from_polar(1.0, -angle(self.lines[k].bin, open - 1, self.n));
                    *x += self.block_sum(s, k, to_start);
                }
            }
        }
        out
    }

    /// Adds the finished block, turned by its phase, and moves the phase to the next.
    fn close_block(&mut self) {
        for s in 0..S {
            for k in 0..self.lines.len() {
                let sum = self.block_sum(s, k, self.to_block_start[k]);
                self.total[s][k] += sum;
            }
        }
        self.states.fill([[[0.0; GROUP]; 2]; S]);
        if (self.seen / BLOCK).is_multiple_of(PHASE_RESET) {
            let bins: Vec<usize> = self.lines.iter().map(|l| l.bin).collect();
            self.phase = phases(&bins, self.seen, self.n);
        } else {
            for (p, step) in self.phase.iter_mut().zip(&self.phase_step) {
                *p *= step;
            }
        }
    }

    /// The current block's sum of signal `s` at line `k`, turned by the block's phase:
    /// exp(-i w (len - 1)) (s_(len-1) - exp(-i w) s_(len-2)) after its first len samples,
    /// `to_start` the first factor; from Reinsch's state s and difference (or sum) d:
    /// s_(len-2) = sign (s - d), and the real part |c|/2 s + sign cos w d without the
    /// cancellation of s - cos w s_(len-2).
    fn block_sum(&self, s: usize, k: usize, to_start: Complex64) -> Complex64 {
        let line = &self.lines[k];
        let [state, difference] = self.states[line.group][s];
        let (state, difference) = (state[line.lane], difference[line.lane]);
        let end = Complex64::new(
            line.half * state + line.sign * line.cos * difference,
            line.sin * line.sign * (state - difference),
        );
        end * to_start * self.phase[k]
    }
}

/// Reinsch's recurrence over each signal's `x` (less its offset) for a group of lines:
/// d_j = (x_j + sign d_(j-1)) + c s_(j-1), s_j = d_j + sign s_(j-1); a multiply and three
/// adds per line, signal and sample, no fused multiply-add (every path gives the same
/// bits). The signals side by side (independent chains for the pipelines); on AVX2
/// machines in 256-bit lanes, chosen at run time.
fn recur<const S: usize>(
    x: [&[f64]; S],
    offsets: [f64; S],
    group: &Group,
    states: &mut [States; S],
) {
    let c = &group.coefficients;
    #[cfg(target_arch = "x86_64")]
    if crate::kernel::avx2_selected() {
        // SAFETY: AVX2 is available (checked at run time just above).
        return unsafe {
            if group.high {
                recur_avx2::<S, true>(x, offsets, c, states)
            } else {
                recur_avx2::<S, false>(x, offsets, c, states)
            }
        };
    }
    if group.high {
        recur_plain::<S, true>(x, offsets, c, states)
    } else {
        recur_plain::<S, false>(x, offsets, c, states)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn recur_avx2<const S: usize, const HIGH: bool>(
    x: [&[f64]; S],
    offsets: [f64; S],
    c: &[f64; GROUP],
    states: &mut [States; S],
) {
    recur_plain::<S, HIGH>(x, offsets, c, states)
}

#[inline(always)]
fn recur_plain<const S: usize, const HIGH: bool>(
    x: [&[f64]; S],
    offsets: [f64; S],
    c: &[f64; GROUP],
    states: &mut [States; S],
) {
    let len = x.iter().map(|x| x.len()).min().unwrap_or(0);
    let x: [&[f64]; S] = std::array::from_fn(|s| &x[s][..len]);
    // In registers over the samples (a store per sample otherwise).
    let mut st = *states;
    #[allow(clippy::needless_range_loop)] // sample j of each of the S signals
    for j in 0..len {
        for s in 0..S {
            let v = x[s][j] - offsets[s];
            let [state, difference] = &mut st[s];
            for l in 0..GROUP {
                if HIGH {
                    difference[l] = (v - difference[l]) + c[l] * state[l];
                    state[l] = difference[l] - state[l];
                } else {
                    difference[l] = (v + difference[l]) + c[l] * state[l];
                    state[l] += difference[l];
                }
            }
        }
    }
    *states = st;
}

/// exp(-2 pi i b j / n) for each bin b.
fn phases(bins: &[usize], j: usize, n: usize) -> Vec<Complex64> {
    bins.iter()
        .map(|&b| Complex64::from_polar(1.0, -angle(b, j, n)))
        .collect()
}

/// 2 pi (bin j mod n) / n, the angle reduced in integers.
fn angle(bin: usize, j: usize, n: usize) -> f64 {
    let turns = (bin as u128 * j as u128 % n as u128) as f64;
    TAU * turns / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct(x: &[f64], bin: usize) -> Complex64 {
        let n = x.len();
        x.iter()
            .enumerate()
            .map(|(j, &v)| v * Complex64::from_polar(1.0, -angle(bin, j, n)))
            .sum()
    }

    /// Against the direct sum, for windows shorter and longer than a block, many lines and
    /// few, bins at 0, mid-band and the Nyquist bin; and to the bit the same whatever the
    /// pieces the samples come in.
    #[test]
    fn matches_the_direct_dft_and_does_not_depend_on_the_pieces() {
        for (n, bins) in [
            (10, vec![0, 1, 5]),
            (1000, vec![3, 17, 250, 499, 500]),
            (40_001, (1..=77).map(|k| 13 * k).collect::<Vec<_>>()),
            (30_000, (0..300).map(|k| 7 * k + 1).collect()),
        ] {
            let x: Vec<f64> = (0..n)
                .map(|j| (j as f64 * 0.37).sin() * 1e3 + (j % 11) as f64 - 5.0)
                .collect();
            let y: Vec<f64> = x.iter().map(|v| v * v * 1e-3).collect();
            let mut whole = BinDft::<2>::new(n, &bins);
            whole.push([&x, &y]);
            let [xs, ys] = whole.spectrum();
            let scale = x.iter().map(|v| v.abs()).sum::<f64>();
            assert_eq!(whole.offsets(), [x[0], y[0]]);
            let less = |x: &[f64]| x.iter().map(|v| v - x[0]).collect::<Vec<_>>();
            for (k, &b) in bins.iter().enumerate() {
                let (dx, dy) = (direct(&less(&x), b), direct(&less(&y), b));
                assert!((xs[k] - dx).norm() < 1e-12 * scale, "n {n} bin {b}");
                assert!((ys[k] - dy).norm() < 1e-12 * scale, "n {n} bin {b}");
            }
            let mut pieces = BinDft::<2>::new(n, &bins);
            let mut at = 0;
            for (i, size) in [1, 2, 999, 4096, 7, 1 << 20].iter().cycle().enumerate() {
                let end = (at + size).min(n);
                pieces.push([&x[at..end], &y[at..end]]);
                at = end;
                if at == n {
                    // Beyond the window's end: ignored.
                    pieces.push([&x[..3], &y[..3]]);
                    break;
                }
                assert!(i < 10_000);
            }
            assert_eq!(pieces.spectrum(), whole.spectrum(), "n {n}");
        }
    }
}
