//! Time-domain rail Green's functions and the Green's matrix of the track (eq 20).
//!
//! ## The grid (speed-independent, built once per track and sample rate)
//! Points at `b h`, `h = d / P`, along one bay (a point on the support at b = 0). For a unit
//! force at `b h` of cell 0 and a receiver at `m d + a h` (m >= 0 bays ahead, and a >= b when
//! m = 0, i.e. the source behind or at the receiver, as for a wheel moving to +x) we keep the
//! *step weights* of the convolution, not point samples of g:
//!
//! `W_j = int g(t_j - s) hat(s) ds`, `hat` the unit hat function of width 2 dt,
//!
//! so that `w(t_n) = sum_j W_j Q_{n-j}` is exact for a contact force that is linear between
//! samples (point-sampling the kernel at t = 0 doubles the current-step weight). Of each pair
//! and its mirror image about a support only one is kept (`GridLayout`). W is computed
//! by inverse FFT of `H(omega) * dt sinc^2(omega dt / 2)`, with H the Floquet receptance
//! ([`super::periodic`]), evaluated up to the band limit; the hat's spectrum reaches beyond
//! the solver's Nyquist frequency, so what lies above it is folded (aliased) onto the FFT's
//! bins, as sampling W at the steps does to it. At 20 kHz the band that matters reaches
//! ~20 kHz: cut at 10 kHz, lines of 600-950 Hz came out up to 7 % (polygon) and 48 % (a
//! flat's 800 Hz line at 80 m/s) off the FE oracle. The receptance tends to `exp(-i w r / c_s) / (i w Z_s)` at high
//! frequency (shear wave, `Z_s = 2 sqrt(m kappa G S)`), i.e. g jumps to 1/Z_s when the shear
//! front arrives; this asymptote is subtracted before the FFT and its exact hat-weighted time
//! function added back, which removes the band-limit (Gibbs) error of the jump.
//!
//! ## The Green's matrix (per speed, built from the grid in milliseconds)
//! At speed V the wheel at phase `x` of its bay sees, j steps back, the force it applied at
//! `x - V j dt`. For every receiver phase `a h` the kernel `K_a[j]` interpolates the grid
//! linearly in the source position within its bay (the stencil never straddles a support,
//! where g is kinked in the source position), so every tap is exact in time. Between two
//! receiver phases the solver interpolates the two kernels linearly where the response
//! depends on where the wheel stands in the bay: the full-rate taps of its own force (and of
//! a neighbour's that lands within a bay of it). The rest (the node sums of the older
//! forces, a distant neighbour's taps) is read from one row, that of the nearest half phase
//! (the rows midway between two phases are the mean of theirs, what the interpolation gives
//! there): one dot product instead of two. Against the interpolation of every row, the
//! extremes, effective force and lines of >= 5 % of the largest moved by at most 0.04 %
//! (one wheelset and a bogie, 20-95 m/s, flats, ISO 3095 roughness, joints); a bogie's lines
//! under ISO 3095 roughness by 0.11-0.15 %, towards every tap at full rate (its worst line
//! 0.50 % off that before, 0.43 % after: the block sums' own error there, since replaced by
//! the nodes of [`super::history`]). The nearest whole
//! phase instead of the half moved a bogie's 20 m/s axle-box line by 0.12 %.
//!
//! Lag 1, the force the step before has just solved, is not in the rows (they start at lag
//! 2, and so do the history's f32 windows): each row's tap of it is applied in f64 to the
//! history's newest force ([`ForceHistory::newest`]). So no dot product waits on the store
//! of that force, and the solver's one-wheelset loop reads a step's response in the step
//! before (`ForceHistory::read_next`): -6 % of its step. Against the tap in the f32 rows,
//! the paper's case moved by at most 3e-8 of its extremes, effective force and axle-box
//! figures (a 0.05 N line by 1e-4 of itself, the f32 rows' rounding).

use super::history::{ForceHistory, HistoryLayout, HistoryRead};
use super::periodic::{FloquetWaves, PeriodicError};
use super::Track;
use crate::kernel::{prefetch, LineAligned};
use nalgebra::Matrix4;
use num_complex::Complex64;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};

/// Numerical settings of the rail Green's functions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GreenSettings {
    /// Solver sample rate [Hz].
    pub sample_rate: f64,
    /// Highest receptance frequency used [Hz]; above `sample_rate / 2` it folds into the
    /// step weights (above the band the shear-wave asymptote stands for the receptance).
    pub band_limit: f64,
    /// Receptance frequency spacing [Hz]; its inverse is the FFT period.
    pub frequency_step: f64,
    /// Length of the kept Green's functions [s].
    pub memory: f64,
    /// Grid points per sleeper bay.
    pub points_per_bay: usize,
    /// Highest speed the grid must serve [m/s].
    pub max_speed: f64,
    /// Spacing of the Green's matrices blended during a speed ramp [m/s] (0: an exact matrix
    /// at every speed quantum).
    pub ramp_speed_step: f64,
    /// Largest distance between two wheels the grid must serve [m] (0 for one wheelset):
    /// the cross Green's functions reach this far plus the travel within the memory.
    pub reach: f64,
    /// The most recent part of the memory whose taps are applied one by one [s]; beyond it
    /// the kernel acts through nodes `tail_block` lags apart ([`super::history`]).
    pub full_rate_memory: f64,
    /// Lags between the nodes beyond `full_rate_memory` (1: every tap at full rate).
    pub tail_block: usize,
}

impl GreenSettings {
    pub fn time_step(&self) -> f64 {
        1.0 / self.sample_rate
    }

    /// Number of kept taps (the current step included).
    pub fn taps(&self) -> usize {
        (self.memory * self.sample_rate).round() as usize
    }

    /// How the past forces are kept (full rate, then node sums).
    pub fn history_layout(&self) -> HistoryLayout {
        HistoryLayout::new(
            self.taps() - 1,
            (self.full_rate_memory * self.sample_rate).round() as usize,
            self.tail_block,
        )
    }
}

/// Bays of the grid: the wheels' distance `reach` plus the travel within the memory, plus
/// the interpolation stencil.
fn grid_bays(spacing: f64, taps: usize, dt: f64, max_speed: f64, reach: f64) -> usize {
    ((reach + max_speed * taps as f64 * dt) / spacing).floor() as usize + 2
}

/// Memory of the grid [bytes] for these settings, before building it.
pub fn grid_memory_estimate(
    points_per_bay: usize,
    bay: f64,
    sample_rate: f64,
    memory: f64,
    max_speed: f64,
    reach: f64,
) -> f64 {
    let taps = (memory * sample_rate).round() as usize;
    let bays = grid_bays(bay, taps, 1.0 / sample_rate, max_speed, reach);
    let pairs = GridLayout::new(points_per_bay, bays).slots();
    (pairs * taps.div_ceil(TAP_TILE) * TAP_TILE * std::mem::size_of::<f32>()) as f64
}

/// Taps of one pair stored side by side (64 bytes): the grid is tiled as
/// `[j / TAP_TILE][pair][j % TAP_TILE]`. A Green's matrix reads, for each receiver, taps
/// j, j+1, ... of the pair its source is in and then of the neighbouring pair (the source
/// moves back one grid point every few taps). With rows of all taps per pair, two thirds of
/// the build's profile samples sat on those reads (each a new row); tiled, neighbouring
/// pairs' taps share adjacent cache lines and the build went from 1.6 to 1.4 ms (tiles of 64
/// taps: no better).
const TAP_TILE: usize = 16;

/// Which (bay m, receiver a, source b) pairs the grid stores, and where.
///
/// The track is symmetric about a support and g is reciprocal, so
/// `g(m d + a h, b h) = g(-b h, -m d - a h)`, which one bay-shift maps onto the pair
/// `(m + [a > 0] - [b > 0], (P - b) mod P, (P - a) mod P)`: an involution. Only one pair of
/// each image pair is stored (a = 0 with b = 0, or a > 0 with a + b <= P), which halves the
/// grid and its build; `tests/track.rs` checks the symmetry on the receptance itself.
#[derive(Debug, Clone)]
struct GridLayout {
    points: usize,
    /// First stored pair of each row (m, a); the row holds b = 0 ..= its last.
    row_start: Vec<usize>,
    pairs: usize,
}

impl GridLayout {
    fn new(points: usize, bays: usize) -> Self {
        let mut row_start = Vec::with_capacity(bays * points);
        let mut pairs = 0;
        for m in 0..bays {
            for a in 0..points {
                row_start.push(pairs);
                pairs += Self::row_len(points, m, a);
            }
        }
        Self {
            points,
            row_start,
            pairs,
        }
    }

    /// Stored sources of row (m, a): b = 0 .. row_len (in bay 0 only sources behind, b <= a).
    fn row_len(points: usize, m: usize, a: usize) -> usize {
        let last = if a == 0 { 0 } else { points - a };
        let last = if m == 0 { last.min(a) } else { last };
        last + 1
    }

    fn pairs(&self) -> usize {
        self.pairs
    }

    /// Stored pairs and, after them, the all-zero pair read beyond the grid's bays.
    fn slots(&self) -> usize {
        self.pairs + 1
    }

    fn is_stored(&self, m: usize, a: usize, b: usize) -> bool {
        b < Self::row_len(self.points, m, a)
    }

    /// Index of the stored pair that holds (m, a, b) (itself or its mirror image).
    fn index(&self, m: usize, a: usize, b: usize) -> usize {
        let p = self.points;
        let (m, a, b) = if self.is_stored(m, a, b) {
            (m, a, b)
        } else if a == 0 {
            debug_assert!(m > 0, "bay 0 holds no source ahead of the receiver");
            (m - 1, p - b, 0)
        } else {
            (m, p - b, p - a)
        };
        self.row_start[m * p + a] + b
    }
}

/// Errors building the Green's functions.
#[derive(Debug, thiserror::Error)]
pub enum GreenError {
    #[error(transparent)]
    Periodic(#[from] PeriodicError),
    #[error("speed {speed} m/s is outside [0, {max}] m/s served by the Green's function grid")]
    SpeedOutOfRange { speed: f64, max: f64 },
}

/// The inverse real FFT of the one-sided spectrum of a real signal (its imaginary parts at
/// 0 Hz and at the Nyquist bin, which a real signal has not, dropped first).
fn inverse_fft(
    fft: &dyn realfft::ComplexToReal<f64>,
    spectrum: &mut [Complex64],
    signal: &mut [f64],
    scratch: &mut [Complex64],
) {
    let last = spectrum.len() - 1;
    spectrum[0].im = 0.0;
    spectrum[last].im = 0.0;
    fft.process_with_scratch(spectrum, signal, scratch)
        .expect("buffers sized by the plan");
}

/// The one-sided spectrum `buffer` (bins 0 ..= n / 2) of `value(k) * weights[k]` over the
/// spectrum's `len` bins k, folded as [`fold_into`] folds (in the same order, so the same bits
/// as value after value into a zeroed buffer: unit test
/// `folded_spectrum_is_the_sampled_signal`): the baseband and the first mirrored band in
/// plain loops, what lies beyond value by value. Each value is made where it is folded (a
/// pair's receptances are not written out and read back).
#[inline(always)]
fn fold_weighted_with(
    buffer: &mut [Complex64],
    n: usize,
    len: usize,
    weights: &[f64],
    value: impl Fn(usize) -> Complex64,
) {
    let half = n / 2;
    let len = len.min(weights.len());
    let baseband = len.min(half);
    buffer[0] = Complex64::new(0.0, 0.0);
    if baseband > 0 {
        fold_into(buffer, n, 0, value(0) * weights[0]);
    }
    for k in 1..baseband {
        buffer[k] = value(k) * weights[k];
    }
    buffer[baseband.max(1)..].fill(Complex64::new(0.0, 0.0));
    // k = n / 2 (the Nyquist bin, when n is even), then n / 2 < k < n onto bin n - k.
    let mirrored_from = (half + 1).min(len);
    for (k, &weight) in weights
        .iter()
        .enumerate()
        .take(mirrored_from)
        .skip(baseband)
    {
        fold_into(buffer, n, k, value(k) * weight);
    }
    let mirrored_to = len.min(n);
    for k in mirrored_from..mirrored_to {
        buffer[n - k] += (value(k) * weights[k]).conj();
    }
    for (k, &weight) in weights.iter().enumerate().take(len).skip(mirrored_to) {
        fold_into(buffer, n, k, value(k) * weight);
    }
}

/// Weights `output[j] df + correction[j]` (an inverse FFT's samples times df, plus the
/// shear-wave front's correction) stored as f32; returns their largest magnitude. In lanes of
/// four, which the compiler vectorises (the maximum does not depend on the order).
fn store_weights(output: &[f64], correction: &[f64], df: f64, weights: &mut [f32]) -> f64 {
    const LANES: usize = 4;
    let mut largest = [0.0f64; LANES];
    let mut chunks = weights.chunks_exact_mut(LANES);
    let mut outputs = output.chunks_exact(LANES);
    let mut corrections = correction.chunks_exact(LANES);
    for ((w, o), c) in (&mut chunks).zip(&mut outputs).zip(&mut corrections) {
        for lane in 0..LANES {
            let value = o[lane] * df + c[lane];
            largest[lane] = largest[lane].max(value.abs());
            w[lane] = value as f32;
        }
    }
    let rest = chunks.into_remainder();
    for ((w, o), c) in rest
        .iter_mut()
        .zip(outputs.remainder())
        .zip(corrections.remainder())
    {
        let value = o * df + c;
        largest[0] = largest[0].max(value.abs());
        *w = value as f32;
    }
    largest.into_iter().fold(0.0, f64::max)
}

/// The largest magnitude of the weights `output[j] df + correction[j]` (see [`store_weights`]).
fn largest_weight(output: &[f64], correction: &[f64], df: f64) -> f64 {
    const LANES: usize = 4;
    let mut largest = [0.0f64; LANES];
    let mut outputs = output.chunks_exact(LANES);
    let mut corrections = correction.chunks_exact(LANES);
    for (o, c) in (&mut outputs).zip(&mut corrections) {
        for lane in 0..LANES {
            largest[lane] = largest[lane].max((o[lane] * df + c[lane]).abs());
        }
    }
    for (o, c) in outputs.remainder().iter().zip(corrections.remainder()) {
        largest[0] = largest[0].max((o * df + c).abs());
    }
    largest.into_iter().fold(0.0, f64::max)
}

/// Adds the spectrum value `value` at frequency `k df` (k >= 0) and its mirror image at
/// `-k df` to the one-sided spectrum `buffer` (bins 0 ..= n / 2) of a real signal of `n`
/// samples. The weights are samples of a continuous-time function, so every frequency lands
/// on bin `k mod n` and its mirror on `-k mod n` (aliasing); within the baseband (0 < k <
/// n / 2) that is `buffer[k] += value`, as an inverse FFT of the baseband alone takes it.
fn fold_into(buffer: &mut [Complex64], n: usize, k: usize, value: Complex64) {
    let r = k % n;
    if k == 0 {
        buffer[0] += value;
    } else if r == 0 || 2 * r == n {
        // The frequency and its mirror on the same bin.
        buffer[r] += 2.0 * value.re;
    } else if 2 * r < n {
        buffer[r] += value;
    } else {
        buffer[n - r] += value.conj();
    }
}

/// Decay rate of the regularised asymptote exp(-eps t)/Z_s [1/s]; any value with
/// exp(-eps T_fft) negligible works, since the asymptote is removed and added back exactly.
const ASYMPTOTE_DECAY: f64 = 100.0;

/// The speed-independent grid of step weights W (f32 to halve the memory; 7 significant
/// digits are far below the model's accuracy).
#[derive(Debug, Clone)]
pub struct RailGreenGrid {
    pub track: Track,
    pub settings: GreenSettings,
    points: usize,
    bays: usize,
    taps: usize,
    layout: GridLayout,
    /// The stored pair of each receiver phase and source grid point.
    pairs: PairTable,
    /// data[(j / TAP_TILE) * tile_stride + layout.index(m, a, b) * TAP_TILE + j % TAP_TILE];
    /// one more pair after the stored ones, all zero, is what lies beyond the grid's bays.
    data: Vec<f32>,
    /// Stored pairs and the zero pair, times [`TAP_TILE`].
    tile_stride: usize,
    /// Largest |W| at negative times (the last quarter of the FFT period, where a causal g
    /// vanishes) relative to the largest |W| of the grid.
    pub causality_error: f64,
    /// Receptance at 0 Hz at the support point (source and receiver at 0) [m/N].
    pub static_compliance_support: f64,
    /// Sum of W over the whole FFT period for that pair (equals the static compliance).
    pub integral_support: f64,
    /// The sets of matrices last asked for ([`Self::matrix_set`]).
    recent_sets: RecentSets,
}

/// The Green's matrices of one speed for a list of wheel offsets (a solver's: one per
/// distance between two wheels, index `(j - i) + N - 1` for the rail under wheel i from the
/// force of wheel j).
pub type MatrixSet = Vec<GreensMatrix>;

/// Sets of matrices by their (speed, offsets) bits, the most recently asked for first, at
/// most [`RECENT_SETS`]. A clone of a grid starts with none.
#[derive(Debug, Default)]
struct RecentSets(Mutex<VecDeque<(Vec<u64>, Arc<MatrixSet>)>>);

impl Clone for RecentSets {
    fn clone(&self) -> Self {
        Self::default()
    }
}

/// Sets of matrices a grid keeps ([`RailGreenGrid::matrix_set`]): a bogie's set of three is
/// ~0.4 MB.
pub const RECENT_SETS: usize = 8;

/// Hat-weighted time function of the asymptote exp(-eps (t - t0)) H(t - t0) / Z,
/// periodised with the FFT period (the shifts by one period either way; further ones are
/// below exp(-eps T)).
struct Asymptote {
    dt: f64,
    z: f64,
    period: f64,
    /// int (1 - |s|/dt) exp(eps s) ds over [-dt, dt] / Z = dt 2 (cosh(eps dt) - 1)/(eps dt)^2 / Z.
    plateau: f64,
}

impl Asymptote {
    fn new(dt: f64, z: f64, period: f64) -> Self {
        let x = ASYMPTOTE_DECAY * dt;
        Self {
            dt,
            z,
            period,
            plateau: dt * 2.0 * (x.cosh() - 1.0) / (x * x) / z,
        }
    }

    fn single(&self, t: f64, t0: f64) -> f64 {
        use crate::timoshenko::GAUSS5;
        let (eps, dt) = (ASYMPTOTE_DECAY, self.dt);
        let u = t - t0;
        if u <= -dt {
            return 0.0;
        }
        if u >= dt {
            return (-eps * u).exp() * self.plateau;
        }
        // int_{-dt}^{min(dt, u)} (1 - |s|/dt) exp(-eps (u - s)) ds, split at the kink s = 0.
        let mut acc = 0.0;
        for (lo, hi) in [(-dt, u.min(0.0)), (0.0, u.min(dt))] {
            if hi <= lo {
                continue;
            }
            for (xg, wg) in GAUSS5 {
                let s = lo + 0.5 * (hi - lo) * (xg + 1.0);
                acc += 0.5 * (hi - lo) * wg * (1.0 - s.abs() / dt) * (-eps * (u - s)).exp();
            }
        }
        acc / self.z
    }

    /// The weight at time t for a front arriving at t0.
    fn weight(&self, t: f64, t0: f64) -> f64 {
        self.single(t - self.period, t0) + self.single(t, t0) + self.single(t + self.period, t0)
    }

    /// [`Self::weight`] at t = j dt for j = 0 .. out.len() (within one FFT period, a front
    /// within it: 0 <= t0 < period - dt). Past the front's hat (t - t0 >= dt) the two
    /// copies that reach the period are `plateau exp(-eps (t - t0)) (1 + exp(-eps T))`, the
    /// exponential advanced by one factor per tap and evaluated afresh every 64 taps
    /// (relative difference from [`Self::weight`] ~1e-14, unit test
    /// `asymptote_weights_equal_their_direct_evaluation`); the taps at the hat directly.
    fn fill_weights(&self, t0: f64, out: &mut [f64]) {
        let (eps, dt) = (ASYMPTOTE_DECAY, self.dt);
        debug_assert!(t0 >= 0.0 && t0 + dt < self.period && out.len() as f64 * dt <= self.period);
        let per_tap = (-eps * dt).exp();
        let copies = self.plateau * (1.0 + (-eps * self.period).exp());
        let mut decay = 0.0;
        for (j, w) in out.iter_mut().enumerate() {
            let t = j as f64 * dt;
            let u = t - t0;
            if u < dt {
                *w = self.weight(t, t0);
                continue;
            }
            decay = if j % 64 == 0 || decay == 0.0 {
                (-eps * u).exp()
            } else {
                decay * per_tap
            };
            *w = decay * copies;
        }
    }
}

impl RailGreenGrid {
    /// Builds the grid: Floquet receptances on the grid for every frequency, then one inverse
    /// FFT per (receiver, source) pair. Parallel over frequencies and sources (rayon).
    pub fn build(track: &Track, settings: GreenSettings) -> Result<Self, GreenError> {
        let dt = settings.time_step();
        let p = settings.points_per_bay;
        let taps = settings.taps();
        let d = track.spacing;
        let h = d / p as f64;
        // Bays between receiver and source: the wheels' distance plus the travel within the
        // memory, plus the stencil.
        let bays =
            ((settings.reach + settings.max_speed * taps as f64 * dt) / d).floor() as usize + 2;
        let fft_len = {
            let n = (settings.sample_rate / settings.frequency_step).round() as usize;
            n + n % 2
        };
        let df = settings.sample_rate / fft_len as f64;
        // Receptance frequencies k df up to the band limit, which may lie above the solver's
        // Nyquist frequency: those fold into the baseband (`fold_into`).
        let band_bins = (settings.band_limit / df + 1e-9).floor() as usize + 1;
        let rail = track.rail;

        // Stage 1: per frequency, the waves and the field transfers T(a h), a = 0..=P.
        struct Bin {
            waves: FloquetWaves,
            transfers: Vec<Matrix4<f64>>,
            /// e1^T T(a h) J Psi_R for a = 0..P.
            right_rows: Vec<nalgebra::Vector2<Complex64>>,
        }
        let per_bin: Vec<Bin> = (0..band_bins)
            .into_par_iter()
            .map(|k| {
                let f = k as f64 * df;
                let omega = 2.0 * PI * f;
                let waves = FloquetWaves::new(track, omega)?;
                // T(a h) = T(h)^a: the rail is uniform between supports, so one matrix
                // exponential and P products instead of P + 1 exponentials.
                let step = rail.field_transfer(omega, h);
                let mut transfers = Vec::with_capacity(p + 1);
                transfers.push(Matrix4::identity());
                for a in 0..p {
                    let next = transfers[a] * step;
                    transfers.push(next);
                }
                let right_rows = transfers[..p]
                    .iter()
                    .map(|t| waves.right_wave_row(t))
                    .collect();
                Ok(Bin {
                    waves,
                    transfers,
                    right_rows,
                })
            })
            .collect::<Result<_, GreenError>>()?;
        // The rows receiver by receiver ([a][k]), as the pairs read them.
        let right_rows: Vec<nalgebra::Vector2<Complex64>> = (0..p)
            .flat_map(|a| per_bin.iter().map(move |bin| bin.right_rows[a]))
            .collect();
        // Within the source's bay, e1^T T(D h) for the distances D = 0 .. P - 1 from the
        // source, distance by distance ([D][k]): read bin by bin from each bin's own
        // transfers, every value was a cache miss (a fifth of the build's time).
        let displacement_rows: Vec<[f64; 4]> = (0..p)
            .flat_map(|d| {
                per_bin
                    .iter()
                    .map(move |bin| super::periodic::displacement_row(&bin.transfers[d]))
            })
            .collect();

        // Stage 2: per source point, receiver by receiver, its receptance at every frequency,
        // then its inverse FFT.
        let z_s = rail.shear_impedance();
        let c_s = rail.shear_wave_speed();
        let period = 1.0 / df;
        let fft = realfft::RealFftPlanner::<f64>::new().plan_fft_inverse(fft_len);
        let asymptote = Asymptote::new(dt, z_s, period);
        // Per frequency of the band, independent of the pair: the hat function's spectrum
        // dt sinc^2(w dt / 2), and the asymptote's spectrum (without its delay).
        let hat: Vec<f64> = (0..band_bins)
            .map(|k| {
                let half = 0.5 * 2.0 * PI * k as f64 * df * dt;
                let sinc = if half == 0.0 { 1.0 } else { half.sin() / half };
                dt * sinc * sinc
            })
            .collect();
        let front: Vec<Complex64> = (0..band_bins)
            .map(|k| {
                let omega = 2.0 * PI * k as f64 * df;
                hat[k] / (Complex64::new(ASYMPTOTE_DECAY, omega) * z_s)
            })
            .collect();
        let block = bays * p * taps;
        let layout = GridLayout::new(p, bays);
        struct SourceResult {
            /// Largest |W| at negative times and at kept times, over this source's pairs.
            negative: f64,
            peak: f64,
            integral_at_self: f64,
        }
        // The trapezoidal rule's half weight at the band's edge (the asymptote stands for the
        // receptance beyond it); with the hat's spectrum, what multiplies a receptance.
        let edge = |k: usize| {
            if k > 0 && k + 1 == band_bins {
                0.5
            } else {
                1.0
            }
        };
        let in_band: Vec<f64> = hat.iter().enumerate().map(|(k, &h)| edge(k) * h).collect();
        // The shear-wave front exp(-i w r/c_s)/(i w Z_s) is the receptance's limit beyond the
        // band (within 4-8 % at 40 kHz also across supports, whose pads pass most of it): it
        // is removed within the band, stands for the receptance above it, and its exact time
        // function is added back. This takes the band-limit ringing of the jump out of g.
        // Removing it is linear in the spectrum and depends only on the distance r = D h
        // between receiver and source, so it is done once per D (D = 0 .. bays P - 1): the
        // front's time function minus the inverse FFT of its folded in-band spectrum, over the
        // whole FFT period [m/N].
        let distances = bays * p;
        let front_corrections: Vec<f64> = (0..distances)
            .into_par_iter()
            .flat_map_iter(|distance| {
                let t0 = distance as f64 * h / c_s;
                // The front's delay exp(-i w t0), advanced bin by bin (renormalised now and
                // then to stay on the unit circle).
                let step = Complex64::new(0.0, -2.0 * PI * df * t0).exp();
                let mut phase = Complex64::new(1.0, 0.0);
                let mut buffer = fft.make_input_vec();
                for (k, &front) in front.iter().enumerate() {
                    fold_into(&mut buffer, fft_len, k, -edge(k) * phase * front);
                    phase *= step;
                    if k % 64 == 63 {
                        phase /= phase.norm();
                    }
                }
                let mut output = fft.make_output_vec();
                let mut scratch = fft.make_scratch_vec();
                inverse_fft(fft.as_ref(), &mut buffer, &mut output, &mut scratch);
                let mut exact = vec![0.0; fft_len];
                asymptote.fill_weights(t0, &mut exact);
                exact.into_iter().zip(output).map(move |(e, o)| e + o * df)
            })
            .collect();
        // Per thread, reused source after source (a fresh buffer per source cost ~10 % of the
        // build in zeroing and page faults). A pair's spectrum is made as it is folded, just
        // before its FFT (the spectra of a whole source, 30 MB, had gone to memory and back).
        struct Scratch {
            /// The right-decaying waves' amplitudes at the start of a bay, per frequency.
            amplitudes: Vec<nalgebra::Vector2<Complex64>>,
            /// The source's weights, [m][a][j].
            weights: Vec<f32>,
        }
        let compute_source = |b: usize,
                              scratch: &mut Scratch|
         -> Result<SourceResult, GreenError> {
            let Scratch {
                amplitudes,
                weights,
            } = scratch;
            let sources = per_bin
                .iter()
                .map(|bin| {
                    bin.waves
                        .point_force(b as f64 * h, &bin.transfers[b], &bin.transfers[p - b])
                })
                .collect::<Result<Vec<_>, _>>()?;
            let mut buffer = fft.make_input_vec();
            let mut output = fft.make_output_vec();
            let mut fft_scratch = fft.make_scratch_vec();
            let mut negative_max: f64 = 0.0;
            let mut peak_max: f64 = 0.0;
            let mut integral_at_self = 0.0;
            for m in 0..bays {
                if m >= 1 {
                    amplitudes.clear();
                    amplitudes.extend(
                        (sources.iter().zip(&per_bin))
                            .map(|(src, bin)| src.right_amplitudes(&bin.waves, m as i64)),
                    );
                }
                for a in (0..p).filter(|&a| layout.is_stored(m, a, b)) {
                    if m >= 1 {
                        // Beyond the source's bay: the receiver's wave row times the waves'
                        // amplitudes, made as it is folded.
                        let rows = &right_rows[a * band_bins..(a + 1) * band_bins];
                        let amplitudes = &amplitudes[..band_bins];
                        fold_weighted_with(&mut buffer, fft_len, band_bins, &in_band, |k| {
                            let (row, amp) = (&rows[k], &amplitudes[k]);
                            row[0] * amp[0] + row[1] * amp[1]
                        });
                    } else {
                        let d = a - b;
                        let rows = &displacement_rows[d * band_bins..(d + 1) * band_bins];
                        let sources = &sources[..band_bins];
                        fold_weighted_with(&mut buffer, fft_len, band_bins, &in_band, |k| {
                            sources[k].displacement_after(&rows[k])
                        });
                    }
                    let distance = m * p + a - b;
                    inverse_fft(fft.as_ref(), &mut buffer, &mut output, &mut fft_scratch);
                    let correction =
                        &front_corrections[distance * fft_len..(distance + 1) * fft_len];
                    let base = (m * p + a) * taps;
                    peak_max = peak_max.max(store_weights(
                        &output[..taps],
                        &correction[..taps],
                        df,
                        &mut weights[base..base + taps],
                    ));
                    // Negative times: the last quarter of the period.
                    let negative = fft_len - fft_len / 4;
                    negative_max = negative_max.max(largest_weight(
                        &output[negative..],
                        &correction[negative..],
                        df,
                    ));
                    if m == 0 && a == 0 && b == 0 {
                        integral_at_self =
                            (0..fft_len).map(|j| output[j] * df + correction[j]).sum();
                    }
                }
            }
            Ok(SourceResult {
                negative: negative_max,
                peak: peak_max,
                integral_at_self,
            })
        };

        // Sources in batches of one per thread, each scattered from [b][m][a][j] into the
        // tiled layout before the next batch: the build's peak memory is the
        // grid plus one batch, not the grid twice.
        let tile_stride = layout.slots() * TAP_TILE;
        let mut data = vec![0.0f32; taps.div_ceil(TAP_TILE) * tile_stride];
        let (mut negative, mut peak, mut integral_support) = (0.0f64, 0.0f64, 0.0);
        let batch = rayon::current_num_threads().max(1);
        let mut scratches: Vec<Scratch> = (0..batch.min(p))
            .map(|_| Scratch {
                amplitudes: Vec::with_capacity(band_bins),
                weights: vec![0.0; block],
            })
            .collect();
        for first in (0..p).step_by(batch) {
            let results: Vec<SourceResult> = (first..(first + batch).min(p))
                .into_par_iter()
                .zip(scratches.par_iter_mut())
                .map(|(b, scratch)| compute_source(b, scratch))
                .collect::<Result<_, GreenError>>()?;
            for (i, (s, scratch)) in results.into_iter().zip(&scratches).enumerate() {
                let b = first + i;
                negative = negative.max(s.negative);
                peak = peak.max(s.peak);
                if b == 0 {
                    integral_support = s.integral_at_self;
                }
                for m in 0..bays {
                    for a in (0..p).filter(|&a| layout.is_stored(m, a, b)) {
                        let from = (m * p + a) * taps;
                        let to = layout.index(m, a, b) * TAP_TILE;
                        let row = &scratch.weights[from..from + taps];
                        for (tile, taps) in row.chunks(TAP_TILE).enumerate() {
                            let at = tile * tile_stride + to;
                            data[at..at + taps.len()].copy_from_slice(taps);
                        }
                    }
                }
            }
        }
        drop((per_bin, scratches));
        let causality_error = negative / peak;
        let static_compliance_support = super::PeriodicTrack::new(*track)
            .receptance(0.0, 0.0, 0.0)?
            .re;
        Ok(Self {
            track: *track,
            settings,
            points: p,
            bays,
            taps,
            pairs: PairTable::new(&layout, bays),
            layout,
            data,
            tile_stride,
            causality_error,
            static_compliance_support,
            integral_support,
            recent_sets: RecentSets::default(),
        })
    }

    /// Step weight W_j [m/N] for a receiver at `m d + a h`, source at `b h`.
    pub fn weight(&self, m: usize, a: usize, b: usize, j: usize) -> f64 {
        let pair = self.layout.index(m, a, b);
        self.data[(j / TAP_TILE) * self.tile_stride + pair * TAP_TILE + j % TAP_TILE] as f64
    }

    pub fn points_per_bay(&self) -> usize {
        self.points
    }

    pub fn taps(&self) -> usize {
        self.taps
    }

    pub fn bays(&self) -> usize {
        self.bays
    }

    /// Memory held by the grid [bytes].
    pub fn memory_bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<f32>()
    }

    /// The Green's matrix of the track for a constant speed (eq 20): the rail under a wheel
    /// from the force of a wheel `offset` metres behind it (0: the wheel itself; negative:
    /// a wheel ahead).
    ///
    /// Tap j of receiver phase `a h` interpolates linearly between the grid points g and
    /// g + 1 around its source `a h - offset - V j dt` (within one bay: g + 1 is the next
    /// bay's support point when g is the last of a bay). The source's grid step and fraction
    /// are found once per tap (receiver a's are receiver 0's shifted by a points), the stored
    /// pair of a grid point comes from [`PairTable`], and one receiver's reads are prefetched
    /// while the one before is interpolated: each new pair is a new cache line of a grid far
    /// larger than the caches (waiting on those reads was two thirds of the build, the
    /// per-tap arithmetic with its branches most of the rest: 1.6-2.4 ms, then 0.35-0.65 ms;
    /// with every phase's node weights solved together and the rows built with their zeros,
    /// 0.43 -> 0.31 ms on the EPYC; those reads are now ~two thirds of it).
    pub fn greens_matrix(&self, speed: f64, offset: f64) -> Result<GreensMatrix, GreenError> {
        let max = self.settings.max_speed;
        if !(0.0..=max).contains(&speed) || !speed.is_finite() {
            return Err(GreenError::SpeedOutOfRange { speed, max });
        }
        let layout = self.settings.history_layout();
        // Blocks only where the sharp part of the kernel is at full rate: the shear front
        // from a force at any lag arrives within half the full-rate memory (a wheel's own
        // matrix; a neighbour up to ~10 m away at the defaults).
        let front = offset.abs() / (self.track.rail.shear_wave_speed() - speed);
        let multi_rate = front <= 0.5 * self.settings.full_rate_memory;
        // The source's nearest approach to the receiver over the full-rate lags (a wheel
        // ahead, offset < 0, comes nearer as the lag grows).
        let rolled = speed * self.settings.full_rate_memory;
        let nearest = if offset >= 0.0 {
            offset
        } else {
            (-offset - rolled).max(0.0)
        };
        let interpolated = nearest < self.track.spacing;
        let mut kernels = self.kernels(speed, offset, kernel_stride(layout));
        // Causality: the current weight W_0 holds what a force does within the step it acts
        // in; a force more than two steps' travel of the fastest front away does nothing
        // there (what the band-limited kernel leaves, 2e-14 m/N at a bogie's 2.5 m against
        // 1e-10 for the wheel's own, is the band limit's ringing ahead of the front). So a
        // neighbour's W_0 is 0, and the wheels' contacts are solved apart within a step.
        let reach = 2.0 * self.settings.time_step() * self.track.rail.fastest_front();
        if offset.abs() > reach {
            for row in kernels.values.chunks_exact_mut(kernels.stride) {
                row[0] = 0.0;
            }
        }
        Ok(GreensMatrix::from_kernels(
            speed,
            offset,
            self.track.spacing,
            self.points,
            layout,
            (multi_rate, interpolated),
            &kernels,
        ))
    }

    /// [`Self::greens_matrix`] at `speed` for each of `offsets`, shared: the grid keeps the
    /// last [`RECENT_SETS`] sets asked for, so that the samples of a dataset at one speed (or
    /// at a few), the runs of a sweep over defects and a solver's restart build their
    /// matrices once (0.3-0.4 ms each at the defaults). The same matrices as a build gives:
    /// a set is found by the bits of its speed and offsets.
    pub fn matrix_set(&self, speed: f64, offsets: &[f64]) -> Result<Arc<MatrixSet>, GreenError> {
        let key: Vec<u64> = std::iter::once(speed)
            .chain(offsets.iter().copied())
            .map(f64::to_bits)
            .collect();
        let recent = || self.recent_sets.0.lock().unwrap_or_else(|e| e.into_inner());
        {
            let mut sets = recent();
            if let Some(at) = sets.iter().position(|(k, _)| *k == key) {
                let found = sets.remove(at).expect("found at this index");
                let set = found.1.clone();
                sets.push_front(found);
                return Ok(set);
            }
        }
        // Built without the lock: solvers on other threads go on meanwhile.
        let set = Arc::new(
            offsets
                .iter()
                .map(|&offset| self.greens_matrix(speed, offset))
                .collect::<Result<MatrixSet, _>>()?,
        );
        let mut sets = recent();
        sets.push_front((key, set.clone()));
        sets.truncate(RECENT_SETS);
        Ok(set)
    }

    /// Every receiver phase's taps W_0 (the current step) .. W_{taps-1}, in rows of `stride`
    /// (>= taps; zero past the taps).
    fn kernels(&self, speed: f64, offset: f64, stride: usize) -> Kernels {
        let p = self.points;
        let taps = self.taps;
        let h = self.track.spacing / p as f64;
        let steps_per_tap = speed * self.settings.time_step() / h;
        // Receiver a h sees the source j taps back at u_j + a grid steps from its support,
        // u_j that of receiver 0: the same fraction for every receiver.
        let sources: Vec<(usize, f64)> = (0..taps)
            .map(|j| self.pairs.point(-offset / h - steps_per_tap * j as f64))
            .collect();
        // Where in the grid the two reads of each tap of receiver a in tile t are (and the
        // fraction), their cache lines asked for.
        let reads = |a: usize, t: usize, out: &mut Vec<(usize, usize, f64)>| {
            out.clear();
            let pairs = self.pairs.row(a);
            let tile = t * self.tile_stride;
            let first = t * TAP_TILE;
            for (r, &(k, f)) in sources[first..(first + TAP_TILE).min(taps)]
                .iter()
                .enumerate()
            {
                let at = |k: usize| tile + pairs[k] as usize * TAP_TILE + r;
                let (lower, upper) = (at(k + a), at(k + a + 1));
                prefetch(&self.data, lower);
                prefetch(&self.data, upper);
                out.push((lower, upper, f));
            }
        };
        assert!(stride >= taps, "rows of {stride} for {taps} taps");
        let mut kernels = vec![0.0; p * stride];
        let (mut current, mut next) = (Vec::with_capacity(TAP_TILE), Vec::with_capacity(TAP_TILE));
        let tiles = taps.div_ceil(TAP_TILE);
        reads(0, 0, &mut current);
        // Tile by tile (all receivers' reads of a tile lie in one stretch of the grid), each
        // receiver's reads asked for while the one before is interpolated.
        for t in 0..tiles {
            for a in 0..p {
                if a + 1 < p {
                    reads(a + 1, t, &mut next);
                } else if t + 1 < tiles {
                    reads(0, t + 1, &mut next);
                }
                let kernel = &mut kernels[a * stride..][..taps];
                for (r, &(lower, upper, f)) in current.iter().enumerate() {
                    let w = (1.0 - f) * self.data[lower] as f64 + f * self.data[upper] as f64;
                    kernel[t * TAP_TILE + r] = w;
                }
                std::mem::swap(&mut current, &mut next);
            }
        }
        Kernels {
            values: kernels,
            taps,
            stride,
        }
    }
}

/// The length of a kernel row with the zeros that the last node's hat reads past the memory
/// ([`NodeSolve::weights`]).
fn kernel_stride(layout: HistoryLayout) -> usize {
    (layout.near + (layout.nodes + 2) * layout.block + 1).max(layout.lags + 1)
}

/// Every receiver phase's kernel taps W_0 .. W_{taps-1} by lag, one row after the other, each
/// padded with zeros to `stride` (the last node's hat reaches past the memory).
struct Kernels {
    values: Vec<f64>,
    taps: usize,
    stride: usize,
}

impl Kernels {
    fn phases(&self) -> usize {
        self.values.len() / self.stride
    }

    /// Phase p's row (taps only; p beyond the last wraps to the bay's first phases).
    fn row(&self, p: usize) -> &[f64] {
        &self.padded(p)[..self.taps]
    }

    /// Phase p's row with its zeros.
    fn padded(&self, p: usize) -> &[f64] {
        &self.values[p % self.phases() * self.stride..][..self.stride]
    }
}

/// For each receiver phase a and grid point g (in cells of P points from the receiver's
/// support, negative behind it), the stored pair that holds g(a h, g h): a source behind
/// (or at) the receiver m = -cell bays back is pair (m, a, b); a source ahead is served by
/// reciprocity, g(x, xi) = g(xi, x), as pair (cell, b, a). Points beyond the grid's bays
/// read the zero pair.
#[derive(Debug, Clone)]
struct PairTable {
    /// Grid points per receiver: -bays P ..= (bays + 1) P.
    span: usize,
    lowest: i64,
    pairs: Vec<u32>,
}

impl PairTable {
    fn new(layout: &GridLayout, bays: usize) -> Self {
        let p = layout.points as i64;
        let lowest = -(bays as i64) * p;
        let highest = (bays as i64 + 1) * p;
        let span = (highest - lowest + 1) as usize;
        let zero = u32::try_from(layout.pairs()).expect("fewer than 2^32 pairs");
        let mut pairs = Vec::with_capacity(layout.points * span);
        for a in 0..p {
            for g in lowest..=highest {
                let (cell, b) = (g.div_euclid(p), g.rem_euclid(p));
                let (m, receiver, source) = if g <= a { (-cell, a, b) } else { (cell, b, a) };
                pairs.push(if m < bays as i64 {
                    layout.index(m as usize, receiver as usize, source as usize) as u32
                } else {
                    zero
                });
            }
        }
        Self {
            span,
            lowest,
            pairs,
        }
    }

    /// The pairs of receiver phase `a` by grid point, from the table's lowest.
    fn row(&self, a: usize) -> &[u32] {
        &self.pairs[a * self.span..(a + 1) * self.span]
    }

    /// For a source at `u` grid steps from the support of receiver 0: the entry of the grid
    /// point at or below it (the next entry is the point above; receiver a reads entries a
    /// further on) and the fraction of the way to the next. A source beyond the grid's bays
    /// is moved to the edge of the table, where every receiver reads the zero pair (the
    /// fraction at the lower edge is 0, so the point above it is not read). Without
    /// branches, so that the taps pipeline. (A source a rounding error below a grid point
    /// reads it with f = 1 - 1e-15 from the point below: the same weight to 1e-15.)
    #[inline]
    fn point(&self, u: f64) -> (usize, f64) {
        let lowest = self.lowest as f64;
        let u = u.clamp(lowest, -lowest);
        let g = crate::wrap::floor(u);
        ((g - lowest) as usize, u - g)
    }
}

/// The Green's matrix of the track for one speed: for each receiver phase a (of P), the
/// step weights of the rail displacement at the contact point due to the past contact forces,
/// stored oldest first so that it dots with a history slice.
///
/// What lies beyond the memory is dropped. For a moving wheel that part is small: the
/// moving-load deflection under a constant force agrees with the direct FE integration to
/// 0.22 % at 62 m/s and 0.46 % at 20 m/s with 50 ms kept (`tests/greens_matrix.rs`). For a
/// wheel at standstill it is not: the ballast block and the Maxwell subgrade creep for
/// ~0.1 s, so 50 ms keep only 90 % of the static compliance. (A quasi-static tail, static
/// compliance minus the kept weights, is wrong at speed: it reduced the sleeper-passing
/// lines by 25 % against the FE oracle, so it is not used.)
#[derive(Debug, Clone)]
pub struct GreensMatrix {
    pub speed: f64,
    /// Distance of the source wheel behind the receiver wheel [m].
    pub offset: f64,
    spacing: f64,
    points: usize,
    taps: usize,
    layout: HistoryLayout,
    /// Whether the older taps act through the history's nodes ([`super::history`]) or every
    /// tap is applied. Nodes serve the wheel's own matrix and a neighbour whose shear front
    /// arrives within half the full-rate memory (2.5 m apart: extremes within 0.1 % of every
    /// tap, `tests/bogie.rs`); not one 30 m away, whose waves arrive after 15 ms: the error
    /// of block sums (the nodes' forerunner) on its flat impacts, 136 N, was 18 times the
    /// coupling itself.
    multi_rate: bool,
    /// Whether the full-rate taps are interpolated between the two receiver phases around
    /// the wheel (its own matrix, and a neighbour whose force lands within a sleeper bay of
    /// it during the full-rate memory), or read at the nearest half phase, like the node
    /// rows: the response to a force a bay or more away, or older than the full-rate
    /// memory, varies little along the bay (see [`GreensMatrix::response_on`]).
    interpolated: bool,
    /// Per receiver phase (`interpolated`) or half phase, the full-rate taps of lags
    /// [`HistoryLayout::near_window`] .. 2 (beyond `near`, node 0's weight times its hat)
    /// led by zeros to [`HistoryLayout::near_row`] (multi-rate), or `lags` .. 2, oldest
    /// first, f32 for the SIMD kernel ([`ForceHistory::recent`], [`ForceHistory::all`]);
    /// lag 1 is in `lag_one`.
    near: LineAligned,
    /// The length of a row of `near`.
    window: usize,
    /// Per row of `near`, its tap of lag 1 [m/N], applied to the history's newest force in
    /// f64 ([`ForceHistory::newest`]): so the dot products do not read the force the step
    /// before has just solved, and the solver reads the next step's response before that
    /// force is stored ([`ForceHistory::read_next`]).
    lag_one: Vec<f64>,
    /// Per half phase, the taps at the nodes beyond the full-rate lags, oldest first, over
    /// `block` (they multiply the history's node sums, [`super::history`]).
    far: LineAligned,
    /// Per receiver phase, the sum of its past taps [m/N] (the response to the static load).
    past_sum: Vec<f64>,
    /// Per receiver phase, the current-step weight [m/N].
    current: Vec<f64>,
}

impl GreensMatrix {
    /// From the full kernels (`taps` per receiver phase, W_0 the current step first), split
    /// as `layout` says; the full-rate rows on the receiver phases if `interpolated`, else
    /// (like the node rows) on the half phases.
    fn from_kernels(
        speed: f64,
        offset: f64,
        spacing: f64,
        points: usize,
        layout: HistoryLayout,
        (multi_rate, interpolated): (bool, bool),
        kernels: &Kernels,
    ) -> Self {
        let taps = kernels.taps;
        let lags = taps - 1;
        let block = layout.block;
        // A full-rate row: its taps of lags `full_rate` .. 2 (oldest first), led by zeros to
        // whole vectors (multi-rate); lag 1 apart.
        let full_rate = if multi_rate {
            layout.near_window()
        } else {
            lags
        };
        let window = if multi_rate {
            layout.near_row()
        } else {
            lags.max(1) - 1
        };
        let lead = window + 1 - full_rate.max(1);
        let near_rows = if interpolated { points } else { 2 * points };
        let mut near = Vec::with_capacity(near_rows * window);
        let mut lag_one = Vec::with_capacity(near_rows);
        // Per phase, the node weights (multi-rate; none otherwise).
        let nodes = if multi_rate {
            NodeSolve::new(layout).weights(&kernels.values, kernels.stride)
        } else {
            Vec::new()
        };
        let mut push_near = |padded: &[f64], node: f64| {
            // Oldest first: lags full_rate ..= 2; beyond `near` (multi-rate), node 0's
            // weight times its hat.
            let tap = |lag: usize| match lag.checked_sub(layout.near) {
                Some(k) if multi_rate && k > 0 => node * (1.0 - k as f64 / block as f64),
                _ => padded[lag],
            };
            near.extend(std::iter::repeat_n(0.0, lead));
            near.extend((2..=full_rate).rev().map(|lag| tap(lag) as f32));
            // Lag 1 (none without full-rate taps).
            lag_one.push(if full_rate >= 1 { tap(1) } else { 0.0 });
        };
        let node_zero = |p: usize| nodes.get(p % points).map_or(0.0, |n| n[0]);
        let mut midway = vec![0.0; kernels.stride];
        for p in 0..points {
            push_near(kernels.padded(p), node_zero(p));
            if !interpolated {
                // Half phase 2 p + 1: midway to the next phase (the bay's first after its
                // last), the mean of the two rows, as the linear interpolation gives there.
                for (w, (x, y)) in midway
                    .iter_mut()
                    .zip(kernels.padded(p).iter().zip(kernels.padded(p + 1)))
                {
                    *w = 0.5 * (x + y);
                }
                push_near(&midway, 0.5 * (node_zero(p) + node_zero(p + 1)));
            }
        }
        let far = node_rows(layout, &nodes);
        let rows = || (0..points).map(|p| kernels.row(p));
        Self {
            speed,
            offset,
            spacing,
            points,
            taps,
            layout,
            multi_rate,
            interpolated,
            near: LineAligned::new(&near),
            window,
            lag_one,
            far: LineAligned::new(&far),
            past_sum: rows().map(|r| sum(&r[1..])).collect(),
            current: rows().map(|r| r[0]).collect(),
        }
    }

    pub fn taps(&self) -> usize {
        self.taps
    }

    /// Whether a force acts on the receiver within its own step (a non-zero current
    /// weight at some phase; not so for a neighbour beyond a step's reach of the fastest
    /// wave, [`RailGreenGrid::greens_matrix`]).
    pub fn acts_within_step(&self) -> bool {
        self.current.iter().any(|&c| c != 0.0)
    }

    /// How the force history must be kept for this matrix.
    pub fn layout(&self) -> HistoryLayout {
        self.layout
    }

    /// Where a wheel at `position` stands in its sleeper bay, as this matrix's receiver phases
    /// resolve it (the same for every matrix built from one grid).
    #[inline]
    pub fn bay_phase(&self, position: f64) -> BayPhase {
        self.bay_phase_on(position, crate::kernel::RunTime)
    }

    /// [`Self::bay_phase`] with the floor of `dispatch` (the same values).
    #[inline(always)]
    pub fn bay_phase_on<D: crate::kernel::Dispatch>(&self, position: f64, dispatch: D) -> BayPhase {
        self.bay_phase_by(crate::wrap::Period::new(self.spacing), position, dispatch)
    }

    /// [`Self::bay_phase_on`] for each of `positions` less `lag`, into `out` (the bay's
    /// reciprocal taken once).
    #[inline(always)]
    pub fn bay_phases_on<D: crate::kernel::Dispatch>(
        &self,
        positions: &[f64],
        lag: f64,
        out: &mut [BayPhase],
        dispatch: D,
    ) {
        #[cfg(target_arch = "x86_64")]
        if D::AVX2 && self.points <= i32::MAX as usize {
            // SAFETY: `D::AVX2` holds only for a dispatch had where the CPU has AVX2.
            return unsafe { self.bay_phases_avx2(positions, lag, out, dispatch) };
        }
        self.bay_phases_on_one_by_one(positions, lag, out, dispatch);
    }

    /// [`Self::bay_phases_on`] one position at a time.
    #[inline(always)]
    fn bay_phases_on_one_by_one<D: crate::kernel::Dispatch>(
        &self,
        positions: &[f64],
        lag: f64,
        out: &mut [BayPhase],
        dispatch: D,
    ) {
        let bay = crate::wrap::Period::new(self.spacing);
        for (phase, &x) in out.iter_mut().zip(positions) {
            *phase = self.bay_phase_by(bay, x - lag, dispatch);
        }
    }

    /// [`Self::bay_phases_on`] four at a time: the wrap into the bay, the phase and its
    /// weight in lanes (the same operations, so the same bits), the neighbours step by
    /// step; the last < 4 one by one.
    ///
    /// # Safety
    /// The CPU must have AVX2, and `points <= i32::MAX`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn bay_phases_avx2<D: crate::kernel::Dispatch>(
        &self,
        positions: &[f64],
        lag: f64,
        out: &mut [BayPhase],
        dispatch: D,
    ) {
        use std::arch::x86_64::*;
        let bay = crate::wrap::Period::new(self.spacing);
        let quads = out.len() / 4 * 4;
        let last = _mm_set1_epi32((self.points - 1) as i32);
        let (spacing, points) = (
            _mm256_set1_pd(self.spacing),
            _mm256_set1_pd(crate::wrap::index_f64(self.points)),
        );
        for (xs, phases) in positions[..quads]
            .chunks_exact(4)
            .zip(out[..quads].chunks_exact_mut(4))
        {
            let (mut lower, mut weight) = ([0u32; 4], [0.0; 4]);
            // SAFETY: the caller's (AVX2); `xs` four values, `lower` and `weight` four lanes.
            unsafe {
                let x = _mm256_sub_pd(_mm256_loadu_pd(xs.as_ptr()), _mm256_set1_pd(lag));
                let (wrapped, _) = bay.wrap_counted_avx2(x);
                let phase = _mm256_mul_pd(_mm256_div_pd(wrapped, spacing), points);
                // `index_below` in lanes: the truncation's "indefinite" (NaN, |phase| >= 2^31)
                // is above points - 1 < 2^31 unsigned, as in 64 bits.
                let i = _mm_min_epu32(_mm256_cvttpd_epi32(phase), last);
                _mm_storeu_si128(lower.as_mut_ptr().cast(), i);
                _mm256_storeu_pd(
                    weight.as_mut_ptr(),
                    _mm256_sub_pd(phase, _mm256_cvtepi32_pd(i)),
                );
            }
            for (k, phase) in phases.iter_mut().enumerate() {
                *phase = self.bay_phase_at(lower[k] as usize, weight[k]);
            }
        }
        self.bay_phases_on_one_by_one(&positions[quads..], lag, &mut out[quads..], dispatch);
    }

    #[inline(always)]
    fn bay_phase_by<D: crate::kernel::Dispatch>(
        &self,
        bay: crate::wrap::Period,
        position: f64,
        dispatch: D,
    ) -> BayPhase {
        let (wrapped, _) = bay.wrap_counted_by(position, |x| dispatch.floor(x));
        let phase = wrapped / self.spacing * crate::wrap::index_f64(self.points);
        // phase >= 0 (a NaN gives a valid index and a NaN weight).
        let lower = crate::wrap::index_below(phase, self.points);
        self.bay_phase_at(lower, phase - crate::wrap::index_f64(lower))
    }

    /// The phase `lower` with the upper's `weight` (< 1) as a [`BayPhase`].
    #[inline(always)]
    fn bay_phase_at(&self, lower: usize, weight: f64) -> BayPhase {
        // 2 lower, 2 lower + 1 or 2 lower + 2 (the bay's first after its last): the weight
        // rounded to halves (weight < 1, so the three cases are exhaustive).
        let half = 2 * lower + (weight >= 0.25) as usize + (weight >= 0.75) as usize;
        BayPhase {
            lower,
            // The next phase, the bay's first after its last (no integer division per step).
            upper: if lower + 1 == self.points {
                0
            } else {
                lower + 1
            },
            weight,
            half: if half == 2 * self.points { 0 } else { half },
        }
    }

    /// Rail displacement at the wheel at `position` (eq 20) split as
    /// (response to the past forces, weight of the current force). The past forces are the
    /// static load plus the deviations in `history` (kept with this matrix's layout).
    pub fn response(&self, position: f64, history: &ForceHistory, static_load: f64) -> (f64, f64) {
        self.response_at(self.bay_phase(position), history, static_load)
    }

    /// [`Self::response`] at a bay phase found before (by any matrix of the same grid).
    #[inline]
    pub fn response_at(
        &self,
        phase: BayPhase,
        history: &ForceHistory,
        static_load: f64,
    ) -> (f64, f64) {
        self.response_on(phase, history, static_load, crate::kernel::RunTime)
    }

    /// [`Self::response_at`] with the dot products of dispatch `D` (inlined into a loop
    /// compiled for its path). The full-rate taps of an interpolated matrix are dotted with
    /// the rows of the two receiver phases around the wheel and interpolated; the node sums,
    /// and every tap of a matrix that is not interpolated, with the row of the nearest half
    /// phase (see the module's doc).
    #[inline(always)]
    pub fn response_on<D: crate::kernel::Dispatch>(
        &self,
        phase: BayPhase,
        history: &ForceHistory,
        static_load: f64,
        dispatch: D,
    ) -> (f64, f64) {
        self.check_layout(history);
        self.response_read(
            phase,
            (history.read(), history.newest()),
            static_load,
            dispatch,
        )
    }

    /// Whether this matrix reads histories of `history`'s layout.
    pub fn reads(&self, history: &ForceHistory) -> bool {
        history.layout() == self.layout
    }

    /// [`Self::response_on`] of what is read of a history whose layout the caller has
    /// checked to be this matrix's ([`Self::reads`]), and its newest force deviation (lag 1)
    /// [N]: the solver's constant-speed loops check their matrices and histories once per
    /// call instead of at every step (the layouts' comparisons had been ~2 % of a step's
    /// instructions, ~4 % of a bogie's). A history of another layout is still not read out
    /// of bounds (the phase is checked here, the window's length and the dot products'
    /// lengths too), only wrongly.
    #[inline(always)]
    pub(crate) fn response_read<D: crate::kernel::Dispatch>(
        &self,
        phase: BayPhase,
        (history, newest): (HistoryRead, f64),
        static_load: f64,
        dispatch: D,
    ) -> (f64, f64) {
        self.dots_read(phase, history, dispatch)
            .response(newest, static_load)
    }

    /// The dot products of [`Self::response_read`], all it reads of the history but the
    /// newest force: so a loop can take them before that force is stored
    /// ([`ForceHistory::read_next`]).
    #[inline(always)]
    pub(crate) fn dots_read<D: crate::kernel::Dispatch>(
        &self,
        phase: BayPhase,
        history: HistoryRead,
        dispatch: D,
    ) -> ResponseDots<'_> {
        self.check_phase(phase);
        // The full-rate taps: interpolated, or at the nearest half phase (then `single`).
        let mut single = 0.0;
        let mut dynamic = (0.0, 0.0);
        // The full-rate window (multi-rate) or the memory: lags `window + 1` .. 2.
        let recent = history.last(self.window);
        if self.multi_rate {
            if self.interpolated {
                dynamic = dispatch.dot2(
                    self.near_row(phase.lower),
                    self.near_row(phase.upper),
                    recent,
                );
            } else {
                single = dispatch.dot1(self.near_row(phase.half), recent);
            }
            single += dispatch.dot1(self.far_row(phase), history.node_sums);
        } else if self.interpolated {
            dynamic = dispatch.dot2(
                self.near_row(phase.lower),
                self.near_row(phase.upper),
                recent,
            );
        } else {
            single = dispatch.dot1(self.near_row(phase.half), recent);
        }
        ResponseDots {
            matrix: self,
            phase,
            dynamic,
            single,
        }
    }

    /// [`Self::response_on`] of a wheel's own matrix (`self`, at its phase `own`) and of a
    /// neighbour's matrix (`cross`, at the neighbour's phase) from the same history, the
    /// same bits: with both multi-rate, `self` interpolated and `cross` not (a bogie's own
    /// and cross matrices), the history is read once for both (its full-rate window for the
    /// three rows, its node sums for the two far rows); otherwise the two responses.
    #[inline(always)]
    pub fn response_pair_on<D: crate::kernel::Dispatch>(
        &self,
        own: BayPhase,
        (cross, neighbour): (&Self, BayPhase),
        history: &ForceHistory,
        static_load: f64,
        dispatch: D,
    ) -> ((f64, f64), (f64, f64)) {
        self.check_layout(history);
        cross.check_layout(history);
        let fused = self.fuses_with(cross);
        // SAFETY: `fused` as `fuses_with` gives it.
        unsafe {
            self.response_pair_read(
                own,
                (cross, neighbour),
                (history.read(), history.newest()),
                static_load,
                fused,
                dispatch,
            )
        }
    }

    /// Whether [`Self::response_pair_on`] of this matrix and `cross` reads the history once
    /// for both.
    pub(crate) fn fuses_with(&self, cross: &Self) -> bool {
        self.multi_rate
            && cross.multi_rate
            && self.interpolated
            && !cross.interpolated
            && self.layout == cross.layout
    }

    /// [`Self::response_pair_on`] of a history both matrices read ([`Self::reads`], checked
    /// by the caller), `fused` as [`Self::fuses_with`] gives it (worked out once by the
    /// solver's loops: worked out here, its flags cost the bogie's step ~80 instructions).
    ///
    /// # Safety
    /// `fused` only where `self.fuses_with(cross)`: the fused reads take the cross matrix's
    /// rows at half phases and both matrices' node rows unchecked.
    #[inline(always)]
    pub(crate) unsafe fn response_pair_read<D: crate::kernel::Dispatch>(
        &self,
        own: BayPhase,
        (cross, neighbour): (&Self, BayPhase),
        (history, newest): (HistoryRead, f64),
        static_load: f64,
        fused: bool,
        dispatch: D,
    ) -> ((f64, f64), (f64, f64)) {
        if !fused {
            return (
                self.response_read(own, (history, newest), static_load, dispatch),
                cross.response_read(neighbour, (history, newest), static_load, dispatch),
            );
        }
        self.check_phase(own);
        cross.check_phase(neighbour);
        // Both matrices' full-rate rows are of the layout's length.
        let recent = history.last(self.window);
        let rows = (
            self.near_row(own.lower),
            self.near_row(own.upper),
            cross.near_row(neighbour.half),
        );
        let (dynamic, cross_near) = dispatch.dot2_dot1(rows, recent);
        let (own_far, cross_far) = dispatch.dot1_pair(
            self.far_row(own),
            cross.far_row(neighbour),
            history.node_sums,
        );
        // In `response_read`'s order: the full-rate parts, the node sums added to `single`
        // (from 0 for the own matrix), then lag 1.
        let dynamic = (
            dynamic.0 + self.lag_one_of(own.lower) * newest,
            dynamic.1 + self.lag_one_of(own.upper) * newest,
        );
        let mut own_single = 0.0;
        own_single += own_far;
        let mut cross_single = cross_near;
        cross_single += cross_far;
        cross_single += cross.lag_one_of(neighbour.half) * newest;
        (
            self.finish(own, static_load, dynamic, own_single),
            cross.finish(neighbour, static_load, (0.0, 0.0), cross_single),
        )
    }

    /// The reads of [`Self::near_row`], [`Self::far_row`] and [`Self::finish`] are
    /// unchecked (their bounds checks were 3 % of a step's instructions): a phase of this
    /// grid keeps them within the rows laid out in `from_kernels`, and this test makes sure
    /// of it.
    #[inline(always)]
    fn check_phase(&self, phase: BayPhase) {
        // lower, upper < points and half < 2 points, in one comparison.
        assert!(
            phase.lower.max(phase.upper).max(phase.half >> 1) < self.points,
            "a bay phase of another grid"
        );
    }

    #[inline(always)]
    fn check_layout(&self, history: &ForceHistory) {
        assert!(
            self.reads(history),
            "a force history of another Green's matrix layout"
        );
    }

    /// Row k of `near`, after [`Self::check_phase`] (k a phase, or a half phase where not
    /// interpolated).
    #[inline(always)]
    fn near_row(&self, k: usize) -> &[f32] {
        let len = self.window;
        // SAFETY: `near` holds `points` rows of `window` taps (2 points where not
        // interpolated), and k < points (half < 2 points) by `check_phase`.
        unsafe { self.near.get_unchecked(k * len..(k + 1) * len) }
    }

    /// The tap of lag 1 of row k of `near`, after [`Self::check_phase`].
    #[inline(always)]
    fn lag_one_of(&self, k: usize) -> f64 {
        // SAFETY: `lag_one` holds one value per row of `near`, k a row (as in `near_row`).
        unsafe { *self.lag_one.get_unchecked(k) }
    }

    /// The node row of `phase`'s half phase, after [`Self::check_phase`].
    #[inline(always)]
    fn far_row(&self, phase: BayPhase) -> &[f32] {
        let nodes = self.layout.nodes;
        let far = phase.half * nodes;
        // SAFETY: `far` holds 2 points rows of `nodes` (`node_rows`) and half < 2 points
        // (`check_phase`).
        unsafe { self.far.get_unchecked(far..far + nodes) }
    }

    /// The response from its dot products (the interpolated full-rate parts at the two
    /// phases, and what is read at the half phase), with the static load's part and the
    /// current weight interpolated between the phases; after [`Self::check_phase`].
    #[inline(always)]
    fn finish(
        &self,
        phase: BayPhase,
        static_load: f64,
        (dynamic_lower, dynamic_upper): (f64, f64),
        single: f64,
    ) -> (f64, f64) {
        let (a, next, f) = (phase.lower, phase.upper, phase.weight);
        // SAFETY: `past_sum` and `current` hold one value per phase, and a, next < points.
        let (past_sum, current) = unsafe {
            (
                [
                    *self.past_sum.get_unchecked(a),
                    *self.past_sum.get_unchecked(next),
                ],
                [
                    *self.current.get_unchecked(a),
                    *self.current.get_unchecked(next),
                ],
            )
        };
        let lower = past_sum[0] * static_load + dynamic_lower;
        let upper = past_sum[1] * static_load + dynamic_upper;
        let past = (1.0 - f) * lower + f * upper + single;
        let current = (1.0 - f) * current[0] + f * current[1];
        (past, current)
    }
}

/// The dot products of a Green's matrix's response at a bay phase of its grid
/// ([`GreensMatrix::dots_read`]), before lag 1 is applied ([`Self::response`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ResponseDots<'a> {
    matrix: &'a GreensMatrix,
    /// Checked to be of the matrix's grid.
    phase: BayPhase,
    /// The full-rate parts at the two receiver phases (interpolated matrices).
    dynamic: (f64, f64),
    /// What is read at the nearest half phase.
    single: f64,
}

impl ResponseDots<'_> {
    /// The response from the dot products and the history's newest force deviation (lag 1)
    /// [N], [`GreensMatrix::response_read`]'s.
    #[inline(always)]
    pub(crate) fn response(self, newest: f64, static_load: f64) -> (f64, f64) {
        let Self {
            matrix,
            phase,
            dynamic: (mut dynamic_lower, mut dynamic_upper),
            mut single,
        } = self;
        if matrix.interpolated {
            dynamic_lower += matrix.lag_one_of(phase.lower) * newest;
            dynamic_upper += matrix.lag_one_of(phase.upper) * newest;
        } else {
            single += matrix.lag_one_of(phase.half) * newest;
        }
        matrix.finish(phase, static_load, (dynamic_lower, dynamic_upper), single)
    }
}

/// A wheel's place in its sleeper bay on a Green's matrix's receiver grid: the phases below
/// and above it (the bay's first after its last) and the weight of the upper one.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BayPhase {
    lower: usize,
    upper: usize,
    weight: f64,
    /// The nearest of the 2 P half phases (k: phase k/2; 2 lower + 1 lies midway between
    /// the two phases), where the rows without interpolation are read.
    half: usize,
}

/// The solve for the weights of the nodes beyond the full-rate lags of a kernel row
/// ([`NodeSolve::weights`]), its elimination worked out once for every row of a layout.
struct NodeSolve {
    layout: HistoryLayout,
    /// Node 0's hat (one-sided) on the lags beyond `near`, by distance from its node.
    hat: Vec<f64>,
    /// Thomas's algorithm on the hats' Gram matrix (tridiagonal, symmetric): the constant
    /// off-diagonal, and per node the reciprocal pivot and the eliminated upper entry.
    off: f64,
    inverse_pivots: Vec<f64>,
    upper: Vec<f64>,
}

impl NodeSolve {
    fn new(layout: HistoryLayout) -> Self {
        let (block, nodes) = (layout.block, layout.nodes);
        let hat: Vec<f64> = (0..block).map(|u| 1.0 - u as f64 / block as f64).collect();
        // The Gram matrix: node 0's hat one-sided, the others whole.
        let side: f64 = hat[1..].iter().map(|h| h * h).sum();
        let off: f64 = (1..block).map(|u| hat[u] * hat[block - u]).sum();
        let (mut inverse_pivots, mut upper) = (Vec::new(), Vec::new());
        if block > 1 {
            let mut pivot = side;
            for b in 0..=nodes {
                if b > 0 {
                    pivot = 1.0 + 2.0 * side - off * upper[b - 1];
                }
                inverse_pivots.push(1.0 / pivot);
                upper.push(off / pivot);
            }
        }
        Self {
            layout,
            hat,
            off,
            inverse_pivots,
            upper,
        }
    }

    /// The weights `c_0 ..= c_nodes` of the nodes of each kernel row (`rows`: one after the
    /// other, `stride` taps each, by lag, zero beyond the memory, at least
    /// `near + (nodes + 1) block` of them), those that make the nodes' part of the
    /// response exact for every force linear between the nodes: `c = M^-1 w`, M the Gram
    /// matrix of the nodes' hats over the lags beyond `near` (tridiagonal; node 0's hat
    /// one-sided) and `w` the kernel's sums under each hat. (A node's tap itself instead,
    /// interpolating the kernel, moved the paper's case by 0.2 % and 20 m/s by 1.7 %: the
    /// tail's taps are not smooth at the node spacing, while the force is.) Without hats to
    /// overlap (`block` 1) the weights are the taps. The rows' eliminations advance together,
    /// node by node (one row's alone is a chain of dependent operations), each with the
    /// operations it would have alone.
    fn weights(&self, rows: &[f64], stride: usize) -> Vec<Vec<f64>> {
        let (near, block, nodes) = (self.layout.near, self.layout.block, self.layout.nodes);
        assert!(
            stride >= near + (nodes + 1) * block,
            "rows reach past the last hat"
        );
        let phases = rows.len() / stride;
        let hat = &self.hat;
        // By node, then row: under node b's hat the taps at lags near + b block + u,
        // |u| < block (u > 0 for b = 0).
        let mut c = vec![0.0; (nodes + 1) * phases];
        for (p, taps) in rows.chunks_exact(stride).enumerate() {
            for b in 0..=nodes {
                let at = near + b * block;
                let ahead: f64 = (1..block).map(|u| hat[u] * taps[at + u]).sum();
                c[b * phases + p] = if b == 0 {
                    ahead
                } else {
                    let behind: f64 = (1..block).map(|u| hat[u] * taps[at - u]).sum();
                    taps[at] + ahead + behind
                };
            }
        }
        if block > 1 && phases > 0 {
            // Forward elimination, then back substitution.
            for x in &mut c[..phases] {
                *x *= self.inverse_pivots[0];
            }
            for b in 1..=nodes {
                let (done, rest) = c.split_at_mut(b * phases);
                let last = &done[(b - 1) * phases..];
                for (x, &y) in rest[..phases].iter_mut().zip(last) {
                    *x = (*x - self.off * y) * self.inverse_pivots[b];
                }
            }
            for b in (0..nodes).rev() {
                let (this, next) = c.split_at_mut((b + 1) * phases);
                for (x, &y) in this[b * phases..].iter_mut().zip(&next[..phases]) {
                    *x -= self.upper[b] * y;
                }
            }
        }
        (0..phases)
            .map(|p| c.iter().skip(p).step_by(phases).copied().collect())
            .collect()
    }
}

/// The node rows of a multi-rate matrix on the 2 P half phases (phase k/2; the odd ones
/// midway between two phases, the bay's last and first for k = 2 P - 1) from each phase's
/// node weights ([`NodeSolve::weights`]; none: not multi-rate): per half phase, the weights of
/// nodes `nodes` .. 1 over `block`, as they multiply the history's node sums
/// ([`ForceHistory::node_sums`]). A half phase's are the mean of its two phases' (what the
/// mean of the two kernel rows gives, the weights being linear in the taps).
fn node_rows(layout: HistoryLayout, nodes: &[Vec<f64>]) -> Vec<f32> {
    let scale = 1.0 / layout.block as f64;
    let mut far = Vec::with_capacity(2 * nodes.len() * layout.nodes);
    for (p, node) in nodes.iter().enumerate() {
        let next = &nodes[(p + 1) % nodes.len()];
        far.extend(node[1..].iter().rev().map(|&c| (c * scale) as f32));
        far.extend(
            node[1..]
                .iter()
                .zip(&next[1..])
                .rev()
                .map(|(a, b)| (0.5 * (a + b) * scale) as f32),
        );
    }
    far
}

/// Sum with eight independent accumulators (a single running sum is a serial chain).
fn sum(values: &[f64]) -> f64 {
    const LANES: usize = 8;
    let mut acc = [0.0; LANES];
    let chunks = values.chunks_exact(LANES);
    let tail: f64 = chunks.remainder().iter().sum();
    for chunk in chunks {
        for k in 0..LANES {
            acc[k] += chunk[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::engine::Model;

    impl RailGreenGrid {
        /// W_j for a receiver on grid point `a` of cell 0 and a source at `xi` [m] (any cell),
        /// interpolated linearly in the source position within its bay. A source ahead of the
        /// receiver is served by reciprocity, g(x, xi) = g(xi, x): the grid's receiver slot takes
        /// the source, interpolated within its bay just the same. Zero beyond the grid's reach.
        /// The build of the kernels before [`PairTable`] and the prefetch, tap by tap.
        fn weight_at(&self, a: usize, xi: f64, j: usize) -> f64 {
            let p = self.points;
            let d = self.track.spacing;
            let h = d / p as f64;
            let get = |m: usize, r: usize, s: usize| {
                if m < self.bays {
                    self.weight(m, r, s, j)
                } else {
                    0.0
                }
            };
            // Cell and phase of xi, rounding noise snapped onto the grid (j = 0 is exactly on it).
            // (`wrap::floor`: no library call; phase >= 0, so round = floor(phase + 0.5) but for
            // the ulps below one half, which the snap tolerance leaves alone either way.)
            let cell = crate::wrap::floor(xi / d);
            let phase = (xi - cell * d) / h;
            let nearest = crate::wrap::floor(phase + 0.5);
            let phase = if (phase - nearest).abs() < 1e-9 {
                nearest
            } else {
                phase
            };
            let (cell, b, f) = if phase >= p as f64 {
                (cell + 1.0, 0, 0.0)
            } else {
                let whole = crate::wrap::floor(phase);
                (cell, whole as usize, phase - whole)
            };
            if cell < 0.0 || (cell == 0.0 && b <= a && (b < a || f == 0.0)) {
                // Source behind (or at) the receiver: m bays back.
                let m = (-cell) as usize;
                let mut w = (1.0 - f) * get(m, a, b);
                if f > 0.0 {
                    w += if b + 1 < p {
                        f * get(m, a, b + 1)
                    } else {
                        f * m.checked_sub(1).map_or(0.0, |m1| get(m1, a, 0))
                    };
                }
                w
            } else {
                // Source ahead: the receiver slot takes it (m bays ahead of the real receiver).
                let m = cell as usize;
                let mut w = (1.0 - f) * get(m, b, a);
                if f > 0.0 {
                    w += if b + 1 < p {
                        f * get(m, b + 1, a)
                    } else {
                        f * get(m + 1, 0, a)
                    };
                }
                w
            }
        }
    }

    /// The weights stored in lanes are those of a plain loop, and their largest magnitude
    /// that of a plain fold, for lengths around the lane width (values of both signs).
    #[test]
    fn weights_stored_in_lanes_equal_a_plain_loop() {
        for len in [0, 1, 3, 4, 5, 8, 999, 1000] {
            let output: Vec<f64> = (0..len).map(|j| ((j * 7919) % 113) as f64 - 56.3).collect();
            let correction: Vec<f64> = (0..len).map(|j| 1e-3 * (j as f64).sin()).collect();
            let df = 5.0;
            let plain: Vec<f64> = (0..len).map(|j| output[j] * df + correction[j]).collect();
            let largest = plain.iter().map(|v| v.abs()).fold(0.0, f64::max);
            let mut weights = vec![f32::NAN; len];
            let peak = store_weights(&output, &correction, df, &mut weights);
            assert_eq!(peak, largest, "length {len}");
            assert_eq!(
                largest_weight(&output, &correction, df),
                largest,
                "length {len}"
            );
            for (w, v) in weights.iter().zip(&plain) {
                assert_eq!(*w, *v as f32, "length {len}");
            }
        }
    }

    /// The asymptote's weights advanced tap by tap are its direct evaluation: fronts at
    /// and between taps, near the start and across the grid's reach, over a whole FFT period.
    #[test]
    fn asymptote_weights_equal_their_direct_evaluation() {
        let (dt, period) = (5e-5, 0.2);
        let asymptote = Asymptote::new(dt, 2.3e6, period);
        let mut filled = vec![0.0; 4000];
        for t0 in [0.0, 0.3 * dt, dt, 7.5 * dt, 2e-3] {
            asymptote.fill_weights(t0, &mut filled);
            let largest = asymptote.plateau;
            for (j, &w) in filled.iter().enumerate() {
                let direct = asymptote.weight(j as f64 * dt, t0);
                assert!(
                    (w - direct).abs() <= 1e-13 * largest,
                    "t0 {t0}, tap {j}: {w} vs {direct}"
                );
            }
        }
    }

    /// Folding is what sampling does to frequencies beyond the Nyquist frequency: a real
    /// signal made of lines at k df for k up to twice the sample rate (the Nyquist frequency,
    /// the sample rate and its multiples among them), sampled directly, equals the inverse FFT
    /// of its folded one-sided spectrum.
    #[test]
    fn folded_spectrum_is_the_sampled_signal() {
        let n = 40;
        let lines: Vec<(usize, Complex64)> = [0, 3, 19, 20, 21, 37, 40, 43, 60, 79, 80]
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                let value = Complex64::new(1.0 + i as f64, 0.5 - 0.3 * i as f64);
                // Zero frequency: a real value.
                (
                    k,
                    if k == 0 {
                        Complex64::new(value.re, 0.0)
                    } else {
                        value
                    },
                )
            })
            .collect();
        let mut buffer = vec![Complex64::new(0.0, 0.0); n / 2 + 1];
        for &(k, value) in &lines {
            fold_into(&mut buffer, n, k, value);
        }
        buffer[0].im = 0.0;
        buffer[n / 2].im = 0.0;
        let fft = realfft::RealFftPlanner::<f64>::new().plan_fft_inverse(n);
        let mut output = fft.make_output_vec();
        fft.process(&mut buffer, &mut output).unwrap();
        for (j, &x) in output.iter().enumerate() {
            // sum over k of S(k) e^(i 2 pi k j / n) + its mirror conj(S(k)) e^(-i ...).
            let direct: f64 = lines
                .iter()
                .map(|&(k, value)| {
                    let turn = Complex64::from_polar(1.0, 2.0 * PI * (k * j) as f64 / n as f64);
                    let once = (value * turn).re;
                    if k == 0 {
                        once
                    } else {
                        2.0 * once
                    }
                })
                .sum();
            assert!((x - direct).abs() < 1e-11, "sample {j}: {x} vs {direct}");
        }
        // The band folded in loops is the band folded bin by bin, bit for bit: spectra ending
        // below, at and beyond the Nyquist bin, the sample rate and twice it.
        for len in [
            0,
            1,
            7,
            n / 2,
            n / 2 + 1,
            n / 2 + 2,
            n - 1,
            n,
            n + 1,
            2 * n + 1,
        ] {
            let spectrum: Vec<Complex64> = (0..len)
                .map(|k| Complex64::new((0.37 * k as f64).sin(), (1.3 * k as f64).cos()))
                .collect();
            let weights: Vec<f64> = (0..len).map(|k| 1.0 / (1.0 + k as f64)).collect();
            let mut by_bin = vec![Complex64::new(0.0, 0.0); n / 2 + 1];
            for (k, (x, w)) in spectrum.iter().zip(&weights).enumerate() {
                fold_into(&mut by_bin, n, k, x * w);
            }
            // Over a buffer that held something else.
            let mut in_loops = vec![Complex64::new(9.0, -9.0); n / 2 + 1];
            fold_weighted_with(&mut in_loops, n, spectrum.len(), &weights, |k| spectrum[k]);
            assert_eq!(in_loops, by_bin, "{len} bins");
        }
    }

    /// The node weights with the history's node sums give the kernel's response exactly for
    /// a force that is linear between the nodes (any force within the full-rate lags), to
    /// the f32 rounding of the forces and sums kept: on a random kernel row, for several
    /// layouts. (With the nodes' own taps as their weights the first case is off by 0.35 %
    /// of the sum of |products|, measured: a random row is nowhere smooth.)
    #[test]
    fn node_weights_are_exact_for_forces_linear_between_the_nodes() {
        use rand::{rngs::StdRng, RngExt, SeedableRng};
        let mut rng = StdRng::seed_from_u64(5);
        for (lags, near, block) in [(999, 200, 4), (400, 100, 8), (300, 60, 3), (50, 8, 1)] {
            let layout = HistoryLayout::new(lags, near, block);
            let (near, block, nodes) = (layout.near, layout.block, layout.nodes);
            let reach = near + (nodes + 1) * block;
            let mut taps = vec![0.0; reach + block + 1];
            for w in &mut taps[..=lags] {
                *w = rng.random::<f64>() - 0.4;
            }
            let c = &NodeSolve::new(layout).weights(&taps, taps.len())[0];
            // The force at each lag (lag 0 unused): random at full rate, beyond it linear
            // between the nodes' random values (the hats' sum), zero past the last hat.
            let values: Vec<f64> = (0..=nodes).map(|_| rng.random::<f64>() - 0.5).collect();
            let force = |lag: usize| -> f64 {
                if lag <= near {
                    return (lag as f64 * 0.37).sin();
                }
                let u = (lag - near) as f64 / block as f64;
                let b = u.floor() as usize;
                let f = u - b as f64;
                let at = |b: usize| values.get(b).copied().unwrap_or(0.0);
                (1.0 - f) * at(b) + f * at(b + 1)
            };
            let mut history = ForceHistory::new(layout);
            for lag in (1..reach + 2 * block).rev() {
                history.push(force(lag));
            }
            // Lag 1 in f64, the older in the f32 window.
            let kept = |lag: usize| match lag {
                1 => history.newest(),
                _ => history.all()[lags - lag] as f64,
            };
            let exact: f64 = (1..=lags).map(|j| taps[j] * kept(j)).sum();
            let scale: f64 = (1..=lags).map(|j| (taps[j] * kept(j)).abs()).sum();
            let hat = |k: usize| 1.0 - k as f64 / block as f64;
            let full_rate: f64 = (1..=layout.near_window())
                .map(|lag| {
                    let w = if lag > near {
                        c[0] * hat(lag - near)
                    } else {
                        taps[lag]
                    };
                    w * kept(lag)
                })
                .sum();
            let nodes: f64 = history
                .node_sums()
                .iter()
                .rev()
                .zip(&c[1..])
                .map(|(&s, &w)| w / block as f64 * s as f64)
                .sum();
            let error = (full_rate + nodes - exact).abs();
            assert!(
                error <= 1e-6 * scale,
                "{layout:?}: {} vs {exact} ({error:e} of {scale:e})",
                full_rate + nodes
            );
        }
    }

    /// The rows read at the nearest half phase give, midway between two receiver phases, what
    /// the interpolation of those phases' rows gives (the odd half phases are the mean of
    /// their neighbours' rows; the bay's last phase and the next bay's first included): the
    /// response midway equals the mean of the responses at the two phases, to the f32
    /// rounding of the rows, for a wheel's own matrix (its node rows) and a neighbour's
    /// 2.5 m ahead and behind (every row), and the phase just past a quarter reads the odd row.
    #[test]
    fn half_phase_rows_give_the_interpolation_midway() {
        let mut model = Model::from_config(&Config::paper_default()).with_wheelsets(2, 2.5);
        model.numerics.memory = 0.02;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let h = grid.track.spacing / grid.points as f64;
        for offset in [0.0, 2.5, -2.5] {
            let matrix = grid.greens_matrix(62.0, offset).unwrap();
            assert!(matrix.multi_rate && matrix.layout.nodes > 0);
            assert_eq!(matrix.interpolated, offset == 0.0, "{offset} m");
            let mut history = ForceHistory::new(matrix.layout());
            for k in 0..1000 {
                history.push(5e3 * (0.013 * k as f64).sin() + 2e3 * (0.41 * k as f64).cos());
            }
            let response = |x: f64| matrix.response(x, &history, 7e4);
            for a in 0..grid.points {
                let at = |w: f64| (a as f64 + w) * h;
                let (lower, upper) = (response(at(0.0)), response(at(1.0)));
                let mid = response(at(0.5));
                let scale = lower.0.abs().max(upper.0.abs());
                let mean = 0.5 * (lower.0 + upper.0);
                assert!(
                    (mid.0 - mean).abs() <= 1e-6 * scale,
                    "{offset} m, phase {a}: {} vs {mean}",
                    mid.0
                );
                assert_eq!(matrix.bay_phase(at(0.26)).half, 2 * a + 1);
                assert_eq!(matrix.bay_phase(at(0.24)).half, 2 * a);
            }
        }
    }

    /// The newest force acts through its tap of lag 1 in f64, kept out of the f32 rows: an
    /// impulse one step back moves the response by the kernels' W_1 interpolated between
    /// the phases, to rounding (the tap in an f32 row would be off by up to 6e-8 of itself).
    #[test]
    fn the_newest_force_acts_through_its_f64_tap() {
        let mut model = Model::from_config(&Config::paper_default());
        model.numerics.memory = 0.02;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let h = grid.track.spacing / grid.points as f64;
        let matrix = grid.greens_matrix(62.0, 0.0).unwrap();
        let kernels = grid.kernels(62.0, 0.0, grid.taps);
        let (q0, impulse) = (7e4, 3e3);
        let mut history = ForceHistory::new(matrix.layout());
        let at_rest = history.clone();
        history.push(impulse);
        for a in 0..grid.points {
            for w in [0.0, 0.3] {
                let x = (a as f64 + w) * h;
                let next = (a + 1) % grid.points;
                let w_1 = (1.0 - w) * kernels.row(a)[1] + w * kernels.row(next)[1];
                let moved = matrix.response(x, &history, q0).0 - matrix.response(x, &at_rest, q0).0;
                let expected = w_1 * impulse;
                assert!(
                    (moved - expected).abs() <= 1e-10 * expected.abs(),
                    "phase {a} + {w}: {moved} vs {expected}"
                );
            }
        }
    }

    /// A block of bay phases gives each position's [`GreensMatrix::bay_phase`], on every
    /// dispatch (AVX2: four lanes, then the last < 4 one by one), at positions near the bays'
    /// ends, far along the track and behind its start.
    #[test]
    fn bay_phases_of_a_block_are_each_positions() {
        let mut model = Model::from_config(&Config::paper_default());
        model.numerics.memory = 0.02;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let matrix = grid.greens_matrix(62.0, 0.0).unwrap();
        let bay = model.track.spacing;
        let mut positions: Vec<f64> = (-3000i64..3000)
            .map(|k| k as f64 * 0.0031 + 1e-3 * (k as f64).sin())
            .collect();
        positions.extend((0..400).map(|k| k as f64 * bay));
        positions.extend((0..400).map(|k| 1e4 + k as f64 * bay - 1e-13));
        positions.extend([f64::NAN, 1e300, -0.0]);
        /// Blocks of `block` positions against each one's phase, on dispatch `d` (whose
        /// floor gives -0.0 its sign or not: the same values, not always the same bits).
        fn check<D: crate::kernel::Dispatch>(matrix: &GreensMatrix, xs: &[f64], d: D) {
            for lag in [0.0, 2.5] {
                for block in [64, 63, 3] {
                    let mut got = vec![BayPhase::default(); xs.len()];
                    for (x, out) in xs.chunks(block).zip(got.chunks_mut(block)) {
                        matrix.bay_phases_on(x, lag, out, d);
                    }
                    for (g, &x) in got.iter().zip(xs) {
                        let w = matrix.bay_phase_on(x - lag, d);
                        let bits = |p: &BayPhase| (p.lower, p.upper, p.weight.to_bits(), p.half);
                        assert_eq!(bits(g), bits(&w), "x {x}, lag {lag}, block {block}");
                    }
                }
            }
        }
        check(&matrix, &positions, crate::kernel::RunTime);
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(avx2) = crate::kernel::Avx2::available() {
                check(&matrix, &positions, avx2);
            }
            if let Some(avx512) = crate::kernel::Avx512::available() {
                check(&matrix, &positions, avx512);
            }
        }
    }

    /// is refused (the rows are read unchecked after this test).
    #[test]
    fn phases_beyond_the_grid_are_refused() {
        let mut model = Model::from_config(&Config::paper_default());
        model.numerics.memory = 0.02;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let matrix = grid.greens_matrix(62.0, 0.0).unwrap();
        let history = ForceHistory::new(matrix.layout());
        let p = grid.points;
        let last = BayPhase {
            lower: p - 1,
            upper: 0,
            weight: 0.5,
            half: 2 * p - 1,
        };
        for lower in 0..p {
            for half in [2 * lower, 2 * lower + 1, (2 * lower + 2) % (2 * p)] {
                let phase = BayPhase {
                    lower,
                    upper: (lower + 1) % p,
                    weight: 0.5,
                    half,
                };
                assert!(matrix.response_at(phase, &history, 7e4).0.is_finite());
            }
        }
        for beyond in [
            BayPhase { lower: p, ..last },
            BayPhase { upper: p, ..last },
            BayPhase {
                half: 2 * p,
                ..last
            },
        ] {
            let read = std::panic::catch_unwind(|| matrix.response_at(beyond, &history, 7e4));
            assert!(read.is_err(), "{beyond:?} read");
        }
    }

    /// Causality: nothing reaches a point 2.45 m or more along the rail before the fastest
    /// front (the rotation wave, sqrt(E I / rho I) = 5.2 km/s: 0.47 ms, 9.5 steps), so a
    /// neighbour's first taps, W_0 .. W_8, hold only the band limit's ringing (below 1e-3 of
    /// the kernel's peak, at every phase and speed), and its current weight is zero; the
    /// wheel's own and a neighbour within two steps' reach of that wave (0.52 m) keep theirs.
    #[test]
    fn a_neighbour_beyond_a_steps_reach_has_no_current_weight() {
        let mut model = Model::from_config(&Config::paper_default()).with_wheelsets(2, 2.5);
        model.numerics.memory = 0.02;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let dt = grid.settings.time_step();
        let front = grid.track.rail.fastest_front();
        assert_eq!(front, grid.track.rail.rotation_wave_speed());
        for speed in [20.0, 62.0, 100.0] {
            for offset in [2.5_f64, -2.5] {
                // The nearest source of taps 0 ..= 8 (the wheel ahead comes nearer).
                let nearest = offset.abs() - speed * 8.0 * dt;
                assert!(8.0 * dt * front < nearest, "tap 8 is before the front");
                let kernels = grid.kernels(speed, offset, grid.taps);
                for phase in 0..grid.points {
                    let row = kernels.row(phase);
                    let peak = row.iter().fold(0.0_f64, |m, w| m.max(w.abs()));
                    for (j, w) in row[..=8].iter().enumerate() {
                        assert!(
                            w.abs() <= 1e-3 * peak,
                            "{speed} m/s, {offset} m, phase {phase}: W_{j} = {w:e} (peak {peak:e})"
                        );
                    }
                }
                assert!(!grid
                    .greens_matrix(speed, offset)
                    .unwrap()
                    .acts_within_step());
            }
            for offset in [0.0, 0.3, -0.3] {
                assert!(0.3 < 2.0 * dt * front);
                let matrix = grid.greens_matrix(speed, offset).unwrap();
                assert!(matrix.acts_within_step(), "{speed} m/s, {offset} m");
            }
        }
    }

    /// A grid keeps the last [`RECENT_SETS`] sets of matrices by their speed and offsets: the
    /// same set again is the same one; a set forgotten, or asked of a clone of the grid, is
    /// built again with the same values as a single build gives.
    #[test]
    fn matrix_sets_are_kept_by_their_speed_and_offsets() {
        let mut model = Model::from_config(&Config::paper_default()).with_wheelsets(2, 2.5);
        model.numerics.memory = 0.01;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let offsets = [-2.5, 0.0, 2.5];
        let set = grid.matrix_set(62.0, &offsets).unwrap();
        assert!(Arc::ptr_eq(&set, &grid.matrix_set(62.0, &offsets).unwrap()));
        let text = |m: &GreensMatrix| format!("{m:?}");
        for (m, &offset) in set.iter().zip(&offsets) {
            assert_eq!(text(m), text(&grid.greens_matrix(62.0, offset).unwrap()));
        }
        assert!(!Arc::ptr_eq(
            &set,
            &grid.matrix_set(62.0, &offsets[1..]).unwrap()
        ));
        assert!(!Arc::ptr_eq(
            &set,
            &grid.matrix_set(62.01, &offsets).unwrap()
        ));
        let copy = grid.clone().matrix_set(62.0, &offsets).unwrap();
        assert!(!Arc::ptr_eq(&set, &copy));
        // The set asked for again stays; the others go, oldest first.
        for k in 0..RECENT_SETS {
            grid.matrix_set(30.0 + k as f64, &offsets).unwrap();
            assert!(Arc::ptr_eq(&set, &grid.matrix_set(62.0, &offsets).unwrap()));
        }
        for k in 0..RECENT_SETS {
            grid.matrix_set(40.0 + k as f64, &offsets).unwrap();
        }
        let again = grid.matrix_set(62.0, &offsets).unwrap();
        assert!(!Arc::ptr_eq(&set, &again));
        assert_eq!(format!("{:?}", *set), format!("{:?}", *again));
    }

    /// The kernels from the source walked in grid steps, the pair table and prefetched reads
    /// are those of the plain tap-by-tap interpolation (source position, its bay and phase,
    /// the stored pair) to 1e-12 of the grid's largest weight (the walk rounds the source
    /// position differently, ~1e-13 of a grid step): the wheel's own matrix and the cross
    /// matrices of wheels 2.5 m behind and ahead, up to the grid's highest speed, and a wheel
    /// beyond the grid's reach (zero).
    #[test]
    fn kernels_equal_the_tap_by_tap_interpolation() {
        let mut model = Model::from_config(&Config::paper_default()).with_wheelsets(2, 2.5);
        model.numerics.memory = 0.01;
        let grid = RailGreenGrid::build(&model.track, model.numerics).unwrap();
        let (p, taps) = (grid.points, grid.taps);
        let h = grid.track.spacing / p as f64;
        let dt = grid.settings.time_step();
        let max = grid.settings.max_speed;
        let peak = grid.data.iter().fold(0.0f64, |m, &w| m.max(w.abs() as f64));
        for speed in [0.0, 17.3, 62.0, 80.01, max] {
            for offset in [0.0, 2.5, -2.5, 1.0e3] {
                let kernels = grid.kernels(speed, offset, taps + 3);
                let mut worst = 0.0f64;
                for a in 0..p {
                    for j in 0..taps {
                        let xi = a as f64 * h - offset - speed * j as f64 * dt;
                        let reference = grid.weight_at(a, xi, j);
                        let got = kernels.row(a)[j];
                        worst = worst.max((got - reference).abs() / peak);
                        assert!(
                            (got - reference).abs() <= 1e-12 * peak,
                            "{speed} m/s, {offset} m, a {a}, j {j}: {got} vs {reference}"
                        );
                    }
                }
                eprintln!("{speed} m/s, {offset} m: largest difference {worst:.1e} of the peak");
                let beyond = kernels.values.iter().all(|&w| w == 0.0);
                assert_eq!(beyond, offset > 100.0, "{speed} m/s, {offset} m");
            }
        }
    }
}
