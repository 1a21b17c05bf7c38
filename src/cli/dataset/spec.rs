//! The dataset spec: what a sample is drawn from, checked when it is read, and the draw of
//! sample i from its own generator (ChaCha8 keyed with the spec's seed and i), so that a
//! sample is the same whichever shard, process or machine makes it.

use crate::cli::simulate::CaseArgs;
use anyhow::{anyhow, bail, ensure, Context, Result};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde_json::{Map, Value};
use wheelrail::config::Config;
use wheelrail::sensor::SensorSpec;

/// The spec's top-level keys.
const KEYS: [&str; 12] = [
    "samples",
    "seed",
    "duration",
    "preroll",
    "shard_size",
    "channels",
    "wheelsets",
    "speed",
    "defect",
    "rail",
    "track",
    "sensor",
];

/// Pre-roll of a dataset sample unless the spec says [s]. Against the config's 0.5 s it moved
/// the extremes of a 1 s run (no settling time) by <= 8 N of 64-256 kN and the effective
/// force by <= 0.03 % (polygons of order 3 at 30 m/s and 20 at 70 m/s, a 50 mm flat at
/// 40 m/s); 0.02 s moved them by up to 560 N.
pub const DEFAULT_PREROLL: f64 = 0.05;

/// Upper bounds the spec checks before anything runs (the case's own checks still apply).
const MAX_SAMPLES: u64 = 1_000_000_000;
const MAX_DURATION: f64 = 1e5;

/// A value of the spec: fixed, or drawn per sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Always this number or text.
    Fixed(Value),
    /// Uniform on [lo, hi).
    Uniform(f64, f64),
    /// A whole number, uniform on lo ..= hi.
    Integers(i64, i64),
    /// One of these, equally likely.
    Choice(Vec<Value>),
}

impl Dist {
    fn parse(name: &str, v: &Value) -> Result<Self> {
        let pair = |name: &str, args: &Value| -> Result<(f64, f64)> {
            match args.as_array().map(|a| a.as_slice()) {
                Some([lo, hi]) => match (lo.as_f64(), hi.as_f64()) {
                    (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo <= hi => {
                        Ok((lo, hi))
                    }
                    _ => bail!("spec: {name} = {args}: needs [lo, hi] with finite lo <= hi"),
                },
                _ => bail!("spec: {name} = {args}: needs [lo, hi] with finite lo <= hi"),
            }
        };
        match v {
            Value::Number(_) | Value::String(_) => Ok(Self::Fixed(v.clone())),
            Value::Object(m) if m.len() == 1 => {
                let (kind, args) = m.iter().next().expect("one entry");
                let name = format!("{name}.{kind}");
                match kind.as_str() {
                    "uniform" => pair(&name, args).map(|(lo, hi)| Self::Uniform(lo, hi)),
                    "integers" => {
                        let (lo, hi) = pair(&name, args)?;
                        ensure!(
                            lo.fract() == 0.0 && hi.fract() == 0.0,
                            "spec: {name} = {args}: needs whole numbers"
                        );
                        Ok(Self::Integers(lo as i64, hi as i64))
                    }
                    "choice" => match args.as_array() {
                        Some(a)
                            if !a.is_empty()
                                && a.iter().all(|x| x.is_number() || x.is_string()) =>
                        {
                            Ok(Self::Choice(a.clone()))
                        }
                        _ => bail!("spec: {name} = {args}: needs a list of numbers or texts"),
                    },
                    other => bail!(
                        "spec: {name}: unknown distribution '{other}'; allowed uniform, integers, choice"
                    ),
                }
            }
            _ => bail!(
                "spec: {name} = {v}: needs a value or one of {{uniform = [lo, hi]}}, \
                 {{integers = [lo, hi]}}, {{choice = [...]}}"
            ),
        }
    }

    /// Every value the distribution can give, as far as a range check needs: the bounds of
    /// a range, each entry of a choice.
    fn support(&self) -> Vec<Value> {
        match self {
            Self::Fixed(v) => vec![v.clone()],
            Self::Uniform(lo, hi) => vec![Value::from(*lo), Value::from(*hi)],
            Self::Integers(lo, hi) => vec![Value::from(*lo), Value::from(*hi)],
            Self::Choice(values) => values.clone(),
        }
    }

    /// Refuses a distribution that can give a non-number or a number outside [min, max].
    fn check_numbers(&self, name: &str, min: f64, max: f64) -> Result<()> {
        for v in self.support() {
            let x = v
                .as_f64()
                .ok_or_else(|| anyhow!("spec: {name}: {v} is not a number"))?;
            wheelrail::range::check_range(&format!("spec: {name}"), x, min, max)?;
        }
        Ok(())
    }

    /// Refuses a distribution that can give a text not in `allowed`.
    fn check_texts(&self, name: &str, allowed: &[&str]) -> Result<()> {
        for v in self.support() {
            match v.as_str() {
                Some(s) if allowed.contains(&s) => {}
                _ => bail!("spec: {name}: {v}: allowed {}", allowed.join(", ")),
            }
        }
        Ok(())
    }

    fn draw(&self, rng: &mut ChaCha8Rng) -> Value {
        match self {
            Self::Fixed(v) => v.clone(),
            Self::Uniform(lo, hi) => Value::from(lo + (hi - lo) * rng.random::<f64>()),
            Self::Integers(lo, hi) => Value::from(rng.random_range(*lo..=*hi)),
            Self::Choice(values) => values[rng.random_range(0..values.len())].clone(),
        }
    }

    /// A number (checked when the spec was read).
    fn number(&self, rng: &mut ChaCha8Rng) -> f64 {
        self.draw(rng).as_f64().expect("checked: a number")
    }

    /// A text (checked when the spec was read).
    fn text(&self, rng: &mut ChaCha8Rng) -> String {
        self.draw(rng)
            .as_str()
            .expect("checked: a text")
            .to_string()
    }
}

/// What a sample's wheel has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DefectKind {
    None,
    Polygon,
    Flat,
}

impl DefectKind {
    const ALL: [(DefectKind, &'static str); 3] = [
        (DefectKind::None, "none"),
        (DefectKind::Polygon, "polygon"),
        (DefectKind::Flat, "flat"),
    ];

    fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(k, _)| *k == self)
            .expect("listed")
            .1
    }
}

/// `[defect]`: the kinds with their weights (in the fixed order of [`DefectKind::ALL`], so
/// that the draw does not depend on how the table was ordered) and each kind's sizes.
#[derive(Debug, Clone)]
pub struct DefectSpec {
    pub weights: Vec<(DefectKind, f64)>,
    pub polygon_order: Dist,
    pub polygon_amplitude: Dist,
    pub flat_length: Dist,
    pub flat_depth: Dist,
    pub flat_shape: Dist,
}

/// `[sensor]`: the virtual accelerometer of each sample (the node's sensor model,
/// `[node.imu.sensor]`), its output rate and its drawn properties.
#[derive(Debug, Clone)]
pub struct SensorDists {
    /// Output rate [Hz]: the solver's rate over a whole number >= 1.
    pub rate: f64,
    /// Flat band as a fraction of the output rate (the anti-alias filter's).
    pub passband: f64,
    pub noise_density: Dist,
    pub bandwidth: Dist,
    pub range: Dist,
    pub resolution: Dist,
}

/// A dataset spec, checked.
#[derive(Debug, Clone)]
pub struct DatasetSpec {
    /// The spec as given (for the manifest).
    pub source: Value,
    pub samples: u64,
    pub seed: u64,
    /// Simulated time per sample after the pre-roll [s].
    pub duration: f64,
    /// Pre-roll of each sample [s] (the excitation fades in over it).
    pub preroll: f64,
    pub shard_size: u64,
    /// Channels written per wheelset (names of `Chunk::CHANNELS`).
    pub channels: Vec<String>,
    pub wheelsets: Option<usize>,
    pub speed: Dist,
    pub defect: DefectSpec,
    pub roughness: Dist,
    /// Config keys drawn per sample (dotted, sorted).
    pub track: Vec<(String, Dist)>,
    pub sensor: Option<SensorDists>,
    /// Wheel radius of the base config [m] (a new flat's depth is its sagitta).
    pub wheel_radius: f64,
}

/// A label of a sample: one column of the dataset.
#[derive(Debug, Clone, PartialEq)]
pub enum Label {
    Int(i64),
    Float(f64),
    Text(String),
}

/// One sample, drawn: its case, its config, its sensor and its ground truth.
pub struct Sample {
    pub index: u64,
    pub case: CaseArgs,
    /// The config keys drawn for it (none: the base config).
    pub overrides: Vec<(String, f64)>,
    pub sensor: Option<(f64, SensorSpec)>,
    /// Column name and value, in the same order for every sample of a spec.
    pub labels: Vec<(String, Label)>,
}

fn table(spec: &Map<String, Value>, key: &str, allowed: &[&str]) -> Result<Map<String, Value>> {
    match spec.get(key) {
        None => Ok(Map::new()),
        Some(Value::Object(m)) => {
            if !allowed.is_empty() {
                if let Some(k) = m.keys().find(|k| !allowed.contains(&k.as_str())) {
                    bail!(
                        "spec: {key}.{k}: unknown key; allowed {}",
                        allowed.join(", ")
                    );
                }
            }
            Ok(m.clone())
        }
        Some(v) => bail!("spec: {key} = {v}: needs a table"),
    }
}

fn whole(spec: &Map<String, Value>, key: &str, default: u64, min: u64, max: u64) -> Result<u64> {
    let Some(v) = spec.get(key) else {
        return Ok(default);
    };
    match v.as_u64() {
        Some(n) if (min..=max).contains(&n) => Ok(n),
        _ => bail!("spec: {key} = {v}: needs a whole number in [{min}, {max}]"),
    }
}

fn number(spec: &Map<String, Value>, key: &str, default: f64, min: f64, max: f64) -> Result<f64> {
    let Some(v) = spec.get(key) else {
        return Ok(default);
    };
    let x = v
        .as_f64()
        .ok_or_else(|| anyhow!("spec: {key} = {v}: needs a number"))?;
    wheelrail::range::check_range(&format!("spec: {key}"), x, min, max)?;
    Ok(x)
}

fn dist(table: &Map<String, Value>, prefix: &str, key: &str, default: Value) -> Result<Dist> {
    let name = if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    };
    Dist::parse(&name, table.get(key).unwrap_or(&default))
}

/// Sets a dotted key of a config table to a number; refuses a key the config does not have
/// or one that is not a number.
pub fn set_config_key(config: &mut toml::Table, dotted: &str, value: f64) -> Result<()> {
    let not_a_key = || anyhow!("spec: track: '{dotted}' is not a config key");
    let (path, last) = dotted.rsplit_once('.').ok_or_else(not_a_key)?;
    let mut table = config;
    for part in path.split('.') {
        table = table
            .get_mut(part)
            .and_then(toml::Value::as_table_mut)
            .ok_or_else(not_a_key)?;
    }
    match table.get_mut(last) {
        Some(v @ (toml::Value::Float(_) | toml::Value::Integer(_))) => {
            *v = if matches!(v, toml::Value::Integer(_)) && value.fract() == 0.0 {
                toml::Value::Integer(value as i64)
            } else {
                toml::Value::Float(value)
            };
            Ok(())
        }
        Some(_) => bail!("spec: track: '{dotted}' is not a number in the config"),
        None => Err(not_a_key()),
    }
}

impl DatasetSpec {
    /// Reads a spec (a TOML text or a JSON object in the same layout) and checks it against
    /// the base config: every distribution's support, every config key it draws.
    pub fn parse(source: Value, base: &Config, base_table: &toml::Table) -> Result<Self> {
        let Value::Object(spec) = &source else {
            bail!("spec: needs a table, got {source}");
        };
        if let Some(k) = spec.keys().find(|k| !KEYS.contains(&k.as_str())) {
            bail!("spec: {k}: unknown key; allowed {}", KEYS.join(", "));
        }
        let samples = spec
            .get("samples")
            .ok_or_else(|| anyhow!("spec: samples: missing (the number of samples)"))?;
        let samples = match samples.as_u64() {
            Some(n) if (1..=MAX_SAMPLES).contains(&n) => n,
            _ => bail!("spec: samples = {samples}: needs a whole number in [1, {MAX_SAMPLES}]"),
        };
        // Every channel but the speed: a sample runs at one speed, its label.
        let allowed: Vec<&str> = wheelrail::engine::Chunk::CHANNELS
            .into_iter()
            .filter(|&c| c != "speed_m_per_s")
            .collect();
        let channels = match spec.get("channels") {
            None => vec!["axle_box_acceleration_m_per_s2".to_string()],
            Some(Value::Array(a)) if a == &[Value::from("all")] => {
                allowed.iter().map(|s| s.to_string()).collect()
            }
            Some(Value::Array(a)) => a
                .iter()
                .map(|c| match c.as_str() {
                    Some(name) if allowed.contains(&name) => Ok(name.to_string()),
                    Some("speed_m_per_s") => bail!(
                        "spec: channels: \"speed_m_per_s\" is the label of the sample's (constant) speed, not a channel here"
                    ),
                    _ => bail!(
                        "spec: channels: {c} is not a channel; allowed \"all\" or {}",
                        allowed.join(", ")
                    ),
                })
                .collect::<Result<_>>()?,
            Some(v) => bail!("spec: channels = {v}: needs a list of channel names"),
        };
        let wheelsets = match spec.get("wheelsets") {
            None => None,
            Some(_) => Some(whole(spec, "wheelsets", 1, 1, 16)? as usize),
        };
        let speed = dist(spec, "", "speed", Value::from(base.run.speed))?;
        speed.check_numbers("speed", 0.0, base.numerics.max_speed)?;

        let d = table(
            spec,
            "defect",
            &[
                "weights",
                "polygon_order",
                "polygon_amplitude",
                "flat_length",
                "flat_depth",
                "flat_shape",
            ],
        )?;
        let weights = match d.get("weights") {
            None => vec![(DefectKind::Polygon, 1.0)],
            Some(Value::Object(w)) => {
                if let Some(k) = w
                    .keys()
                    .find(|k| !DefectKind::ALL.iter().any(|(_, n)| n == k))
                {
                    bail!("spec: defect.weights.{k}: unknown defect; allowed none, polygon, flat");
                }
                let weights: Vec<_> = DefectKind::ALL
                    .iter()
                    .filter_map(|(kind, name)| w.get(*name).map(|v| (*kind, name, v)))
                    .map(|(kind, name, v)| match v.as_f64() {
                        Some(x) if x.is_finite() && x >= 0.0 => Ok((kind, x)),
                        _ => bail!("spec: defect.weights.{name} = {v}: needs a number >= 0"),
                    })
                    .collect::<Result<_>>()?;
                ensure!(
                    weights.iter().map(|(_, x)| x).sum::<f64>() > 0.0,
                    "spec: defect.weights: needs a positive sum"
                );
                weights
            }
            Some(v) => bail!("spec: defect.weights = {v}: needs a table of kind = weight"),
        };
        let defect = DefectSpec {
            weights,
            polygon_order: dist(&d, "defect", "polygon_order", Value::from(3))?,
            polygon_amplitude: dist(&d, "defect", "polygon_amplitude", Value::from(1e-4))?,
            flat_length: dist(&d, "defect", "flat_length", Value::from(0.04))?,
            flat_depth: dist(&d, "defect", "flat_depth", Value::from(5e-4))?,
            flat_shape: dist(&d, "defect", "flat_shape", Value::from("rounded"))?,
        };
        // The ranges the case itself accepts (it checks each sample again), so that a spec
        // that could draw a refused value is refused at once.
        use wheelrail::excitation::wheel::{
            MAX_FLAT_DEPTH, MAX_HARMONIC_AMPLITUDE, MAX_HARMONIC_ORDER,
        };
        defect.polygon_order.check_numbers(
            "defect.polygon_order",
            1.0,
            f64::from(MAX_HARMONIC_ORDER),
        )?;
        defect.polygon_amplitude.check_numbers(
            "defect.polygon_amplitude",
            0.0,
            MAX_HARMONIC_AMPLITUDE,
        )?;
        // A new flat may be as long as the radius, a rounded one longer; the radius bounds both.
        defect
            .flat_length
            .check_numbers("defect.flat_length", 1e-4, base.wheel.radius)?;
        defect
            .flat_depth
            .check_numbers("defect.flat_depth", 1e-7, MAX_FLAT_DEPTH)?;
        defect
            .flat_shape
            .check_texts("defect.flat_shape", &["rounded", "new"])?;

        let rail = table(spec, "rail", &["roughness"])?;
        let roughness = dist(&rail, "rail", "roughness", Value::from("none"))?;
        roughness.check_texts(
            "rail.roughness",
            &["none", "iso3095", "german-low", "german-high"],
        )?;

        let mut track: Vec<_> = table(spec, "track", &[])?
            .iter()
            .map(|(k, v)| Ok((k.clone(), Dist::parse(&format!("track.'{k}'"), v)?)))
            .collect::<Result<_>>()?;
        track.sort_by(|a, b| a.0.cmp(&b.0));
        for (key, dist) in &track {
            for v in dist.support() {
                let x = v
                    .as_f64()
                    .ok_or_else(|| anyhow!("spec: track.'{key}': {v} is not a number"))?;
                let mut t = base_table.clone();
                set_config_key(&mut t, key, x)?;
                Config::from_toml_str(&toml::to_string(&t)?)
                    .with_context(|| format!("spec: track.'{key}' = {v}"))?;
            }
        }

        let sensor = match spec.get("sensor") {
            None => None,
            Some(_) => {
                let s = table(
                    spec,
                    "sensor",
                    &["rate", "noise_density", "bandwidth", "range", "resolution"],
                )?;
                let fs = base.numerics.sample_rate;
                let rate = number(&s, "rate", base.node.imu.rate, 1.0, fs)?;
                let factor = fs / rate;
                ensure!(
                    (factor - factor.round()).abs() < 1e-9,
                    "spec: sensor.rate = {rate}: the solver's rate ({fs} Hz) over it must be a whole number"
                );
                let n = &base.node.imu.sensor;
                let sensor = SensorDists {
                    rate,
                    passband: base.node.imu.passband,
                    noise_density: dist(
                        &s,
                        "sensor",
                        "noise_density",
                        Value::from(n.noise_density),
                    )?,
                    bandwidth: dist(&s, "sensor", "bandwidth", Value::from(n.bandwidth))?,
                    range: dist(&s, "sensor", "range", Value::from(n.range))?,
                    resolution: dist(&s, "sensor", "resolution", Value::from(n.resolution))?,
                };
                sensor
                    .noise_density
                    .check_numbers("sensor.noise_density", 0.0, 10.0)?;
                sensor
                    .bandwidth
                    .check_numbers("sensor.bandwidth", 0.0, 1e6)?;
                sensor.range.check_numbers("sensor.range", 0.0, 1e6)?;
                sensor
                    .resolution
                    .check_numbers("sensor.resolution", 0.0, 1e3)?;
                Some(sensor)
            }
        };

        Ok(Self {
            samples,
            seed: whole(spec, "seed", 0, 0, u64::MAX)?,
            duration: number(spec, "duration", 1.0, 1e-3, MAX_DURATION)?,
            preroll: number(spec, "preroll", DEFAULT_PREROLL, 0.0, 10.0)?,
            shard_size: whole(spec, "shard_size", 100, 1, MAX_SAMPLES)?,
            channels,
            wheelsets,
            speed,
            defect,
            roughness,
            track,
            sensor,
            wheel_radius: base.wheel.radius,
            source,
        })
    }

    /// Parts (Parquet files) of the dataset.
    pub fn parts(&self) -> u64 {
        self.samples.div_ceil(self.shard_size)
    }

    /// The samples of part `part`.
    pub fn part_samples(&self, part: u64) -> std::ops::Range<u64> {
        let first = part * self.shard_size;
        first..(first + self.shard_size).min(self.samples)
    }

    /// Sample i, drawn from its own generator: ChaCha8 keyed with (seed, i).
    pub fn sample(&self, index: u64) -> Sample {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&self.seed.to_le_bytes());
        key[8..16].copy_from_slice(&index.to_le_bytes());
        let rng = &mut ChaCha8Rng::from_seed(key);
        let mut labels = vec![("sample".to_string(), Label::Int(index as i64))];
        let mut label = |name: &str, value: Label| labels.push((name.to_string(), value));
        let mut case = CaseArgs {
            duration: Some(self.duration),
            settle: Some(0.0),
            wheelsets: self.wheelsets,
            ..CaseArgs::default()
        };
        let speed = self.speed.number(rng);
        case.speed = Some(speed);
        label("speed_m_per_s", Label::Float(speed));

        let d = &self.defect;
        let total: f64 = d.weights.iter().map(|(_, w)| w).sum();
        let mut pick = rng.random::<f64>() * total;
        let kind = d
            .weights
            .iter()
            .find(|(_, w)| {
                pick -= w;
                pick < 0.0
            })
            .or(d.weights.iter().rfind(|(_, w)| *w > 0.0))
            .expect("a positive weight")
            .0;
        let (mut order, mut amplitude) = (0, 0.0);
        let (mut length, mut depth, mut start, mut shape) = (0.0, 0.0, 0.0, String::new());
        match kind {
            DefectKind::None => case.amplitude = Some(0.0),
            DefectKind::Polygon => {
                order = d.polygon_order.number(rng) as i64;
                amplitude = d.polygon_amplitude.number(rng);
                case.order = Some(order as u32);
                case.amplitude = Some(amplitude);
            }
            DefectKind::Flat => {
                length = d.flat_length.number(rng);
                depth = d.flat_depth.number(rng);
                shape = d.flat_shape.text(rng);
                // A new flat's depth is its chord's sagitta (the drawn depth is not used).
                if shape == "new" {
                    depth = wheelrail::excitation::sagitta(self.wheel_radius, length);
                }
                // Where on the tread the flat starts [m of arc from the contact at t = 0]:
                // anywhere on the circumference.
                start = rng.random::<f64>() * std::f64::consts::TAU * self.wheel_radius;
                case.amplitude = Some(0.0);
                case.flat = vec![format!("{length:?},{depth:?},{start:?}")];
                case.flat_shape = shape.clone();
            }
        }
        label("defect", Label::Text(kind.name().to_string()));
        label("polygon_order", Label::Int(order));
        label("polygon_amplitude_m", Label::Float(amplitude));
        label("flat_length_m", Label::Float(length));
        label("flat_depth_m", Label::Float(depth));
        label("flat_start_m", Label::Float(start));
        label("flat_shape", Label::Text(shape));

        let roughness = self.roughness.text(rng);
        let mut roughness_seed = 0;
        if roughness != "none" {
            roughness_seed = rng.random_range(0..1u64 << 31);
            case.roughness = Some(roughness.clone());
            case.roughness_seed = Some(roughness_seed);
        }
        label("roughness", Label::Text(roughness));
        label("roughness_seed", Label::Int(roughness_seed as i64));

        let overrides: Vec<_> = self
            .track
            .iter()
            .map(|(key, dist)| (key.clone(), dist.number(rng)))
            .collect();
        for (key, value) in &overrides {
            label(key, Label::Float(*value));
        }

        let sensor = self.sensor.as_ref().map(|s| {
            let spec = SensorSpec {
                noise_density: s.noise_density.number(rng),
                bandwidth: s.bandwidth.number(rng),
                range: s.range.number(rng),
                resolution: s.resolution.number(rng),
                seed: rng.random_range(0..1u64 << 31),
            };
            label("sensor_rate_hz", Label::Float(s.rate));
            label(
                "sensor_noise_density_m_per_s2_per_sqrt_hz",
                Label::Float(spec.noise_density),
            );
            label("sensor_bandwidth_hz", Label::Float(spec.bandwidth));
            label("sensor_range_m_per_s2", Label::Float(spec.range));
            label("sensor_resolution_m_per_s2", Label::Float(spec.resolution));
            label("sensor_seed", Label::Int(spec.seed as i64));
            (s.rate, spec)
        });
        Sample {
            index,
            case,
            overrides,
            sensor,
            labels,
        }
    }
}
