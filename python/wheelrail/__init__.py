"""wheelrail from Python: wheel/rail vibration from out-of-round wheels, solved with the
Green's matrix of the track (T. Mazilu et al., "Wheel/rail interaction due to the polygonal
wheel").

    import wheelrail
    r = wheelrail.simulate(speed=62.0, duration=2.0)
    r.summary["max_force_n"], r.signals["axle_box_acceleration_m_per_s2"]
    df = r.to_pandas()
    summaries = wheelrail.sweep([{"speed": v} for v in (40.0, 50.0, 60.0)])

Keyword names are the long flags of `wheelrail simulate` (``--rigid-wheelset`` is
``rigid_wheelset=True``, repeatable flags take a list: ``flat=["0.05,1e-3,0", ...]``); a bad
keyword or value raises ValueError with the CLI's message. The physics is the crate's: no
copy of it lives here.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Iterable, Mapping, Optional

import numpy as np

from . import _native
from .dataset import dataset

__all__ = ["simulate", "sweep", "dataset", "Result", "keywords"]
__version__ = _native.__version__

# name -> (is a switch, may repeat)
_KEYWORDS = {name: (switch, repeat) for name, switch, repeat in _native.keywords()}


def keywords() -> list[str]:
    """The keyword names `simulate` takes (besides `config` and `signals`)."""
    return sorted(_KEYWORDS)


def _number(value: Any) -> str:
    # repr() of a float reads back exactly, as the CLI parses it.
    return repr(float(value)) if isinstance(value, float) else str(value)


def _argv(kw: Mapping[str, Any]) -> list[str]:
    argv: list[str] = []
    for name, value in kw.items():
        if name not in _KEYWORDS:
            raise ValueError(
                f"unknown keyword {name!r}; allowed: {', '.join(keywords())}, config, signals, summary")
        switch, repeat = _KEYWORDS[name]
        flag = "--" + name.replace("_", "-")
        if value is None:
            continue
        if switch:
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name} is a switch: give True or False, not {value!r}")
            if value:
                argv.append(flag)
        elif repeat and isinstance(value, (list, tuple)):
            for v in value:
                argv.append(f"{flag}={_number(v)}")
        else:
            if isinstance(value, (list, tuple)):
                raise ValueError(f"{name} takes one value, not a list: {value!r}")
            # `--flag=value`: a negative number is a value, not a flag.
            argv.append(f"{flag}={_number(value)}")
    return argv


def _config_args(config: Any) -> dict:
    if config is None:
        return {}
    if isinstance(config, (str, os.PathLike)):
        return {"config_path": os.fspath(config)}
    if isinstance(config, Mapping):
        return {"config_json": json.dumps(config)}
    raise ValueError(f"config must be a TOML file path or a dict, not {type(config).__name__}")


class Result:
    """One run: `summary` (the dict of `wheelrail simulate --json`), `signals` (the leading
    wheelset's channels, float64 arrays over the whole run) and `wheelsets` (every wheelset's,
    leading first)."""

    def __init__(self, summary: dict, wheelsets: list[dict[str, np.ndarray]]):
        self.summary = summary
        self.wheelsets = wheelsets
        self.signals = wheelsets[0] if wheelsets else {}

    def to_pandas(self, wheelset: int = 1):
        """The channels of wheelset `wheelset` (1 = leading) as a DataFrame indexed by time."""
        import pandas as pd

        signals = self.wheelsets[wheelset - 1]
        return pd.DataFrame({k: v for k, v in signals.items() if k != "time_s"},
                            index=pd.Index(signals["time_s"], name="time_s"))

    def __repr__(self):
        n = len(self.signals.get("time_s", ()))
        if not self.summary:
            return f"<wheelrail.Result {n} samples, {len(self.wheelsets)} wheelset(s), no summary>"
        s = self.summary
        return (f"<wheelrail.Result {s['speed_m_per_s']} m/s: max {s['max_force_n']:.0f} N, "
                f"min {s['min_force_n']:.0f} N, {n} samples, {len(self.wheelsets)} wheelset(s)>")


def simulate(*, config: Any = None, signals: bool = True, summary: bool = True, **kw) -> Result:
    """One run at constant speed. `config`: a TOML file path or a dict in the layout of
    config/default.toml (default: the embedded paper case); `signals=False` skips the arrays,
    `summary=False` the analysis (then `summary` is None and any duration will do)."""
    summary, chunks = _native.simulate(_argv(kw), signals=signals, summarize=summary,
                                       **_config_args(config))
    wheelsets = [{name: np.frombuffer(data, dtype="<f8") for name, data in c} for c in chunks]
    return Result(json.loads(summary), wheelsets)


def _summary(case: Mapping[str, Any]) -> dict:
    return simulate(signals=False, **case).summary


def sweep(cases: Iterable[Mapping[str, Any]], client=None, workers: Optional[int] = None) -> list[dict]:
    """The summaries of `cases` (keyword dicts of `simulate`), in order. Locally on threads
    (the solver releases the GIL; one grid shared by all), or on a dask.distributed `client`
    (each worker process builds the grid once). The results are the same wherever they ran."""
    cases = [dict(c) for c in cases]
    for c in cases:
        _argv(c)  # refuse a bad keyword before anything runs
    if client is not None:
        return client.gather(client.map(_summary, cases, pure=False))
    with ThreadPoolExecutor(max_workers=workers or os.cpu_count()) as pool:
        return list(pool.map(_summary, cases))
