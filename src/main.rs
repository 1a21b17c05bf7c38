//! `wheelrail`: the command line. Every subcommand runs on the embedded default configuration
//! (the paper's case) unless `--config FILE` is given.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use wheelrail::cli;

#[derive(Parser)]
#[command(
    name = "wheelrail",
    version,
    about = "Wheel/rail vibration from out-of-round wheels: an elastic wheelset on a ballasted \
             track, solved with the Green's matrix of the track",
    long_about = None
)]
struct Cli {
    /// Configuration file (TOML, the layout of config/default.toml); default: the embedded
    /// paper case.
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The ROS 2 node (the default): speed and defect in, signals, virtual axle-box
    /// accelerometer, contact force and status out, everything recorded to MCAP.
    Node(cli::node::NodeArgs),
    /// Symmetric modes of the wheelset: frequencies, modal masses (eq 18), axle-box ratios.
    Modes(cli::modes::ModesArgs),
    /// Track and wheel receptances (magnitude and phase) at mid-span and above a support.
    Receptance(cli::receptance::ReceptanceArgs),
    /// One run at constant speed: summary table, JSON, CSV time series, figures.
    Simulate(cli::simulate::SimulateArgs),
    /// A parameter sweep (speed or defect amplitude), parallel over the cores.
    Sweep(cli::sweep::SweepArgs),
    /// The paper's section-4 cases, our figures beside the paper's, and its five figures.
    Paper(cli::paper::PaperArgs),
    /// What a recorded bag holds (every message decoded), and a figure of it.
    Bag(cli::bag::BagArgs),
    /// Two wheelsets on one rail: a flat's effect on the trailing wheel, Q_eff vs speed.
    Bogie(cli::bogie::BogieArgs),
    /// Labelled samples for monitoring models (spec of distributions -> Parquet parts).
    Dataset(cli::dataset::DatasetArgs),
    /// Timings: Green's function grid, Green's matrix per speed, solvers, sweep.
    Bench(cli::bench::BenchArgs),
}

fn main() {
    // `--ros-args ... [--]` sections are the ROS 2 node's (rcl's syntax), whatever their place.
    let (args, ros_args) = match wheelrail::ros::args::split(std::env::args_os()) {
        Ok(split) => split,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let cli = Cli::parse_from(args);
    let is_node = matches!(cli.command, None | Some(Command::Node(_)));
    if !ros_args.is_empty() && !is_node {
        eprintln!("error: --ros-args is for `wheelrail node` only");
        std::process::exit(2);
    }
    let result = cli::load_config(cli.config.as_deref()).and_then(|config| match cli.command {
        None => cli::node::run(&config, &cli::node::NodeArgs::default(), &ros_args),
        Some(Command::Node(a)) => cli::node::run(&config, &a, &ros_args),
        Some(Command::Modes(a)) => cli::modes::run(&config, &a),
        Some(Command::Receptance(a)) => cli::receptance::run(&config, &a),
        Some(Command::Simulate(a)) => cli::simulate::run(&config, &a),
        Some(Command::Sweep(a)) => cli::sweep::run(&config, &a),
        Some(Command::Paper(a)) => cli::paper::run(&config, &a),
        Some(Command::Bench(a)) => cli::bench::run(&config, &a),
        Some(Command::Bag(a)) => cli::bag::run(&a),
        Some(Command::Bogie(a)) => cli::bogie::run(&config, &a),
        Some(Command::Dataset(a)) => cli::dataset::run(&config, &a),
    });
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}
