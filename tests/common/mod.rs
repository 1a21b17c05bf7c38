//! What several test files share.

// Each test file is its own crate and uses some of these.
#![allow(dead_code)]

use std::sync::Arc;
use wheelrail::engine::{run_constant_speed, Chunk, Model, SolverKind};
use wheelrail::excitation::Excitation;
use wheelrail::track::RailGreenGrid;

/// One wheelset's run at constant speed.
pub fn run_one(
    kind: SolverKind,
    model: &Model,
    e: &Excitation,
    speed: f64,
    duration: f64,
    grid: Option<Arc<RailGreenGrid>>,
) -> Chunk {
    run_constant_speed(kind, model, std::slice::from_ref(e), speed, duration, grid)
        .unwrap()
        .remove(0)
}

/// The largest |a_i - b_i| of two series (over the shorter).
pub fn max_abs_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The largest change from one sample to the next.
pub fn largest_jump(q: &[f64]) -> f64 {
    q.windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max)
}
