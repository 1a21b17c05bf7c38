//! The ROS 2 command-line arguments, as rcl parses them: everything between `--ros-args` and
//! `--` (or the end) is ours; there may be several such sections. `ros2 run` and `ros2 launch`
//! append them to the node's own flags.
//!
//! | argument                          | meaning                                              |
//! |-----------------------------------|------------------------------------------------------|
//! | `-r/--remap __ns:=/ns`            | namespace of the node and its relative topics        |
//! | `-r __node:=name` (`__name`)      | node name                                            |
//! | `-r from:=to`                     | topic or service remap (relative, absolute or `~/`)  |
//! | `-r node:from:=to`                | the same, only for a node of that name               |
//! | `-p/--param name:=value`          | parameter override, value read as YAML               |
//! | `--params-file FILE`              | `node: {ros__parameters: {...}}`, `/**` for any node |
//! | `--log-level [logger:=]level`     | debug, info, warn, error or fatal                    |
//! | `--enable-/--disable-rosout-logs` | log to /rosout or not                                |
//! | `--enable-/--disable-stdout-logs`, `--disable-external-lib-logs` | accepted, no effect here |
//!
//! Overrides apply in the order given (a later `-p` or file wins over an earlier one).

use ros2_client::parameters::ParameterValue;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// A command line that rcl would refuse, or a parameters file that cannot be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RosArgsError {
    #[error("--ros-args: {flag} needs a value ({expected})")]
    MissingValue {
        flag: String,
        expected: &'static str,
    },
    #[error("--ros-args: {flag} {value:?} is not valid: expected {expected}")]
    Invalid {
        flag: String,
        value: String,
        expected: &'static str,
    },
    #[error(
        "--ros-args: unknown argument {0:?}; allowed: -r/--remap, -p/--param, --params-file, \
         --log-level, --enable-rosout-logs, --disable-rosout-logs, --enable-stdout-logs, \
         --disable-stdout-logs, --disable-external-lib-logs; end the section with --"
    )]
    Unknown(String),
    #[error("--ros-args: {0} is not supported by this node")]
    Unsupported(String),
    #[error("--params-file {}: {reason}", path.display())]
    ParamsFile { path: PathBuf, reason: String },
    #[error("--ros-args: an argument is not valid UTF-8: {0:?}")]
    NotUtf8(OsString),
}

/// Severity of `--log-level`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LogLevel {
    Debug,
    Info,
    Warn,
    Error,
    Fatal,
}

/// A topic remap rule `from:=to`, for one node (by name) or all.
#[derive(Debug, Clone, PartialEq)]
pub struct Remap {
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// Where a parameter override came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// `-p name:=value`.
    CommandLine,
    /// `--params-file`.
    File,
}

/// What the `--ros-args` sections said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    pub namespace: Option<String>,
    pub node_name: Option<String>,
    pub remaps: Vec<Remap>,
    /// `-p` and `--params-file` in the order given; files are read by [`RosArgs::parameters`].
    overrides: Vec<Override>,
    pub log_level: Option<LogLevel>,
    pub rosout: Option<bool>,
}

#[derive(Debug, Clone, PartialEq)]
enum Override {
    Param(String, ParameterValue),
    File(PathBuf),
}

/// Splits the process arguments into the program's own and the ROS ones.
pub fn split(
    args: impl IntoIterator<Item = OsString>,
) -> Result<(Vec<OsString>, RosArgs), RosArgsError> {
    let mut own = Vec::new();
    let mut ros = RosArgs::default();
    let mut args = args.into_iter();
    while let Some(arg) = args.next() {
        if arg != "--ros-args" {
            own.push(arg);
            continue;
        }
        while let Some(arg) = args.next() {
            let arg = arg.into_string().map_err(RosArgsError::NotUtf8)?;
            let mut value = |expected| {
                args.next()
                    .ok_or_else(|| RosArgsError::MissingValue {
                        flag: arg.clone(),
                        expected,
                    })?
                    .into_string()
                    .map_err(RosArgsError::NotUtf8)
            };
            match arg.as_str() {
                "--" => break,
                "--ros-args" => {}
                "-r" | "--remap" => ros.remap(&value("from:=to")?)?,
                "-p" | "--param" => {
                    let v = value("name:=value")?;
                    let (name, text) = assignment(&arg, &v, "name:=value")?;
                    let value = parse_value(text).map_err(|_| RosArgsError::Invalid {
                        flag: arg.clone(),
                        value: v.clone(),
                        expected: "name:=value with a YAML value (bool, integer, float, string or a list of one of them)",
                    })?;
                    ros.overrides.push(Override::Param(name.to_string(), value));
                }
                "--params-file" => ros
                    .overrides
                    .push(Override::File(value("FILE.yaml")?.into())),
                "--log-level" => {
                    let v = value("[logger:=]debug|info|warn|error|fatal")?;
                    let level = v.rsplit_once(":=").map_or(v.as_str(), |(_, l)| l);
                    ros.log_level = Some(match level.to_ascii_lowercase().as_str() {
                        "debug" => LogLevel::Debug,
                        "info" => LogLevel::Info,
                        "warn" => LogLevel::Warn,
                        "error" => LogLevel::Error,
                        "fatal" => LogLevel::Fatal,
                        _ => {
                            return Err(RosArgsError::Invalid {
                                flag: arg,
                                value: v,
                                expected: "debug, info, warn, error or fatal",
                            })
                        }
                    });
                }
                "--enable-rosout-logs" => ros.rosout = Some(true),
                "--disable-rosout-logs" => ros.rosout = Some(false),
                "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--disable-external-lib-logs" => {}
                "-e" | "--enclave" | "--log-config-file" => {
                    return Err(RosArgsError::Unsupported(format!(
                        "{arg} (security enclaves and logging config files)"
                    )))
                }
                _ => return Err(RosArgsError::Unknown(arg)),
            }
        }
    }
    Ok((own, ros))
}

/// `name:=value` split at the first `:=`.
fn assignment<'a>(
    flag: &str,
    text: &'a str,
    expected: &'static str,
) -> Result<(&'a str, &'a str), RosArgsError> {
    match text.split_once(":=") {
        Some((name, value)) if !name.is_empty() => Ok((name, value)),
        _ => Err(RosArgsError::Invalid {
            flag: flag.to_string(),
            value: text.to_string(),
            expected,
        }),
    }
}

impl RosArgs {
    /// True when no `--ros-args` section said anything.
    pub fn is_empty(&self) -> bool {
        *self == RosArgs::default()
    }

    fn remap(&mut self, rule: &str) -> Result<(), RosArgsError> {
        let (left, to) = assignment("-r", rule, "from:=to, __ns:=/namespace or __node:=name")?;
        // A node-name prefix `node:from` (a topic name never holds ':').
        let (node, from) = match left.split_once(':') {
            Some((node, from)) => (Some(node.to_string()), from),
            None => (None, left),
        };
        let invalid = |expected| RosArgsError::Invalid {
            flag: "-r".into(),
            value: rule.into(),
            expected,
        };
        match from {
            "__ns" => {
                if !to.starts_with('/') || !valid_name(to.trim_start_matches('/'), true) {
                    return Err(invalid(
                        "__ns:=/absolute/namespace (letters, digits, _ and /)",
                    ));
                }
                self.namespace = Some(to.trim_end_matches('/').to_string())
                    .filter(|s| !s.is_empty())
                    .or(Some("/".into()));
            }
            "__node" | "__name" => {
                if !valid_name(to, false) {
                    return Err(invalid(
                        "__node:=name (letters, digits and _, not starting with a digit)",
                    ));
                }
                self.node_name = Some(to.to_string());
            }
            _ => {
                let topic = |s: &str| {
                    let body = s.strip_prefix("~/").or(s.strip_prefix('/')).unwrap_or(s);
                    valid_name(body, true)
                };
                if !topic(from) || !topic(to) {
                    return Err(invalid(
                        "from:=to with topic names (relative, /absolute or ~/private)",
                    ));
                }
                self.remaps.push(Remap {
                    node,
                    from: from.to_string(),
                    to: to.to_string(),
                });
            }
        }
        Ok(())
    }

    /// The topic or service a node named `node` in `namespace` uses for `name` (absolute, e.g.
    /// `/wheel_rail/speed_cmd`): the last matching remap wins, as in rcl.
    pub fn resolve_name(&self, name: &str, namespace: &str, node: &str) -> String {
        let expand = |s: &str| expand_name(s, namespace, node);
        let expanded = expand(name);
        self.remaps
            .iter()
            .rev()
            .filter(|r| r.node.as_deref().is_none_or(|n| n == node))
            .find(|r| expand(&r.from) == expanded)
            .map_or(expanded, |r| expand(&r.to))
    }

    /// The parameter overrides for the node with fully qualified name `fqn` (e.g.
    /// `/wheel_rail/wheel_rail_sim`), files read now, in the order given.
    pub fn parameters(
        &self,
        fqn: &str,
    ) -> Result<Vec<(String, ParameterValue, Source)>, RosArgsError> {
        let mut out = Vec::new();
        for o in &self.overrides {
            match o {
                Override::Param(name, value) => {
                    out.push((name.clone(), value.clone(), Source::CommandLine))
                }
                Override::File(path) => out.extend(
                    read_params_file(path, fqn)?
                        .into_iter()
                        .map(|(n, v)| (n, v, Source::File)),
                ),
            }
        }
        Ok(out)
    }
}

/// A name's tokens: letters, digits and `_`, not starting with a digit; `/` between tokens
/// when `slashes`.
fn valid_name(s: &str, slashes: bool) -> bool {
    let token = |t: &str| {
        !t.is_empty()
            && !t.starts_with(|c: char| c.is_ascii_digit())
            && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    if slashes {
        s.split('/').all(token)
    } else {
        token(s)
    }
}

/// An absolute name from a relative, absolute or private (`~/`) one.
fn expand_name(name: &str, namespace: &str, node: &str) -> String {
    let ns = namespace.trim_end_matches('/');
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix("~/") {
        format!("{ns}/{node}/{rest}")
    } else {
        format!("{ns}/{name}")
    }
}

/// A parameter value written as YAML (what `-p` and parameter files hold).
fn parse_value(text: &str) -> Result<ParameterValue, String> {
    let yaml: serde_yaml_ng::Value = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
    // An empty value is the empty string, as rcl reads `-p name:=`.
    yaml_value(&yaml).or_else(|e| {
        if text.is_empty() {
            Ok(ParameterValue::String(String::new()))
        } else {
            Err(e)
        }
    })
}

fn yaml_value(v: &serde_yaml_ng::Value) -> Result<ParameterValue, String> {
    use serde_yaml_ng::Value as Y;
    Ok(match v {
        Y::Bool(b) => ParameterValue::Boolean(*b),
        Y::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64().expect("i64")),
        Y::Number(n) => ParameterValue::Double(n.as_f64().ok_or("number out of range")?),
        Y::String(s) => ParameterValue::String(s.clone()),
        Y::Sequence(items) => {
            use ParameterValue as P;
            let values: Vec<P> = items.iter().map(yaml_value).collect::<Result<_, _>>()?;
            // Some(list) when every element converts; an empty list is one of doubles.
            fn every<T>(values: &[P], f: impl Fn(&P) -> Option<T>) -> Option<Vec<T>> {
                values.iter().map(f).collect()
            }
            if let Some(b) = every(&values, |v| match v {
                P::Boolean(b) => Some(*b),
                _ => None,
            })
            .filter(|v| !v.is_empty())
            {
                P::BooleanArray(b)
            } else if let Some(i) = every(&values, |v| match v {
                P::Integer(i) => Some(*i),
                _ => None,
            })
            .filter(|v| !v.is_empty())
            {
                P::IntegerArray(i)
            } else if let Some(d) = every(&values, |v| match v {
                P::Integer(i) => Some(*i as f64),
                P::Double(d) => Some(*d),
                _ => None,
            }) {
                P::DoubleArray(d)
            } else if let Some(s) = every(&values, |v| match v {
                P::String(s) => Some(s.clone()),
                _ => None,
            }) {
                P::StringArray(s)
            } else {
                return Err("a list must hold values of one type".into());
            }
        }
        Y::Null => return Err("no value".into()),
        Y::Mapping(_) | Y::Tagged(_) => return Err("a mapping is not a parameter value".into()),
    })
}

/// Whether a params-file key (`/**`, `/ns/node`, `node`, `/ns/*`, ...) names the node `fqn`.
/// `*` matches one name token, `**` any number of them; a key without a leading `/` names
/// the node in any namespace, as rcl reads it.
fn key_matches(key: &str, fqn: &str) -> bool {
    fn tokens_match(pattern: &[&str], name: &[&str]) -> bool {
        match pattern.split_first() {
            None => name.is_empty(),
            Some((&"**", rest)) => (0..=name.len()).any(|k| tokens_match(rest, &name[k..])),
            Some((p, rest)) => {
                name.first().is_some_and(|n| *p == "*" || p == n) && tokens_match(rest, &name[1..])
            }
        }
    }
    let name: Vec<&str> = fqn.trim_start_matches('/').split('/').collect();
    let pattern: Vec<&str> = key.trim_start_matches('/').split('/').collect();
    if key.starts_with('/') {
        tokens_match(&pattern, &name)
    } else {
        let mut any = vec!["**"];
        any.extend(pattern);
        tokens_match(&any, &name)
    }
}

/// The parameters a params file gives the node `fqn`; nested mappings become dotted names.
fn read_params_file(path: &Path, fqn: &str) -> Result<Vec<(String, ParameterValue)>, RosArgsError> {
    let fail = |reason: String| RosArgsError::ParamsFile {
        path: path.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
    let doc: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&text).map_err(|e| fail(e.to_string()))?;
    let serde_yaml_ng::Value::Mapping(nodes) = doc else {
        return Err(fail(
            "expected a mapping `node_name: {ros__parameters: {...}}` at the top".into(),
        ));
    };
    let mut out = Vec::new();
    for (key, body) in nodes {
        let key = key
            .as_str()
            .ok_or_else(|| fail(format!("node key {key:?} is not a string")))?;
        if !key_matches(key, fqn) {
            continue;
        }
        let params = body
            .get("ros__parameters")
            .ok_or_else(|| fail(format!("`{key}` has no `ros__parameters` mapping")))?;
        flatten(params, "", &mut out).map_err(|e| fail(format!("under `{key}`: {e}")))?;
    }
    Ok(out)
}

fn flatten(
    v: &serde_yaml_ng::Value,
    prefix: &str,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    let serde_yaml_ng::Value::Mapping(map) = v else {
        return Err("`ros__parameters` must be a mapping".into());
    };
    for (k, value) in map {
        let k = k
            .as_str()
            .ok_or_else(|| format!("key {k:?} is not a string"))?;
        let name = if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        };
        if value.is_mapping() {
            flatten(value, &name, out)?;
        } else {
            out.push((
                name.clone(),
                yaml_value(value).map_err(|e| format!("`{name}`: {e}"))?,
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Result<(Vec<OsString>, RosArgs), RosArgsError> {
        split(s.split_whitespace().map(OsString::from))
    }

    #[test]
    fn own_flags_before_and_after_the_section_stay() {
        let (own, ros) =
            args("wheelrail node --quiet --ros-args -r __ns:=/train1 -- --duration 1").unwrap();
        assert_eq!(
            own,
            ["wheelrail", "node", "--quiet", "--duration", "1"].map(OsString::from)
        );
        assert_eq!(ros.namespace.as_deref(), Some("/train1"));
        assert!(args("wheelrail node").unwrap().1.is_empty());
    }

    #[test]
    fn remaps_resolve_like_rcl() {
        let (_, ros) = args(
            "x --ros-args -r __node:=sim2 -r speed_cmd:=/cmd/v -r other:speed:=/no -r ~/status:=diag \
             -r /wheel_rail/signals:=sig",
        )
        .unwrap();
        assert_eq!(ros.node_name.as_deref(), Some("sim2"));
        assert_eq!(
            ros.resolve_name("speed_cmd", "/wheel_rail", "sim2"),
            "/cmd/v"
        );
        // The rule for a node called `other` does not apply.
        assert_eq!(
            ros.resolve_name("speed", "/wheel_rail", "sim2"),
            "/wheel_rail/speed"
        );
        assert_eq!(
            ros.resolve_name("~/status", "/wheel_rail", "sim2"),
            "/wheel_rail/diag"
        );
        assert_eq!(
            ros.resolve_name("signals", "/wheel_rail", "sim2"),
            "/wheel_rail/sig"
        );
        assert_eq!(ros.resolve_name("/clock", "/wheel_rail", "sim2"), "/clock");
    }

    #[test]
    fn parameters_are_typed_by_yaml_and_kept_in_order() {
        let (_, ros) = args("x --ros-args -p speed:=55.0 -p wheelsets:=2 -p imu.sensor.enabled:=true -p name:=abc -p v:=[1,2.5] -p speed:=60").unwrap();
        let p: Vec<_> = ros
            .parameters("/wheel_rail/wheel_rail_sim")
            .unwrap()
            .into_iter()
            .map(|(n, v, s)| {
                assert_eq!(s, Source::CommandLine);
                (n, v)
            })
            .collect();
        assert_eq!(p[0], ("speed".into(), ParameterValue::Double(55.0)));
        assert_eq!(p[1], ("wheelsets".into(), ParameterValue::Integer(2)));
        assert_eq!(
            p[2],
            ("imu.sensor.enabled".into(), ParameterValue::Boolean(true))
        );
        assert_eq!(p[3], ("name".into(), ParameterValue::String("abc".into())));
        assert_eq!(
            p[4],
            ("v".into(), ParameterValue::DoubleArray(vec![1.0, 2.5]))
        );
        assert_eq!(p[5], ("speed".into(), ParameterValue::Integer(60)));
    }

    #[test]
    fn bad_arguments_are_named() {
        let e = args("x --ros-args --bogus").unwrap_err();
        assert!(e.to_string().contains("\"--bogus\""), "{e}");
        let e = args("x --ros-args -p speed").unwrap_err();
        assert!(e.to_string().contains("name:=value"), "{e}");
        let e = args("x --ros-args -r __ns:=relative").unwrap_err();
        assert!(e.to_string().contains("__ns:=/absolute"), "{e}");
        let e = args("x --ros-args -r").unwrap_err();
        assert!(matches!(e, RosArgsError::MissingValue { .. }), "{e}");
        let e = args("x --ros-args --log-level loud").unwrap_err();
        assert!(e.to_string().contains("debug, info"), "{e}");
        let e = args("x --ros-args -r 1bad:=x").unwrap_err();
        assert!(e.to_string().contains("topic names"), "{e}");
        assert!(matches!(
            args("x --ros-args -e /enc"),
            Err(RosArgsError::Unsupported(_))
        ));
    }

    #[test]
    fn params_file_keys_match_like_rcl() {
        let fqn = "/wheel_rail/wheel_rail_sim";
        for key in [
            "/**",
            "/wheel_rail/wheel_rail_sim",
            "wheel_rail_sim",
            "/wheel_rail/*",
            "/**/wheel_rail_sim",
        ] {
            assert!(key_matches(key, fqn), "{key}");
        }
        for key in ["/other/wheel_rail_sim", "other", "/*", "/wheel_rail"] {
            assert!(!key_matches(key, fqn), "{key}");
        }
    }

    #[test]
    fn params_file_layout() {
        let dir = std::env::temp_dir().join(format!("wheelrail-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.yaml");
        std::fs::write(
            &path,
            "/**:\n  ros__parameters:\n    speed: 40.0\nwheel_rail_sim:\n  ros__parameters:\n    imu:\n      sensor:\n        enabled: true\nother:\n  ros__parameters:\n    speed: 1.0\n",
        )
        .unwrap();
        let (_, ros) = split(
            [
                "x",
                "--ros-args",
                "--params-file",
                path.to_str().unwrap(),
                "-p",
                "speed:=50.0",
            ]
            .map(OsString::from),
        )
        .unwrap();
        let p = ros.parameters("/wheel_rail/wheel_rail_sim").unwrap();
        assert_eq!(
            p,
            vec![
                ("speed".into(), ParameterValue::Double(40.0), Source::File),
                (
                    "imu.sensor.enabled".into(),
                    ParameterValue::Boolean(true),
                    Source::File
                ),
                (
                    "speed".into(),
                    ParameterValue::Double(50.0),
                    Source::CommandLine
                ),
            ]
        );
        std::fs::write(&path, "wheel_rail_sim:\n  speed: 1\n").unwrap();
        let e = ros.parameters("/wheel_rail/wheel_rail_sim").unwrap_err();
        assert!(e.to_string().contains("ros__parameters"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
