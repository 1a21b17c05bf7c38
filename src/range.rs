//! Range checks that name what they refuse: the key, the value as an error message shows it,
//! and the allowed range. A leaf module: the physics and the config both use it.

/// A value outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value} is out of range: allowed {range}")]
pub struct OutOfRange {
    pub key: String,
    pub value: String,
    pub range: String,
}

/// A value as an error message shows it: plain, or in exponent form when very small or large.
pub fn show(value: f64) -> String {
    if value != 0.0 && value.is_finite() && !(1e-4..1e15).contains(&value.abs()) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// Checks `min <= value <= max` (and finiteness), naming the key on failure.
pub fn check_range(key: &str, value: f64, min: f64, max: f64) -> Result<(), OutOfRange> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(OutOfRange {
            key: key.to_string(),
            value: show(value),
            range: format!("[{min}, {max}]"),
        })
    }
}
