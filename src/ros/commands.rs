//! Validation of the node's inputs (`speed_cmd`, `defect`): a refused command names the field,
//! the value and the allowed range; the simulation keeps its last valid value.

use super::msgs::PolygonalDefect;
use crate::config::NodeLimits;
use crate::excitation::Harmonic;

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
