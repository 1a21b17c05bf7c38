//! The README's table of bad inputs, row by row: each refusal names the key, field or file
//! line, the value and the allowed range; nothing panics and nothing starts.

use std::path::Path;
use std::process::Command;
use wheelrail::config::Config;
use wheelrail::ros::commands::{check_defect, check_rail, check_speed, check_wheel_defect};
use wheelrail::ros::msgs::{PolygonalDefect, RailIrregularity, WheelDefect};

const BIN: &str = env!("CARGO_BIN_EXE_wheelrail");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// (input, answer) of every row between the table's markers.
fn rows() -> Vec<(String, String)> {
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let begin = readme
        .find("<!-- bad-input-table: begin -->")
        .expect("table begins");
    let end = readme
        .find("<!-- bad-input-table: end -->")
        .expect("table ends");
    readme[begin..end]
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| input"))
        .map(|l| {
            let cells: Vec<&str> = l.trim().trim_matches('|').split(" | ").collect();
            assert_eq!(cells.len(), 2, "a row has an input and an answer: {l}");
            // `\|` is a literal `|` inside a cell.
            let cell = |c: &str| c.trim().replace("\\|", "|");
            (cell(cells[0]), cell(cells[1]))
        })
        .collect()
}

/// The text between the first and the last backtick.
fn quoted(cell: &str) -> &str {
    let a = cell.find('`').expect("an input in backticks") + 1;
    let b = cell.rfind('`').expect("an input in backticks");
    &cell[a..b]
}

/// A command line: exit status 2, the answer on stderr, no panic.
fn command_answer(line: &str) -> String {
    let args: Vec<&str> = line.split_whitespace().skip(1).collect();
    let out = Command::new(BIN)
        .args(&args)
        .current_dir(ROOT)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{line}: {stderr}");
    assert!(!stderr.contains("panicked"), "{line}: {stderr}");
    stderr
}

/// A config line put into the default config, then `modes` (which reads and checks it).
fn config_answer(line: &str, scratch: &Path) -> String {
    let (key, value) = line.split_once(" = ").expect("key = value");
    let text = std::fs::read_to_string(Path::new(ROOT).join("config/default.toml")).unwrap();
    let mut doc: toml::Table = toml::from_str(&text).unwrap();
    let value: toml::Table = toml::from_str(&format!("v = {value}")).unwrap();
    let (path, last) = key.rsplit_once('.').expect("a dotted key");
    let mut table = &mut doc;
    for part in path.split('.') {
        table = table[part].as_table_mut().expect("a table");
    }
    assert!(
        table.contains_key(last),
        "{key} is not in config/default.toml"
    );
    table.insert(last.to_string(), value["v"].clone());
    let file = scratch.join(format!("{}.toml", key.replace('.', "_")));
    std::fs::write(&file, toml::to_string(&doc).unwrap()).unwrap();
    command_answer(&format!("wheelrail --config {} modes", file.display()))
}

/// Fills the fields a YAML message leaves out with their defaults.
fn message<M: serde::Serialize + serde::de::DeserializeOwned + Default>(yaml: &str) -> M {
    let mut full = serde_yaml_ng::to_value(M::default()).unwrap();
    let given: serde_yaml_ng::Value = serde_yaml_ng::from_str(yaml).unwrap();
    for (k, v) in given.as_mapping().expect("a mapping") {
        full[k.as_str().unwrap()] = v.clone();
    }
    serde_yaml_ng::from_value(full).unwrap()
}

/// A message checked as the node checks what arrives on `topic`.
fn message_answer(topic: &str, yaml: &str) -> String {
    let config = Config::paper_default();
    let limits = &config.node.limits;
    let answer = match topic {
        "speed_cmd" => {
            let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(yaml).unwrap();
            check_speed(v["data"].as_f64().unwrap(), limits).map(|_| ())
        }
        "defect" => check_defect(&message::<PolygonalDefect>(yaml), limits).map(|_| ()),
        "wheel_defect" => {
            check_wheel_defect(&message::<WheelDefect>(yaml), config.wheel.radius).map(|_| ())
        }
        "rail_irregularity" => check_rail(&message::<RailIrregularity>(yaml)).map(|_| ()),
        other => panic!("unknown topic {other}"),
    };
    match answer {
        Ok(()) => panic!("{topic} {yaml} was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_row_of_the_readme_table_gets_its_answer() {
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad_input");
    std::fs::create_dir_all(&scratch).unwrap();
    let rows = rows();
    assert!(rows.len() >= 50, "{} rows", rows.len());
    let mut failures = Vec::new();
    for (input, want) in &rows {
        let got = if input.starts_with("`wheelrail ") {
            command_answer(quoted(input))
        } else if input.starts_with('`') {
            config_answer(quoted(input), &scratch)
        } else {
            let topic = input.split_whitespace().next().unwrap();
            message_answer(topic, quoted(input))
        };
        if !got.contains(want.as_str()) {
            failures.push(format!(
                "{input}\n   wanted: {want}\n      got: {}",
                got.trim()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
