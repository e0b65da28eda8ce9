"""``train.py tune``: the classical agents tuned with experience, as PPO is trained with it.

:func:`tune` searches the design parameters of the PID, the H-infinity agent or one of the two
feedforward + PID agents (:func:`agents.tuned.search_space`; the feedforward agents' are their
PID's) with Optuna's TPE sampler (seeded) to minimise the mean ITAE over training episodes,
within a budget of env steps counted as PPO's ``total_timesteps`` are. docs/tuning.md states the
choices; in short:

* Objective (``objective``): "tracking" (default), the tracking-phase ITAE (``itae_track``,
  from 30 s, :mod:`bauv_env.tracking_phase`); "whole", the whole run's (``itae``). The value of
  a trial is ``float(np.mean(...))`` of the objective's metric over the training seeds in order
  (:func:`agents.evaluation.score`), as ``train.py evaluate`` averages it.
* Trials: the rule's own design first (enqueued: when its trial completes, the study is never
  worse than the rule on its training episodes), then TPE's. Trials are asked ``batch`` at a
  time (Optuna's ask/tell; TPE's constant liar spreads a batch) and run as units of kind
  ``"tune-trial"`` of the experiment engine (:func:`agents.engine.run_units`, in ``OUT/units``):
  in this process with ``workers=1``, else on Ray.
* A trial (:func:`trial_unit`, one unit per rung): design the candidate (one that raises in
  design is a failed trial, not a crash), screen its nominal loop
  (:func:`agents.tuned.screen`: unstable or without margin is rejected before simulation, told
  to Optuna as pruned with the reason), then run its episodes at once on the native vector env
  (:func:`agents.evaluation.rollout_batch`) and score them. A trial with an episode that
  terminated (the error left the env's bound) is pruned too ("diverged"): its window would be
  cut short, which a time-weighted integral rewards.
* Pruning (``pruner="median"``, default): a trial's episodes run in rungs, the first
  ``rungs[0]`` episodes, then up to ``rungs[1]``, ..., then the rest (default ``rungs=(1,)``:
  the first episode, then the other ``episodes - 1`` at once). After each rung the running mean
  of the objective over the episodes run is reported to Optuna (step = episodes run) and
  Optuna's :class:`~optuna.pruners.MedianPruner` stops the trial ("pruned") when it is worse
  than the median of the completed trials' values at that step; warm-up: no trial is pruned
  before ``prune_startup`` trials have completed (``n_startup_trials``; default 10), and every
  rung is checked (``n_warmup_steps=0``). A pruned trial costs the episodes it ran; the rest
  stays in the budget. ``pruner="none"``: every trial runs its episodes as one unit.
* Determinism: the pruner runs in this process, after each rung of a batch, in trial-number
  order, and looks only at trials told complete, which happens at the end of each batch; a
  unit's result depends on its config alone; the batches depend on ``batch``, not on
  ``workers``. So the same seed gives the same study, pruning included, on any number of
  workers (tested: in this process and on two Ray workers). The price: the rungs of a batch run
  in lockstep (a worker idles while the others finish a rung).
* Episodes: ``episodes`` seeds ``TRAIN_SEED_BASE + 1000 seed + i``, i < episodes, disjoint from
  the evaluation's (0-9, and the protocols' 1e6-3.1e6); with ``randomise=PROTOCOL`` they run the
  protocol's training distribution (``scenario="PROTOCOL/train"``), else the nominal env.
* Budget: a trial costs the control steps its episodes ran (summed over episodes and rungs; 0
  for a rejected one); a batch is asked only as large as the budget left pays for at the most a
  trial can cost (episodes x one period), so the study never exceeds it. At most ``max_trials``
  trials (default: 4 times what the budget pays for at full cost, plus 20), so a study of
  rejected candidates ends too.

Output folder: ``tuned.json`` (:mod:`agents.tuned`'s format: the best design, which
``AGENT-tuned=DIR`` loads), ``trials.csv`` (every trial), ``report.md`` (the study in a few
lines), ``manifest.json`` (:func:`agents.report.manifest`) and ``units/`` (the engine's store).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import sys

import numpy as np

from .report import atomic_write_text, check_output_folder, manifest
from .tuned import (
    AGENTS,
    FORMAT,
    PID_FAMILY,
    TUNED_FILE,
    make_design,
    rule_params,
    screen,
    search_space,
)
from .usage import user_input

__all__ = [
    "TRAIN_SEED_BASE",
    "UNIT_KIND",
    "DEFAULT_EPISODES",
    "DEFAULT_BATCH",
    "DEFAULT_PRUNE_STARTUP",
    "OBJECTIVES",
    "PRUNERS",
    "default_rungs",
    "training_seeds",
    "trial_cost",
    "trial_unit",
    "tune",
]

#: Training episodes' seeds start here: far from the evaluation's 0-9 and the protocols' sets
#: (1 000 000 - 3 100 000 in robustness-v1).
TRAIN_SEED_BASE = 20_000_000
UNIT_KIND = "tune-trial"
DEFAULT_EPISODES = 8
DEFAULT_BATCH = 4
#: Completed trials before the pruner may stop one (MedianPruner's n_startup_trials): TPE's own
#: startup (10 random trials), so that the median it compares with is not a handful's.
DEFAULT_PRUNE_STARTUP = 10
#: ``objective`` -> the metric of :func:`agents.evaluation.score` a trial's value averages.
OBJECTIVES = {"tracking": "itae_track", "whole": "itae"}
_OBJECTIVE_TEXT = {
    "tracking": "mean itae_track (tracking-phase ITAE, from 30 s) over the training seeds",
    "whole": "mean itae (the whole run's ITAE) over the training seeds",
}
PRUNERS = ("median", "none")
STUDY_FILES = (TUNED_FILE, "trials.csv", "report.md", "manifest.json")
STORE = "units"


def training_seeds(seed: int, episodes: int) -> list[int]:
    """The study's training seeds: ``TRAIN_SEED_BASE + 1000 seed + i``, i < episodes."""
    return [TRAIN_SEED_BASE + 1000 * int(seed) + i for i in range(int(episodes))]


def default_rungs(episodes: int) -> tuple[int, ...]:
    """The default rungs: after the first episode (none for a one-episode trial)."""
    return (1,) if int(episodes) > 1 else ()


def _env_kwargs(env_kwargs: dict | None, scenario: str | None) -> dict:
    kwargs = dict(env_kwargs or {})
    if scenario is not None:
        kwargs["scenario"] = scenario
    return kwargs


def trial_cost(env_id: str, episodes: int, env_kwargs: dict | None = None) -> int:
    """The most env steps a trial can cost: ``episodes`` full periods."""
    import bauv_env

    return int(episodes) * bauv_env.episode_steps(
        **{**bauv_env.ENV_IDS[env_id], **(env_kwargs or {})}
    )


# -- one trial's rung: a unit of the experiment engine ---------------------------------------


def _finite(values) -> list:
    return [float(v) if math.isfinite(v) else None for v in values]


def trial_unit(config: dict, unit_dir=None) -> dict:
    """Design, screen and score one candidate on some of its episodes (``config``: agent,
    params, env_id, env_kwargs, seeds, scenario, objective "tracking" or "whole", default
    tracking). Returns ``status`` ("complete", "rejected", "failed" or "diverged"), ``reason``,
    ``steps``, and for a simulated one the per-episode ``itae_track``, ``itae`` (None where not
    finite) and ``terminated``; a complete one its ``value`` (the objective's mean over these
    seeds) and ``design``. A trial's rungs are units of the same config but their seeds."""
    import bauv_env

    from .evaluation import make_vector_env, rollout_batch, score
    from .tuned import build_agent

    agent, env_id = config["agent"], config["env_id"]
    metric = OBJECTIVES[config.get("objective", "tracking")]
    kwargs = _env_kwargs(config.get("env_kwargs"), config.get("scenario"))
    seeds = [int(s) for s in config["seeds"]]
    single = bauv_env.make(env_id, **kwargs)
    dt = float(single.unwrapped.config.dt)
    out = {"status": "complete", "reason": "", "steps": 0}
    try:
        design = make_design(agent, config["params"], dt)
        policy = build_agent(single, agent, design)
    except Exception as err:  # a candidate the design rejects, never the study's crash
        from controllers.hinf import HinfDesignError

        status = "rejected" if isinstance(err, HinfDesignError) else "failed"
        single.close()
        return {**out, "status": status, "reason": f"{type(err).__name__}: {err}"}
    reason = screen(agent, design, dt)
    if reason is not None:
        single.close()
        return {**out, "status": "rejected", "reason": reason}
    venv = make_vector_env(env_id, len(seeds), kwargs)
    try:
        trajectories = rollout_batch(
            venv, policy, seeds, agent_name=f"{agent}-tuned", env_id=env_id
        )
    finally:
        venv.close()
        single.close()
    records = [score(t) for t in trajectories]
    values = [r.get(metric, math.nan) for r in records]
    out["steps"] = int(sum(len(t.command) for t in trajectories))
    for m in OBJECTIVES.values():
        out[m] = _finite(r.get(m, math.nan) for r in records)
    out["terminated"] = [bool(r["terminated"]) for r in records]
    ended = [
        s
        for s, r, v in zip(seeds, records, values, strict=True)
        if r["terminated"] or not math.isfinite(v)
    ]
    if ended:
        out["status"] = "diverged"
        out["reason"] = f"episode(s) of seed {ended[:3]} terminated (error beyond the env's bound)"
        return out
    out["value"] = float(np.mean(values))
    out["design"] = design
    return out


# -- the study --------------------------------------------------------------------------------


def _check(
    agent,
    env_id,
    out,
    budget,
    randomise,
    seed,
    episodes,
    batch,
    workers,
    address,
    env_kwargs,
    overwrite,
    max_trials,
    objective,
    pruner,
    prune_startup,
    rungs,
):
    import bauv_env
    from bauv_env.protocol import list_protocols, load_protocol
    from bauv_env.validation import choice, integer

    with user_input():
        choice("agent", agent, AGENTS)
        choice("env id", env_id, bauv_env.ENV_IDS)
        choice("objective", objective, OBJECTIVES)
        choice("pruner", pruner, PRUNERS)
        if randomise is not None:
            choice("randomise protocol", randomise, list_protocols())
            load_protocol(randomise).distribution("train")
        integer("seed", seed, minimum=0, maximum=2**32 - 1)  # TPESampler's seed is 32-bit
        integer("episodes", episodes, minimum=1)
        integer("batch", batch, minimum=1)
        integer("budget", budget, minimum=1)
        integer("prune_startup", prune_startup, minimum=0)
        if rungs is None:
            rungs = default_rungs(episodes)
        if isinstance(rungs, (str, bytes)) or not hasattr(rungs, "__iter__"):
            raise TypeError(f"rungs must be a list of episode counts, got {rungs!r}")
        rungs = [integer("rungs", r, minimum=1) for r in rungs]
        if rungs != sorted(set(rungs)) or (rungs and rungs[-1] >= episodes):
            raise ValueError(
                f"rungs must be increasing episode counts below episodes = {episodes} (the "
                f"last rung is the whole trial), got {rungs}"
            )
        if workers is not None:
            integer("workers", workers, minimum=1)
        if workers == 1 and address is not None:
            raise ValueError(
                f"workers=1 runs the trials in this process; address={address!r} names a Ray "
                "cluster: give one of them"
            )
        if max_trials is not None:
            integer("max_trials", max_trials, minimum=1)
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise TypeError(f"env_kwargs must be a dict, got {env_kwargs!r}")
        if env_kwargs and "scenario" in env_kwargs:
            raise ValueError("env_kwargs must not hold a scenario: give randomise=PROTOCOL")
        kwargs = _env_kwargs(env_kwargs, None if randomise is None else f"{randomise}/train")
        env = bauv_env.make(env_id, **kwargs)  # the env's own checks of its keywords
        try:  # a feedforward agent's check of the env: it needs the measured current
            if agent in PID_FAMILY and agent != "pid":
                from .tuned import build_agent

                dt = float(env.unwrapped.config.dt)
                build_agent(env, agent, make_design(agent, rule_params(agent, dt), dt))
        finally:
            env.close()
        cost = trial_cost(env_id, episodes, env_kwargs)
        if budget < cost:
            raise ValueError(
                f"budget {budget} env steps is less than one trial's cost, {cost} "
                f"({episodes} episodes x {cost // episodes} steps of {env_id}): give at least "
                f"--budget {cost}"
            )
        folder = check_output_folder(out, "out")
        held = [n for n in (*STUDY_FILES, STORE) if (folder / n).exists()]
        if held and not overwrite:
            raise ValueError(
                f"out {str(out)!r} holds a study ({', '.join(held)}): give --overwrite "
                "(overwrite=True) to replace it, or another folder"
            )
        return folder, cost, rungs


def _trials_csv(agent: str, rows: list[dict]) -> str:
    names = list(search_space(agent))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["number", "state", "status", "value", "steps", "episodes", "intermediate", "reason"]
        + names
    )
    for r in rows:
        value = "" if r.get("value") is None else repr(r["value"])
        steps = ";".join(f"{k}:{v!r}" for k, v in r["intermediate"].items())
        w.writerow(
            [r["number"], r["state"], r["status"], value, r["steps"], r["episodes"], steps]
            + [r["reason"]]
            + [repr(r["params"][n]) for n in names]
        )
    return buf.getvalue()


def _report(record: dict, wall: float | None) -> str:
    """``report.md``: the study in a few lines."""
    by = record["trials_by_status"]
    pruner = record["pruner"]
    pruned = (
        "no pruning"
        if pruner is None
        else f"MedianPruner after {pruner['rungs']} episodes, warm-up "
        f"{pruner['n_startup_trials']} completed trials"
    )

    def num(v):
        return "none" if v is None else f"{v:.6g}"

    lines = [
        f"# Tuned {record['agent']} on {record['env_id']}",
        "",
        f"- objective: {record['objective']}, {record['objective_description']}",
        f"- training episodes: {len(record['training_seeds'])} (seeds "
        f"{record['training_seeds'][0]}..{record['training_seeds'][-1]}), "
        + ("nominal env" if record["randomise"] is None else f"scenario {record['scenario']}"),
        f"- budget: {record['steps_used']} of {record['budget']} env steps used "
        f"(a full trial costs {record['trial_cost_max']})",
        f"- trials: {record['trials']} ({', '.join(f'{k} {v}' for k, v in by.items())}); {pruned}",
        f"- best: trial {record['best_trial']}, {num(record['best_value'])}; the rule "
        f"(trial 0, {record['rule_status']}): {num(record['rule_value'])}",
    ]
    if wall is not None:
        lines.append(f"- wall time: {wall:.1f} s")
    return "\n".join(lines) + "\n"


def tune(
    agent: str,
    env_id: str,
    out,
    *,
    budget: int,
    randomise: str | None = None,
    seed: int = 0,
    episodes: int = DEFAULT_EPISODES,
    batch: int = DEFAULT_BATCH,
    workers: int | None = 1,
    address: str | None = None,
    env_kwargs: dict | None = None,
    overwrite: bool = False,
    max_trials: int | None = None,
    objective: str = "tracking",
    pruner: str = "median",
    prune_startup: int = DEFAULT_PRUNE_STARTUP,
    rungs=None,
    progress: bool = True,
) -> dict:
    """Tune ``agent`` (one of :data:`agents.tuned.AGENTS`) on ``env_id`` within ``budget`` env
    steps; write the study to ``out`` and return its record (what ``tuned.json`` holds).

    Every argument is checked before any work (ValueError/TypeError naming it): the agent (and
    that it runs on the env: a feedforward agent needs ``observe_current=True``), env id,
    protocol, seed >= 0, episodes >= 1, batch >= 1, ``objective`` ("tracking" or "whole"),
    ``pruner`` ("median" or "none"), ``prune_startup`` >= 0, ``rungs`` (increasing episode
    counts below ``episodes``; None: :func:`default_rungs`), a budget of at least one trial's
    cost, and an ``out`` that holds no study unless ``overwrite`` (which then removes the
    study's files and its unit store, and only those). ``env_kwargs`` (plain JSON) go to every
    episode's env, for short test episodes (``{"omega": ...}``); the tuned agent is then scored
    on the same. Module docstring: the trials, the pruning, the budget and the seeds.
    """
    import time

    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.trial import TrialState

    from .engine import Unit, ray_instance, remove_store, run_units

    t0 = time.perf_counter()
    folder, cost, rungs = _check(
        agent,
        env_id,
        out,
        budget,
        randomise,
        seed,
        episodes,
        batch,
        workers,
        address,
        env_kwargs,
        overwrite,
        max_trials,
        objective,
        pruner,
        prune_startup,
        rungs,
    )
    import bauv_env

    if overwrite:
        for n in STUDY_FILES:
            (folder / n).unlink(missing_ok=True)
        with user_input():
            remove_store(folder / STORE)  # checked: a store, not a folder of the user's
    folder.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(env_kwargs or {})
    scenario = None if randomise is None else f"{randomise}/train"
    seeds = training_seeds(seed, episodes)
    metric = OBJECTIVES[objective]
    env = bauv_env.make(env_id, **env_kwargs)
    dt = float(env.unwrapped.config.dt)
    env.close()
    if max_trials is None:
        max_trials = 4 * (budget // cost) + 20
    space = search_space(agent)
    distributions = {k: FloatDistribution(lo, hi, log=True) for k, (lo, hi) in space.items()}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=int(seed), constant_liar=True)
    if pruner == "median":
        # every rung is a step (episodes run); n_warmup_steps=0: the first rung is checked too
        pruning = optuna.pruners.MedianPruner(
            n_startup_trials=int(prune_startup), n_warmup_steps=0, interval_steps=1
        )
        ends = [*rungs, int(episodes)]
    else:
        pruning = optuna.pruners.NopPruner()
        ends = [int(episodes)]  # one unit per trial: nothing to decide between rungs
    study = optuna.create_study(direction="minimize", sampler=sampler, pruner=pruning)
    study.enqueue_trial(rule_params(agent, dt), user_attrs={"rule": True})
    base = {
        "agent": agent,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "scenario": scenario,
        "objective": objective,
    }
    rows, results, used = [], {}, 0
    store = folder / STORE
    states = {
        "complete": TrialState.COMPLETE,
        "pruned": TrialState.PRUNED,
        "rejected": TrialState.PRUNED,
        "diverged": TrialState.PRUNED,
        "failed": TrialState.FAIL,
    }
    with ray_instance(workers, address) if workers != 1 else contextlib.nullcontext():
        while True:
            k = min(batch, (budget - used) // cost, max_trials - len(rows))
            if k <= 0:
                break
            trials = [study.ask(distributions) for _ in range(k)]
            ran = {
                t.number: {
                    "status": "complete",
                    "reason": "",
                    "steps": 0,
                    "itae_track": [],
                    "itae": [],
                    "terminated": [],
                    "intermediate": {},
                }
                for t in trials
            }
            live, start = list(trials), 0
            for end in ends:  # the rungs of the batch, in lockstep
                if not live:
                    break
                units = [
                    Unit(UNIT_KIND, {**base, "params": dict(t.params), "seeds": seeds[start:end]})
                    for t in live
                ]
                got = run_units(units, store, workers=workers, address=address, progress=False)
                kept = []
                for t, r in zip(live, got, strict=True):  # in trial order: deterministic
                    a = ran[t.number]
                    a["steps"] += int(r["steps"])
                    for m in ("itae_track", "itae", "terminated"):
                        a[m] += r.get(m, [])
                    if r["status"] != "complete":
                        a["status"], a["reason"] = r["status"], r["reason"]
                        continue
                    a["design"] = r["design"]
                    if end < episodes:
                        running = float(np.mean(a[metric]))
                        t.report(running, end)
                        a["intermediate"][end] = running
                        if t.should_prune():
                            a["status"] = "pruned"
                            a["reason"] = (
                                f"MedianPruner: running mean {running:.6g} after {end} of "
                                f"{episodes} episodes above the completed trials' median"
                            )
                            continue
                    kept.append(t)
                live, start = kept, end
            for t in trials:  # told at the end of the batch, in order
                a = ran[t.number]
                used += a["steps"]
                if a["reason"]:
                    t.set_user_attr("reason", a["reason"])
                t.set_user_attr("steps", a["steps"])
                if a["status"] == "complete":
                    a["value"] = float(np.mean(a[metric]))
                    study.tell(t, a["value"])
                else:
                    study.tell(t, state=states[a["status"]])
                results[t.number] = a
                rows.append(
                    {
                        "number": t.number,
                        "state": states[a["status"]].name,
                        "status": a["status"],
                        "value": a.get("value"),
                        "steps": a["steps"],
                        "episodes": len(a["itae"]),
                        "intermediate": a["intermediate"],
                        "reason": a["reason"],
                        "params": dict(t.params),
                    }
                )
            if progress:
                done = [r["value"] for r in rows if r["value"] is not None]
                best = f"{min(done):.6g}" if done else "none"
                pruned = sum(r["status"] == "pruned" for r in rows)
                print(
                    f"tune {agent}: {len(rows)} trials ({pruned} pruned), {used}/{budget} "
                    f"steps, best {best}",
                    file=sys.stderr,
                    flush=True,
                )
    complete = [r for r in rows if r["status"] == "complete"]
    best = min(complete, key=lambda r: (r["value"], r["number"])) if complete else None
    rule = results.get(0, {})
    won = None if best is None else results[best["number"]]
    record = {
        "format": FORMAT,
        "agent": agent,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "dt": dt,
        "objective": objective,
        "objective_metric": metric,
        "objective_description": f"{_OBJECTIVE_TEXT[objective]} (agents.evaluation.score)",
        "best_trial": None if best is None else best["number"],
        "best_params": None if best is None else best["params"],
        "design": None if won is None else won["design"],
        "best_value": None if best is None else best["value"],
        "best_itae_track": None if won is None else won["itae_track"],
        "best_itae": None if won is None else won["itae"],
        "rule_params": rule_params(agent, dt),
        "rule_value": rule.get("value"),
        "rule_status": rule.get("status"),
        "training_seeds": seeds,
        "randomise": randomise,
        "scenario": scenario,
        "budget": int(budget),
        "steps_used": int(used),
        "trial_cost_max": int(cost),
        "trials": len(rows),
        "trials_by_status": {s: sum(r["status"] == s for r in rows) for s in states},
        "batch": int(batch),
        "pruner": None
        if pruner == "none"
        else {
            "name": "MedianPruner",
            "n_startup_trials": int(prune_startup),
            "n_warmup_steps": 0,
            "interval_steps": 1,
            "rungs": [int(r) for r in rungs],
        },
        "search_space": {k: {"low": lo, "high": hi, "log": True} for k, (lo, hi) in space.items()},
        "sampler": {"name": "TPESampler", "seed": int(seed), "constant_liar": True},
        "optuna_version": optuna.__version__,
    }
    atomic_write_text(folder / "trials.csv", _trials_csv(agent, rows))
    atomic_write_text(folder / TUNED_FILE, json.dumps(record, indent=1, allow_nan=False) + "\n")
    atomic_write_text(folder / "report.md", _report(record, time.perf_counter() - t0))
    config = {k: v for k, v in record.items() if k not in ("design", "best_itae_track")}
    config.pop("best_itae")
    config["workers"] = workers
    atomic_write_text(
        folder / "manifest.json", json.dumps(manifest(config), indent=1, default=str) + "\n"
    )
    if best is None:
        raise RuntimeError(
            f"no trial of the study completed ({record['trials_by_status']}): "
            f"{str(folder / 'trials.csv')!r} says why; {TUNED_FILE} holds no design"
        )
    return record
