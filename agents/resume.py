"""Continuing a training run from its checkpoint: what ``train(resume=True)`` restores.

:func:`restore_model` puts a checkpoint's weights, optimizer state and counters into a PPO (or
SAC) built from the run's hyperparameters (the state dicts are read with ``weights_only``;
nothing is unpickled), so that a resumed run trains on as the model ``PPO.load`` would give
(tested). A SAC checkpoint holds no replay buffer: what a resumed SAC run does about it is
:mod:`agents.training`'s (``_refill``).
:func:`finished_run` is the resume of a run that has its budget: nothing to train, and its
final policy written from the checkpoint where it is missing or is not the checkpoint's (a kill
between the last checkpoint and the final copy).
"""

from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

import numpy as np

from .checkpoints import (
    BEST_DIR,
    CHECKPOINT_DIR,
    CONFIG_FILE,
    MANIFEST,
    MODEL_FILE,
    STATS_FILE,
    publish_policy,
    read_manifest,
)
from .curve import CURVE_FILE, read_curve
from .usage import UsageError, user_input

__all__ = ["restore_model", "finished_run", "run_paths"]


def run_paths(out: Path) -> dict:
    """The paths of a run folder's files, as :func:`agents.training.train` returns them."""
    return {
        "out": str(out),
        "model": str(out / MODEL_FILE),
        "vecnormalize": str(out / STATS_FILE),
        "manifest": str(out / MANIFEST),
        "config": str(out / CONFIG_FILE),
        "curve_csv": str(out / CURVE_FILE),
        "best": str(out / BEST_DIR),
        "checkpoint": str(out / CHECKPOINT_DIR),
    }


def restore_model(model, params: dict, state: dict, where: str) -> None:
    """Put a checkpoint's state dicts (``policy``, ``policy.optimizer``; SAC's ``actor.optimizer``,
    ``critic.optimizer``, ``ent_coef_optimizer`` and its ``pytorch_variables``, the entropy
    coefficient) and counters (steps, updates, recent training episodes) into ``model``, a new
    PPO or SAC of the run's settings."""
    with user_input():
        params = dict(params)
        variables = params.pop("pytorch_variables", {})
        try:
            model.set_parameters(params, exact_match=True, device="cpu")
            _, names = model._get_torch_save_params()
            if set(variables) != set(names):
                raise KeyError(f"pytorch_variables {sorted(variables)}, expected {sorted(names)}")
            for name in names:  # as SB3's load sets them: the optimizers keep their parameter
                target = getattr(model, name)
                if target.shape != variables[name].shape:
                    raise ValueError(f"{name} has shape {tuple(variables[name].shape)}")
                target.data = variables[name].data.to(target.dtype)
        except (ValueError, RuntimeError, KeyError, TypeError) as err:
            raise ValueError(
                f"the checkpoint model {where} does not fit the run's hyperparameters "
                f"({type(err).__name__}: {err})"
            ) from err
        repeat = int(model.action_repeat)
        model.num_timesteps = int(state.get("sb3_num_timesteps", state["num_timesteps"] // repeat))
        model._n_updates = int(state.get("n_updates", 0))
        try:  # VecMonitor's float32 returns and int32 lengths, as the live buffer holds them
            episodes = [
                {"r": np.float32(r), "l": np.int32(n), "t": float(t)}
                for r, n, t in state.get("episodes") or []
            ]
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: episodes must be [return, length, time] rows") from err
    model.ep_info_buffer = collections.deque(episodes, maxlen=model._stats_window_size)
    model.ep_success_buffer = collections.deque(maxlen=model._stats_window_size)


def finished_run(out: Path, state: dict, hp: dict, t_start: float) -> dict:
    """The resume of a run whose checkpoint has its budget: :func:`agents.training.train`'s
    result, with nothing trained; the final policy is (re)written from the checkpoint unless
    ``OUT/policy.json`` already names the checkpoint's pair."""
    done = int(state["num_timesteps"])
    try:
        final = read_manifest(out)
        keys = ("model_sha256", "vecnormalize_sha256")
        current = all(final.get(k) == state.get(k) for k in keys)
    except (OSError, ValueError):
        current = False
    if current:
        note = f"nothing to resume: the run in {out} finished at {done} steps"
    elif state.get("format") is None and (out / MODEL_FILE).is_file():
        note = f"nothing to resume: the run in {out} (format before) finished at {done} steps"
    elif state.get("format") is None:
        with user_input():
            raise UsageError(
                f"the run in {out} has its budget ({done} steps) but no final policy of the "
                "current format, and its checkpoint is of the format before: train it on with "
                f"a larger --total-timesteps (> {done}) and --allow-pickle"
            )
    else:
        publish_policy(out / CHECKPOINT_DIR, out)
        note = (
            f"the run in {out} had finished at {done} steps but its final policy was missing "
            "or not the checkpoint's: it is now the checkpoint's"
        )
    note += f" (budget {hp['total_timesteps']}); pass --total-timesteps > {done} to train on"
    print(note, file=sys.stderr)
    first = state.get("first_actions")
    return {
        **run_paths(out),
        "num_timesteps": done,
        "timesteps_this_run": 0,
        "wall_time_s": round(time.perf_counter() - t_start, 2),
        "total_wall_time_s": round(float(state.get("wall_time_s", 0.0)), 2),
        "steps_per_s": None,
        "interrupted": False,
        "first_action": first[0] if first else None,
        "note": note,
        "curve": [r for r in read_curve(out / CURVE_FILE) if r["timesteps"] <= done],
    }
