"""``train.py tune``: the classical agents tuned with experience, as PPO is trained with it.

:func:`tune` searches the design parameters of the PID or the H-infinity agent
(:func:`agents.tuned.search_space`) with Optuna's TPE sampler (seeded) to minimise the mean
tracking-phase ITAE (``itae_track``, :mod:`bauv_env.tracking_phase`) over training episodes,
within a budget of env steps counted as PPO's ``total_timesteps`` are. docs/tuning.md states
the choices; in short:

* Trials: the rule's own design first (enqueued: when its trial completes, the study is never
  worse than the rule on its training episodes), then TPE's. Trials are asked ``batch`` at a
  time (Optuna's ask/tell; TPE's constant liar spreads a batch) and run as units of kind
  ``"tune-trial"`` of the experiment engine (:func:`agents.engine.run_units`, in
  ``OUT/units``): in this process with
  ``workers=1``, else on Ray. A trial's result depends on its config alone, and the batches do
  not depend on ``workers``: the same seed gives the same study on any number of workers.
* A trial (:func:`trial_unit`): design the candidate (one that raises in design is a failed
  trial, not a crash), screen its nominal loop (:func:`agents.tuned.screen`: unstable or
  without margin is rejected before simulation, told to Optuna as pruned with the reason),
  then run its episodes at once on the native vector env (:func:`agents.evaluation.rollout_batch`)
  and score them (:func:`agents.evaluation.score`). The value is ``float(np.mean(itae_track))``
  over the training seeds in order. A trial with an episode that terminated (the error left the
  env's bound) is pruned too: its tracking window would be cut short, which a time-weighted
  integral rewards.
* Episodes: ``episodes`` seeds ``TRAIN_SEED_BASE + 1000 seed + i``, disjoint from the
  evaluation's (0-9, and the protocols' 1e6-3.1e6); with ``randomise=PROTOCOL`` they run the
  protocol's training distribution (``scenario="PROTOCOL/train"``), else the nominal env.
* Budget: a trial costs the control steps its episodes ran (summed over episodes; 0 for a
  rejected one); a batch is asked only as large as the budget left pays for at the most a trial
  can cost (episodes x one period), so the study never exceeds it. At most ``max_trials``
  trials (default: 4 times what the budget pays for, plus 20), so a study of rejected
  candidates ends too.

Output folder: ``tuned.json`` (:mod:`agents.tuned`'s format: the best design, which
``pid-tuned=DIR`` / ``hinf-tuned=DIR`` load), ``trials.csv`` (every trial), ``manifest.json``
(:func:`agents.report.manifest`) and ``units/`` (the engine's store).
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
from .tuned import AGENTS, FORMAT, TUNED_FILE, make_design, rule_params, screen, search_space
from .usage import user_input

__all__ = [
    "TRAIN_SEED_BASE",
    "UNIT_KIND",
    "DEFAULT_EPISODES",
    "DEFAULT_BATCH",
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
STUDY_FILES = (TUNED_FILE, "trials.csv", "manifest.json")
STORE = "units"


def training_seeds(seed: int, episodes: int) -> list[int]:
    """The study's training seeds: ``TRAIN_SEED_BASE + 1000 seed + i``, i < episodes."""
    return [TRAIN_SEED_BASE + 1000 * int(seed) + i for i in range(int(episodes))]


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


# -- one trial: a unit of the experiment engine ----------------------------------------------


def trial_unit(config: dict, unit_dir=None) -> dict:
    """Design, screen and score one candidate (``config``: agent, params, env_id, env_kwargs,
    seeds, scenario). Returns ``status`` ("complete", "rejected", "failed" or "diverged"),
    ``reason``, ``steps``, and for a simulated one the per-episode ``itae_track`` and
    ``terminated``; a complete one its ``value`` and ``design``."""
    import bauv_env

    from .evaluation import make_vector_env, rollout_batch, score
    from .tuned import build_agent

    agent, env_id = config["agent"], config["env_id"]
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
    itae = [r.get("itae_track", math.nan) for r in records]
    out["steps"] = int(sum(len(t.command) for t in trajectories))
    out["itae_track"] = [float(v) for v in itae]
    out["terminated"] = [bool(r["terminated"]) for r in records]
    ended = [
        s
        for s, r, v in zip(seeds, records, itae, strict=True)
        if r["terminated"] or not math.isfinite(v)
    ]
    if ended:
        out["status"] = "diverged"
        out["reason"] = f"episode(s) of seed {ended[:3]} terminated (error beyond the env's bound)"
        out["itae_track"] = [v if math.isfinite(v) else None for v in out["itae_track"]]
        return out
    out["value"] = float(np.mean(itae))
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
):
    import bauv_env
    from bauv_env.protocol import list_protocols, load_protocol
    from bauv_env.validation import choice, integer

    with user_input():
        choice("agent", agent, AGENTS)
        choice("env id", env_id, bauv_env.ENV_IDS)
        if randomise is not None:
            choice("randomise protocol", randomise, list_protocols())
            load_protocol(randomise).distribution("train")
        integer("seed", seed, minimum=0, maximum=2**32 - 1)  # TPESampler's seed is 32-bit
        integer("episodes", episodes, minimum=1)
        integer("batch", batch, minimum=1)
        integer("budget", budget, minimum=1)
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
        bauv_env.make(env_id, **kwargs).close()  # the env's own checks of its keywords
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
        return folder, cost


def _trials_csv(agent: str, rows: list[dict]) -> str:
    names = list(search_space(agent))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["number", "state", "status", "value", "steps", "reason", *names])
    for r in rows:
        value = "" if r.get("value") is None else repr(r["value"])
        w.writerow(
            [r["number"], r["state"], r["status"], value, r["steps"], r["reason"]]
            + [repr(r["params"][n]) for n in names]
        )
    return buf.getvalue()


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
    progress: bool = True,
) -> dict:
    """Tune ``agent`` ("pid" or "hinf") on ``env_id`` within ``budget`` env steps; write the
    study to ``out`` and return its record (what ``tuned.json`` holds).

    Every argument is checked before any work (ValueError/TypeError naming it): the agent, env
    id, protocol, seed >= 0, episodes >= 1, batch >= 1, a budget of at least one trial's cost,
    and an ``out`` that holds no study unless ``overwrite`` (which then removes the study's
    files and its unit store, and only those). ``env_kwargs`` (plain JSON) go to every
    episode's env, for short test episodes (``{"omega": ...}``); the tuned agent is then scored
    on the same. Module docstring: the trials, the budget and the seeds.
    """
    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.trial import TrialState

    from .engine import Unit, ray_instance, remove_store, run_units

    folder, cost = _check(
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
    env = bauv_env.make(env_id, **env_kwargs)
    dt = float(env.unwrapped.config.dt)
    env.close()
    if max_trials is None:
        max_trials = 4 * (budget // cost) + 20
    space = search_space(agent)
    distributions = {k: FloatDistribution(lo, hi, log=True) for k, (lo, hi) in space.items()}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=int(seed), constant_liar=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial(rule_params(agent, dt), user_attrs={"rule": True})
    base = {
        "agent": agent,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "seeds": seeds,
        "scenario": scenario,
    }
    rows, results, used = [], {}, 0
    store = folder / STORE
    states = {
        "complete": TrialState.COMPLETE,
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
            units = [Unit(UNIT_KIND, {**base, "params": dict(t.params)}) for t in trials]
            got = run_units(units, store, workers=workers, address=address, progress=False)
            for t, r in zip(trials, got, strict=True):
                used += int(r["steps"])
                if r["reason"]:
                    t.set_user_attr("reason", r["reason"])
                t.set_user_attr("steps", int(r["steps"]))
                if r["status"] == "complete":
                    study.tell(t, r["value"])
                else:
                    study.tell(t, state=states[r["status"]])
                results[t.number] = r
                rows.append(
                    {
                        "number": t.number,
                        "state": states[r["status"]].name,
                        "status": r["status"],
                        "value": r.get("value"),
                        "steps": int(r["steps"]),
                        "reason": r["reason"],
                        "params": dict(t.params),
                    }
                )
            if progress:
                done = [r["value"] for r in rows if r["value"] is not None]
                best = f"{min(done):.6g}" if done else "none"
                print(
                    f"tune {agent}: {len(rows)} trials, {used}/{budget} steps, best {best}",
                    file=sys.stderr,
                    flush=True,
                )
    complete = [r for r in rows if r["status"] == "complete"]
    best = min(complete, key=lambda r: (r["value"], r["number"])) if complete else None
    rule = results.get(0, {})
    record = {
        "format": FORMAT,
        "agent": agent,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "dt": dt,
        "objective": "mean itae_track over the training seeds (agents.evaluation.score)",
        "best_trial": None if best is None else best["number"],
        "best_params": None if best is None else best["params"],
        "design": None if best is None else results[best["number"]]["design"],
        "best_value": None if best is None else best["value"],
        "best_itae_track": None if best is None else results[best["number"]]["itae_track"],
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
        "search_space": {k: {"low": lo, "high": hi, "log": True} for k, (lo, hi) in space.items()},
        "sampler": {"name": "TPESampler", "seed": int(seed), "constant_liar": True},
        "optuna_version": optuna.__version__,
    }
    atomic_write_text(folder / "trials.csv", _trials_csv(agent, rows))
    atomic_write_text(folder / TUNED_FILE, json.dumps(record, indent=1, allow_nan=False) + "\n")
    config = {k: v for k, v in record.items() if k not in ("design", "best_itae_track")}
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
