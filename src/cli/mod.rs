//! Subcommands of the `wheelrail` binary (also what the Python module parses its keywords with). The physics lives elsewhere in the library; these modules read
//! files, parse flags, print and plot.

pub mod bag;
pub mod bench;
pub mod bogie;
pub mod dataset;
pub mod modes;
pub mod node;
pub mod paper;
pub mod receptance;
pub mod simulate;
pub mod sweep;

use anyhow::{Context, Result};
use std::path::Path;
use wheelrail::config::Config;

/// The embedded default or the given file.
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    match path {
        Some(p) => Ok(Config::from_file(p)?),
        None => Ok(Config::paper_default()),
    }
}

/// The measured wheel profile of `--profile FILE` or, without the flag, of the config's
/// `excitation.profile_csv` (none if neither is given).
pub fn load_profile(config: &Config, flag: Option<&Path>) -> Result<Option<Vec<(f64, f64)>>> {
    let path = flag
        .map(Path::to_path_buf)
        .or_else(|| config.excitation.profile_csv.as_ref().map(Into::into));
    path.map(|p| {
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("reading wheel profile {}", p.display()))?;
        wheelrail::excitation::WheelDefects::parse_profile_csv(&text)
            .with_context(|| format!("wheel profile {}", p.display()))
    })
    .transpose()
}

/// The measured rail profile of `--rail-profile FILE` or of the config's
/// `excitation.rail.profile_csv`.
pub fn load_rail_profile(config: &Config, flag: Option<&Path>) -> Result<Option<Vec<(f64, f64)>>> {
    let path = flag
        .map(Path::to_path_buf)
        .or_else(|| config.excitation.rail.profile_csv.as_ref().map(Into::into));
    path.map(|p| {
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("reading rail profile {}", p.display()))?;
        wheelrail::excitation::RailIrregularity::parse_profile_csv(&text)
            .with_context(|| format!("rail profile {}", p.display()))
    })
    .transpose()
}

/// Writes JSON to stdout, pretty-printed.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    use std::io::Write;
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    match writeln!(std::io::stdout().lock(), "{text}") {
        // A reader that stopped reading (`| head`) is not an error of ours.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.context("writing JSON to stdout"),
    }
}

/// Parses `a,b,c` into numbers, naming the flag on error.
pub fn parse_list(flag: &str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|s| {
            let v: f64 = s
                .trim()
                .parse()
                .with_context(|| format!("{flag}: '{s}' is not a number"))?;
            anyhow::ensure!(v.is_finite(), "{flag}: {v} is not finite");
            Ok(v)
        })
        .collect()
}

/// Parses `start:stop:step` (inclusive) into points, naming the flag on error.
pub fn parse_range(flag: &str, text: &str) -> Result<Vec<f64>> {
    let parts = parse_list(flag, &text.replace(':', ","))?;
    anyhow::ensure!(
        parts.len() == 3,
        "{flag}: expected start:stop:step, found '{text}'"
    );
    let (a, b, s) = (parts[0], parts[1], parts[2]);
    anyhow::ensure!(
        s > 0.0 && b >= a,
        "{flag}: needs stop >= start and step > 0, found start {a}, stop {b}, step {s}"
    );
    let n = ((b - a) / s + 1e-9).floor() as usize;
    anyhow::ensure!(
        n < 100_000,
        "{flag}: {n} points is too many (at most 100000)"
    );
    Ok((0..=n).map(|k| a + k as f64 * s).collect())
}
