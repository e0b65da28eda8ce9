"""One control step of the task, written once for one vehicle and for N.

The composition every step runs, along the data flow::

    action -> actuators (fin forces, one per hull sub-step) -> hull + current (RK4 over dt)
           -> observation -> reward and termination

is :meth:`TaskModel.step`: state and exogenous signals in, new state and outputs out, with no
RNG, no tables and no gymnasium. :class:`bauv_env.env.BAUVEnv` runs it on Python floats
(``ops=SCALAR``: one vehicle is 4 to 30 numbers, where a numpy call costs more than the
arithmetic) and :class:`bauv_env.vector_env.BAUVVectorEnv` on numpy arrays of shape (N,)
(``ops=ARRAY``). Both go through the same IEEE operations (:mod:`bauv_env.elementwise`), so
sub-env i of a vector env and a single env seeded alike agree bit for bit. The envs keep what is
theirs: spaces, RNG, reset, the reference and current tables, info, rendering, autoreset.

The state is the hull's [x, y, z, psi, u_r, v_r, w_r, r] (NED position and heading; velocity
relative to the water, body frame), the actuator's own state and the last action. Forms by
``ops``: a list of 8 floats or an (8, N) array; the actuator's list or (N, state_size) array;
4 floats or an (N, 4) array.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .elementwise import ARRAY, SCALAR
from .observation import observation_components, to_body
from .plant import fin_forces, measure
from .reward import tracking_reward
from .task import TaskConfig

_TWO_PI = 2 * math.pi

__all__ = [
    "Signals",
    "StepResult",
    "TaskModel",
    "make_signals",
    "initial_state",
    "mean_over_substeps",
]


class Signals(NamedTuple):
    """The exogenous signals at one control time t_k (3 components each, NED).

    ``position``, ``velocity``, ``acceleration``: the reference at t_k; ``preview``: the
    reference positions at t_k + j T_p, j = 1..n_preview; ``current``: the current at t_k;
    ``noise``: the measurement errors at t_k (9 components, :mod:`bauv_env.plant`), or None
    where the episode's sensors are exact.
    """

    position: tuple
    velocity: tuple
    acceleration: tuple
    preview: list
    current: tuple
    noise: tuple | None = None


class StepResult(NamedTuple):
    """What :meth:`TaskModel.step` returns (forms as in the module docstring)."""

    state: list | np.ndarray  # hull state after the step
    actuator_state: list | np.ndarray
    tau: tuple  # 4 components: the force delivered, mean over the step (N, N, N, N m)
    components: list  # the observation, component by component in layout order
    reward: float | np.ndarray
    terminated: bool | np.ndarray  # physical failure: error beyond max_error or a non-finite state


# NamedTuple's own constructor is a Python function (~0.5 us, measured: as much as 5 % of a
# single-env step); tuple.__new__ builds the same object directly. Both classes are
# constructed here only.
_tuple_new = tuple.__new__


def make_signals(position, velocity, acceleration, preview, current, noise=None) -> Signals:
    """:class:`Signals` from its fields, at the cost of a plain tuple."""
    return _tuple_new(Signals, (position, velocity, acceleration, preview, current, noise))


def initial_state(eta, velocity_ground, current_ned) -> list:
    """[x, y, z, psi, u_r, v_r, w_r, r] with nu_r = R(psi)^T (v - v_c) and r = 0 (8 floats).

    ``eta`` = [x, y, z, psi] (m, rad), ``velocity_ground`` the NED ground velocity (m/s),
    ``current_ned`` the current (m/s) at t = 0.
    """
    rel = np.asarray(velocity_ground, float) - current_ned
    body = to_body(rel, math.cos(eta[3]), math.sin(eta[3]))
    return [*map(float, eta), *body.tolist(), 0.0]


def mean_over_substeps(tau_sub):
    """The mean of the sub-step forces (4 components each), summed in sub-step order.

    The delivered force ``info["tau"]``: one sub-step except for the resolved fins. Components
    may be floats or arrays; the explicit order keeps one vehicle and a batch bitwise equal.
    """
    if len(tau_sub) == 1:
        return tuple(tau_sub[0])
    total = tuple(tau_sub[0])
    for tau in tau_sub[1:]:
        total = tuple(t + f for t, f in zip(total, tau, strict=True))
    n = len(tau_sub)
    return tuple(t / n for t in total)


# -- the two forms of the actuator call and of the state ------------------------------------
# The actuator has a float path (step_components) and an array path (step_trusted) with the
# same bits (tests/test_actuators.py); the hull and the observation take components directly.


def _actuate_floats(actuator, state, action, inflow_speed):
    new, tau_sub = actuator.step_components(state, action, inflow_speed)
    return new, tau_sub, action


def _actuate_arrays(actuator, state, action, inflow_speed):
    new, tau_sub = actuator.step_trusted(state, action, inflow_speed)
    # (n_sub, 4, N), contiguous rows, for the component-wise hull equations
    return new, np.ascontiguousarray(tau_sub.transpose(1, 2, 0)), list(action.T)


# The episode's end: physical failure, the position error beyond max_error, or a state that is
# no longer finite, which also gets a reward of -1, below any finite step's reward (whose floor
# is -(effort + smoothness), -0.1 by default). (reward, terminated) from the step's numbers.


def _outcome_floats(state, distance, reward, max_error):
    # A finite sum can only come from finite components (a NaN or inf propagates); the
    # component check is for a sum that overflows.
    if math.isfinite(sum(state)) or all(map(math.isfinite, state)):
        return reward, distance > max_error
    return -1.0, True


def _outcome_arrays(state, distance, reward, max_error):
    finite = np.isfinite(state).all(axis=0)
    return np.where(finite, reward, -1.0), ~finite | (distance > max_error)


class TaskModel:
    """The objects one step runs, built once from a :class:`bauv_env.task.TaskConfig`.

    ``ops`` is :data:`bauv_env.elementwise.SCALAR` (one vehicle on floats) or ``ARRAY``
    (N vehicles, arrays of shape (N,)).
    """

    def __init__(self, config, ops=SCALAR):
        if not isinstance(config, TaskConfig):
            raise TypeError(
                f"config must be a TaskConfig (bauv_env.task.make_config), got {config!r}"
            )
        if ops is not SCALAR and ops is not ARRAY:
            raise ValueError(f"ops must be elementwise.SCALAR or elementwise.ARRAY, got {ops!r}")
        self.config = config
        self.ops = ops
        self.layout = config.layout
        self.actuator = config.make_actuator()
        self.hull, self.linear_hull = config.make_hull()
        self._scalar = ops is SCALAR
        self._actuate = _actuate_floats if self._scalar else _actuate_arrays
        self._components = _same if self._scalar else _rows_of_transpose
        self._outcome = _outcome_floats if self._scalar else _outcome_arrays

    def initial_actuator_state(self, batch_shape=()):
        """The actuator at rest: a list (one vehicle) or an array ``batch_shape + (k,)``."""
        state = self.actuator.initial_state(batch_shape)
        return state.tolist() if self._scalar else state

    def observe(self, state, action, signals: Signals, plant=None) -> list:
        """The observation components of ``state`` at ``signals``' time, ``action`` the last
        action (in the env's form: 4 floats or an (N, 4) array). With a ``plant`` that has a
        sensor (:mod:`bauv_env.plant`), what it measured last (:meth:`start_sensor` at a
        reset, then every :meth:`step`), delayed as it is."""
        if plant is None or plant.sensor is None:
            return self._observe(state, self._components(action), signals)
        measured, current = plant.sensor.read()
        return self._observe(measured, self._components(action), signals, current)

    def start_sensor(self, plant, state, signals: Signals, columns=None) -> None:
        """Fill the sensor's past with the first measurement of an episode (the vector env:
        of the sub-envs ``columns``)."""
        sensor = plant.sensor
        sensor.fill(measure(state, signals.current, signals.noise, sensor.mask, self.ops), columns)

    def _observe(self, state, action_components, signals: Signals, current=None) -> list:
        return observation_components(
            self.layout,
            state,
            signals.position,
            signals.velocity,
            signals.acceleration,
            signals.preview,
            signals.current if current is None else current,
            action_components,
            ops=self.ops,
        )

    def step(
        self, state, actuator_state, action, previous_action, current, signals: Signals, plant=None
    ):
        """Advance one control step.

        The inputs are trusted (this runs at every env step): ``action`` is the checked and
        clipped action (:func:`bauv_env.actions.action_components` for one vehicle,
        :func:`~bauv_env.actions.check_action` for a batch) and
        ``previous_action`` the one before it (for the reward's smoothness term), each 4 floats
        or an (N, 4) array; ``current`` the current (3 components, NED m/s) at the present time
        t_k, held over the step; ``signals`` the exogenous signals at t_{k+1}, where the step
        lands (the observation and the reward are taken there); ``plant`` the episode's
        scenario (:mod:`bauv_env.plant`; None: the nominal task). The reward and the
        termination are the true state's; the observation is what the sensors measure.
        """
        cfg, ops = self.config, self.ops
        actuator_state, tau_sub, a = self._actuate(self.actuator, actuator_state, action, state[4])
        hull, linear_hull, sensor = self.hull, self.linear_hull, None
        if plant is not None:
            if plant.fins is not None:
                tau_sub = fin_forces(tau_sub, plant.fins, ops)
            if plant.hull is not None:
                hull = plant.hull
            if plant.linear_hull is not None:
                linear_hull = plant.linear_hull
            sensor = plant.sensor
        tau = mean_over_substeps(tau_sub)
        if linear_hull is not None:
            state = self._linear_step(linear_hull, state, tau, current)
        else:
            state = hull.step(state, tau_sub, current, cfg.dt / len(tau_sub), ops=ops)
            if not self._scalar:
                state = np.array(state)
        if sensor is None:
            components = self._observe(state, a, signals)
            heading_error = components[3]
        else:
            sensor.push(measure(state, signals.current, signals.noise, sensor.mask, ops))
            measured, measured_current = sensor.read()
            components = self._observe(measured, a, signals, measured_current)
            # the true heading error, as observation_components forms it (psi_ref = 0)
            heading_error = (0.0 - state[3] + math.pi) % _TWO_PI - math.pi
        px, py, pz = signals.position
        ex, ey, ez = px - state[0], py - state[1], pz - state[2]
        distance = ops.sqrt(ex * ex + ey * ey + ez * ez)
        reward = tracking_reward(
            distance, heading_error, a, self._components(previous_action), cfg.reward, ops=ops
        )
        reward, terminated = self._outcome(state, distance, reward, cfg.max_error)
        return _tuple_new(StepResult, (state, actuator_state, tau, components, reward, terminated))

    def _linear_step(self, linear_hull, state, tau, current):
        # The exact ZOH step of the linearised hull, on (..., k) arrays: a matrix product, so
        # one vehicle and a batch can differ in the last bits (the sums run in another order).
        s = np.asarray(state)
        eta, nu = linear_hull.step(s[:4].T, s[4:].T, np.stack(tau, axis=-1), np.asarray(current).T)
        s = np.concatenate([eta, nu], axis=-1).T
        return s.tolist() if self._scalar else s


def _same(a):
    """One vehicle's action: already its 4 components (floats)."""
    return a


def _rows_of_transpose(a) -> list:
    """The 4 components (arrays of shape (N,)) of an (N, 4) batch of actions."""
    return list(a.T)
