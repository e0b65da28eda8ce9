"""A native vector env: N vehicles stepped in one batched computation.

``gym.make_vec("BAUV-Lemniscate-v0", num_envs=N, vectorization_mode="vector_entry_point")``.
It runs the same functions as :class:`bauv_env.env.BAUVEnv` (the hull's component-wise
equations on arrays, the batched actuator, the same observation builder and reward), and seeds
sub-env i exactly as a single env reset with seed + i, so env i of the batch and a single env
with that seed produce the same numbers. Autoreset follows gymnasium's NEXT_STEP mode: the step
after an episode ends returns the first observation of the next one (reward 0).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import BAUVEnv
from .observation import observation_components
from .params import CAPACITIES
from .task import (
    ReferenceTable,
    check_action,
    draw_current,
    draw_start,
    make_config,
    tracking_reward,
)

__all__ = ["BAUVVectorEnv"]


class BAUVVectorEnv(VectorEnv):
    """N BAUV tracking tasks in lock-step; keyword arguments as :class:`BAUVEnv`.

    ``max_episode_steps`` (given by ``gym.make_vec`` from the registry) truncates each
    sub-env; ``info`` holds the same keys as the single env, batched along axis 0.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        trajectory="lemniscate",
        *,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **kwargs,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; render a single BAUVEnv instead")
        self.config = cfg = make_config(trajectory, **kwargs)
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps or cfg.episode_steps
        self.layout = cfg.layout
        self.capacities = CAPACITIES.copy()
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.layout.size,), np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.actuator = cfg.make_actuator()
        self.hull, self.linear_hull = cfg.make_hull()
        horizon = self.max_episode_steps + cfg.n_preview * cfg.preview_steps
        self.table = ReferenceTable(cfg.reference, cfg.dt, horizon)
        self._table_t = np.ascontiguousarray(self.table.position.T)  # (3, horizon + 1)
        self._horizon = horizon
        n = self.num_envs
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
        self._current = np.zeros((n, horizon + 1, 3))
        self._x = np.zeros((8, n))  # [x, y, z, psi, u_r, v_r, w_r, r] x N, component-major
        self._k = np.zeros(n, dtype=np.int64)
        self._action = np.zeros((n, 4))
        self._tau = np.zeros((n, 4))
        self._actuator_state = self.actuator.initial_state((n,))
        self._needs_reset = np.zeros(n, dtype=bool)
        self._started = False

    def reset(self, *, seed=None, options=None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or {n} seeds, got {len(seeds)}")
        options = dict(options or {})
        unknown = set(options) - {"initial_offset", "reset_mask"}
        if unknown:
            raise ValueError(
                f"reset options take 'initial_offset' and 'reset_mask' only, got {sorted(unknown)}"
            )
        offsets = options.get("initial_offset")
        if offsets is not None:
            offsets = np.broadcast_to(np.asarray(offsets, float), (n, 4))
        mask = options.get("reset_mask")  # gymnasium's convention: reset only these sub-envs
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != bool:
                raise ValueError(f"options['reset_mask'] must be {n} bools, got {mask!r}")
        for i in range(n):
            if mask is None or mask[i]:
                self._reset_one(i, seeds[i], None if offsets is None else offsets[i])
        if mask is None:
            self._needs_reset[:] = False
        else:
            self._needs_reset[mask] = False
        self._started = True
        return self._observation(), self._info()

    def _reset_one(self, i, seed, offset):
        if seed is not None:
            self._rngs[i] = seeding.np_random(seed)[0]
        rng = self._rngs[i]
        self._current[i] = draw_current(self.config, rng, self._horizon)
        eta, velocity_ground = draw_start(self.config, rng, self.table, offset)
        self._x[:, i] = BAUVEnv._initial_state(eta, velocity_ground, self._current[i, 0])
        self._k[i] = 0
        self._action[i] = 0.0
        self._tau[i] = 0.0
        self._actuator_state[i] = self.actuator.initial_state()

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        n, cfg = self.num_envs, self.config
        a = check_action(actions, (n,))
        previous = self._action.copy()
        resetting = self._needs_reset.copy()

        state, tau_sub = self.actuator.step_trusted(self._actuator_state, a, self._x[4])
        n_sub = tau_sub.shape[1]
        tau_mean = tau_sub[:, 0] if n_sub == 1 else tau_sub.sum(axis=1) / n_sub
        # component-major (contiguous rows) for the component-wise hull equations
        current = np.ascontiguousarray(self._current[np.arange(n), self._k].T)
        if self.linear_hull is not None:
            eta, nu = self.linear_hull.step(self._x[:4].T, self._x[4:].T, tau_mean, current.T)
            x = np.concatenate([eta, nu], axis=1).T
        else:
            taus = np.ascontiguousarray(tau_sub.transpose(1, 2, 0))  # (n_sub, 4, N)
            x = np.array(self.hull.step(list(self._x), taus, current, cfg.dt / n_sub, trig=np))
        if resetting.any():
            active = ~resetting
            self._x[:, active] = x[:, active]
            self._actuator_state[active] = state[active]
            self._tau[active] = tau_mean[active]
            self._action[active] = a[active]
            self._k[active] += 1
        else:
            active = np.ones(n, dtype=bool)
            self._x, self._actuator_state, self._tau, self._action = x, state, tau_mean, a
            self._k += 1

        components = self._observation_components()
        obs = np.stack(components, axis=-1).astype(np.float32)
        ref = self._table_t[:, self._k]
        error = [ref[i] - self._x[i] for i in range(3)]
        distance = np.sqrt(error[0] * error[0] + error[1] * error[1] + error[2] * error[2])
        finite = np.isfinite(self._x).all(axis=0)
        terminated = (~finite | (distance > cfg.max_error)) & active
        truncated = (self._k >= self.max_episode_steps) & active & ~terminated
        reward = tracking_reward(
            error, components[3], list(a.T), list(previous.T), cfg.reward, trig=np
        )
        reward = np.where(finite, reward, -1.0)

        if resetting.any():
            for i in np.flatnonzero(resetting):
                self._reset_one(i, None, None)
            obs = self._observation()
            reward[resetting] = 0.0
        self._needs_reset = terminated | truncated
        return obs, reward, terminated, truncated, self._info()

    def _observation_components(self) -> list:
        cfg, k = self.config, self._k
        n = self.num_envs
        preview = [self._table_t[:, k + j * cfg.preview_steps] for j in range(1, cfg.n_preview + 1)]
        return observation_components(
            self.layout,
            list(self._x),
            self._table_t[:, k],
            self.table.velocity[k].T,
            self.table.acceleration[k].T,
            preview,
            self._current[np.arange(n), k].T,
            list(self._action.T),
            trig=np,
        )

    def _observation(self):
        return np.stack(self._observation_components(), axis=-1).astype(np.float32)

    def _info(self):
        k, n = self._k, self.num_envs
        position = self._x[:3].T.copy()
        reference = self.table.position[k]
        current = self._current[np.arange(n), k]
        psi = self._x[3]
        c, sn = np.cos(psi), np.sin(psi)
        cx, cy, cz = current.T
        # ground velocity nu = nu_r + R^T v_c, as the single env computes it
        velocity = np.stack(
            [
                self._x[4] + (c * cx + sn * cy),
                self._x[5] + (c * cy - sn * cx),
                self._x[6] + cz,
                self._x[7],
            ],
            axis=1,
        )
        return {
            "t": k * self.config.dt,
            "position": position,
            "reference": reference,
            "error": reference - position,
            "velocity": velocity,
            "tau": self._tau.copy(),
            "current": current,
            "command": self._action.copy(),
            "heading": psi.copy(),
        }
