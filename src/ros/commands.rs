//! Validation of the node's inputs (`speed_cmd`, `defect`): a refused command names the field,
//! the value and the allowed range; the simulation keeps its last valid value.

use super::msgs::{PolygonalDefect, RailIrregularity as RailMsg, WheelDefect};
use crate::config::NodeLimits;
use crate::excitation::{
    Flat, FlatShape, Harmonic, MeasuredRail, RailDefect, RailDefectKind, RailIrregularity,
    RoughnessSpec, Spectrum,
};

/// Why an input was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error("{field} = {value} is out of range: allowed {range}")]
    OutOfRange {
        field: String,
        value: String,
        range: String,
    },
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
}

fn out_of_range(field: impl Into<String>, value: impl ToString, range: String) -> InputError {
    InputError::OutOfRange {
        field: field.into(),
        value: value.to_string(),
        range,
    }
}

/// A target speed [m/s] within [0, max_speed].
pub fn check_speed(speed: f64, limits: &NodeLimits) -> Result<f64, InputError> {
    if speed.is_finite() && (0.0..=limits.max_speed).contains(&speed) {
        Ok(speed)
    } else {
        Err(out_of_range(
            "speed_cmd.data",
            speed,
            format!("[0, {}] m/s", limits.max_speed),
        ))
    }
}

/// A valid defect: the wheel's harmonics and, if given (non-zero), a new rolling radius [m].
#[derive(Debug, Clone, PartialEq)]
pub struct Defect {
    pub harmonics: Vec<Harmonic>,
    pub wheel_radius: Option<f64>,
}

/// Checks a defect message against the limits.
pub fn check_defect(msg: &PolygonalDefect, limits: &NodeLimits) -> Result<Defect, InputError> {
    let n = msg.orders.len();
    if n == 0 {
        return Err(InputError::Invalid {
            field: "defect.orders".into(),
            reason: "is empty: give at least one harmonic (amplitude 0 for a round wheel)".into(),
        });
    }
    if msg.amplitudes.len() != n || msg.phases.len() != n {
        return Err(InputError::Invalid {
            field: "defect".into(),
            reason: format!(
                "orders, amplitudes and phases must have the same length, got {}, {} and {}",
                n,
                msg.amplitudes.len(),
                msg.phases.len()
            ),
        });
    }
    if n > limits.max_harmonics as usize {
        return Err(out_of_range(
            "defect.orders (length)",
            n,
            format!("[1, {}]", limits.max_harmonics),
        ));
    }
    let mut harmonics = Vec::with_capacity(n);
    for i in 0..n {
        let (order, amplitude, phase) = (msg.orders[i], msg.amplitudes[i], msg.phases[i]);
        if order == 0 || order > limits.max_order {
            return Err(out_of_range(
                format!("defect.orders[{i}]"),
                order,
                format!("[1, {}]", limits.max_order),
            ));
        }
        if !(amplitude.is_finite() && (0.0..=limits.max_amplitude).contains(&amplitude)) {
            return Err(out_of_range(
                format!("defect.amplitudes[{i}]"),
                amplitude,
                format!("[0, {}] m", limits.max_amplitude),
            ));
        }
        if !phase.is_finite() {
            return Err(out_of_range(
                format!("defect.phases[{i}]"),
                phase,
                "finite [rad]".into(),
            ));
        }
        harmonics.push(Harmonic {
            order,
            amplitude,
            phase,
        });
    }
    let r = msg.wheel_radius;
    let wheel_radius = if r == 0.0 {
        None
    } else if r.is_finite() && (limits.min_wheel_radius..=limits.max_wheel_radius).contains(&r) {
        Some(r)
    } else {
        return Err(out_of_range(
            "defect.wheel_radius",
            r,
            format!(
                "0 (keep) or [{}, {}] m",
                limits.min_wheel_radius, limits.max_wheel_radius
            ),
        ));
    };
    crate::excitation::WheelDefects::harmonics(harmonics.clone()).map_err(|e| {
        InputError::Invalid {
            field: "defect".into(),
            reason: e.to_string(),
        }
    })?;
    Ok(Defect {
        harmonics,
        wheel_radius,
    })
}

/// Most flats, rail defects, roughness components and profile samples one message may carry.
pub const MAX_FLATS: usize = 64;
pub const MAX_RAIL_DEFECTS: usize = 100_000;
pub const MAX_ROUGHNESS: usize = 8;
pub const MAX_PROFILE_SAMPLES: usize = 1_000_000;

fn same_lengths(field: &str, lengths: &[(&str, usize)], max: usize) -> Result<usize, InputError> {
    let n = lengths[0].1;
    if lengths.iter().any(|&(_, l)| l != n) {
        let list: Vec<String> = lengths.iter().map(|(k, l)| format!("{k} {l}")).collect();
        return Err(InputError::Invalid {
            field: field.into(),
            reason: format!("arrays must have the same length, got {}", list.join(", ")),
        });
    }
    if n > max {
        return Err(out_of_range(
            format!("{} (length)", lengths[0].0),
            n,
            format!("[0, {max}]"),
        ));
    }
    Ok(n)
}

fn excitation_error(field: &str, e: crate::excitation::ExcitationError) -> InputError {
    InputError::Invalid {
        field: field.into(),
        reason: e.to_string(),
    }
}

/// The flats and measured profile of a `wheel_defect` message (no harmonics), checked on a
/// wheel of radius `radius` [m].
pub fn check_wheel_defect(
    msg: &WheelDefect,
    radius: f64,
) -> Result<crate::excitation::WheelDefects, InputError> {
    let n = same_lengths(
        "wheel_defect",
        &[
            ("wheel_defect.flat_lengths", msg.flat_lengths.len()),
            ("flat_depths", msg.flat_depths.len()),
            ("flat_starts", msg.flat_starts.len()),
            ("flat_shapes", msg.flat_shapes.len()),
        ],
        MAX_FLATS,
    )?;
    let mut flats = Vec::with_capacity(n);
    for i in 0..n {
        let shape = match msg.flat_shapes[i] {
            0 => FlatShape::Rounded,
            1 => FlatShape::New,
            other => {
                return Err(out_of_range(
                    format!("wheel_defect.flat_shapes[{i}]"),
                    other,
                    "0 (SHAPE_ROUNDED) or 1 (SHAPE_NEW)".into(),
                ))
            }
        };
        let depth = msg.flat_depths[i];
        flats.push(Flat {
            length: msg.flat_lengths[i],
            depth: if shape == FlatShape::New && depth == 0.0 {
                crate::excitation::sagitta(radius, msg.flat_lengths[i])
            } else {
                depth
            },
            start: msg.flat_starts[i],
            shape,
        });
    }
    let samples = same_lengths(
        "wheel_defect",
        &[
            ("wheel_defect.profile_angles", msg.profile_angles.len()),
            ("profile_deviations", msg.profile_deviations.len()),
        ],
        MAX_PROFILE_SAMPLES,
    )?;
    let measured = (samples > 0).then(|| {
        msg.profile_angles
            .iter()
            .copied()
            .zip(msg.profile_deviations.iter().copied())
            .collect::<Vec<_>>()
    });
    if let Some(m) = &measured {
        if let Some(i) = m
            .iter()
            .position(|(a, r)| !a.is_finite() || !r.is_finite() || r.abs() > 0.01)
        {
            return Err(out_of_range(
                format!("wheel_defect.profile_*[{i}]"),
                format!("({}, {})", m[i].0, m[i].1),
                "finite angle, |deviation| <= 0.01 m".into(),
            ));
        }
    }
    let wheel = crate::excitation::WheelDefects {
        harmonics: Vec::new(),
        flats,
        measured,
    };
    wheel
        .validate(radius, "wheel_defect.flats")
        .map_err(|e| excitation_error("wheel_defect", e))?;
    Ok(wheel)
}

/// The rail irregularity of a `rail_irregularity` message, checked.
pub fn check_rail(msg: &RailMsg) -> Result<RailIrregularity, InputError> {
    let n = same_lengths(
        "rail_irregularity",
        &[
            ("rail_irregularity.defect_kinds", msg.defect_kinds.len()),
            ("defect_positions", msg.defect_positions.len()),
            ("defect_depths", msg.defect_depths.len()),
            ("defect_lengths", msg.defect_lengths.len()),
        ],
        MAX_RAIL_DEFECTS,
    )?;
    let kinds = [
        RailDefectKind::Joint,
        RailDefectKind::Weld,
        RailDefectKind::Squat,
        RailDefectKind::Bump,
    ];
    let defects = (0..n)
        .map(|i| {
            let kind = *kinds.get(msg.defect_kinds[i] as usize).ok_or_else(|| {
                out_of_range(
                    format!("rail_irregularity.defect_kinds[{i}]"),
                    msg.defect_kinds[i],
                    "0 (joint), 1 (weld), 2 (squat) or 3 (bump)".into(),
                )
            })?;
            Ok(RailDefect {
                kind,
                position: msg.defect_positions[i],
                depth: msg.defect_depths[i],
                length: msg.defect_lengths[i],
            })
        })
        .collect::<Result<Vec<_>, InputError>>()?;
    let r = same_lengths(
        "rail_irregularity",
        &[
            (
                "rail_irregularity.roughness_spectra",
                msg.roughness_spectra.len(),
            ),
            ("roughness_seeds", msg.roughness_seeds.len()),
            ("roughness_offsets_db", msg.roughness_offsets_db.len()),
        ],
        MAX_ROUGHNESS,
    )?;
    let roughness = (0..r)
        .map(|i| {
            let spectrum = Spectrum::parse(&msg.roughness_spectra[i]).ok_or_else(|| {
                out_of_range(
                    format!("rail_irregularity.roughness_spectra[{i}]"),
                    format!("{:?}", msg.roughness_spectra[i]),
                    "\"iso3095\", \"german-low\" or \"german-high\"".into(),
                )
            })?;
            Ok(RoughnessSpec {
                spectrum,
                seed: msg.roughness_seeds[i],
                offset_db: msg.roughness_offsets_db[i],
            })
        })
        .collect::<Result<Vec<_>, InputError>>()?;
    let p = same_lengths(
        "rail_irregularity",
        &[
            (
                "rail_irregularity.profile_positions",
                msg.profile_positions.len(),
            ),
            ("profile_heights", msg.profile_heights.len()),
        ],
        MAX_PROFILE_SAMPLES,
    )?;
    let measured = (p > 0).then(|| MeasuredRail {
        samples: msg
            .profile_positions
            .iter()
            .copied()
            .zip(msg.profile_heights.iter().copied())
            .collect(),
        periodic: msg.profile_periodic,
    });
    if let Some(m) = &measured {
        if let Some(i) = m
            .samples
            .iter()
            .position(|(x, h)| !x.is_finite() || !h.is_finite() || h.abs() > 0.01)
        {
            return Err(out_of_range(
                format!("rail_irregularity.profile_*[{i}]"),
                format!("({}, {})", m.samples[i].0, m.samples[i].1),
                "finite position, |height| <= 0.01 m".into(),
            ));
        }
    }
    let rail = RailIrregularity {
        measured,
        roughness,
        defects,
    };
    rail.validate("rail_irregularity.defects", "rail_irregularity.roughness")
        .map_err(|e| excitation_error("rail_irregularity", e))?;
    Ok(rail)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn limits() -> NodeLimits {
        Config::paper_default().node.limits
    }

    fn defect(orders: &[u32], amplitudes: &[f64], phases: &[f64], r: f64) -> PolygonalDefect {
        PolygonalDefect {
            orders: orders.to_vec(),
            amplitudes: amplitudes.to_vec(),
            phases: phases.to_vec(),
            wheel_radius: r,
        }
    }

    #[test]
    fn wheel_defect_and_rail_fields_are_named() {
        let r = 0.458;
        let ok = WheelDefect {
            flat_lengths: vec![0.05],
            flat_depths: vec![0.0],
            flat_starts: vec![0.1],
            flat_shapes: vec![1],
            ..Default::default()
        };
        let flats = check_wheel_defect(&ok, r).unwrap().flats;
        assert!((flats[0].depth - crate::excitation::sagitta(r, 0.05)).abs() < 1e-15);
        for (msg, want) in [
            (
                WheelDefect {
                    flat_shapes: vec![7],
                    ..ok.clone()
                },
                "wheel_defect.flat_shapes[0] = 7",
            ),
            (
                WheelDefect {
                    flat_starts: vec![],
                    ..ok.clone()
                },
                "same length",
            ),
            (
                WheelDefect {
                    flat_lengths: vec![5.0],
                    flat_shapes: vec![0],
                    flat_depths: vec![1e-3],
                    ..ok.clone()
                },
                "wheel_defect.flats[0].length = 5",
            ),
            (
                WheelDefect {
                    profile_angles: vec![0.0, 1.0],
                    profile_deviations: vec![0.0, f64::NAN],
                    ..ok.clone()
                },
                "wheel_defect.profile_*[1]",
            ),
        ] {
            let e = check_wheel_defect(&msg, r).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
        let rail = RailMsg {
            defect_kinds: vec![0],
            defect_positions: vec![10.0],
            defect_depths: vec![1e-3],
            defect_lengths: vec![0.4],
            roughness_spectra: vec!["iso3095".into()],
            roughness_seeds: vec![1],
            roughness_offsets_db: vec![0.0],
            ..Default::default()
        };
        assert_eq!(check_rail(&rail).unwrap().defects.len(), 1);
        for (msg, want) in [
            (
                RailMsg {
                    defect_kinds: vec![9],
                    ..rail.clone()
                },
                "defect_kinds[0] = 9",
            ),
            (
                RailMsg {
                    defect_depths: vec![-1.0],
                    ..rail.clone()
                },
                "rail_irregularity.defects[0].depth",
            ),
            (
                RailMsg {
                    roughness_spectra: vec!["pink".into()],
                    ..rail.clone()
                },
                "roughness_spectra[0]",
            ),
            (
                RailMsg {
                    profile_positions: vec![1.0, 0.5],
                    profile_heights: vec![0.0, 0.0],
                    ..rail.clone()
                },
                "increase strictly",
            ),
        ] {
            let e = check_rail(&msg).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
    }

    #[test]
    fn speed_limits() {
        let l = limits();
        assert_eq!(check_speed(30.0, &l), Ok(30.0));
        for bad in [-1.0, f64::NAN, f64::INFINITY, l.max_speed + 0.1] {
            let e = check_speed(bad, &l).unwrap_err().to_string();
            assert!(
                e.contains("speed_cmd.data") && e.contains("[0, 100] m/s"),
                "{e}"
            );
        }
    }

    #[test]
    fn valid_defect_is_accepted() {
        let d = check_defect(&defect(&[3, 6], &[1e-4, 2e-5], &[0.0, 1.0], 0.0), &limits()).unwrap();
        assert_eq!(d.harmonics.len(), 2);
        assert_eq!(d.wheel_radius, None);
        let d = check_defect(&defect(&[5], &[0.0], &[0.0], 0.42), &limits()).unwrap();
        assert_eq!(d.wheel_radius, Some(0.42));
    }

    #[test]
    fn each_bad_field_is_named() {
        let l = limits();
        let cases = [
            (defect(&[], &[], &[], 0.0), "defect.orders"),
            (defect(&[3], &[1e-4, 1e-4], &[0.0], 0.0), "same length"),
            (defect(&[0], &[1e-4], &[0.0], 0.0), "defect.orders[0] = 0"),
            (
                defect(&[3, 41], &[1e-4, 1e-4], &[0.0, 0.0], 0.0),
                "defect.orders[1] = 41",
            ),
            (defect(&[3], &[-1e-6], &[0.0], 0.0), "defect.amplitudes[0]"),
            (
                defect(&[3], &[f64::NAN], &[0.0], 0.0),
                "defect.amplitudes[0] = NaN",
            ),
            (defect(&[3], &[1.0], &[0.0], 0.0), "[0, 0.002] m"),
            (
                defect(&[3], &[1e-4], &[f64::INFINITY], 0.0),
                "defect.phases[0] = inf",
            ),
            (
                defect(&[3], &[1e-4], &[0.0], 5.0),
                "defect.wheel_radius = 5",
            ),
            (defect(&[3], &[1e-4], &[0.0], -0.4), "defect.wheel_radius"),
        ];
        for (msg, want) in cases {
            let e = check_defect(&msg, &l).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
    }
}
