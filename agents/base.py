"""The agent protocol and the registry every agent is built from.

An agent is any object with ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (action, state)`` and ``reset()``: the same signature as
stable-baselines3's policies, so ``stable_baselines3.common.evaluation.evaluate_policy`` scores a
classical agent and :func:`agents.evaluation.rollout` scores a PPO model, through one loop.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Agent", "register_agent", "make_agent", "agent_names", "unwrap"]


@runtime_checkable
class Agent(Protocol):
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...

    def reset(self) -> None: ...


_REGISTRY: dict[str, Callable[..., Agent]] = {}


def register_agent(name: str):
    """Decorator: register ``builder(env, **options) -> Agent`` under ``name``."""

    def wrap(builder):
        _REGISTRY[name] = builder
        return builder

    return wrap


def _load_builtin():
    # Imported here so that `import agents` stays light (torch only when "ppo" is built).
    from . import (
        classical,  # noqa: F401
        ppo,  # noqa: F401
    )


def agent_names() -> tuple[str, ...]:
    _load_builtin()
    return tuple(_REGISTRY)


def make_agent(name: str, env, **options) -> Agent:
    """Build the agent called ``name`` for ``env`` (a BAUV env, wrapped or not).

    Classical agents take their nominal model from ``options`` (``nominal=HullParams(...)``),
    never from the env's true plant parameters; they read only the env's interface (its
    observation layout, dt and capacities).
    """
    _load_builtin()
    if name not in _REGISTRY:
        near = difflib.get_close_matches(str(name), _REGISTRY, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise ValueError(f"agent must be one of {tuple(_REGISTRY)}, got {name!r}{hint}")
    return _REGISTRY[name](env, **options)


def unwrap(env):
    """The BAUV env under any gymnasium wrappers (it carries ``layout`` and ``config``)."""
    base = getattr(env, "unwrapped", env)
    if not hasattr(base, "layout") or not hasattr(base, "config"):
        raise TypeError(f"expected a BAUV env (bauv_env.env.BAUVEnv), got {type(base).__name__}")
    return base
