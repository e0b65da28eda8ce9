"""The comparison experiment, ``python train.py compare`` (what ``make run`` does).

:func:`compare` trains one PPO per training seed on the reference mix (BAUV-ReferenceMix-v0:
a figure-eight, helix, circle or random smooth path drawn per episode) and, with ``residual``,
one residual PPO on a classical agent (:mod:`agents.residual`), then scores the registered
classical agents (kind ``"classical"`` in :mod:`agents.registry`, each agent once:
:func:`agents.registry.scored_agents` leaves out an alias such as ``feedforward``) and every
learned policy on the same evaluation seeds of six envs (the figure-eight, the helix and the
held-out lawnmower, each with and without a current), and writes a report with interval
estimates over training seeds x evaluation seeds (:mod:`agents.statistics`: interquartile
mean, 95 % stratified bootstrap intervals, probability of improvement; Agarwal et al. 2021).

Every training run and every evaluation is a unit of the experiment engine
(:mod:`agents.engine`): they run in parallel (``workers``; a local Ray instance by default,
in-process with ``workers=1``) and are kept in ``OUT/units/`` under a key derived from their
whole configuration (the hyperparameters included, not the file's name), so that
``resume=True`` skips what finished and resumes a training run from its last checkpoint.

Output folder::

    OUT/report.md                 the verdicts and tables (IQM [95 % interval], mean, P(improve))
    OUT/statistics.json           the same numbers, per metric, env id and agent
    OUT/records.json, .csv        one record per episode (with the PPO's ``train_seed``)
    OUT/intervals.png             IQM and interval of each agent, per env id
    OUT/learning_curve.png        every training seed's curve, their IQM and its interval
    OUT/ppo-seed<k>/              training seed k's policy (a copy: evaluate it as ppo=DIR)
    OUT/residual-seed<k>/         its residual policy (residual-ppo=DIR), with ``residual``
    OUT/manifest.json             seeds, budget, versions, commit, wall times
    OUT/units/                    the engine's store
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import time
from pathlib import Path

import numpy as np

from bauv_env.metric_table import METRICS
from bauv_env.validation import integer

from .evaluation import MAX_BATCH_SIZE
from .registry import agent_names, scored_agents
from .report import _json_default, atomic_write_text, check_output_folder
from .report import manifest as run_manifest
from .robustness import agent_files_sha256
from .usage import user_input

__all__ = [
    "compare",
    "LEMNISCATE_IDS",
    "COMPARE_ENV_IDS",
    "TRAIN_ENV_ID",
    "HELD_OUT_IDS",
    "DEFAULT_TRAIN_SEEDS",
    "STAT_METRICS",
]

#: The learned agents train on references drawn per episode (figure-eights, helices, circles,
#: random smooth paths: bauv_env.reference_mix), so one policy is asked to track any of them.
TRAIN_ENV_ID = "BAUV-ReferenceMix-v0"
LEMNISCATE_IDS = ("BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0")
#: The held-out survey pattern: a shape the mix never draws.
HELD_OUT_IDS = ("BAUV-Lawnmower-v0", "BAUV-LawnmowerCurrent-v0")
COMPARE_ENV_IDS = (*LEMNISCATE_IDS, "BAUV-Helix-v0", "BAUV-HelixCurrent-v0", *HELD_OUT_IDS)
DEFAULT_TRAIN_SEEDS = (0, 1, 2)
#: The metrics given interval estimates: the whole run's ITAE and the tracking phase's.
STAT_METRICS = ("itae", "itae_track")
UNITS_DIR = "units"
REPORT_FILES = ("report.md", "statistics.json", "records.json", "records.csv", "manifest.json")
#: Bootstrap resamples of every interval (rliable's default is 50 000; 2 000 keeps a report
#: of 5 agents x 4 envs x 2 metrics within a minute and moves a 95 % bound by a few % of the
#: interval's width).
BOOTSTRAP_REPS = 2000


# -- scores as (runs, tasks) ---------------------------------------------------------------


def score_matrix(records, agent: str, env_id: str, key: str, seeds) -> np.ndarray:
    """``key`` of ``agent`` on ``env_id`` as (runs, tasks): one row per training seed (one for
    a classical agent), one column per evaluation seed, in the order of ``seeds``; NaN where a
    record has no finite value or its episode was terminated (its integrals stop early:
    smaller, not better)."""
    rows = {}
    for r in records:
        if r["agent"] == agent and r["env_id"] == env_id:
            v = None if r.get("terminated") else r.get(key)
            rows.setdefault(r.get("train_seed"), {})[r["seed"]] = (
                float(v) if v is not None and math.isfinite(v) else np.nan
            )
    return np.array(
        [[row.get(s, np.nan) for s in seeds] for _, row in sorted(rows.items(), key=_order)]
    )


def _order(item):
    seed = item[0]
    return -1 if seed is None else seed


def statistics(records, agents, env_ids, seeds, learned=("ppo",), reps=BOOTSTRAP_REPS) -> dict:
    """Per metric, env id and agent: the interval estimates over (training seeds x evaluation
    seeds) (:func:`agents.statistics.interval_estimates`), and the probability that each
    learned agent (``learned``: names, or one name) improves on each other agent
    (:func:`~agents.statistics.probability_of_improvement`, as ``"<name>_improves_on"``). A
    cell with an episode that has no value (the tracking phase of an episode that ended before
    it) gets no interval: ``{"missing": n}``."""
    from .statistics import interval_estimates, probability_of_improvement

    out = {}
    for key in STAT_METRICS:
        per_metric = {}
        for env_id in env_ids:
            matrices = {a: score_matrix(records, a, env_id, key, seeds) for a in agents}
            cell = {}
            complete = {}
            for a, m in matrices.items():
                missing = int(np.isnan(m).sum()) if m.size else len(seeds)
                if m.size == 0 or missing:
                    cell[a] = {"missing": missing, "runs": int(m.shape[0]) if m.size else 0}
                else:
                    complete[a] = m
            est = interval_estimates(complete, reps=reps, seed=0) if complete else {}
            cell.update(est)
            for name in [learned] if isinstance(learned, str) else learned:
                if name not in complete:
                    continue
                poi = {}
                for other in complete:
                    if other == name:
                        continue
                    p, (low, high) = probability_of_improvement(
                        complete[name], complete[other], reps=reps, seed=0
                    )
                    poi[other] = {"p": p, "interval": (low, high)}
                cell[f"{name}_improves_on"] = poi
            per_metric[env_id] = cell
        out[key] = per_metric
    return out


# -- plots ------------------------------------------------------------------------------------


def _write_records(out: Path, records: list[dict]) -> None:
    atomic_write_text(out / "records.json", json.dumps(records, indent=0, default=_json_default))
    keys = [m.key for m in METRICS if any(m.key in r for r in records)]
    columns = ["env_id", "agent", "train_seed", "seed", *keys, "terminated"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(records)
    atomic_write_text(out / "records.csv", buf.getvalue())


# -- the experiment ---------------------------------------------------------------------------


def _check(out, seeds, train_seeds, resume, overwrite):
    with user_input():
        check_output_folder(out)
        for name, value in (("seeds", seeds), ("train_seeds", train_seeds)):
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise TypeError(f"{name} must be a list of ints, got {value!r}")
        seeds = [integer("seed", s, minimum=0) for s in seeds]
        train_seeds = [integer("train seed", s, minimum=0, maximum=2**31 - 1) for s in train_seeds]
        if not seeds:
            raise ValueError("seeds must hold at least one seed, got none")
        if not train_seeds:
            raise ValueError("train_seeds must hold at least one training seed, got none")
        for name, value in (("seeds", seeds), ("train_seeds", train_seeds)):
            if len(set(value)) != len(value):
                raise ValueError(f"{name} must be distinct, got {value}")
        if resume and overwrite:
            raise ValueError("resume and overwrite exclude each other: give one")
        out = Path(out)
        previous = (
            (out / UNITS_DIR).exists()
            or any((out / f).exists() for f in REPORT_FILES)
            or any(out.glob("ppo-seed*"))
            or any(out.glob("residual-seed*"))
        )
        if previous and not (resume or overwrite):
            raise ValueError(
                f"out {str(out)!r} holds a previous comparison; give --resume to continue it "
                "(finished units are kept), --overwrite to start afresh, or another --out"
            )
    return seeds, train_seeds


def _check_extra(extra_agents) -> list[str]:
    """The extra agents' specs, checked (registered, distinct specs, their files load), with
    their folders made absolute: an evaluate unit takes a relative path inside the store.
    Specs of one name are runs of one agent (``pid-tuned=A pid-tuned=B``: two studies of
    different seeds), scored with intervals over them as PPO's training seeds are."""
    from .experiment import check_evaluation

    with user_input():
        if isinstance(extra_agents, str) or not hasattr(extra_agents, "__iter__"):
            raise TypeError(f"extra_agents must be a list of agent specs, got {extra_agents!r}")
        extra = list(extra_agents)
        if not extra:
            return []
        names = [spec.partition("=")[0] for spec in extra]
        taken = {*agent_names(kind="classical"), "ppo", "residual-ppo"}  # aliases: the same
        for name in names:
            if name in taken:
                raise ValueError(
                    f"extra agent {name!r} is scored already; give none of {sorted(taken)}"
                )
        if len(set(extra)) != len(extra):
            raise ValueError(f"extra agents must be distinct specs, got {extra}")
        check_evaluation([TRAIN_ENV_ID], extra, [0], ".", None, False, None)
    out = []
    for spec in extra:
        name, sep, path = spec.partition("=")
        out.append(f"{name}={Path(path).resolve()}" if sep else spec)
    return out


def compare(
    out="runs/compare",
    total_timesteps: int | None = None,
    seeds=range(10),
    n_envs: int | None = None,
    train_seeds=DEFAULT_TRAIN_SEEDS,
    extra_agents=(),
    residual: str | None = None,
    residual_timesteps: int | None = None,
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    resume: bool = False,
    overwrite: bool = False,
) -> str:
    """Train PPO on the reference mix (:data:`TRAIN_ENV_ID`) for each training seed (and a
    residual PPO with ``residual``), score them with the classical agents on
    :data:`COMPARE_ENV_IDS`, and write the report with interval estimates.

    Parameters
    ----------
    out : path
        Output folder (see the module's docstring).
    total_timesteps, n_envs : int or None
        Each training run's budget and envs; None: the hyperparameter file's values.
    seeds : iterable of int
        Evaluation seeds (the same for every agent: common random numbers).
    train_seeds : iterable of int
        One PPO training run per seed (their number is the ``runs`` of the intervals).
    extra_agents : iterable of str
        More agents to score beside the classical ones, as specs (``"pid-tuned=DIR"``, a
        study of ``train.py tune``): each is one run, and the report gives PPO's probability
        of improving on it. The names must differ from the classical agents' and ``ppo``.
    residual : str or None
        A classical agent's name: also train a residual PPO on it (:mod:`agents.residual`,
        the default authority) for each training seed, scored as ``residual-ppo``, with its
        probability of improving on every other agent. None: PPO alone.
    residual_timesteps : int or None
        Each residual run's budget (None: ``total_timesteps``). The residual starts from its
        base agent, so it may need less than PPO starting from nothing.
    workers, address
        The engine (:func:`agents.engine.run_units`): 1 in-process, N > 1 (None: one per CPU)
        on a local Ray instance, ``address`` a Ray cluster to join.
    progress : bool
        Progress lines (units done).
    resume : bool
        Continue a previous comparison in ``out``: its finished units are kept, an unfinished
        training run resumes from its checkpoint.
    overwrite : bool
        Replace a previous comparison in ``out`` (without it or ``resume``, one is refused).

    Returns
    -------
    str
        The report (Markdown), also written to ``out/report.md``.
    """
    seeds, train_seeds = _check(out, seeds, train_seeds, resume, overwrite)
    extra = _check_extra(extra_agents)
    if residual is None and residual_timesteps is not None:
        with user_input():
            raise ValueError(
                f"residual_timesteps ({residual_timesteps}) is the residual runs' budget: give "
                "residual (--residual BASE) with it"
            )
    if residual is not None:
        from .residual import DEFAULT_AUTHORITY, check_residual

        with user_input():
            residual = check_residual({"base": residual, "authority": DEFAULT_AUTHORITY})
            if residual_timesteps is not None:
                integer("residual_timesteps", residual_timesteps, minimum=1)
    from .compare_report import _itae_table, _plot_curves, _plot_intervals, _report
    from .engine import Unit, remove_store, run_units
    from .hyperparams import load_hyperparams

    with user_input():
        # the whole entry, so the units' keys hold the hyperparameters, not the file's name
        hp = load_hyperparams(TRAIN_ENV_ID)
        if total_timesteps is not None:
            integer("total_timesteps", total_timesteps, minimum=1)
        if n_envs is not None:
            integer("n_envs", n_envs, minimum=1)
    out = Path(out)
    if overwrite:
        with user_input():
            remove_store(out / UNITS_DIR)
        for f in REPORT_FILES:
            (out / f).unlink(missing_ok=True)
    store = out / UNITS_DIR
    t0 = time.perf_counter()
    train_units = [
        Unit(
            "train",
            {
                "env_id": TRAIN_ENV_ID,
                "seed": s,
                "total_timesteps": total_timesteps or int(hp["total_timesteps"]),
                "n_envs": n_envs,
                "hyperparams": json.loads(json.dumps(hp)),
                "eval_freq": None,
            },
        )
        for s in train_seeds
    ]
    if residual is not None:  # PPO's run with residual-ppo.yml's changes and its base agent
        from .residual import merge_entries, residual_overrides

        budget = residual_timesteps or train_units[0].config["total_timesteps"]
        changes = {**residual_overrides(), "residual": residual}
        residual_hp = json.loads(json.dumps(merge_entries(hp, changes)))
        train_units += [
            Unit("train", {**unit.config, "total_timesteps": budget, "hyperparams": residual_hp})
            for unit in train_units
        ]
    results = run_units(train_units, store, workers=workers, address=address, progress=progress)
    trained, trained_residual = results[: len(train_seeds)], results[len(train_seeds) :]
    t_train = time.perf_counter() - t0
    classical = list(scored_agents("classical"))
    batch = min(len(seeds), MAX_BATCH_SIZE)
    eval_config = {"env_ids": list(COMPARE_ENV_IDS), "seeds": seeds, "batch_size": batch}
    eval_units = [Unit("evaluate", {"agents": [a], **eval_config}) for a in classical]
    eval_units += [
        Unit(
            "evaluate", {"agents": [a], **eval_config, "agent_files_sha256": agent_files_sha256(a)}
        )
        for a in extra
    ]
    learned_specs = [f"ppo={t['policy']}" for t in trained]
    learned_specs += [f"residual-ppo={t['policy']}" for t in trained_residual]
    eval_units += [Unit("evaluate", {"agents": [spec], **eval_config}) for spec in learned_specs]
    evaluated = run_units(eval_units, store, workers=workers, address=address, progress=progress)
    t_eval = time.perf_counter() - t0 - t_train
    records = []
    for unit, result in zip(eval_units, evaluated, strict=True):
        spec = unit.config["agents"][0]
        train_seed = None  # the run: PPO's training seed, an extra agent's index among its own
        if spec in learned_specs:
            train_seed = train_seeds[learned_specs.index(spec) % len(train_seeds)]
        elif spec in extra:
            name = spec.partition("=")[0]
            same = [e for e in extra if e.partition("=")[0] == name]
            train_seed = same.index(spec) if len(same) > 1 else None
        for r in result["records"]:
            records.append({**r, "train_seed": train_seed})
    copies = [("ppo", trained), ("residual", trained_residual)]
    for prefix, runs in copies:  # a copy a user can find and evaluate
        for s, t in zip(train_seeds, runs, strict=False):
            dest = out / f"{prefix}-seed{s}"
            shutil.rmtree(dest, ignore_errors=True)
            shutil.copytree(
                store / t["policy"], dest, ignore=shutil.ignore_patterns("tb", "checkpoint")
            )
    learned = ["ppo", *(["residual-ppo"] if residual is not None else [])]
    names = [*classical, *dict.fromkeys(spec.partition("=")[0] for spec in extra), *learned]
    stats = statistics(records, names, list(COMPARE_ENV_IDS), seeds, learned=learned)
    t_stats = time.perf_counter() - t0 - t_train - t_eval
    _write_records(out, records)
    atomic_write_text(out / "statistics.json", json.dumps(stats, indent=1, default=_json_default))
    _plot_intervals(out / "intervals.png", stats, names, list(COMPARE_ENV_IDS))
    curves = {
        s: ([row["timesteps"] for row in t["curve"]], [row["eval_itae"] for row in t["curve"]])
        for s, t in zip(train_seeds, trained, strict=True)
        if t["curve"]
    }
    _, means = _itae_table(records, names, list(COMPARE_ENV_IDS))
    # the PID's ITAE beside the learning curves, where the curves score an env compare scores
    curve_ids = [e for e in hp["eval_env_ids"] if e in COMPARE_ENV_IDS]
    baselines = {("pid", e): means[("pid", e)] for e in curve_ids if ("pid", e) in means}
    if curves:
        _plot_curves(out / "learning_curve.png", curves, baselines)
    text = _report(
        stats,
        records,
        names,
        [n for n in names if n not in learned],
        seeds,
        train_seeds,
        trained,
        hp,
        t_train,
        t_eval,
        residual=None if residual is None else (residual, trained_residual),
    )
    man = run_manifest(
        {
            "train_env_id": TRAIN_ENV_ID,
            "train_seeds": train_seeds,
            "seeds": seeds,
            "env_ids": list(COMPARE_ENV_IDS),
            "total_timesteps": train_units[0].config["total_timesteps"],
            "n_envs": n_envs,
            "workers": workers,
            "address": address,
            "agents": names,
            "units": [u.key for u in train_units + eval_units],
            "residual": residual,
            "weights_sha256": {
                s: t["weights_sha256"] for s, t in zip(train_seeds, trained, strict=True)
            },
            "residual_weights_sha256": {
                s: t["weights_sha256"] for s, t in zip(train_seeds, trained_residual, strict=False)
            },
            "bootstrap_reps": BOOTSTRAP_REPS,
        }
    )
    man["wall_time_s"] = {
        "train": round(t_train, 1),
        "evaluate": round(t_eval, 1),
        "statistics": round(t_stats, 1),
    }
    atomic_write_text(out / "manifest.json", json.dumps(man, indent=1, default=_json_default))
    atomic_write_text(out / "report.md", text)
    return text
