"""A native vector env: N vehicles stepped in one batched computation.

``gym.make_vec("BAUV-Lemniscate-v0", num_envs=N, vectorization_mode="vector_entry_point")``.
It runs the same functions as :class:`bauv_env.env.BAUVEnv` (the hull's component-wise
equations on arrays, the batched actuator, the same observation builder and reward), and seeds
sub-env i exactly as a single env reset with seed + i, so env i of the batch and a single env
with that seed produce the same numbers, bit for bit (``linear=True`` excepted: its matrix
product sums in a different order for one vehicle and for a batch, which changes last bits).
Episodes longer than one period (``max_episode_steps``) continue the current as a single env
without a time limit does. Autoreset follows gymnasium's NEXT_STEP mode: the step
after an episode ends returns the first observation of the next one (reward 0).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .elementwise import ARRAY
from .env import BAUVEnv
from .observation import ground_velocity_body, observation_components
from .params import CAPACITIES
from .task import (
    ReferenceTable,
    check_action,
    draw_current,
    draw_start,
    extend_current,
    make_config,
    mean_over_substeps,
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
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
        self.max_episode_steps = int(max_episode_steps or cfg.episode_steps)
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
        self._horizon = horizon
        n = self.num_envs
        # Component-major tables read with np.take (several times cheaper than fancy
        # indexing). The reference on the control grid, one row per observed component: column
        # k holds p_ref, v_ref, a_ref at t_k and p_ref at each preview time t_k + j T_p.
        tab = self.table
        preview = [
            tab.position[j * cfg.preview_steps : j * cfg.preview_steps + self.max_episode_steps + 1]
            for j in range(1, cfg.n_preview + 1)
        ]
        rows = self.max_episode_steps + 1
        self._reference_t = np.ascontiguousarray(
            np.concatenate(
                [tab.position[:rows], tab.velocity[:rows], tab.acceleration[:rows], *preview],
                axis=1,
            ).T
        )  # (9 + 3 n_preview, max_episode_steps + 1)
        # Every sub-env's current: sub-env i's step k at column i * (horizon + 1) + k.
        self._current_t = np.zeros((3, n * (horizon + 1)))
        self._current_base = np.arange(n) * (horizon + 1)
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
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
        signals = self._gather(self._k)
        components = self._observation_components(signals)
        return self._pack(components), self._info(signals, components)

    def _reset_one(self, i, seed, offset):
        if seed is not None:
            self._rngs[i] = seeding.np_random(seed)[0]
        rng = self._rngs[i]
        # As a single env draws it (its horizon, then the start), continued over this env's
        # own horizon as a single env continues it when it runs on past one period.
        cfg = self.config
        current, end = draw_current(cfg, rng, cfg.horizon_steps)
        eta, velocity_ground = draw_start(cfg, rng, self.table, offset)
        current, _ = extend_current(cfg, rng, current, end, self._horizon + 1)
        current = current[: self._horizon + 1]
        start = self._current_base[i]
        self._current_t[:, start : start + self._horizon + 1] = current.T
        self._x[:, i] = BAUVEnv._initial_state(eta, velocity_ground, current[0])
        self._k[i] = 0
        self._action[i] = 0.0
        self._tau[i] = 0.0
        self._actuator_state[i] = self.actuator.initial_state()

    def _gather(self, k):
        """The exogenous signals at each sub-env's step k: (reference rows (9 + 3 n_preview,
        N) as in ``_reference_t``, current (3, N) NED). Kept in ``_signals`` for the next step's
        hull, which needs the current at the same k."""
        self._signals = (
            np.take(self._reference_t, k, axis=1),
            np.take(self._current_t, self._current_base + k, axis=1),
        )
        return self._signals

    def step(self, actions):
        # The single env's equations on arrays of shape (N,) (bauv_env.elementwise).
        if not self._started:
            raise RuntimeError("call reset() before step()")
        n, cfg = self.num_envs, self.config
        a = check_action(actions, (n,))
        resetting = self._needs_reset
        any_resetting = resetting.any()
        previous = self._action.copy() if any_resetting else self._action

        state, tau_sub = self.actuator.step_trusted(self._actuator_state, a, self._x[4])
        n_sub = tau_sub.shape[1]
        # component-major (contiguous rows) for the component-wise equations
        taus = np.ascontiguousarray(tau_sub.transpose(1, 2, 0))  # (n_sub, 4, N)
        tau_mean = np.stack(mean_over_substeps(taus), axis=1)
        current = self._signals[1]  # at the present k (gathered at the end of the last step)
        if self.linear_hull is not None:
            eta, nu = self.linear_hull.step(self._x[:4].T, self._x[4:].T, tau_mean, current.T)
            x = np.concatenate([eta, nu], axis=1).T
        else:
            x = np.array(self.hull.step(list(self._x), taus, current, cfg.dt / n_sub, ops=ARRAY))
        if any_resetting:
            active = ~resetting
            self._x[:, active] = x[:, active]
            self._actuator_state[active] = state[active]
            self._tau[active] = tau_mean[active]
            self._action[active] = a[active]
            self._k[active] += 1
        else:
            active = True
            self._x, self._actuator_state, self._tau, self._action = x, state, tau_mean, a
            self._k = self._k + 1

        signals = self._gather(self._k)
        components = self._observation_components(signals)
        obs = self._pack(components)
        ref = signals[0]  # rows 0-2: the reference position
        error = [ref[0] - self._x[0], ref[1] - self._x[1], ref[2] - self._x[2]]
        distance = np.sqrt(error[0] * error[0] + error[1] * error[1] + error[2] * error[2])
        finite = np.isfinite(self._x).all(axis=0)
        terminated = (~finite | (distance > cfg.max_error)) & active
        truncated = (self._k >= self.max_episode_steps) & active & ~terminated
        reward = tracking_reward(
            error, components[3], list(a.T), list(previous.T), cfg.reward, ops=ARRAY
        )
        reward = np.where(finite, reward, -1.0)

        if any_resetting:
            for i in np.flatnonzero(resetting):
                self._reset_one(i, None, None)
            signals = self._gather(self._k)
            components = self._observation_components(signals)
            obs = self._pack(components)
            reward[resetting] = 0.0
        self._needs_reset = terminated | truncated
        return obs, reward, terminated, truncated, self._info(signals, components)

    def _observation_components(self, signals) -> list:
        ref, current = signals
        preview = [ref[3 * j : 3 * j + 3] for j in range(3, 3 + self.config.n_preview)]
        return observation_components(
            self.layout, list(self._x), ref[0:3], ref[3:6], ref[6:9], preview, current,
            list(self._action.T), ops=ARRAY,
        )  # fmt: skip

    @staticmethod
    def _pack(components) -> np.ndarray:
        # (layout size, N) in float32, then one transposing copy: cheaper than np.stack.
        return np.array(components, dtype=np.float32).T.copy()

    def _info(self, signals, components):
        ref, current = signals
        pos = ref[0:3]
        x = self._x
        velocity = ground_velocity_body(self.layout, list(x), components, current, ops=ARRAY)
        position = x[:3].T.copy()
        reference = pos.T.copy()
        return {
            "t": self._k * self.config.dt,
            "position": position,
            "reference": reference,
            "error": reference - position,
            "velocity": np.stack(velocity, axis=1),
            "tau": self._tau.copy(),
            "current": current.T.copy(),
            "command": self._action.copy(),
            "heading": x[3].copy(),
        }
