//! `wheelrail._native`: the crate's simulation for Python. Keywords arrive as the CLI's long
//! flags and are parsed by the CLI's own parser, so a keyword means what the flag means and a
//! bad one gets the CLI's message; the summary is `simulate --json`'s object. The GIL is
//! released while the solver runs. The speed-independent Green's-function grid is built once
//! per track and numerics and process, and shared by every later call (threads included).

use clap::{CommandFactory, Parser};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use wheelrail::cli::simulate::{case_json, run_case, run_signals, Case, CaseArgs};
use wheelrail::config::Config;
use wheelrail::engine::{Chunk, SolverKind};
use wheelrail::track::RailGreenGrid;

/// The keywords of `wheelrail.simulate`: the flags of `wheelrail simulate` that describe a case.
#[derive(Parser)]
#[command(name = "wheelrail.simulate")]
struct Keywords {
    #[command(flatten)]
    case: CaseArgs,
}

/// One grid per (track, numerics), built by the first call that needs it.
type GridCell = Arc<OnceLock<Result<Arc<RailGreenGrid>, String>>>;

fn grids() -> &'static Mutex<HashMap<String, GridCell>> {
    static GRIDS: OnceLock<Mutex<HashMap<String, GridCell>>> = OnceLock::new();
    GRIDS.get_or_init(Default::default)
}

/// The shared grid of a case (None for the FE oracle, which has no grid).
fn grid_for(case: &Case) -> anyhow::Result<Option<Arc<RailGreenGrid>>> {
    if !matches!(case.solver, SolverKind::GreensMatrix) {
        return Ok(None);
    }
    // Debug prints floats so that they read back exactly: equal keys, equal grids.
    let key = format!("{:?}|{:?}", case.model.track, case.model.numerics);
    let cell = grids()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entry(key)
        .or_default()
        .clone();
    let grid = cell.get_or_init(|| {
        RailGreenGrid::build(&case.model.track, case.model.numerics)
            .map(Arc::new)
            .map_err(|e| e.to_string())
    });
    grid.clone().map(Some).map_err(anyhow::Error::msg)
}

/// The config: a TOML file, a JSON object in the layout of config/default.toml (a Python
/// dict), or the embedded default.
fn config(path: Option<&str>, json: Option<&str>) -> anyhow::Result<Config> {
    Ok(match (path, json) {
        (Some(p), _) => Config::from_file(std::path::Path::new(p))?,
        (None, Some(text)) => {
            let table: toml::Table = serde_json::from_str(text)
                .map_err(|e| anyhow::anyhow!("config: not a table of the config's layout: {e}"))?;
            Config::from_toml_str(&toml::to_string(&table)?)?
        }
        (None, None) => Config::paper_default(),
    })
}

/// Every channel of a chunk as little-endian float64 bytes, named with its unit.
fn channels(c: &Chunk) -> Vec<(&'static str, Vec<u8>)> {
    fn bytes(values: impl ExactSizeIterator<Item = f64>) -> Vec<u8> {
        let mut out = Vec::with_capacity(8 * values.len());
        for v in values {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }
    let n = c.len();
    vec![
        ("time_s", bytes((0..n).map(|i| c.time(i)))),
        ("contact_force_n", bytes(c.force.iter().copied())),
        (
            "wheel_displacement_m",
            bytes(c.wheel_displacement.iter().copied()),
        ),
        (
            "rail_displacement_m",
            bytes(c.rail_displacement.iter().copied()),
        ),
        ("deflection_m", bytes(c.deflection.iter().copied())),
        (
            "in_contact",
            bytes(c.in_contact.iter().map(|&b| f64::from(u8::from(b)))),
        ),
        (
            "axle_box_displacement_m",
            bytes(c.axle_box_displacement.iter().copied()),
        ),
        (
            "axle_box_velocity_m_per_s",
            bytes(c.axle_box_velocity.iter().copied()),
        ),
        (
            "axle_box_acceleration_m_per_s2",
            bytes(c.axle_box_acceleration.iter().copied()),
        ),
        ("speed_m_per_s", bytes(c.speed.iter().copied())),
        ("position_m", bytes(c.position.iter().copied())),
        ("wheel_angle_rad", bytes(c.wheel_angle.iter().copied())),
        ("revolution", bytes(c.revolution.iter().map(|&r| r as f64))),
        (
            "wheel_irregularity_m",
            bytes(c.wheel_irregularity.iter().copied()),
        ),
        (
            "rail_irregularity_m",
            bytes(c.rail_irregularity.iter().copied()),
        ),
        (
            "wheel_defect",
            bytes(c.wheel_defect.iter().map(|&d| f64::from(d))),
        ),
        (
            "rail_defect",
            bytes(c.rail_defect.iter().map(|&d| f64::from(d))),
        ),
    ]
}

/// Per wheelset, its named channels.
type Signals = Vec<Vec<(&'static str, Vec<u8>)>>;
type PySignals<'py> = Vec<Vec<(&'static str, Bound<'py, PyBytes>)>>;

/// Parses, runs and summarises one case.
fn run(
    argv: Vec<String>,
    config_path: Option<String>,
    config_json: Option<String>,
    signals: bool,
    summarize: bool,
) -> anyhow::Result<(String, Signals)> {
    let keywords =
        Keywords::try_parse_from(std::iter::once("wheelrail.simulate".to_string()).chain(argv))
            .map_err(|e| {
                // The first paragraph (no usage lines); names given as keywords, not flags.
                let text = e.render().to_string();
                let first = text.split("\n\n").next().unwrap_or_default();
                anyhow::anyhow!("{}", first.trim_start_matches("error: ").trim_end())
            })?;
    let config = config(config_path.as_deref(), config_json.as_deref())?;
    let case = keywords.case.resolve(&config)?;
    let grid = grid_for(&case)?;
    let (summary, chunks) = if summarize {
        let run = run_case(&case, grid)?;
        (
            serde_json::to_string(&case_json(&case, &run, true))?,
            run.chunks,
        )
    } else {
        // Signals only (a dataset sample): no analysis window to satisfy.
        ("null".to_string(), run_signals(&case, grid)?)
    };
    let signals = if signals {
        chunks.iter().map(channels).collect()
    } else {
        Vec::new()
    };
    Ok((summary, signals))
}

/// Runs a case: `argv` holds the CLI flags (`--speed=62`, ...). Returns the summary JSON
/// (`null` without `summarize`) and, per wheelset (leading first), its channels as float64
/// bytes.
#[pyfunction]
#[pyo3(signature = (argv, config_path=None, config_json=None, signals=true, summarize=true))]
fn simulate<'py>(
    py: Python<'py>,
    argv: Vec<String>,
    config_path: Option<String>,
    config_json: Option<String>,
    signals: bool,
    summarize: bool,
) -> PyResult<(String, PySignals<'py>)> {
    let (summary, chunks) = py
        .detach(|| run(argv, config_path, config_json, signals, summarize))
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
    let chunks = chunks
        .into_iter()
        .map(|c| {
            c.into_iter()
                .map(|(k, v)| (k, PyBytes::new(py, &v)))
                .collect()
        })
        .collect();
    Ok((summary, chunks))
}

/// The keyword names `simulate` takes (the CLI's long flags, `-` written `_`), with whether
/// each is a switch (no value) and whether it may repeat.
#[pyfunction]
fn keywords() -> Vec<(String, bool, bool)> {
    Keywords::command()
        .get_arguments()
        .filter_map(|a| {
            let long = a.get_long()?;
            let action = a.get_action();
            Some((
                long.replace('-', "_"),
                !action.takes_values(),
                matches!(action, clap::ArgAction::Append),
            ))
        })
        .collect()
}

/// Green's-function grids built in this process so far.
#[pyfunction]
fn grids_built() -> usize {
    grids()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .values()
        .filter(|c| c.get().is_some())
        .count()
}

/// The embedded default config (config/default.toml of the repository).
#[pyfunction]
fn default_config_toml() -> &'static str {
    wheelrail::config::DEFAULT_TOML
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(keywords, m)?)?;
    m.add_function(wrap_pyfunction!(grids_built, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_toml, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
