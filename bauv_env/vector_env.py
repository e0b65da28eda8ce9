"""A native vector env: N vehicles stepped in one batched computation.

``gym.make_vec("BAUV-Lemniscate-v0", num_envs=N, vectorization_mode="vector_entry_point")``.
It runs the task step of :mod:`bauv_env.step` on arrays of shape (N,), the same function the
single env :class:`bauv_env.env.BAUVEnv` runs on floats, and seeds sub-env i exactly as a
single env reset with seed + i, so env i of the batch and a single env with that seed produce
the same numbers, bit for bit (``linear=True`` excepted: its matrix
product sums in a different order for one vehicle and for a batch, which changes last bits).
Episodes longer than one period (``max_episode_steps``) continue the current as a single env
without a time limit does. Autoreset follows gymnasium's NEXT_STEP mode: the step
after an episode ends returns the first observation of the next one (reward 0).
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .actions import check_action
from .elementwise import ARRAY
from .observation import ground_velocity_body
from .params import CAPACITIES
from .plant import NOISE_COMPONENTS, BatchPlant, draw_noise, episode_current, extend_noise
from .reference_mix import reference_stream
from .scenario import (
    Scenario,
    ScenarioDistribution,
    max_sensing_delay,
    scenario_groups,
    scenario_stream,
)
from .step import Signals, TaskModel, initial_state, make_signals
from .task import (
    REFERENCE_WINDOW_STEPS,
    START_MODES,
    ReferenceTable,
    check_task_keywords,
    check_vector_size,
    draw_current,
    draw_start,
    extend_current,
    initial_offsets,
    make_config,
)
from .validation import check_keywords, choice, describe, integer

__all__ = ["BAUVVectorEnv"]

_NOMINAL = Scenario()


class BAUVVectorEnv(VectorEnv):
    """N BAUV tracking tasks in lock-step; keyword arguments as :class:`bauv_env.env.BAUVEnv`.

    ``max_episode_steps`` (given by ``gym.make_vec`` from the registry) truncates each
    sub-env; ``info`` holds the same keys as the single env, batched along axis 0.
    ``scenario`` is one for every sub-env (a distribution: each draws its own from its own
    seed) or a list of one per sub-env; ``scenarios`` holds each sub-env's present one.
    ``start`` ("rest" or "on_reference") is one for every sub-env or a list of one per sub-env
    (sub-env i then draws its start as a single env made with ``start=start[i]``);
    ``starts`` holds each sub-env's, and ``config.start`` is sub-env 0's.
    With ``trajectory="mix"`` each sub-env draws its own reference at each of its resets, as a
    single env seeded the same draws it; ``references`` holds each sub-env's present one (and
    ``info["trajectory"]`` them all). A fixed reference is tabulated once for all sub-envs
    (``table``); a drawn one over a window of each sub-env's episode, slid on as it runs.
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
        self.num_envs = integer("num_envs", num_envs, minimum=1)
        if render_mode is not None:
            raise ValueError("the vector env does not render; render a single BAUVEnv instead")
        check_task_keywords("BAUVVectorEnv", kwargs)
        starts = kwargs.get("start", "rest")
        if isinstance(starts, (list, tuple)):
            starts = _start_list(starts, self.num_envs)
            kwargs = {**kwargs, "start": starts[0]}
        self.config = cfg = make_config(trajectory, **kwargs)
        if not isinstance(starts, tuple):
            starts = (cfg.start,) * self.num_envs
        self.starts = starts
        # the config each sub-env draws its start with: the env's, or it with that start mode
        configs = {mode: cfg if mode == cfg.start else replace(cfg, start=mode) for mode in starts}
        self._start_configs = [configs[mode] for mode in starts]
        if max_episode_steps is not None:
            max_episode_steps = integer("max_episode_steps", max_episode_steps, minimum=1)
        self.max_episode_steps = max_episode_steps or cfg.episode_steps
        check_vector_size(cfg, self.num_envs, self.max_episode_steps)  # before the tables
        self.layout = cfg.layout
        self.capacities = CAPACITIES.copy()
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.layout.size,), np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.model = TaskModel(cfg, ARRAY)
        horizon = self.max_episode_steps + cfg.n_preview * cfg.preview_steps
        self._horizon = horizon
        n = self.num_envs
        # Component-major tables read with np.take (several times cheaper than fancy
        # indexing). The reference on the control grid, one row per observed component: column
        # k holds p_ref, v_ref, a_ref at t_k and p_ref at each preview time t_k + j T_p. A
        # fixed reference: one table (9 + 3 n_preview, max_episode_steps + 1) for all, read at
        # column k. A mix: a block of window + 1 columns per sub-env, sub-env i's step k at
        # column i * (window + 1) + k - k0[i]; filled at its reset (k0 = 0) and again from the
        # present step when a step passes its end (REFERENCE_WINDOW_STEPS: whole episodes
        # would take 186 MB at 1024 sub-envs, the windows 19 MB).
        self._mix = cfg.mix
        if self._mix:
            self.table = None
            self.references = [None] * n
            self._reference_rngs = [np.random.default_rng() for _ in range(n)]
            self._window = min(self.max_episode_steps, REFERENCE_WINDOW_STEPS)
            width = self._window + 1
            self._reference_t = np.zeros((9 + 3 * cfg.n_preview, n * width))
            self._reference_base = np.arange(n) * width
            self._reference_k0 = np.zeros(n, dtype=np.int64)
        else:
            tab = self.table = ReferenceTable(cfg.reference, cfg.dt, horizon)
            self.references = [cfg.reference] * n
            self._reference_t = np.ascontiguousarray(
                self._reference_columns(
                    tab.position, tab.velocity, tab.acceleration, self.max_episode_steps + 1
                )
            )
        # Every sub-env's current: sub-env i's step k at column i * (horizon + 1) + k.
        self._current_t = np.zeros((3, n * (horizon + 1)))
        self._current_base = np.arange(n) * (horizon + 1)
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
        self._x = np.zeros((8, n))  # [x, y, z, psi, u_r, v_r, w_r, r] x N, component-major
        self._k = np.zeros(n, dtype=np.int64)
        self._action = np.zeros((n, 4))
        self._tau = np.zeros((n, 4))
        self._actuator_state = self.model.initial_actuator_state((n,))
        self._needs_reset = np.zeros(n, dtype=bool)
        self._started = False
        self._init_scenarios(cfg.scenario)

    def _reference_columns(self, position, velocity, acceleration, columns) -> np.ndarray:
        """(9 + 3 n_preview, columns): the rows of ``_reference_t`` from the reference tabulated
        on consecutive steps (``position`` over ``columns`` plus the preview's reach)."""
        steps = self.config.preview_steps
        preview = [
            position[j * steps : j * steps + columns] for j in range(1, self.config.n_preview + 1)
        ]
        return np.concatenate(
            [position[:columns], velocity[:columns], acceleration[:columns], *preview], axis=1
        ).T

    def _init_scenarios(self, source):
        n, cfg = self.num_envs, self.config
        if isinstance(source, tuple):
            if len(source) != n:
                raise ValueError(
                    f"scenario: a list of {len(source)} scenarios for num_envs = {n}; give one "
                    "per sub-env, or one for all"
                )
            self._sources = source
        else:
            self._sources = (source,) * n
        self._with_scenario = any(s is not None for s in self._sources)
        self.scenarios = [None] * n
        self._scenario_rngs = [np.random.default_rng() for _ in range(n)]
        self._current_specs = [None] * n
        groups = scenario_groups(source) & {"hull", "fins", "sensing"}
        self._plant = None
        if groups:
            self._plant = BatchPlant(cfg, self.model, n, groups, max_sensing_delay(source))
        self._noise_t = None
        if "sensing" in groups:
            self._noise_t = np.zeros((NOISE_COMPONENTS, n * (self._horizon + 1)))

    def reset(self, *, seed=None, options=None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer, bool, np.bool_)):
            seeds = [integer("seed", seed, minimum=0) + i for i in range(n)]
        else:
            if isinstance(seed, (str, bytes)) or not hasattr(seed, "__iter__"):
                raise TypeError(f"seed must be an int, {n} seeds or None, got {seed!r}")
            seeds = [None if s is None else integer("seed", s, minimum=0) for s in seed]
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or {n} seeds, got {len(seeds)}")
        options = dict(options or {})
        check_keywords("reset options", options, ("initial_offset", "reset_mask"), error=ValueError)
        offsets = options.get("initial_offset")
        if offsets is not None:
            offsets = initial_offsets(offsets, n)  # (n, 4): one for all or one each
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
        if self._noise_t is not None:
            self.model.start_sensor(
                self._plant, self._x, signals, slice(None) if mask is None else mask
            )
        components = self.model.observe(self._x, self._action, signals, self._plant)
        return self._pack(components), self._info(signals, components)

    def _reset_one(self, i, seed, offset):
        if seed is not None:
            self._rngs[i] = seeding.np_random(seed)[0]
            if self._with_scenario:
                self._scenario_rngs[i] = scenario_stream(seed)
            if self._mix:
                self._reference_rngs[i] = reference_stream(seed)
        rng = self._rngs[i]
        scenario = self._draw_scenario(i)
        table = self._draw_reference(i) if self._mix else self.table  # (its start: row 0)
        spec = self._current_specs[i]
        # As a single env draws it (its horizon, then the start), continued over this env's
        # own horizon as a single env continues it when it runs on past one period.
        cfg = self.config
        current, end = draw_current(cfg, rng, cfg.horizon_steps, spec=spec)
        eta, velocity_ground = draw_start(self._start_configs[i], rng, table, offset, scenario)
        current, _ = extend_current(cfg, rng, current, end, self._horizon + 1, spec=spec)
        current = current[: self._horizon + 1]
        start = self._current_base[i]
        self._current_t[:, start : start + self._horizon + 1] = current.T
        if self._plant is not None:
            self._plant.set(i, scenario or _NOMINAL)
        if self._noise_t is not None:
            rows = self._horizon + 1
            if scenario is not None and "sensing" in scenario.differs:
                srng = self._scenario_rngs[i]
                noise = draw_noise(srng, cfg.horizon_steps + 1, scenario)
                noise = extend_noise(srng, noise, rows, scenario)[:rows]
                self._noise_t[:, start : start + rows] = noise.T
            else:
                self._noise_t[:, start : start + rows] = 0.0
        self._x[:, i] = initial_state(eta, velocity_ground, current[0])
        self._k[i] = 0
        self._action[i] = 0.0
        self._tau[i] = 0.0
        self._actuator_state[i] = self.model.actuator.initial_state()

    def _draw_scenario(self, i):
        """Sub-env i's scenario for its new episode (drawn from its scenario stream)."""
        source = self._sources[i]
        self._current_specs[i] = None
        if isinstance(source, ScenarioDistribution):
            source = source.sample(self._scenario_rngs[i])
        if source is not None and "current" in source.differs:
            cfg = self.config
            self._current_specs[i] = episode_current(source, cfg.current, cfg.current_params)
        self.scenarios[i] = source
        return source

    def _draw_reference(self, i) -> SimpleNamespace:
        """Sub-env i's reference for its new episode, drawn from its reference stream as a
        single env draws it, and its first window; returns the window's position and
        velocity (row 0: the start)."""
        self.references[i] = self.config.reference.sample(self._reference_rngs[i])
        return self._fill_window(i, 0)

    def _fill_window(self, i, k0: int) -> SimpleNamespace:
        """Tabulate sub-env i's reference on steps k0 .. k0 + window (and the preview's reach)
        into its block of ``_reference_t``: t_k = k dt evaluated as the single env's table
        evaluates it, so the same numbers."""
        cfg, columns = self.config, self._window + 1
        t = np.arange(k0, k0 + columns + cfg.reach) * cfg.dt
        position, velocity, acceleration = self.references[i](t)
        start = self._reference_base[i]
        self._reference_t[:, start : start + columns] = self._reference_columns(
            position, velocity, acceleration, columns
        )
        self._reference_k0[i] = k0
        return SimpleNamespace(position=position, velocity=velocity)

    def _reference_at(self, k) -> np.ndarray:
        """The rows of ``_reference_t`` at each sub-env's step k: one table for all, or (a
        mix) each sub-env's window, slid on to start at k where k has passed its end."""
        if not self._mix:
            return np.take(self._reference_t, k, axis=1)
        offset = k - self._reference_k0
        past = offset > self._window
        if past.any():
            for i in np.flatnonzero(past):
                self._fill_window(i, int(k[i]))
            offset = k - self._reference_k0
        return np.take(self._reference_t, self._reference_base + offset, axis=1)

    def _gather(self, k) -> Signals:
        """The exogenous signals at each sub-env's step k (components of shape (N,)), kept in
        ``_signals`` for the next step's hull, which needs the current at the same k."""
        ref = self._reference_at(k)  # rows as in _reference_t
        preview = [ref[3 * j : 3 * j + 3] for j in range(3, 3 + self.config.n_preview)]
        columns = self._current_base + k
        current = np.take(self._current_t, columns, axis=1)
        noise = None if self._noise_t is None else np.take(self._noise_t, columns, axis=1)
        self._signals = make_signals(ref[0:3], ref[3:6], ref[6:9], preview, current, noise)
        return self._signals

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, (self.num_envs,), name="actions")
        resetting = self._needs_reset
        any_resetting = resetting.any()
        # NEXT_STEP autoreset: a sub-env whose episode ended is reset by this step instead of
        # stepped; its row of the batch step is computed and thrown away.
        current = self._signals.current  # at the present k (gathered at the end of the last step)
        k = self._k + 1 if not any_resetting else np.where(resetting, self._k, self._k + 1)
        signals = self._gather(k)
        out = self.model.step(
            self._x, self._actuator_state, a, self._action, current, signals, self._plant
        )
        tau = np.stack(out.tau, axis=1)
        self._k = k
        if any_resetting:
            active = ~resetting
            self._x[:, active] = out.state[:, active]
            self._actuator_state[active] = out.actuator_state[active]
            self._tau[active] = tau[active]
            self._action[active] = a[active]
        else:
            active = True
            self._x, self._actuator_state, self._tau, self._action = (
                out.state,
                out.actuator_state,
                tau,
                a,
            )
        components, reward = out.components, out.reward
        terminated = out.terminated & active
        truncated = (self._k >= self.max_episode_steps) & active & ~terminated
        if any_resetting:
            for i in np.flatnonzero(resetting):
                self._reset_one(i, None, None)
            signals = self._gather(self._k)
            if self._noise_t is not None:
                self.model.start_sensor(self._plant, self._x, signals, resetting)
            components = self.model.observe(self._x, self._action, signals, self._plant)
            reward[resetting] = 0.0
        self._needs_reset = terminated | truncated
        return (
            self._pack(components),
            reward,
            terminated,
            truncated,
            self._info(signals, components),
        )

    @staticmethod
    def _pack(components) -> np.ndarray:
        # (layout size, N) in float32, then one transposing copy: cheaper than np.stack.
        return np.array(components, dtype=np.float32).T.copy()

    def _info(self, signals: Signals, components):
        x, current = self._x, signals.current
        exact = self._noise_t is None  # else the observation holds measured values
        velocity = ground_velocity_body(
            self.layout, list(x), components if exact else None, current, ops=ARRAY
        )
        position = x[:3].T.copy()
        reference = signals.position.T.copy()
        info = {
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
        if self._with_scenario:  # for scoring; not in the observation
            scenarios = np.empty(self.num_envs, dtype=object)
            scenarios[:] = self.scenarios
            info["scenario"] = scenarios
        if self._mix:  # each sub-env's drawn reference; not in the observation
            references = np.empty(self.num_envs, dtype=object)
            references[:] = self.references
            info["trajectory"] = references
        return info


def _start_list(starts, num_envs: int) -> tuple:
    """The vector env keyword ``start`` given as a list: one start mode per sub-env, checked."""
    if len(starts) != num_envs:
        raise ValueError(
            f"start: a list of {len(starts)} start modes for num_envs = {num_envs}; give one "
            f"per sub-env, or one for all (one of {START_MODES}), got {describe(starts)}"
        )
    return tuple(choice(f"start[{i}]", mode, START_MODES) for i, mode in enumerate(starts))
