"""Training the PPO baseline, and the experiment that compares it with the classical agents.

:func:`train` is what ``python train.py train`` runs: stable-baselines3 PPO with an MLP policy
on vectorised BAUV envs, observations (and rewards) normalised by ``VecNormalize``,
hyperparameters from ``agents/hyperparams/ppo.yml`` keyed by env id (RL Zoo style). The wrapper
stack, written out once (:func:`make_train_env`)::

    N BAUV envs (native batched env, or DummyVecEnv / SubprocVecEnv of bauv_env.make)
      -> VecMonitor (episode returns in raw reward units, for the learning curve)
      -> VecNormalize (running observation statistics; reward scaling)
      -> PPO

Every ``eval_freq`` steps the current policy, with the normalisation statistics frozen at that
moment, is scored by :func:`agents.evaluation.rollout` / :func:`~agents.evaluation.score` on
held-out seeds (1000, 1001, ...: the benchmark's own seeds 0-9 are never seen in training) of
envs without the training randomisation; the row goes to ``OUT/curve.csv`` and the best policy by
ITAE to ``OUT/best``. A checkpoint (model, statistics, ``state.json``) is written atomically to
``OUT/checkpoint`` at each evaluation and when training is interrupted (Ctrl-C or SIGTERM), and
``resume=True`` continues from it at the step it stopped.

Output folder::

    OUT/model.zip, OUT/vecnormalize.pkl   the final policy and its statistics (load them with
                                          make_agent("ppo", env, path=OUT))
    OUT/config.json                       hyperparameters, seeds, versions (agents.report.manifest)
    OUT/curve.csv                         the learning curve
    OUT/best/                             the best policy on the held-out seeds
    OUT/checkpoint/                       the latest checkpoint (resume from it)
    OUT/tb/                               TensorBoard logs

:func:`compare` is ``python train.py compare``: train PPO with the default budget, then score
pid, hinf, feedforward and ppo on the same seeds of four envs, and write a report.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import difflib
import io
import json
import math
import os
import pickle
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import bauv_env

from .report import atomic_write_bytes, atomic_write_text, manifest

__all__ = [
    "TrainConfig",
    "train",
    "compare",
    "load_hyperparams",
    "make_train_env",
    "BAUVBatchVecEnv",
    "HYPERPARAMS_FILE",
    "EVAL_SEED_BASE",
    "LEMNISCATE_IDS",
    "COMPARE_ENV_IDS",
    "read_curve",
    "save_checkpoint",
    "eval_env_kwargs",
    "env_steps",
]

HYPERPARAMS_FILE = Path(__file__).with_name("hyperparams") / "ppo.yml"
EVAL_SEED_BASE = 1000  # held-out evaluation seeds during training: 1000, 1001, ...
# Training env i starts from seed TRAIN_SEED_BASE + 1000 * seed + i (and continues its own RNG),
# so that no training episode replays the current or start of an evaluation seed (0-9, 1000+).
TRAIN_SEED_BASE = 10_000_000
LEMNISCATE_IDS = ("BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0")
COMPARE_ENV_IDS = (*LEMNISCATE_IDS, "BAUV-Helix-v0", "BAUV-HelixCurrent-v0")
CLASSICAL_AGENTS = ("pid", "hinf", "feedforward")
VEC_ENVS = ("native", "dummy", "subproc")

# Keys of one env id's entry in the hyperparameter file. PPO_KEYS go to the PPO constructor;
# the others configure the run around it.
PPO_KEYS = {
    "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma", "gae_lambda", "clip_range",
    "clip_range_vf", "normalize_advantage", "ent_coef", "vf_coef", "max_grad_norm", "use_sde",
    "sde_sample_freq", "target_kl", "policy_kwargs",
}  # fmt: skip
RUN_KEYS = {
    "total_timesteps", "n_envs", "vec_env", "policy", "normalize", "env_kwargs", "env_mix",
    "eval_freq", "n_eval_seeds", "eval_env_ids", "action_repeat",
}  # fmt: skip
# Training-only env kwargs: the evaluation envs start at rest, without offsets, and fail at the
# env's own max_error (training may end episodes earlier, so that it learns near the path).
TRAINING_ONLY_ENV_KWARGS = ("random_offset", "start", "max_error")
_PARAM_KWARGS = {  # env kwargs that are frozen parameter dataclasses, given in YAML as mappings
    "reward": ("bauv_env.task", "RewardWeights"),
    "hull": ("bauv_env.params", "HullParams"),
    "caudal": ("bauv_env.params", "CaudalFinParams"),
    "dorsal": ("bauv_env.params", "DorsalFinParams"),
    "current_params": ("bauv_env.params", "CurrentParams"),
}


@dataclass
class TrainConfig:
    """One PPO training run (the fields are ``train.py train``'s options)."""

    env_id: str = "BAUV-Lemniscate-v0"
    """Registered BAUV env id; selects the entry of the hyperparameter file."""
    total_timesteps: int | None = None
    """Env steps to train for, over all envs; None: the hyperparameter file's value."""
    seed: int = 0
    """Seeds PPO (torch, numpy, random) and the training envs (env i gets seed + i)."""
    n_envs: int | None = None
    """Parallel training envs; None: the hyperparameter file's value."""
    out: str | os.PathLike = "runs/ppo"
    """Output folder (model.zip, vecnormalize.pkl, config.json, curve.csv, best/, checkpoint/,
    tb/)."""
    hyperparams: str | os.PathLike | dict | None = None
    """A YAML file keyed by env id replacing ``agents/hyperparams/ppo.yml``, or a dict of
    overrides merged over that file's entry for ``env_id``."""
    resume: bool = False
    """Continue from ``OUT/checkpoint`` at the step it stopped (its hyperparameters are kept)."""
    progress: bool = True
    """Show a progress bar."""
    eval_freq: int | None = None
    """Env steps between evaluations and checkpoints; None: the hyperparameter file's value."""
    torch_threads: int = 1
    """torch intra-op threads. One: the MLP is small, and on a shared 2-core machine a second
    thread stalls (measured 100x slower updates while another process is busy)."""


# -- hyperparameters -------------------------------------------------------------------------


def load_hyperparams(env_id: str, hyperparams=None) -> dict:
    """The hyperparameters for ``env_id``: an entry of a YAML file keyed by env id.

    Parameters
    ----------
    env_id : str
        The env id to look up.
    hyperparams : str, path, dict or None
        None: ``agents/hyperparams/ppo.yml``; a path: that YAML file instead; a dict: overrides
        merged over the default file's entry (``policy_kwargs``, ``normalize`` and
        ``env_kwargs`` are merged key by key).

    Raises
    ------
    ValueError
        An env id without an entry, or an unknown key (with the nearest valid one).
    """
    import yaml

    overrides = {}
    source = HYPERPARAMS_FILE
    if isinstance(hyperparams, dict):
        overrides = dict(hyperparams)
    elif hyperparams is not None:
        source = Path(hyperparams)
        if not source.is_file():
            raise FileNotFoundError(f"hyperparams file {str(source)!r} does not exist")
    try:
        table = yaml.safe_load(source.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"hyperparams file {str(source)!r} is not valid YAML: {err}") from err
    if env_id not in table:
        near = difflib.get_close_matches(env_id, [k for k in table if isinstance(k, str)], n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise ValueError(
            f"hyperparams file {str(source)!r} has no entry for env id {env_id!r}; it has "
            f"{sorted(k for k in table if k.startswith('BAUV'))}{hint}"
        )
    hp = copy.deepcopy(table[env_id])
    for key, value in overrides.items():
        if key in ("policy_kwargs", "normalize", "env_kwargs") and isinstance(value, dict):
            hp[key] = {**(hp.get(key) or {}), **value}
        else:
            hp[key] = value
    unknown = set(hp) - PPO_KEYS - RUN_KEYS
    for key in sorted(unknown):
        near = difflib.get_close_matches(key, sorted(PPO_KEYS | RUN_KEYS), n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise ValueError(f"unknown hyperparameter {key!r} for {env_id} in {str(source)!r}{hint}")
    hp.setdefault("policy", "MlpPolicy")
    hp.setdefault("vec_env", "native")
    hp.setdefault("normalize", {})
    hp.setdefault("env_kwargs", {})
    hp.setdefault("env_mix", [{}])
    hp.setdefault("eval_env_ids", [env_id])
    hp.setdefault("n_eval_seeds", 3)
    hp.setdefault("action_repeat", 1)
    if hp["vec_env"] not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {hp['vec_env']!r}")
    if not hp["env_mix"]:
        hp["env_mix"] = [{}]
    for name in ("total_timesteps", "n_envs", "eval_freq"):
        if name not in hp:
            raise ValueError(f"hyperparams for {env_id} in {str(source)!r} lack {name!r}")
    return hp


def _env_kwargs(kwargs: dict) -> dict:
    """YAML env kwargs -> env kwargs: mappings become the frozen parameter dataclasses."""
    import importlib

    out = {}
    for key, value in (kwargs or {}).items():
        if key in _PARAM_KWARGS and isinstance(value, dict):
            module, cls = _PARAM_KWARGS[key]
            value = getattr(importlib.import_module(module), cls)(**value)
        out[key] = value
    return out


def _ppo_kwargs(hp: dict) -> dict:
    """The PPO constructor's keyword arguments from ``hp`` (schedules and activations parsed)."""
    import torch
    from stable_baselines3.common.utils import LinearSchedule

    kw = {k: copy.deepcopy(v) for k, v in hp.items() if k in PPO_KEYS}
    lr = kw.get("learning_rate")
    if isinstance(lr, str):
        # RL Zoo's "lin_3e-4": linear decay to zero over the run; the policy refines its
        # precision at the end, which is what ITAE (time-weighted error) rewards.
        if not lr.startswith("lin_"):
            raise ValueError(f"learning_rate must be a number or 'lin_<number>', got {lr!r}")
        kw["learning_rate"] = LinearSchedule(float(lr[4:]), 0.0, 1.0)
    pk = kw.get("policy_kwargs")
    if pk and isinstance(pk.get("activation_fn"), str):
        names = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}
        name = pk["activation_fn"].lower()
        if name not in names:
            raise ValueError(f"policy_kwargs.activation_fn must be one of {tuple(names)}, "
                             f"got {pk['activation_fn']!r}")  # fmt: skip
        pk["activation_fn"] = names[name]
    return kw


# -- environments ----------------------------------------------------------------------------


class BAUVBatchVecEnv:
    """SB3 ``VecEnv`` over one or more native batched BAUV envs (:mod:`bauv_env.vector_env`).

    The native env steps N vehicles in one array computation (measured 16 k env-steps/s at
    N = 8 against 3 k for N single envs in a DummyVecEnv on this 2-core machine), which makes
    PPO's rollouts several times cheaper. It autoresets in gymnasium's NEXT_STEP mode, while SB3
    expects the first observation of the next episode in the step that ends one (with the last
    one in ``info["terminal_observation"]``): this adapter resets a finished sub-env at once,
    through ``reset(options={"reset_mask": ...})`` (the same draws, from the same per-env RNG,
    as a single ``BAUVEnv.reset()``), so that sub-env i follows the episodes of a single env seeded
    ``seed + i`` (``tests/test_ppo.py`` checks this against DummyVecEnv) as long as episodes end
    on a repeat boundary, as the defaults' time limits do (see ``action_repeat``).

    Parameters
    ----------
    env_id : str
        A registered BAUV id (its registry kwargs are the defaults).
    groups : list of (int, dict)
        (number of envs, env kwargs) per group; e.g. half the envs with a current, half without.
    action_repeat : int
        Control steps each action is held for; the reward is the sum over them (see
        :class:`ActionRepeat`). An episode that ends inside a repeat is reset at once and the
        rest of the repeat runs on the new episode with the held action (fewer than
        ``action_repeat`` control steps from its start; the DummyVecEnv path instead starts
        the new episode with the next action). With episodes a whole number of repeats long,
        as the defaults are, this happens only after a failure.

    Built by :func:`make_train_env`; a subclass of SB3's VecEnv made on first use so that this
    module imports without SB3.
    """

    def __new__(cls, *args, **kwargs):
        return _batch_vec_env_class()(*args, **kwargs)


_BATCH_CLASS = None


def _batch_vec_env_class():
    global _BATCH_CLASS
    if _BATCH_CLASS is not None:
        return _BATCH_CLASS
    from stable_baselines3.common.vec_env import VecEnv

    from bauv_env.vector_env import BAUVVectorEnv

    class _BAUVBatchVecEnv(VecEnv):
        __doc__ = BAUVBatchVecEnv.__doc__

        def __init__(self, env_id: str, groups, action_repeat: int = 1):
            defaults = bauv_env.ENV_IDS[env_id]
            self.action_repeat = _check_repeat(action_repeat)
            self.groups = []
            for n, kwargs in groups:
                kw = {**defaults, **kwargs}
                steps = bauv_env.episode_steps(**kw)
                self.groups.append(BAUVVectorEnv(num_envs=int(n), max_episode_steps=steps, **kw))
            first = self.groups[0]
            for g in self.groups[1:]:
                if g.single_observation_space.shape != first.single_observation_space.shape:
                    raise ValueError("env_mix groups must share one observation layout, got "
                                     f"{[g.layout.size for g in self.groups]} entries")  # fmt: skip
            self.render_mode = None
            self._sizes = [g.num_envs for g in self.groups]
            self._offsets = np.cumsum([0] + self._sizes)
            super().__init__(sum(self._sizes), first.single_observation_space,
                             first.single_action_space)  # fmt: skip
            self.layout = first.layout
            self._actions = None

        def reset(self):
            obs = []
            for g, start in zip(self.groups, self._offsets, strict=False):
                seeds = self._seeds[start : start + g.num_envs]
                seed = None if seeds[0] is None else [int(s) for s in seeds]
                o, _ = g.reset(seed=seed)
                obs.append(o)
            self._reset_seeds()
            self._reset_options()
            return np.concatenate(obs).astype(np.float32)

        def step_async(self, actions):
            self._actions = np.asarray(actions)

        def _step_group(self, g, a):
            n = g.num_envs
            total = np.zeros(n)
            done = np.zeros(n, dtype=bool)
            infos = [{} for _ in range(n)]
            for _ in range(self.action_repeat):
                o, r, term, trunc, _ = g.step(a)
                live = ~done
                total[live] += r[live]
                ended = (term | trunc) & live
                if ended.any():
                    for i in np.flatnonzero(ended):
                        infos[i]["terminal_observation"] = o[i].astype(np.float32)
                        infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                    # SB3 semantics: reset now (BAUVVectorEnv would reset on its next step);
                    # the observation returned is then that of the new episode.
                    o, _ = g.reset(options={"reset_mask": ended})
                done |= ended
            return o, total, done, infos

        def step_wait(self):
            obs, rewards, dones, infos = [], [], [], []
            for g, start in zip(self.groups, self._offsets, strict=False):
                o, r, d, info = self._step_group(g, self._actions[start : start + g.num_envs])
                obs.append(o)
                rewards.append(r)
                dones.append(d)
                infos.extend(info)
            return (np.concatenate(obs).astype(np.float32),
                    np.concatenate(rewards).astype(np.float32), np.concatenate(dones),
                    infos)  # fmt: skip

        def close(self):
            for g in self.groups:
                g.close()

        def get_attr(self, attr_name, indices=None):
            idx = self._get_indices(indices)
            if attr_name == "render_mode":
                return [None for _ in idx]
            return [getattr(self._group_of(i), attr_name) for i in idx]

        def set_attr(self, attr_name, value, indices=None):
            for i in self._get_indices(indices):
                setattr(self._group_of(i), attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [getattr(self._group_of(i), method_name)(*args, **kwargs)
                    for i in self._get_indices(indices)]  # fmt: skip

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

        def _group_of(self, i):
            return self.groups[int(np.searchsorted(self._offsets, i, side="right")) - 1]

    _BATCH_CLASS = _BAUVBatchVecEnv
    return _BATCH_CLASS


def _check_repeat(action_repeat) -> int:
    if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)):
        raise TypeError(f"action_repeat must be an int, got {action_repeat!r}")
    if action_repeat < 1:
        raise ValueError(f"action_repeat must be >= 1, got {action_repeat!r}")
    return int(action_repeat)


def _action_repeat_wrapper():
    import gymnasium as gym

    class ActionRepeat(gym.Wrapper):
        """Hold each action for ``k`` control steps; the reward is their sum.

        The policy then decides at dt * k (0.2 s with the defaults): the vehicle's dynamics are
        slow (time constants of seconds against dt = 0.05 s), and at 20 Hz the effect of one
        action on the return drowns in the noise of the others (measured: no learning in 1.5 M
        steps at k = 1, ITAE below the PID's in under 1 M decisions at dt = 0.2 s). The
        episode ends at the sub-step that ends it.
        """

        def __init__(self, env, k: int):
            super().__init__(env)
            self.k = _check_repeat(k)

        def step(self, action):
            total = 0.0
            for _ in range(self.k):
                obs, reward, terminated, truncated, info = self.env.step(action)
                total += float(reward)
                if terminated or truncated:
                    break
            return obs, total, terminated, truncated, info

    return ActionRepeat


def _split(n_envs: int, n_groups: int) -> list[int]:
    if n_envs < n_groups:
        raise ValueError(f"n_envs must be >= the {n_groups} env_mix groups, got {n_envs}")
    base, extra = divmod(n_envs, n_groups)
    return [base + (g < extra) for g in range(n_groups)]


class _MakeEnv:
    """A picklable env factory (SubprocVecEnv sends it to its workers)."""

    def __init__(self, env_id: str, kwargs: dict, action_repeat: int = 1):
        self.env_id, self.kwargs, self.action_repeat = env_id, kwargs, action_repeat

    def __call__(self):
        env = bauv_env.make(self.env_id, **self.kwargs)
        return _action_repeat_wrapper()(env, self.action_repeat) if self.action_repeat > 1 else env


def make_train_env(env_id: str, n_envs: int, hp: dict):
    """The training VecEnv (before VecNormalize): ``n_envs`` envs of ``env_id``.

    The envs are split evenly over ``hp["env_mix"]`` groups, each with ``hp["env_kwargs"]``
    updated by its group's kwargs, each action held for ``hp["action_repeat"]`` control steps;
    ``hp["vec_env"]`` picks the native batched env (default),
    ``dummy`` (DummyVecEnv) or ``subproc`` (SubprocVecEnv) of ``bauv_env.make``. Wrapped in
    VecMonitor, so that episode returns are logged in raw reward units.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if env_id not in bauv_env.ENV_IDS:
        bauv_env.make(env_id)  # raises with the "did you mean"
    mix = hp["env_mix"]
    sizes = _split(int(n_envs), len(mix))
    groups = [(n, _env_kwargs({**hp["env_kwargs"], **(extra or {})}))
              for n, extra in zip(sizes, mix, strict=True)]  # fmt: skip
    k = _check_repeat(hp.get("action_repeat", 1))
    if hp["vec_env"] == "native":
        venv = BAUVBatchVecEnv(env_id, groups, action_repeat=k)
    else:
        fns = [_MakeEnv(env_id, kw, k) for n, kw in groups for _ in range(n)]
        if hp["vec_env"] == "dummy":
            venv = DummyVecEnv(fns)
        else:
            venv = SubprocVecEnv(fns, start_method="forkserver" if sys.platform != "win32"
                                 else "spawn")  # fmt: skip
    return VecMonitor(venv)


def eval_env_kwargs(hp: dict) -> dict:
    """The evaluation envs' kwargs: the training kwargs without the training randomisation."""
    return _env_kwargs({k: v for k, v in hp["env_kwargs"].items()
                        if k not in TRAINING_ONLY_ENV_KWARGS})  # fmt: skip


# -- checkpoints -----------------------------------------------------------------------------


def _model_bytes(model) -> bytes:
    buf = io.BytesIO()
    model.save(buf)
    return buf.getvalue()


def _save_policy(folder: Path, model, vecnorm) -> None:
    """model.zip + vecnormalize.pkl in ``folder``, each written atomically."""
    from .ppo import MODEL_FILE, STATS_FILE

    # statistics first: a reader that finds the new model also finds its statistics
    atomic_write_bytes(folder / STATS_FILE, pickle.dumps(vecnorm))
    atomic_write_bytes(folder / MODEL_FILE, _model_bytes(model))


def save_checkpoint(folder, model, vecnorm, extra: dict) -> Path:
    """Write a consistent checkpoint into ``folder`` and return its state file.

    The model and statistics go to step-tagged files, each written atomically, and
    ``state.json`` (written last, atomically) names them: an interruption at any point leaves
    the previous complete checkpoint readable. Older tagged files are removed afterwards.
    ``num_timesteps`` in the state counts control steps (SB3's count times the action repeat).
    """
    from .ppo import CHECKPOINT_STATE

    folder = Path(folder)
    steps = env_steps(model)
    names = {"model": f"model-{steps}.zip", "vecnormalize": f"vecnormalize-{steps}.pkl"}
    atomic_write_bytes(folder / names["vecnormalize"], pickle.dumps(vecnorm))
    atomic_write_bytes(folder / names["model"], _model_bytes(model))
    state = {**extra, **names, "num_timesteps": steps}
    path = atomic_write_text(folder / CHECKPOINT_STATE, json.dumps(state, indent=1, default=str))
    for old in list(folder.glob("model-*.zip")) + list(folder.glob("vecnormalize-*.pkl")):
        if old.name not in names.values():
            old.unlink(missing_ok=True)
    return path


# -- the training run ------------------------------------------------------------------------

CURVE_FIELDS = [
    "timesteps", "wall_time_s", "train_ep_reward", "train_ep_length", "eval_ep_reward",
    "eval_itae", "eval_iae", "eval_rmse", "eval_failed",
]  # fmt: skip


class _Run:
    """State of one training run shared by the callback and :func:`train`."""

    def __init__(self, cfg: TrainConfig, hp: dict, out: Path, wall_before: float, curve: list):
        self.cfg, self.hp, self.out = cfg, hp, out
        self.wall_before = wall_before  # s spent in earlier (resumed) parts of this run
        self.t0 = time.perf_counter()
        self.curve = curve
        self.best_itae = min((r["eval_itae"] for r in curve  # the rule that saved OUT/best
                              if r.get("eval_itae") is not None and not r.get("eval_failed")),
                             default=math.inf)  # fmt: skip
        self.stop_requested = False
        self.first_actions = None
        self.eval_seeds = [EVAL_SEED_BASE + i for i in range(int(hp["n_eval_seeds"]))]
        self.eval_env_ids = list(hp["eval_env_ids"])
        self._eval_envs = None

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self.t0

    def eval_envs(self):
        if self._eval_envs is None:
            kw = eval_env_kwargs(self.hp)
            self._eval_envs = {e: bauv_env.make(e, **kw) for e in self.eval_env_ids}
        return self._eval_envs

    def evaluate(self, model, vecnorm) -> dict:
        """Score the current policy (statistics frozen now) on the held-out seeds."""
        from .evaluation import rollout, score
        from .ppo import PPOAgent

        agent = PPOAgent.from_vecnormalize(model, vecnorm)
        records, returns = [], []
        for env_id, env in self.eval_envs().items():
            for seed in self.eval_seeds:
                traj = rollout(env, agent, seed, agent_name="ppo", env_id=env_id)
                records.append(score(traj))
                returns.append(float(traj.reward.sum()))
        row = {
            "eval_ep_reward": float(np.mean(returns)),
            "eval_itae": float(np.mean([r["itae"] for r in records])),
            "eval_iae": float(np.mean([r["iae"] for r in records])),
            "eval_rmse": float(np.mean([r["rmse"] for r in records])),
            "eval_failed": int(sum(bool(r["terminated"]) for r in records)),
        }
        for env_id in self.eval_env_ids:
            row[f"itae:{env_id}"] = float(np.mean([r["itae"] for r in records
                                                   if r["env_id"] == env_id]))  # fmt: skip
        return row

    def close(self):
        for env in (self._eval_envs or {}).values():
            env.close()


def _callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class _TrainingCallback(BaseCallback):
        """Evaluates, logs the curve, keeps the best policy and checkpoints every eval_freq."""

        def __init__(self, run: _Run, eval_freq: int):
            super().__init__()
            self.run = run
            self.eval_freq = int(eval_freq)
            self.next_eval = None

        def _on_training_start(self):
            done = env_steps(self.model)
            self.next_eval = (done // self.eval_freq + 1) * self.eval_freq

        def _on_step(self) -> bool:
            if self.run.first_actions is None and "clipped_actions" in self.locals:
                self.run.first_actions = np.asarray(self.locals["clipped_actions"]).tolist()
            if env_steps(self.model) >= self.next_eval:
                self.next_eval += self.eval_freq
                evaluate_and_checkpoint(self.run, self.model, self.logger)
            return not self.run.stop_requested

    return _TrainingCallback


def env_steps(model) -> int:
    """Control steps done: SB3 counts decisions, each held for ``model.action_repeat`` steps."""
    return int(model.num_timesteps) * int(getattr(model, "action_repeat", 1))


def evaluate_and_checkpoint(run: _Run, model, logger=None) -> dict:
    """One learning-curve row: evaluate, keep the best, write the curve and a checkpoint."""
    vecnorm = model.get_vec_normalize_env()
    row = {"timesteps": env_steps(model)}
    if run.curve and run.curve[-1]["timesteps"] == row["timesteps"]:
        return run.curve[-1]  # already evaluated at this step (e.g. the final one)
    eps = [ep for ep in (model.ep_info_buffer or [])]
    row["train_ep_reward"] = float(np.mean([ep["r"] for ep in eps])) if eps else None
    row["train_ep_length"] = float(np.mean([ep["l"] for ep in eps])) if eps else None
    row.update(run.evaluate(model, vecnorm))
    row["wall_time_s"] = round(run.wall(), 2)
    run.curve.append(row)
    if logger is not None:
        for key in ("eval_itae", "eval_iae", "eval_rmse"):
            logger.record(f"eval/{key[5:]}", row[key])
    if row["eval_itae"] < run.best_itae and not row["eval_failed"]:
        run.best_itae = row["eval_itae"]
        _save_policy(run.out / "best", model, vecnorm)
        atomic_write_text(run.out / "best" / "best.json", json.dumps(row, indent=1))
    _write_curve(run.out / "curve.csv", run.curve)
    save_checkpoint(run.out / "checkpoint", model, vecnorm, _state(run))
    return row


def _state(run: _Run) -> dict:
    return {
        "env_id": run.cfg.env_id,
        "seed": run.cfg.seed,
        "total_timesteps": run.hp["total_timesteps"],
        "hyperparams": run.hp,
        "wall_time_s": run.wall(),
        "first_actions": run.first_actions,
    }


def _write_curve(path: Path, curve: list[dict]) -> None:
    fields = CURVE_FIELDS + sorted({k for r in curve for k in r} - set(CURVE_FIELDS))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    for r in curve:
        writer.writerow({k: ("" if r.get(k) is None else r[k]) for k in fields})
    atomic_write_text(path, buf.getvalue())


def read_curve(path) -> list[dict]:
    """The rows of a ``curve.csv`` (numbers as floats, empty cells as None)."""
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {k: (float(v) if v not in ("", None) else None) for k, v in r.items()}
            for key in ("timesteps", "eval_failed"):  # counts, written back as they were
                if row.get(key) is not None:
                    row[key] = int(row[key])
            rows.append(row)
    return rows


class _StopOnSignal:
    """SIGTERM asks the run to stop at the next env step (then it checkpoints and returns).

    Installed only from the main thread (Python's rule for signal handlers); the previous
    handler is restored on exit.
    """

    def __init__(self, run: _Run):
        self.run, self.previous = run, None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGTERM, self._handle)
        return self

    def _handle(self, signum, frame):
        self.run.stop_requested = True

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGTERM, self.previous)
        return False


def _clear_previous_run(out: Path) -> None:
    """A fresh run in a used folder: drop the old run's policies, so none is taken for this one."""
    import shutil

    from .ppo import MODEL_FILE, STATS_FILE

    for name in (MODEL_FILE, STATS_FILE, "curve.csv"):
        (out / name).unlink(missing_ok=True)
    for name in ("best", "checkpoint"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)


def train_env_seed(seed: int) -> int:
    """The first training env's first seed (env i gets this + i), far from evaluation seeds."""
    return TRAIN_SEED_BASE + 1000 * int(seed)


def train(cfg: TrainConfig) -> dict:
    """Train PPO on ``cfg.env_id`` and write the run to ``cfg.out`` (see the module docstring).

    Returns
    -------
    dict
        ``out``, ``model``, ``vecnormalize``, ``config``, ``curve_csv``, ``best``,
        ``checkpoint`` (paths), ``num_timesteps`` (steps done in total), ``timesteps_this_run``,
        ``wall_time_s`` (this call), ``total_wall_time_s`` (all parts of a resumed run),
        ``steps_per_s`` (this call, evaluations included), ``interrupted`` (Ctrl-C or SIGTERM:
        only the checkpoint was written; continue with ``resume=True``), ``first_action``
        (env 0's first training action, a determinism fingerprint; every env's is in
        ``checkpoint/state.json``) and ``curve`` (the learning-curve rows).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from .ppo import _read_checkpoint_state, load_model

    torch.set_num_threads(int(cfg.torch_threads))
    out = Path(cfg.out)
    ckpt = out / "checkpoint"
    t_start = time.perf_counter()

    if cfg.resume:
        if not (ckpt / "state.json").is_file():
            raise FileNotFoundError(
                f"resume=True but {str(ckpt / 'state.json')!r} does not exist: no checkpoint to "
                f"resume in {str(out)!r} (train without --resume first)"
            )
        state = _read_checkpoint_state(ckpt)
        if state.get("env_id") != cfg.env_id:
            raise ValueError(f"checkpoint in {str(ckpt)!r} is for env id {state.get('env_id')!r}, "
                             f"got env_id={cfg.env_id!r}")  # fmt: skip
        hp = state["hyperparams"]
        seed = int(state["seed"])
        if cfg.total_timesteps is not None:
            hp["total_timesteps"] = int(cfg.total_timesteps)
        if cfg.eval_freq is not None:
            hp["eval_freq"] = int(cfg.eval_freq)
        done = int(state["num_timesteps"])
        wall_before = float(state.get("wall_time_s", 0.0))
        curve = [r for r in read_curve(out / "curve.csv") if r["timesteps"] <= done]
    else:
        overrides = cfg.hyperparams if isinstance(cfg.hyperparams, dict) else None
        hp = load_hyperparams(cfg.env_id, None if overrides else cfg.hyperparams)
        if overrides:
            hp = load_hyperparams(cfg.env_id, overrides)
        for name in ("total_timesteps", "n_envs", "eval_freq"):
            if getattr(cfg, name) is not None:
                hp[name] = getattr(cfg, name)
        seed = int(cfg.seed)
        done, wall_before, curve = 0, 0.0, []
    for name in ("total_timesteps", "n_envs", "eval_freq"):
        value = hp[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive int, got {value!r}")
    out.mkdir(parents=True, exist_ok=True)
    if not cfg.resume:
        _clear_previous_run(out)

    run = _Run(cfg, hp, out, wall_before, curve)
    venv = make_train_env(cfg.env_id, hp["n_envs"], hp)
    try:
        if cfg.resume:
            with open(ckpt / state["vecnormalize"], "rb") as f:
                vecnorm = pickle.load(f)
            vecnorm.set_venv(venv)
            model = load_model(ckpt / state["model"], env=vecnorm,
                               tensorboard_log=str(out / "tb"))  # fmt: skip
            run.first_actions = state.get("first_actions")
            # new draws for the resumed part (the env RNG states are not checkpointed), still
            # a function of (seed, step) only
            model.set_random_seed(seed + done)
            model.env.seed(train_env_seed(seed) + done)
        else:
            norm = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0,
                    **hp["normalize"]}  # fmt: skip
            norm.setdefault("gamma", hp.get("gamma", 0.99))
            vecnorm = VecNormalize(venv, **norm)
            model = PPO(hp["policy"], vecnorm, seed=seed, device="cpu", verbose=0,
                        tensorboard_log=str(out / "tb"), **_ppo_kwargs(hp))  # fmt: skip
            # saved in model.zip with the weights: the agent that loads it holds its actions
            model.action_repeat = int(hp["action_repeat"])
            model.env.seed(train_env_seed(seed))  # PPO seeded them seed + i: move off eval seeds
        atomic_write_text(out / "config.json", json.dumps(
            manifest({"train_config": dataclasses.asdict(cfg) | {"out": str(cfg.out)},
                      "hyperparams": hp, "seed": seed, "eval_seeds": run.eval_seeds,
                      "eval_env_ids": run.eval_env_ids,
                      "eval_env_kwargs": {k: repr(v) for k, v in eval_env_kwargs(hp).items()}}),
            indent=1, default=str))  # fmt: skip

        remaining = int(hp["total_timesteps"]) - env_steps(model)
        interrupted = False
        if remaining > 0:
            callback = _callback_class()(run, hp["eval_freq"])
            decisions = -(-remaining // int(hp["action_repeat"]))
            with _StopOnSignal(run):
                try:
                    model.learn(decisions, callback=callback, reset_num_timesteps=not cfg.resume,
                                progress_bar=cfg.progress, tb_log_name="PPO")  # fmt: skip
                except KeyboardInterrupt:
                    run.stop_requested = True
            interrupted = run.stop_requested
        if interrupted:
            save_checkpoint(ckpt, model, vecnorm, _state(run))
            print(f"training interrupted at {env_steps(model)} steps; checkpoint in "
                  f"{ckpt}; continue with --resume", file=sys.stderr)  # fmt: skip
        else:
            evaluate_and_checkpoint(run, model)
            _save_policy(out, model, vecnorm)
    finally:
        run.close()
        venv.close()

    from .ppo import MODEL_FILE, STATS_FILE

    wall = time.perf_counter() - t_start
    steps_run = env_steps(model) - done
    return {
        "out": str(out),
        "model": str(out / MODEL_FILE),
        "vecnormalize": str(out / STATS_FILE),
        "config": str(out / "config.json"),
        "curve_csv": str(out / "curve.csv"),
        "best": str(out / "best"),
        "checkpoint": str(ckpt),
        "num_timesteps": env_steps(model),
        "timesteps_this_run": steps_run,
        "wall_time_s": round(wall, 2),
        "total_wall_time_s": round(run.wall(), 2),
        "steps_per_s": round(steps_run / wall, 1) if wall > 0 else None,
        "interrupted": interrupted,
        "first_action": None if run.first_actions is None else run.first_actions[0],
        "curve": run.curve,
    }


# -- the comparison experiment ---------------------------------------------------------------


def _available_classical() -> list[str]:
    """The classical agents that exist in the registry (agents.classical may be partial)."""
    from . import base

    try:
        names = base.agent_names()
    except ImportError:  # agents.classical not written yet: register ppo alone
        from . import ppo  # noqa: F401

        names = tuple(base._REGISTRY)
    return [a for a in CLASSICAL_AGENTS if a in names]


def _itae_table(records, agents, env_ids) -> tuple[str, dict]:
    means = {}
    for r in records:
        means.setdefault((r["agent"], r["env_id"]), []).append(r["itae"])
    means = {k: float(np.mean(v)) for k, v in means.items()}
    lines = ["| agent | " + " | ".join(env_ids) + " |", "|---" * (len(env_ids) + 1) + "|"]
    for a in agents:
        cells = [f"{means[(a, e)]:.4g}" if (a, e) in means else "—" for e in env_ids]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines), means


def _plot_curve(path: Path, curve: list[dict], baselines: dict) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    steps = np.array([r["timesteps"] for r in curve], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    itae_keys = sorted(k for k in (curve[0] if curve else {}) if k.startswith("itae:"))
    colors = {}  # one colour per env: PPO's curve and the baseline's line on it
    for key in itae_keys or ["eval_itae"]:
        env_id = key[5:] or "all"
        colors[env_id] = f"C{len(colors)}"
        axes[0].plot(steps, [r[key] for r in curve], "o-", ms=3, color=colors[env_id],
                     label=f"PPO {env_id} (seeds {EVAL_SEED_BASE}+)")  # fmt: skip
    for (agent, env_id), value in baselines.items():
        colors.setdefault(env_id, f"C{len(colors)}")
        axes[0].axhline(value, ls="--", lw=1, color=colors[env_id],
                        label=f"{agent} {env_id} (evaluation seeds)")  # fmt: skip
    axes[0].set_yscale("log")
    axes[0].set_xlabel("env steps")
    axes[0].set_ylabel("ITAE (m s²)")
    axes[0].legend(fontsize=7)
    reward = [(s, r["train_ep_reward"]) for s, r in zip(steps, curve, strict=True)
              if r.get("train_ep_reward") is not None]  # fmt: skip
    if reward:
        axes[1].plot(*zip(*reward, strict=True), "o-", ms=3)
    axes[1].set_xlabel("env steps")
    axes[1].set_ylabel("training episode return")
    fig.suptitle("PPO learning curve")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def compare(out="runs/compare", total_timesteps: int | None = None, seeds=range(10),
            n_envs: int | None = None, train_seed: int = 0, progress: bool = True,
            resume: bool = False) -> str:  # fmt: skip
    """Train PPO on BAUV-Lemniscate-v0, then score it with the classical agents; a report.

    Parameters
    ----------
    out : path
        Output folder: ``ppo/`` (the training run), ``evaluate/`` (metrics, plots, summary),
        ``learning_curve.png`` and ``report.md``.
    total_timesteps, n_envs : int or None
        Training budget and envs; None: the hyperparameter file's values (the default budget,
        measured to fit, with the evaluation, in 20 minutes on a 2-core machine).
    seeds : iterable of int
        Evaluation seeds (the same for every agent: common random numbers).
    train_seed : int
        The training seed.
    progress : bool
        Progress bars.
    resume : bool
        Continue an interrupted training run in ``out/ppo`` (a finished one is reused).

    Returns
    -------
    str
        The report (Markdown), also written to ``out/report.md``.
    """
    from .cli import run_evaluate
    from .ppo import MODEL_FILE

    out = Path(out)
    seeds = [int(s) for s in seeds]
    ppo_dir = out / "ppo"
    t0 = time.perf_counter()
    result = train(TrainConfig(env_id="BAUV-Lemniscate-v0", total_timesteps=total_timesteps,
                               seed=train_seed, n_envs=n_envs, out=ppo_dir,
                               resume=resume and (ppo_dir / "checkpoint").exists(),
                               progress=progress))  # fmt: skip
    if result["interrupted"] or not (ppo_dir / MODEL_FILE).is_file():
        return (f"training interrupted at {result['num_timesteps']} steps; rerun "
                f"`train.py compare --out {out} --resume` to continue")  # fmt: skip
    t_train = time.perf_counter() - t0
    classical = _available_classical()
    agents = [*classical, f"ppo={ppo_dir}"]
    records, summary = run_evaluate(list(COMPARE_ENV_IDS), agents, seeds, out / "evaluate",
                                    progress=progress, plots=True)  # fmt: skip
    t_eval = time.perf_counter() - t0 - t_train
    names = [*classical, "ppo"]
    table, means = _itae_table(records, names, list(COMPARE_ENV_IDS))
    baselines = {("pid", e): means[("pid", e)] for e in LEMNISCATE_IDS if ("pid", e) in means}
    _plot_curve(out / "learning_curve.png", result["curve"], baselines)

    verdicts = []
    for env_id in LEMNISCATE_IDS:
        p, q = means.get(("ppo", env_id)), means.get(("pid", env_id))
        if q is None:
            verdicts.append(f"{env_id}: no pid agent to compare with (PPO ITAE {p:.4g})")
        else:
            word = "beat" if p < q else "did not beat"
            verdicts.append(f"{env_id}: PPO {word} PID on ITAE ({p:.4g} vs {q:.4g} m s², "
                            f"mean over {len(seeds)} seeds)")  # fmt: skip
    lines = [
        "# PPO against the classical agents",
        "",
        f"PPO trained on BAUV-Lemniscate-v0 for {result['num_timesteps']} env steps "
        f"(seed {train_seed}) in {result['total_wall_time_s']:.0f} s "
        f"({result['total_wall_time_s'] / 60:.1f} min, {result['steps_per_s'] or 0:.0f} "
        f"steps/s this call); evaluation of {len(agents)} agents x {len(COMPARE_ENV_IDS)} envs "
        f"x {len(seeds)} seeds took {t_eval:.0f} s. Evaluation seeds {seeds}; training never "
        f"saw them (its envs start from seeds {train_env_seed(train_seed)}+, its learning "
        f"curve uses {EVAL_SEED_BASE}+).",
        "",
        "## Verdict (ITAE, lower is better)",
        "",
        *[f"- {v}" for v in verdicts],
        "",
        "## ITAE (m s²), mean over seeds",
        "",
        table,
        "",
        "## Evaluation summary",
        "",
        summary,
        "",
        "## Files",
        "",
        "- learning curve: `learning_curve.png`, `ppo/curve.csv`; model: `ppo/` "
        "(hyperparameters in `ppo/config.json`); metrics and plots: "
        "`evaluate/`",
    ]
    text = "\n".join(lines) + "\n"
    atomic_write_text(out / "report.md", text)
    return text
