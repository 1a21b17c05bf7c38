//! The chunk loop: solved chunks become messages, published as their simulated time comes,
//! while requests (pause, reset, parameters) are served and `/diagnostics` reports.

use super::control::{Action, Health};
use super::sim::{Pending, Sim};
use super::solver_thread::{Command, Solved};
use super::status_line::StatusLine;
use super::system::{now_ns, process_cpu_time, resident_memory, stop_on_signals};
use super::{NodeError, RunOptions, RunReport};
use crate::analysis::RollingStats;
use crate::engine::EngineError;
use crate::ros::msgs::{Clock, Float64, SimulationStatus};
use crate::ros::outputs::OutputBuilder;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Longest wait before a request is served (and the poll interval while paused).
const SERVE_INTERVAL: Duration = Duration::from_millis(10);

/// Shortest wall-clock time between two polls of the requests and inputs at the start of a
/// chunk. At real time a chunk is 50 ms, so each one polls; as fast as possible a chunk takes
/// a quarter of a millisecond and each poll of the ~20 DDS readers (every `take` drains a
/// RustDDS event source: a system call, empty or not) was ~5 % of the output thread's time.
const POLL_INTERVAL: Duration = Duration::from_millis(2);

/// A wall-clock span, saturating at a century (the config keeps real runs far below it).
fn wall_seconds(seconds: f64) -> Duration {
    Duration::try_from_secs_f64(seconds).unwrap_or(Duration::from_secs(100 * 365 * 86_400))
}

/// When each sample is due on the wall clock: `origin` is when sample `origin_index` was,
/// and a pause or a new rate factor moves the origin to the sample where it happened (no
/// catching up afterwards, no drift otherwise).
struct Pacer {
    fs: f64,
    /// 0: as fast as possible.
    rate_factor: f64,
    origin: Instant,
    origin_index: u64,
}

impl Pacer {
    fn paced(&self) -> bool {
        self.rate_factor > 0.0
    }

    fn due(&self, index: u64) -> Instant {
        let samples = index.saturating_sub(self.origin_index) as f64;
        self.origin + wall_seconds(samples / self.fs / self.rate_factor.max(1e-9))
    }

    /// Sample `index` is due now.
    fn rebase(&mut self, index: u64) {
        self.origin = Instant::now();
        self.origin_index = index;
    }

    /// Publication tick: at most half a keep-last queue of decimated samples per wake-up.
    fn tick(&self, depth: u32, imu_rate: f64) -> Duration {
        Duration::from_secs_f64(
            (0.5 * depth as f64 / imu_rate / self.rate_factor.max(1e-9)).clamp(1e-3, 10e-3),
        )
    }
}

/// What the loop keeps between chunks.
struct State {
    pacer: Pacer,
    paused: bool,
    /// Per wheelset, leading first.
    outputs: Vec<OutputBuilder>,
    /// As of the last chunk.
    health: Health,
    /// The sample index of the last message published.
    published_index: u64,
}

/// Answers requests and applies what they ask; while paused, stays here (answering requests
/// and reporting) until resumed or stopped.
async fn serve(
    sim: &mut Sim<'_>,
    state: &mut State,
    commands: &std::sync::mpsc::Sender<Command>,
    stop: &AtomicBool,
) {
    loop {
        for action in sim.control.poll(state.paused) {
            match action {
                Action::Pause(true) => state.paused = true,
                Action::Pause(false) => {
                    if state.paused {
                        state.paused = false;
                        state.pacer.rebase(state.published_index);
                    }
                }
                Action::Reset => {
                    let _ = commands.send(Command::Reset);
                }
                Action::Speed(v) => {
                    let _ = commands.send(Command::Speed(v));
                }
                Action::RateFactor(r) => {
                    state.pacer.rate_factor = r;
                    state.pacer.rebase(state.published_index);
                }
                Action::Sensor(s) => state.outputs.iter_mut().for_each(|o| o.set_sensor(&s)),
            }
        }
        let mut health = state.health.clone();
        health.paused = state.paused;
        sim.report(health, false);
        if !state.paused || stop.load(Ordering::SeqCst) {
            break;
        }
        tokio::time::sleep(SERVE_INTERVAL).await;
    }
}

/// The chunk loop. Chunk k covers simulated time [k T, (k+1) T); it is solved at the start
/// of its wall-clock slot `start + k T / rate_factor` (an absolute deadline: no drift; a
/// pause or a new rate factor moves `start`, see [`Pacer`]), and
/// each message is published when the simulated time it depends on has come (the decimated
/// outputs in ticks of a few ms, so that a keep-last-10 subscriber loses nothing). With
/// rate factor 0 everything goes out at once. A chunk solved after the end of its slot is an
/// overrun: counted, reported, and nothing is dropped.
pub(super) async fn run(
    sim: &mut Sim<'_>,
    commands: std::sync::mpsc::Sender<Command>,
    mut solved: tokio::sync::mpsc::Receiver<Result<Solved, EngineError>>,
    static_loads: &[f64],
    options: &RunOptions,
) -> Result<RunReport, NodeError> {
    let cfg = &sim.config.node;
    let fs = sim.config.numerics.sample_rate;
    let samples = (cfg.chunk * fs).round() as usize;
    let chunk_time = samples as f64 / fs;
    let window_chunks = (cfg.status_window / chunk_time).round() as usize;
    // /clock every `clock_step` samples (0: off).
    let clock_step = if sim.clock.is_some() {
        ((fs / cfg.clock_rate).round() as u64).max(1)
    } else {
        0
    };
    let max_chunks = if cfg.duration > 0.0 {
        Some((cfg.duration / chunk_time).ceil() as u64)
    } else {
        None
    };
    let stop = stop_on_signals()?;
    let start_wall = Instant::now();
    let start_ns = now_ns() as i128;
    let mut state = State {
        pacer: Pacer {
            fs,
            rate_factor: cfg.rate_factor,
            origin: start_wall,
            origin_index: 0,
        },
        paused: false,
        outputs: static_loads
            .iter()
            .enumerate()
            .map(|(k, &q0)| OutputBuilder::new(cfg, k as u32 + 1, fs, q0, start_ns))
            .collect(),
        health: Health::default(),
        published_index: 0,
    };
    state.health.stamp = state.outputs[0].stamp(0.0);
    let mut stats = RollingStats::new(window_chunks);
    let mut status_line = StatusLine::new(options.status_line);
    let mut report = RunReport {
        chunks: 0,
        sim_time: 0.0,
        wall_time: 0.0,
        solver_time: 0.0,
        output_time: 0.0,
        recording_time: 0.0,
        overruns: 0,
        accepted_inputs: 0,
        refused_inputs: 0,
        messages_published: 0,
        messages_unsubscribed: 0,
        cpu_time: 0.0,
        memory: vec![(0.0, resident_memory())],
        bag: None,
    };
    let cpu_start = process_cpu_time();
    let mut memory_sampled = Instant::now();
    let mut queue: Vec<(u64, Pending)> = Vec::new();
    let mut k: u64 = 0;
    let mut polled: Option<Instant> = None;
    while max_chunks.is_none_or(|m| k < m) && !stop.load(Ordering::SeqCst) {
        if polled.is_none_or(|t| t.elapsed() >= POLL_INTERVAL) {
            serve(sim, &mut state, &commands, &stop).await;
            sim.apply_inputs(&commands);
            polled = Some(Instant::now());
        }
        let Some(next) = solved.recv().await else {
            break;
        };
        let Solved {
            chunks,
            solve_time: solve,
            target_speed,
            events,
            rejected,
        } = next?;
        for reason in rejected {
            sim.warn(&format!("the engine refused a command: {reason}"));
        }
        let chunk = &chunks[0];
        let last_index = chunk.first_index + chunk.len() as u64 - 1;
        let paced = state.pacer.paced();
        if paced && Instant::now() > state.pacer.due(last_index) {
            report.overruns += 1;
        }
        let t1 = Instant::now();
        // The status and the terminal line follow the leading wheelset.
        stats.push(&chunk.force, &chunk.in_contact);
        for (w, (c, builder)) in chunks.iter().zip(&mut state.outputs).enumerate() {
            let own: Vec<_> = events
                .iter()
                .filter(|e| e.wheelset == w + 1)
                .cloned()
                .collect();
            let messages = builder.build(c, &own);
            for (ready, event) in messages.events {
                queue.push((ready, Pending::Event(event)));
            }
            for m in messages.signals {
                let ready = m.first_sample_index + m.contact_force.len() as u64 - 1;
                queue.push((ready, Pending::Signals(m)));
            }
            for ((imu, wrench), ready) in messages
                .imu
                .into_iter()
                .zip(messages.contact_force)
                .zip(messages.decimated_ready)
            {
                queue.push((ready, Pending::Imu(w, imu, wrench)));
            }
        }
        if clock_step > 0 {
            let first = chunk.first_index.div_ceil(clock_step) * clock_step;
            for index in (first..=last_index).step_by(clock_step as usize) {
                let clock = state.outputs[0].stamp(index as f64 / fs);
                queue.push((index, Pending::Clock(Clock { clock })));
            }
        }
        let end_time = chunk.time(chunk.len() - 1);
        let speed_now = *chunk.speed.last().expect("non-empty chunk");
        queue.push((last_index, Pending::Speed(Float64 { data: speed_now })));
        let window = stats.stats();
        let wall = start_wall.elapsed().as_secs_f64();
        let status = SimulationStatus {
            header: crate::ros::msgs::Header {
                stamp: state.outputs[0].stamp(chunk.time(0)),
                frame_id: cfg.frame_id.clone(),
            },
            chunk_index: k,
            sim_time: end_time,
            speed: speed_now,
            target_speed,
            position: *chunk.position.last().expect("non-empty chunk"),
            window: chunk_time * window_chunks as f64,
            force_max: window.max,
            force_min: window.min,
            force_effective: window.effective,
            contact_loss_fraction: window.contact_loss_fraction,
            real_time_factor: if wall > 0.0 { end_time / wall } else { 0.0 },
            solver_time: solve,
            chunk_budget: if paced {
                chunk_time / state.pacer.rate_factor
            } else {
                0.0
            },
            overruns: report.overruns,
            refused_inputs: sim.refused,
            accepted_inputs: sim.accepted,
        };
        queue.push((last_index, Pending::Status(status)));
        queue.sort_by_key(|(ready, _)| *ready);
        report.solver_time += solve;
        report.output_time += t1.elapsed().as_secs_f64();

        state.health = Health {
            sim_time: end_time,
            real_time_factor: end_time / start_wall.elapsed().as_secs_f64().max(1e-9),
            overruns: report.overruns,
            refused_inputs: sim.refused,
            contact_loss_fraction: window.contact_loss_fraction,
            paused: false,
            recording: None,
            recording_failed: None,
            stamp: state.outputs[0].stamp(end_time),
        };

        // Publish as the simulated time of each message comes; requests are served between
        // publications (a pause holds the rest of the chunk).
        let mut pending = std::mem::take(&mut queue).into_iter().peekable();
        while let Some((ready, first)) = pending.next() {
            // On a stop signal what was solved still goes out, at once.
            let mut all_at_once = !state.pacer.paced() || stop.load(Ordering::SeqCst);
            while !all_at_once {
                let at = state.pacer.due(ready);
                let now = Instant::now();
                if at <= now {
                    break;
                }
                // Sleep in slices, so that a request waits at most one.
                let slice = (at - now).min(SERVE_INTERVAL);
                tokio::time::sleep(slice).await;
                serve(sim, &mut state, &commands, &stop).await;
                all_at_once = !state.pacer.paced() || stop.load(Ordering::SeqCst);
            }
            let t = Instant::now();
            sim.publish(first);
            state.published_index = ready;
            let horizon = state.pacer.due(ready) + state.pacer.tick(cfg.qos_depth, cfg.imu.rate);
            while let Some((r, m)) = pending
                .next_if(|(r, _)| all_at_once || state.pacer.due(*r) <= horizon.max(Instant::now()))
            {
                sim.publish(m);
                state.published_index = r;
            }
            if let Some(recorder) = &mut sim.bag {
                recorder.send_due();
            }
            report.output_time += t.elapsed().as_secs_f64();
            if state.pacer.paced() {
                serve(sim, &mut state, &commands, &stop).await;
            }
        }
        k += 1;
        if memory_sampled.elapsed() >= Duration::from_secs(1) {
            memory_sampled = Instant::now();
            report.memory.push((end_time, resident_memory()));
        }
        let bag_bytes = sim.bag.as_ref().map(|b| b.bytes());
        let rtf = end_time / start_wall.elapsed().as_secs_f64().max(1e-9);
        status_line.update(
            end_time,
            speed_now,
            &window,
            rtf,
            bag_bytes,
            report.overruns,
            sim.refused,
        );
        if !state.pacer.paced() {
            tokio::task::yield_now().await;
        }
    }
    status_line.finish();
    if sim.counts.errors > 0 {
        eprintln!(
            "warning: {} messages could not be published",
            sim.counts.errors
        );
    }
    report.cpu_time = process_cpu_time() - cpu_start;
    report.recording_time = sim.bag.as_ref().map_or(0.0, |r| r.busy_seconds());
    report
        .memory
        .push((k as f64 * chunk_time, resident_memory()));
    report.chunks = k;
    report.sim_time = k as f64 * chunk_time;
    report.wall_time = start_wall.elapsed().as_secs_f64();
    report.accepted_inputs = sim.accepted;
    report.refused_inputs = sim.refused;
    report.messages_published = sim.counts.published;
    report.messages_unsubscribed = sim.counts.unsubscribed;
    Ok(report)
}
