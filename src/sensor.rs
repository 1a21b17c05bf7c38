//! The virtual axle-box accelerometer: what a real sensor and its data logger would make of the
//! simulated axle-box acceleration, and the anti-alias decimation of any full-rate channel.
//!
//! Signal chain (each stage optional except the decimation):
//! true acceleration at the solver rate -> white noise (noise density) -> the sensor's own
//! bandwidth (2nd-order Butterworth low-pass) -> clipping at the range -> anti-alias FIR and
//! decimation to the output rate -> quantisation (one LSB).

use rand::{rngs::StdRng, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

/// Stop-band attenuation of the anti-alias filter [dB]: below the 16-bit quantisation floor.
pub const ANTI_ALIAS_ATTENUATION_DB: f64 = 80.0;

/// Linear-phase low-pass FIR (Kaiser-windowed sinc) with decimation by an integer factor,
/// streaming: input arrives in chunks of any length, the state carries over.
///
/// Pass band [0, pass * f_out], stop band from f_out / 2 (nothing aliases into the output band);
/// attenuation [`ANTI_ALIAS_ATTENUATION_DB`]. Output sample k is the filtered signal at input
/// index `k * factor` (the group delay is accounted for by [`Decimator::delay`]).
#[derive(Debug, Clone)]
pub struct Decimator {
    /// The impulse response, time-reversed (so that output = dot(window, taps)).
    taps: Vec<f64>,
    factor: usize,
    /// The inputs a window can still reach, oldest first: the last `taps.len()` and up to
    /// twice as many newer ones (the front is dropped once it is that long), so that every
    /// window is a contiguous slice and each input is copied about twice.
    history: Vec<f64>,
    /// Inputs to skip before the next output.
    countdown: usize,
}

impl Decimator {
    /// A decimator by `factor` (>= 1) keeping `pass` (0 < pass < 0.5) of the output rate flat.
    /// The filter starts from a signal that has been `initial` forever (no start transient).
    pub fn new(factor: usize, pass: f64, initial: f64) -> Self {
        assert!(factor >= 1 && pass > 0.0 && pass < 0.5);
        let mut taps = if factor == 1 {
            vec![1.0]
        } else {
            kaiser_lowpass(pass / factor as f64, 0.5 / factor as f64)
        };
        taps.reverse();
        let n = taps.len();
        Self {
            taps,
            factor,
            history: vec![initial; n],
            countdown: 0,
        }
    }

    /// Group delay of the filter in input samples.
    pub fn delay(&self) -> usize {
        (self.taps.len() - 1) / 2
    }

    pub fn factor(&self) -> usize {
        self.factor
    }

    /// Feeds input samples; pushes one output per `factor` inputs.
    pub fn process(&mut self, input: &[f64], output: &mut Vec<f64>) {
        let n = self.taps.len();
        // Blocks of at most n inputs keep the history under 3 n.
        for block in input.chunks(n) {
            let before = self.history.len();
            self.history.extend_from_slice(block);
            // The input at block index j closes the window history[.. before + j + 1].
            let mut j = self.countdown;
            while j < block.len() {
                let end = before + j + 1;
                output.push(crate::kernel::dot(&self.history[end - n..end], &self.taps));
                j += self.factor;
            }
            self.countdown = j - block.len();
            if self.history.len() >= 2 * n {
                self.history.drain(..self.history.len() - n);
            }
        }
    }
}

/// Kaiser-windowed sinc low-pass; edges as fractions of the sample rate.
fn kaiser_lowpass(pass: f64, stop: f64) -> Vec<f64> {
    let a = ANTI_ALIAS_ATTENUATION_DB;
    let beta = 0.1102 * (a - 8.7); // Kaiser's formula for A > 50 dB (Oppenheim & Schafer 7.62)
    let width = 2.0 * PI * (stop - pass);
    let order = ((a - 8.0) / (2.285 * width)).ceil() as usize; // O&S eq 7.63
    let order = order + order % 2; // even order: odd length, integer delay
    let cutoff = 0.5 * (pass + stop);
    let mid = order as f64 / 2.0;
    let i0_beta = bessel_i0(beta);
    let mut taps: Vec<f64> = (0..=order)
        .map(|i| {
            let t = i as f64 - mid;
            let sinc = if t == 0.0 {
                2.0 * cutoff
            } else {
                (2.0 * PI * cutoff * t).sin() / (PI * t)
            };
            let r = t / mid;
            sinc * bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / i0_beta
        })
        .collect();
    let dc: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= dc);
    taps
}

/// Modified Bessel function of the first kind, order 0 (power series).
fn bessel_i0(x: f64) -> f64 {
    let mut term = 1.0;
    let mut sum = 1.0;
    let q = 0.25 * x * x;
    for k in 1..200 {
        term *= q / (k * k) as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

/// Properties of a real accelerometer and its digitiser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSpec {
    /// White noise density [m/s^2/sqrt(Hz)] (0 = none).
    pub noise_density: f64,
    /// -3 dB bandwidth of the sensor [Hz] (2nd-order Butterworth; 0 = ideal).
    pub bandwidth: f64,
    /// Measuring range +-range [m/s^2] (0 = unlimited).
    pub range: f64,
    /// One LSB of the digitiser [m/s^2] (0 = no quantisation).
    pub resolution: f64,
    /// Seed of the noise generator (runs are reproducible).
    pub seed: u64,
}

/// The virtual accelerometer: sensor model, anti-alias filter and decimation.
pub struct Accelerometer {
    spec: Option<SensorSpec>,
    noise: Option<(StdRng, Normal<f64>)>,
    bandwidth: Option<Biquad>,
    decimator: Decimator,
    scratch: Vec<f64>,
}

impl Accelerometer {
    /// Reads `signal` sampled at `sample_rate` and outputs at `sample_rate / factor`; the
    /// signal is `initial` before the start. `spec = None` is an ideal sensor.
    pub fn new(
        sample_rate: f64,
        factor: usize,
        pass: f64,
        initial: f64,
        spec: Option<SensorSpec>,
    ) -> Self {
        let mut a = Self {
            spec: None,
            noise: None,
            bandwidth: None,
            decimator: Decimator::new(factor, pass, initial),
            scratch: Vec::new(),
        };
        a.set_spec(sample_rate, initial, spec);
        a
    }

    /// Changes the sensor model in flight (the decimator keeps its state); the bandwidth
    /// filter starts in steady state at `level`.
    pub fn set_spec(&mut self, sample_rate: f64, level: f64, spec: Option<SensorSpec>) {
        self.noise = spec.filter(|s| s.noise_density > 0.0).map(|s| {
            // White noise of one-sided density S over the band [0, fs/2]: sigma = S sqrt(fs/2).
            let sigma = s.noise_density * (0.5 * sample_rate).sqrt();
            (
                StdRng::seed_from_u64(s.seed),
                Normal::new(0.0, sigma).expect("finite sigma"),
            )
        });
        self.bandwidth = spec
            .filter(|s| s.bandwidth > 0.0 && s.bandwidth < 0.5 * sample_rate)
            .map(|s| Biquad::butterworth_lowpass(s.bandwidth / sample_rate, level));
        self.spec = spec;
    }

    /// Group delay of the anti-alias filter in input samples: output k is the measured
    /// signal at input index `k * factor - delay`.
    pub fn delay(&self) -> usize {
        self.decimator.delay()
    }

    /// Measures a stretch of the true signal; pushes the output samples.
    pub fn process(&mut self, signal: &[f64], output: &mut Vec<f64>) {
        let Some(spec) = self.spec else {
            self.decimator.process(signal, output);
            return;
        };
        self.scratch.clear();
        for &a in signal {
            let mut y = a;
            if let Some((rng, normal)) = &mut self.noise {
                y += normal.sample(rng);
            }
            if let Some(filter) = &mut self.bandwidth {
                y = filter.step(y);
            }
            if spec.range > 0.0 {
                y = y.clamp(-spec.range, spec.range);
            }
            self.scratch.push(y);
        }
        let start = output.len();
        self.decimator.process(&self.scratch, output);
        if spec.resolution > 0.0 {
            output[start..]
                .iter_mut()
                .for_each(|y| *y = (*y / spec.resolution).round() * spec.resolution);
        }
    }

    /// Standard deviation of the sensor noise in the output band [m/s^2] (0 without noise):
    /// the noise density over the anti-alias filter's equivalent noise band.
    pub fn output_noise_sigma(&self, sample_rate: f64) -> f64 {
        match self.spec {
            Some(s) if s.noise_density > 0.0 => {
                let energy: f64 = self.decimator.taps.iter().map(|t| t * t).sum();
                s.noise_density * (0.5 * sample_rate * energy).sqrt()
            }
            _ => 0.0,
        }
    }
}

/// Second-order section (direct form II transposed).
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Biquad {
    /// Butterworth low-pass by the bilinear transform with pre-warping; `cutoff` as a fraction
    /// of the sample rate; in steady state at `initial`.
    fn butterworth_lowpass(cutoff: f64, initial: f64) -> Self {
        let k = (PI * cutoff).tan();
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        let b = [b0, 2.0 * b0, b0];
        let a = [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm];
        // Steady state for a constant input u (unit DC gain): s1 = u (b2 - a2), s0 = u - b0 u.
        let s = [initial * (1.0 - b[0]), initial * (b[2] - a[1])];
        Self { b, a, s }
    }

    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s[0];
        self.s[0] = self.b[1] * x - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Amplitude (sqrt 2 x RMS) of the decimated output of a unit sine over its second
    /// second: whole periods for whole-Hz frequencies, also after aliasing.
    fn gain(factor: usize, frequency: f64, fs: f64) -> f64 {
        let mut d = Decimator::new(factor, 0.4, 0.0);
        let input: Vec<f64> = (0..(2.0 * fs) as usize)
            .map(|i| (2.0 * PI * frequency * i as f64 / fs).sin())
            .collect();
        let mut out = Vec::new();
        d.process(&input, &mut out);
        let second = &out[out.len() / 2..];
        (2.0 * second.iter().map(|y| y * y).sum::<f64>() / second.len() as f64).sqrt()
    }

    #[test]
    fn anti_alias_filter_passes_the_band_and_stops_what_would_alias() {
        // 20 kHz -> 1 kHz: flat to 400 Hz, -80 dB from 500 Hz (the output Nyquist frequency).
        let fs = 20_000.0;
        for f in [10.0, 100.0, 390.0] {
            let g = gain(20, f, fs);
            assert!((g - 1.0).abs() < 2e-3, "{f} Hz: gain {g}");
        }
        for f in [510.0, 950.0, 1020.0, 5000.0] {
            // 1020 Hz would alias to 20 Hz without the filter.
            let g = gain(20, f, fs);
            assert!(g < 1.5e-4, "{f} Hz: gain {g}");
        }
    }

    #[test]
    fn decimator_is_chunk_invariant_and_starts_without_transient() {
        let fs = 20_000.0;
        let input: Vec<f64> = (0..5000)
            .map(|i| 3.0 + (2.0 * PI * 77.0 * i as f64 / fs).sin())
            .collect();
        let mut whole = Vec::new();
        Decimator::new(20, 0.4, 3.0).process(&input, &mut whole);
        let mut pieces = Vec::new();
        let mut d = Decimator::new(20, 0.4, 3.0);
        for part in input.chunks(333) {
            d.process(part, &mut pieces);
        }
        assert_eq!(whole, pieces);
        assert_eq!(whole.len(), 250);
        assert!((whole[0] - 3.0).abs() < 1e-9, "first output {}", whole[0]);
    }

    /// Output k is the filter applied to the n inputs up to input k * factor (the signal
    /// before the first input being `initial`), written out as the convolution.
    #[test]
    fn decimator_output_is_the_convolution_at_every_factor_th_input() {
        let (factor, initial) = (20, -1.5);
        let input: Vec<f64> = (0..4321).map(|i| ((i * 37) % 101) as f64 * 0.01).collect();
        let d = Decimator::new(factor, 0.4, initial);
        let n = d.taps.len();
        let mut output = Vec::new();
        let mut chunked = d.clone();
        for part in input.chunks(777) {
            chunked.process(part, &mut output);
        }
        let at = |i: isize| if i < 0 { initial } else { input[i as usize] };
        assert_eq!(output.len(), input.len().div_ceil(factor));
        for (k, &y) in output.iter().enumerate() {
            let last = (k * factor) as isize;
            let direct: f64 = (0..n)
                .map(|m| d.taps[m] * at(last - (n - 1 - m) as isize))
                .sum();
            assert!((y - direct).abs() < 1e-12, "output {k}: {y} vs {direct}");
        }
    }

    #[test]
    fn delay_is_half_the_filter_length() {
        // A linear-phase FIR delays every frequency by (N - 1) / 2 samples.
        let fs = 20_000.0;
        let d0 = Decimator::new(20, 0.4, 0.0);
        let delay = d0.delay() as f64;
        let f = 50.0;
        let input: Vec<f64> = (0..20_000)
            .map(|i| (2.0 * PI * f * i as f64 / fs).sin())
            .collect();
        let mut out = Vec::new();
        Decimator::new(20, 0.4, 0.0).process(&input, &mut out);
        for (k, y) in out.iter().enumerate().skip(out.len() / 2) {
            let t = (k * 20) as f64 - delay;
            let expected = (2.0 * PI * f * t / fs).sin();
            assert!((y - expected).abs() < 2e-3, "{k}: {y} vs {expected}");
        }
    }

    #[test]
    fn noise_density_gives_the_expected_output_sigma() {
        let fs = 20_000.0;
        let spec = SensorSpec {
            noise_density: 0.01,
            bandwidth: 0.0,
            range: 0.0,
            resolution: 0.0,
            seed: 7,
        };
        let mut acc = Accelerometer::new(fs, 20, 0.4, 0.0, Some(spec));
        let mut out = Vec::new();
        acc.process(&vec![0.0; 400_000], &mut out);
        let rms = (out.iter().map(|y| y * y).sum::<f64>() / out.len() as f64).sqrt();
        let expected = acc.output_noise_sigma(fs);
        // Band of the filter ~ 450 Hz: sigma ~ 0.01 * sqrt(450) = 0.21 m/s^2.
        assert!((expected - 0.01 * 450f64.sqrt()).abs() < 0.01, "{expected}");
        assert!(
            (rms / expected - 1.0).abs() < 0.03,
            "rms {rms} vs {expected}"
        );
    }

    #[test]
    fn sensor_clips_at_its_range_and_quantises() {
        let fs = 20_000.0;
        let spec = SensorSpec {
            noise_density: 0.0,
            bandwidth: 5000.0,
            range: 10.0,
            resolution: 0.5,
            seed: 0,
        };
        let mut acc = Accelerometer::new(fs, 1, 0.4, 0.0, Some(spec));
        let mut out = Vec::new();
        acc.process(&vec![100.0; 2000], &mut out);
        assert!((out[1999] - 10.0).abs() < 1e-12, "{}", out[1999]);
        assert!(out
            .iter()
            .all(|y| (y / 0.5 - (y / 0.5).round()).abs() < 1e-9));
    }

    #[test]
    fn butterworth_is_minus_3_db_at_its_bandwidth() {
        let fs = 20_000.0;
        let fc = 1000.0;
        let mut f = Biquad::butterworth_lowpass(fc / fs, 0.0);
        let n = 20_000;
        let mut peak = 0.0f64;
        for i in 0..n {
            let y = f.step((2.0 * PI * fc * i as f64 / fs).sin());
            if i > n / 2 {
                peak = peak.max(y.abs());
            }
        }
        assert!(
            (peak - std::f64::consts::FRAC_1_SQRT_2).abs() < 2e-3,
            "{peak}"
        );
    }
}
