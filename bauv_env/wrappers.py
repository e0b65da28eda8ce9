"""Gymnasium wrappers for the BAUV envs: the action repeat PPO is trained with.

:class:`ActionRepeat` is importable without the agents' side (no stable-baselines3, no torch),
so that RL Baselines3 Zoo's ``env_wrapper`` key can name it::

    env_wrapper:
      - bauv_env.wrappers.ActionRepeat: {k: 4}

(``agents/hyperparams/ppo.yml`` does). ``agents.train_env.ActionRepeat`` is the same class.
"""

from __future__ import annotations

import gymnasium as gym

from .validation import integer

__all__ = ["ActionRepeat"]


class ActionRepeat(gym.Wrapper):
    """Hold each action for ``k`` control steps; the reward is their sum.

    The policy then decides at dt * k (0.2 s with k = 4): the vehicle's dynamics are
    slow (time constants of seconds against dt = 0.05 s), and at 20 Hz the effect of one
    action on the return drowns in the noise of the others (measured: no learning in 1.5 M
    steps at k = 1, ITAE below the PID's in under 1 M decisions at dt = 0.2 s). The
    episode ends at the sub-step that ends it; the observation and info are the last
    sub-step's.

    One step of the wrapped env is one decision: a step budget counted on it (SB3's and RL
    Zoo's ``n_timesteps``) is ``k`` times fewer than the control steps it runs.
    """

    def __init__(self, env, k: int):
        super().__init__(env)
        self.k = integer("action_repeat", k, minimum=1)

    def step(self, action):
        total = 0.0
        for _ in range(self.k):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info
