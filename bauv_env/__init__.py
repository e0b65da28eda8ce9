"""bauv_env: a Gymnasium benchmark for trajectory tracking by a biomimetic AUV.

``import bauv_env`` registers the environments::

    import gymnasium as gym
    import bauv_env

    env = gym.make("BAUV-Lemniscate-v0")                     # figure-eight, no current
    env = bauv_env.make("BAUV-Helix-v0", omega=0.1)          # keeps one period per episode
    env = gym.make("BAUV-ReferenceMix-v0")                   # a reference drawn per episode
    venv = gym.make_vec("BAUV-Lemniscate-v0", num_envs=64,
                        vectorization_mode="vector_entry_point")

The physics (params, theodorsen, fins, actuators, hull, currents, references, metrics) and the
task step (:mod:`bauv_env.step`) import no gymnasium and can be used on their own.
"""

from __future__ import annotations

import math

import gymnasium as gym

from .params import SimParams
from .references import make_reference
from .validation import choice

__all__ = ["ENV_IDS", "make", "episode_steps"]

_ENTRY = "bauv_env.env:BAUVEnv"
_VECTOR_ENTRY = "bauv_env.vector_env:BAUVVectorEnv"

# id -> default keyword arguments (references: docs/model.md §5.1; currents: docs/model.md §4.2)
ENV_IDS: dict[str, dict] = {
    "BAUV-Lemniscate-v0": {"trajectory": "lemniscate", "current": "none"},
    "BAUV-LemniscateCurrent-v0": {"trajectory": "lemniscate", "current": "gauss-markov"},
    "BAUV-Helix-v0": {"trajectory": "helix", "current": "none"},
    "BAUV-HelixCurrent-v0": {"trajectory": "helix", "current": "gauss-markov"},
    "BAUV-Step-v0": {"trajectory": "step", "current": "none"},
    # the held-out survey pattern, never in the mix (docs/model.md §5.4)
    "BAUV-Lawnmower-v0": {"trajectory": "lawnmower", "current": "none"},
    "BAUV-LawnmowerCurrent-v0": {"trajectory": "lawnmower", "current": "gauss-markov"},
    # a reference drawn per episode, 60 s each (bauv_env.reference_mix)
    "BAUV-ReferenceMix-v0": {"trajectory": "mix", "current": "none"},
    "BAUV-ReferenceMixCurrent-v0": {"trajectory": "mix", "current": "gauss-markov"},
}


def episode_steps(**kwargs) -> int:
    """Control steps in one period of the reference these env kwargs define."""
    from .task import check_task_keywords, make_config

    check_task_keywords("episode_steps", kwargs)
    return make_config(**kwargs).episode_steps


def make(env_id: str, **kwargs) -> gym.Env:
    """``gym.make`` with ``max_episode_steps`` set to one period of the (overridden) reference."""
    from .task import check_task_keywords, make_config

    choice("env_id", env_id, ENV_IDS)
    check_task_keywords(f"bauv_env.make({env_id!r})", kwargs, extra=("render_mode",))
    env_kwargs = {k: v for k, v in kwargs.items() if k != "render_mode"}
    steps = make_config(**{**ENV_IDS[env_id], **env_kwargs}).episode_steps
    return gym.make(env_id, max_episode_steps=steps, **kwargs)


def _register():
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=_ENTRY,
            vector_entry_point=_VECTOR_ENTRY,
            # one period of the default reference at the default control step
            max_episode_steps=math.ceil(
                make_reference(kwargs["trajectory"]).period / SimParams().dt - 1e-9
            ),
            kwargs=kwargs,
        )


_register()
