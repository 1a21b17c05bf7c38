//! Criterion benches of the hot paths (the `wheelrail bench` subcommand prints the issue's
//! figures in one run; these give statistics).

use criterion::{criterion_group, criterion_main, Criterion};
use std::sync::Arc;
use wheelrail::config::excitation_from_config;
use wheelrail::config::Config;
use wheelrail::engine::{GreensMatrixSolver, Model};
use wheelrail::track::RailGreenGrid;

fn benches(c: &mut Criterion) {
    let config = Config::paper_default();
    let model = Model::from_config(&config);
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
    c.bench_function("greens_matrix_one_speed", |b| {
        b.iter(|| grid.greens_matrix(62.0, 0.0).unwrap())
    });
    let excitation = excitation_from_config(&config, None, None).unwrap();
    let mut solver =
        GreensMatrixSolver::with_grid(model, grid, std::slice::from_ref(&excitation), 62.0)
            .unwrap();
    c.bench_function("solver_1000_steps", |b| {
        b.iter(|| solver.advance(1000).unwrap())
    });
}

criterion_group!(name = g; config = Criterion::default().sample_size(20); targets = benches);
criterion_main!(g);
