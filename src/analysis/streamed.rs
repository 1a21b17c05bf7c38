//! A run's figures gathered as it is solved: the window is known before the first sample
//! (its length, speed and line frequencies do not depend on the signals), so its statistics
//! and its lines' DFT bins ([`BinDft`]) are accumulated from each block of samples as it
//! comes, on any thread, without keeping the signals. The figures are those of
//! [`summarize`](super::summarize) of the whole run, to rounding.

use super::{AnalysisError, BinDft, LineSet, Moments, Summary, WindowFigures, WindowSpec};

/// Samples per block of the statistics (each block's mean and squared deviations in two
/// passes, the blocks merged pairwise; fixed by the window, so the figures do not depend on
/// how the samples are handed over).
const MOMENT_BLOCK: usize = 4096;

/// The figures of a run's analysis window, accumulated sample block by sample block.
#[derive(Debug, Clone)]
pub struct WindowAnalysis {
    /// Sample index (since the start of the run) of the window's first sample.
    start: u64,
    figures: WindowFigures,
    lines: LineSet,
    /// The force's and the acceleration's.
    dft: BinDft<2>,
    /// The open block of the statistics: force, acceleration.
    block: [Vec<f64>; 2],
    /// Samples of the window so far.
    seen: usize,
}

impl WindowAnalysis {
    /// The window of a constant-speed run as `spec` describes it, with lines up to
    /// `line_max_hz` (the window [`summarize`](super::summarize) would analyse).
    pub fn new(spec: &WindowSpec, line_max_hz: f64) -> Result<Self, AnalysisError> {
        let (samples, periods) = spec.window()?;
        let lines = LineSet::new(
            spec.speed,
            spec.common_wavelength_m,
            line_max_hz,
            samples,
            spec.sample_rate,
        );
        Ok(Self {
            start: spec.first_index + (spec.len - samples) as u64,
            figures: WindowFigures {
                speed: spec.speed,
                sample_rate: spec.sample_rate,
                samples,
                periods,
                common_wavelength_m: spec.common_wavelength_m,
                force: Moments::EMPTY,
                acceleration: Moments::EMPTY,
                lost: 0,
            },
            dft: BinDft::new(samples, &lines.bins),
            lines,
            block: std::array::from_fn(|_| Vec::with_capacity(MOMENT_BLOCK.min(samples))),
            seen: 0,
        })
    }

    /// Spectral lines of the window (each costs a multiply and three adds per sample and
    /// signal).
    pub fn line_count(&self) -> usize {
        self.lines.bins.len()
    }

    /// The run's next samples, from sample index `first_index` on (those before the window
    /// and after it are skipped).
    pub fn push(
        &mut self,
        first_index: u64,
        force: &[f64],
        acceleration: &[f64],
        in_contact: &[bool],
    ) {
        let len = force.len().min(acceleration.len()).min(in_contact.len());
        let skip = (self.start.saturating_sub(first_index) as usize).min(len);
        let take = (len - skip).min(self.figures.samples - self.seen);
        let (force, acceleration) = (&force[skip..][..take], &acceleration[skip..][..take]);
        if take == 0 {
            return;
        }
        self.figures.lost += in_contact[skip..][..take].iter().filter(|c| !**c).count();
        let mut done = 0;
        while done < take {
            let room = MOMENT_BLOCK - self.block[0].len();
            let piece = room.min(take - done);
            let (f, a) = (
                &force[done..done + piece],
                &acceleration[done..done + piece],
            );
            self.block[0].extend_from_slice(f);
            self.block[1].extend_from_slice(a);
            self.dft.push([f, a]);
            done += piece;
            self.seen += piece;
            if self.block[0].len() == MOMENT_BLOCK || self.seen == self.figures.samples {
                self.close_block();
            }
        }
    }

    /// The summary of the whole window; an error until all its samples have arrived.
    pub fn summary(&self) -> Result<Summary, AnalysisError> {
        let samples = self.figures.samples;
        if self.seen < samples {
            return Err(AnalysisError::Incomplete {
                seen: self.seen,
                samples,
            });
        }
        let [cf, ca] = self.dft.offsets();
        let [xf, xa] = self.dft.spectrum();
        let figures = self.figures.clone();
        // At bin 0 (a window shorter than a period) the DFT of the signal less its offset
        // holds n (mean - offset): taken off, as from the whole-window FFT of the signal less
        // its mean.
        let amplitudes = |x: Vec<_>, mean: f64, offset: f64| -> Vec<f64> {
            x.into_iter()
                .zip(&self.lines.bins)
                .map(|(x, &bin): (rustfft::num_complex::Complex64, _)| {
                    let dc = if bin == 0 {
                        samples as f64 * (mean - offset)
                    } else {
                        0.0
                    };
                    2.0 * (x - dc).norm() / samples as f64
                })
                .collect()
        };
        let force_lines = amplitudes(xf, figures.force.mean, cf);
        let acc_lines = amplitudes(xa, figures.acceleration.mean, ca);
        Ok(figures.summary(&self.lines, force_lines, acc_lines))
    }

    fn close_block(&mut self) {
        let f = &mut self.figures;
        f.force = f.force.merged(Moments::of(&self.block[0]));
        f.acceleration = f.acceleration.merged(Moments::of(&self.block[1]));
        self.block.iter_mut().for_each(Vec::clear);
    }
}
