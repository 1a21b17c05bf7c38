//! Out-of-round wheel (eq 17, generalised): the radius deviation as a sum of harmonics of the
//! rolled angle, `r(theta) - R_0 = sum_k a_k cos(n_k theta + phi_k)`, from a list or from a
//! measured profile by Fourier decomposition.
//!
//! Sign: the paper writes the deflection as `z - w - Delta r` with Delta r the "wheel/rail
//! relative displacement"; we use the radius deviation itself, which *adds* to the deflection
//! (a larger radius presses the wheel into the rail): `z_delta = z - w + (r - R_0)`, i.e.
//! Delta r = -(r - R_0). For a single harmonic the two differ by a phase of pi only.

use crate::config::check_harmonic;
use std::f64::consts::PI;

/// One harmonic of the radius deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Harmonic {
    /// Order n (waves around the circumference), >= 1.
    pub order: u32,
    /// Amplitude [m], >= 0.
    pub amplitude: f64,
    /// Phase [rad].
    pub phase: f64,
}

/// Errors of the excitation input.
#[derive(Debug, thiserror::Error)]
pub enum ExcitationError {
    #[error(transparent)]
    Invalid(#[from] crate::config::ConfigError),
    #[error("profile CSV line {line}: {reason}")]
    Csv { line: usize, reason: String },
    #[error("profile: {0}")]
    Profile(String),
}

/// The wheel's out-of-roundness.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Excitation {
    pub harmonics: Vec<Harmonic>,
}

impl Excitation {
    /// Validated harmonics (order >= 1, amplitude >= 0, all finite).
    pub fn new(harmonics: Vec<Harmonic>) -> Result<Self, ExcitationError> {
        for (i, h) in harmonics.iter().enumerate() {
            check_harmonic(&format!("harmonics[{i}]"), h.order, h.amplitude, h.phase)?;
        }
        Ok(Self { harmonics })
    }

    /// A perfectly round wheel.
    pub fn round() -> Self {
        Self::default()
    }

    /// Radius deviation r(theta) - R_0 at the rolled angle theta [m].
    pub fn radius_deviation(&self, theta: f64) -> f64 {
        self.harmonics
            .iter()
            .map(|h| h.amplitude * (h.order as f64 * theta + h.phase).cos())
            .sum()
    }

    /// Greatest common divisor of the orders with a non-zero amplitude: the wheel repeats
    /// itself every 2 pi / gcd radians. None for a round wheel.
    pub fn fundamental_order(&self) -> Option<u32> {
        self.harmonics
            .iter()
            .filter(|h| h.amplitude > 0.0)
            .map(|h| h.order)
            .reduce(gcd)
    }

    /// Fourier decomposition of a measured profile: samples (theta [rad], r - R_0 [m]) over one
    /// revolution, interpolated linearly on a uniform grid, harmonics 1..=max_order kept (the
    /// mean, order 0, is a change of radius and is dropped).
    pub fn from_profile(samples: &[(f64, f64)], max_order: u32) -> Result<Self, ExcitationError> {
        if samples.len() < 2 * max_order as usize + 1 {
            return Err(ExcitationError::Profile(format!(
                "{} samples cannot resolve {} harmonics (need at least {})",
                samples.len(),
                max_order,
                2 * max_order + 1
            )));
        }
        let mut pts: Vec<(f64, f64)> = samples
            .iter()
            .map(|&(a, r)| (a.rem_euclid(2.0 * PI), r))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Periodic linear interpolation: pad with the neighbours across 0 and 2 pi.
        let (first, last) = (pts[0], pts[pts.len() - 1]);
        pts.insert(0, (last.0 - 2.0 * PI, last.1));
        pts.push((first.0 + 2.0 * PI, first.1));
        let value_at = |theta: f64| {
            let i = pts
                .partition_point(|p| p.0 <= theta)
                .clamp(1, pts.len() - 1);
            let (a, b) = (pts[i - 1], pts[i]);
            let span = b.0 - a.0;
            if span <= 0.0 {
                a.1
            } else {
                a.1 + (b.1 - a.1) * (theta - a.0) / span
            }
        };
        let n = 4096;
        let grid: Vec<f64> = (0..n)
            .map(|k| value_at(2.0 * PI * k as f64 / n as f64))
            .collect();
        let mut harmonics = Vec::new();
        for order in 1..=max_order {
            let (mut c, mut s) = (0.0, 0.0);
            for (k, v) in grid.iter().enumerate() {
                let th = 2.0 * PI * k as f64 / n as f64 * order as f64;
                c += v * th.cos();
                s += v * th.sin();
            }
            let (c, s) = (2.0 * c / n as f64, 2.0 * s / n as f64);
            // a cos(n t + phi) = a cos(phi) cos(n t) - a sin(phi) sin(n t)
            harmonics.push(Harmonic {
                order,
                amplitude: c.hypot(s),
                phase: (-s).atan2(c),
            });
        }
        Self::new(harmonics)
    }

    /// Parses a profile CSV: one `angle_rad, deviation_m` pair per line; a header line and
    /// lines starting with '#' are skipped.
    pub fn parse_profile_csv(text: &str) -> Result<Vec<(f64, f64)>, ExcitationError> {
        let mut out = Vec::new();
        let mut first_content = true;
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            let is_first = std::mem::replace(&mut first_content, false);
            let fields: Vec<&str> = t.split(',').map(str::trim).collect();
            if fields.len() != 2 {
                return Err(ExcitationError::Csv {
                    line: i + 1,
                    reason: format!(
                        "expected 2 fields (angle_rad, deviation_m), found {}",
                        fields.len()
                    ),
                });
            }
            match (fields[0].parse::<f64>(), fields[1].parse::<f64>()) {
                (Ok(a), Ok(r)) if a.is_finite() && r.is_finite() => out.push((a, r)),
                (Ok(_), Ok(_)) => {
                    return Err(ExcitationError::Csv {
                        line: i + 1,
                        reason: "values must be finite".into(),
                    })
                }
                _ if is_first => continue, // header
                _ => {
                    return Err(ExcitationError::Csv {
                        line: i + 1,
                        reason: format!("cannot read numbers from '{t}'"),
                    })
                }
            }
        }
        Ok(out)
    }
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_harmonics_are_refused_with_the_field() {
        for (h, key) in [
            (
                Harmonic {
                    order: 0,
                    amplitude: 1e-4,
                    phase: 0.0,
                },
                "order",
            ),
            (
                Harmonic {
                    order: 3,
                    amplitude: -1e-4,
                    phase: 0.0,
                },
                "amplitude",
            ),
            (
                Harmonic {
                    order: 3,
                    amplitude: f64::NAN,
                    phase: 0.0,
                },
                "amplitude",
            ),
            (
                Harmonic {
                    order: 3,
                    amplitude: 1e-4,
                    phase: f64::INFINITY,
                },
                "phase",
            ),
        ] {
            let err = Excitation::new(vec![h]).unwrap_err().to_string();
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn profile_decomposition_recovers_harmonics() {
        let truth = Excitation::new(vec![
            Harmonic {
                order: 1,
                amplitude: 50e-6,
                phase: 0.3,
            },
            Harmonic {
                order: 3,
                amplitude: 100e-6,
                phase: -1.0,
            },
            Harmonic {
                order: 7,
                amplitude: 10e-6,
                phase: 2.0,
            },
        ])
        .unwrap();
        // 720 samples in scrambled order, as a measurement file might have them.
        let samples: Vec<(f64, f64)> = (0..720)
            .map(|k| {
                let a = 2.0 * PI * ((k * 7) % 720) as f64 / 720.0;
                (a, truth.radius_deviation(a))
            })
            .collect();
        let fit = Excitation::from_profile(&samples, 10).unwrap();
        for h in &truth.harmonics {
            let f = fit.harmonics[h.order as usize - 1];
            assert!(
                (f.amplitude - h.amplitude).abs() < 1e-3 * h.amplitude,
                "{f:?} vs {h:?}"
            );
            let dphi = (f.phase - h.phase + PI).rem_euclid(2.0 * PI) - PI;
            assert!(dphi.abs() < 2e-3, "{f:?} vs {h:?}");
        }
        assert!(fit.harmonics[1].amplitude < 1e-8);
        assert_eq!(truth.fundamental_order(), Some(1));
    }

    #[test]
    fn csv_errors_name_the_line() {
        let err = Excitation::parse_profile_csv("angle,dev\n0.0,1e-5\n0.1;2e-5\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 3"), "{err}");
        let ok =
            Excitation::parse_profile_csv("# measured\nangle_rad,deviation_m\n0,1e-5\n1,2e-5\n")
                .unwrap();
        assert_eq!(ok.len(), 2);
    }
}
