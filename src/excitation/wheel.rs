//! The wheel's out-of-roundness as a function of its rolled arc s (s = 0 at the contact point
//! at t = 0, growing in the rolling direction): harmonics (eq 17, generalised), wheel flats
//! and measured profiles, all combinable.
//!
//! Sign: the paper writes the deflection as `z - w - Delta r` with Delta r the "wheel/rail
//! relative displacement"; we use the radius deviation itself, which *adds* to the deflection
//! (a larger radius presses the wheel into the rail): `z_delta = z - w + (r - R_0)`, i.e.
//! Delta r = -(r - R_0). For a single harmonic the two differ by a phase of pi only.
//!
//! ## Flats (Nielsen & Igeland, J. Sound Vib. 187 (1995) 825-839)
//! - *rounded* (worn) flat of length L and depth D starting at arc S:
//!   `r - R0 = -(D/2) (1 - cos(2 pi u / L))`, `0 <= u < L`, `u = (s - S) mod 2 pi R0`;
//! - *new* (sharp-edged) flat, a chord of length L with depth (sagitta)
//!   `D = R0 - sqrt(R0^2 - L^2/4)`: a rigid wheel rolling over it pivots on the flat's leading
//!   edge, then on its trailing edge, so its centre drops by
//!   `R0 - sqrt(R0^2 - min(u, L - u)^2)` (~ min(u, L-u)^2 / 2 R0), not by the chord's radius
//!   deviation at the nominal contact point (which would be ~ D - (u - L/2)^2 / 2 R0, a
//!   different shape with the same depth). The input is that centre drop; the small difference
//!   between the chord L and the arc it replaces (R0 theta^3 / 3: 25 um for a 50 mm flat) is
//!   neglected, as in the published models.
//!
//! The radius deviation at the contact point is used for everything else (the paper's eq 17
//! neglects the offset between contact point and wheel centre).

use super::{check_finite_range, ExcitationError};
use crate::range::{check_range, OutOfRange};
use std::f64::consts::PI;

/// Highest harmonic order and largest harmonic amplitude [m] of the wheel's out-of-roundness
/// (the config's harmonics and the node's `defect` limits alike).
pub const MAX_HARMONIC_ORDER: u32 = 100;
pub const MAX_HARMONIC_AMPLITUDE: f64 = 5e-3;

/// Validates one harmonic of the out-of-roundness (order 1 ..= [`MAX_HARMONIC_ORDER`],
/// amplitude 0 ..= [`MAX_HARMONIC_AMPLITUDE`], phase within +-1000 rad), naming `key`.
pub fn check_harmonic(key: &str, order: u32, amplitude: f64, phase: f64) -> Result<(), OutOfRange> {
    check_range(
        &format!("{key}.order"),
        order as f64,
        1.0,
        MAX_HARMONIC_ORDER as f64,
    )?;
    check_range(
        &format!("{key}.amplitude"),
        amplitude,
        0.0,
        MAX_HARMONIC_AMPLITUDE,
    )?;
    check_range(&format!("{key}.phase"), phase, -1e3, 1e3)
}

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

/// Shape of a wheel flat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlatShape {
    /// Worn flat: a cosine dip of the radius.
    Rounded,
    /// Sharp-edged flat: a chord, the wheel pivoting on its edges.
    New,
}

/// A wheel flat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flat {
    /// Length L along the tread [m] (the chord of a new flat).
    pub length: f64,
    /// Depth D [m] (for a new flat: the chord's sagitta).
    pub depth: f64,
    /// Rolled arc S at which the flat begins [m], in [0, circumference).
    pub start: f64,
    pub shape: FlatShape,
}

/// Greatest depth of a rounded flat [m] (published studies use 0.1-2 mm).
pub const MAX_FLAT_DEPTH: f64 = 5e-3;
/// Relative tolerance on a new flat's given depth against its chord's sagitta.
pub const NEW_FLAT_DEPTH_TOLERANCE: f64 = 0.05;

/// Depth of a chord of length `length` on a wheel of radius `radius` [m].
pub fn sagitta(radius: f64, length: f64) -> f64 {
    radius - (radius * radius - 0.25 * length * length).max(0.0).sqrt()
}

impl Flat {
    /// Radius deviation (rounded) or wheel-centre drop (new, negative) at `u` metres into the
    /// flat, 0 <= u < L.
    fn deviation(&self, u: f64, radius: f64) -> f64 {
        match self.shape {
            FlatShape::Rounded => -0.5 * self.depth * (1.0 - (2.0 * PI * u / self.length).cos()),
            FlatShape::New => {
                let e = u.min(self.length - u);
                -(radius - (radius * radius - e * e).sqrt())
            }
        }
    }

    /// The flat's deviation at rolled arc `s` on a wheel of `circumference`: zero outside it.
    fn deviation_at(&self, s: f64, circumference: f64, radius: f64) -> f64 {
        // `wrap`, not `rem_euclid` (a software fmod loop per table point).
        let u = crate::wrap::wrap(s - self.start, circumference);
        if u < self.length {
            self.deviation(u, radius)
        } else {
            0.0
        }
    }

    /// Checks the flat on a wheel of radius `radius`, naming the field `key`.
    fn check(&self, key: &str, radius: f64) -> Result<(), ExcitationError> {
        let circumference = 2.0 * PI * radius;
        let max_length = match self.shape {
            FlatShape::Rounded => 0.5 * circumference,
            FlatShape::New => radius,
        };
        check_finite_range(&format!("{key}.length"), self.length, 1e-4, max_length, "m")?;
        check_finite_range(&format!("{key}.start"), self.start, 0.0, circumference, "m")?;
        if self.start >= circumference {
            return Err(ExcitationError::OutOfRange {
                key: format!("{key}.start"),
                value: self.start.to_string(),
                range: format!("[0, {circumference}) m (the circumference)"),
            });
        }
        match self.shape {
            FlatShape::Rounded => check_finite_range(
                &format!("{key}.depth"),
                self.depth,
                1e-7,
                MAX_FLAT_DEPTH.min(0.5 * self.length),
                "m",
            ),
            FlatShape::New => {
                let d = sagitta(radius, self.length);
                if (self.depth - d).abs() <= NEW_FLAT_DEPTH_TOLERANCE * d {
                    Ok(())
                } else {
                    Err(ExcitationError::OutOfRange {
                        key: format!("{key}.depth"),
                        value: self.depth.to_string(),
                        range: format!(
                            "{d:.4e} m +- 5 %, the sagitta of a {} m chord on a wheel of radius \
                             {radius} m (give 0 to have it computed)",
                            self.length
                        ),
                    })
                }
            }
        }
    }
}

/// Everything that makes a wheel out of round.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WheelDefects {
    pub harmonics: Vec<Harmonic>,
    pub flats: Vec<Flat>,
    /// A measured profile: (angle [rad], r - R0 [m]) over one revolution, interpolated
    /// linearly in angle (periodic).
    pub measured: Option<Vec<(f64, f64)>>,
}

/// Finest spacing of the wheel's profile table along the tread [m].
pub const WHEEL_TABLE_SPACING: f64 = 0.25e-3;
/// Most samples of a wheel's profile table.
const MAX_WHEEL_TABLE: usize = 1 << 20;

impl WheelDefects {
    /// A wheel with harmonics only, validated.
    pub fn harmonics(harmonics: Vec<Harmonic>) -> Result<Self, ExcitationError> {
        let w = Self {
            harmonics,
            ..Default::default()
        };
        for (i, h) in w.harmonics.iter().enumerate() {
            check_harmonic(&format!("harmonics[{i}]"), h.order, h.amplitude, h.phase)?;
        }
        Ok(w)
    }

    /// Checks every part on a wheel of radius `radius` [m]; the flats' keys are `{key}[i]`.
    pub fn validate(&self, radius: f64, key: &str) -> Result<(), ExcitationError> {
        for (i, h) in self.harmonics.iter().enumerate() {
            check_harmonic(&format!("harmonics[{i}]"), h.order, h.amplitude, h.phase)?;
        }
        for (i, f) in self.flats.iter().enumerate() {
            f.check(&format!("{key}[{i}]"), radius)?;
        }
        if let Some(m) = &self.measured {
            if m.len() < 2 {
                return Err(ExcitationError::Profile(format!(
                    "a measured wheel profile needs at least 2 samples, found {}",
                    m.len()
                )));
            }
        }
        Ok(())
    }

    /// True for a perfectly round wheel.
    pub fn is_round(&self) -> bool {
        self.harmonics.iter().all(|h| h.amplitude == 0.0)
            && self.flats.is_empty()
            && self.measured.is_none()
    }

    /// The wheel repeats itself every 2 pi / n radians: n is the greatest common divisor of
    /// the harmonic orders with a non-zero amplitude, 1 with a flat or a measured profile;
    /// None for a round wheel.
    pub fn fundamental_order(&self) -> Option<u32> {
        if !self.flats.is_empty() || self.measured.is_some() {
            return Some(1);
        }
        self.harmonics
            .iter()
            .filter(|h| h.amplitude > 0.0)
            .map(|h| h.order)
            .reduce(gcd)
    }

    /// The radius deviation (the new flats' centre drop) over one revolution of a wheel of
    /// radius `radius`, as a periodic table of the rolled arc [m].
    pub fn table(&self, radius: f64) -> super::SampledProfile {
        let (n, spacing) = self.table_grid(radius);
        let circumference = 2.0 * PI * radius;
        let measured = self.measured.as_deref().map(periodic_interpolation);
        super::SampledProfile::sample(0.0, spacing, n, true, |s| {
            let theta = s / radius;
            let mut r: f64 = self
                .harmonics
                .iter()
                .map(|h| h.amplitude * (h.order as f64 * theta + h.phase).cos())
                .sum();
            if let Some(m) = &measured {
                r += m(theta);
            }
            for f in &self.flats {
                r += f.deviation_at(s, circumference, radius);
            }
            r
        })
    }

    /// [`Self::table`] through a contact filter: `weights_on(spacing)` gives its symmetric
    /// weights (odd length, summing to 1) on the table's spacing. Equal to
    /// `table(radius).filtered(weights)` to rounding, at a fraction of its cost: a harmonic
    /// passes a symmetric filter as itself times the filter's response at its order (the
    /// table's cosines then come from a rotating phasor), and a flat is convolved only where
    /// the filter's window meets it (its outputs there with the bits of `filtered`). A
    /// measured profile is convolved everywhere.
    pub fn filtered_table(
        &self,
        radius: f64,
        weights_on: impl FnOnce(f64) -> Vec<f64>,
    ) -> super::SampledProfile {
        let (n, spacing) = self.table_grid(radius);
        let weights = weights_on(spacing);
        let local = Self {
            harmonics: Vec::new(),
            ..self.clone()
        };
        let mut table = if self.measured.is_some() {
            local.table(radius).filtered(&weights)
        } else {
            let circumference = 2.0 * PI * radius;
            let mut values = vec![0.0; n];
            for f in &self.flats {
                // The samples within the flat: from the one before its start to the one
                // after its end, around the revolution.
                let first = (f.start / spacing).floor() as usize + n - 1;
                let within = (f.length / spacing).ceil() as usize + 3;
                for i in (first..first + within.min(n)).map(|i| i % n) {
                    values[i] += f.deviation_at(i as f64 * spacing, circumference, radius);
                }
            }
            super::SampledProfile {
                origin: 0.0,
                spacing,
                values: super::profile::convolve_periodic_sparse(&values, &weights),
                periodic: true,
            }
        };
        for h in self.harmonics.iter().filter(|h| h.amplitude != 0.0) {
            let step = h.order as f64 * spacing / radius;
            let response = super::profile::filter_response(&weights, step);
            add_cosine(&mut table.values, h.amplitude * response, step, h.phase);
        }
        table
    }

    /// Samples and spacing [m] of the wheel's table: [`WHEEL_TABLE_SPACING`] or finer (a
    /// measured profile's own spacing), within 16 ..= [`MAX_WHEEL_TABLE`] samples.
    fn table_grid(&self, radius: f64) -> (usize, f64) {
        let circumference = 2.0 * PI * radius;
        let finest = self.measured.as_ref().map_or(WHEEL_TABLE_SPACING, |m| {
            (circumference / m.len() as f64).min(WHEEL_TABLE_SPACING)
        });
        let n = ((circumference / finest).ceil() as usize).clamp(16, MAX_WHEEL_TABLE);
        (n, circumference / n as f64)
    }

    /// Parses a profile CSV: one `angle_rad, deviation_m` pair per line; a header line and
    /// lines starting with '#' are skipped.
    pub fn parse_profile_csv(text: &str) -> Result<Vec<(f64, f64)>, ExcitationError> {
        let samples = super::parse_two_columns(text, "angle_rad, deviation_m")?;
        if samples.len() < 2 {
            return Err(ExcitationError::Profile(format!(
                "a wheel profile needs at least 2 samples, found {}",
                samples.len()
            )));
        }
        Ok(samples)
    }
}

/// Periodic linear interpolation in angle of (angle, value) samples in any order.
fn periodic_interpolation(samples: &[(f64, f64)]) -> impl Fn(f64) -> f64 {
    let mut pts: Vec<(f64, f64)> = samples
        .iter()
        .map(|&(a, r)| (a.rem_euclid(2.0 * PI), r))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (first, last) = (pts[0], pts[pts.len() - 1]);
    pts.insert(0, (last.0 - 2.0 * PI, last.1));
    pts.push((first.0 + 2.0 * PI, first.1));
    move |theta: f64| {
        let theta = theta.rem_euclid(2.0 * PI);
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
    }
}

pub(crate) fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// `values[i] += amplitude cos(step i + phase)`: a phasor rotated by `step` per sample, set
/// to its exact value every 64 samples (its rounding grows over at most 64 products).
fn add_cosine(values: &mut [f64], amplitude: f64, step: f64, phase: f64) {
    const RESEED: usize = 64;
    let (sin_step, cos_step) = step.sin_cos();
    for (block, chunk) in values.chunks_mut(RESEED).enumerate() {
        let (mut sin, mut cos) = (step * (block * RESEED) as f64 + phase).sin_cos();
        for v in chunk {
            *v += amplitude * cos;
            (sin, cos) = (
                sin * cos_step + cos * sin_step,
                cos * cos_step - sin * sin_step,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 0.45836624;

    #[test]
    fn invalid_harmonics_are_refused_with_the_field() {
        for (h, key) in [
            ((0, 1e-4, 0.0), "order"),
            ((3, -1e-4, 0.0), "amplitude"),
            ((3, f64::NAN, 0.0), "amplitude"),
            ((3, 1e-4, f64::INFINITY), "phase"),
        ] {
            let err = WheelDefects::harmonics(vec![Harmonic {
                order: h.0,
                amplitude: h.1,
                phase: h.2,
            }])
            .unwrap_err()
            .to_string();
            assert!(err.contains(key), "{err}");
        }
    }

    /// The filtered table equals the table through the filter: with the same bits for flats
    /// (one across the revolution's start, one new, and a filter wider than the table's
    /// smallest stretch), to 1e-14 of the amplitudes with harmonics (the filter's response
    /// and a rotating phasor instead of a convolution of cosines) and a measured profile.
    #[test]
    fn filtered_table_equals_the_table_through_the_filter() {
        let circumference = 2.0 * PI * R;
        let flats = vec![
            Flat {
                length: 0.05,
                depth: 1e-3,
                start: circumference - 0.02,
                shape: FlatShape::Rounded,
            },
            Flat {
                length: 0.04,
                depth: sagitta(R, 0.04),
                start: 1.3,
                shape: FlatShape::New,
            },
        ];
        let harmonics = vec![
            Harmonic {
                order: 3,
                amplitude: 0.1e-3,
                phase: 0.3,
            },
            Harmonic {
                order: 20,
                amplitude: 0.01e-3,
                phase: -1.0,
            },
        ];
        let measured: Vec<(f64, f64)> = (0..500)
            .map(|k| {
                let a = 2.0 * PI * k as f64 / 500.0;
                (a, 1e-5 * (7.0 * a).sin())
            })
            .collect();
        let filter = crate::contact::ContactFilter::Hertz { half_length: 6e-3 };
        let cases = [
            (flats.clone(), Vec::new(), None),
            (Vec::new(), harmonics.clone(), None),
            (flats.clone(), harmonics.clone(), None),
            (flats, harmonics, Some(measured)),
        ];
        for (flats, harmonics, measured) in cases {
            let w = WheelDefects {
                harmonics,
                flats,
                measured,
            };
            let raw = w.table(R);
            let weights = filter.weights(raw.spacing);
            assert!(weights.len() > 40, "{} weights", weights.len());
            let through = raw.filtered(&weights);
            let got = w.filtered_table(R, |spacing| filter.weights(spacing));
            assert_eq!((got.spacing, got.origin), (through.spacing, through.origin));
            if w.harmonics.is_empty() && w.measured.is_none() {
                let bits = |t: &crate::excitation::SampledProfile| -> Vec<u64> {
                    t.values.iter().map(|v| (v + 0.0).to_bits()).collect()
                };
                assert_eq!(bits(&got), bits(&through));
                continue;
            }
            let worst = got
                .values
                .iter()
                .zip(&through.values)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-14 * 1e-3, "{worst:e}");
        }
    }

    /// Rounded flat: the table holds the cosine dip of the definition at its place.
    #[test]
    fn rounded_flat_is_the_cosine_dip() {
        let flat = Flat {
            length: 0.05,
            depth: 1e-3,
            start: 0.1,
            shape: FlatShape::Rounded,
        };
        let w = WheelDefects {
            flats: vec![flat],
            ..Default::default()
        };
        let t = w.table(R);
        // Linear interpolation on the 0.25 mm table: error <= h^2/8 max|r''| = 6e-8 m.
        let tol = (0.25e-3f64).powi(2) / 8.0 * 0.5e-3 * (2.0 * PI / 0.05f64).powi(2);
        assert!(
            (t.value_at(0.125) + 1e-3).abs() < tol,
            "deepest in the middle"
        );
        assert_eq!(t.value_at(0.09), 0.0);
        assert!((t.value_at(0.1 + 0.0125) + 0.5e-3).abs() < tol);
        // Whole revolutions later it is back.
        assert!((t.value_at(0.125 + 2.0 * 2.0 * PI * R) + 1e-3).abs() < tol);
    }

    /// New flat: depth = sagitta (0.68 mm for 50 mm on R = 0.458 m); the centre drop is the
    /// pivot over the edges, ~ u^2 / 2R near an edge.
    #[test]
    fn new_flat_pivots_on_its_edges() {
        let d = sagitta(R, 0.05);
        assert!((d - 0.682e-3).abs() < 0.005e-3, "{d}");
        let flat = Flat {
            length: 0.05,
            depth: d,
            start: 0.0,
            shape: FlatShape::New,
        };
        assert_eq!(flat.deviation(0.0, R), 0.0);
        assert!((flat.deviation(0.025, R) + d).abs() < 1e-12);
        let u = 0.01;
        assert!((flat.deviation(u, R) + u * u / (2.0 * R)).abs() < 1e-3 * u * u / (2.0 * R));
        let bad = Flat {
            depth: 2.0 * d,
            ..flat
        };
        let err = bad.check("flats[0]", R).unwrap_err().to_string();
        assert!(err.contains("flats[0].depth"), "{err}");
        assert!(err.contains("6.8"), "{err}");
    }

    #[test]
    fn impossible_flats_are_refused_by_field() {
        let ok = Flat {
            length: 0.05,
            depth: 1e-3,
            start: 0.0,
            shape: FlatShape::Rounded,
        };
        for (f, want) in [
            (Flat { length: 3.0, ..ok }, "flats[0].length"),
            (Flat { depth: -1e-3, ..ok }, "flats[0].depth"),
            (Flat { depth: 0.03, ..ok }, "flats[0].depth"),
            (Flat { start: 5.0, ..ok }, "flats[0].start"),
            (
                Flat {
                    start: f64::NAN,
                    ..ok
                },
                "flats[0].start = NaN",
            ),
        ] {
            let e = WheelDefects {
                flats: vec![f],
                ..Default::default()
            }
            .validate(R, "flats")
            .unwrap_err()
            .to_string();
            assert!(e.contains(want), "{e} should name {want}");
        }
    }

    /// A measured profile is interpolated in angle, not truncated: a 1 mm wide notch survives.
    #[test]
    fn measured_profile_keeps_fine_detail() {
        let n = 20_000;
        let samples: Vec<(f64, f64)> = (0..n)
            .map(|k| {
                let a = 2.0 * PI * ((k * 7) % n) as f64 / n as f64;
                let s = a * R;
                (
                    a,
                    if (s - 1.0).abs() < 0.5e-3 {
                        -50e-6
                    } else {
                        0.0
                    },
                )
            })
            .collect();
        let w = WheelDefects {
            measured: Some(samples),
            ..Default::default()
        };
        let t = w.table(R);
        assert!((t.value_at(1.0) + 50e-6).abs() < 1e-9);
        assert_eq!(t.value_at(1.002), 0.0);
        assert_eq!(w.fundamental_order(), Some(1));
    }

    #[test]
    fn csv_errors_name_the_line() {
        let err = WheelDefects::parse_profile_csv("angle,dev\n0.0,1e-5\n0.1;2e-5\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 3"), "{err}");
        let ok =
            WheelDefects::parse_profile_csv("# measured\nangle_rad,deviation_m\n0,1e-5\n1,2e-5\n")
                .unwrap();
        assert_eq!(ok.len(), 2);
    }
}
