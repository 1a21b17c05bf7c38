//! The node's ROS 2 parameters (`ros2 param list/get/set/describe`): each one a key of the
//! config, checked by the config's own validation (so a parameter, a topic and a config file
//! never disagree on what is allowed). No network here: [`super::node`] serves them.
//!
//! Live parameters change the running simulation; read-only ones describe the static set-up
//! and can only be given at launch (`-p`, `--params-file`).

use super::args::Source;
use crate::config::Config;
use ros2_client::parameters::{raw, ParameterType, ParameterValue};

/// What a change of a live parameter does to the running node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effect {
    /// A new target speed for the solver (as `speed_cmd`).
    Speed,
    /// A new pacing rate.
    RateFactor,
    /// A new sensor model for the virtual accelerometer.
    Sensor,
    /// Nothing to do beyond storing it.
    Stored,
}

/// The numeric range a parameter announces in `describe`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Range {
    None,
    Integer(i64, i64),
    Double(f64, f64),
}

/// One declared parameter.
#[derive(Clone)]
struct Spec {
    name: &'static str,
    description: &'static str,
    kind: ParameterType,
    read_only: bool,
    constraints: &'static str,
    effect: Effect,
    range: fn(&Config) -> Range,
    get: fn(&State) -> ParameterValue,
    /// Writes a value of the right type (already coerced).
    set: fn(&mut State, &ParameterValue),
}

/// What the parameters read and write.
#[derive(Debug, Clone)]
struct State {
    config: Config,
    use_sim_time: bool,
}

fn double(v: &ParameterValue) -> f64 {
    match v {
        ParameterValue::Double(x) => *x,
        _ => unreachable!("coerced to a double"),
    }
}

fn integer(v: &ParameterValue) -> i64 {
    match v {
        ParameterValue::Integer(x) => *x,
        _ => unreachable!("coerced to an integer"),
    }
}

fn boolean(v: &ParameterValue) -> bool {
    match v {
        ParameterValue::Boolean(x) => *x,
        _ => unreachable!("coerced to a bool"),
    }
}

const NO_RANGE: fn(&Config) -> Range = |_| Range::None;

/// Every parameter of the node, live ones first.
fn specs() -> Vec<Spec> {
    use ParameterType as T;
    vec![
        Spec {
            name: "speed",
            description:
                "target speed [m/s], followed with run.max_acceleration (the same as speed_cmd)",
            kind: T::Double,
            read_only: false,
            constraints: "",
            effect: Effect::Speed,
            range: |c| Range::Double(0.0, c.node.limits.max_speed),
            get: |s| ParameterValue::Double(s.config.run.speed),
            set: |s, v| s.config.run.speed = double(v),
        },
        Spec {
            name: "rate_factor",
            description: "simulated seconds per wall-clock second; 0 = as fast as possible",
            kind: T::Double,
            read_only: false,
            constraints: "0, or 0.001 .. 1000",
            effect: Effect::RateFactor,
            range: |_| Range::Double(0.0, 1000.0),
            get: |s| ParameterValue::Double(s.config.node.rate_factor),
            set: |s, v| s.config.node.rate_factor = double(v),
        },
        Spec {
            name: "imu.sensor.enabled",
            description:
                "apply the accelerometer's sensor model (noise, bandwidth, range, resolution)",
            kind: T::Bool,
            read_only: false,
            constraints: "",
            effect: Effect::Sensor,
            range: NO_RANGE,
            get: |s| ParameterValue::Boolean(s.config.node.imu.sensor.enabled),
            set: |s, v| s.config.node.imu.sensor.enabled = boolean(v),
        },
        Spec {
            name: "imu.sensor.noise_density",
            description: "white noise density [m/s^2/sqrt(Hz)]; 0 = none",
            kind: T::Double,
            read_only: false,
            constraints: "",
            effect: Effect::Sensor,
            range: |_| Range::Double(0.0, 100.0),
            get: |s| ParameterValue::Double(s.config.node.imu.sensor.noise_density),
            set: |s, v| s.config.node.imu.sensor.noise_density = double(v),
        },
        Spec {
            name: "imu.sensor.bandwidth",
            description: "-3 dB bandwidth of the sensor [Hz] (2nd-order Butterworth); 0 = ideal",
            kind: T::Double,
            read_only: false,
            constraints: "",
            effect: Effect::Sensor,
            range: |_| Range::Double(0.0, 1e6),
            get: |s| ParameterValue::Double(s.config.node.imu.sensor.bandwidth),
            set: |s, v| s.config.node.imu.sensor.bandwidth = double(v),
        },
        Spec {
            name: "imu.sensor.range",
            description: "measuring range +-range [m/s^2]; 0 = unlimited",
            kind: T::Double,
            read_only: false,
            constraints: "",
            effect: Effect::Sensor,
            range: |_| Range::Double(0.0, 1e6),
            get: |s| ParameterValue::Double(s.config.node.imu.sensor.range),
            set: |s, v| s.config.node.imu.sensor.range = double(v),
        },
        Spec {
            name: "imu.sensor.resolution",
            description: "one LSB of the digitiser [m/s^2]; 0 = no quantisation",
            kind: T::Double,
            read_only: false,
            constraints: "",
            effect: Effect::Sensor,
            range: |_| Range::Double(0.0, 100.0),
            get: |s| ParameterValue::Double(s.config.node.imu.sensor.resolution),
            set: |s, v| s.config.node.imu.sensor.resolution = double(v),
        },
        Spec {
            name: "imu.sensor.seed",
            description: "seed of the noise generator (a change restarts the noise sequence)",
            kind: T::Integer,
            read_only: false,
            constraints: "",
            effect: Effect::Sensor,
            range: |_| Range::Integer(0, i64::MAX),
            get: |s| ParameterValue::Integer(s.config.node.imu.sensor.seed as i64),
            set: |s, v| s.config.node.imu.sensor.seed = integer(v) as u64,
        },
        Spec {
            name: "use_sim_time",
            description:
                "ROS 2 standard; this node is the clock source (/clock), so it has no effect",
            kind: T::Bool,
            read_only: false,
            constraints: "",
            effect: Effect::Stored,
            range: NO_RANGE,
            get: |s| ParameterValue::Boolean(s.use_sim_time),
            set: |s, v| s.use_sim_time = boolean(v),
        },
        Spec {
            name: "sample_rate",
            description: "solver sample rate [Hz] (numerics.sample_rate)",
            kind: T::Double,
            read_only: true,
            constraints: "",
            effect: Effect::Stored,
            range: |_| Range::Double(1000.0, 200_000.0),
            get: |s| ParameterValue::Double(s.config.numerics.sample_rate),
            set: |s, v| s.config.numerics.sample_rate = double(v),
        },
        Spec {
            name: "chunk",
            description: "simulated time solved per chunk [s] (node.chunk)",
            kind: T::Double,
            read_only: true,
            constraints: "",
            effect: Effect::Stored,
            range: |_| Range::Double(1e-3, 1.0),
            get: |s| ParameterValue::Double(s.config.node.chunk),
            set: |s, v| s.config.node.chunk = double(v),
        },
        Spec {
            name: "duration",
            description: "simulated time to run [s]; 0 = until stopped (node.duration)",
            kind: T::Double,
            read_only: true,
            constraints: "",
            effect: Effect::Stored,
            range: NO_RANGE,
            get: |s| ParameterValue::Double(s.config.node.duration),
            set: |s, v| s.config.node.duration = double(v),
        },
        Spec {
            name: "wheelsets",
            description: "wheelsets on the rail, the first leading (vehicle.wheelsets)",
            kind: T::Integer,
            read_only: true,
            constraints: "",
            effect: Effect::Stored,
            range: |_| Range::Integer(1, crate::config::MAX_WHEELSETS as i64),
            get: |s| ParameterValue::Integer(s.config.vehicle.wheelsets as i64),
            set: |s, v| {
                s.config.vehicle.wheelsets = integer(v).clamp(0, i64::from(u32::MAX)) as usize
            },
        },
        Spec {
            name: "spacing",
            description: "distance between successive wheelsets [m] (vehicle.spacing)",
            kind: T::Double,
            read_only: true,
            constraints: "",
            effect: Effect::Stored,
            range: NO_RANGE,
            get: |s| ParameterValue::Double(s.config.vehicle.spacing),
            set: |s, v| s.config.vehicle.spacing = double(v),
        },
        Spec {
            name: "imu.rate",
            description: "output rate of axle_box/imu and contact_force [Hz] (node.imu.rate)",
            kind: T::Double,
            read_only: true,
            constraints: "numerics.sample_rate / imu.rate must be a whole number",
            effect: Effect::Stored,
            range: |c| Range::Double(1.0, c.numerics.sample_rate / 2.0),
            get: |s| ParameterValue::Double(s.config.node.imu.rate),
            set: |s, v| s.config.node.imu.rate = double(v),
        },
        Spec {
            name: "record.enabled",
            description: "record every topic to an MCAP bag (node.record.enabled)",
            kind: T::Bool,
            read_only: true,
            constraints: "",
            effect: Effect::Stored,
            range: NO_RANGE,
            get: |s| ParameterValue::Boolean(s.config.node.record.enabled),
            set: |s, v| s.config.node.record.enabled = boolean(v),
        },
    ]
}

fn type_name(t: ParameterType) -> &'static str {
    match t {
        ParameterType::Bool => "a bool",
        ParameterType::Integer => "an integer",
        ParameterType::Double => "a double",
        ParameterType::String => "a string",
        _ => "a value",
    }
}

/// The value as the parameter's type: an integer is taken for a double, nothing else converts.
fn coerce(kind: ParameterType, v: &ParameterValue) -> Option<ParameterValue> {
    match (kind, v) {
        (ParameterType::Double, ParameterValue::Integer(i)) => {
            Some(ParameterValue::Double(*i as f64))
        }
        (k, v) if v.to_parameter_type() == k => Some(v.clone()),
        _ => None,
    }
}

fn show(v: &ParameterValue) -> String {
    match v {
        ParameterValue::NotSet => "(not set)".into(),
        ParameterValue::Boolean(b) => b.to_string(),
        ParameterValue::Integer(i) => i.to_string(),
        ParameterValue::Double(d) => crate::config::show(*d),
        ParameterValue::String(s) => format!("{s:?}"),
        other => format!("{other:?}"),
    }
}

/// The node's parameters and their current values.
#[derive(Clone)]
pub struct NodeParameters {
    specs: Vec<Spec>,
    state: State,
}

impl NodeParameters {
    /// The parameters of a node running `config`.
    pub fn new(config: &Config) -> Self {
        Self {
            specs: specs(),
            state: State {
                config: config.clone(),
                use_sim_time: false,
            },
        }
    }

    /// Applies launch-time overrides (read-only parameters included) to `config`; returns the
    /// new config and the warnings for names it ignored.
    pub fn apply_overrides(
        config: &Config,
        overrides: &[(String, ParameterValue, Source)],
    ) -> Result<(Config, Vec<String>), String> {
        let mut p = Self::new(config);
        let mut warnings = Vec::new();
        for (name, value, source) in overrides {
            // A params file's `/**` section may hold other nodes' parameters too.
            if !p.specs.iter().any(|s| s.name == name) && *source == Source::File {
                warnings.push(format!(
                    "the parameters file sets `{name}`, which this node does not declare; ignored"
                ));
                continue;
            }
            p.change(name, value, true)?;
        }
        Ok((p.state.config, warnings))
    }

    /// The config as the parameters have left it.
    pub fn config(&self) -> &Config {
        &self.state.config
    }

    /// Sets a parameter at run time; on success returns what the node must do.
    pub fn set(&mut self, name: &str, value: &ParameterValue) -> Result<Effect, String> {
        self.change(name, value, false)
    }

    /// Mirrors a change that came in on a topic (`speed_cmd`), checked there already.
    pub fn follow_speed(&mut self, speed: f64) -> Option<raw::Parameter> {
        (self.state.config.run.speed != speed).then(|| {
            self.state.config.run.speed = speed;
            raw::Parameter {
                name: "speed".into(),
                value: ParameterValue::Double(speed).into(),
            }
        })
    }

    fn change(
        &mut self,
        name: &str,
        value: &ParameterValue,
        at_launch: bool,
    ) -> Result<Effect, String> {
        let spec = self.specs.iter().find(|s| s.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.specs.iter().map(|s| s.name).collect();
            format!(
                "parameter `{name}` is not declared; declared: {}",
                names.join(", ")
            )
        })?;
        if spec.read_only && !at_launch {
            return Err(format!(
                "parameter `{name}` is read-only: give it at launch (--ros-args -p {name}:=VALUE or --params-file)"
            ));
        }
        let typed = coerce(spec.kind, value).ok_or_else(|| {
            format!(
                "parameter `{name}` must be {}, got {} {}",
                type_name(spec.kind),
                type_name(value.to_parameter_type()),
                show(value)
            )
        })?;
        let out_of_range = |range: String| {
            format!(
                "parameter `{name}` = {} is out of range: allowed {range}",
                show(&typed)
            )
        };
        match ((spec.range)(&self.state.config), &typed) {
            (Range::Double(lo, hi), ParameterValue::Double(x))
                if !(x.is_finite() && (lo..=hi).contains(x)) =>
            {
                return Err(out_of_range(format!(
                    "{} .. {}",
                    crate::config::show(lo),
                    crate::config::show(hi)
                )))
            }
            (Range::Integer(lo, hi), ParameterValue::Integer(x)) if !(lo..=hi).contains(x) => {
                return Err(out_of_range(format!("{lo} .. {hi}")))
            }
            _ => {}
        }
        let mut next = self.state.clone();
        (spec.set)(&mut next, &typed);
        next.config
            .validate()
            .map_err(|e| format!("parameter `{name}` = {}: {e}", show(&typed)))?;
        self.state = next;
        Ok(spec.effect)
    }

    /// The current value (NotSet for an unknown name, as `get_parameters` answers).
    pub fn get(&self, name: &str) -> ParameterValue {
        self.specs
            .iter()
            .find(|s| s.name == name)
            .map_or(ParameterValue::NotSet, |s| (s.get)(&self.state))
    }

    /// Every declared name.
    pub fn names(&self) -> Vec<String> {
        self.specs.iter().map(|s| s.name.to_string()).collect()
    }

    /// What `describe_parameters` answers for `name`.
    pub fn describe(&self, name: &str) -> raw::ParameterDescriptor {
        let Some(spec) = self.specs.iter().find(|s| s.name == name) else {
            return raw::ParameterDescriptor {
                name: name.into(),
                r#type: ParameterType::NotSet as u8,
                description: "not declared by this node".into(),
                additional_constraints: String::new(),
                read_only: true,
                dynamic_typing: false,
                floating_point_range: vec![],
                integer_range: vec![],
            };
        };
        let (floating_point_range, integer_range) = match (spec.range)(&self.state.config) {
            Range::None => (vec![], vec![]),
            Range::Double(from_value, to_value) => (
                vec![raw::FloatingPointRange {
                    from_value,
                    to_value,
                    step: 0.0,
                }],
                vec![],
            ),
            Range::Integer(from_value, to_value) => (
                vec![],
                vec![raw::IntegerRange {
                    from_value,
                    to_value,
                    step: 0,
                }],
            ),
        };
        raw::ParameterDescriptor {
            name: name.into(),
            r#type: spec.kind as u8,
            description: spec.description.into(),
            additional_constraints: spec.constraints.into(),
            read_only: spec.read_only,
            dynamic_typing: false,
            floating_point_range,
            integer_range,
        }
    }

    /// `list_parameters` with rclcpp's semantics: no prefixes lists names with fewer than
    /// `depth` dots (0: any), else names equal to or under a prefix within `depth` levels.
    pub fn list(&self, prefixes: &[String], depth: u64) -> (Vec<String>, Vec<String>) {
        let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut names = Vec::new();
        let mut found_prefixes: Vec<String> = Vec::new();
        for name in self.specs.iter().map(|s| s.name) {
            let listed = if prefixes.is_empty() {
                within(name)
            } else {
                prefixes.iter().any(|p| {
                    name == p
                        || name
                            .strip_prefix(p.as_str())
                            .and_then(|rest| rest.strip_prefix('.'))
                            .is_some_and(within)
                })
            };
            if listed {
                names.push(name.to_string());
                if let Some((ns, _)) = name.rsplit_once('.') {
                    if !found_prefixes.iter().any(|p| p == ns) {
                        found_prefixes.push(ns.to_string());
                    }
                }
            }
        }
        (names, found_prefixes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> NodeParameters {
        NodeParameters::new(&Config::paper_default())
    }

    #[test]
    fn every_value_reads_back_as_declared() {
        let p = params();
        for name in p.names() {
            let v = p.get(&name);
            let d = p.describe(&name);
            assert_eq!(v.to_parameter_type() as u8, d.r#type, "{name}");
            assert!(!d.description.is_empty(), "{name}");
        }
        assert_eq!(
            p.get("speed"),
            ParameterValue::Double(Config::paper_default().run.speed)
        );
        assert_eq!(p.get("nope"), ParameterValue::NotSet);
    }

    #[test]
    fn live_changes_are_checked_like_the_config() {
        let mut p = params();
        assert_eq!(
            p.set("speed", &ParameterValue::Double(55.0)),
            Ok(Effect::Speed)
        );
        assert_eq!(p.config().run.speed, 55.0);
        // An integer is taken for a double.
        assert_eq!(
            p.set("speed", &ParameterValue::Integer(40)),
            Ok(Effect::Speed)
        );
        assert_eq!(p.get("speed"), ParameterValue::Double(40.0));
        let max = Config::paper_default().node.limits.max_speed;
        let e = p
            .set("speed", &ParameterValue::Double(max + 1.0))
            .unwrap_err();
        assert!(
            e.contains("speed")
                && e.contains("out of range")
                && e.contains(&crate::config::show(max)),
            "{e}"
        );
        let e = p
            .set("speed", &ParameterValue::Double(f64::NAN))
            .unwrap_err();
        assert!(e.contains("NaN"), "{e}");
        let e = p
            .set("speed", &ParameterValue::String("fast".into()))
            .unwrap_err();
        assert!(
            e.contains("must be a double") && e.contains("\"fast\""),
            "{e}"
        );
        // The config's own rule: 0 or 0.001 .. 1000.
        let e = p
            .set("rate_factor", &ParameterValue::Double(1e-5))
            .unwrap_err();
        assert!(e.contains("node.rate_factor"), "{e}");
        assert_eq!(
            p.set("rate_factor", &ParameterValue::Double(0.0)),
            Ok(Effect::RateFactor)
        );
        let e = p
            .set("sample_rate", &ParameterValue::Double(10_000.0))
            .unwrap_err();
        assert!(e.contains("read-only"), "{e}");
        let e = p.set("bogus", &ParameterValue::Double(1.0)).unwrap_err();
        assert!(e.contains("not declared") && e.contains("speed"), "{e}");
        assert_eq!(
            p.get("speed"),
            ParameterValue::Double(40.0),
            "a refusal changes nothing"
        );
    }

    #[test]
    fn launch_overrides_reach_read_only_parameters() {
        let o = |n: &str, v, s| (n.to_string(), v, s);
        let (c, warnings) = NodeParameters::apply_overrides(
            &Config::paper_default(),
            &[
                o("speed", ParameterValue::Double(55.0), Source::CommandLine),
                o("wheelsets", ParameterValue::Integer(2), Source::File),
                o(
                    "other_nodes_param",
                    ParameterValue::Integer(2),
                    Source::File,
                ),
            ],
        )
        .unwrap();
        assert_eq!((c.run.speed, c.vehicle.wheelsets), (55.0, 2));
        assert_eq!(warnings.len(), 1);
        let e = NodeParameters::apply_overrides(
            &Config::paper_default(),
            &[o("sped", ParameterValue::Double(55.0), Source::CommandLine)],
        )
        .unwrap_err();
        assert!(e.contains("`sped` is not declared"), "{e}");
    }

    #[test]
    fn list_follows_rclcpp() {
        let p = params();
        let (names, prefixes) = p.list(&[], 0);
        assert_eq!(names.len(), p.names().len());
        assert!(prefixes.contains(&"imu.sensor".to_string()));
        let (names, _) = p.list(&["imu.sensor".into()], 0);
        assert!(names.iter().all(|n| n.starts_with("imu.sensor.")) && names.len() == 6);
        let (names, _) = p.list(&[], 1);
        assert!(names.iter().all(|n| !n.contains('.')));
    }
}
