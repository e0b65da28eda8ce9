"""Residual RL: a learned correction added to a classical agent's action.

The action the fins receive is

    a = clip(a_base + authority * clip(a_res, -1, 1), -1, 1)

where ``a_base`` is a registered classical agent's normalised action on the same observation
(the inverse-dynamics feedforward + PID by default) and ``a_res`` the policy's output
(:func:`residual_action`, the one place this sum is written). ``authority`` is the fraction of
each channel's capacity the policy may add or remove: 0.05 by default (2-3.5 N), so the policy
can correct the base agent by a twentieth of the fins' force but never take the vehicle over
from it. The residual policy is a PPO whose output layer starts at zero (weights and bias), so
the untrained residual's deterministic action is exactly 0 and the agent is its base, bit for
bit (tests/test_residual.py); exploration noise around that zero is what training starts from
(the approach of residual policy learning, Silver et al. 2018, and Johannink et al., ICRA 2019;
on an underwater vehicle, Chaffre et al., IJRR 2024).

Where the base agent runs:

* in training, inside the training envs, every control step (also between the policy's
  decisions when it holds its action for ``action_repeat`` steps): batched over the native
  vector env's sub-envs (:class:`ResidualBase`, used by
  :class:`agents.train_env.BAUVBatchVecEnv`), or per env (:class:`ResidualAction`, a gymnasium
  wrapper, for the DummyVecEnv and SubprocVecEnv paths and for RL Baselines3 Zoo's
  ``env_wrapper``). The policy then learns on the closed loop it will be evaluated in;
* in evaluation, in :class:`ResidualAgent`, which holds the PPO policy (with its frozen
  statistics and action repeat) and a fresh base agent: the same observation, the same sum.

A residual run's folder is a PPO folder whose policy description also names the base agent
and the authority (``residual`` in ``bauv-policy.json``, :mod:`agents.policy_files`); it loads
as ``residual-ppo=PATH`` (:func:`build_residual_ppo`), never as a plain ``ppo`` (whose actions
would be the residual alone).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from bauv_env.validation import real

from .base import unwrap
from .registry import agent_names, agent_spec, make_agent

__all__ = [
    "DEFAULT_BASE",
    "DEFAULT_AUTHORITY",
    "residual_action",
    "check_residual",
    "residual_overrides",
    "merge_entries",
    "ResidualBase",
    "ResidualAction",
    "ResidualAgent",
    "build_residual_ppo",
]

DEFAULT_BASE = "ff-inverse-dynamics"
"""The base agent a residual run corrects unless told otherwise: the strongest classical
agent on the figure-eight (README, Results)."""
DEFAULT_AUTHORITY = 0.05
"""Fraction of each channel's capacity the residual may add: 2-3.5 N of the fins' 40-70 N,
room to correct the base agent on the path, too little for any residual, however bad, to
overrule the base agent's feedback. The pilot runs that chose the residual's settings
(docs/learned.md §2) changed the authority together with other settings: none isolates it."""

HYPERPARAMS_FILE = Path(__file__).with_name("hyperparams") / "residual-ppo.yml"
"""What a residual run changes in ppo.yml's entry (:func:`residual_overrides`)."""


def residual_action(base, residual, authority: float) -> np.ndarray:
    """The fins' normalised action: ``clip(base + authority * clip(residual, -1, 1), -1, 1)``,
    float32 (the env's action dtype), row by row for batches."""
    base = np.asarray(base, dtype=np.float64)
    res = np.clip(np.asarray(residual, dtype=np.float64), -1.0, 1.0)
    return np.clip(base + authority * res, -1.0, 1.0).astype(np.float32)


#: The entries merged key by key (as agents.hyperparams merges overrides), not replaced.
_MAPPINGS = ("env_kwargs", "normalize", "policy_kwargs")


def merge_entries(base: dict, over: dict | None) -> dict:
    """``base`` with ``over`` on top, the mapping entries (``env_kwargs``, ``normalize``,
    ``policy_kwargs``) merged key by key rather than replaced."""
    over = over or {}
    merged = {**base, **over}
    for key in _MAPPINGS:
        if isinstance(base.get(key), dict) and isinstance(over.get(key), dict):
            merged[key] = {**base[key], **over[key]}
    return merged


def residual_overrides(over: dict | None = None) -> dict:
    """The overrides of ppo.yml's entry a residual run trains with (``residual-ppo.yml``), with
    ``over`` on top; the mapping entries (``env_kwargs``, ...) are merged key by key, so that
    ``over={"env_kwargs": {"max_error": 5.0}}`` keeps the residual's reward."""
    import yaml

    with open(HYPERPARAMS_FILE, encoding="utf-8") as f:
        overrides = yaml.safe_load(f)
    if not isinstance(overrides, dict):
        raise ValueError(f"{HYPERPARAMS_FILE}: expected a mapping of overrides, got {overrides!r}")
    return merge_entries(overrides, over)


def check_residual(spec) -> dict:
    """``{"base": NAME, "authority": A}`` checked: a registered classical agent and
    0 < A <= 1; a ValueError names the field, the value and what was expected."""
    if not isinstance(spec, dict) or not set(spec) <= {"base", "authority"}:
        raise ValueError(
            f"residual must be a mapping of base (a classical agent) and authority (0 < a <= 1), "
            f"got {spec!r}"
        )
    base = spec.get("base", DEFAULT_BASE)
    classical = agent_names("classical")
    if not isinstance(base, str) or base not in classical:
        if isinstance(base, str):
            agent_spec(base)  # an unknown name: the registry's error, with "did you mean"
        raise ValueError(
            f"residual base must be a classical agent, one of {list(classical)}, got {base!r}"
        )
    authority = real(
        "residual authority",
        spec.get("authority", DEFAULT_AUTHORITY),
        positive=True,
        high=1.0,
        why="a fraction of each channel's capacity",
    )
    return {"base": base, "authority": authority}


class ResidualBase:
    """The base agent of a batched training env: ``action(residual)`` gives the fins' action
    for the policy's (held) residual on the env's present observation.

    One instance per native vector env (its sub-envs are the base agent's batch rows). The
    env tells it each new observation (:meth:`observe`) and which rows restarted their
    episode (:meth:`restart`), so that the base agent's controller state (PID integrals,
    filters) follows each sub-env's episodes as :class:`ResidualAgent`'s does in evaluation.
    """

    def __init__(self, venv, spec: dict):
        spec = check_residual(spec)
        self.name, self.authority = spec["base"], spec["authority"]
        self.agent = make_agent(self.name, venv)
        self._obs = None
        self._starts = np.ones(venv.num_envs, dtype=bool)

    def observe(self, obs) -> None:
        self._obs = np.asarray(obs)

    def restart(self, mask=None) -> None:
        """Rows whose next step starts an episode: all (None) or those ``mask`` marks."""
        if mask is None:
            self._starts[:] = True
        else:
            self._starts |= np.asarray(mask, dtype=bool)

    def action(self, residual) -> np.ndarray:
        base, _ = self.agent.predict(self._obs, episode_start=self._starts)
        self._starts[:] = False
        return residual_action(base, residual, self.authority)


class ResidualAction(gym.Wrapper):
    """One BAUV env whose action is the residual: the base agent runs inside the wrapper,
    every step, on the observation the wrapper last returned.

    ``gym.make("BAUV-Lemniscate-v0")`` wrapped as ``ResidualAction(env, base="ff-inverse-
    dynamics", authority=0.05)`` is the training env of one sub-env of a residual run, and
    ``action = 0`` steps it exactly as the base agent would (tested).
    """

    def __init__(self, env, base: str = DEFAULT_BASE, authority: float = DEFAULT_AUTHORITY):
        super().__init__(env)
        spec = check_residual({"base": base, "authority": authority})
        self.base_name, self.authority = spec["base"], spec["authority"]
        self.base = make_agent(self.base_name, unwrap(env))
        self._obs = None
        self._start = True

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._obs, self._start = obs, True
        self.base.reset()
        return obs, info

    def step(self, action):
        start = np.array([self._start])
        base, _ = self.base.predict(self._obs, episode_start=start)
        self._start = False
        obs, reward, terminated, truncated, info = self.env.step(
            residual_action(base, action, self.authority)
        )
        self._obs = obs
        return obs, reward, terminated, truncated, info


class ResidualAgent:
    """A residual policy and its base agent as one agent: ``predict`` gives
    :func:`residual_action` of the two on the same observation.

    Batched like its parts (:mod:`agents.base`): each row's action as that row alone, one
    base controller state per row, restarted where ``episode_start`` is true.
    """

    batched = True

    def __init__(self, base_agent, policy_agent, authority: float, *, base_name: str = "base"):
        self.base = base_agent
        self.policy = policy_agent
        self.authority = float(authority)
        self.base_name = base_name
        self.action_space = policy_agent.action_space
        self.path = getattr(policy_agent, "path", None)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        base, _ = self.base.predict(observation, episode_start=episode_start)
        res, state = self.policy.predict(
            observation, state, episode_start=episode_start, deterministic=deterministic
        )
        return residual_action(base, res, self.authority), state

    def reset(self) -> None:
        self.base.reset()
        self.policy.reset()

    def __repr__(self) -> str:
        return (
            f"ResidualAgent(base={self.base_name!r}, authority={self.authority}, "
            f"policy={self.policy!r})"
        )


def build_residual_ppo(env, path=None, allow_pickle: bool = False, **options) -> ResidualAgent:
    """Load the residual run in ``path`` (``train.py train --agent residual-ppo --out PATH``):
    its PPO policy (as :func:`agents.ppo.build_ppo` loads it) and a new base agent for ``env``,
    the one its policy description names, with its authority."""
    from .ppo import build_ppo

    policy = build_ppo(env, path, allow_pickle=allow_pickle, _residual_ok=True, **options)
    spec = getattr(policy.model, "residual", None)
    if spec is None:
        raise ValueError(
            f"{str(policy.path)!r} is a plain PPO policy (its description names no residual "
            "base agent): load it as ppo=PATH"
        )
    spec = check_residual(spec)
    base = make_agent(spec["base"], env)
    return ResidualAgent(base, policy, spec["authority"], base_name=spec["base"])
