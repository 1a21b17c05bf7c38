"""Labelled datasets for condition-monitoring models: a spec of distributions -> N samples,
each the virtual axle-box accelerometer (and optionally every channel) with its ground-truth
labels, written as Parquet shards with a manifest.

Sample i draws its parameters from its own generator, seeded with (spec seed, i): a sample is
the same whichever shard, process or machine made it. Shard files hold `shard_size`
consecutive samples (`part-<first sample>.parquet`); `shard=(k, n)` makes the parts whose
index is k-1 modulo n, so that any batch system (Slurm arrays, Kubernetes indexed jobs) can
split the work, and `client=` spreads the parts over a dask.distributed cluster.

Spec (TOML):

    samples = 1000          # -, number of samples
    seed = 1                # -, master seed
    duration = 1.0          # s, simulated time per sample (after the solver's pre-roll)
    shard_size = 100        # -, samples per Parquet file
    channels = ["axle_box_acceleration_m_per_s2"]   # or ["all"]
    wheelsets = 1           # -, optional: a bogie (labels per wheelset in the signals)

    [speed]                 # m/s: {uniform = [lo, hi]} or {choice = [...]} or a number
    uniform = [20.0, 80.0]

    [defect]                # what is on the wheel, with weights
    weights = {none = 0.2, polygon = 0.4, flat = 0.4}
    polygon_order = {integers = [1, 20]}           # -, harmonic order
    polygon_amplitude = {uniform = [1.0e-5, 1.0e-4]}   # m
    flat_length = {uniform = [0.01, 0.06]}         # m
    flat_depth = {uniform = [1.0e-4, 1.0e-3]}      # m
    flat_shape = {choice = ["rounded", "new"]}

    [rail]                  # rail roughness spectrum, or none
    roughness = {choice = ["none", "iso3095", "german-low"]}

    [track]                 # optional: config keys drawn per sample (dotted, SI as in the config)
    "track.pad.k_vertical" = {uniform = [2.0e8, 3.5e8]}
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore


def _draw(rng: np.random.Generator, dist: Any, name: str):
    """One value of a distribution of the spec."""
    if isinstance(dist, (int, float, str, bool)):
        return dist
    if not isinstance(dist, Mapping) or len(dist) != 1:
        raise ValueError(f"spec: {name} must be a value or one of uniform, integers, choice; got {dist!r}")
    (kind, args), = dist.items()
    if kind == "uniform":
        lo, hi = args
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(f"spec: {name}.uniform = {args!r}: needs finite lo <= hi")
        return float(rng.uniform(lo, hi))
    if kind == "integers":
        lo, hi = args
        return int(rng.integers(lo, hi, endpoint=True))
    if kind == "choice":
        return args[int(rng.integers(0, len(args)))]
    raise ValueError(f"spec: {name}: unknown distribution {kind!r}; allowed uniform, integers, choice")


def _set_config_key(config: dict, dotted: str, value):
    table = config
    parts = dotted.split(".")
    for p in parts[:-1]:
        if p not in table or not isinstance(table[p], dict):
            raise ValueError(f"spec: [track] key {dotted!r} is not a config key")
        table = table[p]
    if parts[-1] not in table:
        raise ValueError(f"spec: [track] key {dotted!r} is not a config key")
    table[parts[-1]] = value


def sample_case(spec: Mapping, i: int) -> tuple[dict, dict, Optional[dict]]:
    """The simulate keywords, the labels and the config overrides of sample i."""
    rng = np.random.default_rng([int(spec.get("seed", 0)), i])
    labels: dict[str, Any] = {"sample": i}
    kw: dict[str, Any] = {"duration": float(spec.get("duration", 1.0))}
    kw["speed"] = labels["speed_m_per_s"] = float(_draw(rng, spec.get("speed", 62.0), "speed"))
    if "wheelsets" in spec:
        kw["wheelsets"] = int(spec["wheelsets"])
    d = spec.get("defect", {})
    weights = d.get("weights", {"polygon": 1.0})
    kinds = list(weights)
    p = np.array([weights[k] for k in kinds], dtype=float)
    if (p < 0).any() or p.sum() <= 0:
        raise ValueError(f"spec: defect.weights = {weights!r}: needs non-negative weights with a positive sum")
    kind = kinds[int(rng.choice(len(kinds), p=p / p.sum()))]
    labels.update(defect=kind, polygon_order=0, polygon_amplitude_m=0.0, flat_length_m=0.0,
                  flat_depth_m=0.0, flat_shape="")
    if kind == "none":
        kw["amplitude"] = 0.0
    elif kind == "polygon":
        kw["order"] = labels["polygon_order"] = int(_draw(rng, d.get("polygon_order", 3), "defect.polygon_order"))
        kw["amplitude"] = labels["polygon_amplitude_m"] = float(
            _draw(rng, d.get("polygon_amplitude", 1e-4), "defect.polygon_amplitude"))
    elif kind == "flat":
        kw["amplitude"] = 0.0
        length = float(_draw(rng, d.get("flat_length", 0.04), "defect.flat_length"))
        depth = float(_draw(rng, d.get("flat_depth", 5e-4), "defect.flat_depth"))
        shape = str(_draw(rng, d.get("flat_shape", "rounded"), "defect.flat_shape"))
        start = float(rng.uniform(0.0, 1.0))
        kw["flat"] = [f"{length!r},{depth!r},{start!r}"]
        kw["flat_shape"] = shape
        labels.update(flat_length_m=length, flat_depth_m=depth, flat_shape=shape)
    else:
        raise ValueError(f"spec: defect kind {kind!r}; allowed none, polygon, flat")
    roughness = str(_draw(rng, spec.get("rail", {}).get("roughness", "none"), "rail.roughness"))
    labels["roughness"] = roughness
    labels["roughness_seed"] = 0
    if roughness != "none":
        seed = int(rng.integers(0, 2**31))
        kw["roughness"] = roughness
        kw["roughness_seed"] = labels["roughness_seed"] = seed
    overrides = None
    track = spec.get("track", {})
    if track:
        overrides = {key: float(_draw(rng, dist, key)) for key, dist in sorted(track.items())}
        labels.update(overrides)
    return kw, labels, overrides


def _config_for(overrides: Optional[dict]):
    if not overrides:
        return None
    config = tomllib.loads(_default_config_text())
    for key, value in overrides.items():
        _set_config_key(config, key, value)
    return config


def _default_config_text() -> str:
    from . import _native
    return _native.default_config_toml()


def _part(spec: Mapping, block: int, out: str) -> dict:
    """Makes one Parquet part; returns its manifest entry."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from . import simulate

    size = int(spec.get("shard_size", 100))
    n = int(spec["samples"])
    first, last = block * size, min(n, (block + 1) * size)
    channels = spec.get("channels", ["axle_box_acceleration_m_per_s2"])
    rows: dict[str, list] = {}
    for i in range(first, last):
        kw, labels, overrides = sample_case(spec, i)
        r = simulate(config=_config_for(overrides), summary=False, **kw)
        wanted = list(r.signals) if channels == ["all"] else channels
        for k, v in labels.items():
            rows.setdefault(k, []).append(v)
        t = r.signals["time_s"]
        rows.setdefault("sample_rate_hz", []).append(round(1.0 / float(t[1] - t[0])))
        for name in wanted:
            if name not in r.signals:
                raise ValueError(f"spec: channels: {name!r} is not a channel; allowed: {', '.join(r.signals)}")
            rows.setdefault(name, []).append(r.signals[name])
        force = r.signals["contact_force_n"]
        rows.setdefault("max_force_n", []).append(float(force.max()))
        rows.setdefault("min_force_n", []).append(float(force.min()))
    columns = {}
    for k, v in rows.items():
        if isinstance(v[0], np.ndarray):
            # One list<float64> column from the concatenated samples and their offsets (a
            # list of arrays converts element by element: 4 ms a sample).
            offsets = np.concatenate([[0], np.cumsum([len(x) for x in v])]).astype(np.int64)
            columns[k] = pa.LargeListArray.from_arrays(pa.array(offsets), pa.array(np.concatenate(v)))
        else:
            columns[k] = pa.array(v)
    path = Path(out) / f"part-{first:06d}.parquet"
    pq.write_table(pa.table(columns), path)
    return {"file": path.name, "first_sample": first, "samples": last - first}


def _blocks(spec: Mapping) -> int:
    n, size = int(spec["samples"]), int(spec.get("shard_size", 100))
    if n < 1 or size < 1:
        raise ValueError(f"spec: samples = {n} and shard_size = {size} must be >= 1")
    return (n + size - 1) // size


def load_spec(spec: Any) -> dict:
    if isinstance(spec, (str, os.PathLike)):
        with open(spec, "rb") as f:
            return tomllib.load(f)
    return dict(spec)


def dataset(spec: Any, out: str, client=None, shard: Optional[tuple[int, int]] = None) -> dict:
    """Writes the samples of `spec` (a TOML path or a dict) under `out`; returns the manifest
    (also written as `out/manifest.json`). `shard=(k, n)`: only the parts of shard k of n."""
    spec = load_spec(spec)
    Path(out).mkdir(parents=True, exist_ok=True)
    blocks = range(_blocks(spec))
    if shard is not None:
        k, n = shard
        if not (1 <= k <= n):
            raise ValueError(f"shard = {k}/{n}: needs 1 <= K <= N")
        blocks = [b for b in blocks if b % n == k - 1]
    if client is not None:
        parts = client.gather(client.map(_part, [spec] * len(blocks), list(blocks), [out] * len(blocks),
                                         pure=False))
    else:
        parts = [_part(spec, b, out) for b in blocks]
    from . import __version__
    manifest = {"wheelrail": __version__, "spec": spec, "shard": list(shard) if shard else None,
                "parts": parts}
    name = "manifest.json" if shard is None else f"manifest-{shard[0]}-of-{shard[1]}.json"
    (Path(out) / name).write_text(json.dumps(manifest, indent=1))
    return manifest


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m wheelrail.dataset", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", help="dataset spec (TOML)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--shard", help="K/N: make shard K of N (1-based)")
    a = p.parse_args(argv)
    shard = None
    if a.shard:
        try:
            k, n = (int(x) for x in a.shard.split("/"))
        except ValueError:
            p.error(f"--shard {a.shard}: expected K/N, e.g. 3/10")
        shard = (k, n)
    try:
        m = dataset(a.spec, a.out, shard=shard)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    print(f"wrote {sum(part['samples'] for part in m['parts'])} samples in {len(m['parts'])} part(s) to {a.out}")


if __name__ == "__main__":
    main()
