"""The Gymnasium environment: a thin glue over reference, actuators, hull and observation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .observation import ground_velocity_body, observation_components, to_body
from .params import CAPACITIES
from .task import (
    ReferenceTable,
    TaskConfig,
    action_components,
    draw_current,
    draw_start,
    extend_current,
    make_config,
    mean_over_substeps,
    tracking_reward,
)

__all__ = ["BAUVEnv"]


class BAUVEnv(gym.Env):
    """Trajectory tracking by the biomimetic AUV of the paper.

    ## Description

    A 320 kg Gertler-hull vehicle, driven by a flapping caudal fin (surge) and pairs of dorsal
    and horizontal fins (sway, yaw, heave), must follow a reference trajectory at fixed heading
    psi_ref = 0, optionally in an ocean current. The plant is the 4-DOF (surge, sway, heave,
    yaw) model of ``shared/MODEL.md`` Part A in relative velocity, stepped by RK4; see
    :mod:`bauv_env.hull`, :mod:`bauv_env.actuators` and :mod:`bauv_env.currents`.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: the normalised generalized force command
    [tau_X, tau_Y, tau_Z, tau_N] / [100 N, 50 N, 50 N, 1 N m]. Out-of-range values are clipped;
    NaN, inf or a wrong shape raise ``ValueError``. With ``actuator="fins"`` (default) the fins
    turn the command into flapping kinematics and deliver the force they can make at the present
    inflow speed, following the command with their own dynamics; ``"ideal"`` delivers the
    clipped command at once (the paper's idealisation); ``"fins-resolved"`` integrates the foils
    through their flapping cycle (force ripple included).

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
    [-0.1, 1] with the default weights (:func:`bauv_env.task.tracking_reward`):
    ``exp(-(|e| + 0.5 |e_psi|) / 0.5) - 0.05 mean(a^2) - 0.05 mean((a - a_prev)^2) / 4``.

    ## Starting State

    At rest (relative to the ground) at the origin with psi = 0, as in the paper; the current is
    drawn first from the episode's RNG. ``start="on_reference"`` starts on the reference with
    its velocity. ``reset(options={"initial_offset": [dx, dy, dz, dpsi]})`` adds an offset;
    ``random_offset=s`` draws x, y, z offsets uniformly in [-s, s] m (for training).

    ## Episode End

    Truncation after one period of the reference (the registry's ``max_episode_steps``:
    83.8 s lemniscate, 41.9 s helix, 60 s step). Termination only for physical failure: the
    position error exceeds ``max_error`` (20 m by default) or the state is not finite.

    ## Arguments

    ``trajectory`` ("lemniscate", "paper_literal", "helix", "circle", "step", or a callable
    t -> (position, velocity, acceleration)), ``actuator`` ("fins", "ideal", "fins-resolved"),
    ``current`` ("none", "constant", "gauss-markov"), ``amplitude`` (m), ``omega`` (rad/s),
    ``dt`` (s, default 0.05), ``observe_current`` (default True), ``render_mode``
    ("human", "rgb_array"), ``n_preview``, ``preview_horizon`` (s), ``random_offset`` (m),
    ``start`` ("rest", "on_reference"), ``munk``, ``linear``, ``max_error`` (m), and the frozen
    parameter objects ``hull``, ``caudal``, ``dorsal``, ``current_params``, ``reward``.
    Overriding ``omega`` or ``dt`` changes the period: use ``bauv_env.make`` (or pass
    ``max_episode_steps``) so truncation stays at one period.

    ## Info

    Every ``reset`` and ``step``: ``t`` (s), ``position`` (3, NED m), ``reference`` (3),
    ``error`` (3, p_ref - p), ``velocity`` (4, ground velocity in the body frame with yaw
    rate), ``tau`` (4, the force the actuators delivered, mean over the step, N and N m),
    ``current`` (3, NED m/s), ``command`` (4, the clipped action), ``heading`` (rad).

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, trajectory="lemniscate", *, render_mode: str | None = None, **kwargs):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.config: TaskConfig = make_config(trajectory, **kwargs)
        self.render_mode = render_mode
        cfg = self.config
        self.layout = cfg.layout
        self._heading_index = self.layout.slices["heading_error"].start
        self.capacities = CAPACITIES.copy()
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.layout.size,), np.float32)
        self.actuator = cfg.make_actuator()
        self.hull, self.linear_hull = cfg.make_hull()
        self.table = ReferenceTable(cfg.reference, cfg.dt, cfg.horizon_steps)
        self._renderer = None
        self._state = None

    # -- episode ------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"initial_offset"}
        if unknown:
            raise ValueError(f"reset options take 'initial_offset' only, got {sorted(unknown)}")
        cfg = self.config
        self._current, self._current_end = draw_current(cfg, self.np_random, cfg.horizon_steps)
        self._current_rows = self._current.tolist()
        eta, velocity_ground = draw_start(
            cfg, self.np_random, self.table, options.get("initial_offset")
        )
        self._k = 0
        self._state = self._initial_state(eta, velocity_ground, self._current[0])
        self._actuator_state = self.actuator.initial_state().tolist()
        self._action = [0.0, 0.0, 0.0, 0.0]
        self._tau = (0.0, 0.0, 0.0, 0.0)
        if self.render_mode is not None:
            if self._renderer is None:
                from .render import TrackingRenderer  # matplotlib only when rendering

                self._renderer = TrackingRenderer(
                    self.config, self.table, human=self.render_mode == "human"
                )
            self._renderer.reset()
            self._renderer.record(self._k, self._state, self._current[0])
        components = self._observation_components()
        obs = np.array(components, dtype=np.float32)
        info = self._info(components)
        if self.render_mode == "human":
            self.render()
        return obs, info

    @staticmethod
    def _initial_state(eta, velocity_ground, current_ned) -> list:
        """[x, y, z, psi, u_r, v_r, w_r, r] with nu_r = R(psi)^T (v - v_c) and r = 0."""
        rel = np.asarray(velocity_ground, float) - current_ned
        body = to_body(rel, math.cos(eta[3]), math.sin(eta[3]))
        return [*map(float, eta), *body.tolist(), 0.0]

    def step(self, action):
        # One vehicle on Python floats throughout (bauv_env.elementwise): the same equations
        # as the vector env's arrays, with the same bits, at a fraction of numpy's cost.
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        previous = self._action
        a = action_components(action)
        cfg = self.config
        # actuators: normalised command -> fin forces, one per hull sub-step
        self._actuator_state, tau_sub = self.actuator.step_components(
            self._actuator_state, a, self._state[4]
        )
        self._tau = mean_over_substeps(tau_sub)
        # plant: hull + current over one control step
        current = self._current_rows[self._k]
        if self.linear_hull is not None:
            s = self._state
            eta, nu = self.linear_hull.step(
                np.array(s[:4]), np.array(s[4:]), np.array(self._tau), current
            )
            self._state = [*eta.tolist(), *nu.tolist()]
        else:
            self._state = self.hull.step(self._state, tau_sub, current, cfg.dt / len(tau_sub))
        self._k = k = self._k + 1
        self._action = a
        if k + cfg.n_preview * cfg.preview_steps >= self.table.size:
            self.table.ensure(k + cfg.n_preview * cfg.preview_steps)
        if k >= len(self._current_rows):
            self._extend_current()

        components = self._observation_components()
        obs = np.array(components, dtype=np.float32)
        s = self._state
        x, y, z = self.table.position_rows[k]
        error = (x - s[0], y - s[1], z - s[2])
        # A finite sum can only come from finite components (a NaN or inf propagates).
        finite = math.isfinite(sum(s)) or all(map(math.isfinite, s))
        if finite:
            reward = tracking_reward(error, components[3], a, previous, cfg.reward)
            ex, ey, ez = error
            terminated = math.sqrt(ex * ex + ey * ey + ez * ez) > cfg.max_error
        else:
            reward, terminated = -1.0, True
        if self._renderer is not None:
            self._renderer.record(k, self._state, self._current[k])
            if self.render_mode == "human":
                self.render()
        return obs, reward, terminated, False, self._info(components)

    def _extend_current(self):
        # Beyond the tabulated horizon (no TimeLimit): continue the realisation, same RNG.
        self._current, self._current_end = extend_current(
            self.config, self.np_random, self._current, self._current_end, self._k + 1
        )
        self._current_rows = self._current.tolist()

    def _observation_components(self) -> list:
        cfg, k, tab = self.config, self._k, self.table
        positions = tab.position_rows
        preview = [positions[k + j * cfg.preview_steps] for j in range(1, cfg.n_preview + 1)]
        return observation_components(
            self.layout,
            self._state,
            positions[k],
            tab.velocity_rows[k],
            tab.acceleration_rows[k],
            preview,
            self._current_rows[k],
            self._action,
        )

    def _info(self, components) -> dict:
        s, k = self._state, self._k
        x, y, z, psi = s[0], s[1], s[2], s[3]
        current = self._current_rows[k]
        px, py, pz = self.table.position_rows[k]
        # One array, handed out as slices (one allocation instead of eight; the slices of a
        # step's info share it, and a new one is made at every step).
        values = np.array(
            [
                x, y, z,
                px, py, pz,
                px - x, py - y, pz - z,
                *ground_velocity_body(self.layout, s, components, current),
                *self._tau,
                *current,
                *self._action,
            ]
        )  # fmt: skip
        return {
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
