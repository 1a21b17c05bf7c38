//! `wheelrail node` (the default command): the ROS 2 node. Flags override `[node]` of the
//! config; the topics and their types are listed in `--help`.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use wheelrail::config::Config;
use wheelrail::ros::args::RosArgs;
use wheelrail::ros::node::{domain_id_from_env, run as run_node, RunOptions};
use wheelrail::ros::parameters::NodeParameters;

#[derive(Args, Debug, Default, Clone)]
#[command(after_long_help = TOPICS_HELP)]
pub struct NodeArgs {
    /// Simulated seconds per wall-clock second; 0 = as fast as possible [node.rate_factor].
    #[arg(long, value_name = "FACTOR")]
    pub rate_factor: Option<f64>,
    /// Simulated time to run [s]; 0 = until Ctrl-C or SIGTERM [node.duration].
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Starting speed [m/s] (later: the speed_cmd topic) [run.speed].
    #[arg(long, value_name = "M_PER_S")]
    pub speed: Option<f64>,
    /// Wheelsets on the rail, the first leading [vehicle.wheelsets]; with several, the
    /// per-wheelset topics are axle_box_<k>/imu and contact_force_<k>.
    #[arg(long, value_name = "N")]
    pub wheelsets: Option<usize>,
    /// Distance between successive wheelsets [m] [vehicle.spacing].
    #[arg(long, value_name = "M")]
    pub spacing: Option<f64>,
    /// Namespace of the node and its topics [node.namespace].
    #[arg(long, value_name = "NS")]
    pub namespace: Option<String>,
    /// Keep DDS discovery and traffic on 127.0.0.1 [node.localhost_only].
    #[arg(long)]
    pub localhost_only: bool,
    /// Do not record a bag [node.record.enabled = false].
    #[arg(long)]
    pub no_record: bool,
    /// Parent directory of the bag [node.record.directory].
    #[arg(long, value_name = "DIR")]
    pub bag_dir: Option<PathBuf>,
    /// Bag name (a new directory under --bag-dir) [node.record.name].
    #[arg(long, value_name = "NAME")]
    pub bag_name: Option<String>,
    /// Start a new .mcap file at this size [MB] [node.record.split_size].
    #[arg(long, value_name = "MB")]
    pub split_size: Option<f64>,
    /// Start a new .mcap file after this long [s] [node.record.split_duration].
    #[arg(long, value_name = "SECONDS")]
    pub split_duration: Option<f64>,
    /// Output rate of axle_box/imu and contact_force [Hz] [node.imu.rate].
    #[arg(long, value_name = "HZ")]
    pub imu_rate: Option<f64>,
    /// Start from a measured wheel profile: CSV of angle [rad], radius deviation [m]
    /// [excitation.profile_csv]; later: the defect topic.
    #[arg(long, value_name = "CSV")]
    pub profile: Option<PathBuf>,
    /// Apply the accelerometer's sensor model [node.imu.sensor.enabled].
    #[arg(long)]
    pub sensor_model: bool,
    /// Do not publish /clock [node.clock_rate = 0].
    #[arg(long)]
    pub no_clock: bool,
    /// No live status line on the terminal.
    #[arg(long)]
    pub quiet: bool,
}

const TOPICS_HELP: &str = "\
Topics (under the namespace, default /wheel_rail):
  in   speed_cmd      std_msgs/msg/Float64              target speed [m/s], followed with run.max_acceleration
  in   defect         wheel_rail_msgs/msg/PolygonalDefect  harmonic orders, amplitudes [m], phases [rad],
                                                        wheel_radius [m] (0 = keep); applied at the next chunk
  in   wheel_defect   wheel_rail_msgs/msg/WheelDefect   flats (length, depth, start arc, rounded/new) and a
                                                        measured profile; replace the previous ones
  in   rail_irregularity wheel_rail_msgs/msg/RailIrregularity  joints/welds/squats/bumps, roughness spectra
                                                        and seeds, a measured rail profile
  out  signals        wheel_rail_msgs/msg/SignalChunk   every per-sample channel at the full sample rate
  out  axle_box/imu   sensor_msgs/msg/Imu               virtual axle-box accelerometer (REP-145, z up, gravity incl.)
  out  contact_force  geometry_msgs/msg/WrenchStamped   contact force Q in force.z [N], decimated like the IMU
  out  speed          std_msgs/msg/Float64              actual speed [m/s], one per chunk
  out  status         wheel_rail_msgs/msg/SimulationStatus  rolling force statistics, real-time factor, overruns,
                                                        refused inputs, one per chunk
  out  defect_events  wheel_rail_msgs/msg/DefectEvent   ground truth: a flat or rail defect entered the contact
                                                        (stamp, kind, id, position, wheel angle, revolution)
  out  /rosout        rcl_interfaces/msg/Log            refused inputs are logged here too
  out  /clock         rosgraph_msgs/msg/Clock           simulated time, the base of every stamp (node.clock_rate)
  out  /diagnostics   diagnostic_msgs/msg/DiagnosticArray  OK / WARN / ERROR with the reason, 1 Hz
Services: ~/pause (std_srvs/srv/SetBool), ~/reset (std_srvs/srv/Trigger), the parameter services.
Parameters (ros2 param describe lists ranges): speed, rate_factor, imu.sensor.*, use_sim_time
live; sample_rate, chunk, duration, wheelsets, spacing, imu.rate, record.enabled read-only.

ROS 2 arguments after the flags, as rcl takes them: --ros-args -r __ns:=/ns -r __node:=name
  -r from:=to -p name:=value --params-file FILE.yaml --log-level LEVEL [--]

Several wheelsets (--wheelsets N): axle_box_<k>/imu and contact_force_<k> (k = 1 leading .. N),
signals carry `wheelset`, defect_<k> / wheel_defect_<k> address wheelset k (defect and
wheel_defect reach all); status follows the leading wheelset.

QoS: reliable, volatile, keep-last node.qos_depth on every publisher; inputs accept volatile and
transient-local (latched) reliable publishers. Invalid inputs (NaN, inf, negative, beyond
[node.limits], empty or mismatched arrays) are refused with a warning; the last valid value stays.

Recording: bags/<name>/ with metadata.yaml and <name>_<i>.mcap (rosbag2 layout, zstd chunks),
valid after every commit (node.record.flush_interval) and finalised on Ctrl-C / SIGTERM.

Environment: ROS_DOMAIN_ID (0..232), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (= --localhost-only).
Every [node] parameter is documented in config/default.toml.";

/// Applies the flags to the config and validates the result.
pub fn configure(config: &Config, args: &NodeArgs) -> Result<Config> {
    let mut c = config.clone();
    if let Some(v) = args.speed {
        c.run.speed = v;
    }
    if let Some(v) = args.wheelsets {
        c.vehicle.wheelsets = v;
    }
    if let Some(v) = args.spacing {
        c.vehicle.spacing = v;
    }
    let n = &mut c.node;
    if let Some(v) = args.rate_factor {
        n.rate_factor = v;
    }
    if let Some(v) = args.duration {
        n.duration = v;
    }
    if let Some(v) = &args.namespace {
        n.namespace = v.clone();
    }
    n.localhost_only |= args.localhost_only;
    if args.no_record {
        n.record.enabled = false;
    }
    if let Some(v) = &args.bag_dir {
        n.record.directory = v.display().to_string();
    }
    if let Some(v) = &args.bag_name {
        n.record.name = v.clone();
    }
    if let Some(v) = args.split_size {
        anyhow::ensure!(
            v.is_finite() && v >= 0.0,
            "--split-size {v} is out of range: allowed >= 0 MB"
        );
        n.record.split_size = (v * 1e6) as u64;
    }
    if let Some(v) = args.split_duration {
        n.record.split_duration = v;
    }
    if let Some(v) = args.imu_rate {
        n.imu.rate = v;
    }
    n.imu.sensor.enabled |= args.sensor_model;
    if args.no_clock {
        n.clock_rate = 0.0;
    }
    c.validate()
        .context("invalid node settings (flags override [node])")?;
    Ok(c)
}

/// Applies `--ros-args` (namespace, node name, parameter overrides) on top of the flags.
pub fn configure_ros(config: &Config, ros: &RosArgs) -> Result<Config> {
    let mut c = config.clone();
    if let Some(ns) = &ros.namespace {
        c.node.namespace = ns.clone();
    }
    if let Some(name) = &ros.node_name {
        c.node.name = name.clone();
    }
    let fqn = format!("{}/{}", c.node.namespace.trim_end_matches('/'), c.node.name);
    let overrides = ros.parameters(&fqn)?;
    let (c, warnings) = NodeParameters::apply_overrides(&c, &overrides)
        .map_err(|e| anyhow::anyhow!("--ros-args: {e}"))?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    Ok(c)
}

pub fn run(config: &Config, args: &NodeArgs, ros: &RosArgs) -> Result<()> {
    let config = configure_ros(&configure(config, args)?, ros)?;
    let record = &config.node.record;
    let bag = record.enabled.then(|| {
        let name = if record.name.is_empty() {
            format!("wheelrail_{}", utc_stamp())
        } else {
            record.name.clone()
        };
        PathBuf::from(&record.directory).join(name)
    });
    let options = RunOptions {
        domain_id: domain_id_from_env()?,
        bag: bag.clone(),
        status_line: !args.quiet,
        profile: super::load_profile(&config, args.profile.as_deref())?,
        rail_profile: super::load_rail_profile(&config, None)?,
        ros_args: ros.clone(),
    };
    if !args.quiet {
        eprintln!(
            "wheelrail node {}/{} on ROS domain {}: {} m/s, chunk {} ms, rate factor {}{}; Ctrl-C stops",
            config.node.namespace.trim_end_matches('/'),
            config.node.name,
            options.domain_id,
            config.run.speed,
            config.node.chunk * 1e3,
            config.node.rate_factor,
            bag.as_ref().map_or(", not recording".to_string(), |b| format!(
                ", recording to {}",
                b.display()
            )),
        );
    }
    let report = run_node(&config, &options)?;
    let solver_share = report.solver_time / report.wall_time.max(1e-9) * 100.0;
    eprintln!(
        "stopped after {:.2} s simulated in {:.2} s ({:.1}x real time): {} chunks, {} overruns, \
         {} messages published ({} with no subscriber: recorded, not sent), inputs {} accepted / {} refused; solver {:.1} %, outputs {:.1} % and recording {:.1} % of the wall time (threads of their own)",
        report.sim_time,
        report.wall_time,
        report.sim_time / report.wall_time.max(1e-9),
        report.chunks,
        report.overruns,
        report.messages_published,
        report.messages_unsubscribed,
        report.accepted_inputs,
        report.refused_inputs,
        solver_share,
        report.output_time / report.wall_time.max(1e-9) * 100.0,
        report.recording_time / report.wall_time.max(1e-9) * 100.0,
    );
    if let Some((dir, meta)) = &report.bag {
        eprintln!(
            "bag {}: {} messages in {} file(s)",
            dir.display(),
            meta.message_count(),
            meta.files.len()
        );
    }
    Ok(())
}

/// `YYYYmmdd_HHMMSS` in UTC.
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}{m:02}{d:02}_{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Gregorian date of a day count since 1970-01-01 (H. Hinnant's civil_from_days).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(20_801), (2026, 12, 14));
    }
}
