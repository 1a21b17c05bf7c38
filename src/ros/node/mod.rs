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
//! | `speed`         | std_msgs/msg/Float64 [m/s]        | out       | 1 per chunk     |
//! | `status`        | wheel_rail_msgs/msg/SimulationStatus | out    | 1 per chunk     |
//! | `/clock`        | rosgraph_msgs/msg/Clock           | out       | node.clock_rate of simulated time |
//! | `/diagnostics`  | diagnostic_msgs/msg/DiagnosticArray | out     | 1 Hz wall clock |
//! | `/parameter_events` | rcl_interfaces/msg/ParameterEvent | out   | per change      |
//!
//! Services under the node's name: `~/pause` (std_srvs/srv/SetBool), `~/reset`
//! (std_srvs/srv/Trigger) and the six parameter services ([`control`]). `--ros-args` remaps
//! apply to every topic name above and to the services (as in rcl: `-r ~/reset:=~/restart`).
//!
//! With several wheelsets (`vehicle.wheelsets`): `axle_box_<k>/imu` and `contact_force_<k>`
//! for k = 1 (leading) .. N, `signals` carry the wheelset in `wheelset`, and `defect_<k>` /
//! `wheel_defect_<k>` address wheelset k (`defect` and `wheel_defect` reach all of them);
//! `status` follows the leading wheelset.
//!
//! QoS: every publisher reliable, volatile, keep-last `node.qos_depth` (what a default rclpy
//! subscriber asks for; the writers of the 1 kHz topics keep 250 ms for retransmission). Each
//! input topic has two reliable readers, one volatile (matches any default publisher) and one
//! transient-local (also gets the kept sample of a latched publisher that spoke before the
//! node matched it); duplicates are dropped by writer and sequence number.
//!
//! Threads: the solver runs in its own thread, a chunk ahead ([`solver_thread`]); the chunk loop
//! (validation of inputs, messages, publishing) runs on the async runtime and hands the
//! encoded messages to the recorder's thread ([`recorder`]), which writes the bag.

mod chunk_loop;
pub mod control;
mod io;
mod recorder;
mod sim;
mod solver_thread;
mod status_line;
mod system;

pub use system::{domain_id_from_env, localhost_from_env, resident_memory};

use super::args::RosArgs;
use super::msgs::{
    schema_text, Clock, DefectEvent, DiagnosticArray, Float64, Interface, PolygonalDefect,
    RailIrregularity as RailMsg, SimulationStatus, WheelDefect,
};
use super::parameters::NodeParameters;
use crate::config::excitation_from_config;
use crate::config::Config;
use crate::engine::{GreensMatrixSolver, Model};
use crate::record::{BagMetadata, BagWriter, QosProfile, TopicId, TopicInfo};
use crate::track::RailGreenGrid;
use control::Control;
use io::{create_topic, qos, Input, Output, ReadHereToo};
use ros2_client::{Context, NodeName, NodeOptions};
use sim::Sim;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use system::keep_freed_memory_returnable;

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
    /// Topic remaps of `--ros-args` (the namespace and name are in the config already).
    pub ros_args: RosArgs,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub chunks: u64,
    pub sim_time: f64,
    pub wall_time: f64,
    /// Wall-clock time spent in the solver [s].
    pub solver_time: f64,
    /// Wall-clock time spent building messages, publishing them and handing them to the
    /// recorder [s].
    pub output_time: f64,
    /// Wall-clock time the recorder's thread spent writing the bag [s].
    pub recording_time: f64,
    pub overruns: u64,
    pub accepted_inputs: u64,
    pub refused_inputs: u64,
    pub messages_published: u64,
    /// Of them, those published while no subscription was matched to their topic: recorded,
    /// not handed to DDS.
    pub messages_unsubscribed: u64,
    /// CPU time of the whole process during the loop (user + system, all threads) [s].
    pub cpu_time: f64,
    /// Resident memory [bytes] against simulated time [s], sampled about once per wall second.
    pub memory: Vec<(f64, u64)>,
    pub bag: Option<(PathBuf, BagMetadata)>,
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

async fn run_async(config: &Config, options: &RunOptions) -> Result<RunReport, NodeError> {
    let node_cfg = &config.node;
    // The bag first (a name in use is refused before anything runs), then the physics (the
    // grid takes a couple of seconds), then the network.
    let mut bag = match &options.bag {
        Some(dir) => Some(BagWriter::create(dir, node_cfg.record.bag_options())?),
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
            // The parameter services are ours ([`control`]): they describe ranges and meanings.
            NodeOptions::new()
                .enable_rosout(options.ros_args.rosout.unwrap_or(true))
                .start_parameter_services(false),
        )
        .map_err(ros_err)?;
    let spinner = node.spinner().map_err(ros_err)?;
    let spin_task = tokio::spawn(spinner.spin());

    let depth = node_cfg.qos_depth;
    let full = |relative: &str| {
        options
            .ros_args
            .resolve_name(relative, &node_cfg.namespace, &node_cfg.name)
    };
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
                read_here_too: None,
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
    let clock = (node_cfg.clock_rate > 0.0).then_some(());
    let clock = match clock {
        Some(()) => Some(Output {
            read_here_too: Some(ReadHereToo::new(
                context.domain_participant(),
                &full("/clock"),
            )),
            ..output!(Clock, "/clock", node_cfg.clock_rate)
        }),
        None => None,
    };
    let diagnostics_topic = full("/diagnostics");
    let diagnostics_recorded = record_topic(
        &diagnostics_topic,
        DiagnosticArray::NAME,
        QosProfile::reliable_volatile(depth),
    );
    let fqn = format!(
        "{}/{}",
        node_cfg.namespace.trim_end_matches('/'),
        node_cfg.name
    );
    let control = Control::new(
        &mut node,
        &context,
        &fqn,
        &full,
        NodeParameters::new(config),
        &diagnostics_topic,
        depth,
    )?;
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
        bag: bag.map(recorder::Recorder::spawn).transpose()?,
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
        clock,
        control,
        diagnostics_recorded,
        recording_wanted: options.bag.is_some(),
        log_warnings: options
            .ros_args
            .log_level
            .is_none_or(|l| l <= super::args::LogLevel::Warn),
        counts: Default::default(),
        accepted: 0,
        refused: 0,
    };
    let samples = (node_cfg.chunk * fs).round() as usize;
    let static_loads: Vec<f64> = solver.model().axles.iter().map(|a| a.static_load).collect();
    let (command_tx, command_rx) = std::sync::mpsc::channel();
    let (solved_tx, solved_rx) = tokio::sync::mpsc::channel(1);
    let solver_thread = solver_thread::spawn(solver, current, samples, command_rx, solved_tx)?;
    let report = chunk_loop::run(&mut sim, command_tx, solved_rx, &static_loads, options).await;
    // The loop dropped the receiving end: the thread stops at its next chunk.
    let _ = solver_thread.join();

    // Finalise the bag whatever happened, then shut ROS down in order.
    let bag = sim.bag.take().and_then(|b| {
        let dir = b.directory().to_path_buf();
        b.finish().map(|m| m.map(|m| (dir, m)))
    });
    sim.node.stop_spinner();
    drop(sim);
    let _ = tokio::time::timeout(Duration::from_secs(2), spin_task).await;
    drop(context);
    let mut report = report?;
    report.bag = bag.transpose()?;
    Ok(report)
}
