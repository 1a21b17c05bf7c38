//! The rail's surface irregularity eta(x) along the track (x = 0 at the leading wheel's
//! contact point at t = 0, above a support; positive = a bump), added to the contact
//! compression like the wheel's radius deviation. Sources, all summed:
//! - a measured profile (CSV `position_m,height_m`), linear interpolation, zero outside its
//!   samples or repeated periodically;
//! - random roughness realised from published spectra ([`super::roughness`]);
//! - discrete defects at given positions (dipped joints, welds, squats, bumps).

use super::roughness::RoughnessSpec;
use super::{check_finite_range, ExcitationError, SampledProfile};
use crate::contact::ContactFilter;

/// What a discrete rail defect is; each has a shape of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RailDefectKind {
    /// Dipped joint: a V-shaped dip `-D (1 - |2u/L - 1|)` (the straight rail ends sloping
    /// towards the joint gap; Jenkins et al., Railway Engineering Journal 3 (1974)).
    Joint,
    /// Dipped weld: a cosine dip `-(D/2)(1 - cos(2 pi u / L))`, 0.2-1 m long.
    Weld,
    /// Squat: a short cosine dip (a few centimetres), the shape used for squats in
    /// published impact studies.
    Squat,
    /// A bump of height D: `+(D/2)(1 - cos(2 pi u / L))`.
    Bump,
}

impl RailDefectKind {
    pub fn name(self) -> &'static str {
        match self {
            RailDefectKind::Joint => "joint",
            RailDefectKind::Weld => "weld",
            RailDefectKind::Squat => "squat",
            RailDefectKind::Bump => "bump",
        }
    }
}

/// A discrete defect of the rail surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RailDefect {
    pub kind: RailDefectKind,
    /// Where it begins along the track [m].
    pub position: f64,
    /// Depth of the dip (height of a bump) [m], > 0.
    pub depth: f64,
    /// Length along the track [m].
    pub length: f64,
}

/// Deepest discrete rail defect accepted [m].
pub const MAX_RAIL_DEFECT_DEPTH: f64 = 0.01;

impl RailDefect {
    /// Height of the rail surface at `u` metres into the defect, 0 <= u <= L.
    pub fn height(&self, u: f64) -> f64 {
        let cosine =
            0.5 * self.depth * (1.0 - (2.0 * std::f64::consts::PI * u / self.length).cos());
        match self.kind {
            RailDefectKind::Joint => -self.depth * (1.0 - (2.0 * u / self.length - 1.0).abs()),
            RailDefectKind::Weld | RailDefectKind::Squat => -cosine,
            RailDefectKind::Bump => cosine,
        }
    }

    fn check(&self, key: &str) -> Result<(), ExcitationError> {
        check_finite_range(&format!("{key}.position"), self.position, -1e7, 1e7, "m")?;
        check_finite_range(
            &format!("{key}.depth"),
            self.depth,
            1e-7,
            MAX_RAIL_DEFECT_DEPTH,
            "m",
        )?;
        check_finite_range(&format!("{key}.length"), self.length, 1e-3, 10.0, "m")
    }

    /// The defect as a table of its own [m].
    fn table(&self, spacing: f64) -> SampledProfile {
        let n = (self.length / spacing).ceil() as usize;
        let step = self.length / n as f64;
        SampledProfile::sample(self.position, step, n + 1, false, |x| {
            self.height((x - self.position).clamp(0.0, self.length))
        })
    }
}

/// A measured rail profile.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredRail {
    /// (position [m], height [m]), strictly increasing in position.
    pub samples: Vec<(f64, f64)>,
    /// Repeat the profile with the period of its extent (last - first position).
    pub periodic: bool,
}

/// Everything on the rail's surface.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RailIrregularity {
    pub measured: Option<MeasuredRail>,
    pub roughness: Vec<RoughnessSpec>,
    pub defects: Vec<RailDefect>,
}

/// Spacing of the rail's tables [m] (resolves the 3.15 mm band of the roughness spectra
/// with linear interpolation to 0.2 dB).
pub const RAIL_TABLE_SPACING: f64 = 0.25e-3;
/// Most samples of a measured rail profile's table (2 km at 0.25 mm); longer profiles are
/// tabulated more coarsely.
const MAX_MEASURED_TABLE: usize = 1 << 23;

/// The rail irregularity as tables, ready for lookups along the track.
#[derive(Debug, Clone, PartialEq)]
pub struct RailTables {
    /// Profiles defined everywhere (measured, roughness), summed; their heights rounded to
    /// single precision ([`SampledProfile::rounded_to_f32`]: a relative 6e-8 of each, far
    /// below what a survey or a spectrum knows), so that the step loop streams half the
    /// memory (a roughness realisation: 4 MB instead of 8, read a new cache line every
    /// few steps).
    pub continuous: Vec<SampledProfile>,
    /// Each discrete defect's table, sorted by start.
    pub discrete: Vec<SampledProfile>,
}

impl RailIrregularity {
    pub fn is_empty(&self) -> bool {
        self.measured.is_none() && self.roughness.is_empty() && self.defects.is_empty()
    }

    /// Checks every part; the keys in errors are `{defects_key}[i]` and
    /// `{roughness_key}[i]`, as the input names them.
    pub fn validate(&self, defects_key: &str, roughness_key: &str) -> Result<(), ExcitationError> {
        for (i, d) in self.defects.iter().enumerate() {
            d.check(&format!("{defects_key}[{i}]"))?;
        }
        for (i, r) in self.roughness.iter().enumerate() {
            r.validate(&format!("{roughness_key}[{i}]"))?;
        }
        if let Some(m) = &self.measured {
            check_measured(&m.samples)?;
        }
        Ok(())
    }

    /// Refuses defects that the contact point never reaches between `from` and `to` [m].
    pub fn check_within(&self, from: f64, to: f64, key: &str) -> Result<(), ExcitationError> {
        for (i, d) in self.defects.iter().enumerate() {
            if d.position + d.length < from || d.position > to {
                return Err(ExcitationError::OutOfRange {
                    key: format!("{key}[{i}].position"),
                    value: d.position.to_string(),
                    range: format!(
                        "[{from:.3}, {to:.3}] m: the track the wheels run over in this run"
                    ),
                });
            }
        }
        Ok(())
    }

    /// The tables as the contact sees them, through `filter` (defects sorted by position);
    /// `defect_order[k]` is the index in `self.defects` of the k-th table.
    pub fn tables(&self, filter: &ContactFilter) -> (RailTables, Vec<usize>) {
        let through = |t: SampledProfile| t.filtered(&filter.weights(t.spacing));
        let mut continuous = Vec::new();
        if let Some(m) = &self.measured {
            continuous.push(through(measured_table(m)).rounded_to_f32());
        }
        if !self.roughness.is_empty() {
            let weights = filter.weights(super::roughness::REALISATION_SPACING);
            continuous.push(super::roughness::realise(&self.roughness, &weights).rounded_to_f32());
        }
        let mut order: Vec<usize> = (0..self.defects.len()).collect();
        order.sort_by(|&a, &b| {
            self.defects[a]
                .position
                .total_cmp(&self.defects[b].position)
        });
        let discrete = order
            .iter()
            .map(|&i| through(self.defects[i].table(RAIL_TABLE_SPACING)))
            .collect();
        (
            RailTables {
                continuous,
                discrete,
            },
            order,
        )
    }

    /// Parses a rail profile CSV: a header line, then `position_m,height_m` per line,
    /// positions strictly increasing; lines starting with '#' are skipped.
    pub fn parse_profile_csv(text: &str) -> Result<Vec<(f64, f64)>, ExcitationError> {
        let samples = super::parse_two_columns(text, "position_m, height_m")?;
        check_measured(&samples)?;
        Ok(samples)
    }
}

fn check_measured(samples: &[(f64, f64)]) -> Result<(), ExcitationError> {
    if samples.len() < 2 {
        return Err(ExcitationError::Profile(format!(
            "a rail profile needs at least 2 samples, found {}",
            samples.len()
        )));
    }
    for (i, w) in samples.windows(2).enumerate() {
        if w[1].0 <= w[0].0 {
            return Err(ExcitationError::Profile(format!(
                "rail profile: positions must increase strictly; sample {} ({} m) follows {} m",
                i + 2,
                w[1].0,
                w[0].0
            )));
        }
    }
    Ok(())
}

fn measured_table(m: &MeasuredRail) -> SampledProfile {
    let (first, last) = (m.samples[0].0, m.samples[m.samples.len() - 1].0);
    let extent = last - first;
    let n = ((extent / RAIL_TABLE_SPACING).ceil() as usize).clamp(2, MAX_MEASURED_TABLE);
    let at = |x: f64| {
        let i = m
            .samples
            .partition_point(|p| p.0 <= x)
            .clamp(1, m.samples.len() - 1);
        let (a, b) = (m.samples[i - 1], m.samples[i]);
        a.1 + (b.1 - a.1) * ((x - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
    };
    if m.periodic {
        SampledProfile::sample(first, extent / n as f64, n, true, at)
    } else {
        SampledProfile::sample(first, extent / n as f64, n + 1, false, at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defect_shapes() {
        for (kind, mid) in [
            (RailDefectKind::Joint, -1e-3),
            (RailDefectKind::Weld, -1e-3),
            (RailDefectKind::Bump, 1e-3),
        ] {
            let d = RailDefect {
                kind,
                position: 10.0,
                depth: 1e-3,
                length: 0.4,
            };
            assert!((d.height(0.2) - mid).abs() < 1e-12, "{kind:?}");
            assert!(d.height(0.0).abs() < 1e-15 && d.height(0.4).abs() < 1e-15);
        }
        let joint = RailDefect {
            kind: RailDefectKind::Joint,
            position: 0.0,
            depth: 1e-3,
            length: 0.4,
        };
        assert!((joint.height(0.1) + 0.5e-3).abs() < 1e-12, "V-shaped");
    }

    #[test]
    fn csv_errors_name_the_problem() {
        for (text, want) in [
            ("position_m,height_m\n0,0\n1,nan\n", "line 3"),
            ("position_m,height_m\n0,0\n0,1e-4\n", "increase strictly"),
            ("position_m,height_m\n", "at least 2 samples"),
            ("position_m,height_m\n1,0\n0.5,0\n", "sample 2"),
        ] {
            let e = RailIrregularity::parse_profile_csv(text)
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{e} should contain {want}");
        }
        let ok =
            RailIrregularity::parse_profile_csv("position_m,height_m\n0,0\n1,1e-4\n2,0\n").unwrap();
        let t = measured_table(&MeasuredRail {
            samples: ok,
            periodic: false,
        });
        assert!((t.value_at(0.5) - 0.5e-4).abs() < 1e-12);
        assert_eq!(t.value_at(2.5), 0.0);
    }
}
