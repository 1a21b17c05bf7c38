#!/usr/bin/env python3
"""Speed of the Python module against the CLI (figures, not a test; the machine is noisy).

    python python/bench.py [--bin target/release/wheelrail] [--samples 1000]

1. `simulate(duration=10)` in a fresh process against `wheelrail simulate --duration 10
   --json` (both build the grid once): the Python call's overhead.
2. A dataset of N one-second samples on one worker against the solver alone
   (`simulate(summary=False, signals=False)` for the same total simulated time), both with
   their grid built. (`wheelrail bench` compares the dataset with the bare step loop.)
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

# The installed package, not the source tree beside this script.
sys.path = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(os.path.abspath(__file__))]


def best(f, n=3):
    return min(f() for _ in range(n))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default="target/release/wheelrail")
    p.add_argument("--samples", type=int, default=1000)
    a = p.parse_args()

    def cli():
        t = time.perf_counter()
        subprocess.run([a.bin, "simulate", "--duration", "10", "--json"], check=True, capture_output=True)
        return time.perf_counter() - t

    def py():
        code = ("import time, wheelrail; t = time.perf_counter(); "
                "wheelrail.simulate(duration=10.0); print(time.perf_counter() - t)")
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
        return time.perf_counter() - t, float(out.stdout)

    t_cli = best(cli)
    runs = [py() for _ in range(3)]
    t_py_process = min(r[0] for r in runs)
    t_py_call = min(r[1] for r in runs)
    print(f"10 s run: CLI {t_cli:.2f} s (process), Python call {t_py_call:.2f} s "
          f"({100 * (t_py_call / t_cli - 1):+.1f} %), Python process with import {t_py_process:.2f} s")

    import wheelrail
    wheelrail.simulate(duration=0.1, summary=False, signals=False)  # the grid, once
    n = a.samples
    t = time.perf_counter()
    wheelrail.simulate(duration=float(n), summary=False, signals=False)
    solver = time.perf_counter() - t
    spec = {"samples": n, "seed": 1, "duration": 1.0, "shard_size": 100,
            "speed": {"uniform": [30.0, 80.0]},
            "defect": {"weights": {"polygon": 1, "flat": 1}}}
    with tempfile.TemporaryDirectory() as warm, tempfile.TemporaryDirectory() as out:
        # The dataset keeps its own grid (the last track it saw): build it first, as the
        # solver's was above, so that both figures leave the grid out (in a directory of its
        # own: a directory holding another spec's dataset is refused).
        wheelrail.dataset({**spec, "samples": 1}, warm, workers=1)
        t = time.perf_counter()
        wheelrail.dataset(spec, out, workers=1)
        ds = time.perf_counter() - t
    print(f"dataset of {n} one-second samples on one core: {ds:.1f} s = {n / ds:.1f} x real time; "
          f"solver alone {solver:.1f} s = {n / solver:.1f} x; dataset at {100 * solver / ds:.0f} % of it")
    print(json.dumps({"cli_s": t_cli, "python_call_s": t_py_call, "dataset_s": ds, "solver_s": solver}))


if __name__ == "__main__":
    main()
