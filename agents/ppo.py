"""The PPO agent: a trained stable-baselines3 model behind the agent protocol.

A training run (:func:`agents.training.train`) writes a folder (its layout and file format are
:mod:`agents.checkpoints`'s)::

    OUT/policy.json        the manifest: the two files below with their SHA-256
    OUT/model.zip          the SB3 PPO model (policy weights, spaces, hyperparameters) with
                           the policy's JSON description
    OUT/vecnormalize.json  the VecNormalize observation statistics it was trained with
    OUT/config.json        the training configuration and manifest

``make_agent("ppo", env, path=OUT)`` loads the model and the statistics together, checked
against the manifest, and freezes the statistics: the policy only ever sees observations
normalised the way it was trained (CleanRL's issues #425 and #532 are what happens when an
evaluation uses fresh statistics). ``path`` may also be the model ``.zip`` itself (its folder's
manifest must name it), ``OUT/best`` (the best model on the held-out evaluation seeds) or
``OUT/checkpoint``. Nothing is unpickled: the policy is rebuilt from the description and its
weights (:mod:`agents.policy_files`). A folder of the format before (``vecnormalize.pkl``)
loads only with ``allow_pickle=True`` (``--allow-pickle``): unpickling runs any code a file
holds.

This module loads torch and stable-baselines3 (through :mod:`agents.checkpoints`); the
registry imports it only when a "ppo" agent is built, so that ``import agents`` stays light.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from .checkpoints import load_policy
from .policy_forward import ExactMLP

__all__ = ["PPOAgent", "build_ppo"]


class PPOAgent:
    """A PPO policy with frozen observation normalisation.

    Parameters
    ----------
    model : stable_baselines3.PPO
        The trained model; only its policy is used.
    obs_rms : stable_baselines3.common.running_mean_std.RunningMeanStd or None
        Observation statistics (mean, var) the policy was trained with; ``None`` when training
        did not normalise observations. A deep copy is kept, so that a training run that keeps
        updating its own statistics cannot move them under a running evaluation.
    clip_obs : float
        Normalised observations are clipped to [-clip_obs, clip_obs], as VecNormalize does.
    epsilon : float
        Added to the variance before the square root, as VecNormalize does.
    path : str or None
        Where the model came from (for messages and ``repr``).

    Notes
    -----
    Deterministic actions have the same bits for an observation alone and in any batch (a
    vector env's rows), so a batched evaluation reproduces the one-env one: the policy's mean
    action is evaluated by :class:`agents.policy_forward.ExactMLP` (each layer's output
    correctly rounded from its exact value; SB3's torch products give a row of a batch other
    last bits than the row alone). It is SB3's ``predict`` to within a float32 rounding per
    layer. The weights are read when the agent is built (as the statistics are frozen then).
    A policy that ExactMLP cannot evaluate (an activation other than tanh or ReLU, a squashed
    or state-dependent distribution, another features extractor) is evaluated by SB3's
    ``predict`` one row at a time, which keeps that property at a row's cost each.
    ``deterministic=False`` samples through SB3's ``predict`` (no such property).

    A model trained with ``action_repeat`` = k (saved in its .zip) decided every k control
    steps; the agent does the same: it queries the policy on the first step of an episode
    (``reset()``, or ``episode_start`` true) and every k steps after, and holds the action in
    between. That is a slower controller than one that acts every step, never a faster one.
    """

    batched = True  # predict takes a batch, each row's action as alone (agents.base)

    def __init__(
        self,
        model,
        obs_rms=None,
        *,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        path: str | None = None,
    ):
        self.model = model
        self.action_space = model.action_space
        self.observation_space = model.observation_space
        self.path = path
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.action_repeat = int(getattr(model, "action_repeat", 1) or 1)
        self._held = None  # (n, action) held since the last decision, per observation row
        self._age = None  # (n,) control steps since that decision
        self._mlp = _exact_mlp(model.policy)  # None: SB3's predict, row by row
        if obs_rms is None:
            self._mean = self._std = None
        else:
            obs_rms = copy.deepcopy(obs_rms)
            self._mean = np.asarray(obs_rms.mean, dtype=np.float64)
            self._std = np.sqrt(np.asarray(obs_rms.var, dtype=np.float64) + self.epsilon)

    @classmethod
    def from_vecnormalize(cls, model, vecnormalize=None, *, path: str | None = None) -> PPOAgent:
        """The agent of an in-memory model and its (VecNormalize) statistics, frozen now."""
        if vecnormalize is None or not getattr(vecnormalize, "norm_obs", False):
            return cls(model, None, path=path)
        return cls(
            model,
            vecnormalize.obs_rms,
            clip_obs=vecnormalize.clip_obs,
            epsilon=vecnormalize.epsilon,
            path=path,
        )

    def normalize(self, observation) -> np.ndarray:
        """The observation (one, or a batch along axis 0) as the policy saw it in training."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._mean is None:
            return obs.astype(np.float32)
        # the same formula and float path as VecNormalize.normalize_obs
        return np.clip((obs - self._mean) / self._std, -self.clip_obs, self.clip_obs).astype(
            np.float32
        )

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for a raw (unnormalised) observation, inside the action space.

        ``observation`` is one observation of shape (n,) or a batch (n_envs, n), as
        ``stable_baselines3.common.evaluation.evaluate_policy`` passes; the action has the
        matching shape. ``state`` is returned as given: the policy is an MLP, and the held
        action of an ``action_repeat`` model is kept by the agent (restarted by ``reset()`` or
        ``episode_start``), so callers that do not pass state back get the same actions.
        """
        obs = np.asarray(observation)
        n = self.observation_space.shape[0]
        if obs.shape[-1:] != (n,) or obs.ndim > 2:
            raise ValueError(
                f"observation must have shape ({n},) or (n_envs, {n}) for the PPO model "
                f"{self.path or ''}, got {obs.shape}"
            )
        if self.action_repeat == 1:
            return self._act(obs, deterministic), state
        rows = obs.reshape(-1, n)
        if self._held is None or len(self._held) != len(rows):
            self._held = np.zeros((len(rows),) + self.action_space.shape, self.action_space.dtype)
            self._age = np.zeros(len(rows), dtype=np.int64)  # 0: decide now
        if episode_start is not None:
            self._age[np.asarray(episode_start, dtype=bool).reshape(-1)] = 0
        decide = self._age % self.action_repeat == 0
        if decide.any():
            self._held[decide] = self._act(rows[decide], deterministic)
        self._age += 1
        held = self._held.copy()
        return (held if obs.ndim == 2 else held[0]), state

    def _act(self, obs, deterministic):
        normalized = self.normalize(obs)
        if not deterministic:
            action, _ = self.model.predict(normalized, deterministic=False)
        elif self._mlp is not None:
            rows = normalized.reshape(-1, normalized.shape[-1])
            action = self._mlp(rows).reshape(normalized.shape[:-1] + self.action_space.shape)
        elif normalized.ndim == 1:
            action, _ = self.model.predict(normalized, deterministic=True)
        else:  # each row as it would be alone (see the class notes)
            action = np.stack(
                [self.model.predict(row, deterministic=True)[0] for row in normalized]
            )
        low, high = self.action_space.low, self.action_space.high
        return np.clip(action, low, high).astype(self.action_space.dtype)

    def reset(self) -> None:
        """Start a new episode: the next call decides (the policy itself is memoryless)."""
        self._held = self._age = None

    def __repr__(self) -> str:
        return (
            f"PPOAgent(path={self.path!r}, normalised={self._mean is not None}, "
            f"action_repeat={self.action_repeat})"
        )


def _exact_mlp(policy) -> ExactMLP | None:
    """The policy's deterministic action (the mean of its Gaussian) as an :class:`ExactMLP`,
    or None where the policy is not that: a flattened Box observation through one stack of
    Linear layers with one activation, then ``action_net``."""
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.torch_layers import FlattenExtractor

    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    extractor = getattr(policy, "pi_features_extractor", None)
    if (
        not isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution)
        or getattr(policy, "squash_output", True)
        or not isinstance(extractor, FlattenExtractor)
        or not isinstance(getattr(policy, "action_net", None), torch.nn.Linear)
        or len(getattr(policy.observation_space, "shape", ())) != 1
    ):
        return None
    modules = list(policy.mlp_extractor.policy_net)  # [Linear, activation] per hidden layer
    linears = modules[0::2] + [policy.action_net]
    activations = {names.get(type(m)) for m in modules[1::2]}
    if (
        len(modules) % 2
        or not all(type(m) is torch.nn.Linear and m.bias is not None for m in linears)
        or None in activations
        or len(activations) > 1
    ):
        return None

    def weights(m):
        return m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()

    return ExactMLP([weights(m) for m in linears], activations.pop() if activations else "tanh")


def _env_obs_size(env) -> int:
    base = getattr(env, "unwrapped", env)
    layout = getattr(base, "layout", None)
    if layout is not None:
        return int(layout.size)
    return int(env.observation_space.shape[-1])


def build_ppo(env, path=None, allow_pickle: bool = False, **options) -> PPOAgent:
    """Load the PPO agent trained into ``path`` for ``env``.

    Parameters
    ----------
    env : gymnasium.Env
        A BAUV env (wrapped or not); only its observation layout size is read, to check that
        the model was trained on the same observation layout.
    path : str or pathlib.Path
        The folder ``train.py train --out`` wrote (``policy.json`` naming ``model.zip`` and
        ``vecnormalize.json``), its ``best`` or ``checkpoint`` subfolder, or a model ``.zip``
        its folder's manifest names.
    allow_pickle : bool
        Also load the files of the format before (pickled statistics, a zip without the
        policy's description) through pickle, which runs any code they hold: only for files
        you trust. Without it they are refused (``agents.checkpoints.PickleRequired``).
    **options
        None are accepted; an unknown one raises ``TypeError`` rather than being ignored.

    Raises
    ------
    FileNotFoundError
        A missing folder, model or statistics file.
    ValueError
        A corrupted file, a pair that does not match its manifest, a pickled file without
        ``allow_pickle``, or a model whose observation size differs from the env's layout.
    """
    if options:
        raise TypeError(
            f"the ppo agent takes only path=... and allow_pickle=..., got unknown options "
            f"{sorted(options)}"
        )
    model, stats, files = load_policy(path, allow_pickle=bool(allow_pickle))
    model_path, stats_path = files.model, files.stats
    expected = _env_obs_size(env)
    got = model.observation_space.shape
    if got != (expected,):
        raise ValueError(
            f"the PPO model {str(model_path)!r} takes observations of shape {got}, but this env's "
            f"observation layout has {expected} entries: it was trained with another "
            "observation layout (n_preview / observe_current); evaluate it on an env made with "
            "the env_kwargs in its config.json"
        )
    if stats.norm_obs and np.shape(stats.obs_rms.mean) != got:
        raise ValueError(
            f"observation statistics {str(stats_path)!r} have shape "
            f"{np.shape(stats.obs_rms.mean)}, but the model {str(model_path)!r} takes {got}: "
            "the two files come from different runs"
        )
    if model.action_space.shape != env.action_space.shape:
        raise ValueError(
            f"the PPO model {str(model_path)!r} outputs actions of shape "
            f"{model.action_space.shape}, the env expects {env.action_space.shape}"
        )
    return PPOAgent.from_vecnormalize(model, stats, path=str(model_path))
