//! Random rail roughness realised from published spectra: a seeded sum of cosines on the
//! wavenumber lines of a periodic table (2^20 samples of 0.25 mm, 262 m), amplitudes from
//! the spectrum, phases uniform; the realisation repeats after 262 m.
//!
//! Spectra (each from its source; levels and PSDs of the *rail* surface):
//! - [`Spectrum::Iso3095`]: the short-wave limit spectrum of ISO 3095:2013 (acoustic type
//!   tests; measured as in EN 15610), one-third-octave band levels in dB re 1 um for
//!   wavelengths 3.15 mm to 25 cm (transcribed from the standard's table as reproduced in the
//!   rolling-noise literature). Within a band the PSD is constant, so a realisation has
//!   exactly the band level.
//! - [`Spectrum::GermanLow`] / [`Spectrum::GermanHigh`]: the German track-irregularity
//!   spectra (low / high disturbance) for the vertical profile,
//!   `S(W) = A W_c^2 / ((W^2 + W_r^2)(W^2 + W_c^2))` [m^2/(rad/m)], W_c = 0.8246 rad/m,
//!   W_r = 0.0206 rad/m, A = 4.032e-7 / 1.080e-6 m rad (as given by Zhai, Vehicle-Track
//!   Coupled Dynamics, Springer 2020, ch. 3), used here for wavelengths 1 m to 100 m.

use super::profile::filter_responses;
use super::{check_finite_range, ExcitationError, SampledProfile};
use rand::{rngs::StdRng, RngExt, SeedableRng};
use rustfft::num_complex::Complex64;
use std::f64::consts::PI;
use std::sync::{Arc, OnceLock};

/// A published roughness spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Spectrum {
    #[serde(rename = "iso3095")]
    Iso3095,
    #[serde(rename = "german-low")]
    GermanLow,
    #[serde(rename = "german-high")]
    GermanHigh,
}

impl Spectrum {
    pub fn name(self) -> &'static str {
        match self {
            Spectrum::Iso3095 => "iso3095",
            Spectrum::GermanLow => "german-low",
            Spectrum::GermanHigh => "german-high",
        }
    }

    pub fn parse(text: &str) -> Option<Self> {
        [Spectrum::Iso3095, Spectrum::GermanLow, Spectrum::GermanHigh]
            .into_iter()
            .find(|s| s.name() == text.trim())
    }

    /// Wavelengths the spectrum covers [m].
    pub fn wavelength_range(self) -> (f64, f64) {
        match self {
            Spectrum::Iso3095 => (
                ISO3095_LIMIT[ISO3095_LIMIT.len() - 1].0 * 1e-2 * THIRD_OCTAVE_HALF.recip(),
                ISO3095_LIMIT[0].0 * 1e-2 * THIRD_OCTAVE_HALF,
            ),
            Spectrum::GermanLow | Spectrum::GermanHigh => (1.0, 100.0),
        }
    }

    /// One-sided PSD at wavenumber k [m^2/(rad/m)] (0 outside the wavelength range).
    pub fn psd(self, k: f64) -> f64 {
        let (lmin, lmax) = self.wavelength_range();
        let lambda = 2.0 * PI / k;
        if !(lmin..=lmax).contains(&lambda) {
            return 0.0;
        }
        match self {
            Spectrum::Iso3095 => {
                // The band whose centre wavelength is nearest in log: the first band whose
                // lower edge (the geometric mean of its centre and the next, shorter one)
                // lies below lambda.
                let band = (0..ISO3095_LIMIT.len() - 1)
                    .find(|&i| lambda * lambda > ISO3095_LIMIT[i].0 * ISO3095_LIMIT[i + 1].0 * 1e-4)
                    .unwrap_or(ISO3095_LIMIT.len() - 1);
                iso3095_band_psd()[band]
            }
            Spectrum::GermanLow | Spectrum::GermanHigh => {
                let a = if self == Spectrum::GermanLow {
                    4.032e-7
                } else {
                    1.080e-6
                };
                let (wc, wr) = (0.8246, 0.0206);
                a * wc * wc / ((k * k + wr * wr) * (k * k + wc * wc))
            }
        }
    }
}

/// The PSD of each ISO 3095 band [m^2/(rad/m)]: the band's mean square over its width in
/// wavenumber (computed once).
fn iso3095_band_psd() -> &'static [f64; ISO3095_LIMIT.len()] {
    static PSD: OnceLock<[f64; ISO3095_LIMIT.len()]> = OnceLock::new();
    PSD.get_or_init(|| {
        ISO3095_LIMIT.map(|(centre_cm, level)| {
            let rms = 1e-6 * 10f64.powf(level / 20.0);
            let kc = 2.0 * PI / (centre_cm * 1e-2);
            rms * rms / (kc * (THIRD_OCTAVE_HALF - THIRD_OCTAVE_HALF.recip()))
        })
    })
}

/// 2^(1/6): the edges of a one-third-octave band lie at its centre times this or divided.
pub const THIRD_OCTAVE_HALF: f64 = 1.122_462_048_309_373;

/// ISO 3095:2013 rail roughness limit: (band centre wavelength [cm], level [dB re 1 um]).
pub const ISO3095_LIMIT: [(f64, f64); 20] = [
    (25.0, 15.0),
    (20.0, 13.0),
    (16.0, 11.0),
    (12.5, 9.0),
    (10.0, 7.0),
    (8.0, 4.9),
    (6.3, 2.9),
    (5.0, 0.9),
    (4.0, -1.1),
    (3.15, -3.2),
    (2.5, -5.0),
    (2.0, -5.6),
    (1.6, -6.2),
    (1.25, -6.8),
    (1.0, -7.4),
    (0.8, -8.0),
    (0.63, -8.6),
    (0.5, -9.2),
    (0.4, -9.8),
    (0.315, -10.4),
];

/// One random roughness component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoughnessSpec {
    pub spectrum: Spectrum,
    /// Seed of the random phases (the same seed gives the same profile).
    pub seed: u64,
    /// Level offset [dB] added to the whole spectrum (0: as published).
    pub offset_db: f64,
}

impl RoughnessSpec {
    /// The level offsets accepted [dB].
    pub const OFFSET_DB_RANGE: (f64, f64) = (-60.0, 40.0);

    pub fn validate(&self, key: &str) -> Result<(), ExcitationError> {
        let (min, max) = Self::OFFSET_DB_RANGE;
        check_finite_range(&format!("{key}.offset_db"), self.offset_db, min, max, "dB")
    }
}

/// Samples of a realisation: 2^20 of 0.25 mm (262.144 m).
pub const REALISATION_POINTS: usize = 1 << 20;
pub const REALISATION_SPACING: f64 = 0.25e-3;

/// The realisation is synthesised as this many interleaved phases (every fourth sample),
/// each an inverse FFT of 2^18 points: a quarter of the memory per transform and 40 % less
/// time than one of 2^20. Exact for spectra without lines at or above a quarter of the
/// table's Nyquist wavenumber, i.e. for wavelengths above 8 spacings (2 mm; the shortest
/// published here is 2.8 mm, checked by a test).
const PHASES: usize = 4;

/// The sum of the components' realisations, a periodic table starting at x = 0, through
/// the contact filter's `weights` (for tables of [`REALISATION_SPACING`]; `[1.0]`: the rail
/// itself). The filter scales each line by its response
/// ([`super::profile::filter_response`]) before the inverse FFT: the table
/// `SampledProfile::filtered` would make of the unfiltered one, to rounding, without its
/// 2^20 x 53 products.
pub fn realise(specs: &[RoughnessSpec], weights: &[f64]) -> SampledProfile {
    SampledProfile {
        origin: 0.0,
        spacing: REALISATION_SPACING,
        values: synthesise(&line_spectrum(specs, weights)),
        periodic: true,
    }
}

/// The realisation's lines 0 ..= 2^17 (the wavenumbers `line * dk`, dk = 2 pi / 262.144 m):
/// `a/2 e^{i phase}` for each component's line of amplitude `a`, through the filter.
fn line_spectrum(specs: &[RoughnessSpec], weights: &[f64]) -> Vec<Complex64> {
    let n = REALISATION_POINTS;
    let dk = 2.0 * PI / (n as f64 * REALISATION_SPACING);
    let lines = n / PHASES / 2;
    // 0 and the highest line stay empty (the spectra end below it).
    let mut spectrum = vec![Complex64::new(0.0, 0.0); lines + 1];
    for spec in specs {
        let mut rng = StdRng::seed_from_u64(spec.seed);
        let gain = 10f64.powf(spec.offset_db / 20.0);
        for (line, bin) in spectrum.iter_mut().enumerate().take(lines).skip(1) {
            // Every line draws its phase in order (the same seed, the same phases), even
            // where the spectrum is empty (skipped below).
            let phase = rng.random::<f64>() * 2.0 * PI;
            let psd = spec.spectrum.psd(line as f64 * dk);
            if psd == 0.0 {
                continue;
            }
            let amplitude = gain * (2.0 * psd * dk).sqrt();
            // a cos(k x + phase) = Re(a e^{i phase} e^{i k x}); the inverse FFT sums
            // c_k e^{+i k x} over the bins: put a/2 e^{i phase} at k and its conjugate at -k.
            *bin += Complex64::from_polar(0.5 * amplitude, phase);
        }
    }
    if weights.len() > 1 {
        let lines: Vec<usize> = (0..spectrum.len())
            .filter(|&line| spectrum[line] != Complex64::new(0.0, 0.0))
            .collect();
        let thetas: Vec<f64> = lines
            .iter()
            .map(|&line| line as f64 * dk * REALISATION_SPACING)
            .collect();
        let mut responses = vec![0.0; lines.len()];
        filter_responses(weights, &thetas, &mut responses);
        for (&line, response) in lines.iter().zip(responses) {
            spectrum[line] *= response;
        }
    }
    spectrum
}

/// The 2^20 samples `x[n] = sum over lines k of c_k e^{i 2 pi k n / 2^20} + conjugate` of
/// the lines `c_k`, k < 2^17: sample `4 j + r` is `sum_k (c_k e^{i 2 pi k r / 2^20})
/// e^{i 2 pi k j / 2^18}`, so each phase r is a real inverse FFT of 2^18 points of the lines
/// turned by `e^{i 2 pi k r / 2^20}` (their half spectrum; the lines -k are the conjugates).
fn synthesise(lines: &[Complex64]) -> Vec<f64> {
    let n = REALISATION_POINTS;
    let m = n / PHASES;
    // The plan and the turn per phase, made once (planning costs as much as a transform).
    static INVERSE: OnceLock<(Arc<dyn realfft::ComplexToReal<f64>>, Vec<Complex64>)> =
        OnceLock::new();
    let (inverse, turn) = INVERSE.get_or_init(|| {
        let turn = (0..=m / 2)
            .map(|k| Complex64::from_polar(1.0, 2.0 * PI * k as f64 / n as f64))
            .collect();
        (realfft::RealFftPlanner::new().plan_fft_inverse(m), turn)
    });
    let mut turned = lines.to_vec();
    let mut input = inverse.make_input_vec();
    let mut scratch = inverse.make_scratch_vec();
    let phases: Vec<Vec<f64>> = (0..PHASES)
        .map(|_| {
            input.copy_from_slice(&turned);
            let mut phase = inverse.make_output_vec();
            inverse
                .process_with_scratch(&mut input, &mut phase, &mut scratch)
                .expect("buffers sized by the plan, lines 0 and m/2 empty");
            for (c, t) in turned.iter_mut().zip(turn) {
                *c *= t;
            }
            phase
        })
        .collect();
    // Interleaved in one sequential pass (four strided passes over the 8 MB cost as much as
    // the transforms saved).
    let mut values = Vec::with_capacity(n);
    for j in 0..m {
        values.extend(phases.iter().map(|phase| phase[j]));
    }
    values
}

/// One-third-octave band levels [dB re 1 um] of `samples` taken every `spacing` metres, for
/// bands centred at `centres` [m]: periodogram power summed per band, with a Hann window, or
/// none when the samples hold whole periods of a periodic profile (`whole_periods`: exact).
pub fn third_octave_levels(
    samples: &[f64],
    spacing: f64,
    centres: &[f64],
    whole_periods: bool,
) -> Vec<f64> {
    let n = samples.len();
    let mean = samples.iter().sum::<f64>() / n as f64;
    let hann = |i: usize| {
        if whole_periods {
            1.0
        } else {
            0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos()
        }
    };
    let window_power = (0..n).map(|i| hann(i).powi(2)).sum::<f64>() / n as f64;
    let mut buf: Vec<Complex64> = samples
        .iter()
        .enumerate()
        .map(|(i, &x)| Complex64::new((x - mean) * hann(i), 0.0))
        .collect();
    rustfft::FftPlanner::new()
        .plan_fft_forward(n)
        .process(&mut buf);
    let dk = 2.0 * PI / (n as f64 * spacing);
    centres
        .iter()
        .map(|&lambda| {
            let kc = 2.0 * PI / lambda;
            let (lo, hi) = (kc / THIRD_OCTAVE_HALF, kc * THIRD_OCTAVE_HALF);
            // Mean square of the band: sum of |X_k|^2 over k and -k, normalised.
            let power: f64 = (1..n / 2)
                .filter(|&k| (lo..hi).contains(&(k as f64 * dk)))
                .map(|k| 2.0 * buf[k].norm_sqr())
                .sum::<f64>()
                / (n as f64 * n as f64 * window_power);
            10.0 * (power / 1e-12).log10()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four interleaved 2^18-point transforms give the samples one 2^20-point transform
    /// of the same lines gives, to rounding.
    #[test]
    fn synthesis_in_phases_equals_one_transform() {
        let n = REALISATION_POINTS;
        let mut rng = StdRng::seed_from_u64(7);
        let mut lines = vec![Complex64::new(0.0, 0.0); n / PHASES / 2 + 1];
        let highest = lines.len() - 1;
        for line in lines.iter_mut().take(highest).skip(1) {
            *line = Complex64::new(rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5);
        }
        let values = synthesise(&lines);
        let mut full = vec![Complex64::new(0.0, 0.0); n / 2 + 1];
        full[..lines.len()].copy_from_slice(&lines);
        let mut reference = vec![0.0; n];
        realfft::RealFftPlanner::new()
            .plan_fft_inverse(n)
            .process(&mut full, &mut reference)
            .unwrap();
        let rms = (reference.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        let worst = values
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-13 * rms, "{worst} of an RMS of {rms}");
    }

    /// Every spectrum ends below the phases' limit (8 spacings, 2 mm), so no line is lost.
    #[test]
    fn spectra_end_above_eight_spacings() {
        for spectrum in [Spectrum::Iso3095, Spectrum::GermanLow, Spectrum::GermanHigh] {
            let shortest = spectrum.wavelength_range().0;
            assert!(
                shortest > 2.0 * PHASES as f64 * REALISATION_SPACING,
                "{}: {shortest} m",
                spectrum.name()
            );
        }
    }
}
