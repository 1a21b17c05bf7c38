//! Count, mean, spread and extremes of a signal gathered piece by piece: the node's rolling
//! `status` window and a run's analysis window accumulated as it is solved.

/// Count, mean, sum of squared deviations from the mean, and extremes of some samples; the
/// moments of two sets merge without the samples (Chan, Golub and LeVeque's pairwise update).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Moments {
    pub n: f64,
    pub mean: f64,
    pub m2: f64,
    pub min: f64,
    pub max: f64,
}

impl Moments {
    /// No samples: the identity of [`Moments::merged`].
    pub const EMPTY: Self = Self {
        n: 0.0,
        mean: 0.0,
        m2: 0.0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };

    /// The moments of `x` (two passes: the mean, then the squared deviations from it).
    pub fn of(x: &[f64]) -> Self {
        if x.is_empty() {
            return Self::EMPTY;
        }
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        Self {
            n,
            mean,
            m2: x.iter().map(|v| (v - mean) * (v - mean)).sum(),
            min: x.iter().copied().fold(f64::INFINITY, f64::min),
            max: x.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// The moments of both sets of samples.
    pub fn merged(self, other: Self) -> Self {
        if other.n == 0.0 {
            return self;
        }
        if self.n == 0.0 {
            return other;
        }
        let n = self.n + other.n;
        let delta = other.mean - self.mean;
        Self {
            n,
            mean: self.mean + delta * other.n / n,
            m2: self.m2 + other.m2 + delta * delta * self.n * other.n / n,
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Root mean square of the deviations from the mean (0 without samples).
    pub fn rms_about_mean(&self) -> f64 {
        if self.n == 0.0 {
            0.0
        } else {
            (self.m2 / self.n).sqrt()
        }
    }
}

/// Contact-force statistics over a rolling window of whole chunks (the node's `status`).
#[derive(Debug, Clone)]
pub struct RollingStats {
    /// Per chunk, its force's moments and its samples out of contact.
    chunks: std::collections::VecDeque<(Moments, usize)>,
    capacity: usize,
}

/// The statistics of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowStats {
    pub max: f64,
    pub min: f64,
    /// RMS of (Q - mean Q).
    pub effective: f64,
    pub contact_loss_fraction: f64,
}

impl RollingStats {
    /// A window of `capacity` chunks.
    pub fn new(capacity: usize) -> Self {
        Self {
            chunks: Default::default(),
            capacity: capacity.max(1),
        }
    }

    pub fn push(&mut self, force: &[f64], in_contact: &[bool]) {
        if force.is_empty() {
            return;
        }
        if self.chunks.len() == self.capacity {
            self.chunks.pop_front();
        }
        let lost = in_contact.iter().filter(|c| !**c).count();
        self.chunks.push_back((Moments::of(force), lost));
    }

    /// The statistics of the chunks in the window.
    pub fn stats(&self) -> WindowStats {
        let (m, lost) = self
            .chunks
            .iter()
            .fold((Moments::EMPTY, 0), |(m, lost), (c, l)| {
                (m.merged(*c), lost + l)
            });
        if m.n == 0.0 {
            return WindowStats {
                max: 0.0,
                min: 0.0,
                effective: 0.0,
                contact_loss_fraction: 0.0,
            };
        }
        WindowStats {
            max: m.max,
            min: m.min,
            effective: m.rms_about_mean(),
            contact_loss_fraction: lost as f64 / m.n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_window_equals_the_direct_statistics_of_its_samples() {
        let q: Vec<f64> = (0..5000)
            .map(|i| 70e3 + 5e3 * (i as f64 * 0.013).sin() + (i % 7) as f64)
            .collect();
        let contact: Vec<bool> = (0..5000).map(|i| i % 10 != 0).collect();
        let mut r = RollingStats::new(3);
        for (f, c) in q.chunks(1000).zip(contact.chunks(1000)) {
            r.push(f, c);
        }
        let window = &q[2000..];
        let mean = window.iter().sum::<f64>() / 3000.0;
        let rms = (window.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 3000.0).sqrt();
        let s = r.stats();
        assert!((s.effective - rms).abs() < 1e-9 * rms);
        assert_eq!(s.max, window.iter().copied().fold(f64::MIN, f64::max));
        assert_eq!(s.min, window.iter().copied().fold(f64::MAX, f64::min));
        assert!((s.contact_loss_fraction - 0.1).abs() < 1e-12);
    }

    /// Merging the moments of pieces of any sizes (empty ones too) gives those of the whole,
    /// to rounding.
    #[test]
    fn merged_moments_are_those_of_the_whole() {
        let x: Vec<f64> = (0..3001)
            .map(|i| 1e5 + 3e3 * (i as f64 * 0.7).cos())
            .collect();
        let whole = Moments::of(&x);
        for piece in [1, 7, 1000, 5000] {
            let m = x
                .chunks(piece)
                .fold(Moments::EMPTY.merged(Moments::of(&[])), |m, c| {
                    m.merged(Moments::of(c))
                });
            assert_eq!(m.n, whole.n);
            assert_eq!((m.min, m.max), (whole.min, whole.max));
            assert!((m.mean - whole.mean).abs() < 1e-12 * whole.mean, "{piece}");
            assert!((m.m2 - whole.m2).abs() < 1e-9 * whole.m2, "{piece}");
        }
    }
}
