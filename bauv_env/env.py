"""The Gymnasium environment for one vehicle: spaces, RNG, reset, info and rendering around
the task step (:mod:`bauv_env.step`), which it runs on Python floats."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .actions import action_components
from .elementwise import SCALAR
from .observation import ground_velocity_body
from .params import CAPACITIES
from .plant import draw_noise, episode_current, episode_plant, extend_noise
from .reference_mix import reference_stream
from .scenario import ScenarioDistribution, scenario_stream
from .step import Signals, TaskModel, initial_state, make_signals
from .task import (
    ReferenceTable,
    TaskConfig,
    check_task_keywords,
    draw_current,
    draw_start,
    extend_current,
    make_config,
)
from .validation import check_keywords, choice

__all__ = ["BAUVEnv"]


class BAUVEnv(gym.Env):
    """Trajectory tracking by the biomimetic AUV of the paper.

    ## Description

    A 320 kg Gertler-hull vehicle, driven by a flapping caudal fin (surge) and pairs of dorsal
    and horizontal fins (sway, yaw, heave), must follow a reference trajectory at fixed heading
    psi_ref = 0, optionally in an ocean current. The plant is the 4-DOF (surge, sway, heave,
    yaw) model of docs/model.md §3 in relative velocity, stepped by RK4 (docs/model.md §3.8); see
    :mod:`bauv_env.hull`, :mod:`bauv_env.actuators` and :mod:`bauv_env.currents`.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: the normalised generalized force command
    [tau_X, tau_Y, tau_Z, tau_N] / [100 N, 50 N, 50 N, 1 N m]. Out-of-range values are clipped;
    NaN, inf or a wrong shape raise ``ValueError``. With ``actuator="fins"`` (default) the fins
    turn the command into heave-pitch strokes inside their physics (stall angle, the paper's
    drive force and moment; docs/model.md §7.4) and deliver the force they can make at the
    present inflow speed, following the command with their own dynamics; sway and yaw share
    the dorsal strokes. ``"ideal"`` delivers the clipped command at once (the paper's
    idealisation); ``"fins-resolved"`` adds the strokes' force ripple; ``"fins-linear"`` and
    ``"fins-linear-resolved"`` are the previous pure-heave fins, kept for comparison.

    ## Observation Space

    ``Box(-inf, inf, (30,), float32)`` with the default ``n_preview=3`` and
    ``observe_current=True``. The layout is ``env.layout`` (named slices; decode with
    ``env.layout.get(obs, name)``). Default layout:

    | Num   | Observation            | Unit       | Description                                  |
    |-------|------------------------|------------|----------------------------------------------|
    | 0-2   | error_body             | m          | p_ref - p in the body frame                  |
    | 3     | heading_error          | rad        | psi_ref - psi wrapped to [-pi, pi)           |
    | 4-7   | velocity_rel           | m/s, rad/s | [u_r, v_r, w_r, r] relative to the water     |
    | 8-10  | ref_velocity_body      | m/s        | reference velocity in the body frame         |
    | 11-13 | ref_acceleration_body  | m/s^2      | reference acceleration in the body frame     |
    | 14-22 | preview_body           | m          | p_ref(t + k 1 s) - p, k = 1..3, body frame   |
    | 23-25 | current_body           | m/s        | measured current in the body frame           |
    | 26-29 | previous_action        | -          | the last normalised action, clipped          |

    ``current_body`` is absent when ``observe_current=False``; ``preview_body`` has
    3 x ``n_preview`` entries.

    ## Rewards

    For training only (agents are scored by :mod:`bauv_env.metrics`), dense and bounded in
    [-0.1, 1] with the default weights (:func:`bauv_env.reward.tracking_reward`):
    ``exp(-(|e| + 0.5 |e_psi|) / 0.5) - 0.05 mean(a^2) - 0.05 mean((a - a_prev)^2) / 4``.
    A step that leaves the state non-finite ends the episode with a reward of -1, below that
    range, so that a learner never prefers it.

    ## Starting State

    At rest (relative to the ground) at the origin with psi = 0, as in the paper; the current is
    drawn first from the episode's RNG. ``start="on_reference"`` starts on the reference with
    its velocity. ``reset(options={"initial_offset": [dx, dy, dz, dpsi]})`` adds an offset;
    ``random_offset=s`` draws x, y, z offsets uniformly in [-s, s] m (for training).

    ## Episode End

    Truncation after one period of the reference (the registry's ``max_episode_steps``:
    100.5 s lemniscate and lawnmower, 41.9 s helix, 60 s step and reference mix). Termination
    only for physical failure: the position error exceeds ``max_error`` (20 m by default) or
    the state is not finite.

    ## Arguments

    ``trajectory`` ("lemniscate", "paper_literal", "helix", "circle", "step", "lawnmower",
    "mix", or a callable t -> (position, velocity, acceleration); "mix" draws the episode's
    reference at every reset from the episode's reference stream, seeded by the reset seed:
    a figure-eight, helix or circle of drawn size, speed, phase and mirroring, or a random
    smooth reference, 60 s each, :mod:`bauv_env.reference_mix`), ``actuator`` ("fins",
    "ideal", "fins-resolved", "fins-linear", "fins-linear-resolved"), ``current`` ("none",
    "constant", "gauss-markov"),
    ``amplitude`` (m), ``omega`` (rad/s), ``dt`` (s, default 0.05), ``observe_current``
    (default True), ``render_mode`` ("human", "rgb_array"), ``n_preview``, ``preview_horizon``
    (s), ``random_offset`` (m), ``start`` ("rest", "on_reference"), ``munk``, ``linear``,
    ``max_error`` (m), the frozen parameter objects ``hull``, ``caudal``, ``dorsal``,
    ``current_params``, ``reward``, and ``scenario``: what differs from the nominal vehicle and
    sea (:mod:`bauv_env.scenario`; a ``Scenario``, a ``ScenarioDistribution`` drawn per
    episode from the reset seed's own scenario stream, or a protocol set's name such as
    ``"robustness-v1/train"``, :mod:`bauv_env.protocol`). The true plant uses it; the
    observation holds only what the sensors measure (with the scenario's noise, current error
    and delay); the reward and the termination are the true state's.
    Overriding ``omega`` or ``dt`` changes the period: use ``bauv_env.make`` (or pass
    ``max_episode_steps``) so truncation stays at one period.

    ## Info

    Every ``reset`` and ``step``: ``t`` (s), ``position`` (3, NED m), ``reference`` (3),
    ``error`` (3, p_ref - p), ``velocity`` (4, ground velocity in the body frame with yaw
    rate), ``tau`` (4, the force the actuators delivered, mean over the step, N and N m),
    ``current`` (3, NED m/s), ``command`` (4, the clipped action), ``heading`` (rad); all of
    them true values. With a ``scenario``: ``scenario``, the episode's ``Scenario`` (for
    scoring; it is not in the observation). With ``trajectory="mix"``: ``trajectory``, the
    episode's drawn reference (also ``env.reference``; its name and parameters:
    :func:`bauv_env.reference_mix.describe_reference`).

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, trajectory="lemniscate", *, render_mode: str | None = None, **kwargs):
        if render_mode is not None:
            choice("render_mode", render_mode, self.metadata["render_modes"])
        check_task_keywords("BAUVEnv", kwargs)
        self.config: TaskConfig = make_config(trajectory, **kwargs)
        self.render_mode = render_mode
        cfg = self.config
        self.layout = cfg.layout
        self.capacities = CAPACITIES.copy()
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.layout.size,), np.float32)
        self.model = TaskModel(cfg, SCALAR)
        # The episode's reference: the task's, or (a mix) drawn at each reset from the
        # reference stream, with its table.
        self._mix = cfg.mix
        self._reference_rng = None
        if self._mix:
            self.reference = self.table = None
        else:
            self.reference = cfg.reference
            # the whole horizon, or for a user callable what the first steps read (extended
            # by step)
            self.table = ReferenceTable(cfg.reference, cfg.dt, cfg.first_table_steps)
        # the furthest row a step at k reads: its preview's last point
        self._reach = cfg.n_preview * cfg.preview_steps
        self._renderer = None
        self._state = None
        if isinstance(cfg.scenario, tuple):
            raise ValueError(
                "scenario: a single env takes one Scenario or ScenarioDistribution; a list (one "
                "per sub-env) is for the vector env"
            )
        self.scenario = None  # the episode's Scenario (drawn at reset from a distribution)
        self._scenario_rng = None
        self._current_spec = None
        self._plant = None
        self._noise_rows = None

    # -- episode ------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        check_keywords("reset options", options, ("initial_offset",), error=ValueError)
        cfg = self.config
        scenario = self._draw_scenario(seed)
        if self._mix:
            self._draw_reference(seed)
        self._current, self._current_end = draw_current(
            cfg, self.np_random, cfg.horizon_steps, spec=self._current_spec
        )
        self._current_rows = self._current.tolist()
        eta, velocity_ground = draw_start(
            cfg, self.np_random, self.table, options.get("initial_offset"), scenario
        )
        self._k = 0
        self._state = initial_state(eta, velocity_ground, self._current[0])
        self._actuator_state = self.model.initial_actuator_state()
        self._action = [0.0, 0.0, 0.0, 0.0]
        self._tau = (0.0, 0.0, 0.0, 0.0)
        plant = self._plant = None if scenario is None else episode_plant(cfg, scenario)
        self._noise_rows = None
        if plant is not None and plant.sensor is not None:
            self._noise = draw_noise(self._scenario_rng, len(self._current), scenario)
            self._noise_rows = self._noise.tolist()
        if self.render_mode is not None:
            if self._renderer is None:
                self.table.ensure(cfg.horizon_steps)  # the renderer draws the whole path
                from .render import TrackingRenderer  # matplotlib only when rendering

                config = replace(cfg, reference=self.reference) if self._mix else cfg
                self._renderer = TrackingRenderer(
                    config, self.table, human=self.render_mode == "human"
                )
            self._renderer.reset()
            self._renderer.record(self._k, self._state, self._current[0])
        signals = self._signals(0)
        if self._noise_rows is not None:
            self.model.start_sensor(plant, self._state, signals)
        components = self.model.observe(self._state, self._action, signals, plant)
        obs = np.array(components, dtype=np.float32)
        info = self._info(components)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = action_components(action)
        k = self._k + 1
        if k + self._reach >= self.table.size:
            self.table.ensure(k + self._reach)
        if k >= len(self._current_rows):
            self._extend_current(k)
        out = self.model.step(
            self._state,
            self._actuator_state,
            a,
            self._action,
            self._current_rows[self._k],  # the current at t_k, held over the step
            self._signals(k),
            self._plant,
        )
        self._k = k
        self._state, self._actuator_state, self._tau = out.state, out.actuator_state, out.tau
        self._action = a
        if self._renderer is not None:
            self._renderer.record(k, self._state, self._current[k])
            if self.render_mode == "human":
                self.render()
        return (
            np.array(out.components, dtype=np.float32),
            out.reward,
            out.terminated,
            False,
            self._info(out.components),
        )

    def _signals(self, k) -> Signals:
        tab, steps = self.table, self.config.preview_steps
        positions = tab.position_rows
        noise = self._noise_rows
        return make_signals(
            positions[k],
            tab.velocity_rows[k],
            tab.acceleration_rows[k],
            [positions[k + j * steps] for j in range(1, self.config.n_preview + 1)],
            self._current_rows[k],
            None if noise is None else noise[k],
        )

    def _draw_scenario(self, seed):
        """The episode's scenario (None without one): a distribution draws it from the
        scenario stream, seeded by ``seed`` (continued across resets without one)."""
        source = self.config.scenario
        self._current_spec = None
        if source is None:
            self.scenario = None
            return None
        if seed is not None or self._scenario_rng is None:
            seed = self.np_random_seed if seed is None else seed
            self._scenario_rng = scenario_stream(seed) if seed >= 0 else np.random.default_rng()
        if isinstance(source, ScenarioDistribution):
            source = source.sample(self._scenario_rng)
        if "current" in source.differs:
            cfg = self.config
            self._current_spec = episode_current(source, cfg.current, cfg.current_params)
        self.scenario = source
        return source

    def _draw_reference(self, seed):
        """The mix's reference for the new episode, drawn from the reference stream (seeded
        by ``seed``, continued across resets without one), and its table."""
        if seed is not None or self._reference_rng is None:
            seed = self.np_random_seed if seed is None else seed
            self._reference_rng = reference_stream(seed) if seed >= 0 else np.random.default_rng()
        cfg = self.config
        self.reference = cfg.reference.sample(self._reference_rng)
        self.table = ReferenceTable(self.reference, cfg.dt, cfg.horizon_steps)
        if self._renderer is not None:  # it drew the last episode's reference: a new one
            self._renderer.close()
            self._renderer = None

    def _extend_current(self, k):
        # Beyond the tabulated horizon (no TimeLimit): continue the realisation, same RNG.
        self._current, self._current_end = extend_current(
            self.config,
            self.np_random,
            self._current,
            self._current_end,
            k + 1,
            spec=self._current_spec,
        )
        self._current_rows = self._current.tolist()
        if self._noise_rows is not None:
            self._noise = extend_noise(self._scenario_rng, self._noise, k + 1, self.scenario)
            self._noise_rows = self._noise.tolist()

    def _info(self, components) -> dict:
        s, k = self._state, self._k
        x, y, z, psi = s[0], s[1], s[2], s[3]
        current = self._current_rows[k]
        px, py, pz = self.table.position_rows[k]
        # One array, handed out as slices (one allocation instead of eight; the slices of a
        # step's info share it, and a new one is made at every step).
        values = np.array(
            [
                x,  # position
                y,
                z,
                px,  # reference
                py,
                pz,
                px - x,  # error
                py - y,
                pz - z,
                *ground_velocity_body(
                    self.layout, s, components if self._noise_rows is None else None, current
                ),
                *self._tau,
                *current,
                *self._action,
            ]
        )
        info = {
            "t": k * self.config.dt,
            "position": values[0:3],
            "reference": values[3:6],
            "error": values[6:9],
            "velocity": values[9:13],
            "tau": values[13:17],
            "current": values[17:20],
            "command": values[20:24],
            "heading": psi,
        }
        if self.scenario is not None:
            info["scenario"] = self.scenario  # for scoring; not in the observation
        if self._mix:
            info["trajectory"] = self.reference  # the episode's draw; not in the observation
        return info

    # -- rendering ----------------------------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self._state is None or self._renderer is None:
            raise RuntimeError("call reset() before render()")
        if self.render_mode == "rgb_array":
            return self._renderer.frame()
        self._renderer.show()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
