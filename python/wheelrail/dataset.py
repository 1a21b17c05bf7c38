"""Labelled datasets for condition-monitoring models: a spec of distributions -> N samples,
each the virtual axle-box accelerometer (and optionally every channel) with its ground-truth
labels, written as Parquet parts with a manifest.

This is `wheelrail dataset` of the command line, part by part: the sampling, the runs and the
Parquet writing are the crate's, so that a part made here, by the CLI, on a Dask worker or in
any shard is the same file byte for byte. Sample i is drawn from ChaCha8 keyed with (spec
seed, i). Part files hold `shard_size` consecutive samples (`part-<first sample>.parquet`);
`shard=(k, n)` makes the parts whose index is k-1 modulo n (Slurm arrays, Kubernetes indexed
jobs), and `client=` spreads the parts over a dask.distributed cluster.

The spec's layout (TOML, or a dict of the same shape) is in the README ("Datasets") and in
config/dataset.toml of the repository:

    samples = 1000
    seed = 1
    duration = 1.0
    speed = {uniform = [20.0, 80.0]}
    [defect]
    weights = {none = 0.2, polygon = 0.4, flat = 0.4}
    polygon_order = {integers = [1, 20]}
    [rail]
    roughness = {choice = ["none", "iso3095"]}
    [sensor]
    rate = 5000.0
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Optional

from . import _native


def _spec_args(spec: Any, config: Any) -> dict:
    """The native call's spec and config arguments: a TOML path is read as text (parsed by the
    crate, as the CLI does), a dict is passed as JSON."""
    from . import _config_args

    if isinstance(spec, (str, os.PathLike)):
        with open(spec, encoding="utf-8") as f:
            args = {"spec_toml": f.read()}
    elif isinstance(spec, dict):
        args = {"spec_json": json.dumps(spec)}
    else:
        raise ValueError(f"spec must be a TOML file path or a dict, not {type(spec).__name__}")
    args.update(_config_args(config))
    return args


def _part(args: dict, part: int, out: str) -> dict:
    """Makes one Parquet part (on whatever process runs it); returns its manifest entry."""
    return json.loads(_native.dataset_part(part, out, **args))


def dataset(spec: Any, out: str, client=None, shard: Optional[tuple[int, int]] = None,
            config: Any = None, workers: Optional[int] = None) -> dict:
    """Writes the samples of `spec` (a TOML path or a dict) under `out`; returns the manifest
    (also written as `out/_manifest.json`, or `_manifest-K-of-N.json` for a shard).
    `shard=(k, n)`: only the parts of shard k of n. `client`: a dask.distributed client
    (each worker builds the track's grid once); otherwise the parts run on local threads (the
    solver releases the GIL). `config`: the base config (TOML path or dict; default the
    embedded paper case)."""
    args = _spec_args(spec, config)
    out = os.fspath(out)
    parts = _native.dataset_parts(out, shard=tuple(shard) if shard else None, **args)
    Path(out).mkdir(parents=True, exist_ok=True)
    if client is not None:
        entries = client.gather(client.map(_part, [args] * len(parts), parts, [out] * len(parts),
                                           pure=False))
    else:
        with ThreadPoolExecutor(max_workers=workers or os.cpu_count()) as pool:
            entries = list(pool.map(lambda p: _part(args, p, out), parts))
    manifest = _native.dataset_manifest(json.dumps(entries), out,
                                        shard=tuple(shard) if shard else None, **args)
    return json.loads(manifest)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m wheelrail.dataset", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", help="dataset spec (TOML)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--shard", help="K/N: make shard K of N (1-based)")
    p.add_argument("--config", help="base config (TOML); default the embedded paper case")
    a = p.parse_args(argv)
    shard = None
    if a.shard:
        try:
            k, n = (int(x) for x in a.shard.split("/"))
        except ValueError:
            p.error(f"--shard {a.shard}: expected K/N, e.g. 3/10")
        shard = (k, n)
    try:
        m = dataset(a.spec, a.out, shard=shard, config=a.config)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    print(f"wrote {m['samples']} samples in {len(m['parts'])} part(s) to {a.out}")


if __name__ == "__main__":
    main()
