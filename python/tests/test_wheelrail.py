"""The Python module against the CLI it wraps, and on a two-process dask cluster."""

import json
import math
import os
import subprocess
import threading

import numpy as np
import pytest

import wheelrail

BIN = os.environ.get("WHEELRAIL_BIN", "wheelrail")


def cli_json(*flags):
    out = subprocess.run([BIN, "simulate", "--json", *flags], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def cli_error(*flags):
    out = subprocess.run([BIN, "simulate", *flags], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    return out.stderr.strip().removeprefix("error: ")


def same(a, b, path="", tol=1e-9):
    """Equal structure; numbers within tol relative (compute time excepted)."""
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))}"
        for k in a:
            if k != "compute_seconds":
                same(a[k], b[k], f"{path}.{k}", tol)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]", tol)
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=tol, abs_tol=1e-300), f"{path}: {a} vs {b}"
    else:
        assert a == b, f"{path}: {a!r} vs {b!r}"


def test_summary_is_the_cli_json():
    r = wheelrail.simulate(speed=62.0, duration=0.6, settle=0.1)
    same(r.summary, cli_json("--speed", "62", "--duration", "0.6", "--settle", "0.1"))


def test_defects_and_two_wheelsets_match_the_cli():
    kw = dict(speed=40.0, duration=0.5, settle=0.1, flat=["0.04,5e-4,0.3"], joint=["2.0,1e-3,0.02"],
              wheelsets=2, spacing=2.5, bogie=True)
    r = wheelrail.simulate(**kw)
    same(r.summary, cli_json("--speed", "40", "--duration", "0.5", "--settle", "0.1", "--flat", "0.04,5e-4,0.3",
                             "--joint", "2.0,1e-3,0.02", "--wheelsets", "2", "--spacing", "2.5", "--bogie"))
    assert len(r.wheelsets) == 2 and r.summary["bogie"] is True
    assert r.wheelsets[1]["wheel_defect"].max() >= 1, "ground truth of the flat on the trailing wheel too"


def test_signals_have_the_run_length_and_are_finite():
    r = wheelrail.simulate(speed=62.0, duration=0.5)
    n = 10_000  # 0.5 s at 20 kHz (config/default.toml numerics.sample_rate)
    for name, v in r.signals.items():
        assert v.dtype == np.float64 and v.shape == (n,), name
        assert np.isfinite(v).all(), name
    assert r.signals["time_s"][0] == pytest.approx(1 / 20_000)
    assert np.all(np.diff(r.signals["position_m"]) > 0)
    df = r.to_pandas()
    assert df.index.name == "time_s" and "axle_box_acceleration_m_per_s2" in df and len(df) == n


def test_config_as_a_path_or_a_dict():
    import tomllib
    path = os.path.join(os.path.dirname(__file__), "..", "..", "config", "default.toml")
    with open(path, "rb") as f:
        table = tomllib.load(f)
    table["wheelset"]["modal_damping"] = 0.05
    a = wheelrail.simulate(config=table, speed=62.0, duration=0.4, settle=0.1, signals=False).summary
    b = wheelrail.simulate(zeta=0.05, speed=62.0, duration=0.4, settle=0.1, signals=False).summary
    same(a, b)
    c = wheelrail.simulate(config=path, speed=62.0, duration=0.4, settle=0.1, signals=False).summary
    assert c["modal_damping"] == 0.02


def test_bad_keywords_and_values_raise_value_error_like_the_cli():
    with pytest.raises(ValueError, match="unknown keyword 'sped'"):
        wheelrail.simulate(sped=40.0)
    with pytest.raises(ValueError) as e:
        wheelrail.simulate(zeta=2.0)
    assert str(e.value) == cli_error("--zeta=2")
    with pytest.raises(ValueError) as e:
        wheelrail.simulate(speed=-1.0)
    assert str(e.value) == cli_error("--speed=-1")
    with pytest.raises(ValueError, match="rigid_wheelset is a switch"):
        wheelrail.simulate(rigid_wheelset="yes")
    with pytest.raises(ValueError, match="config must be"):
        wheelrail.simulate(config=3)
    with pytest.raises(ValueError, match="unknown keyword 'sped'"):
        wheelrail.sweep([{"speed": 40.0}, {"sped": 1.0}])


def test_the_solver_releases_the_gil():
    # A Python thread keeps counting while the solver runs (it could not if the call held the GIL).
    counts, running = [0], [True]

    def count():
        while running[0]:
            counts[0] += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        before = counts[0]
        wheelrail.simulate(speed=62.0, duration=1.0, signals=False)
        during = counts[0] - before
    finally:
        running[0] = False
        t.join()
    assert during > 10_000, during


def test_sweep_locally_and_on_a_two_process_cluster_equal_the_serial_run():
    distributed = pytest.importorskip("dask.distributed")
    cases = [{"speed": v, "duration": 0.4, "settle": 0.1} for v in (40.0, 55.0, 62.0, 70.0)]
    serial = [wheelrail.simulate(signals=False, **c).summary for c in cases]
    strip = lambda s: {k: v for k, v in s.items() if k != "compute_seconds"}
    assert [strip(s) for s in wheelrail.sweep(cases)] == [strip(s) for s in serial]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        on_dask = wheelrail.sweep(cases, client=client)
        # Each worker process built the grid once at most.
        built = client.run(lambda: __import__("wheelrail")._native.grids_built())
    assert [strip(s) for s in on_dask] == [strip(s) for s in serial]
    assert all(b <= 1 for b in built.values()), built


def test_a_sweep_over_tracks_keeps_only_the_last_grids():
    import tomllib
    base = tomllib.loads(wheelrail._native.default_config_toml())
    built = wheelrail._native.grids_built()
    for k in range(6):
        config = json.loads(json.dumps(base))
        config["track"]["pad"]["k_vertical"] = 2.0e8 + 1.0e7 * k
        wheelrail.simulate(config=config, duration=0.01, summary=False, signals=False)
    # One grid per track was built, and no more than four are kept (45 MB each).
    assert wheelrail._native.grids_built() - built == 6
    assert wheelrail._native.grids_kept() <= 4


SPEC_TOML = """
samples = 6
seed = 7
duration = 0.2
shard_size = 2
channels = ["axle_box_acceleration_m_per_s2", "contact_force_n"]
speed = {uniform = [30.0, 70.0]}

[defect]
weights = {none = 1, polygon = 1, flat = 1}
polygon_order = {integers = [1, 10]}
polygon_amplitude = {uniform = [1e-5, 1e-4]}
flat_length = {uniform = [0.02, 0.05]}
flat_depth = {uniform = [1e-4, 5e-4]}

[rail]
roughness = {choice = ["none", "iso3095"]}

[track]
"track.pad.k_vertical" = {uniform = [2.0e8, 3.5e8]}

[sensor]
rate = 5000.0
noise_density = {uniform = [1e-3, 1e-2]}
"""

SPEC = {
    "samples": 6, "seed": 7, "duration": 0.2, "shard_size": 2,
    "channels": ["axle_box_acceleration_m_per_s2", "contact_force_n"],
    "speed": {"uniform": [30.0, 70.0]},
    "defect": {"weights": {"none": 1, "polygon": 1, "flat": 1},
               "polygon_order": {"integers": [1, 10]}, "polygon_amplitude": {"uniform": [1e-5, 1e-4]},
               "flat_length": {"uniform": [0.02, 0.05]}, "flat_depth": {"uniform": [1e-4, 5e-4]}},
    "rail": {"roughness": {"choice": ["none", "iso3095"]}},
    "track": {"track.pad.k_vertical": {"uniform": [2.0e8, 3.5e8]}},
    "sensor": {"rate": 5000.0, "noise_density": {"uniform": [1e-3, 1e-2]}},
}


def parts(out):
    """The Parquet parts of a dataset directory, as bytes."""
    return {f: (out / f).read_bytes() for f in sorted(os.listdir(out)) if f.endswith(".parquet")}


def test_dataset_is_reproducible_sharded_on_dask_and_the_cli(tmp_path):
    import pyarrow.parquet as pq
    distributed = pytest.importorskip("dask.distributed")
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SPEC_TOML)
    serial = tmp_path / "serial"
    m = wheelrail.dataset(str(spec_path), str(serial))
    assert m["samples"] == 6 and [p["first_sample"] for p in m["parts"]] == [0, 2, 4]
    assert (serial / "_manifest.json").exists()
    rows = [r for f in sorted(parts(serial)) for r in pq.read_table(serial / f).to_pylist()]
    assert [r["sample"] for r in rows] == list(range(6))
    for r in rows:
        assert len(r["axle_box_acceleration_m_per_s2"]) == 4000  # 0.2 s at 20 kHz
        assert len(r["accelerometer_m_per_s2"]) == 1000  # 0.2 s at the sensor's 5 kHz
        assert np.isfinite(r["axle_box_acceleration_m_per_s2"]).all()
        assert max(r["contact_force_n"]) == r["max_force_n"]
        assert r["defect"] in ("none", "polygon", "flat") and 30 <= r["speed_m_per_s"] <= 70
        assert 2.0e8 <= r["track.pad.k_vertical"] <= 3.5e8
        assert 1e-3 <= r["sensor_noise_density_m_per_s2_per_sqrt_hz"] <= 1e-2
        # The labels say what the sample is: a flat's length, a polygon's order.
        assert (r["flat_length_m"] > 0) == (r["defect"] == "flat")
        assert (r["polygon_order"] > 0) == (r["defect"] == "polygon")
    # The directory opens as one table (the manifest's leading `_` keeps readers off it).
    pd = pytest.importorskip("pandas")
    df = pd.read_parquet(serial)
    assert sorted(df["sample"]) == list(range(6)) and len(df["accelerometer_m_per_s2"][0]) == 1000
    data = parts(serial)
    # The same spec as a dict: the same samples.
    wheelrail.dataset(SPEC, str(tmp_path / "dict"))
    assert parts(tmp_path / "dict") == data
    # The CLI makes the same files, byte for byte.
    subprocess.run([BIN, "dataset", str(spec_path), "--out", str(tmp_path / "cli"), "--no-progress"],
                   check=True, capture_output=True)
    assert parts(tmp_path / "cli") == data
    # Shards 1/2 and 2/2 make the same parts.
    sharded = tmp_path / "sharded"
    wheelrail.dataset(str(spec_path), str(sharded), shard=(1, 2))
    wheelrail.dataset(str(spec_path), str(sharded), shard=(2, 2))
    assert parts(sharded) == data
    # And so does a two-process cluster.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        wheelrail.dataset(str(spec_path), str(tmp_path / "dask"), client=client)
    assert parts(tmp_path / "dask") == data


def test_dataset_spec_errors_name_the_key(tmp_path):
    with pytest.raises(ValueError, match="speed.uniform"):
        wheelrail.dataset({**SPEC, "speed": {"uniform": [70.0, 30.0]}}, str(tmp_path / "a"))
    with pytest.raises(ValueError, match="'track.nope' is not a config key"):
        wheelrail.dataset({**SPEC, "track": {"track.nope": 1.0}}, str(tmp_path / "b"))
    with pytest.raises(ValueError, match="sensor.rate = 3000: the solver's rate"):
        wheelrail.dataset({**SPEC, "sensor": {"rate": 3000.0}}, str(tmp_path / "c"))
    with pytest.raises(ValueError, match="spec: defect.weights.dent: unknown defect"):
        wheelrail.dataset({**SPEC, "defect": {"weights": {"dent": 1.0}}}, str(tmp_path / "d"))
    with pytest.raises(ValueError, match=r"spec: speed = 120 is out of range: allowed \[0, 100\]"):
        wheelrail.dataset({**SPEC, "speed": 120.0}, str(tmp_path / "e"))
