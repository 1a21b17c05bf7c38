//! Figures of a simulated signal: extremes, mean, effective force, contact loss, and the
//! amplitude spectrum, computed over a window that holds a whole number of periods of the
//! common wavelength of the sleeper bay and the wheel defect, so that the spectral lines at
//! the multiples of V / L_common do not leak. The figures of a run's window come from its
//! kept channels after the solve ([`summarize`], one FFT per signal) or block by block while
//! it is solved ([`WindowAnalysis`], the lines' DFT bins by recurrence); the two agree to
//! rounding.

use crate::engine::Chunk;
use crate::excitation::WheelDefects;
use realfft::RealToComplex;
use rustfft::num_complex::Complex64;
use serde::Serialize;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};

mod bins;
mod stats;
mod streamed;

pub use bins::BinDft;
use stats::Moments;
pub use stats::{RollingStats, WindowStats};
pub use streamed::WindowAnalysis;

/// One spectral line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Line {
    pub frequency_hz: f64,
    pub amplitude_n: f64,
}

/// Statistics of the virtual axle-box accelerometer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxleBoxSummary {
    pub rms_m_per_s2: f64,
    pub max_m_per_s2: f64,
    pub min_m_per_s2: f64,
    /// Amplitudes of the acceleration at the same line frequencies as the force.
    pub lines: Vec<AxleBoxLine>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxleBoxLine {
    pub frequency_hz: f64,
    pub amplitude_m_per_s2: f64,
}

/// The figures of one run (the fields of `simulate --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub speed_m_per_s: f64,
    pub max_force_n: f64,
    pub min_force_n: f64,
    pub mean_force_n: f64,
    /// RMS of Q - mean over the window (the paper's "effective contact force").
    pub effective_force_n: f64,
    /// Fraction of the window's samples without contact.
    pub contact_loss_fraction: f64,
    /// Amplitude at every multiple of the modulation frequency up to the line limit.
    pub lines: Vec<Line>,
    pub axle_box: AxleBoxSummary,
    pub sample_rate_hz: f64,
    pub window_s: f64,
    /// V / L_common [Hz]; the lines sit at its multiples.
    pub modulation_frequency_hz: f64,
    /// Common wavelength of bay and defect [m].
    pub common_wavelength_m: f64,
    /// Whole periods of the common wavelength in the window.
    pub periods: usize,
}

/// Errors of the analysis.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    #[error(
        "analysis window: {available_s:.3} s after the settle time holds no whole period of the \
         common wavelength ({period_s:.3} s at {speed} m/s); run longer (duration > settle_time + {period_s:.3} s)"
    )]
    TooShort {
        available_s: f64,
        period_s: f64,
        speed: f64,
    },
    #[error("analysis needs a moving wheel (speed {0} m/s)")]
    Standstill(f64),
    #[error("analysis window: {seen} of its {samples} samples have arrived")]
    Incomplete { seen: usize, samples: usize },
}

/// Smallest length that is a whole number of sleeper bays and of defect wavelengths (the
/// wheel repeats every 2 pi R0 / gcd(orders), every revolution with a flat or a measured
/// profile); for a round wheel the bay. Ratios are
/// matched as fractions with denominators up to 1000 (relative tolerance 1e-6); failing that,
/// the wheel circumference times the bay (an approximate common period).
pub fn common_wavelength(spacing: f64, wheel_radius: f64, wheel: &WheelDefects) -> f64 {
    let Some(order) = wheel.fundamental_order() else {
        return spacing;
    };
    let lambda = 2.0 * PI * wheel_radius / order as f64;
    for q in 1..=1000u32 {
        let p = q as f64 * lambda / spacing;
        if (p - p.round()).abs() < 1e-6 * p.max(1.0) && p.round() >= 1.0 {
            return q as f64 * lambda;
        }
    }
    lambda * spacing.max(1.0)
}

/// Single-sided amplitudes of `signal` (mean removed) at the DFT bins `bins`, read off one
/// real FFT of the whole signal (a line's nearest bin is the frequency itself when the window
/// holds whole periods of it, the lines of a periodic run, and a leaky one otherwise).
fn line_amplitudes(
    fft: &dyn realfft::RealToComplex<f64>,
    signal: &[f64],
    mean: f64,
    bins: &[usize],
) -> Vec<f64> {
    let n = signal.len();
    let mut input: Vec<f64> = signal.iter().map(|x| x - mean).collect();
    let mut spectrum = fft.make_output_vec();
    fft.process(&mut input, &mut spectrum)
        .expect("buffers sized by the plan");
    bins.iter()
        .map(|&bin| 2.0 * spectrum[bin].norm() / n as f64)
        .collect()
}

/// Windows this long or longer avoid FFT lengths with a large prime factor.
const FFT_FRIENDLY_FROM: usize = 1 << 16;

/// Largest prime factor the FFT length may have in a long window.
const FFT_LARGEST_PRIME: usize = 1000;

/// Largest prime factor of the lengths that rustfft transforms with its butterflies alone
/// (no Rader or Bluestein stage for a factor like 439): preferred when one is in reach.
const FFT_SMOOTH_PRIME: usize = 13;

fn largest_prime_factor(mut n: usize) -> usize {
    let mut largest = 1;
    let mut p = 2;
    while p * p <= n {
        while n.is_multiple_of(p) {
            largest = p;
            n /= p;
        }
        p += 1;
    }
    largest.max(n)
}

/// How many periods (or samples) the analysis window drops: the first k = 0, 1, .. `max_drop`
/// for which `length(k)` has no prime factor above [`FFT_SMOOTH_PRIME`], else the first with
/// none above [`FFT_LARGEST_PRIME`], else 0. A prime length sends rustfft to Bluestein's
/// algorithm with FFTs of twice the length and their twiddles (measured: 0.5 s of the 0.85 s
/// of analysis of a 100 s run, whose 2 034 581-sample window is prime; three periods fewer,
/// 2 029 936 = 2^4 ... 439, 0.05 s); a large prime factor sends its pieces there (that length
/// still spent half the analysis's instructions in Bluestein stages and a third in planning,
/// against twelve periods fewer, 2 016 000 = 2^8 3^2 5^3 7). Short windows are left alone:
/// their FFT is fast whatever the length.
fn fft_friendly_drop(length: impl Fn(usize) -> usize, max_drop: usize) -> usize {
    if length(0) < FFT_FRIENDLY_FROM {
        return 0;
    }
    let first_within =
        |largest: usize| (0..=max_drop).find(|&k| largest_prime_factor(length(k)) <= largest);
    first_within(FFT_SMOOTH_PRIME)
        .or_else(|| first_within(FFT_LARGEST_PRIME))
        .unwrap_or(0)
}

/// Where a chunk's analysis window lies, from what the chunk is before it is solved.
#[derive(Debug, Clone, Copy)]
pub struct WindowSpec {
    /// Samples in the chunk and the index of its first since the start.
    pub len: usize,
    pub first_index: u64,
    pub sample_rate: f64,
    /// The (last) speed of the run [m/s].
    pub speed: f64,
    pub settle_s: f64,
    pub common_wavelength_m: f64,
    pub periodic: bool,
}

impl WindowSpec {
    /// The window's length in samples and the whole periods it holds: the last whole periods
    /// of the common wavelength after `settle_s` when the excitation is `periodic`,
    /// otherwise everything after `settle_s`, less what [`fft_friendly_drop`] drops.
    fn window(&self) -> Result<(usize, usize), AnalysisError> {
        let (fs, speed) = (self.sample_rate, self.speed);
        if speed <= 0.0 {
            return Err(AnalysisError::Standstill(speed));
        }
        let period_s = self.common_wavelength_m / speed;
        let first =
            ((self.settle_s * fs).ceil() as usize).saturating_sub(self.first_index as usize);
        let available = self.len.saturating_sub(first);
        let available_s = available as f64 / fs;
        let periods = (available_s / period_s + 1e-9).floor() as usize;
        if periods == 0 && (self.periodic || available == 0) {
            return Err(AnalysisError::TooShort {
                available_s,
                period_s,
                speed,
            });
        }
        // Long windows drop up to 1 % of their periods (or samples) at their start for a fast FFT.
        Ok(if self.periodic {
            let samples =
                |k: usize| (((periods - k) as f64 * period_s * fs).round() as usize).min(available);
            let drop = fft_friendly_drop(samples, periods / 100);
            (samples(drop), periods - drop)
        } else {
            let drop = fft_friendly_drop(|k| available - k, available / 100);
            (available - drop, periods)
        })
    }

    /// Plans the window's FFT ahead (see [`forward_plan`]), e.g. on another core while the
    /// run is solved; nothing for a window [`summarize`] would refuse.
    pub fn plan_ahead(&self) {
        if let Ok((n, _)) = self.window() {
            forward_plan(n);
        }
    }
}

/// Plans kept by [`forward_plan`].
const PLANS_KEPT: usize = 8;

/// The forward real FFT of length `n`, planned once per length in this process (planning a
/// 2-million-point transform costs more instructions than transforming a signal with it); the
/// last [`PLANS_KEPT`] lengths are kept.
fn forward_plan(n: usize) -> Arc<dyn RealToComplex<f64>> {
    type Plan = (usize, Arc<dyn RealToComplex<f64>>);
    static PLANS: Mutex<Vec<Plan>> = Mutex::new(Vec::new());
    let kept = |plans: &[Plan]| plans.iter().find(|(m, _)| *m == n).map(|(_, p)| p.clone());
    if let Some(plan) = kept(&PLANS.lock().unwrap_or_else(|e| e.into_inner())) {
        return plan;
    }
    let plan = realfft::RealFftPlanner::<f64>::new().plan_fft_forward(n);
    let mut plans = PLANS.lock().unwrap_or_else(|e| e.into_inner());
    if kept(&plans).is_none() {
        if plans.len() >= PLANS_KEPT {
            plans.remove(0);
        }
        plans.push((n, plan.clone()));
    }
    plan
}

/// The figures of a constant-speed run over its analysis window (see [`WindowSpec`]; the
/// lines then sit at the same frequencies, with some leakage when not `periodic`).
pub fn summarize(
    chunk: &Chunk,
    settle_s: f64,
    common_wavelength_m: f64,
    periodic: bool,
    line_max_hz: f64,
) -> Result<Summary, AnalysisError> {
    summarize_signals(
        AnalysedSignals {
            first_index: chunk.first_index,
            sample_rate: chunk.sample_rate,
            speed: *chunk.speed.last().unwrap_or(&0.0),
            force: &chunk.force,
            axle_box_acceleration: &chunk.axle_box_acceleration,
            in_contact: &chunk.in_contact,
        },
        settle_s,
        common_wavelength_m,
        periodic,
        line_max_hz,
    )
}

/// What [`summarize`] reads of a run: its sample indices, its final speed and three of its
/// channels.
#[derive(Debug, Clone, Copy)]
pub struct AnalysedSignals<'a> {
    pub first_index: u64,
    pub sample_rate: f64,
    /// Speed at the last sample [m/s].
    pub speed: f64,
    pub force: &'a [f64],
    pub axle_box_acceleration: &'a [f64],
    pub in_contact: &'a [bool],
}

/// [`summarize`] of the channels it reads.
pub fn summarize_signals(
    signals: AnalysedSignals,
    settle_s: f64,
    common_wavelength_m: f64,
    periodic: bool,
    line_max_hz: f64,
) -> Result<Summary, AnalysisError> {
    let fs = signals.sample_rate;
    let speed = signals.speed;
    let len = signals.force.len();
    let (n, periods) = WindowSpec {
        len,
        first_index: signals.first_index,
        sample_rate: fs,
        speed,
        settle_s,
        common_wavelength_m,
        periodic,
    }
    .window()?;
    let start = len - n;
    let q = &signals.force[start..];
    let acc = &signals.axle_box_acceleration[start..];
    let force = Moments::of(q);
    let acceleration = Moments::of(acc);
    let lines = LineSet::new(speed, common_wavelength_m, line_max_hz, n, fs);
    let fft = forward_plan(n);
    // The two signals' transforms side by side (a second core takes one when it is free).
    let (force_lines, acc_lines) = rayon::join(
        || line_amplitudes(fft.as_ref(), q, force.mean, &lines.bins),
        || line_amplitudes(fft.as_ref(), acc, acceleration.mean, &lines.bins),
    );
    let lost = signals.in_contact[start..].iter().filter(|c| !**c).count();
    Ok(WindowFigures {
        speed,
        sample_rate: fs,
        samples: n,
        periods,
        common_wavelength_m,
        force,
        acceleration,
        lost,
    }
    .summary(&lines, force_lines, acc_lines))
}

/// The spectral lines of a window: every multiple of the modulation frequency V / L_common up
/// to the line limit, each read at its nearest bin of the window's DFT.
#[derive(Debug, Clone)]
struct LineSet {
    modulation_hz: f64,
    frequencies: Vec<f64>,
    bins: Vec<usize>,
}

impl LineSet {
    fn new(speed: f64, common_wavelength_m: f64, max_hz: f64, n: usize, fs: f64) -> Self {
        let modulation_hz = speed / common_wavelength_m;
        let count = (max_hz / modulation_hz).floor() as usize;
        let frequencies: Vec<f64> = (1..=count).map(|k| k as f64 * modulation_hz).collect();
        let bins = frequencies
            .iter()
            .map(|&f| ((f * n as f64 / fs).round() as usize).min(n / 2))
            .collect();
        Self {
            modulation_hz,
            frequencies,
            bins,
        }
    }
}

/// What a [`Summary`] is made of beside its lines.
#[derive(Debug, Clone)]
struct WindowFigures {
    speed: f64,
    sample_rate: f64,
    samples: usize,
    periods: usize,
    common_wavelength_m: f64,
    force: Moments,
    acceleration: Moments,
    /// Samples out of contact.
    lost: usize,
}

impl WindowFigures {
    /// The summary, with the single-sided line amplitudes of the force and the acceleration.
    fn summary(self, lines: &LineSet, force_lines: Vec<f64>, acc_lines: Vec<f64>) -> Summary {
        let n = self.samples;
        Summary {
            speed_m_per_s: self.speed,
            max_force_n: self.force.max,
            min_force_n: self.force.min,
            mean_force_n: self.force.mean,
            effective_force_n: self.force.rms_about_mean(),
            contact_loss_fraction: self.lost as f64 / n as f64,
            lines: lines
                .frequencies
                .iter()
                .zip(force_lines)
                .map(|(&frequency_hz, amplitude_n)| Line {
                    frequency_hz,
                    amplitude_n,
                })
                .collect(),
            axle_box: AxleBoxSummary {
                rms_m_per_s2: self.acceleration.rms_about_mean(),
                max_m_per_s2: self.acceleration.max,
                min_m_per_s2: self.acceleration.min,
                lines: lines
                    .frequencies
                    .iter()
                    .zip(acc_lines)
                    .map(|(&frequency_hz, amplitude_m_per_s2)| AxleBoxLine {
                        frequency_hz,
                        amplitude_m_per_s2,
                    })
                    .collect(),
            },
            sample_rate_hz: self.sample_rate,
            window_s: n as f64 / self.sample_rate,
            modulation_frequency_hz: lines.modulation_hz,
            common_wavelength_m: self.common_wavelength_m,
            periods: self.periods,
        }
    }
}

/// A discrete defect entering the contact: the ground truth of a monitoring pipeline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DefectEvent {
    pub time_s: f64,
    /// Track position of the contact [m].
    pub position_m: f64,
    /// Rolled angle of the wheel within its revolution [rad].
    pub wheel_angle_rad: f64,
    /// Revolutions completed since t = 0.
    pub revolution: i64,
    /// 1 = the leading wheelset.
    pub wheelset: usize,
    /// rounded_flat, new_flat, joint, weld, squat or bump.
    pub kind: &'static str,
    /// Index of the defect in its list (the wheel's flats or the rail's defects).
    pub id: usize,
}

/// The entries of flats and rail defects into the contact over a chunk. `before` holds the
/// (wheel, rail) defect labels of the sample before the chunk; without it a defect already
/// in contact at the chunk's first sample counts as entering there.
pub fn defect_events(
    chunk: &Chunk,
    excitation: &crate::excitation::Excitation,
    wheelset: usize,
    before: Option<(u16, u16)>,
) -> Vec<DefectEvent> {
    use crate::excitation::DefectKind;
    let mut events = Vec::new();
    let mut push = |i: usize, kind: &'static str, id: usize| {
        events.push(DefectEvent {
            time_s: chunk.time(i),
            position_m: chunk.position[i],
            wheel_angle_rad: chunk.wheel_angle[i],
            revolution: chunk.revolution[i],
            wheelset,
            kind,
            id,
        })
    };
    for i in 0..chunk.len() {
        let entered = |labels: &[u16], previous: Option<u16>| {
            let prior = if i == 0 {
                previous
            } else {
                Some(labels[i - 1])
            };
            labels[i] != 0 && prior != Some(labels[i])
        };
        if entered(&chunk.wheel_defect, before.map(|b| b.0)) {
            let id = chunk.wheel_defect[i] as usize - 1;
            push(
                i,
                DefectKind::of_flat(excitation.wheel.flats[id].shape).name(),
                id,
            );
        }
        if entered(&chunk.rail_defect, before.map(|b| b.1)) {
            let id = chunk.rail_defect[i] as usize - 1;
            push(i, excitation.rail.defects[id].kind.name(), id);
        }
    }
    events
}

/// The entries of one wheelset's defects into its contact, gathered chunk by chunk.
#[derive(Debug, Clone)]
pub struct DefectLog {
    wheelset: usize,
    /// The (wheel, rail) defect labels of the last sample so far.
    labels: Option<(u16, u16)>,
    pub events: Vec<DefectEvent>,
}

impl DefectLog {
    /// For wheelset `wheelset` (1 = the leading one).
    pub fn new(wheelset: usize) -> Self {
        Self {
            wheelset,
            labels: None,
            events: Vec::new(),
        }
    }

    /// The next chunk of the run (each starting where the last one ended).
    pub fn append(&mut self, chunk: &Chunk, excitation: &crate::excitation::Excitation) {
        let Some(last) = chunk.len().checked_sub(1) else {
            return;
        };
        self.events
            .extend(defect_events(chunk, excitation, self.wheelset, self.labels));
        self.labels = Some((chunk.wheel_defect[last], chunk.rail_defect[last]));
    }
}

/// One wheelset's run gathered chunk by chunk for [`summarize`] and [`defect_events`]: the
/// three channels the figures read (17 bytes a sample instead of every channel's ~120) and
/// the defects' entries as they come.
#[derive(Debug, Clone)]
pub struct RunAnalysis {
    first_index: Option<u64>,
    sample_rate: f64,
    speed: f64,
    force: Vec<f64>,
    axle_box_acceleration: Vec<f64>,
    in_contact: Vec<bool>,
    pub defects: DefectLog,
}

impl RunAnalysis {
    /// For wheelset `wheelset` (1 = the leading one) of a run of about `samples` samples.
    pub fn new(wheelset: usize, samples: usize) -> Self {
        Self {
            first_index: None,
            sample_rate: 0.0,
            speed: 0.0,
            force: Vec::with_capacity(samples),
            axle_box_acceleration: Vec::with_capacity(samples),
            in_contact: Vec::with_capacity(samples),
            defects: DefectLog::new(wheelset),
        }
    }

    /// The next chunk of the run (each starting where the last one ended).
    pub fn append(&mut self, chunk: &Chunk, excitation: &crate::excitation::Excitation) {
        let Some(last) = chunk.len().checked_sub(1) else {
            return;
        };
        self.first_index.get_or_insert(chunk.first_index);
        self.sample_rate = chunk.sample_rate;
        self.speed = chunk.speed[last];
        self.force.extend_from_slice(&chunk.force);
        self.axle_box_acceleration
            .extend_from_slice(&chunk.axle_box_acceleration);
        self.in_contact.extend_from_slice(&chunk.in_contact);
        self.defects.append(chunk, excitation);
    }

    /// [`summarize`] of the run gathered so far.
    pub fn summarize(
        &self,
        settle_s: f64,
        common_wavelength_m: f64,
        periodic: bool,
        line_max_hz: f64,
    ) -> Result<Summary, AnalysisError> {
        summarize_signals(
            AnalysedSignals {
                first_index: self.first_index.unwrap_or(0),
                sample_rate: self.sample_rate,
                speed: self.speed,
                force: &self.force,
                axle_box_acceleration: &self.axle_box_acceleration,
                in_contact: &self.in_contact,
            },
            settle_s,
            common_wavelength_m,
            periodic,
            line_max_hz,
        )
    }
}

impl Summary {
    /// The line nearest to `frequency_hz`.
    pub fn line_near(&self, frequency_hz: f64) -> Option<Line> {
        self.lines.iter().copied().min_by(|a, b| {
            (a.frequency_hz - frequency_hz)
                .abs()
                .total_cmp(&(b.frequency_hz - frequency_hz).abs())
        })
    }
}

/// The complex FFT of `signal` with its mean removed (unnormalised).
fn demeaned_spectrum(signal: &[f64]) -> Vec<Complex64> {
    let n = signal.len();
    let mean = signal.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex64> = signal
        .iter()
        .map(|&x| Complex64::new(x - mean, 0.0))
        .collect();
    rustfft::FftPlanner::new()
        .plan_fft_forward(n)
        .process(&mut buf);
    buf
}

/// Single-sided amplitude spectrum of the last `n` samples (rectangular window: use a window
/// of whole periods), frequencies up to `max_hz`.
pub fn amplitude_spectrum(signal: &[f64], sample_rate: f64, max_hz: f64) -> Vec<(f64, f64)> {
    let n = signal.len();
    if n == 0 {
        return Vec::new();
    }
    let buf = demeaned_spectrum(signal);
    let df = sample_rate / n as f64;
    (1..n / 2)
        .take_while(|&k| k as f64 * df <= max_hz)
        .map(|k| (k as f64 * df, 2.0 * buf[k].norm() / n as f64))
        .collect()
}

/// Order spectrum of `signal` (per-sample, with the wheel's unwrapped rolled angle
/// `angle` [rad]): the signal resampled to `per_revolution` points per revolution (linear
/// interpolation) over the whole revolutions it covers, then its single-sided amplitude
/// spectrum against the order (cycles per revolution), up to `max_order`. What order
/// tracking does in a monitoring pipeline: wheel-locked content falls on whole orders.
pub fn order_spectrum(
    signal: &[f64],
    angle: &[f64],
    per_revolution: usize,
    max_order: f64,
) -> Vec<(f64, f64)> {
    let (Some(&first), Some(&last)) = (angle.first(), angle.last()) else {
        return Vec::new();
    };
    let revolutions = ((last - first) / (2.0 * PI)).floor() as usize;
    if revolutions == 0 {
        return Vec::new();
    }
    let n = revolutions * per_revolution;
    let step = 2.0 * PI / per_revolution as f64;
    let mut j = 0;
    let resampled: Vec<f64> = (0..n)
        .map(|i| {
            let a = first + i as f64 * step;
            while j + 2 < angle.len() && angle[j + 1] < a {
                j += 1;
            }
            let f = ((a - angle[j]) / (angle[j + 1] - angle[j])).clamp(0.0, 1.0);
            signal[j] + f * (signal[j + 1] - signal[j])
        })
        .collect();
    amplitude_spectrum(&resampled, per_revolution as f64, max_order)
        .into_iter()
        .collect()
}

/// Envelope spectrum: `signal` band-passed to [`low_hz`, `high_hz`] (by FFT masking), its
/// Hilbert envelope, and the envelope's amplitude spectrum up to `max_hz` (the classic
/// bearing and wheel-flat detector: impacts repeating at a rate show as lines at it).
pub fn envelope_spectrum(
    signal: &[f64],
    sample_rate: f64,
    low_hz: f64,
    high_hz: f64,
    max_hz: f64,
) -> Vec<(f64, f64)> {
    let n = signal.len();
    if n < 4 {
        return Vec::new();
    }
    let mut buf = demeaned_spectrum(signal);
    let df = sample_rate / n as f64;
    // Analytic signal of the band: positive frequencies in the band doubled, the rest zero.
    for (k, c) in buf.iter_mut().enumerate() {
        let f = k as f64 * df;
        *c = if k < n / 2 && f >= low_hz && f <= high_hz {
            *c * 2.0
        } else {
            Complex64::new(0.0, 0.0)
        };
    }
    rustfft::FftPlanner::new()
        .plan_fft_inverse(n)
        .process(&mut buf);
    let envelope: Vec<f64> = buf.iter().map(|c| c.norm() / n as f64).collect();
    amplitude_spectrum(&envelope, sample_rate, max_hz)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::excitation::Harmonic;
    use crate::excitation::WheelDefects as Excitation;

    #[test]
    fn long_windows_get_an_fft_friendly_length() {
        assert_eq!(largest_prime_factor(2_029_936), 439);
        assert_eq!(largest_prime_factor(2_034_581), 2_034_581);
        assert_eq!(largest_prime_factor(1), 1);
        assert_eq!(largest_prime_factor(1 << 20), 2);
        // The 100 s window of the default case (a prime length): twelve periods fewer give a
        // 7-smooth length; when that is out of reach, three fewer one without a factor > 1000.
        let period = 2_034_581.0 / 1314.0;
        let samples = |k: usize| ((1314 - k) as f64 * period).round() as usize;
        assert_eq!(samples(fft_friendly_drop(samples, 13)), 2_016_000);
        assert_eq!(largest_prime_factor(2_016_000), 7);
        assert_eq!(samples(fft_friendly_drop(samples, 11)), 2_029_936);
        // Short windows and windows with no friendly length near them stay as they are.
        assert_eq!(fft_friendly_drop(|k| 20_011 - k, 200), 0);
        assert_eq!(fft_friendly_drop(|_| 2_034_581, 5), 0);
    }

    /// `n` samples from sample 1 on at constant `speed`, always in contact, with the given
    /// contact force and axle-box acceleration as functions of time.
    fn synthetic_chunk(
        fs: f64,
        speed: f64,
        n: usize,
        force: impl Fn(f64) -> f64,
        acceleration: impl Fn(f64) -> f64,
    ) -> Chunk {
        let mut chunk = Chunk {
            first_index: 1,
            sample_rate: fs,
            ..Default::default()
        };
        for i in 0..n {
            let t = (i + 1) as f64 / fs;
            chunk.force.push(force(t));
            chunk.speed.push(speed);
            chunk.in_contact.push(true);
            chunk.axle_box_acceleration.push(acceleration(t));
        }
        chunk
    }

    /// The window planned ahead from a case (what `simulate` plans while it solves) is the
    /// one `summarize` analyses, for short windows and for long ones (65 536 samples or more,
    /// where periods may be dropped for the FFT), and the plan is kept for its length.
    #[test]
    fn the_window_planned_ahead_is_the_one_analysed() {
        let (fs, speed) = (20_000.0, 62.0);
        for (seconds, periodic) in [(1.0, true), (12.0, true), (12.0, false)] {
            let n = (seconds * fs) as usize;
            let chunk = synthetic_chunk(
                fs,
                speed,
                n,
                |t| 70e3 + 1e3 * (2.0 * PI * 64.58 * t).cos(),
                |t| (2.0 * PI * 103.3 * t).sin(),
            );
            let spec = WindowSpec {
                len: n,
                first_index: 1,
                sample_rate: fs,
                speed,
                settle_s: 0.5,
                common_wavelength_m: 4.8,
                periodic,
            };
            let (samples, periods) = spec.window().unwrap();
            let s = summarize(&chunk, 0.5, 4.8, periodic, 500.0).unwrap();
            assert_eq!(s.window_s, samples as f64 / fs, "{seconds} s");
            assert_eq!(s.periods, periods, "{seconds} s");
            spec.plan_ahead();
            assert!(Arc::ptr_eq(&forward_plan(samples), &forward_plan(samples)));
        }
    }

    /// The window analysed as it comes ([`WindowAnalysis`], fed in pieces of any size,
    /// the first ones before the window) has the figures of `summarize` of the whole run:
    /// the statistics and the lines to 1e-12 of the signal's scale (rounding), periodic and
    /// not, and a window shorter than a period (its line at bin 0); the same bits whatever
    /// the pieces.
    #[test]
    fn the_window_analysed_as_it_comes_has_the_figures_of_the_whole_run() {
        let (fs, speed) = (20_000.0, 62.0);
        for (seconds, periodic, wavelength) in [
            (1.0, true, 4.8),
            (3.6, true, 4.8),
            (3.6, false, 4.8),
            (0.6, false, 100.0),
        ] {
            let n = (seconds * fs) as usize;
            let chunk = synthetic_chunk(
                fs,
                speed,
                n,
                |t| 70e3 + 1e3 * (2.0 * PI * 64.58 * t).cos() + 40.0 * (2.0 * PI * 911.0 * t).sin(),
                |t| 3.0 * (2.0 * PI * 103.3 * t).sin() + (t * 1e4).sin(),
            );
            let mut chunk = chunk;
            chunk.in_contact[n - 7] = false;
            let spec = WindowSpec {
                len: n,
                first_index: 1,
                sample_rate: fs,
                speed,
                settle_s: 0.5,
                common_wavelength_m: wavelength,
                periodic,
            };
            let whole = summarize(&chunk, 0.5, wavelength, periodic, 1000.0).unwrap();
            let streamed = |pieces: &[usize]| {
                let mut w = WindowAnalysis::new(&spec, 1000.0).unwrap();
                let mut at = 0;
                for size in pieces.iter().cycle() {
                    let end = (at + size).min(n);
                    assert!(w.summary().is_err());
                    w.push(
                        at as u64 + 1,
                        &chunk.force[at..end],
                        &chunk.axle_box_acceleration[at..end],
                        &chunk.in_contact[at..end],
                    );
                    at = end;
                    if at == n {
                        break;
                    }
                }
                w.summary().unwrap()
            };
            let s = streamed(&[4096]);
            assert_eq!(s, streamed(&[1, 777, 20_000, 3]), "{seconds} s");
            let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-12 * scale;
            assert!(close(s.mean_force_n, whole.mean_force_n, 7e4));
            assert!(close(s.effective_force_n, whole.effective_force_n, 1e3));
            assert_eq!(
                (s.max_force_n, s.min_force_n),
                (whole.max_force_n, whole.min_force_n)
            );
            assert_eq!(s.contact_loss_fraction, whole.contact_loss_fraction);
            assert!(close(
                s.axle_box.rms_m_per_s2,
                whole.axle_box.rms_m_per_s2,
                3.0
            ));
            assert_eq!((s.window_s, s.periods), (whole.window_s, whole.periods));
            assert_eq!(s.lines.len(), whole.lines.len());
            assert!(!s.lines.is_empty());
            for (a, b) in s.lines.iter().zip(&whole.lines) {
                assert_eq!(a.frequency_hz, b.frequency_hz);
                assert!(close(a.amplitude_n, b.amplitude_n, 1e3), "{a:?} {b:?}");
            }
            for (a, b) in s.axle_box.lines.iter().zip(&whole.axle_box.lines) {
                assert!(
                    close(a.amplitude_m_per_s2, b.amplitude_m_per_s2, 3.0),
                    "{a:?} {b:?}"
                );
            }
        }
    }

    /// The paper's case: 0.6 m bays and a 3rd-order polygon on a 2.88 m circumference have a
    /// common wavelength of 4.8 m (section 4: "modulated with the wavelength of 4800 mm").
    #[test]
    fn common_wavelength_of_the_paper() {
        let e = Excitation::harmonics(vec![Harmonic {
            order: 3,
            amplitude: 1e-4,
            phase: 0.0,
        }])
        .unwrap();
        let l = common_wavelength(0.6, 2.88 / (2.0 * PI), &e);
        assert!((l - 4.8).abs() < 1e-9, "{l}");
        assert_eq!(common_wavelength(0.6, 0.46, &Excitation::default()), 0.6);
    }

    /// A synthetic force with two lines and a window of whole periods: amplitudes exact.
    #[test]
    fn lines_do_not_leak_over_whole_periods() {
        let fs = 20_000.0;
        let speed = 62.0;
        let f1 = speed / 0.96; // 64.58 Hz
        let f2 = speed / 0.6; // 103.33 Hz
        let n = 30_000;
        let chunk = synthetic_chunk(
            fs,
            speed,
            n,
            |t| 70e3 + 28e3 * (2.0 * PI * f1 * t).cos() + 2.5e3 * (2.0 * PI * f2 * t).sin(),
            |_| 0.0,
        );
        let s = summarize(&chunk, 0.2, 4.8, true, 500.0).unwrap();
        assert!((s.modulation_frequency_hz - 12.9166).abs() < 1e-3);
        let a1 = s.line_near(f1).unwrap();
        let a2 = s.line_near(f2).unwrap();
        assert!((a1.amplitude_n - 28e3).abs() < 20.0, "{a1:?}");
        assert!((a2.amplitude_n - 2.5e3).abs() < 20.0, "{a2:?}");
        let rms = (28e3f64.powi(2) / 2.0 + 2.5e3f64.powi(2) / 2.0).sqrt();
        assert!((s.effective_force_n - rms).abs() < 1e-3 * rms);
    }

    /// A signal locked to the wheel's angle (order 3) at a speed that changes shows one line
    /// at order 3 in the order spectrum; a 2 kHz carrier modulated at 7 Hz shows 7 Hz in the
    /// envelope spectrum.
    #[test]
    fn order_and_envelope_spectra_find_what_is_locked() {
        let fs = 20_000.0;
        let n = 80_000;
        let mut angle = Vec::with_capacity(n);
        let mut theta = 0.0;
        for i in 0..n {
            let omega = 40.0 + 20.0 * i as f64 / n as f64; // rad/s, accelerating
            theta += omega / fs;
            angle.push(theta);
        }
        let signal: Vec<f64> = angle.iter().map(|a| (3.0 * a).cos()).collect();
        let orders = order_spectrum(&signal, &angle, 64, 10.0);
        let best = orders
            .iter()
            .copied()
            .fold((0.0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
        assert!(
            (best.0 - 3.0).abs() < 1e-9 && (best.1 - 1.0).abs() < 0.02,
            "{best:?}"
        );
        let am: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                (1.0 + 0.5 * (2.0 * PI * 7.0 * t).cos()) * (2.0 * PI * 2000.0 * t).cos()
            })
            .collect();
        let env = envelope_spectrum(&am, fs, 1000.0, 3000.0, 50.0);
        let best = env
            .iter()
            .copied()
            .fold((0.0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
        assert!(
            (best.0 - 7.0).abs() < 0.3 && (best.1 - 0.5).abs() < 0.02,
            "{best:?}"
        );
    }
}
