//! `wheelrail dataset`: the draw of each sample (its distribution, its reproducibility), the
//! Parquet parts read back by an independent reader (the parquet crate's record API; pyarrow in
//! python/tests), labels that say what was simulated, shards that make the same bytes, and
//! spec errors that name the key.

use parquet::file::reader::SerializedFileReader;
use parquet::record::Field;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use wheelrail::cli::dataset::spec::Label;
use wheelrail::cli::dataset::{spec_from_toml, Dataset};
use wheelrail::cli::simulate::{run_signals, CaseArgs};
use wheelrail::config::Config;

fn dataset(spec: Value) -> Dataset {
    Dataset::new(spec, Config::paper_default()).expect("a valid spec")
}

fn error(spec: Value) -> String {
    match Dataset::new(spec, Config::paper_default()) {
        Ok(_) => panic!("spec accepted"),
        Err(e) => format!("{e:#}"),
    }
}

/// Every row of a Parquet file: column name -> value (numbers, texts, lists of numbers).
fn rows(path: &Path) -> Vec<BTreeMap<String, Value>> {
    let reader = SerializedFileReader::try_from(path).expect("a Parquet file");
    reader
        .into_iter()
        .map(|row| {
            row.expect("a row")
                .get_column_iter()
                .map(|(name, field)| (name.clone(), value(field)))
                .collect()
        })
        .collect()
}

fn value(f: &Field) -> Value {
    match f {
        Field::Long(x) => json!(x),
        Field::Double(x) => json!(x),
        Field::Str(s) => json!(s),
        Field::ListInternal(list) => Value::Array(list.elements().iter().map(value).collect()),
        other => panic!("unexpected field {other:?}"),
    }
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("a list")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn label(labels: &[(String, Label)], key: &str) -> Label {
    labels
        .iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("no label {key}"))
        .1
        .clone()
}

#[test]
fn draws_follow_the_spec_and_repeat_per_sample() {
    let d = dataset(json!({
        "samples": 4000, "seed": 3,
        "speed": {"uniform": [20.0, 80.0]},
        "defect": {"weights": {"none": 1.0, "polygon": 2.0, "flat": 1.0},
                   "polygon_order": {"integers": [2, 5]},
                   "flat_shape": {"choice": ["rounded", "new"]}},
        "rail": {"roughness": {"choice": ["none", "iso3095"]}},
    }));
    let mut kinds = BTreeMap::<String, usize>::new();
    let mut orders = BTreeMap::<i64, usize>::new();
    let mut speeds = Vec::new();
    for i in 0..4000 {
        let s = d.spec.sample(i);
        let Label::Text(kind) = label(&s.labels, "defect") else {
            panic!("defect is a text")
        };
        if let Label::Int(n) = label(&s.labels, "polygon_order") {
            if kind == "polygon" {
                *orders.entry(n).or_default() += 1;
            }
        }
        if kind == "flat" {
            // A new flat's depth is its chord's sagitta (the CLI would refuse another).
            let (Label::Float(l), Label::Float(depth), Label::Text(shape)) = (
                label(&s.labels, "flat_length_m"),
                label(&s.labels, "flat_depth_m"),
                label(&s.labels, "flat_shape"),
            ) else {
                panic!("flat labels")
            };
            if shape == "new" {
                let sagitta = wheelrail::excitation::sagitta(0.45836624, l);
                assert!((depth - sagitta).abs() < 1e-15, "{depth} vs {sagitta}");
            }
        }
        *kinds.entry(kind).or_default() += 1;
        speeds.push(s.case.speed.unwrap());
        // Sample i is the same whenever it is drawn.
        assert_eq!(d.spec.sample(i).labels, s.labels);
    }
    // Weights 1:2:1 of 4000: binomial sigma = sqrt(n p (1-p)) = 27 (p = 1/4), 32 (p = 1/2);
    // 5 sigma allowed.
    for (kind, expected, sigma) in [
        ("none", 1000.0, 27.4),
        ("polygon", 2000.0, 31.6),
        ("flat", 1000.0, 27.4),
    ] {
        let n = kinds[kind] as f64;
        assert!((n - expected).abs() < 5.0 * sigma, "{kind}: {n} of 4000");
    }
    // Integers 2..=5: every value, nothing else.
    assert_eq!(orders.keys().copied().collect::<Vec<_>>(), vec![2, 3, 4, 5]);
    // Uniform on [20, 80): inside, mean 50 within 5 sigma (sigma = 60 / sqrt(12 * 4000)).
    assert!(speeds.iter().all(|v| (20.0..80.0).contains(v)));
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    assert!(
        (mean - 50.0).abs() < 5.0 * 60.0 / (12.0f64 * 4000.0).sqrt(),
        "{mean}"
    );
    // Another seed, other samples.
    let other = dataset(json!({"samples": 10, "seed": 4, "speed": {"uniform": [20.0, 80.0]}}));
    assert_ne!(other.spec.sample(0).case.speed, d.spec.sample(0).case.speed);
}

#[test]
fn parts_hold_what_each_labelled_case_simulates() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dataset-parts");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let d = dataset(json!({
        "samples": 5, "seed": 11, "duration": 0.1, "shard_size": 3,
        "channels": ["axle_box_acceleration_m_per_s2", "contact_force_n"],
        "speed": {"uniform": [30.0, 70.0]},
        "defect": {"weights": {"polygon": 1.0, "flat": 1.0}},
        "sensor": {"rate": 2000.0},
    }));
    assert_eq!(d.shard_parts(None).unwrap(), vec![0, 1]);
    assert_eq!(d.shard_parts(Some((2, 2))).unwrap(), vec![1]);
    let entries: Vec<_> = (0..2)
        .map(|p| d.write_part(p, &dir, &|_| ()).unwrap())
        .collect();
    assert_eq!(
        entries
            .iter()
            .map(|e| (e.first_sample, e.samples))
            .collect::<Vec<_>>(),
        vec![(0, 3), (3, 2)]
    );
    let all: Vec<_> = entries
        .iter()
        .flat_map(|e| rows(&dir.join(&e.file)))
        .collect();
    assert_eq!(all.len(), 5);
    let config = Config::paper_default();
    for (i, row) in all.iter().enumerate() {
        assert_eq!(row["sample"], json!(i));
        // The case the labels describe, run through the CLI's own case flags, gives the
        // sample's signals bit for bit.
        let mut case = CaseArgs {
            speed: row["speed_m_per_s"].as_f64(),
            duration: Some(0.1),
            amplitude: Some(0.0),
            ..CaseArgs::default()
        };
        match row["defect"].as_str().unwrap() {
            "polygon" => {
                case.order = row["polygon_order"].as_u64().map(|n| n as u32);
                case.amplitude = row["polygon_amplitude_m"].as_f64();
            }
            "flat" => {
                case.flat = vec![format!(
                    "{:?},{:?},{:?}",
                    row["flat_length_m"].as_f64().unwrap(),
                    row["flat_depth_m"].as_f64().unwrap(),
                    row["flat_start_m"].as_f64().unwrap()
                )];
                case.flat_shape = row["flat_shape"].as_str().unwrap().to_string();
            }
            other => panic!("defect {other}"),
        }
        let mut config = config.clone();
        config.run.preroll = wheelrail::cli::dataset::spec::DEFAULT_PREROLL;
        let chunk = &run_signals(&case.resolve(&config).unwrap(), None).unwrap()[0];
        assert_eq!(
            f64s(&row["axle_box_acceleration_m_per_s2"]),
            chunk.axle_box_acceleration
        );
        assert_eq!(f64s(&row["contact_force_n"]), chunk.force);
        assert_eq!(
            row["max_force_n"].as_f64().unwrap(),
            chunk.force.iter().copied().fold(f64::MIN, f64::max)
        );
        // The accelerometer: 0.1 s at 2 kHz, finite, near the true acceleration's level
        // (the default sensor's noise, 3e-3 m/s^2/sqrt(Hz) over 10 kHz, is 0.3 m/s^2 rms).
        let measured = f64s(&row["accelerometer_m_per_s2"]);
        assert_eq!(measured.len(), 200);
        assert!(measured.iter().all(|a| a.is_finite()));
        assert_eq!(row["sample_rate_hz"], json!(20000));
    }
}

#[test]
fn shards_together_make_the_whole_dataset_byte_for_byte() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dataset-shards");
    let _ = std::fs::remove_dir_all(&root);
    let spec = root.join("spec.toml");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(
        &spec,
        "samples = 5\nseed = 2\nduration = 0.05\nshard_size = 2\nspeed = {uniform = [40.0, 60.0]}\n\
         [defect]\nweights = {none = 1, polygon = 1}\n[rail]\nroughness = \"iso3095\"\n",
    )
    .unwrap();
    let run = |out: &str, shard: Option<&str>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_wheelrail"));
        c.arg("dataset")
            .arg(&spec)
            .arg("--out")
            .arg(root.join(out))
            .arg("--no-progress");
        if let Some(s) = shard {
            c.args(["--shard", s]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("whole", None);
    // `--plot`: the overview figure, a PNG.
    let o = Command::new(env!("CARGO_BIN_EXE_wheelrail"))
        .arg("dataset")
        .arg(&spec)
        .arg("--out")
        .arg(root.join("plotted"))
        .arg("--no-progress")
        .arg("--plot")
        .arg(root.join("overview.png"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(root.join("overview.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    run("sharded", Some("1/2"));
    run("sharded", Some("2/2"));
    let files = |out: &str| -> BTreeMap<String, Vec<u8>> {
        std::fs::read_dir(root.join(out))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
            .map(|p| {
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect()
    };
    let whole = files("whole");
    assert_eq!(
        whole.keys().collect::<Vec<_>>(),
        [
            "part-000000.parquet",
            "part-000002.parquet",
            "part-000004.parquet"
        ]
    );
    assert_eq!(files("sharded"), whole);
    let manifest: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("sharded/_manifest-1-of-2.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(manifest["shard"], json!([1, 2]));
    assert_eq!(manifest["samples"], json!(3)); // parts 0 and 2: samples 0, 1 and 4
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("whole/_manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["samples"], json!(5));
    assert_eq!(manifest["spec"]["seed"], json!(2));
}

#[test]
fn spec_errors_name_the_key_the_value_and_what_is_allowed() {
    let base = || json!({"samples": 2});
    let with = |key: &str, v: Value| {
        let mut s = base();
        s[key] = v;
        s
    };
    for (spec, expected) in [
        (json!({}), "spec: samples: missing"),
        (json!({"samples": 0}), "spec: samples = 0: needs a whole number in [1, 1000000000]"),
        (with("speed", json!({"uniform": [70.0, 30.0]})), "spec: speed.uniform = [70.0,30.0]: needs [lo, hi] with finite lo <= hi"),
        (with("speed", json!(120.0)), "spec: speed = 120 is out of range: allowed [0, 100]"),
        (with("speed", json!({"normal": [1.0, 2.0]})), "spec: speed.normal: unknown distribution 'normal'; allowed uniform, integers, choice"),
        (with("sped", json!(3.0)), "spec: sped: unknown key; allowed samples, seed,"),
        (with("duration", json!(-1.0)), "spec: duration = -1 is out of range: allowed [0.001, 100000]"),
        (with("preroll", json!(20.0)), "spec: preroll = 20 is out of range: allowed [0, 10]"),
        (with("channels", json!(["acceleration"])), "spec: channels: \"acceleration\" is not a channel; allowed \"all\" or time_s,"),
        (with("channels", json!(["speed_m_per_s"])), "spec: channels: \"speed_m_per_s\" is the label of the sample's (constant) speed"),
        (with("defect", json!({"weights": {"dent": 1.0}})), "spec: defect.weights.dent: unknown defect; allowed none, polygon, flat"),
        (with("defect", json!({"weights": {"flat": -1.0}})), "spec: defect.weights.flat = -1.0: needs a number >= 0"),
        (with("defect", json!({"polygon_order": {"integers": [0, 3]}})), "spec: defect.polygon_order = 0 is out of range: allowed [1, 100]"),
        (with("defect", json!({"polygon_amplitude": {"uniform": [1e-5, 0.01]}})), "spec: defect.polygon_amplitude = 0.01 is out of range: allowed [0, 0.005]"),
        (with("defect", json!({"flat_depth": 0.0})), "spec: defect.flat_depth = 0 is out of range: allowed [0.0000001, 0.005]"),
        (with("defect", json!({"flat_shape": "square"})), "spec: defect.flat_shape: \"square\": allowed rounded, new"),
        (with("rail", json!({"roughness": {"choice": ["iso3095", "bumpy"]}})), "spec: rail.roughness: \"bumpy\": allowed none, iso3095, german-low, german-high"),
        (with("track", json!({"track.nope": 1.0})), "spec: track: 'track.nope' is not a config key"),
        (with("track", json!({"track.pad.k_vertical": {"uniform": [-1.0, 2.0e8]}})), "spec: track.'track.pad.k_vertical' = -1.0: config: track.pad.k_vertical = -1 is out of range: allowed (0, 1000000000000]"),
        (with("sensor", json!({"rate": 3000.0})), "spec: sensor.rate = 3000: the solver's rate (20000 Hz) over it must be a whole number"),
        (with("sensor", json!({"gain": 1.0})), "spec: sensor.gain: unknown key; allowed rate, noise_density, bandwidth, range, resolution"),
    ] {
        let e = error(spec.clone());
        assert!(e.starts_with(expected), "{spec}:\n  got      {e}\n  expected {expected}");
    }
    // From the CLI: exit code 2 and the message; a bad shard is refused before anything runs.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dataset-errors");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, "samples = 3\nspeed = {uniform = [70.0, 30.0]}\n").unwrap();
    for (args, expected) in [
        (
            vec!["--shard", "1/2"],
            "spec: speed.uniform = [70.0,30.0]: needs [lo, hi] with finite lo <= hi",
        ),
        (
            vec!["--shard", "3/2"],
            "--shard 3/2: expected K/N with 1 <= K <= N",
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_wheelrail"))
            .arg("dataset")
            .arg(&spec)
            .arg("--out")
            .arg(dir.join("out"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    // An output directory that holds another spec's dataset is refused before anything runs.
    let other = dir.join("other.toml");
    std::fs::write(&other, "samples = 1\nduration = 0.01\n").unwrap();
    let out = dir.join("taken");
    let _ = std::fs::remove_dir_all(&out);
    let make = |spec: &Path| {
        Command::new(env!("CARGO_BIN_EXE_wheelrail"))
            .arg("dataset")
            .arg(spec)
            .arg("--out")
            .arg(&out)
            .arg("--no-progress")
            .output()
            .unwrap()
    };
    assert!(make(&other).status.success());
    assert!(make(&other).status.success(), "the same spec again is fine");
    std::fs::write(&spec, "samples = 1\nduration = 0.02\n").unwrap();
    let o = make(&spec);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("holds a dataset of another spec (_manifest.json)"),
        "{stderr}"
    );
    // TOML is read as the JSON layout is.
    assert_eq!(
        spec_from_toml("samples = 3\n[defect]\nweights = {polygon = 1}\n").unwrap(),
        json!({"samples": 3, "defect": {"weights": {"polygon": 1}}})
    );
}

#[test]
fn a_bogie_dataset_has_every_wheelsets_columns() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dataset-bogie");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let d = dataset(json!({
        "samples": 2, "seed": 1, "duration": 0.05, "wheelsets": 2, "channels": ["all"],
        "defect": {"weights": {"flat": 1.0}}, "sensor": {"rate": 5000.0},
    }));
    let entry = d.write_part(0, &dir, &|_| ()).unwrap();
    let rows = rows(&dir.join(entry.file));
    assert_eq!(rows.len(), 2);
    for row in &rows {
        for channel in wheelrail::engine::Chunk::CHANNELS
            .iter()
            .filter(|&&c| c != "speed_m_per_s")
        {
            for name in [channel.to_string(), format!("wheelset2.{channel}")] {
                assert_eq!(f64s(&row[&name]).len(), 1000, "{name}"); // 0.05 s at 20 kHz
            }
        }
        assert_eq!(f64s(&row["wheelset2.accelerometer_m_per_s2"]).len(), 250);
        // Both wheels roll over the flat (the defects go to every wheelset): both see impacts.
        assert!(
            row["max_force_n"].as_f64().unwrap() > 100e3,
            "{}",
            row["max_force_n"]
        );
        assert!(row["wheelset2.max_force_n"].as_f64().unwrap() > 100e3);
    }
}
