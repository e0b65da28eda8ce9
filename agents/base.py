"""The agent protocol, and the env an agent reads.

An agent is any object with ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (action, state)`` and ``reset()``: the same signature as
stable-baselines3's policies, so ``stable_baselines3.common.evaluation.evaluate_policy`` scores a
classical agent and :func:`agents.evaluation.rollout` scores a PPO model, through one loop.
An agent whose class sets ``batched = True`` (every built-in one) promises more: ``predict``
takes a batch of observations (N, obs_dim), one row per sub-env of a vector env, keeps one
state per row, restarts the rows ``episode_start`` marks, and gives each row the action, to
the bit, that it would give that row alone. :func:`agents.evaluation.evaluate` runs such an
agent on the native vector env (:func:`agents.evaluation.rollout_batch`) and any other one
episode at a time on the single env, so that an agent of your own needs no batch code.
Agents are built by name through :mod:`agents.registry`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:  # numpy only for the annotations: `import agents` loads no numpy
    import numpy as np

__all__ = ["Agent", "unwrap"]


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


def unwrap(env):
    """The BAUV env under any gymnasium wrappers (it carries ``layout`` and ``config``)."""
    base = getattr(env, "unwrapped", env)
    if not hasattr(base, "layout") or not hasattr(base, "config"):
        raise TypeError(f"expected a BAUV env (bauv_env.env.BAUVEnv), got {type(base).__name__}")
    return base
