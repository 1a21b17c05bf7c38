//! The solver in its own thread, a chunk ahead of the publishing.

use crate::engine::{Chunk, EngineError, GreensMatrixSolver};
use crate::excitation::{Excitation, RailIrregularity, WheelDefects};
use crate::ros::commands::Defect;
use std::time::Instant;

/// A validated command for the solver thread.
pub(super) enum Command {
    Speed(f64),
    /// New harmonics (and radius) for one wheelset (0-based) or all (None).
    Defect(Option<usize>, Defect),
    /// New flats and measured wheel profile (its harmonics unused), likewise.
    Wheel(Option<usize>, WheelDefects),
    Rail(Box<RailIrregularity>),
    /// Back to static equilibrium at the current speed (`~/reset`).
    Reset,
}

/// A chunk from the solver thread.
pub(super) struct Solved {
    /// One per wheelset, leading first.
    pub chunks: Vec<Chunk>,
    pub solve_time: f64,
    pub target_speed: f64,
    /// Defects that entered the contact during the chunk.
    pub events: Vec<crate::analysis::DefectEvent>,
    /// Commands the engine refused after validation (not expected: the limits are checked
    /// against the engine's ranges when the config is read).
    pub rejected: Vec<String>,
}

/// Runs the solver in its own thread, one chunk ahead of the publishing (a pipeline: on two
/// cores solving and publishing overlap). Commands apply at the next chunk the thread starts.
pub(super) fn spawn(
    mut solver: GreensMatrixSolver,
    mut excitations: Vec<Excitation>,
    samples: usize,
    commands: std::sync::mpsc::Receiver<Command>,
    out: tokio::sync::mpsc::Sender<Result<Solved, EngineError>>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("wheelrail-solver".into())
        .spawn(move || {
            let n = excitations.len();
            let mut before = vec![None; n];
            loop {
                let mut rejected = Vec::new();
                while let Ok(command) = commands.try_recv() {
                    // Harmonics, flats and profile, and the rail each replace their own part.
                    let targets = |t: Option<usize>| t.map_or(0..n, |k| k..k + 1);
                    let mut apply = |k: usize, change: &dyn Fn(&mut WheelDefects), radius| {
                        let mut wheel = excitations[k].wheel.clone();
                        change(&mut wheel);
                        solver
                            .set_wheel(k, &wheel, radius)
                            .map(|()| excitations[k].wheel = wheel)
                    };
                    let result = match command {
                        Command::Speed(v) => solver.set_target_speed(v),
                        Command::Defect(t, d) => targets(t).try_for_each(|k| {
                            apply(k, &|w| w.harmonics = d.harmonics.clone(), d.wheel_radius)
                        }),
                        Command::Wheel(t, w) => targets(t).try_for_each(|k| {
                            apply(
                                k,
                                &|x| {
                                    x.flats = w.flats.clone();
                                    x.measured = w.measured.clone();
                                },
                                None,
                            )
                        }),
                        Command::Reset => solver.reset(),
                        Command::Rail(rail) => solver.set_rail(&rail).map(|()| {
                            excitations
                                .iter_mut()
                                .for_each(|e| e.rail = (*rail).clone());
                        }),
                    };
                    if let Err(e) = result {
                        rejected.push(e.to_string());
                    }
                }
                let t = Instant::now();
                let result = solver.advance(samples).map(|chunks| {
                    let mut events = Vec::new();
                    for (k, chunk) in chunks.iter().enumerate() {
                        events.extend(crate::analysis::defect_events(
                            chunk,
                            &excitations[k],
                            k + 1,
                            before[k],
                        ));
                        let m = chunk.len();
                        before[k] =
                            (m > 0).then(|| (chunk.wheel_defect[m - 1], chunk.rail_defect[m - 1]));
                    }
                    events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
                    Solved {
                        chunks,
                        solve_time: t.elapsed().as_secs_f64(),
                        target_speed: solver.target_speed(),
                        events,
                        rejected,
                    }
                });
                let failed = result.is_err();
                if out.blocking_send(result).is_err() || failed {
                    break;
                }
            }
        })
}
