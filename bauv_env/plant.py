"""The true plant and the measurement of an episode under a scenario (:mod:`bauv_env.scenario`).

:meth:`bauv_env.step.TaskModel.step` takes a ``plant``: None for the nominal task (the step is
then today's, bit for bit), else the episode's departures from it:

* ``hull``: the true hull (a :class:`bauv_env.hull.HullModel` for one vehicle, a
  :class:`HullBatch` of per-vehicle coefficients for N), or ``linear_hull`` with ``linear=True``;
* ``fins``: (e_X, e_YN, k, e_Z, mask): the delivered force of every actuator mode becomes
  X' = e_X X + k N, Y' = e_YN Y, Z' = e_Z Z, N' = e_YN N (:func:`fin_forces`);
* ``sensor``: the measurement, ``measure``'s noisy state and current, delayed by whole control
  steps (a ring of past measurements).

What one step computes is written once (:func:`fin_forces`, :func:`measure`) over
:mod:`bauv_env.elementwise`; only the containers differ: :func:`episode_plant` builds one
vehicle's (floats), :class:`BatchPlant` N vehicles' (arrays of shape (N,), one scenario each,
set per sub-env at its reset). ``mask`` (N,) marks the vehicles a departure applies to in a
mixed batch (None: all of them); the others keep the nominal values through ``where``, so a
sub-env of a batch and a single env with the same scenario agree bit for bit.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cached_property

import numpy as np

from .hull import HullModel, LinearHull, hull_coefficients, make_rhs
from .params import CurrentParams, HullParams
from .scenario import FIELD_GROUPS, FIELD_NAMES, Scenario

__all__ = [
    "EpisodePlant",
    "BatchPlant",
    "HullBatch",
    "LinearHullBatch",
    "episode_plant",
    "fin_forces",
    "measure",
    "draw_noise",
    "extend_noise",
    "NOISE_COMPONENTS",
    "true_hull",
    "episode_current",
    "fin_coefficients",
    "noise_scales",
    "check_scenario_source",
]

# The measurement errors, one column each of a noise table: [x, y, z, psi, u_r, v_r, w_r,
# current N, current E] (m, m, m, rad, m/s x 3, m/s x 2).
NOISE_COMPONENTS = 9


# -- how a scenario's fields enter the plant ---------------------------------------------------


def true_hull(scenario: Scenario, hull: HullParams) -> HullParams:
    """The true plant's hull: ``hull`` with the scenario's scales and x_g offset."""
    s = scenario
    changes = {}
    if s.mass_scale != 1.0:
        changes.update(m=hull.m * s.mass_scale, I_x=hull.I_x * s.mass_scale)
        changes["I_z"] = hull.I_z * s.mass_scale
    if s.added_mass_scale != 1.0:
        for k in ("X_udot", "Y_vdot", "Z_wdot", "N_rdot"):
            changes[k] = getattr(hull, k) * s.added_mass_scale
    if s.linear_damping_scale != 1.0:
        for k in ("X_u", "Y_v", "Z_w", "N_r"):
            changes[k] = getattr(hull, k) * s.linear_damping_scale
    if s.quadratic_damping_scale != 1.0:
        changes["X_uu"] = hull.X_uu * s.quadratic_damping_scale
    if s.x_g_offset != 0.0:
        changes["x_g"] = hull.x_g + s.x_g_offset
    if not changes:
        return hull
    try:
        return replace(hull, **changes)
    except ValueError as err:
        given = {f: getattr(s, f) for f in FIELD_NAMES if FIELD_GROUPS[f] == "hull"}
        raise ValueError(f"Scenario hull fields {given} give an invalid hull: {err}") from None


def episode_current(scenario: Scenario, mode: str, params: CurrentParams):
    """(mode, CurrentParams, turn rate rad/s) of the episode's current: the env's ``mode``
    and ``params`` with the scenario's current fields."""
    s = scenario
    mode = s.current or mode
    changes = {
        k: v
        for k, v in (("speed", s.current_speed), ("direction", s.current_direction))
        if v is not None
    }
    if s.current_std is not None:
        changes["std"] = s.current_std
    unused = [
        n
        for n, k in (
            ("current_speed", "speed"),
            ("current_direction", "direction"),
            ("current_std", "std"),
        )
        if k in changes
    ]
    if s.current_turn_rate != 0.0:
        unused.append("current_turn_rate")
    if mode == "none" and unused:
        raise ValueError(
            f"Scenario.{unused[0]} = {getattr(s, unused[0])!r} has no effect with current="
            "'none': set Scenario.current to 'constant' or 'gauss-markov'"
        )
    if mode == "constant" and "std" in changes:
        raise ValueError(
            f"Scenario.current_std = {s.current_std!r} has no effect with current='constant': "
            "set Scenario.current='gauss-markov'"
        )
    if changes:
        try:
            params = replace(params, **changes)
        except ValueError as err:
            raise ValueError(f"Scenario current fields {changes}: {err}") from None
    return mode, params, s.current_turn_rate


def fin_coefficients(scenario: Scenario, yaw_lever_arm: float) -> tuple[float, float, float, float]:
    """(e_X, e_YN, k, e_Z) of the delivered force: X' = e_X X + k N, Y' = e_YN Y,
    Z' = e_Z Z, N' = e_YN N (docs/scenarios.md).

    The dorsal pair's fins to port and starboard, of efficiencies e_p and e_s, deliver the
    lateral force and the yaw moment (e_p + e_s) / 2 of the nominal pair's; their fore-aft
    components no longer cancel and leave the surge force (e_p - e_s) / 2 x N / l.
    """
    s = scenario
    e_p, e_s = s.dorsal_port_efficiency, s.dorsal_starboard_efficiency
    return (
        s.caudal_efficiency,
        0.5 * (e_p + e_s),
        (e_p - e_s) / (2.0 * yaw_lever_arm),
        s.heave_efficiency,
    )


def noise_scales(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(scales (9,), offsets (9,)) of the measurement errors [x, y, z, psi, u_r, v_r, w_r,
    current N, current E]: error = offset + scale x N(0, 1)."""
    s = scenario
    p, v = s.position_noise, s.velocity_noise
    scales = np.array(
        [p, p, s.depth_noise, s.heading_noise, v, v, v, s.current_noise, s.current_noise]
    )
    offsets = np.zeros(9)
    offsets[7:] = s.current_bias_north, s.current_bias_east
    return scales, offsets


def check_scenario_source(source, mode: str, params: CurrentParams, hull: HullParams) -> None:
    """Check at construction what a draw could otherwise fail on at a reset: the true hull
    (at every corner of a distribution's hull ranges) and the current's fields."""
    items = source if isinstance(source, tuple) else (source,)
    for item in items:
        if item is None:
            continue
        if isinstance(item, Scenario):
            true_hull(item, hull)
            episode_current(item, mode, params)
            continue
        for corner in item.corners("hull"):
            true_hull(corner, hull)
        for corner in item.corners("current"):
            episode_current(corner, mode, params)


def fin_forces(tau_sub, fins, ops):
    """The forces the fins deliver under a scenario, per hull sub-step (4 components each).

    ``fins`` = (e_X, e_YN, k, e_Z, mask) (:func:`bauv_env.scenario.fin_coefficients`; floats or
    arrays), ``tau_sub`` the actuator's nominal forces (an iterable of 4-component forces).
    """
    e_x, e_yn, k, e_z, mask = fins
    out = []
    for X, Y, Z, N in tau_sub:
        f = (e_x * X + k * N, e_yn * Y, e_z * Z, e_yn * N)
        if mask is not None:
            f = tuple(ops.where(mask, a, b) for a, b in zip(f, (X, Y, Z, N), strict=True))
        out.append(f)
    return out


def measure(state, current, noise, mask, ops):
    """(measured state, measured current): the state [x, y, z, psi, u_r, v_r, w_r, r] and the
    NED current plus the errors ``noise`` (9 components, :data:`NOISE_COMPONENTS`; the yaw rate
    and the vertical current are measured exactly)."""
    m = [
        state[0] + noise[0],
        state[1] + noise[1],
        state[2] + noise[2],
        state[3] + noise[3],
        state[4] + noise[4],
        state[5] + noise[5],
        state[6] + noise[6],
        state[7],
    ]
    c = [current[0] + noise[7], current[1] + noise[8], current[2]]
    if mask is not None:
        m = [ops.where(mask, a, b) for a, b in zip(m, state, strict=True)]
        c = [ops.where(mask, a, b) for a, b in zip(c, current, strict=True)]
    return m, c


def draw_noise(rng: np.random.Generator, n_rows: int, scenario: Scenario) -> np.ndarray:
    """The measurement errors of ``n_rows`` control steps, (n_rows, 9): offset + scale N(0, 1)."""
    scales, offsets = noise_scales(scenario)
    return offsets + scales * rng.standard_normal((n_rows, NOISE_COMPONENTS))


def extend_noise(rng, table: np.ndarray, n_rows: int, scenario: Scenario) -> np.ndarray:
    """Continue ``table`` to at least ``n_rows`` rows, doubling it each time (the single env
    when an episode outruns it, the vector env at a reset: the same draws)."""
    while len(table) < n_rows:
        table = np.concatenate([table, draw_noise(rng, len(table), scenario)])
    return table


class EpisodePlant:
    """One vehicle's departures from the nominal plant (fields as the module docstring)."""

    __slots__ = ("hull", "linear_hull", "fins", "sensor")

    def __init__(self, hull=None, linear_hull=None, fins=None, sensor=None):
        self.hull, self.linear_hull, self.fins, self.sensor = hull, linear_hull, fins, sensor

    def __getstate__(self):
        return {k: getattr(self, k) for k in self.__slots__}

    def __setstate__(self, state):
        for k, v in state.items():
            setattr(self, k, v)


def episode_plant(config, scenario: Scenario) -> EpisodePlant | None:
    """The plant of one vehicle under ``scenario`` (None where nothing of it differs)."""
    differs = scenario.differs
    plant = EpisodePlant()
    if "hull" in differs:
        params = true_hull(scenario, config.hull)
        if config.linear:
            plant.linear_hull = LinearHull(params, dt=config.dt)
        else:
            plant.hull = HullModel(params, munk=config.munk)
    if "fins" in differs:
        plant.fins = (*fin_coefficients(scenario, config.dorsal.yaw_lever_arm), None)
    if "sensing" in differs:
        plant.sensor = ScalarSensor(scenario.sensing_delay)
    if plant.hull is plant.linear_hull is plant.fins is plant.sensor is None:
        return None
    return plant


class ScalarSensor:
    """One vehicle's measurements of the last ``delay`` + 1 control steps (a ring)."""

    mask = None

    def __init__(self, delay: int):
        self.delay = delay
        self._ring = [None] * (delay + 1)
        self._p = 0

    def fill(self, measurement, columns=None):
        """Start an episode: every slot holds the first measurement."""
        self._ring = [measurement] * (self.delay + 1)
        self._p = 0

    def push(self, measurement):
        self._p = (self._p + 1) % (self.delay + 1)
        self._ring[self._p] = measurement

    def read(self):
        """The measurement ``delay`` steps old: (state 8 components, current 3)."""
        return self._ring[(self._p - self.delay) % (self.delay + 1)]


class ArraySensor:
    """N vehicles' measurements of the last ``max_delay`` + 1 steps, each read at its own delay."""

    def __init__(self, n: int, max_delay: int):
        self.size = max_delay + 1
        self._ring = np.zeros((self.size, 11, n))
        self._p = 0
        self._columns = np.arange(n)
        self.delays = np.zeros(n, dtype=np.int64)
        self.active = np.zeros(n, dtype=bool)
        self.mask = self.active.copy()

    def set(self, i: int, scenario: Scenario):
        on = "sensing" in scenario.differs
        self.active[i] = on
        self.delays[i] = scenario.sensing_delay if on else 0
        self.mask = None if self.active.all() else self.active.copy()

    def fill(self, measurement, columns):
        """Start the episodes of ``columns`` (a mask or indices): all their slots hold the
        first measurement."""
        m = np.array([*measurement[0], *measurement[1]])
        self._ring[:, :, columns] = m[:, columns]

    def push(self, measurement):
        self._p = (self._p + 1) % self.size
        self._ring[self._p] = np.array([*measurement[0], *measurement[1]])

    def read(self):
        if self.size == 1:
            rows = self._ring[0]
        else:
            rows = self._ring[(self._p - self.delays) % self.size, :, self._columns].T
        return list(rows[:8]), list(rows[8:])


class HullBatch:
    """N nonlinear hulls with their own parameters: :func:`bauv_env.hull.make_rhs` on
    coefficient arrays of shape (N,), stepped by :meth:`bauv_env.hull.HullModel.step`."""

    step = HullModel.step

    def __init__(self, nominal: HullModel, n: int):
        self.munk, self.surge_quadratic = nominal.munk, nominal.surge_quadratic
        self.coefficients = tuple(np.full(n, c) for c in nominal._coefficients)

    @cached_property
    def rhs(self):
        return make_rhs(self.coefficients, self.munk)

    def set(self, i: int, params) -> None:
        for array, c in zip(
            self.coefficients,
            hull_coefficients(params, self.munk, self.surge_quadratic),
            strict=True,
        ):
            array[i] = c  # in place: the closure holds these arrays

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "rhs"}


class LinearHullBatch:
    """N linearised hulls (:class:`bauv_env.hull.LinearHull`), one ZOH matrix pair each."""

    def __init__(self, nominal: LinearHull, n: int):
        self.u0, self.dt = nominal.u0, nominal.dt
        Ad, Bd = nominal.discrete
        self.Ad = np.repeat(Ad[None], n, axis=0)
        self.Bd = np.repeat(Bd[None], n, axis=0)

    def set(self, i: int, params) -> None:
        self.Ad[i], self.Bd[i] = LinearHull(params, u0=self.u0, dt=self.dt).discrete

    def step(self, eta, nu_r, tau, current_ned):
        s = np.concatenate([eta, nu_r], axis=-1)
        w = np.concatenate([tau, current_ned], axis=-1)
        s_next = np.einsum("nij,nj->ni", self.Ad, s) + np.einsum("nij,nj->ni", self.Bd, w)
        return s_next[..., :4], s_next[..., 4:]


class BatchPlant:
    """N vehicles' departures, for the groups (:data:`bauv_env.scenario.SCENARIO_GROUPS`) that
    the env's scenarios may change; :meth:`set` gives sub-env i its scenario at its reset."""

    def __init__(self, config, model, n: int, groups, max_delay: int):
        self.config = config
        self.hull = self.linear_hull = self.fins = self.sensor = None
        self._hull = None
        if "hull" in groups:
            if config.linear:
                self._hull = self.linear_hull = LinearHullBatch(model.linear_hull, n)
            else:
                self._hull = self.hull = HullBatch(model.hull, n)
        self._fins = None
        if "fins" in groups:
            self._fins = [np.ones(n), np.ones(n), np.zeros(n), np.ones(n)]
            self._fins_active = np.zeros(n, dtype=bool)
        if "sensing" in groups:
            self.sensor = ArraySensor(n, max_delay)

    def set(self, i: int, scenario: Scenario) -> None:
        cfg, differs = self.config, scenario.differs
        if self._hull is not None:
            self._hull.set(i, true_hull(scenario, cfg.hull))
        if self._fins is not None:
            coefficients = fin_coefficients(scenario, cfg.dorsal.yaw_lever_arm)
            for array, c in zip(self._fins, coefficients, strict=True):
                array[i] = c
            active = self._fins_active
            active[i] = "fins" in differs
            if not active.any():
                self.fins = None
            else:
                self.fins = (*self._fins, None if active.all() else active.copy())
        if self.sensor is not None:
            self.sensor.set(i, scenario)
