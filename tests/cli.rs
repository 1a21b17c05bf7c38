//! The binary's public behaviour: JSON fields, errors that name the key, value and range.

use std::process::Command;

fn wheelrail(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_wheelrail"))
        .args(args)
        .output()
        .expect("run wheelrail");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(args: &[&str]) -> serde_json::Value {
    let (ok, stdout, stderr) = wheelrail(args);
    assert!(ok, "{args:?}: {stderr}");
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{args:?}: {e}\n{stdout}"))
}

#[test]
fn modes_json_has_the_documented_fields() {
    let v = json(&["modes", "--json"]);
    assert!((v["half_mass_kg"].as_f64().unwrap() - 726.7).abs() < 1e-9);
    let modes = v["modes"].as_array().unwrap();
    assert!(modes.len() >= 5);
    let f: Vec<f64> = modes
        .iter()
        .map(|m| m["frequency_hz"].as_f64().unwrap())
        .collect();
    assert!(f.windows(2).all(|w| w[0] < w[1]), "ascending: {f:?}");
    for m in modes {
        assert!(m["modal_mass_kg"].as_f64().unwrap() > 0.0);
        assert!(m["axle_box_ratio"].as_f64().is_some());
    }
}

#[test]
fn receptance_json_has_the_documented_fields() {
    let v = json(&["receptance", "--json", "--freqs", "10,64.58,1000"]);
    assert_eq!(v["frequency_hz"].as_array().unwrap().len(), 3);
    for key in ["mid_span", "above_support", "wheel"] {
        assert_eq!(
            v[key]["magnitude_m_per_n"].as_array().unwrap().len(),
            3,
            "{key}"
        );
        assert_eq!(v[key]["phase_deg"].as_array().unwrap().len(), 3, "{key}");
    }
    // Static deflection under Q0 = 70 kN: about 0.76 mm above a support (35 MN/m supports every
    // 0.6 m under a 60 kg/m rail); mid-span deflects more.
    let sup = v["static_deflection_m"]["above_support"].as_f64().unwrap();
    let mid = v["static_deflection_m"]["mid_span"].as_f64().unwrap();
    assert!(sup > 5e-4 && sup < 1e-3 && mid > sup, "{sup} {mid}");
    assert_eq!(v["load_n"].as_f64().unwrap(), 70e3);
}

#[test]
fn simulate_json_has_the_documented_fields() {
    let v = json(&["simulate", "--json", "--duration", "0.5"]);
    for key in [
        "speed_m_per_s",
        "max_force_n",
        "min_force_n",
        "mean_force_n",
        "effective_force_n",
        "contact_loss_fraction",
        "solver",
        "sample_rate_hz",
        "window_s",
    ] {
        assert!(!v[key].is_null(), "{key} missing");
    }
    let lines = v["lines"].as_array().unwrap();
    assert!(lines.last().unwrap()["frequency_hz"].as_f64().unwrap() >= 500.0);
    for key in ["rms_m_per_s2", "max_m_per_s2", "min_m_per_s2"] {
        assert!(v["axle_box"][key].as_f64().is_some(), "axle_box.{key}");
    }
}

#[test]
fn bad_input_names_the_key_value_and_range() {
    let (ok, _, err) = wheelrail(&["simulate", "--speed=-5"]);
    assert!(!ok);
    assert!(
        err.contains("--speed") && err.contains("-5") && err.contains("[0, 100]"),
        "{err}"
    );
    let (ok, _, err) = wheelrail(&["simulate", "--order", "0"]);
    assert!(
        !ok && err.contains("order") && err.contains("[1, 100]"),
        "{err}"
    );
    let dir = std::env::temp_dir().join(format!("wheelrail-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let text = wheelrail::config::DEFAULT_TOML.replace("k_vertical = 120.0e6", "k_vertical = 1e20");
    std::fs::write(&bad, text).unwrap();
    let (ok, _, err) = wheelrail(&["modes", "--config", bad.to_str().unwrap()]);
    assert!(
        !ok && err.contains("track.ballast.k_vertical = 1e20"),
        "{err}"
    );
    let unknown = dir.join("unknown.toml");
    std::fs::write(
        &unknown,
        wheelrail::config::DEFAULT_TOML.replace("[wheel]", "[wheel]\nradious = 1.0"),
    )
    .unwrap();
    let (ok, _, err) = wheelrail(&["modes", "--config", unknown.to_str().unwrap()]);
    assert!(!ok && err.contains("radious"), "{err}");
}

#[test]
fn plots_are_written() {
    let dir = std::env::temp_dir().join(format!("wheelrail-plots-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (args, name) in [
        (vec!["modes", "--plot"], "modes.png"),
        (
            vec!["receptance", "--points", "40", "--plot"],
            "receptance.svg",
        ),
    ] {
        let path = dir.join(name);
        let mut a = args.clone();
        a.push(path.to_str().unwrap());
        let (ok, _, err) = wheelrail(&a);
        assert!(ok, "{err}");
        assert!(std::fs::metadata(&path).unwrap().len() > 1000);
    }
}

/// `wheelrail node` documents its topics, and refuses bad flags, a bad ROS_DOMAIN_ID and a bag
/// name in use before it starts anything (no network, no grid), naming the key and the range.
#[test]
fn node_checks_its_settings_before_starting() {
    let (ok, help, _) = wheelrail(&["node", "--help"]);
    assert!(ok);
    for word in [
        "speed_cmd",
        "defect",
        "signals",
        "axle_box/imu",
        "contact_force",
        "status",
        "ROS_DOMAIN_ID",
        "--rate-factor",
        "--no-record",
    ] {
        assert!(help.contains(word), "node --help lacks {word}");
    }
    let (ok, _, err) = wheelrail(&["node", "--imu-rate", "3000", "--no-record"]);
    assert!(
        !ok && err.contains("node.imu.rate") && err.contains("6.66"),
        "{err}"
    );
    // The range the pacing can keep count of: 0 or [0.001, 1000] (1e-300 used to panic).
    for bad in ["-1", "1e-300"] {
        let (ok, _, err) = wheelrail(&["node", &format!("--rate-factor={bad}"), "--no-record"]);
        assert!(
            !ok && err.contains("node.rate_factor")
                && err.contains("0 (as fast as possible) or [0.001, 1000]"),
            "{err}"
        );
    }
    // Known crashes and runaway set-ups of a config: refused by name before anything runs.
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad_numerics");
    std::fs::create_dir_all(&dir).unwrap();
    for (from, to, want) in [
        (
            "k_maxwell = 100.0e6",
            "k_maxwell = 0.0",
            "track.subgrade.k_maxwell = 0",
        ),
        (
            "points_per_bay = 48",
            "points_per_bay = 512",
            "would need 5.03 GB",
        ),
        (
            "max_order = 40",
            "max_order = 1000",
            "node.limits.max_order = 1000",
        ),
        (
            "max_amplitude = 2.0e-3",
            "max_amplitude = 0.05",
            "node.limits.max_amplitude = 0.05",
        ),
    ] {
        let text = wheelrail::config::DEFAULT_TOML.replacen(from, to, 1);
        assert_ne!(text, wheelrail::config::DEFAULT_TOML, "{from}");
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let (ok, _, err) = wheelrail(&["simulate", "--config", path.to_str().unwrap()]);
        assert!(!ok && err.contains(want), "{from}: {err}");
        assert!(!err.contains("panicked"), "{from}: {err}");
    }
    let (ok, _, err) = wheelrail(&["node", "--profile", "/nonexistent/wheel.csv", "--no-record"]);
    assert!(!ok && err.contains("/nonexistent/wheel.csv"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_wheelrail"))
        .args(["node", "--no-record", "--quiet"])
        .env("ROS_DOMAIN_ID", "999")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("ROS_DOMAIN_ID") && err.contains("[0, 232]"),
        "{err}"
    );
    let dir = std::env::temp_dir().join(format!("wheelrail-bag-in-use-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("taken")).unwrap();
    std::fs::write(dir.join("taken/keep.txt"), "recorded before").unwrap();
    let (ok, _, err) = wheelrail(&[
        "node",
        "--quiet",
        "--bag-dir",
        dir.to_str().unwrap(),
        "--bag-name",
        "taken",
    ]);
    assert!(!ok && err.contains("already exists"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("taken/keep.txt")).unwrap(),
        "recorded before"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `wheelrail bag` reads the shipped sample bag: every message decodes with the node's own
/// types, the counts are those bags/README.md gives, and the figure is written.
#[test]
fn bag_command_reads_the_sample_bag() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/bags/sample_62mps");
    let v = json(&["bag", dir, "--json"]);
    let topics = &v["topics"];
    for (topic, n) in [
        ("/wheel_rail/signals", 120),
        ("/wheel_rail/axle_box/imu", 3000),
        ("/wheel_rail/contact_force", 3000),
        ("/wheel_rail/speed", 60),
        ("/wheel_rail/status", 60),
    ] {
        assert_eq!(topics[topic]["messages"], n, "{topic}");
        assert_eq!(topics[topic]["decode_errors"], 0, "{topic}");
    }
    assert_eq!(
        topics["/wheel_rail/signals"]["type_name"],
        "wheel_rail_msgs/msg/SignalChunk"
    );
    let png = std::env::temp_dir().join(format!("wheelrail-bag-{}.png", std::process::id()));
    let (ok, _, err) = wheelrail(&["bag", dir, "--plot", png.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    std::fs::remove_file(&png).unwrap();
    let (ok, _, err) = wheelrail(&["bag", "/nonexistent/bag"]);
    assert!(!ok && err.contains("/nonexistent/bag"), "{err}");
}

/// Bad defect input gets an error naming the flag or field, the value and the allowed range
/// (or the CSV line); nothing panics.
#[test]
fn bad_defect_input_names_the_field() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bad_defects");
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let unsorted = write("unsorted.csv", "position_m,height_m\n0,0\n2,1e-4\n1,0\n");
    let nan = write("nan.csv", "position_m,height_m\n0,0\n1,NaN\n");
    let empty = write("empty.csv", "position_m,height_m\n");
    let wheel_bad = write("wheel.csv", "angle_rad,deviation_m\n0,0\n1;2\n");
    for (args, want) in [
        (vec!["--flat", "3.5,1e-3,0"], "--flat[0].length = 3.5"),
        (vec!["--flat", "0.05,-1e-3,0"], "--flat[0].depth = -0.001"),
        (
            vec!["--flat", "0.05,1e-3,0", "--flat-shape", "new"],
            "sagitta",
        ),
        (vec!["--flat", "0.05,1e-3"], "three comma-separated numbers"),
        (
            vec!["--flat-shape", "square", "--flat", "0.05,1e-3,0"],
            "allowed rounded or new",
        ),
        (vec!["--rail-profile", &unsorted], "sample 3"),
        (vec!["--rail-profile", &nan], "line 3"),
        (vec!["--rail-profile", &empty], "at least 2 samples"),
        (vec!["--profile", &wheel_bad], "line 3"),
        (
            vec!["--joint", "500,1e-3,0.4"],
            "rail defects[0].position = 500",
        ),
        (vec!["--joint", "5,-1e-3,0.4"], "rail defects[0].depth"),
        (
            vec!["--roughness", "pink"],
            "allowed iso3095, german-low, german-high",
        ),
        (
            vec!["--roughness", "iso3095", "--roughness-offset", "90"],
            "--roughness-offset = 90 is out of range: allowed [-60, 40]",
        ),
        (
            vec!["--roughness-offset", "5"],
            "--roughness-offset = 5 needs --roughness SPECTRA",
        ),
        (
            vec!["--roughness-seed", "7"],
            "--roughness-seed = 7 needs --roughness SPECTRA",
        ),
    ] {
        let mut full = vec!["simulate", "--json", "--duration", "0.5"];
        full.extend(args.iter().copied());
        let (ok, _, stderr) = wheelrail(&full);
        assert!(!ok, "{args:?} was accepted");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

/// simulate --json and --csv carry the ground truth: the flat's events one revolution apart.
#[test]
fn simulate_reports_the_ground_truth() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("truth");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let v = json(&[
        "simulate",
        "--json",
        "--speed",
        "20",
        "--amplitude",
        "0",
        "--flat",
        "0.05,0.3e-3,1.0",
        "--joint",
        "3,0.5e-3,0.4",
        "--duration",
        "0.6",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let events = v["events"].as_array().unwrap();
    let flats: Vec<&serde_json::Value> = events
        .iter()
        .filter(|e| e["kind"] == "rounded_flat")
        .collect();
    // 12 m travelled: the flat (starting at arc 1.0 m) meets the rail at x = 1.0, 3.88, 6.76, 9.64 m.
    assert_eq!(flats.len(), 4, "{events:?}");
    for (k, e) in flats.iter().enumerate() {
        let x = e["position_m"].as_f64().unwrap();
        assert!((x - (1.0 + 2.8800 * k as f64)).abs() < 2e-3, "{x}");
        assert_eq!(e["revolution"].as_i64().unwrap(), k as i64);
    }
    assert!(events.iter().any(|e| e["kind"] == "joint"));
    assert_eq!(v["periodic"], false);
    assert_eq!(v["contact_filter"], "hertz");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.ends_with(
        "wheel_angle_rad,revolution,wheel_irregularity_m,rail_irregularity_m,defect_in_contact,wheelset"
    ));
    assert!(text.contains(",rounded_flat:0,1\n") && text.contains(",joint:0,1\n"));
}

/// Several wheelsets: the JSON adds `wheelsets` (leading first, the single-wheelset fields),
/// the top level stays wheelset 1; `--defect-on` puts the defects on one wheelset only; bad
/// counts, spacings and wheelset numbers are refused by name.
#[test]
fn wheelsets_in_json_and_their_bad_input() {
    let v = json(&[
        "simulate",
        "--json",
        "--duration",
        "0.6",
        "--wheelsets",
        "2",
        "--defect-on",
        "1",
    ]);
    let ws = v["wheelsets"].as_array().unwrap();
    assert_eq!(ws.len(), 2);
    assert_eq!(ws[0]["max_force_n"], v["max_force_n"]);
    assert_eq!(ws[1]["wheel_defects"], false);
    assert_eq!(ws[1]["position_m"].as_f64().unwrap(), -2.5);
    for key in [
        "max_force_n",
        "min_force_n",
        "mean_force_n",
        "effective_force_n",
        "contact_loss_fraction",
        "lines",
    ] {
        assert!(!ws[1][key].is_null(), "{key}");
    }
    assert!(ws[1]["axle_box"]["rms_m_per_s2"].as_f64().is_some());
    // The round trailing wheel sees less than the polygonal leading one.
    assert!(ws[1]["effective_force_n"].as_f64() < ws[0]["effective_force_n"].as_f64());
    for (args, want) in [
        (vec!["--wheelsets", "0"], "vehicle.wheelsets = 0"),
        (
            vec!["--wheelsets", "2", "--spacing", "0.5"],
            "vehicle.spacing = 0.5",
        ),
        (
            vec!["--wheelsets", "2", "--spacing", "1e9"],
            "vehicle.spacing",
        ),
        (
            vec!["--wheelsets", "2", "--defect-on", "3"],
            "wheelset 3 does not exist",
        ),
        (vec!["--bogie"], "a bogie frame needs at least 2 wheelsets"),
    ] {
        let mut full = vec!["simulate", "--json", "--duration", "0.5"];
        full.extend(args.iter().copied());
        let (ok, _, stderr) = wheelrail(&full);
        assert!(!ok, "{args:?} was accepted");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
    }
}

/// `[[vehicle.overrides]]` gives a wheelset its own static load and model; a wheelset that does
/// not exist is refused by name.
#[test]
fn a_wheelset_can_differ_from_the_others() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("overrides");
    std::fs::create_dir_all(&dir).unwrap();
    let base = wheelrail::config::DEFAULT_TOML.replacen("wheelsets = 1 ", "wheelsets = 2 ", 1);
    let path = dir.join("pair.toml");
    std::fs::write(
        &path,
        format!(
            "{base}\n[[vehicle.overrides]]\nwheelset = 2\nstatic_load = 60.0e3\nrigid = true\n"
        ),
    )
    .unwrap();
    let v = json(&[
        "--config",
        path.to_str().unwrap(),
        "simulate",
        "--json",
        "--duration",
        "0.6",
    ]);
    let ws = v["wheelsets"].as_array().unwrap();
    let mean = |k: usize| ws[k]["mean_force_n"].as_f64().unwrap();
    assert!(
        (mean(0) - 70e3).abs() < 50.0 && (mean(1) - 60e3).abs() < 50.0,
        "{} {}",
        mean(0),
        mean(1)
    );
    std::fs::write(
        &path,
        format!("{base}\n[[vehicle.overrides]]\nwheelset = 3\nrigid = true\n"),
    )
    .unwrap();
    let (ok, _, err) = wheelrail(&[
        "--config",
        path.to_str().unwrap(),
        "simulate",
        "--duration",
        "0.6",
    ]);
    assert!(
        !ok && err.contains("vehicle.overrides[0].wheelset = 3"),
        "{err}"
    );
}
