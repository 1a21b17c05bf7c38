//! `wheelrail dataset SPEC.toml --out DIR [--shard K/N]`: labelled samples for condition-
//! monitoring models. A spec of distributions (speed, wheel defect kind and size, rail
//! roughness, track parameters, sensor model) gives N samples, each the virtual axle-box
//! accelerometer (and any other channel) with its ground truth, written as Parquet parts with
//! a manifest. The Python module's `wheelrail.dataset` calls the same code, part by part.
//!
//! Part p holds samples `p * shard_size ..` (`part-<first sample>.parquet`); `--shard K/N`
//! makes the parts whose index is K-1 modulo N, so that any batch system (Slurm arrays,
//! Kubernetes indexed jobs) can split the work; the shards' files together are the whole
//! dataset's, byte for byte. The spec's layout is in the README ("Datasets").

pub mod parquet_part;
pub mod spec;

use crate::cli::simulate::run_signals;
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use parquet_part::Column;
use rayon::prelude::*;
use serde_json::{json, Value};
use spec::{DatasetSpec, Label, Sample};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use wheelrail::config::Config;
use wheelrail::engine::SolverKind;
use wheelrail::plot::{write_figure, Panel, Series, Style};
use wheelrail::sensor::{Accelerometer, SensorSpec};
use wheelrail::track::RailGreenGrid;

#[derive(Args)]
pub struct DatasetArgs {
    /// Dataset spec (TOML; the layout is in the README, "Datasets").
    pub spec: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Make shard K of N only (1-based): the parts whose index is K-1 modulo N.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Hide the progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// A figure of what was made (.png or .svg): each sample's largest contact force against
    /// its speed by defect kind, and the axle-box acceleration of the first sample of each
    /// kind.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// What the figure of `--plot` shows: every sample's (speed, largest force) by defect kind,
/// and the first sample of each kind's acceleration.
#[derive(Default)]
struct Overview {
    points: BTreeMap<String, Vec<(f64, f64)>>,
    first: BTreeMap<String, (u64, Vec<f64>, f64)>,
}

impl Overview {
    fn add(&mut self, s: &SampleSummary) {
        self.points
            .entry(s.defect.to_string())
            .or_default()
            .push((s.speed, s.max_force / 1e3));
        let first = self
            .first
            .entry(s.defect.to_string())
            .or_insert_with(|| (u64::MAX, Vec::new(), s.sample_rate));
        if s.index < first.0 {
            *first = (s.index, s.acceleration.to_vec(), s.sample_rate);
        }
    }

    fn write(&self, path: &Path) -> Result<()> {
        let traces: Vec<(String, Vec<(f64, f64)>)> = self
            .first
            .iter()
            .map(|(kind, (i, a, fs))| {
                let points = a
                    .iter()
                    .enumerate()
                    .map(|(k, &y)| (k as f64 / fs, y))
                    .collect();
                (format!("sample {i}: {kind}"), points)
            })
            .collect();
        let panels = [
            Panel {
                title: "largest contact force of each sample",
                x_label: "speed [m/s]",
                y_label: "max force [kN]",
                log_x: false,
                log_y: false,
                series: self
                    .points
                    .iter()
                    .map(|(kind, points)| Series {
                        name: kind,
                        points: points.clone(),
                        style: Style::Dots,
                    })
                    .collect(),
                markers: Vec::new(),
            },
            Panel {
                title: "axle-box acceleration, the first sample of each kind",
                x_label: "time [s]",
                y_label: "acceleration [m/s^2]",
                log_x: false,
                log_y: false,
                series: traces
                    .iter()
                    .map(|(name, points)| Series {
                        name,
                        points: points.clone(),
                        style: Style::Line,
                    })
                    .collect(),
                markers: Vec::new(),
            },
        ];
        Ok(write_figure(path, &panels)?)
    }
}

/// `K/N` with 1 <= K <= N.
pub fn parse_shard(text: &str) -> Result<(u64, u64)> {
    let parsed = text
        .split_once('/')
        .and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
    match parsed {
        Some((k, n)) if check_shard((k, n)).is_ok() => Ok((k, n)),
        _ => bail!("--shard {text}: expected K/N with 1 <= K <= N, e.g. 3/10"),
    }
}

/// Shard K of N is one of N (1-based).
fn check_shard((k, n): (u64, u64)) -> Result<()> {
    anyhow::ensure!(1 <= k && k <= n, "shard = {k}/{n}: needs 1 <= K <= N");
    Ok(())
}

/// A spec read from TOML text.
pub fn spec_from_toml(text: &str) -> Result<Value> {
    toml::from_str(text).map_err(|e| anyhow!("spec: not valid TOML: {e}"))
}

/// A dataset: its checked spec and the base config every sample starts from.
pub struct Dataset {
    pub spec: DatasetSpec,
    base: Config,
    base_table: toml::Table,
}

/// What the manifest says of one part.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PartEntry {
    pub file: String,
    pub first_sample: u64,
    pub samples: u64,
}

/// The Green's-function grid of the last track seen in this process (every part of a
/// dataset with a fixed track shares it; Dask workers keep it between parts).
fn grid_for(
    key: String,
    build: impl FnOnce() -> Result<RailGreenGrid>,
) -> Result<Arc<RailGreenGrid>> {
    static LAST: Mutex<Option<(String, Arc<RailGreenGrid>)>> = Mutex::new(None);
    let mut last = LAST.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((k, grid)) = last.as_ref() {
        if *k == key {
            return Ok(grid.clone());
        }
    }
    let grid = Arc::new(build()?);
    *last = Some((key, grid.clone()));
    Ok(grid)
}

/// One sample's columns: per wheelset (leading first) its channels, its accelerometer
/// output and its force extremes.
struct SampleOutput {
    wheelsets: Vec<WheelsetOutput>,
    sample_rate: f64,
    sensor_delay: Option<f64>,
    /// The leading wheelset's axle-box acceleration (for [`SampleSummary`]).
    acceleration: Vec<f64>,
}

/// What a caller of [`Dataset::write_part`] hears of each sample as it is done.
pub struct SampleSummary<'a> {
    pub index: u64,
    pub speed: f64,
    /// none, polygon or flat.
    pub defect: &'a str,
    /// The leading wheelset's largest contact force [N].
    pub max_force: f64,
    /// Its axle-box acceleration at the solver's rate [m/s^2].
    pub acceleration: &'a [f64],
    pub sample_rate: f64,
}

struct WheelsetOutput {
    channels: Vec<Vec<f64>>,
    accelerometer: Option<Vec<f64>>,
    max_force: f64,
    min_force: f64,
}

impl Dataset {
    /// `source`: the spec as a JSON value (from TOML or a Python dict); `base`: the config
    /// each sample starts from.
    pub fn new(source: Value, base: Config) -> Result<Self> {
        let base_table = toml::Table::try_from(&base).context("the base config as a table")?;
        let spec = DatasetSpec::parse(source, &base, &base_table)?;
        Ok(Self {
            spec,
            base,
            base_table,
        })
    }

    /// The parts of shard `shard` (K, N), or every part.
    pub fn shard_parts(&self, shard: Option<(u64, u64)>) -> Result<Vec<u64>> {
        shard.map(check_shard).transpose()?;
        Ok((0..self.spec.parts())
            .filter(|p| shard.is_none_or(|(k, n)| p % n == k - 1))
            .collect())
    }

    /// Sample i's config: the base with the spec's pre-roll and the sample's drawn keys.
    fn config(&self, sample: &Sample) -> Result<Config> {
        let mut config = if sample.overrides.is_empty() {
            self.base.clone()
        } else {
            let mut table = self.base_table.clone();
            for (key, value) in &sample.overrides {
                spec::set_config_key(&mut table, key, *value)?;
            }
            Config::from_toml_str(&toml::to_string(&table)?)?
        };
        config.run.preroll = self.spec.preroll;
        Ok(config)
    }

    fn run(&self, sample: &Sample) -> Result<SampleOutput> {
        let config = self.config(sample)?;
        let case = sample.case.resolve(&config)?;
        let grid = match case.solver {
            SolverKind::GreensMatrix => Some(grid_for(
                format!("{:?}|{:?}", case.model.track, case.model.numerics),
                || {
                    Ok(RailGreenGrid::build(
                        &case.model.track,
                        case.model.numerics,
                    )?)
                },
            )?),
            SolverKind::FiniteElement(_) => None,
        };
        let mut chunks = run_signals(&case, grid)?;
        let fs = config.numerics.sample_rate;
        let mut sensor_delay = None;
        let wheelsets = chunks
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let accelerometer = sample.sensor.map(|(rate, spec)| {
                    let factor = (fs / rate).round() as usize;
                    let passband = self.spec.sensor.as_ref().expect("drawn from it").passband;
                    // Each wheelset's sensor has noise of its own: seed + k.
                    let spec = SensorSpec {
                        seed: spec.seed + k as u64,
                        ..spec
                    };
                    let mut a = Accelerometer::new(fs, factor, passband, 0.0, Some(spec));
                    sensor_delay = Some(a.delay() as f64 / fs);
                    let mut out = Vec::with_capacity(c.len() / factor + 1);
                    a.process(&c.axle_box_acceleration, &mut out);
                    out
                });
                WheelsetOutput {
                    channels: self
                        .spec
                        .channels
                        .iter()
                        .map(|name| c.channel(name).expect("checked channel name"))
                        .collect(),
                    accelerometer,
                    max_force: c.force.iter().copied().fold(f64::MIN, f64::max),
                    min_force: c.force.iter().copied().fold(f64::MAX, f64::min),
                }
            })
            .collect();
        Ok(SampleOutput {
            wheelsets,
            sample_rate: fs,
            sensor_delay,
            acceleration: std::mem::take(&mut chunks[0].axle_box_acceleration),
        })
    }

    /// Makes part `part` under `out`; `done` hears of each sample when it is done.
    pub fn write_part(
        &self,
        part: u64,
        out: &Path,
        done: &(dyn Fn(&SampleSummary) + Sync),
    ) -> Result<PartEntry> {
        let range = self.spec.part_samples(part);
        let mut labels: Vec<(String, Column)> = Vec::new();
        let mut signals: Vec<(String, Column)> = Vec::new();
        for i in range.clone() {
            let sample = self.spec.sample(i);
            let output = self
                .run(&sample)
                .with_context(|| format!("sample {i} ({})", describe(&sample)))?;
            let defect = match label_of(&sample.labels, "defect") {
                Some(Label::Text(kind)) => kind.clone(),
                _ => String::new(),
            };
            done(&SampleSummary {
                index: i,
                speed: sample.case.speed.unwrap_or_default(),
                defect: &defect,
                max_force: output.wheelsets[0].max_force,
                acceleration: &output.acceleration,
                sample_rate: output.sample_rate,
            });
            let mut row: Vec<(String, Label)> = sample.labels;
            row.push((
                "sample_rate_hz".into(),
                Label::Int(output.sample_rate.round() as i64),
            ));
            if let Some(delay) = output.sensor_delay {
                row.push(("sensor_delay_s".into(), Label::Float(delay)));
            }
            let mut lists: Vec<(String, Vec<f64>)> = Vec::new();
            for (k, w) in output.wheelsets.into_iter().enumerate() {
                let name = |n: &str| {
                    if k == 0 {
                        n.to_string()
                    } else {
                        format!("wheelset{}.{n}", k + 1)
                    }
                };
                row.push((name("max_force_n"), Label::Float(w.max_force)));
                row.push((name("min_force_n"), Label::Float(w.min_force)));
                for (channel, values) in self.spec.channels.iter().zip(w.channels) {
                    lists.push((name(channel), values));
                }
                if let Some(values) = w.accelerometer {
                    lists.push((name("accelerometer_m_per_s2"), values));
                }
            }
            append_labels(&mut labels, row);
            append_lists(&mut signals, lists);
        }
        labels.extend(signals);
        let file = format!("part-{:06}.parquet", range.start);
        parquet_part::write(&out.join(&file), &labels)?;
        Ok(PartEntry {
            file,
            first_sample: range.start,
            samples: range.end - range.start,
        })
    }

    /// Refuses an output directory that holds the manifest of another spec (its parts would
    /// mix with these); one of the same spec (another shard, a rerun) is fine.
    pub fn check_out(&self, out: &Path) -> Result<()> {
        let Ok(entries) = std::fs::read_dir(out) else {
            return Ok(()); // not there yet
        };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if !(name.starts_with("_manifest") && name.ends_with(".json")) {
                continue;
            }
            let text = std::fs::read_to_string(entry.path())
                .with_context(|| format!("reading {}", entry.path().display()))?;
            let other: Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a manifest", entry.path().display()))?;
            if other.get("spec") != Some(&self.spec.source) {
                bail!(
                    "{} holds a dataset of another spec ({name}); its parts would mix with \
                     these: choose another --out or remove it",
                    out.display()
                );
            }
        }
        Ok(())
    }

    /// The manifest of the parts made (also written as `_manifest.json`, or
    /// `_manifest-K-of-N.json` for a shard; Parquet readers skip names starting with `_`).
    pub fn write_manifest(
        &self,
        out: &Path,
        shard: Option<(u64, u64)>,
        parts: &[PartEntry],
    ) -> Result<Value> {
        let manifest = json!({
            "wheelrail": env!("CARGO_PKG_VERSION"),
            "spec": self.spec.source,
            "shard": shard.map(|(k, n)| [k, n]),
            "samples": parts.iter().map(|p| p.samples).sum::<u64>(),
            "parts": parts,
        });
        let name = match shard {
            None => "_manifest.json".to_string(),
            Some((k, n)) => format!("_manifest-{k}-of-{n}.json"),
        };
        let path = out.join(name);
        std::fs::write(&path, serde_json::to_string_pretty(&manifest)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(manifest)
    }
}

fn label_of<'a>(labels: &'a [(String, Label)], key: &str) -> Option<&'a Label> {
    labels.iter().find(|(k, _)| k == key).map(|(_, v)| v)
}

/// What a sample is, for an error message: its labels that are set.
fn describe(s: &Sample) -> String {
    s.labels
        .iter()
        .skip(1)
        .filter_map(|(k, v)| match v {
            Label::Int(0) => None,
            Label::Float(x) if *x == 0.0 => None,
            Label::Text(x) if x.is_empty() || x == "none" => None,
            Label::Int(x) => Some(format!("{k} = {x}")),
            Label::Float(x) => Some(format!("{k} = {x}")),
            Label::Text(x) => Some(format!("{k} = {x}")),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn append_labels(columns: &mut Vec<(String, Column)>, row: Vec<(String, Label)>) {
    if columns.is_empty() {
        columns.extend(row.iter().map(|(name, v)| {
            let empty = match v {
                Label::Int(_) => Column::Int(Vec::new()),
                Label::Float(_) => Column::Float(Vec::new()),
                Label::Text(_) => Column::Text(Vec::new()),
            };
            (name.clone(), empty)
        }));
    }
    for ((_, column), (_, value)) in columns.iter_mut().zip(row) {
        match (column, value) {
            (Column::Int(c), Label::Int(v)) => c.push(v),
            (Column::Float(c), Label::Float(v)) => c.push(v),
            (Column::Text(c), Label::Text(v)) => c.push(v),
            _ => unreachable!("every sample of a spec has the same labels"),
        }
    }
}

fn append_lists(columns: &mut Vec<(String, Column)>, row: Vec<(String, Vec<f64>)>) {
    if columns.is_empty() {
        columns.extend(row.iter().map(|(name, _)| {
            let empty = Column::FloatList {
                values: Vec::new(),
                lengths: Vec::new(),
            };
            (name.clone(), empty)
        }));
    }
    for ((_, column), (_, v)) in columns.iter_mut().zip(row) {
        if let Column::FloatList { values, lengths } = column {
            lengths.push(v.len());
            values.extend(v);
        }
    }
}

pub fn run(config: &Config, args: &DatasetArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.spec)
        .with_context(|| format!("reading {}", args.spec.display()))?;
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    if let Some(path) = &args.plot {
        let ext = path.extension().and_then(|e| e.to_str());
        anyhow::ensure!(
            matches!(ext, Some("png" | "svg")),
            "--plot {}: unknown extension (use .png or .svg)",
            path.display()
        );
    }
    let dataset = Dataset::new(spec_from_toml(&text)?, config.clone())
        .with_context(|| format!("{}", args.spec.display()))?;
    dataset.check_out(&args.out)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let parts = dataset.shard_parts(shard)?;
    let samples: u64 = parts
        .iter()
        .map(|&p| dataset.spec.part_samples(p).count() as u64)
        .sum();
    let bar = if args.no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(samples)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "dataset [{bar:40}] {pos}/{len} samples, {elapsed} elapsed, ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let overview = Mutex::new(Overview::default());
    let started = std::time::Instant::now();
    let results: Vec<Result<PartEntry>> = parts
        .par_iter()
        .map(|&p| {
            dataset.write_part(p, &args.out, &|s| {
                bar.inc(1);
                if args.plot.is_some() {
                    overview.lock().unwrap_or_else(|e| e.into_inner()).add(s);
                }
            })
        })
        .collect();
    bar.finish_and_clear();
    let (written, failed): (Vec<_>, Vec<_>) = results.into_iter().partition(Result::is_ok);
    let written: Vec<PartEntry> = written.into_iter().map(Result::unwrap).collect();
    if let Some(Err(e)) = failed.into_iter().next() {
        return Err(e.context(format!(
            "{} part(s) written before the error are kept in {} (no manifest)",
            written.len(),
            args.out.display()
        )));
    }
    dataset.write_manifest(&args.out, shard, &written)?;
    if let Some(path) = &args.plot {
        overview
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .write(path)?;
        println!("figure: {}", path.display());
    }
    let seconds = started.elapsed().as_secs_f64();
    let simulated = samples as f64 * dataset.spec.duration;
    println!(
        "wrote {samples} samples in {} part(s) to {} ({seconds:.1} s, {:.1} x real time)",
        written.len(),
        args.out.display(),
        simulated / seconds
    );
    Ok(())
}
