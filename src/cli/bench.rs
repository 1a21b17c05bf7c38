//! `wheelrail bench`: the speed figures the issues ask for, measured in one run.

use super::simulate::{run_case, CaseArgs, Keep, SolverChoice, STREAM_BLOCK};
use super::sweep::{sweep, Parameter};
use anyhow::Result;
use clap::Args;
use std::sync::Arc;
use std::time::Instant;
use wheelrail::config::Config;
use wheelrail::engine::{GreensMatrixSolver, Model};
use wheelrail::track::RailGreenGrid;
use wheelrail::wheelset::Wheelset;

#[derive(Args)]
pub struct BenchArgs {
    /// Skip the 81-point sweep.
    #[arg(long)]
    pub no_sweep: bool,
    /// Skip the FE oracle comparison (slow).
    #[arg(long)]
    pub no_fe: bool,
    /// Only the ROS 2 node: CPU at real time, as-fast-as-possible speed, memory over a long
    /// run (all with recording on, DDS kept on loopback).
    #[arg(long)]
    pub node: bool,
    /// Simulated hours of the node's memory run.
    #[arg(long, default_value_t = 1.0, value_name = "HOURS")]
    pub memory_hours: f64,
    /// The memory run under a random command stream (speed, defects, rail, and a bad value in
    /// one of three), from a second ROS 2 participant of this process.
    #[arg(long)]
    pub soak: bool,
}

/// What the soak's commander sent.
#[derive(Default)]
struct Sent {
    good: u64,
    bad: u64,
}

/// Sends a random command every 20 ms of wall time (about one per simulated second as fast as
/// possible) until `stop`: speeds, polygons, flats, rail defects; one in three invalid (NaN,
/// out of range, mismatched arrays).
fn commander(
    domain_id: u16,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> Result<std::thread::JoinHandle<Result<Sent>>> {
    use rand::{RngExt, SeedableRng};
    use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions};
    use wheelrail::ros::msgs::{
        Float64, Interface, PolygonalDefect, RailIrregularity, WheelDefect,
    };
    let participant = rustdds::DomainParticipantBuilder::new(domain_id)
        .with_only_networks([std::net::Ipv4Addr::LOCALHOST])
        .build()?;
    let context = Context::from_domain_participant(participant)?;
    let mut node = context.new_node(
        NodeName::new("/wheel_rail", "soak_commander")?,
        NodeOptions::new().enable_rosout(false),
    )?;
    let qos = ros2_client::qos::QosProfile::publisher_default()
        .reliability_reliable(ros2_client::qos::WhenFull::DEFAULT)
        .history(ros2_client::qos::History::KeepLast { depth: 100 });
    macro_rules! publisher {
        ($ty:ty, $name:expr) => {{
            let topic = node.create_topic(
                &Name::parse($name)?,
                MessageTypeName::new(<$ty>::package(), <$ty>::type_name()),
                &qos,
            )?;
            node.create_publisher::<$ty>(&topic, None)?
        }};
    }
    let speed = publisher!(Float64, "/wheel_rail/speed_cmd");
    let defect = publisher!(PolygonalDefect, "/wheel_rail/defect");
    let wheel = publisher!(WheelDefect, "/wheel_rail/wheel_defect");
    let rail = publisher!(RailIrregularity, "/wheel_rail/rail_irregularity");
    Ok(std::thread::spawn(move || -> Result<Sent> {
        let _keep = (&context, &node);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut sent = Sent::default();
        // Let discovery match the node's readers first: what is sent before is not counted.
        std::thread::sleep(std::time::Duration::from_secs(3));
        while !stop.load(std::sync::atomic::Ordering::SeqCst) {
            let bad = rng.random_range(0..3) == 0;
            let ok = match rng.random_range(0..4) {
                0 => speed
                    .publish(Float64 {
                        data: if bad {
                            f64::NAN
                        } else {
                            rng.random_range(30.0..90.0)
                        },
                    })
                    .is_ok(),
                1 => defect
                    .publish(PolygonalDefect {
                        orders: vec![if bad { 0 } else { rng.random_range(1..20) }],
                        amplitudes: vec![rng.random_range(1e-6..1e-4)],
                        phases: vec![0.0],
                        wheel_radius: 0.0,
                    })
                    .is_ok(),
                2 => wheel
                    .publish(WheelDefect {
                        flat_lengths: vec![if bad {
                            -0.05
                        } else {
                            rng.random_range(0.01..0.06)
                        }],
                        flat_depths: vec![rng.random_range(1e-4..1e-3)],
                        flat_starts: vec![0.0],
                        flat_shapes: vec![0],
                        ..Default::default()
                    })
                    .is_ok(),
                _ => rail
                    .publish(RailIrregularity {
                        defect_kinds: vec![if bad { 9 } else { 0 }],
                        defect_positions: vec![rng.random_range(0.0..1000.0)],
                        defect_depths: vec![1e-3],
                        defect_lengths: vec![0.05],
                        ..Default::default()
                    })
                    .is_ok(),
            };
            if ok {
                if bad {
                    sent.bad += 1;
                } else {
                    sent.good += 1;
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        Ok(sent)
    }))
}

/// Gaps in `signals` of a bag: per wheelset, each message must start where the last ended.
fn signal_gaps(bag: &std::path::Path) -> Result<(u64, u64)> {
    use wheelrail::ros::msgs::{from_cdr, SignalChunk};
    let mut next = std::collections::HashMap::new();
    let (mut messages, mut gaps) = (0u64, 0u64);
    wheelrail::record::read::read_bag(bag, |topic, _, _, payload| {
        if !topic.ends_with("/signals") {
            return true;
        }
        let Some(m) = from_cdr::<SignalChunk>(payload) else {
            return false;
        };
        messages += 1;
        let expected = next.entry(m.wheelset).or_insert(m.first_sample_index);
        if *expected != m.first_sample_index {
            gaps += 1;
        }
        *expected = m.first_sample_index + m.contact_force.len() as u64;
        true
    })?;
    Ok((messages, gaps))
}

/// The node benchmarks: each run records to a temporary bag that is deleted afterwards.
fn node_benchmarks(config: &Config, args: &BenchArgs) -> Result<()> {
    use wheelrail::ros::node::{run as run_node, RunOptions};
    anyhow::ensure!(
        args.memory_hours.is_finite() && args.memory_hours > 0.0 && args.memory_hours <= 24.0,
        "--memory-hours {} is out of range: allowed (0, 24]",
        args.memory_hours
    );
    println!("wheelrail bench --node (recording on, DDS on loopback, nobody subscribed)");
    let scratch = std::env::temp_dir().join(format!("wheelrail-bench-{}", std::process::id()));
    // The soak's commander stops as soon as the node has (before the bag is read back), so
    // that only its last command or two are in flight.
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    // One recorded run; with `read_back` (the soak), the commander is stopped when the node
    // has, and the bag's `signals` are checked for gaps (messages, gaps) before it is deleted.
    let run = |name: &str, rate_factor: f64, duration: f64, read_back: bool| -> Result<_> {
        let mut c = config.clone();
        c.node.rate_factor = rate_factor;
        c.node.duration = duration;
        c.node.localhost_only = true;
        c.validate()?;
        let bag = scratch.join(name);
        let report = run_node(
            &c,
            &RunOptions {
                domain_id: 0,
                bag: Some(bag),
                status_line: false,
                profile: None,
                rail_profile: None,
                ros_args: Default::default(),
            },
        )?;
        if read_back {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
        let bag_bytes: u64 = std::fs::read_dir(scratch.join(name))?
            .filter_map(|e| e.ok()?.metadata().ok())
            .map(|m| m.len())
            .sum();
        let gaps = read_back
            .then(|| signal_gaps(&scratch.join(name)))
            .transpose()?;
        std::fs::remove_dir_all(scratch.join(name))?;
        Ok((report, bag_bytes, gaps))
    };
    let (r, bytes, _) = run("realtime", 1.0, 20.0, false)?;
    println!(
        "  real time, 20 s at defaults: CPU {:5.2} % of one core (target < 10 %), {} overruns, \
         {:.0} messages/s, bag {:.2} MB/s; wall clock - simulated time at the end {:+.2} ms",
        r.cpu_time / r.wall_time * 100.0,
        r.overruns,
        r.messages_published as f64 / r.wall_time,
        bytes as f64 / r.sim_time / 1e6,
        (r.wall_time - r.sim_time) * 1e3
    );
    let (r, _, _) = run("fast", 0.0, 120.0, false)?;
    println!(
        "  as fast as possible, 120 s simulated: {:6.1} x real time (targets >= 50 x, >= 200 x); busy: solver {:.0} %, \
         messages {:.0} %, recording {:.0} % of the wall time (three threads); {} of {} messages handed to DDS",
        r.sim_time / r.wall_time,
        r.solver_time / r.wall_time * 100.0,
        r.output_time / r.wall_time * 100.0,
        r.recording_time / r.wall_time * 100.0,
        r.messages_published - r.messages_unsubscribed,
        r.messages_published
    );
    let duration = args.memory_hours * 3600.0;
    let soak = args.soak.then(|| commander(0, stop.clone())).transpose()?;
    let (r, bytes, gaps) = run("memory", 0.0, duration, soak.is_some())?;
    if let Some(handle) = soak {
        let sent = handle
            .join()
            .map_err(|_| anyhow::anyhow!("the commander panicked"))??;
        let (messages, gaps) = gaps.expect("read back for the soak");
        let received = r.accepted_inputs + r.refused_inputs;
        // The commander stops when the node has: its last few are in flight, not lost.
        let ok = r.accepted_inputs <= sent.good
            && r.refused_inputs <= sent.bad
            && (sent.good + sent.bad).saturating_sub(received) <= 3;
        println!(
            "  soak: sent {} valid and {} invalid commands, the node received {} (the rest in flight \
             at the stop): accepted {} <= valid sent, refused {} <= invalid sent: {}; signals {} \
             messages, {} gaps",
            sent.good,
            sent.bad,
            received,
            r.accepted_inputs,
            r.refused_inputs,
            if ok { "no invalid value accepted, none lost" } else { "MISMATCH" },
            messages,
            gaps
        );
    }
    let mb = |b: u64| b as f64 / 1e6;
    let peak = r.memory.iter().map(|m| m.1).max().unwrap_or(0);
    let after_start = r.memory.iter().find(|m| m.0 >= 60.0).map_or(0, |m| m.1);
    let end = r.memory.last().map_or(0, |m| m.1);
    println!(
        "  {:.1} h simulated as fast as possible ({:.0} s wall, bag {:.0} MB): resident memory after 1 min {:.0} MB, \
         peak {:.0} MB, at the end {:.0} MB (target < 200 MB, flat)",
        args.memory_hours,
        r.wall_time,
        mb(bytes),
        mb(after_start),
        mb(peak),
        mb(end)
    );
    for (t, rss) in r.memory.iter().step_by((r.memory.len() / 12).max(1)) {
        println!("      t = {:7.0} s   RSS {:6.1} MB", t, mb(*rss));
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(())
}

/// Rail the FE oracle's benchmarks travel [m]: a 0.6 s run and its 0.5 s pre-roll at 62 m/s
/// (its cost per step grows with the rail's length).
pub const FE_BENCH_RAIL: f64 = 62.0 * 1.1;

/// Runs `f` on a rayon pool of one thread (the one-core figures; `cargo bench` uses it too).
pub fn one_core<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool")
        .install(f)
}

pub fn run(config: &Config, args: &BenchArgs) -> Result<()> {
    if args.node {
        return node_benchmarks(config, args);
    }
    let model = Model::from_config(config);
    println!(
        "wheelrail bench (default case; one core unless said otherwise; SIMD path {} of {:?}, WHEELRAIL_SIMD forces one)",
        wheelrail::kernel::selected().name(),
        wheelrail::kernel::available().iter().map(|p| p.name()).collect::<Vec<_>>()
    );

    let t = Instant::now();
    let ws = Wheelset::from_config(&config.wheelset);
    let modal = ws.modal(config.wheelset.modal_damping, config.wheelset.mode_band);
    let modes_s = t.elapsed().as_secs_f64();
    println!(
        "  wheelset modes + h(t) filters ({} modes < {} Hz):        {:8.2} ms",
        modal.modes.len(),
        config.wheelset.mode_band,
        modes_s * 1e3
    );

    let t = Instant::now();
    let grid = one_core(|| RailGreenGrid::build(&model.track, model.numerics))?;
    let grid_s = t.elapsed().as_secs_f64();
    println!(
        "  rail Green's function grid (speed-independent, cached):  {:8.2} s  ({} points/bay, {} bays, {} taps, {:.0} MB)",
        grid_s,
        grid.points_per_bay(),
        grid.bays(),
        grid.taps(),
        grid.memory_bytes() as f64 / 1e6
    );
    let t = Instant::now();
    let _ = rayon::ThreadPoolBuilder::new()
        .build()?
        .install(|| RailGreenGrid::build(&model.track, model.numerics))?;
    println!(
        "  the same grid on all cores:                               {:8.2} s",
        t.elapsed().as_secs_f64()
    );
    let grid = Arc::new(grid);
    let t = Instant::now();
    let reps = 20;
    for k in 0..reps {
        let _ = grid.greens_matrix(62.0 + 0.01 * k as f64, 0.0)?;
    }
    let gm_s = t.elapsed().as_secs_f64() / reps as f64;
    println!("  Green's matrix for one speed (from the grid):             {:8.2} ms  (target < 500 ms with h(t))", gm_s * 1e3);
    println!(
        "  set-up of a run (modes + grid + matrix, one core):        {:8.2} s   (target <= 1 s)",
        modes_s + grid_s + gm_s
    );

    let excitation = wheelrail::config::excitation_from_config(config, None, None)?;
    // The FE oracle's time per step on the same case (48 elements per bay) and on the rail of
    // a 0.6 s run with its 0.5 s pre-roll (its cost per step grows with the rail's length;
    // `cargo bench` uses the same), for the ratios below; only its steps are timed.
    let fe_step = |model: &Model, steps: usize| -> Result<f64> {
        let mut model = model.clone();
        model.preroll = 0.005;
        let fe = wheelrail::engine::SolverKind::FiniteElement(
            wheelrail::engine::finite_element::FiniteElementSettings::default(),
        );
        let travel = FE_BENCH_RAIL + model.lag(model.axles.len() - 1);
        let mut solver = wheelrail::engine::Solver::new(
            fe,
            model,
            std::slice::from_ref(&excitation),
            62.0,
            travel,
            None,
        )?;
        let _ = solver.advance(50)?;
        let t = Instant::now();
        let _ = solver.advance(steps)?;
        Ok(t.elapsed().as_secs_f64() / steps as f64)
    };
    let fe_ratio = |gm: f64, fe: Option<f64>| {
        fe.map_or(String::new(), |fe| {
            format!(
                " = {:.0} x faster than the FE oracle ({:.0} us/step)",
                fe / gm,
                fe * 1e6
            )
        })
    };
    let fe_single = (!args.no_fe).then(|| fe_step(&model, 400)).transpose()?;
    let solver_for =
        |excitation: &wheelrail::excitation::Excitation| -> Result<GreensMatrixSolver> {
            let mut solver = GreensMatrixSolver::with_grid(
                model.clone(),
                grid.clone(),
                std::slice::from_ref(excitation),
                62.0,
            )?;
            let _ = solver.advance(2000)?;
            Ok(solver)
        };
    let plain_times = seconds_per_step(&mut solver_for(&excitation)?, 200_000)?;
    let plain = plain_times.mean;
    let rtf = |s: f64| 1.0 / (s * model.numerics.sample_rate);
    println!(
        "  Green's-matrix solver: {:6.3} us/step = {:7.1} x real time at {} Hz (target >= 500 x; the median block of {STREAM_BLOCK} steps {:.3} us/step = {:.1} x){}",
        plain * 1e6,
        rtf(plain),
        model.numerics.sample_rate,
        plain_times.median * 1e6,
        rtf(plain_times.median),
        fe_ratio(plain, fe_single)
    );
    let mut defective = excitation.clone();
    defective.wheel.flats.push(wheelrail::excitation::Flat {
        length: 0.05,
        depth: 0.3e-3,
        start: 0.0,
        shape: wheelrail::excitation::FlatShape::Rounded,
    });
    defective
        .rail
        .roughness
        .push(wheelrail::excitation::RoughnessSpec {
            spectrum: wheelrail::excitation::Spectrum::Iso3095,
            seed: 1,
            offset_db: 0.0,
        });
    defective.rail.defects = (0..20)
        .map(|k| wheelrail::excitation::RailDefect {
            kind: wheelrail::excitation::RailDefectKind::Joint,
            position: 5.0 + 15.0 * k as f64,
            depth: 0.5e-3,
            length: 0.4,
        })
        .collect();
    // Against the plain solver block by block, so that both see the same drifts of the
    // machine's speed (two separate timings of 30 ms each measured -13 .. +25 % in one hour).
    let (plain_paired, with_defects, block_ratio) = paired_seconds_per_step(
        &mut solver_for(&excitation)?,
        &mut solver_for(&defective)?,
        200_000,
    )?;
    let (plain_paired, with_defects) = (plain_paired.mean, with_defects.mean);
    println!(
        "    with a flat, ISO 3095 roughness and a joint every 15 m: {:6.3} us/step = {:7.1} x real time ({:+.1} % against the plain solver timed in alternate blocks, {:.3} us/step; the median pair of blocks {:+.1} %; target < +10 %)",
        with_defects * 1e6,
        rtf(with_defects),
        100.0 * (with_defects / plain_paired - 1.0),
        plain_paired * 1e6,
        100.0 * (block_ratio - 1.0)
    );

    // Two wheelsets 2.5 m apart (a bogie), on a grid that reaches between them.
    let bogie_model = model.clone().with_wheelsets(2, 2.5);
    let t = Instant::now();
    let bogie_grid = Arc::new(one_core(|| {
        RailGreenGrid::build(&bogie_model.track, bogie_model.numerics)
    })?);
    let bogie_grid_s = t.elapsed().as_secs_f64();
    let mut bogie = GreensMatrixSolver::with_grid(
        bogie_model,
        bogie_grid.clone(),
        std::slice::from_ref(&excitation),
        62.0,
    )?;
    let set_s = bogie.build_seconds;
    let _ = bogie.advance(2000)?;
    let bogie_times = seconds_per_step(&mut bogie, 100_000)?;
    let bogie_step = bogie_times.mean;
    let fe_bogie = (!args.no_fe)
        .then(|| fe_step(bogie.model(), 200))
        .transpose()?;
    println!(
        "  bogie (2 wheelsets, 2.5 m): grid {:.2} s ({} bays, {:.0} MB), Green's matrices for a speed {:.1} ms (target < 500 ms), \
         solver {:6.3} us/step = {:7.1} x real time (the median block {:.3} us/step = {:.1} x) = {:.2} of one wheelset's speed (target >= 0.25, >= 150 x){}",
        bogie_grid_s,
        bogie_grid.bays(),
        bogie_grid.memory_bytes() as f64 / 1e6,
        set_s * 1e3,
        bogie_step * 1e6,
        rtf(bogie_step),
        bogie_times.median * 1e6,
        rtf(bogie_times.median),
        plain / bogie_step,
        fe_ratio(bogie_step, fe_bogie)
    );
    drop(bogie_grid);

    // End to end as `simulate --json` runs it (solve, analysis, JSON; the grid shared, as
    // it cancels in the difference): 102 s minus 2 s.
    let end_to_end = |duration: f64| -> Result<f64> {
        let case = CaseArgs {
            duration: Some(duration),
            ..CaseArgs::default()
        }
        .resolve(config)?;
        let t = Instant::now();
        let run = run_case(&case, Some(grid.clone()), Keep::FiguresAlongside)?;
        let json = serde_json::to_string(&super::simulate::case_json(&case, &run, false))?;
        std::hint::black_box(json);
        Ok(t.elapsed().as_secs_f64())
    };
    let long = end_to_end(102.0)?;
    let short = end_to_end(2.0)?;
    println!(
        "  simulate --duration 102 minus --duration 2 (solve, analysis, JSON): {:.2} s = {:6.1} x real time (target >= 300 x)",
        long - short,
        100.0 / (long - short)
    );
    // The dataset against the solver in paired rounds (the machine's speed drifts by tens of
    // per cent within a minute): each round times the plain solver, then 40 new samples.
    let (rounds, samples) = (5, 40);
    let mut ratios = Vec::with_capacity(rounds);
    let (mut dataset_total, mut matrix_total) = (0.0, 0.0);
    for round in 0..rounds {
        let solver_rtf = rtf(seconds_per_step(&mut solver_for(&excitation)?, 200_000)?.mean);
        let (seconds, matrix_s) =
            one_core(|| dataset_seconds(config, &grid, samples, round as u64 + 1))?;
        ratios.push(samples as f64 / seconds / solver_rtf);
        dataset_total += seconds;
        matrix_total += matrix_s;
    }
    ratios.sort_by(f64::total_cmp);
    let sample_s = dataset_total / (rounds as u64 * samples) as f64;
    println!(
        "  dataset of one-second samples (polygon or flat, 30-80 m/s), one core, grid built, {rounds} rounds of {samples} against the solver in the same round: {:6.1} x real time = {:.0} % of the solver (median; rounds {:.0}-{:.0} %; target >= 90 %; per sample {:.2} ms, of which the Green's matrix of its speed {:.2} ms)",
        1.0 / sample_s,
        100.0 * ratios[rounds / 2],
        100.0 * ratios[0],
        100.0 * ratios[rounds - 1],
        sample_s * 1e3,
        matrix_total / rounds as f64 * 1e3
    );

    if !args.no_fe {
        let base = CaseArgs {
            duration: Some(0.6),
            ..CaseArgs::default()
        };
        let gm = base.resolve(config)?;
        let (_, sg, tg) = run_case(&gm, Some(grid.clone()), Keep::Signals)?.leading();
        let fe = CaseArgs {
            solver: SolverChoice::Fe,
            ..base
        }
        .resolve(config)?;
        let (_, sf, tf) = run_case(&fe, None, Keep::Signals)?.leading();
        println!(
            "  0.6 s at 62 m/s: Green's matrix {:.3} s, FE oracle ({} elements/bay) {:.2} s: {:.0} x faster; \
             max force {:.2} / {:.2} kN, effective {:.3} / {:.3} kN",
            tg,
            super::simulate::CaseArgs::default().fe_elements,
            tf,
            tf / tg,
            sg.max_force_n / 1e3,
            sf.max_force_n / 1e3,
            sg.effective_force_n / 1e3,
            sf.effective_force_n / 1e3
        );
    }

    if !args.no_sweep {
        let speeds: Vec<f64> = (20..=100).map(f64::from).collect();
        let t = Instant::now();
        let _ = sweep(
            config,
            Parameter::Speed,
            &speeds,
            &CaseArgs::default(),
            false,
        )?;
        println!(
            "  81-point speed sweep, 1 s each, all cores ({}), incl. grid: {:6.2} s (target < 3 s on 2 cores)",
            rayon::current_num_threads(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Seconds per step of `steps` steps solved [`STREAM_BLOCK`] at a time, as `simulate`, the
/// dataset and the node (in smaller chunks still) solve them. One call for all `steps` would
/// time the page faults of its chunk too (every channel of 200 000 samples: 27 MB of new
/// memory; 30-40 % of the figure on the EPYC).
fn seconds_per_step(solver: &mut GreensMatrixSolver, steps: usize) -> Result<StepTimes> {
    let mut blocks = Vec::new();
    let mut left = steps;
    while left > 0 {
        let block = left.min(STREAM_BLOCK);
        let t = Instant::now();
        std::hint::black_box(solver.advance(block)?);
        blocks.push((t.elapsed().as_secs_f64(), block));
        left -= block;
    }
    Ok(StepTimes::of(&blocks))
}

/// Seconds per step over a timing done in blocks: the mean (every block's time over every
/// step) and the median of the blocks' own seconds per step (what a block takes when the
/// machine's other work does not land in it: on the 2-vCPU machine here single timings of
/// 30 ms have differed by -13 .. +25 % within an hour, the median of 50 blocks by a few %).
#[derive(Debug, Clone, Copy)]
struct StepTimes {
    mean: f64,
    median: f64,
}

impl StepTimes {
    fn of(blocks: &[(f64, usize)]) -> Self {
        let seconds: f64 = blocks.iter().map(|b| b.0).sum();
        let steps: usize = blocks.iter().map(|b| b.1).sum();
        Self {
            mean: seconds / steps as f64,
            median: median(blocks.iter().map(|&(t, n)| t / n as f64).collect()),
        }
    }
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Seconds per step of two solvers, `steps` steps each, timed in alternate blocks of
/// [`STREAM_BLOCK`] steps (one block of `a`, one of `b`, ...), and the median of the blocks'
/// ratios b / a.
fn paired_seconds_per_step(
    a: &mut GreensMatrixSolver,
    b: &mut GreensMatrixSolver,
    steps: usize,
) -> Result<(StepTimes, StepTimes, f64)> {
    let mut blocks = [Vec::new(), Vec::new()];
    let mut left = steps;
    while left > 0 {
        let block = left.min(STREAM_BLOCK);
        for (solver, times) in [&mut *a, &mut *b].into_iter().zip(&mut blocks) {
            let t = Instant::now();
            std::hint::black_box(solver.advance(block)?);
            times.push((t.elapsed().as_secs_f64(), block));
        }
        left -= block;
    }
    // The median of each pair's ratio: the two blocks of a pair ran within milliseconds.
    let ratio = median(
        blocks[0]
            .iter()
            .zip(&blocks[1])
            .map(|(&(ta, _), &(tb, _))| tb / ta)
            .collect(),
    );
    Ok((StepTimes::of(&blocks[0]), StepTimes::of(&blocks[1]), ratio))
}

/// Seconds for `samples` one-second dataset samples drawn with `seed` (after one sample that
/// builds the grid), and the mean time of a Green's matrix at 20 speeds of the same range.
fn dataset_seconds(
    config: &Config,
    grid: &RailGreenGrid,
    samples: u64,
    seed: u64,
) -> Result<(f64, f64)> {
    use super::dataset::Dataset;
    let spec = |n: u64| {
        serde_json::json!({
            "samples": n, "seed": seed, "duration": 1.0, "shard_size": n,
            "speed": {"uniform": [30.0, 80.0]},
            "defect": {"weights": {"polygon": 1, "flat": 1}},
        })
    };
    let dir = std::env::temp_dir().join(format!("wheelrail-bench-dataset-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Dataset::new(spec(1), config.clone())?.write_part(0, &dir, &|_| ())?;
    let dataset = Dataset::new(spec(samples), config.clone())?;
    let t = Instant::now();
    dataset.write_part(0, &dir, &|_| ())?;
    let seconds = t.elapsed().as_secs_f64();
    std::fs::remove_dir_all(&dir)?;
    let speeds: Vec<f64> = (0..20)
        .map(|k| 30.0 + 2.5 * k as f64 + 0.01 * seed as f64)
        .collect();
    let t = Instant::now();
    for &speed in &speeds {
        std::hint::black_box(grid.greens_matrix(speed, 0.0)?);
    }
    Ok((seconds, t.elapsed().as_secs_f64() / speeds.len() as f64))
}
