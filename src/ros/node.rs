//! The ROS 2 node `wheel_rail_sim`: speed and defect commands in; signal chunks, the virtual
//! axle-box accelerometer, the contact force, the speed and a status out; everything recorded
//! to MCAP. The solver runs in chunks paced against absolute wall-clock deadlines.
//!
//! Topics (relative to the namespace, `/wheel_rail` by default):
//!
//! | topic           | type                              | direction | rate            |
//! |-----------------|-----------------------------------|-----------|-----------------|
//! | `speed_cmd`     | std_msgs/msg/Float64 [m/s]        | in        | any             |
//! | `defect`        | wheel_rail_msgs/msg/PolygonalDefect | in      | any             |
//! | `wheel_defect`  | wheel_rail_msgs/msg/WheelDefect   | in        | any             |
//! | `rail_irregularity` | wheel_rail_msgs/msg/RailIrregularity | in | any            |
//! | `defect_events` | wheel_rail_msgs/msg/DefectEvent   | out       | per event       |
//! | `signals`       | wheel_rail_msgs/msg/SignalChunk   | out       | 2 per chunk and wheelset |
//! | `axle_box/imu`  | sensor_msgs/msg/Imu               | out       | node.imu.rate   |
//! | `contact_force` | geometry_msgs/msg/WrenchStamped   | out       | node.imu.rate   |
//!
//! With several wheelsets (`vehicle.wheelsets`): `axle_box_<k>/imu` and `contact_force_<k>`
//! for k = 1 (leading) .. N, `signals` carry the wheelset in `wheelset`, and `defect_<k>` /
//! `wheel_defect_<k>` address wheelset k (`defect` and `wheel_defect` reach all of them);
//! `status` follows the leading wheelset.
//! | `speed`         | std_msgs/msg/Float64 [m/s]        | out       | 1 per chunk     |
//! | `status`        | wheel_rail_msgs/msg/SimulationStatus | out    | 1 per chunk     |
//!
//! QoS: every publisher reliable, volatile, keep-last `node.qos_depth` (what a default rclpy
//! subscriber asks for; the writers of the 1 kHz topics keep 250 ms for retransmission). Each
//! input topic has two reliable readers, one volatile (matches any default publisher) and one
//! transient-local (also gets the kept sample of a latched publisher that spoke before the
//! node matched it); duplicates are dropped by writer and sequence number.
//!
//! Threads: the solver runs in its own thread, a chunk ahead ([`spawn_solver`]); the chunk loop
//! (validation of inputs, messages, publishing, recording) runs on the async runtime.

use super::commands::{check_defect, check_rail, check_speed, check_wheel_defect, Defect};
use super::msgs::{
    schema_text, to_cdr, DefectEvent, Float64, Interface, Log, PolygonalDefect,
    RailIrregularity as RailMsg, SimulationStatus, Time, WheelDefect,
};
use super::outputs::OutputBuilder;
use crate::analysis::RollingStats;
use crate::config::Config;
use crate::engine::{excitation_from_config, Chunk, EngineError, GreensMatrixSolver, Model};
use crate::excitation::{Excitation, RailIrregularity, WheelDefects};
use crate::record::{BagMetadata, BagOptions, BagWriter, QosProfile, TopicId, TopicInfo};
use crate::track::RailGreenGrid;
use ros2_client::qos::{Durability, History, QosProfile as Qos, WhenFull};
use ros2_client::{
    Context, Gid, MessageInfo, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    Subscription,
};
use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Errors that stop the node (bad input messages never do).
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("ROS 2: {0}")]
    Ros(String),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    Engine(#[from] crate::engine::EngineError),
    #[error(transparent)]
    Green(#[from] crate::track::green::GreenError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error(transparent)]
    Excitation(#[from] crate::excitation::ExcitationError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

fn ros_err(e: impl std::fmt::Display) -> NodeError {
    NodeError::Ros(e.to_string())
}

/// How this run of the node is set up (beyond the config).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// Bag directory to record to (None: no recording).
    pub bag: Option<PathBuf>,
    /// Live one-line status on the terminal.
    pub status_line: bool,
    /// A measured wheel profile (angle [rad], radius deviation [m]) to start from.
    pub profile: Option<Vec<(f64, f64)>>,
    /// A measured rail profile (position [m], height [m]).
    pub rail_profile: Option<Vec<(f64, f64)>>,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub chunks: u64,
    pub sim_time: f64,
    pub wall_time: f64,
    /// Wall-clock time spent in the solver [s].
    pub solver_time: f64,
    /// Wall-clock time spent building messages, publishing and recording [s].
    pub output_time: f64,
    pub overruns: u64,
    pub accepted_inputs: u64,
    pub refused_inputs: u64,
    pub messages_published: u64,
    /// CPU time of the whole process during the loop (user + system, all threads) [s].
    pub cpu_time: f64,
    /// Resident memory [bytes] against simulated time [s], sampled about once per wall second.
    pub memory: Vec<(f64, u64)>,
    pub bag: Option<(PathBuf, BagMetadata)>,
}

/// CPU time of this process so far (user + system, all threads) [s].
fn process_cpu_time() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a rusage struct into the pointer it is given.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// Resident set size of this process [bytes] (0 where /proc is not available).
pub fn resident_memory() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |pages| {
            // SAFETY: sysconf only reads a system constant.
            pages * unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(1) as u64
        })
}

/// `ROS_DOMAIN_ID` (0 when unset), checked.
pub fn domain_id_from_env() -> Result<u16, crate::config::ConfigError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => match s.trim().parse::<u16>() {
            Ok(id) if id <= 232 => Ok(id),
            _ => Err(crate::config::ConfigError::OutOfRange {
                key: "ROS_DOMAIN_ID (environment)".into(),
                value: s,
                range: "[0, 232]".into(),
            }),
        },
    }
}

/// True when the environment asks ROS 2 to stay on this host.
pub fn localhost_from_env() -> bool {
    std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .is_ok_and(|v| v.eq_ignore_ascii_case("LOCALHOST"))
        || std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v == "1")
}

/// Runs the node until `node.duration` of simulated time has passed (0: forever) or SIGINT /
/// SIGTERM arrives; finalises the bag either way.
pub fn run(config: &Config, options: &RunOptions) -> Result<RunReport, NodeError> {
    keep_freed_memory_returnable();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    runtime.block_on(run_async(config, options))
}

/// glibc raises its mmap threshold each time a large block is freed, after which chunk-sized
/// buffers (signals, MCAP chunks, DDS samples) come from the heap arenas of three threads and
/// stay resident: measured 168 MB peak instead of 146 MB over 300 s as fast as possible. A
/// fixed 128 KiB threshold keeps large blocks in mmap, returned to the system when freed.
fn keep_freed_memory_returnable() {
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes allocator tuning parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn qos(depth: u32, transient_local: bool) -> Qos {
    Qos::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(if transient_local {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        })
        .history(History::KeepLast {
            depth: depth as usize,
        })
}

/// The DDS topic of a ROS topic name (absolute) for message type `M`.
fn create_topic<M: Interface>(
    node: &Node,
    name: &str,
    depth: u32,
) -> Result<rustdds::Topic, NodeError> {
    node.create_topic(
        &Name::parse(name).map_err(ros_err)?,
        MessageTypeName::new(M::package(), M::type_name()),
        &qos(depth, false),
    )
    .map_err(ros_err)
}

/// A published topic, optionally recorded.
struct Output<M: Interface> {
    publisher: Publisher<M>,
    recorded: Option<TopicId>,
}

/// A command topic: two readers and the last sequence number seen per writer.
struct Input<M> {
    readers: [Subscription<M>; 2],
    recorded: Option<TopicId>,
    last_seen: HashMap<Gid, i64>,
}

impl<M: 'static + serde::de::DeserializeOwned> Input<M> {
    /// Takes every new sample of both readers, without duplicates; Err for an undecodable one.
    fn take_all(&mut self) -> Vec<Result<(M, MessageInfo), String>> {
        let mut out = Vec::new();
        for reader in &self.readers {
            loop {
                match reader.take() {
                    Ok(Some((m, info))) => {
                        let seen = self.last_seen.entry(info.publisher_gid()).or_insert(0);
                        if info.sequence_number() > *seen {
                            *seen = info.sequence_number();
                            out.push(Ok((m, info)));
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        // The rest waits for the next chunk (no spinning on a reader that fails).
                        out.push(Err(e.to_string()));
                        break;
                    }
                }
            }
        }
        out
    }
}

/// Everything the running node owns.
/// Fields drop in declaration order: the publishers and subscriptions before the node, as
/// RustDDS wants for a clean shutdown.
struct Sim<'a> {
    config: &'a Config,
    bag: Option<BagWriter>,
    signals: Output<super::msgs::SignalChunk>,
    /// Per wheelset, leading first.
    imu: Vec<Output<super::msgs::Imu>>,
    contact_force: Vec<Output<super::msgs::WrenchStamped>>,
    speed: Output<Float64>,
    status: Output<SimulationStatus>,
    rosout_recorded: Option<TopicId>,
    speed_cmd: Input<Float64>,
    /// With the wheelset each reaches (None: all).
    defect: Vec<(Option<usize>, Input<PolygonalDefect>)>,
    wheel_defect: Vec<(Option<usize>, Input<WheelDefect>)>,
    rail_irregularity: Input<RailMsg>,
    defect_events: Output<DefectEvent>,
    node: Node,
    published: u64,
    publish_errors: u64,
    accepted: u64,
    refused: u64,
}

/// Writes to the bag; on a write error (disk full, ...) says so once and stops recording: the
/// bag is finished up to its last commit and the simulation and publishing go on.
fn record(
    bag: &mut Option<BagWriter>,
    topic: Option<TopicId>,
    log_time: u64,
    publish_time: u64,
    payload: &[u8],
) {
    let (Some(writer), Some(topic)) = (bag.as_mut(), topic) else {
        return;
    };
    if let Err(e) = writer.write(topic, log_time, publish_time, payload) {
        eprintln!(
            "{}error: recording to {} failed ({e}); recording stops, the simulation goes on",
            clear_line(),
            writer.directory().display()
        );
        *bag = None;
    }
}

/// Records a received input with its source timestamp as the publish time.
fn record_input<M: serde::Serialize>(
    bag: &mut Option<BagWriter>,
    topic: Option<TopicId>,
    msg: &M,
    info: &MessageInfo,
) {
    if topic.is_some() {
        let t = now_ns();
        let published = info
            .source_timestamp()
            .map(|s| s.to_nanos().max(0) as u64)
            .unwrap_or(t);
        record(bag, topic, t, published, &to_cdr(msg));
    }
}

/// Clears the live status line on a terminal before a message.
fn clear_line() -> &'static str {
    if std::io::stderr().is_terminal() {
        "\r\x1b[2K"
    } else {
        ""
    }
}

impl Sim<'_> {
    fn emit<M: Interface + Clone + 'static>(
        bag: &mut Option<BagWriter>,
        output: &Output<M>,
        message: M,
        published: &mut u64,
        errors: &mut u64,
    ) {
        if output.recorded.is_some() {
            let t = now_ns();
            record(bag, output.recorded, t, t, &to_cdr(&message));
        }
        match output.publisher.publish(message) {
            Ok(()) => *published += 1,
            Err(_) => *errors += 1,
        }
    }

    /// A warning on stderr, on /rosout and in the bag.
    fn warn(&mut self, text: &str) {
        eprintln!("{}warning: {text}", clear_line());
        let handle = self.node.logging_handle();
        ros2_client::rosout!(handle, ros2_client::ros2::LogLevel::Warn, "{}", text);
        if let Some(topic) = self.rosout_recorded {
            let t = now_ns();
            let log = Log {
                stamp: Time::from_nanos(t),
                level: 30,
                name: self.config.node.name.clone(),
                msg: text.to_string(),
                file: file!().into(),
                function: "wheel_rail_sim".into(),
                line: line!(),
            };
            record(&mut self.bag, Some(topic), t, t, &to_cdr(&log));
        }
    }

    /// Applies the commands received since the last chunk. A burst of messages of one kind is
    /// coalesced: every one is checked, counted and recorded, the last valid one is applied.
    fn apply_inputs(&mut self, solver: &std::sync::mpsc::Sender<Command>) {
        let limits = self.config.node.limits.clone();
        let radius = self.config.wheel.radius;
        // The last valid command of each kind (and target wheelset) wins.
        let mut last: Vec<Option<Command>> = Vec::new();
        let mut keep = |slot: usize, c: Command| {
            if last.len() <= slot {
                last.resize_with(slot + 1, || None);
            }
            last[slot] = Some(c);
        };
        for sample in self.speed_cmd.take_all() {
            let outcome = match sample {
                Ok((msg, info)) => {
                    self.record_input(self.speed_cmd.recorded, &msg, &info);
                    check_speed(msg.data, &limits)
                        .map_err(|e| e.to_string())
                        .map(|v| keep(0, Command::Speed(v)))
                }
                Err(e) => Err(format!("speed_cmd: cannot decode a message: {e}")),
            };
            self.count(outcome, "speed_cmd");
        }
        let mut outcomes = Vec::new();
        for (target, input) in &mut self.defect {
            let slot = 2 + 2 * target.map_or(0, |k| k + 1);
            for sample in input.take_all() {
                outcomes.push((
                    "defect",
                    match sample {
                        Ok((msg, info)) => {
                            record_input(&mut self.bag, input.recorded, &msg, &info);
                            check_defect(&msg, &limits)
                                .map_err(|e| e.to_string())
                                .map(|d| keep(slot, Command::Defect(*target, d)))
                        }
                        Err(e) => Err(format!("defect: cannot decode a message: {e}")),
                    },
                ));
            }
        }
        for (target, input) in &mut self.wheel_defect {
            let slot = 3 + 2 * target.map_or(0, |k| k + 1);
            for sample in input.take_all() {
                outcomes.push((
                    "wheel_defect",
                    match sample {
                        Ok((msg, info)) => {
                            record_input(&mut self.bag, input.recorded, &msg, &info);
                            check_wheel_defect(&msg, radius)
                                .map_err(|e| e.to_string())
                                .map(|w| keep(slot, Command::Wheel(*target, w)))
                        }
                        Err(e) => Err(format!("wheel_defect: cannot decode a message: {e}")),
                    },
                ));
            }
        }
        for (topic, outcome) in outcomes {
            self.count(outcome, topic);
        }
        for sample in self.rail_irregularity.take_all() {
            let outcome = match sample {
                Ok((msg, info)) => {
                    self.record_input(self.rail_irregularity.recorded, &msg, &info);
                    check_rail(&msg)
                        .map_err(|e| e.to_string())
                        .map(|r| keep(1, Command::Rail(Box::new(r))))
                }
                Err(e) => Err(format!("rail_irregularity: cannot decode a message: {e}")),
            };
            self.count(outcome, "rail_irregularity");
        }
        for command in last.into_iter().flatten() {
            let _ = solver.send(command);
        }
    }

    fn record_input<M: serde::Serialize>(
        &mut self,
        topic: Option<TopicId>,
        msg: &M,
        info: &MessageInfo,
    ) {
        record_input(&mut self.bag, topic, msg, info);
    }

    fn count(&mut self, outcome: Result<(), String>, topic: &str) {
        match outcome {
            Ok(()) => self.accepted += 1,
            Err(e) => {
                self.refused += 1;
                self.warn(&format!("refused {topic}: {e}; the last valid value stays"));
            }
        }
    }
}

async fn run_async(config: &Config, options: &RunOptions) -> Result<RunReport, NodeError> {
    let node_cfg = &config.node;
    // The bag first (a name in use is refused before anything runs), then the physics (the
    // grid takes a couple of seconds), then the network.
    let mut bag = match &options.bag {
        Some(dir) => Some(BagWriter::create(
            dir,
            BagOptions {
                chunk_size: node_cfg.record.chunk_size,
                compression_level: node_cfg.record.compression_level,
                compression_threads: node_cfg.record.compression_threads,
                flush_interval: node_cfg.record.flush_interval,
                split_size: node_cfg.record.split_size,
                split_duration: node_cfg.record.split_duration,
                ros_distro: "jazzy".into(),
            },
        )?),
        None => None,
    };
    let model = Model::from_config(config);
    let excitation = excitation_from_config(
        config,
        options.profile.as_deref(),
        options.rail_profile.as_deref(),
    )?;
    let n_axles = model.axles.len();
    let current = crate::engine::excitations_for(
        n_axles,
        &excitation,
        config.vehicle.defect_on.checked_sub(1),
    );
    let started = Instant::now();
    let grid = Arc::new(RailGreenGrid::build(&model.track, model.numerics)?);
    if options.status_line {
        eprintln!(
            "Green's function grid built in {:.1} s ({:.0} MB)",
            started.elapsed().as_secs_f64(),
            grid.memory_bytes() as f64 / 1e6
        );
    }
    let solver = GreensMatrixSolver::with_grid(model.clone(), grid, &current, config.run.speed)?;

    let context = if node_cfg.localhost_only || localhost_from_env() {
        let participant = rustdds::DomainParticipantBuilder::new(options.domain_id)
            .with_only_networks([std::net::Ipv4Addr::LOCALHOST])
            .build()
            .map_err(ros_err)?;
        Context::from_domain_participant(participant).map_err(ros_err)?
    } else {
        Context::with_options(ros2_client::ContextOptions::new().domain_id(options.domain_id))
            .map_err(ros_err)?
    };
    let mut node = context
        .new_node(
            NodeName::new(&node_cfg.namespace, &node_cfg.name).map_err(ros_err)?,
            NodeOptions::new().enable_rosout(true),
        )
        .map_err(ros_err)?;
    let spinner = node.spinner().map_err(ros_err)?;
    let spin_task = tokio::spawn(spinner.spin());

    let depth = node_cfg.qos_depth;
    let namespace = node_cfg.namespace.clone();
    let full = |relative: &str| format!("{}/{relative}", namespace.trim_end_matches('/'));
    let mut record_topic = |name: &str, type_name: &str, qos: QosProfile| -> Option<TopicId> {
        bag.as_mut().map(|b| {
            let (package, ty) = type_name.split_once('/').expect("package/Type");
            b.add_topic(
                TopicInfo {
                    name: name.to_string(),
                    type_name: format!("{package}/msg/{ty}"),
                    qos,
                },
                schema_text(type_name),
            )
        })
    };
    let input_qos = QosProfile::reliable_volatile(depth);

    // A writer keeps at least 250 ms of its messages for retransmission: a reliable writer
    // with a short history loses what a busy reader NACKs after it was overwritten.
    let kept = |rate: f64| depth.max((0.25 * rate).ceil() as u32);
    macro_rules! output {
        ($ty:ty, $relative:expr, $rate:expr) => {{
            let name = full($relative);
            let writer_depth = kept($rate);
            let topic = create_topic::<$ty>(&node, &name, writer_depth)?;
            Output::<$ty> {
                publisher: node.create_publisher(&topic, None).map_err(ros_err)?,
                recorded: record_topic(
                    &name,
                    <$ty>::NAME,
                    QosProfile::reliable_volatile(writer_depth),
                ),
            }
        }};
    }
    macro_rules! input {
        ($ty:ty, $relative:expr) => {{
            let name = full($relative);
            let topic = create_topic::<$ty>(&node, &name, depth)?;
            let volatile = node
                .create_subscription::<$ty>(&topic, Some(qos(depth, false)))
                .map_err(ros_err)?;
            let latched = node
                .create_subscription::<$ty>(&topic, Some(qos(depth, true)))
                .map_err(ros_err)?;
            Input::<$ty> {
                readers: [volatile, latched],
                // Recorded with the QoS the node's reader asked for (the sender's is unknown).
                recorded: record_topic(&name, <$ty>::NAME, input_qos),
                last_seen: HashMap::new(),
            }
        }};
    }
    let fs = config.numerics.sample_rate;
    let chunk_rate = 1.0 / node_cfg.chunk;
    let signals_rate =
        chunk_rate * (node_cfg.chunk * fs / node_cfg.signal_max_samples as f64).ceil();
    let signals = output!(super::msgs::SignalChunk, "signals", signals_rate);
    // One wheelset: axle_box/imu and contact_force; several: axle_box_<k>/imu and
    // contact_force_<k>, k = 1 (leading) .. N.
    let suffix = |k: usize| {
        if n_axles == 1 {
            String::new()
        } else {
            format!("_{}", k + 1)
        }
    };
    let mut imu = Vec::with_capacity(n_axles);
    let mut contact_force = Vec::with_capacity(n_axles);
    for k in 0..n_axles {
        imu.push(output!(
            super::msgs::Imu,
            &format!("axle_box{}/imu", suffix(k)),
            node_cfg.imu.rate
        ));
        contact_force.push(output!(
            super::msgs::WrenchStamped,
            &format!("contact_force{}", suffix(k)),
            node_cfg.imu.rate
        ));
    }
    let speed = output!(Float64, "speed", chunk_rate);
    let status = output!(SimulationStatus, "status", chunk_rate);
    let speed_cmd = input!(Float64, "speed_cmd");
    // `defect` and `wheel_defect` reach every wheelset; with several, `defect_<k>` and
    // `wheel_defect_<k>` reach wheelset k only.
    let mut defect = vec![(None, input!(PolygonalDefect, "defect"))];
    let mut wheel_defect = vec![(None, input!(WheelDefect, "wheel_defect"))];
    if n_axles > 1 {
        for k in 0..n_axles {
            defect.push((
                Some(k),
                input!(PolygonalDefect, &format!("defect{}", suffix(k))),
            ));
            wheel_defect.push((
                Some(k),
                input!(WheelDefect, &format!("wheel_defect{}", suffix(k))),
            ));
        }
    }
    let rail_irregularity = input!(RailMsg, "rail_irregularity");
    let defect_events = output!(DefectEvent, "defect_events", chunk_rate);
    let rosout_recorded = record_topic(
        "/rosout",
        "rcl_interfaces/Log",
        QosProfile {
            depth: 1000,
            reliable: true,
            transient_local: true,
        },
    );

    let mut sim = Sim {
        config,
        node,
        bag,
        signals,
        imu,
        contact_force,
        speed,
        status,
        rosout_recorded,
        speed_cmd,
        defect,
        wheel_defect,
        rail_irregularity,
        defect_events,
        published: 0,
        publish_errors: 0,
        accepted: 0,
        refused: 0,
    };
    let samples = (node_cfg.chunk * fs).round() as usize;
    let static_loads: Vec<f64> = solver.model().axles.iter().map(|a| a.static_load).collect();
    let (command_tx, command_rx) = std::sync::mpsc::channel();
    let (solved_tx, solved_rx) = tokio::sync::mpsc::channel(1);
    let solver_thread = spawn_solver(solver, current, samples, command_rx, solved_tx)?;
    let report = chunk_loop(&mut sim, command_tx, solved_rx, &static_loads, options).await;
    // The loop dropped the receiving end: the thread stops at its next chunk.
    let _ = solver_thread.join();

    // Finalise the bag whatever happened, then shut ROS down in order.
    let bag = sim.bag.take().map(|b| {
        let dir = b.directory().to_path_buf();
        b.finish().map(|m| (dir, m))
    });
    sim.node.stop_spinner();
    drop(sim);
    let _ = tokio::time::timeout(Duration::from_secs(2), spin_task).await;
    drop(context);
    let mut report = report?;
    report.bag = bag.transpose()?;
    Ok(report)
}

/// A validated command for the solver thread.
enum Command {
    Speed(f64),
    /// New harmonics (and radius) for one wheelset (0-based) or all (None).
    Defect(Option<usize>, Defect),
    /// New flats and measured wheel profile (its harmonics unused), likewise.
    Wheel(Option<usize>, WheelDefects),
    Rail(Box<RailIrregularity>),
}

/// A chunk from the solver thread.
struct Solved {
    /// One per wheelset, leading first.
    chunks: Vec<Chunk>,
    solve_time: f64,
    target_speed: f64,
    /// Defects that entered the contact during the chunk.
    events: Vec<crate::analysis::DefectEvent>,
    /// Commands the engine refused after validation (not expected: the limits are checked
    /// against the engine's ranges when the config is read).
    rejected: Vec<String>,
}

/// Runs the solver in its own thread, one chunk ahead of the publishing (a pipeline: on two
/// cores solving and publishing overlap). Commands apply at the next chunk the thread starts.
fn spawn_solver(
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

/// A wall-clock span, saturating at a century (the config keeps real runs far below it).
fn wall_seconds(seconds: f64) -> Duration {
    Duration::try_from_secs_f64(seconds).unwrap_or(Duration::from_secs(100 * 365 * 86_400))
}

/// Stops the loop on SIGINT or SIGTERM.
fn stop_on_signals() -> Result<Arc<AtomicBool>, NodeError> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    let mut int = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt())?;
    tokio::spawn(async move {
        tokio::select! {
            _ = term.recv() => {},
            _ = int.recv() => {},
        }
        flag.store(true, Ordering::SeqCst);
    });
    Ok(stop)
}

/// A message waiting for its publication time.
enum Pending {
    Signals(super::msgs::SignalChunk),
    /// Of wheelset k (0-based).
    Imu(usize, super::msgs::Imu, super::msgs::WrenchStamped),
    Speed(Float64),
    Status(SimulationStatus),
    Event(DefectEvent),
}

impl Sim<'_> {
    fn publish(&mut self, message: Pending) {
        let (p, e) = (&mut self.published, &mut self.publish_errors);
        match message {
            Pending::Signals(m) => Self::emit(&mut self.bag, &self.signals, m, p, e),
            Pending::Imu(k, imu, wrench) => {
                Self::emit(&mut self.bag, &self.imu[k], imu, p, e);
                Self::emit(&mut self.bag, &self.contact_force[k], wrench, p, e)
            }
            Pending::Speed(m) => Self::emit(&mut self.bag, &self.speed, m, p, e),
            Pending::Status(m) => Self::emit(&mut self.bag, &self.status, m, p, e),
            Pending::Event(m) => Self::emit(&mut self.bag, &self.defect_events, m, p, e),
        }
    }
}

/// The chunk loop. Chunk k covers simulated time [k T, (k+1) T); it is solved at the start
/// of its wall-clock slot `start + k T / rate_factor` (an absolute deadline: no drift), and
/// each message is published when the simulated time it depends on has come (the decimated
/// outputs in ticks of a few ms, so that a keep-last-10 subscriber loses nothing). With
/// rate factor 0 everything goes out at once. A chunk solved after the end of its slot is an
/// overrun: counted, reported, and nothing is dropped.
async fn chunk_loop(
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
    let paced = cfg.rate_factor > 0.0;
    let budget = if paced {
        chunk_time / cfg.rate_factor
    } else {
        0.0
    };
    // Publication tick: at most half a keep-last queue of decimated samples per wake-up.
    let tick =
        (0.5 * cfg.qos_depth as f64 / cfg.imu.rate / cfg.rate_factor.max(1e-9)).clamp(1e-3, 10e-3);
    let max_chunks = if cfg.duration > 0.0 {
        Some((cfg.duration / chunk_time).ceil() as u64)
    } else {
        None
    };
    let stop = stop_on_signals()?;
    let start_wall = Instant::now();
    let start_ns = now_ns() as i128;
    // Wall-clock time at which the simulation reaches sample `index`.
    let due = |index: u64| start_wall + wall_seconds(index as f64 / fs / cfg.rate_factor.max(1e-9));
    let mut outputs: Vec<OutputBuilder> = static_loads
        .iter()
        .enumerate()
        .map(|(k, &q0)| OutputBuilder::new(cfg, k as u32 + 1, fs, q0, start_ns))
        .collect();
    let mut stats = RollingStats::new(window_chunks);
    let mut status_line = StatusLine::new(options.status_line);
    let mut report = RunReport {
        chunks: 0,
        sim_time: 0.0,
        wall_time: 0.0,
        solver_time: 0.0,
        output_time: 0.0,
        overruns: 0,
        accepted_inputs: 0,
        refused_inputs: 0,
        messages_published: 0,
        cpu_time: 0.0,
        memory: vec![(0.0, resident_memory())],
        bag: None,
    };
    let cpu_start = process_cpu_time();
    let mut memory_sampled = Instant::now();
    let mut queue: Vec<(u64, Pending)> = Vec::new();
    let mut k: u64 = 0;
    while max_chunks.is_none_or(|m| k < m) && !stop.load(Ordering::SeqCst) {
        sim.apply_inputs(&commands);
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
        if paced && Instant::now() > start_wall + wall_seconds((k + 1) as f64 * budget) {
            report.overruns += 1;
        }
        let t1 = Instant::now();
        // The status and the terminal line follow the leading wheelset.
        let chunk = &chunks[0];
        stats.push(&chunk.force, &chunk.in_contact);
        for (w, (c, builder)) in chunks.iter().zip(&mut outputs).enumerate() {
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
        let last_index = chunk.first_index + chunk.len() as u64 - 1;
        let end_time = chunk.time(chunk.len() - 1);
        let speed_now = *chunk.speed.last().expect("non-empty chunk");
        queue.push((last_index, Pending::Speed(Float64 { data: speed_now })));
        let window = stats.stats();
        let wall = start_wall.elapsed().as_secs_f64();
        let status = SimulationStatus {
            header: super::msgs::Header {
                stamp: outputs[0].stamp(chunk.time(0)),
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
            chunk_budget: budget,
            overruns: report.overruns,
            refused_inputs: sim.refused,
            accepted_inputs: sim.accepted,
        };
        queue.push((last_index, Pending::Status(status)));
        queue.sort_by_key(|(ready, _)| *ready);
        report.solver_time += solve;
        report.output_time += t1.elapsed().as_secs_f64();

        // Publish as the simulated time of each message comes.
        let mut pending = std::mem::take(&mut queue).into_iter().peekable();
        let mut all_at_once = !paced;
        while let Some((ready, first)) = pending.next() {
            if !all_at_once {
                let at = due(ready);
                if at > Instant::now() {
                    tokio::time::sleep_until(tokio::time::Instant::from_std(at)).await;
                }
                // On a stop signal what was solved still goes out, at once.
                all_at_once = stop.load(Ordering::SeqCst);
            }
            let t = Instant::now();
            sim.publish(first);
            let horizon = due(ready) + Duration::from_secs_f64(tick);
            while let Some((_, m)) =
                pending.next_if(|(r, _)| all_at_once || due(*r) <= horizon.max(Instant::now()))
            {
                sim.publish(m);
            }
            report.output_time += t.elapsed().as_secs_f64();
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
        if !paced {
            tokio::task::yield_now().await;
        }
    }
    status_line.finish();
    if sim.publish_errors > 0 {
        eprintln!(
            "warning: {} messages could not be published",
            sim.publish_errors
        );
    }
    report.cpu_time = process_cpu_time() - cpu_start;
    report
        .memory
        .push((k as f64 * chunk_time, resident_memory()));
    report.chunks = k;
    report.sim_time = k as f64 * chunk_time;
    report.wall_time = start_wall.elapsed().as_secs_f64();
    report.accepted_inputs = sim.accepted;
    report.refused_inputs = sim.refused;
    report.messages_published = sim.published;
    Ok(report)
}

/// The one-line live status on a terminal (a plain line every 10 s otherwise).
struct StatusLine {
    enabled: bool,
    tty: bool,
    last: Option<Instant>,
}

impl StatusLine {
    fn new(enabled: bool) -> Self {
        Self {
            enabled,
            tty: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn update(
        &mut self,
        sim_time: f64,
        speed: f64,
        w: &crate::analysis::WindowStats,
        rtf: f64,
        bag: Option<u64>,
        overruns: u64,
        refused: u64,
    ) {
        let every = if self.tty { 0.25 } else { 10.0 };
        if !self.enabled || self.last.is_some_and(|t| t.elapsed().as_secs_f64() < every) {
            return;
        }
        self.last = Some(Instant::now());
        let bag = bag.map_or("off".to_string(), |b| format!("{:.1} MB", b as f64 / 1e6));
        let line = format!(
            "t {sim_time:8.2} s | V {speed:6.2} m/s | Q max {:6.1} min {:6.1} eff {:5.2} kN | {rtf:6.1}x real time | bag {bag} | overruns {overruns} | refused {refused}",
            w.max / 1e3,
            w.min / 1e3,
            w.effective / 1e3
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[2K{line}");
        } else {
            let _ = writeln!(err, "{line}");
        }
        let _ = err.flush();
    }

    fn finish(&self) {
        if self.enabled && self.tty {
            eprintln!();
        }
    }
}
