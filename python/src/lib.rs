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
use wheelrail::cli::dataset::{spec_from_toml, Dataset, PartEntry};
use wheelrail::cli::simulate::{case_json, run_case, run_signals, Case, CaseArgs, Keep};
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

/// Grids kept per process (~45 MB each at the defaults): a sweep over track parameters
/// builds one per track and keeps the last few, not all.
const KEPT_GRIDS: usize = 4;

/// The kept grids, and their keys oldest first.
#[derive(Default)]
struct Grids {
    cells: HashMap<String, GridCell>,
    order: std::collections::VecDeque<String>,
}

fn grids() -> &'static Mutex<Grids> {
    static GRIDS: OnceLock<Mutex<Grids>> = OnceLock::new();
    GRIDS.get_or_init(Default::default)
}

/// Grids built in this process so far.
static BUILT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The shared grid of a case (None for the FE oracle, which has no grid).
fn grid_for(case: &Case) -> anyhow::Result<Option<Arc<RailGreenGrid>>> {
    if !matches!(case.solver, SolverKind::GreensMatrix) {
        return Ok(None);
    }
    // Debug prints floats so that they read back exactly: equal keys, equal grids.
    let key = format!("{:?}|{:?}", case.model.track, case.model.numerics);
    let cell = {
        let mut g = grids().lock().unwrap_or_else(|e| e.into_inner());
        if !g.cells.contains_key(&key) {
            g.order.push_back(key.clone());
            while g.order.len() > KEPT_GRIDS {
                let oldest = g.order.pop_front().expect("non-empty");
                g.cells.remove(&oldest);
            }
        }
        g.cells.entry(key).or_default().clone()
    };
    let grid = cell.get_or_init(|| {
        BUILT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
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
    Chunk::CHANNELS
        .iter()
        .map(|&name| {
            let values = c.channel(name).expect("a channel of Chunk::CHANNELS");
            (name, values.iter().flat_map(|v| v.to_le_bytes()).collect())
        })
        .collect()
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
        let keep = if signals {
            Keep::Signals
        } else {
            Keep::Figures
        };
        let run = run_case(&case, grid, keep)?;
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
        .map_err(value_error)?;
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

/// The dataset of a spec (TOML text, or JSON of a dict) on a config; the last one is kept, so
/// that the parts of one dataset share its checks (and, through the crate, its grid).
fn dataset_of(
    spec_toml: Option<String>,
    spec_json: Option<String>,
    config_path: Option<String>,
    config_json: Option<String>,
) -> anyhow::Result<Arc<Dataset>> {
    type Last = Mutex<Option<(String, Arc<Dataset>)>>;
    static LAST: Last = Mutex::new(None);
    let key = format!("{spec_toml:?}|{spec_json:?}|{config_path:?}|{config_json:?}");
    let mut last = LAST.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((k, d)) = last.as_ref() {
        if *k == key {
            return Ok(d.clone());
        }
    }
    let source = match (spec_toml, spec_json) {
        (Some(text), _) => spec_from_toml(&text)?,
        (None, Some(text)) => {
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("spec: not a table: {e}"))?
        }
        (None, None) => anyhow::bail!("spec: none given"),
    };
    let d = Arc::new(Dataset::new(
        source,
        config(config_path.as_deref(), config_json.as_deref())?,
    )?);
    *last = Some((key, d.clone()));
    Ok(d)
}

fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(format!("{e:#}"))
}

/// The parts of a dataset (of shard (K, N), or all) to be made under `out` (refused if `out`
/// holds a dataset of another spec).
#[pyfunction]
#[pyo3(signature = (out, spec_toml=None, spec_json=None, config_path=None, config_json=None, shard=None))]
fn dataset_parts(
    out: String,
    spec_toml: Option<String>,
    spec_json: Option<String>,
    config_path: Option<String>,
    config_json: Option<String>,
    shard: Option<(u64, u64)>,
) -> PyResult<Vec<u64>> {
    let d = dataset_of(spec_toml, spec_json, config_path, config_json).map_err(value_error)?;
    let parts = d.shard_parts(shard).map_err(value_error)?;
    d.check_out(std::path::Path::new(&out))
        .map_err(value_error)?;
    Ok(parts)
}

/// Makes one part of a dataset under `out` (the GIL released); returns its manifest entry as
/// JSON.
#[pyfunction]
#[pyo3(signature = (part, out, spec_toml=None, spec_json=None, config_path=None, config_json=None))]
fn dataset_part(
    py: Python<'_>,
    part: u64,
    out: String,
    spec_toml: Option<String>,
    spec_json: Option<String>,
    config_path: Option<String>,
    config_json: Option<String>,
) -> PyResult<String> {
    py.detach(|| -> anyhow::Result<String> {
        let d = dataset_of(spec_toml, spec_json, config_path, config_json)?;
        anyhow::ensure!(
            part < d.spec.parts(),
            "part {part}: the dataset has {} part(s)",
            d.spec.parts()
        );
        let entry = d.write_part(part, std::path::Path::new(&out), &|_| ())?;
        Ok(serde_json::to_string(&entry)?)
    })
    .map_err(value_error)
}

/// Writes the manifest of the parts made (JSON list of entries); returns it as JSON.
#[pyfunction]
#[pyo3(signature = (parts_json, out, spec_toml=None, spec_json=None, config_path=None, config_json=None, shard=None))]
fn dataset_manifest(
    parts_json: String,
    out: String,
    spec_toml: Option<String>,
    spec_json: Option<String>,
    config_path: Option<String>,
    config_json: Option<String>,
    shard: Option<(u64, u64)>,
) -> PyResult<String> {
    let d = dataset_of(spec_toml, spec_json, config_path, config_json).map_err(value_error)?;
    let parts: Vec<PartEntry> =
        serde_json::from_str(&parts_json).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let manifest = d
        .write_manifest(std::path::Path::new(&out), shard, &parts)
        .map_err(value_error)?;
    Ok(manifest.to_string())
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
    BUILT.load(std::sync::atomic::Ordering::Relaxed)
}

/// Green's-function grids kept now (at most [`KEPT_GRIDS`]).
#[pyfunction]
fn grids_kept() -> usize {
    grids()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .cells
        .len()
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
    m.add_function(wrap_pyfunction!(grids_kept, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_toml, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_parts, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_part, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_manifest, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
