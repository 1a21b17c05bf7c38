//! The Python package (`python/`, pyo3 + maturin) built from this clone in a fresh venv of
//! its own, then its pytest suite (python/tests): the summary equals the CLI's JSON to 1e-9,
//! signals, errors, the GIL, sweeps and datasets on a two-process dask.distributed cluster.

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_wheelrail");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(what: &str, cmd: &mut Command) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn python_package_builds_and_passes_its_tests() {
    let env = Path::new(ROOT).join("target/pywheel");
    // A fresh venv each time: what `pip install ./python` does on a user's machine.
    let _ = std::fs::remove_dir_all(&env);
    run(
        "python3 -m venv",
        Command::new("python3").args(["-m", "venv"]).arg(&env),
    );
    let pip = env.join("bin/pip");
    run(
        "pip install ./python",
        Command::new(&pip)
            .args([
                "install",
                "--quiet",
                "./python[pandas,dask,parquet]",
                "pytest",
            ])
            .current_dir(ROOT),
    );
    // From outside the source tree, so that the installed package is the one imported.
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pytest");
    std::fs::create_dir_all(&scratch).unwrap();
    run(
        "pytest python/tests",
        Command::new(env.join("bin/python"))
            .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
            .arg(Path::new(ROOT).join("python/tests"))
            .env("WHEELRAIL_BIN", BIN)
            .current_dir(&scratch),
    );
}
