//! The ROS 2 node against real peers: an rclpy client (Fast DDS, PyPI wheels) subscribes to
//! every output and sends commands; rosbags and mcap-ros2-support read the recorded bags.
//!
//! Network hygiene: every scenario runs in a fresh network namespace holding only loopback
//! (`unshare --net`), so no DDS traffic leaves this machine; the node is also started with
//! `--localhost-only`. The Python side is set up once by `tests/python/setup_env.sh` (a venv
//! under target/ with rclpy, the readers and the colcon-built `msg/` package).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use wheelrail::analysis::amplitude_spectrum;

const BIN: &str = env!("CARGO_BIN_EXE_wheelrail");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The venv with rclpy and wheel_rail_msgs, set up once per test binary.
fn pyenv() -> &'static Path {
    static ENV: OnceLock<PathBuf> = OnceLock::new();
    ENV.get_or_init(|| {
        let dir = Path::new(ROOT).join("target/pyenv");
        let out = Command::new("bash")
            .arg(Path::new(ROOT).join("tests/python/setup_env.sh"))
            .arg(&dir)
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "setting up the Python peers failed (needs CPython 3.11 and PyPI):\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        dir
    })
}

/// The scenarios run one at a time: on two cores, a node at 5x real time next to the live
/// scenario starves its Python peer of CPU (a measurement of the machine, not of the node).
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A scratch directory for one scenario.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("node")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs a bash script inside a new network namespace with only loopback, the venv and the
/// message package sourced. Returns stdout; panics with stderr on failure.
fn in_netns(script: &str) -> String {
    let env = pyenv();
    let full = format!(
        "set -eo pipefail\nip link set lo up\nsource {env}/bin/activate\n\
         source {env}/msg_ws/install/local_setup.bash\nexport RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n{script}",
        env = env.display()
    );
    let out = Command::new("timeout")
        .args(["300", "unshare", "--net", "bash", "-c", &full])
        .output()
        .expect("unshare runs (the tests need root or user namespaces)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "scenario failed ({}):\n{stderr}",
        out.status
    );
    eprintln!("{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The default config with a faster speed follow-up (the commanded speed is reached in
/// 0.44 s instead of 22 s) and frequent commits; everything else as shipped.
fn test_config(dir: &Path, flush_interval: f64) -> PathBuf {
    let mut text = std::fs::read_to_string(Path::new(ROOT).join("config/default.toml")).unwrap();
    for (from, to) in [
        (
            "max_acceleration = 1.0 ",
            "max_acceleration = 50.0".to_string(),
        ),
        (
            "flush_interval = 1.0 ",
            format!("flush_interval = {flush_interval} "),
        ),
    ] {
        assert!(
            text.contains(from),
            "config/default.toml no longer has {from:?}"
        );
        text = text.replacen(from, &to, 1);
    }
    let path = dir.join("test.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn read_bag(bag: &Path) -> Value {
    let script = format!("python {ROOT}/tests/python/read_bag.py {}", bag.display());
    let env = pyenv();
    let out = Command::new("bash")
        .args([
            "-c",
            &format!(
                "source {env}/bin/activate && source {env}/msg_ws/install/local_setup.bash && {script}",
                env = env.display()
            ),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_bag failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn u(v: &Value) -> u64 {
    v.as_u64()
        .unwrap_or_else(|| panic!("{v} is not an unsigned integer"))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

/// Checks that both readers decoded everything without error and agree with metadata.yaml.
fn check_readers(bag: &Value) {
    check_reader_counts(bag, false);
}

/// What readers find in a bag whose recorder was killed: as [`check_readers`], except that
/// `metadata.yaml` may lag the MCAP file by its last commit (the two cannot change in one
/// step; the metadata is renamed into place just after the MCAP block is written), and then
/// every message beyond its counts is logged at or after its end time.
fn check_killed_readers(bag: &Value) {
    check_reader_counts(bag, true);
}

fn check_reader_counts(bag: &Value, may_lag: bool) {
    let late = |r: &Value, key: &str, topic: &str| r[key].get(topic).map_or(0, u);
    for reader in ["rosbags", "mcap"] {
        let r = &bag[reader];
        assert!(r["error"].is_null(), "{reader}: {}", r["error"]);
        assert_eq!(u(&r["decode_errors"]), 0, "{reader}: {}", r);
        let recorded: serde_json::Map<String, Value> = bag["metadata"]["counts"]
            .as_object()
            .unwrap()
            .iter()
            .filter(|(_, n)| u(n) > 0)
            .map(|(k, n)| (k.clone(), n.clone()))
            .collect();
        let decoded = r["counts"].as_object().unwrap();
        for (topic, n) in decoded {
            let metadata = recorded.get(topic).map_or(0, u);
            if may_lag && u(n) != metadata {
                // Beyond the metadata only what was logged from its end on; before the end
                // exactly what it counts (a commit may split the messages of one log time).
                let after = late(r, "after_end", topic);
                let at = late(r, "at_end", topic);
                assert!(
                    u(n) - after - at <= metadata && metadata <= u(n) - after,
                    "{reader}: {topic}: {n} decoded ({at} at and {after} after the end time of \
                     metadata.yaml), metadata.yaml {metadata}"
                );
            } else {
                assert_eq!(u(n), metadata, "{reader}: {topic} vs metadata.yaml");
            }
        }
        for topic in recorded.keys() {
            assert!(decoded.contains_key(topic), "{reader}: {topic} not decoded");
        }
    }
    assert_eq!(bag["mcap"]["profile"], "ros2");
}

/// Gap-free sequences in the bag: signals sample indices, status chunk indices, IMU stamps.
/// Returns the number of chunks.
fn check_sequences(bag: &Value) -> usize {
    let r = &bag["rosbags"];
    let signals = r["signals"].as_array().unwrap();
    let mut next = 1;
    for s in signals {
        assert_eq!(u(&s["first_sample_index"]), next, "gap in signals");
        next += u(&s["n"]);
    }
    let status = r["status"].as_array().unwrap();
    for (k, s) in status.iter().enumerate() {
        assert_eq!(u(&s["chunk_index"]), k as u64, "gap in status");
    }
    let imu = r["imu"].as_array().unwrap();
    for w in imu.windows(2) {
        assert_eq!(
            u(&w[1][0]) - u(&w[0][0]),
            1_000_000,
            "IMU stamps not 1 ms apart"
        );
    }
    status.len()
}

/// Frequency of the largest line of a stretch of contact force.
fn dominant_line(force: &[f64], sample_rate: f64) -> f64 {
    amplitude_spectrum(force, sample_rate, 500.0)
        .into_iter()
        .skip(1)
        .fold(
            (0.0, 0.0),
            |best, (hz, a)| if a > best.1 { (hz, a) } else { best },
        )
        .0
}

/// rclpy receives every output; a speed and a defect published once by a short-lived
/// process (latched, before the node matched it) take effect (the contact
/// force's line moves from 3 V/(2 pi R0) at 62 m/s to 8 V/(2 pi R0) at 40 m/s); invalid
/// commands are refused with a /rosout warning and the node keeps running; what rclpy
/// decoded equals what the node recorded; the bag reads in rosbags and mcap-ros2-support.
#[test]
fn rclpy_peer_receives_outputs_and_commands_take_effect() {
    let _serial = one_at_a_time();
    let dir = scratch("live");
    let config = test_config(&dir, 1.0);
    // The one-shot commands may take up to one Fast DDS heartbeat period (3 s) to arrive.
    let (end, command_at, invalid_at) = (12.0, 3.0, 9.0);
    let chunks_run = (end / 0.05) as u64;
    in_netns(&format!(
        "{BIN} --config {cfg} node --duration {end} --localhost-only --quiet \
           --bag-dir {d} --bag-name live &\n\
         python {ROOT}/tools/echo.py /wheel_rail/status --count 2 > {d}/echo.txt &\n\
         python {ROOT}/tests/python/peer.py --out {d}/peer.json --end {end} \
           --command-at {command_at} --invalid-at {invalid_at} --speed 40 --order 8 --amplitude 150e-6\n\
         wait",
        cfg = config.display(),
        d = dir.display()
    ));
    let peer: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("peer.json")).unwrap()).unwrap();
    // tools/echo.py, the `ros2 topic echo` stand-in, printed two status messages as YAML.
    let echo = std::fs::read_to_string(dir.join("echo.txt")).unwrap();
    assert_eq!(echo.matches("---").count(), 2, "{echo}");
    assert!(
        echo.contains("header:\n  stamp:\n    sec: ") && echo.contains("chunk_index: "),
        "{echo}"
    );
    let bag = read_bag(&dir.join("live"));
    check_readers(&bag);
    let chunks = check_sequences(&bag);
    assert_eq!(chunks as u64, chunks_run, "{end} s in 50 ms chunks");
    let counts = &bag["metadata"]["counts"];
    assert_eq!(u(&counts["/wheel_rail/signals"]), 2 * chunks_run);
    assert_eq!(u(&counts["/wheel_rail/axle_box/imu"]), 50 * chunks_run);
    assert_eq!(u(&counts["/wheel_rail/contact_force"]), 50 * chunks_run);
    assert_eq!(u(&counts["/wheel_rail/speed"]), chunks_run);
    // Inputs are recorded too, the refused ones included, and the two warnings.
    assert_eq!(u(&counts["/wheel_rail/speed_cmd"]), 2);
    assert_eq!(u(&counts["/wheel_rail/defect"]), 2);
    assert_eq!(u(&counts["/wheel_rail/wheel_defect"]), 1);
    assert_eq!(u(&counts["/rosout"]), 2);
    assert_eq!(bag["rosbags"]["defect"], serde_json::json!([[8], [3, 4]]));

    // The live peer: every topic, without gaps once discovery is done (about 1.2 s).
    let status = peer["status"].as_array().unwrap();
    let first = u(&status[0]["chunk_index"]);
    assert!(first < 60, "rclpy matched only after chunk {first}");
    for (i, s) in status.iter().enumerate() {
        assert_eq!(
            u(&s["chunk_index"]),
            first + i as u64,
            "rclpy missed a status"
        );
    }
    let last = status.last().unwrap();
    assert_eq!(
        u(&last["chunk_index"]),
        chunks_run - 1,
        "the node ran to the end"
    );
    let oneshot = peer["oneshot"].as_str().unwrap();
    // Whether the fresh process published before or after discovery matched it depends on
    // timing (both happen here); either way the commands must arrive.
    assert!(
        oneshot.contains("confirmed: True"),
        "the one-shot sender's commands were not confirmed: {oneshot}"
    );
    eprintln!("one-shot sender: {oneshot}");
    assert_eq!(
        u(&last["accepted"]),
        3,
        "one-shot speed and defect, and the peer's wheel flat, accepted"
    );
    assert_eq!(
        u(&last["refused"]),
        2,
        "NaN speed and mismatched defect refused"
    );
    assert_eq!(f(&last["speed"]), 40.0);
    let warnings: Vec<&str> = peer["rosout"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["name"] == "wheel_rail_sim")
        .map(|l| l["msg"].as_str().unwrap())
        .collect();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings[0].contains("speed_cmd.data = NaN"),
        "{}",
        warnings[0]
    );
    assert!(warnings[1].contains("same length"), "{}", warnings[1]);

    // Ground truth: once the flat is on the wheel, it enters the contact once per revolution,
    // one circumference (2 pi R0 = 2.880 m) further along the track each time, at the same
    // wheel angle (to the travel of one sample: 3.1 mm, 6.8 mrad at 62 m/s).
    let events = peer["events"].as_array().unwrap();
    assert!(events.len() > 20, "{} flat events", events.len());
    for w in events.windows(2) {
        assert_eq!(w[0]["kind"], "rounded_flat");
        assert_eq!(u(&w[1]["revolution"]), u(&w[0]["revolution"]) + 1);
        let dx = f(&w[1]["position"]) - f(&w[0]["position"]);
        assert!((dx - 2.880).abs() < 3.5e-3, "flat events {dx} m apart");
        assert!((f(&w[1]["wheel_angle"]) - f(&w[0]["wheel_angle"])).abs() < 8e-3);
    }
    let pulses: u64 = peer["signals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            s["revolution_pulse"]
                .as_array()
                .unwrap()
                .iter()
                .map(u)
                .sum::<u64>()
        })
        .sum();
    assert!(pulses > 20, "{pulses} once-per-revolution pulses");
    assert!(u(&counts["/wheel_rail/defect_events"]) >= events.len() as u64);
    // 1 kHz: consecutive stamps 1 ms apart. What the peer reports first tells, on a failure,
    // a late match (first samples per topic) from a peer too slow for its queue (lag near 1 s).
    let imu = peer["imu"].as_array().unwrap();
    let gaps = imu
        .windows(2)
        .filter(|w| u(&w[1][0]) - u(&w[0][0]) != 1_000_000)
        .count();
    eprintln!(
        "rclpy: {} IMU samples, {gaps} gaps, lagged up to {} s, {} s CPU in {} s; first sample \
         per topic at {} s",
        imu.len(),
        peer["imu_lag_max"],
        peer["cpu_time"],
        peer["wall_time"],
        peer["first_wall"]
    );
    let expected_imu = (end - first as f64 * 0.05) * 1000.0;
    assert!(
        imu.len() as f64 > 0.97 * expected_imu,
        "rclpy got {} IMU samples of about {expected_imu}",
        imu.len()
    );
    assert_eq!(gaps, 0, "rclpy missed IMU samples");
    assert_eq!(
        f(&imu[0][2]),
        -1.0,
        "orientation covariance marked unknown (REP-145)"
    );
    assert_eq!(imu[0][3], "axle_box");
    // contact_force: the IMU's rate and stamps (its subscription matched within a chunk of
    // the IMU's), without gaps.
    let wrenches = peer["contact_force"].as_array().unwrap();
    assert!(
        wrenches.len().abs_diff(imu.len()) <= 50,
        "{} vs {}",
        wrenches.len(),
        imu.len()
    );
    for w in wrenches.windows(2) {
        assert_eq!(
            u(&w[1][0]) - u(&w[0][0]),
            1_000_000,
            "rclpy missed a contact force"
        );
    }

    // What rclpy decoded is what was recorded: signals by first sample index, IMU by stamp.
    let recorded: std::collections::HashMap<u64, &Value> = bag["rosbags"]["signals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (u(&s["first_sample_index"]), s))
        .collect();
    let signals = peer["signals"].as_array().unwrap();
    assert!(signals.len() > 250, "{} signal messages", signals.len());
    for s in signals {
        let r = recorded[&u(&s["first_sample_index"])];
        assert_eq!(
            s["contact_force"], r["contact_force"],
            "live vs recorded signals"
        );
    }
    let recorded_imu: std::collections::HashMap<u64, f64> = bag["rosbags"]["imu"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| (u(&m[0]), f(&m[1])))
        .collect();
    for m in imu {
        assert_eq!(f(&m[1]), recorded_imu[&u(&m[0])], "live vs recorded IMU");
    }

    // Physics through the wire: the dominant contact-force line before and after the commands,
    // from the full-rate signals rclpy received.
    let fs = f(&signals[0]["sample_rate"]);
    let force_between = |t0: f64, t1: f64| -> Vec<f64> {
        let (a, b) = ((t0 * fs) as u64, (t1 * fs) as u64);
        let mut out = Vec::new();
        for s in signals {
            let first = u(&s["first_sample_index"]);
            for (i, q) in s["contact_force"].as_array().unwrap().iter().enumerate() {
                let index = first + i as u64;
                if index > a && index <= b {
                    out.push(f(q));
                }
            }
        }
        assert_eq!(
            out.len() as u64,
            b - a,
            "continuous signals in [{t0}, {t1}] s"
        );
        out
    };
    let r0 = 0.45836624; // config/default.toml wheel.radius
    let before = dominant_line(&force_between(first as f64 * 0.05 + 0.2, command_at), fs);
    let expected_before = 3.0 * 62.0 / (2.0 * std::f64::consts::PI * r0); // 64.58 Hz
    assert!(
        (before - expected_before).abs() < 0.6,
        "before: {before} Hz vs {expected_before}"
    );
    let applied = status
        .iter()
        .find(|s| f(&s["target_speed"]) == 40.0)
        .map(|s| f(&s["sim_time"]))
        .expect("the speed command shows in status");
    assert!(applied < end - 3.0, "commands applied only at {applied} s");
    let after = dominant_line(&force_between(applied + 1.0, end), fs);
    let expected_after = 8.0 * 40.0 / (2.0 * std::f64::consts::PI * r0); // 111.1 Hz
    assert!(
        (after - expected_after).abs() < 0.3,
        "after: {after} Hz vs {expected_after}"
    );
}

/// SIGINT and SIGTERM finalise the bag (summary written, exit status 0), also when it is split
/// over several files; after SIGKILL the bag still reads in both readers with everything up to
/// the last commit, and metadata.yaml matches what the file holds.
#[test]
fn bag_survives_sigint_sigterm_and_sigkill() {
    let _serial = one_at_a_time();
    let dir = scratch("signals");
    let config = test_config(&dir, 0.25);
    // The SIGTERM run also splits its bag into files of 3 MB.
    let run = |signal: &str| {
        let split = if signal == "TERM" {
            "--split-size 3"
        } else {
            ""
        };
        format!(
            "{BIN} --config {cfg} node --rate-factor 5 --localhost-only --quiet {split} \
               --bag-dir {d} --bag-name {signal} & pid=$!\n\
             until [ -f {d}/{signal}/metadata.yaml ]; do sleep 0.1; done\n\
             sleep 2\nkill -{signal} $pid\nset +e; wait $pid; echo \"{signal} $?\"; set -e\n",
            cfg = config.display(),
            d = dir.display()
        )
    };
    let out = in_netns(&(run("INT") + &run("TERM") + &run("KILL")));
    for (signal, code) in [("INT", "0"), ("TERM", "0"), ("KILL", "137")] {
        assert!(
            out.lines().any(|l| l == format!("{signal} {code}")),
            "exit status after SIG{signal}: {out}"
        );
        let bag = read_bag(&dir.join(signal));
        if signal == "KILL" {
            check_killed_readers(&bag);
        } else {
            check_readers(&bag);
        }
        let chunks = check_sequences(&bag);
        // About 2 s at 5x real time: 200 chunks of 50 ms simulated; at least half of them.
        assert!(chunks > 100, "SIG{signal}: only {chunks} chunks recorded");
        let counts = &bag["metadata"]["counts"];
        let files = bag["mcap"]["files"].as_array().unwrap().len();
        assert_eq!(files > 1, signal == "TERM", "SIG{signal}: {files} files");
        let summary = bag["mcap"]["summary"].as_bool();
        if signal == "KILL" {
            // Up to the last commit (0.25 s of log time at most lost).
            assert_eq!(summary, Some(false), "a killed bag has no summary");
        } else {
            assert_eq!(summary, Some(true), "SIG{signal}: the bag is finalised");
            // Whole chunks: 2 signals, 50 IMU and contact-force samples, 1 speed per status.
            let status = u(&counts["/wheel_rail/status"]);
            assert_eq!(u(&counts["/wheel_rail/signals"]), 2 * status);
            assert_eq!(u(&counts["/wheel_rail/axle_box/imu"]), 50 * status);
            assert_eq!(u(&counts["/wheel_rail/speed"]), status);
        }
    }
}

/// A kill at the worst moment of a commit, between the MCAP block and the rename of
/// `metadata.yaml` (strace's fault injection sends SIGKILL as the 20th rename begins): the
/// bag reads in both readers with nothing lost, its metadata one commit behind the file
/// (messages beyond its counts, all logged from its end time on), and the next metadata left
/// aside as `.metadata.yaml.tmp`. A plain SIGKILL lands there only by chance (one CI run in
/// many did).
#[test]
fn bag_killed_between_its_mcap_block_and_metadata_lags_by_one_commit() {
    let _serial = one_at_a_time();
    let dir = scratch("kill_in_commit");
    let config = test_config(&dir, 0.25);
    let out = in_netns(&format!(
        "command -v strace >/dev/null || {{ echo 'this test needs strace (apt install strace)' >&2; exit 1; }}
         set +e
strace -f -qq -o /dev/null -e trace=rename,renameat,renameat2 \
           -e inject=rename,renameat,renameat2:signal=KILL:when=20 \
           {BIN} --config {cfg} node --rate-factor 5 --localhost-only --quiet \
           --bag-dir {d} --bag-name killed
echo \"exit $?\"",
        cfg = config.display(),
        d = dir.display()
    ));
    assert!(out.contains("exit 137"), "killed by SIGKILL: {out}");
    let bag_dir = dir.join("killed");
    assert!(
        bag_dir.join(".metadata.yaml.tmp").exists(),
        "the staged metadata"
    );
    let bag = read_bag(&bag_dir);
    check_killed_readers(&bag);
    check_sequences(&bag);
    let metadata = u(&bag["metadata"]["counts"]["/wheel_rail/signals"]);
    let decoded = u(&bag["rosbags"]["counts"]["/wheel_rail/signals"]);
    // One commit: at most 0.25 s of log (wall-clock) time, ~50 signals at 5x real time (51
    // measured when the pacing caught up), and never more than one 4 MiB MCAP chunk holds:
    // 127 signals of 33 KB.
    assert!(
        (metadata + 1..=metadata + 127).contains(&decoded),
        "metadata.yaml {metadata} signals, the file {decoded}: one commit behind"
    );
}

/// The shipped sample bag (bags/sample_62mps) reads in both readers, finalised, with the
/// counts bags/README.md gives; the accelerometer reads gravity along z up (REP-145): its mean
/// over the 3 s is g within the leftover of an unfinished 64.6 Hz period (~0.2 m/s^2).
#[test]
fn sample_bag_reads_in_both_readers() {
    let bag = read_bag(&Path::new(ROOT).join("bags/sample_62mps"));
    check_readers(&bag);
    assert_eq!(bag["mcap"]["summary"].as_bool(), Some(true));
    assert_eq!(check_sequences(&bag), 60);
    let counts = &bag["metadata"]["counts"];
    assert_eq!(u(&counts["/wheel_rail/signals"]), 120);
    assert_eq!(u(&counts["/wheel_rail/axle_box/imu"]), 3000);
    assert_eq!(u(&counts["/wheel_rail/contact_force"]), 3000);
    let z: Vec<f64> = bag["rosbags"]["imu"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| f(&m[1]))
        .collect();
    let mean = z.iter().sum::<f64>() / z.len() as f64;
    assert!((mean - 9.80665).abs() < 0.5, "mean {mean} m/s^2");
}

/// The standard interface files vendored in src/ros/interfaces/ (the MCAP schemas are made from
/// them) are byte-identical to those the ROS 2 wheels install.
#[test]
fn vendored_interfaces_match_the_installed_ones() {
    let vendored = Path::new(ROOT).join("src/ros/interfaces");
    let installed = pyenv().join("share");
    let mut checked = 0;
    for package in std::fs::read_dir(&vendored).unwrap() {
        let package = package.unwrap().path();
        for file in std::fs::read_dir(&package).unwrap() {
            let file = file.unwrap().path();
            let upstream = installed
                .join(package.file_name().unwrap())
                .join("msg")
                .join(file.file_name().unwrap());
            assert_eq!(
                std::fs::read_to_string(&file).unwrap(),
                std::fs::read_to_string(&upstream)
                    .unwrap_or_else(|e| panic!("{}: {e}", upstream.display())),
                "{} differs from {}",
                file.display(),
                upstream.display()
            );
            checked += 1;
        }
    }
    assert_eq!(
        checked, 13,
        "every vendored file, each against its upstream"
    );
}

/// A disk that fills up while recording: the node says so, stops recording and runs on to its
/// end; the bag keeps everything up to its last commit and reads in both readers.
#[test]
fn full_disk_stops_the_recording_not_the_node() {
    let _serial = one_at_a_time();
    let dir = scratch("full_disk");
    let config = test_config(&dir, 0.25);
    // A 3 MB file system of its own (a private mount namespace), copied out afterwards.
    let out = in_netns(&format!(
        "mkdir -p {d}/small\nunshare --mount bash -c '\
           mount -t tmpfs -o size=3m tmpfs {d}/small && \
           {BIN} --config {cfg} node --duration 8 --rate-factor 2 --localhost-only --quiet \
             --bag-dir {d}/small --bag-name full 2> {d}/stderr.txt; echo \"exit $?\"; \
           cp -r {d}/small/full {d}/copy'",
        cfg = config.display(),
        d = dir.display()
    ));
    let stderr = std::fs::read_to_string(dir.join("stderr.txt")).unwrap();
    assert!(out.contains("exit 0"), "{out}\n{stderr}");
    assert!(
        stderr.contains("recording stops, the simulation goes on"),
        "{stderr}"
    );
    assert!(
        stderr.contains("stopped after 8.00 s simulated"),
        "{stderr}"
    );
    let bag = read_bag(&dir.join("copy"));
    check_readers(&bag);
    let chunks = check_sequences(&bag);
    // 3 MB hold about 3.5 s of the 8 s.
    assert!((20..160).contains(&chunks), "{chunks} chunks recorded");
}

/// Two wheelsets: the node publishes and records each wheelset's accelerometer and contact
/// force on its own topics (axle_box_<k>/imu, contact_force_<k>) and tags the signals with
/// the wheelset; `defect_<k>` inputs exist for each; everything reads in both readers.
#[test]
fn two_wheelsets_have_topics_of_their_own() {
    let _serial = one_at_a_time();
    let dir = scratch("bogie");
    let config = test_config(&dir, 0.25);
    let out = in_netns(&format!(
        "{BIN} --config {cfg} node --wheelsets 2 --duration 2 --rate-factor 0 --localhost-only --quiet \
           --bag-dir {d} --bag-name bogie 2>&1",
        cfg = config.display(),
        d = dir.display()
    ));
    // Alone in its network namespace, nobody subscribes: nothing is handed to DDS, /clock
    // included (the node's own spinner reads /clock and is not counted as a subscriber).
    let number_before = |marker: &str| -> u64 {
        let end = out
            .find(marker)
            .unwrap_or_else(|| panic!("{marker:?} in {out}"));
        let digits = out[..end].rsplit(|c: char| !c.is_ascii_digit()).next();
        digits
            .and_then(|d| d.parse().ok())
            .unwrap_or_else(|| panic!("a count before {marker:?} in {out}"))
    };
    let published = number_before(" messages published");
    let unsubscribed = number_before(" with no subscriber");
    assert!(published > 0, "{out}");
    assert_eq!(unsubscribed, published, "{out}");
    let bag = read_bag(&dir.join("bogie"));
    check_readers(&bag);
    let counts = &bag["metadata"]["counts"];
    for k in [1, 2] {
        assert_eq!(
            u(&counts[format!("/wheel_rail/axle_box_{k}/imu")]),
            2000,
            "wheelset {k}"
        );
        assert_eq!(
            u(&counts[format!("/wheel_rail/contact_force_{k}")]),
            2000,
            "wheelset {k}"
        );
    }
    assert!(counts.get("/wheel_rail/axle_box/imu").is_none());
    assert_eq!(u(&counts["/wheel_rail/signals"]), 2 * 2 * 40);
    for k in [1u64, 2] {
        let mut next = 1;
        for s in bag["rosbags"]["signals"].as_array().unwrap() {
            if u(&s["wheelset"]) == k {
                assert_eq!(
                    u(&s["first_sample_index"]),
                    next,
                    "gap in wheelset {k}'s signals"
                );
                next += u(&s["n"]);
            }
        }
        assert_eq!(next, 40_001, "wheelset {k}: 2 s at 20 kHz");
    }
    let topics: Vec<&str> = bag["metadata"]["counts"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    for t in [
        "/wheel_rail/defect_1",
        "/wheel_rail/defect_2",
        "/wheel_rail/wheel_defect_2",
    ] {
        assert!(topics.contains(&t), "{t} missing from {topics:?}");
    }
}

/// `--ros-args` remaps (of topics and services) and parameters, the parameter services,
/// `/clock` and sim time, `~/pause`, `~/reset` (remapped to `~/restart`) and `/diagnostics`,
/// all through rclpy.
#[test]
fn behaves_like_a_ros2_node_for_rclpy() {
    let _serial = one_at_a_time();
    let dir = scratch("conventions");
    let config = test_config(&dir, 1.0);
    // The example of the README (it turns the sensor model on).
    let params = Path::new(ROOT).join("config/node_params.yaml");
    let out = dir.join("conventions.json");
    in_netns(&format!(
        "{BIN} --config {cfg} node --duration 300 --localhost-only --quiet --no-record \
           --ros-args -r __ns:=/train1 -r __node:=sim1 -r status:=health \
           -r '~/reset:=~/restart' --params-file {params} -p speed:=55.0 -- &\nnode=$!\n\
         python {ROOT}/tests/python/conventions.py --out {out}\n\
         kill -INT $node; wait $node",
        cfg = config.display(),
        params = params.display(),
        out = out.display()
    ));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let text = serde_json::to_string_pretty(&r).unwrap();
    let b = |k: &str| r[k].as_bool().unwrap_or_else(|| panic!("{k} in {text}"));
    // Remapped name, namespace and topic.
    assert!(b("in_graph"), "{text}");
    assert!(
        u(&r["health_publishers"]) >= 1 && u(&r["status_publishers"]) == 0,
        "{text}"
    );
    // Parameters: launch values, description and range, refusals with reasons.
    assert!(b("services"), "{text}");
    let names: Vec<&str> = r["names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for n in [
        "speed",
        "rate_factor",
        "imu.sensor.enabled",
        "use_sim_time",
        "sample_rate",
    ] {
        assert!(names.contains(&n), "{n} not listed: {names:?}");
    }
    // The file says 62, the -p after it 55: the last one given wins, as in rcl.
    assert_eq!(f(&r["get"]["speed"]), 55.0, "-p speed:=55.0");
    assert!(
        r["get"]["sensor"].as_bool().unwrap(),
        "from the params file"
    );
    assert_eq!(f(&r["get"]["sample_rate"]), 20_000.0);
    assert_eq!(u(&r["get"]["nope_type"]), 0, "undeclared: NOT_SET");
    let d = &r["describe_speed"];
    assert_eq!(u(&d["type"]), 3, "double");
    assert!(d["description"].as_str().unwrap().contains("m/s"), "{d}");
    assert!(!d["read_only"].as_bool().unwrap());
    // [0, node.limits.max_speed] of config/default.toml.
    assert_eq!(d["range"][0][1].as_f64(), Some(100.0), "{d}");
    assert!(b("describe_sample_rate_read_only"));
    assert!(r["set_speed_40"]["successful"].as_bool().unwrap(), "{text}");
    assert!(
        b("target_followed"),
        "status.target_speed never became 40: {text}"
    );
    for (key, why) in [
        ("set_speed_1000", "out of range"),
        ("set_speed_string", "must be a double"),
        ("set_sample_rate", "read-only"),
        ("set_undeclared", "not declared"),
    ] {
        assert!(!r[key]["successful"].as_bool().unwrap(), "{key}: {text}");
        let reason = r[key]["reason"].as_str().unwrap();
        assert!(reason.contains(why), "{key}: {reason}");
    }
    assert_eq!(
        f(&r["speed_after_refusals"]),
        40.0,
        "a refusal changes nothing"
    );
    assert_eq!(
        f(&r["speed_after_topic"]),
        30.0,
        "speed_cmd and the parameter agree"
    );
    let events = r["events"].as_array().unwrap();
    assert!(
        events
            .iter()
            .any(|e| e["changed"][0][0] == "speed" && e["changed"][0][1] == 40.0),
        "/parameter_events: {events:?}"
    );
    // Sim time: a use_sim_time peer's now() is the node's stamps (within a chunk of 50 ms
    // plus the peer's spin period).
    for lag in r["sim_time_minus_status_stamp"].as_array().unwrap() {
        assert!(f(lag).abs() < 0.2, "sim-time lag {lag}: {text}");
    }
    // /clock reaches a peer of another participant (the node's own spinner reads it too, and
    // is not counted as a subscriber: src/ros/node/io.rs, `ReadHereToo`).
    assert!(u(&r["clock_messages"]) > 10, "{text}");
    assert!(b("clock_monotonic"));
    // Pause: nothing published, /clock stopped, diagnostics say so; resume without a jump.
    assert!(r["pause"]["success"].as_bool().unwrap() && r["resume"]["success"].as_bool().unwrap());
    assert_eq!(u(&r["clock_during_pause"]), 0, "{text}");
    assert_eq!(u(&r["status_during_pause"]), 0, "{text}");
    assert!(b("diagnostics_paused"), "{text}");
    // 1.5 s passed paused; /clock goes on from where it stopped (100 Hz clock, 1x).
    assert!(f(&r["clock_step_over_pause_s"]) < 0.2, "{text}");
    // Reset, at its remapped name only: the chunk index and time go on.
    assert!(!b("reset_at_unmapped_name"), "{text}");
    assert!(b("reset_service"), "{text}");
    assert!(r["reset"]["success"].as_bool().unwrap());
    let chunks = &r["chunks_over_reset"];
    assert!(u(&chunks[1]) > u(&chunks[0]), "{text}");
    assert!(f(&r["sim_time_over_reset"][1]) > f(&r["sim_time_over_reset"][0]));
    // Diagnostics at 1 Hz, as diagnostic_updater names them.
    let diag = &r["diagnostics"].as_array().unwrap()[0]["status"][0];
    assert_eq!(diag["name"], "sim1: simulation", "{diag}");
    assert!(diag["hardware_id"]
        .as_str()
        .unwrap()
        .starts_with("wheelrail"));
    assert!(u(&diag["level"]) <= 1, "{diag}");
    assert!(diag["keys"]
        .as_array()
        .unwrap()
        .iter()
        .any(|k| k == "simulated time [s]"));
}
