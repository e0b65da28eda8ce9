"""The robustness protocol run, ``python train.py robustness``: every agent on every scenario.

:func:`robustness` scores each agent on each evaluation case of a protocol (default
``robustness-v1``, docs/scenarios.md) on one or more env ids, under common random numbers
(:mod:`agents.robustness_cases`: on a case every agent meets the same vehicle, current
realisation, sensor noise and start). The cases run in shards (one agent, one env id, up to
``batch_size`` cases at once on the native vector env) through the experiment engine
(:mod:`agents.engine`: in-process with ``workers=1``, else on Ray), whose store
``OUT/units/`` keeps each finished shard: a rerun of an interrupted run skips them.

Output folder::

    OUT/records.json, OUT/records.csv    one record per (env id, agent, case): the case, the
                                         scenario it ran, every metric, the failure
    OUT/summary.md, OUT/summary.json     per evaluation set: mean and 95 % bootstrap interval of
                                         each metric, failures, and each agent against the
                                         reference agent on the same cases (paired)
    OUT/degradation/<factor>.png         per sweep: the metric against the factor's value, one
    OUT/degradation.png                  line (mean over the sweep's seeds) and band (their
                                         range) per agent; the overview of every sweep
    OUT/failures.md                      episodes terminated or diverged, per agent and set
    OUT/manifest.json                    protocol (name, version, file SHA-256), env ids,
                                         agents (with their policy files' SHA-256), seeds,
                                         package versions, commit, wall times
    OUT/units/                           the engine's store (finished shards)
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import shutil
import time
from pathlib import Path

import numpy as np

from bauv_env import metric_table
from bauv_env.protocol import DEFAULT_PROTOCOL, load_protocol
from bauv_env.validation import choice, integer

from .evaluation import DEFAULT_BATCH_SIZE, MAX_BATCH_SIZE, parse_agent_spec
from .experiment import check_evaluation
from .registry import agent_spec
from .report import _json_default, atomic_write_text, check_output_folder
from .report import manifest as run_manifest
from .robustness_cases import (
    DIVERGED_RMSE,
    protocol_cases,
    protocol_sha256,
    robustness_unit,
    shard_bounds,
)
from .usage import user_input

__all__ = [
    "robustness",
    "robustness_unit",
    "DEFAULT_ENV",
    "DEFAULT_METRIC",
    "INTERVAL_METRICS",
    "RESULT_FILES",
    "agent_files_sha256",
]

DEFAULT_ENV = "BAUV-Lemniscate-v0"
#: The degradation curves' default metric: the tracking-phase RMSE (m), a distance a reader can
#: picture (ITAE's m s² depends on the window's length).
DEFAULT_METRIC = "rmse_track"
#: The metrics the summary gives a mean and 95 % interval for (a distribution set), in order.
INTERVAL_METRICS = ("itae", "itae_track", "rmse_track")
#: The files of a finished run (a previous run is recognised by them).
RESULT_FILES = ("records.json", "records.csv", "summary.md", "summary.json", "manifest.json")
UNITS_DIR = "units"
#: Bootstrap resamples of a summary interval (0.15 s each through rliable: 2 000 would make a
#: 5-agent summary of the protocol a minute long; 1 000 moves a 95 % bound by well under its
#: width's tenth).
_BOOTSTRAP_REPS = 1000


# -- checks -----------------------------------------------------------------------------------


def _check(agents, protocol, env_ids, sets, out, metric, reference, batch_size, allow_pickle):
    with user_input():
        check_output_folder(out)
        if not isinstance(protocol, str):
            raise TypeError(f"protocol must be a protocol name such as {DEFAULT_PROTOCOL!r}")
        loaded = load_protocol(protocol)
        if sets is not None:
            if isinstance(sets, str) or not list(sets):
                raise ValueError(f"sets must be a non-empty list of set names, got {sets!r}")
            for s in sets:
                choice(f"protocol {protocol!r} set", s, loaded.evaluation_sets)
            if len(set(sets)) != len(list(sets)):
                raise ValueError(f"sets must be distinct, got {list(sets)}")
        if not isinstance(env_ids, str) and len(set(env_ids)) != len(list(env_ids)):
            raise ValueError(f"env ids must be distinct, got {list(env_ids)}")
        batch_size = integer("batch_size", batch_size, minimum=1, maximum=MAX_BATCH_SIZE)
        lower = [m.key for m in metric_table.METRICS if m.better == "lower"]
        choice("metric", metric, lower)
        # the agents, env ids and output folder as an evaluation checks them (files load, ...)
        check_evaluation(env_ids, agents, [0], out, None, allow_pickle, batch_size)
        names = [parse_agent_spec(a)[0] for a in agents]
        if len(set(names)) != len(names):
            raise ValueError(f"agents must have distinct names, got {names}")
        if reference is not None:
            choice("reference agent", reference, names)
    return loaded


#: The file that names a ``NAME=PATH`` agent's content, by the agent's loader: PPO's manifest
#: (which holds its model's and statistics' SHA-256), a tuned agent's parameters.
_AGENT_FILES = ("policy.json", "tuned.json")


def agent_files_sha256(spec: str) -> str | None:
    """SHA-256 of the file that defines a ``NAME=PATH`` agent (:data:`_AGENT_FILES`): a new
    model or study in the same folder is a new unit, never an old result."""
    name, options = parse_agent_spec(spec)
    if not agent_spec(name).needs_path:
        return None
    for file_name in _AGENT_FILES:
        path = Path(options["path"]) / file_name
        if path.is_file():
            return hashlib.sha256(path.read_bytes()).hexdigest()
    return None


def _absolute(spec: str) -> str:
    name, options = parse_agent_spec(spec)
    return f"{name}={Path(options['path']).resolve()}" if "path" in options else name


# -- the run ----------------------------------------------------------------------------------


def robustness(
    agents,
    protocol: str = DEFAULT_PROTOCOL,
    env_ids=(DEFAULT_ENV,),
    out="runs/robustness",
    *,
    sets=None,
    metric: str = DEFAULT_METRIC,
    reference: str | None = None,
    batch_size: int = DEFAULT_BATCH_SIZE,
    workers: int | None = None,
    address: str | None = None,
    overwrite: bool = False,
    allow_pickle: bool = False,
    progress: bool = True,
    plots: bool = True,
) -> str:
    """Score ``agents`` on protocol ``protocol``'s evaluation sets; write the report to ``out``.

    Parameters
    ----------
    agents : list of str
        Agent specs (``"pid"``, ``"ppo=DIR"``); every one acts on a batch of observations.
    protocol : str
        A protocol name (:func:`bauv_env.protocol.list_protocols`).
    env_ids : list of str
        The env ids the protocol runs on (the task; the scenario changes vehicle, sea, sensors
        and start on top of it).
    out : path
        Output folder (see the module's docstring). A finished run there is refused unless
        ``overwrite``; an interrupted one is continued (its finished shards are kept).
    sets : list of str or None
        The evaluation sets to run (default: every one).
    metric : str
        The degradation curves' metric: any lower-is-better key of the metric table.
    reference : str or None
        The agent the others are compared with, case by case; None: the PID if it is scored.
    batch_size : int
        Cases per shard: run at once on the vector env (the records are the same for any).
    workers, address
        The engine (:func:`agents.engine.run_units`): 1 runs in-process, N > 1 on a local Ray
        instance with N workers (None: one per CPU), ``address`` joins a Ray cluster.
    overwrite : bool
        Replace a finished run in ``out`` (and start its shards afresh).
    allow_pickle : bool
        Let ``NAME=PATH`` agents load pickled files (unpickling runs any code they hold).
    progress, plots : bool
        Progress lines; the degradation PNGs.

    Returns
    -------
    str
        The summary (Markdown), also in ``out/summary.md``.
    """
    agents = list(agents) if not isinstance(agents, str) else agents
    env_ids = list(env_ids) if not isinstance(env_ids, str) else env_ids
    reference_name = reference
    if reference is None and not isinstance(agents, str):
        scored = [parse_agent_spec(a)[0] for a in agents if isinstance(a, str)]
        reference_name = "pid" if "pid" in scored else None
    loaded = _check(
        agents, protocol, env_ids, sets, out, metric, reference_name, batch_size, allow_pickle
    )
    from .engine import Unit, remove_store, run_units
    from .robustness_report import failure_markdown, plot_degradation, summary_markdown

    out = Path(out)
    with user_input():
        if any((out / f).exists() for f in RESULT_FILES) and not overwrite:
            raise ValueError(
                f"out {str(out)!r} holds a finished robustness run; give --overwrite to replace "
                "it, or another --out"
            )
    if overwrite:
        with user_input():
            remove_store(out / UNITS_DIR)
        for f in RESULT_FILES:
            (out / f).unlink(missing_ok=True)
        shutil.rmtree(out / "degradation", ignore_errors=True)
    set_names = list(sets) if sets is not None else list(loaded.evaluation_sets)
    cases = protocol_cases(protocol, set_names)
    sha = protocol_sha256(protocol)
    units = []
    for env_id in env_ids:
        for spec in agents:
            for start, stop in shard_bounds(len(cases), batch_size):
                config = {
                    "agent": _absolute(spec),
                    "agent_files_sha256": agent_files_sha256(spec),
                    "env_id": env_id,
                    "protocol": protocol,
                    "protocol_sha256": sha,
                    "sets": set_names,
                    "start": start,
                    "stop": stop,
                    "env_kwargs": None,
                    "allow_pickle": bool(allow_pickle),
                }
                units.append(Unit("robustness", config))
    t0 = time.perf_counter()
    results = run_units(units, out / UNITS_DIR, workers=workers, address=address, progress=progress)
    wall = time.perf_counter() - t0
    names = [parse_agent_spec(a)[0] for a in agents]
    records = [r for result in results for r in result["records"]]
    _write_records(out, records)
    summary = summarise(records, names, env_ids, loaded, reference_name, metric)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=_json_default))
    text = summary_markdown(summary, records, names, env_ids, loaded, metric, wall)
    if plots:
        for env_id in env_ids:
            plot_degradation(out, records, names, env_id, loaded, metric, len(env_ids) > 1)
    atomic_write_text(out / "failures.md", failure_markdown(records, names, env_ids))
    man = run_manifest(
        {
            "protocol": protocol,
            "protocol_version": loaded.version,
            "protocol_sha256": sha,
            "sets": set_names,
            "seeds": {s: sorted({c.seed for c in loaded.cases(s)}) for s in set_names},
            "env_ids": env_ids,
            "agents": agents,
            "agent_files_sha256": {a: agent_files_sha256(a) for a in agents},
            "metric": metric,
            "reference": reference_name,
            "batch_size": batch_size,
            "workers": workers,
            "address": address,
            "diverged_rmse_m": DIVERGED_RMSE,
        }
    )
    man["wall_time_s"] = round(wall, 2)
    man["episodes"] = len(records)
    atomic_write_text(out / "manifest.json", json.dumps(man, indent=1, default=_json_default))
    atomic_write_text(out / "summary.md", text)
    return text


# -- records ----------------------------------------------------------------------------------

_CASE_COLUMNS = ("env_id", "agent", "protocol", "set", "index", "seed", "factor", "value")


def _write_records(out: Path, records: list[dict]) -> None:
    atomic_write_text(out / "records.json", json.dumps(records, indent=0, default=_json_default))
    metric_keys = [m.key for m in metric_table.METRICS if any(m.key in r for r in records)]
    columns = [*_CASE_COLUMNS, *metric_keys, "terminated", "failure", "scenario"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in records:
        row = dict(r)
        row["scenario"] = json.dumps(r.get("scenario", {}), sort_keys=True)
        writer.writerow(row)
    atomic_write_text(out / "records.csv", buf.getvalue())


# -- summary ----------------------------------------------------------------------------------


def _values(records, key) -> np.ndarray:
    v = [r.get(key) for r in records]
    return np.array([np.nan if x is None else float(x) for x in v])


def _interval(values: np.ndarray) -> dict:
    """Mean and 95 % percentile-bootstrap interval over the episodes where ``values`` is
    finite (:func:`agents.statistics.mean_interval`), and how many those are."""
    from .statistics import mean_interval

    finite = values[np.isfinite(values)]
    if finite.size < 2:
        mean = float(finite[0]) if finite.size else None
        return {"mean": mean, "low": None, "high": None, "n": int(finite.size)}
    mean, (low, high) = mean_interval(finite, reps=_BOOTSTRAP_REPS, seed=0)
    return {"mean": float(mean), "low": float(low), "high": float(high), "n": int(finite.size)}


def _mean(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(np.mean(finite)) if finite.size else None


def _failures(rows) -> dict:
    return {
        "terminated": sum(r["failure"] == "terminated" for r in rows),
        "diverged": sum(r["failure"] == "diverged" for r in rows),
    }


def summarise(records, names, env_ids, protocol, reference, metric=DEFAULT_METRIC) -> dict:
    """Per env id and set, per agent.

    A distribution set: each of :data:`INTERVAL_METRICS` with its mean and 95 % interval over
    the episodes that ran to the end (a terminated one's integrals stop early), the
    means of the acquisition time and of ``acquired`` (the fraction that acquired), the median
    tracking RMSE, the failures, and the agent against ``reference`` on the same cases (the
    paired difference of the tracking-phase ITAE, :func:`agents.statistics.paired_difference`).
    A sweep: per value, the mean, least and largest ``metric`` and tracking-phase ITAE over the
    value's seeds, and the failures (its curve; three seeds give no interval worth the name).
    """
    from .statistics import paired_difference

    out = {}
    for env_id in env_ids:
        per_env = {}
        for set_name in protocol.evaluation_sets:
            rows = [r for r in records if r["env_id"] == env_id and r["set"] == set_name]
            if not rows:
                continue
            by_agent = {a: [r for r in rows if r["agent"] == a] for a in names}
            if rows[0].get("factor") is not None:
                per_env[set_name] = {a: _sweep_entry(rs, metric) for a, rs in by_agent.items()}
                continue
            per_set = {}
            for agent, rs in by_agent.items():
                entry = {"episodes": len(rs)}
                # a terminated episode's integrals stop early (smaller, not better): the
                # means are over the episodes that ran to the end, (k/n) says how many
                ran = [r for r in rs if r["failure"] != "terminated"]
                for key in INTERVAL_METRICS:
                    entry[key] = _interval(_values(ran, key))
                for key in ("acquisition_time", "acquired"):
                    entry[key] = _mean(_values(rs, key))
                rmse = _values(rs, "rmse_track")
                entry["rmse_track_median"] = (
                    float(np.nanmedian(rmse)) if np.isfinite(rmse).any() else None
                )
                entry.update(_failures(rs))
                if reference is not None and agent != reference:
                    ref = {r["index"]: r for r in by_agent[reference]}
                    pairs = [  # the cases both ran to the end
                        (r, ref[r["index"]])
                        for r in ran
                        if r["index"] in ref and ref[r["index"]]["failure"] != "terminated"
                    ]
                    x = _values([p[0] for p in pairs], "itae_track")
                    y = _values([p[1] for p in pairs], "itae_track")
                    ok = np.isfinite(x) & np.isfinite(y)
                    if ok.sum() >= 2:
                        d = paired_difference(x[ok], y[ok], reps=_BOOTSTRAP_REPS, seed=0)
                        entry["vs_reference_itae_track"] = {"reference": reference, **d}
                per_set[agent] = entry
            per_env[set_name] = per_set
        out[env_id] = per_env
    return out


def _sweep_entry(rows, metric) -> dict:
    """A sweep's curve for one agent: per value, over its seeds."""
    points = []
    for value in dict.fromkeys(r["value"] for r in rows):
        rs = [r for r in rows if r["value"] == value]
        point = {"value": value, "episodes": len(rs), **_failures(rs)}
        for key in dict.fromkeys((metric, "itae_track")):
            x = _values(rs, key)
            x = x[np.isfinite(x)]
            point[key] = (
                {"mean": float(x.mean()), "min": float(x.min()), "max": float(x.max())}
                if x.size
                else None
            )
        points.append(point)
    return {"factor": rows[0]["factor"], "points": points}


# -- degradation curves -----------------------------------------------------------------------
