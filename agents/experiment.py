"""The evaluation run of ``python train.py evaluate``: score agents, write the report folder.

:func:`run_evaluate` joins the one evaluation (:func:`agents.evaluation.evaluate`) to its
report (:func:`agents.report.write_evaluation`); the command line and the comparison
(:mod:`agents.compare`) both call it. It loads no torch unless a PPO agent is evaluated.
"""

from __future__ import annotations

import bauv_env
from bauv_env.validation import choice, integer

from .evaluation import DEFAULT_BATCH_SIZE, MAX_BATCH_SIZE, evaluate, parse_agent_spec
from .registry import agent_spec
from .report import check_output_folder, write_evaluation
from .usage import user_input

__all__ = ["run_evaluate", "check_evaluation"]


def check_evaluation(
    env_ids, agents, seeds, out, env_kwargs=None, allow_pickle=False, batch_size=None
) -> None:
    """Check an evaluation's arguments before any episode runs (ValueError or TypeError).

    Every env id is registered and builds with ``env_kwargs``, every agent is registered (and
    a ``NAME=PATH`` agent's files load: they exist, match their manifest and, without
    ``allow_pickle``, need no unpickling), every seed is an int >= 0, ``batch_size`` is None or
    an int in [1, MAX_BATCH_SIZE] and ``out`` is a folder that can be written: a wrong input
    is answered at once, not after the episodes.
    """
    with user_input():
        if batch_size is not None:
            integer("batch_size", batch_size, minimum=1, maximum=MAX_BATCH_SIZE)
        check_output_folder(out)
        if isinstance(env_ids, str) or not list(env_ids):
            raise ValueError(f"env_ids must be a non-empty list of env ids, got {env_ids!r}")
        for env_id in env_ids:
            choice("env id", env_id, bauv_env.ENV_IDS)
        if isinstance(seeds, (str, bytes)) or not list(seeds):
            raise ValueError(f"seeds must be a non-empty list of ints, got {seeds!r}")
        for seed in seeds:
            integer("seed", seed, minimum=0)
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise TypeError(
                f"env_kwargs must be a dict of env keyword arguments, got "
                f"{type(env_kwargs).__name__} {env_kwargs!r}"
            )
        if isinstance(agents, str) or not list(agents):
            raise ValueError(f"agents must be a non-empty list of agent specs, got {agents!r}")
        for spec in agents:
            name, options = parse_agent_spec(spec) if isinstance(spec, str) else tuple(spec)
            entry = agent_spec(name)
            if entry.needs_path and entry.kind == "tuned":
                from .tuned import read_tuned

                read_tuned(options.get("path"), name)
            elif entry.needs_path:
                from .checkpoints import load_policy

                algo = "sac" if name == "sac" else "ppo"  # the residual's policy is a PPO
                load_policy(options.get("path"), allow_pickle=allow_pickle, algo=algo)
            elif isinstance(spec, str) and "path" in options:
                raise ValueError(f"agent {name!r} takes no path, got {spec!r}")
        for env_id in env_ids:  # the env's own checks of its keyword arguments
            bauv_env.make(env_id, **(env_kwargs or {})).close()


def run_evaluate(
    env_ids,
    agents,
    seeds,
    out,
    *,
    env_kwargs=None,
    progress=True,
    plots=True,
    allow_pickle=False,
    batch_size=DEFAULT_BATCH_SIZE,
):
    """Evaluate ``agents`` on ``env_ids`` over ``seeds`` and write the report to ``out``.

    The arguments are checked first (:func:`check_evaluation`), before any episode runs.
    ``batch_size`` episodes run at once on the native vector env, or one at a time on the
    single env with ``None`` (:func:`agents.evaluation.evaluate`: the same records either way).
    ``allow_pickle`` lets the ``NAME=PATH`` agents load pickled files (the format before, or
    files from elsewhere: unpickling runs any code they hold). Returns (records, summary): one
    record per episode, and the Markdown summary also written to ``out/summary.md`` (beside
    metrics.json, metrics.csv, the plots and manifest.json).
    """
    check_evaluation(env_ids, agents, seeds, out, env_kwargs, allow_pickle, batch_size)
    specs = [parse_agent_spec(a) if isinstance(a, str) else tuple(a) for a in agents]
    if allow_pickle:
        specs = [
            (name, {**options, "allow_pickle": True} if agent_spec(name).needs_path else options)
            for name, options in specs
        ]
    records, trajectories = evaluate(
        specs,
        env_ids,
        seeds,
        env_kwargs=env_kwargs,
        progress=progress,
        keep_trajectories=plots,
        batch_size=batch_size,
    )
    config = {
        "env_ids": list(env_ids),
        "agents": list(agents),
        "seeds": list(seeds),
        "env_kwargs": env_kwargs or {},
    }
    summary, _ = write_evaluation(out, records, trajectories, config, plots=plots)
    return records, summary
