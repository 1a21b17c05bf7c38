//! What several test files share.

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
