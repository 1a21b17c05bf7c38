//! `wheelrail bag DIR`: what a recorded bag holds (like `ros2 bag info`, with every message
//! decoded), and a figure of its contact force, axle-box acceleration and speed.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use wheelrail::plot::{write_figure, Panel, Series, Style};
use wheelrail::record::read::{bag_files, read_bag};
use wheelrail::ros::msgs::{
    from_cdr, Float64, Imu, Log, PolygonalDefect, SignalChunk, SimulationStatus, WrenchStamped,
};

#[derive(Args)]
pub struct BagArgs {
    /// Bag directory (metadata.yaml and .mcap files), e.g. bags/sample_62mps.
    pub directory: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Draw contact force, axle-box acceleration and speed against time to FILE (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// Decodes a payload of a known schema; true if it decoded (or the type is not ours to check).
fn decodes(schema: &str, payload: &[u8]) -> bool {
    match schema {
        "wheel_rail_msgs/msg/SignalChunk" => from_cdr::<SignalChunk>(payload).is_some(),
        "wheel_rail_msgs/msg/SimulationStatus" => from_cdr::<SimulationStatus>(payload).is_some(),
        "wheel_rail_msgs/msg/PolygonalDefect" => from_cdr::<PolygonalDefect>(payload).is_some(),
        "sensor_msgs/msg/Imu" => from_cdr::<Imu>(payload).is_some(),
        "geometry_msgs/msg/WrenchStamped" => from_cdr::<WrenchStamped>(payload).is_some(),
        "std_msgs/msg/Float64" => from_cdr::<Float64>(payload).is_some(),
        "rcl_interfaces/msg/Log" => from_cdr::<Log>(payload).is_some(),
        _ => true,
    }
}

pub fn run(args: &BagArgs) -> Result<()> {
    let dir = &args.directory;
    let topics = read_bag(dir, |_, schema, _, payload| decodes(schema, payload))
        .with_context(|| format!("reading bag {}", dir.display()))?;
    let files = bag_files(dir)?;
    let bytes: u64 = files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let first = topics.values().map(|t| t.first_log_time).min().unwrap_or(0);
    let last = topics.values().map(|t| t.last_log_time).max().unwrap_or(0);
    let span = (last - first) as f64 * 1e-9;
    if args.json {
        super::print_json(&serde_json::json!({
            "directory": dir,
            "files": files,
            "bytes": bytes,
            "duration_s": span,
            "topics": topics,
        }))?;
    } else {
        println!(
            "bag {}: {} file(s), {:.2} MB, {:.2} s of log time",
            dir.display(),
            files.len(),
            bytes as f64 / 1e6,
            span
        );
        println!(
            "  {:<28} {:<38} {:>9} {:>10} {:>14}",
            "topic", "type", "messages", "rate [1/s]", "decode errors"
        );
        for (name, t) in &topics {
            let rate = if span > 0.0 {
                t.messages as f64 / span
            } else {
                0.0
            };
            println!(
                "  {:<28} {:<38} {:>9} {:>10.1} {:>14}",
                name, t.type_name, t.messages, rate, t.decode_errors
            );
        }
    }
    let errors: u64 = topics.values().map(|t| t.decode_errors).sum();
    anyhow::ensure!(errors == 0, "{errors} messages did not decode");
    if let Some(path) = &args.plot {
        plot(args, path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// About this many points per curve (the full-rate force is thinned by a stride).
const PLOT_POINTS: f64 = 20_000.0;

fn plot(args: &BagArgs, path: &std::path::Path) -> Result<()> {
    // First pass: the number of samples (for the stride) and the start of the simulation (the
    // stamp of sample 0), so that the time axis is the simulated time.
    let (mut samples, mut origin) = (0u64, None::<f64>);
    read_bag(&args.directory, |_, schema, _, payload| {
        if schema == "wheel_rail_msgs/msg/SignalChunk" {
            if let Some(s) = from_cdr::<SignalChunk>(payload) {
                samples += s.contact_force.len() as u64;
                origin.get_or_insert(
                    s.header.stamp.nanos() as f64 * 1e-9
                        - s.first_sample_index as f64 / s.sample_rate,
                );
            }
        }
        true
    })?;
    let Some(origin) = origin else {
        anyhow::bail!("{}: no /signals messages to plot", args.directory.display());
    };
    let seconds = |stamp: u64| stamp as f64 * 1e-9 - origin;
    let stride = ((samples as f64 / PLOT_POINTS).ceil() as u64).max(1);
    let (mut force, mut acceleration, mut speed) = (Vec::new(), Vec::new(), Vec::new());
    read_bag(&args.directory, |_, schema, _, payload| {
        match schema {
            "wheel_rail_msgs/msg/SignalChunk" => {
                if let Some(s) = from_cdr::<SignalChunk>(payload) {
                    let t0 = seconds(s.header.stamp.nanos());
                    for (i, q) in s.contact_force.iter().enumerate() {
                        if (s.first_sample_index + i as u64).is_multiple_of(stride) {
                            force.push((t0 + i as f64 / s.sample_rate, q / 1e3));
                        }
                    }
                    speed.push((t0, s.speed));
                }
            }
            "sensor_msgs/msg/Imu" => {
                if let Some(m) = from_cdr::<Imu>(payload) {
                    let t = seconds(m.header.stamp.nanos());
                    acceleration.push((t, m.linear_acceleration.z));
                }
            }
            _ => {}
        }
        true
    })?;
    let panel = |title, y_label, name, points| Panel {
        title,
        x_label: "simulated time [s]",
        y_label,
        log_x: false,
        log_y: false,
        series: vec![Series {
            name,
            points,
            style: Style::Line,
        }],
        markers: vec![],
    };
    write_figure(
        path,
        &[
            panel("Contact force (signals, 20 kHz)", "Q [kN]", "Q", force),
            panel(
                "Virtual axle-box accelerometer (axle_box/imu, z up, gravity included)",
                "a_z [m/s^2]",
                "a_z",
                acceleration,
            ),
            panel("Speed", "V [m/s]", "V", speed),
        ],
    )?;
    Ok(())
}
