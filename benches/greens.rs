//! Criterion benches of what `wheelrail bench` prints (statistics over many samples of the
//! same figures): the grid build, a Green's matrix (a new speed each time), the solver per 1000 steps (one wheelset
//! and the two-wheelset bogie) and the FE oracle per 100 steps, all at 62 m/s on the default
//! case. Divide the step benches by their step counts to compare with `wheelrail bench`.

use criterion::{criterion_group, criterion_main, Criterion};
use std::sync::Arc;
use wheelrail::cli::bench::{one_core, FE_BENCH_RAIL};
use wheelrail::config::excitation_from_config;
use wheelrail::config::Config;
use wheelrail::engine::finite_element::FiniteElementSettings;
use wheelrail::engine::{GreensMatrixSolver, Model, Solver, SolverKind};
use wheelrail::track::RailGreenGrid;

fn benches(c: &mut Criterion) {
    let config = Config::paper_default();
    let model = Model::from_config(&config);
    let excitation = excitation_from_config(&config, None, None).unwrap();
    c.bench_function("grid_build_one_core", |b| {
        b.iter(|| one_core(|| RailGreenGrid::build(&model.track, model.numerics).unwrap()))
    });
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics).unwrap());
    // A new speed each time (30-80 m/s, as a dataset's samples): each matrix reads other
    // parts of the grid, which does not fit in the caches.
    let mut speeds = (0..).map(|k: u64| 30.0 + (k * 7919 % 5000) as f64 * 0.01);
    c.bench_function("greens_matrix_one_speed", |b| {
        b.iter(|| grid.greens_matrix(speeds.next().unwrap(), 0.0).unwrap())
    });
    let mut solver =
        GreensMatrixSolver::with_grid(model.clone(), grid, std::slice::from_ref(&excitation), 62.0)
            .unwrap();
    c.bench_function("solver_1000_steps", |b| {
        b.iter(|| solver.advance(1000).unwrap())
    });
    let bogie = model.clone().with_wheelsets(2, 2.5);
    let mut solver =
        GreensMatrixSolver::new(bogie, std::slice::from_ref(&excitation), 62.0).unwrap();
    c.bench_function("bogie_solver_1000_steps", |b| {
        b.iter(|| solver.advance(1000).unwrap())
    });
    // The FE oracle on the rail of a 0.6 s run with its 0.5 s pre-roll (its cost per step
    // grows with the rail's length), rebuilt (untimed) every 200 batches of 100 steps.
    let mut short = model;
    short.preroll = 0.005;
    let fe = || {
        Solver::new(
            SolverKind::FiniteElement(FiniteElementSettings::default()),
            short.clone(),
            std::slice::from_ref(&excitation),
            62.0,
            FE_BENCH_RAIL,
            None,
        )
        .unwrap()
    };
    c.bench_function("fe_oracle_100_steps", |b| {
        b.iter_custom(|iters| {
            let mut elapsed = std::time::Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let batch = left.min(200);
                let mut solver = fe();
                let t = std::time::Instant::now();
                for _ in 0..batch {
                    solver.advance(100).unwrap();
                }
                elapsed += t.elapsed();
                left -= batch;
            }
            elapsed
        })
    });
}

criterion_group!(name = g; config = Criterion::default().sample_size(10); targets = benches);
criterion_main!(g);
