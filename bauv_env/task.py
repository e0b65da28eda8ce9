"""The task an env runs: its validated configuration and its exogenous signals.

Both envs (:class:`bauv_env.env.BAUVEnv` and :class:`bauv_env.vector_env.BAUVVectorEnv`) are
built from one :class:`TaskConfig`, so their keyword arguments, validation and defaults cannot
drift apart. The reference and the current do not depend on the vehicle, so they are tabulated
on the control grid t_k = k dt when an episode starts (:class:`ReferenceTable`,
:func:`draw_current`) and looked up at each step.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field

import numpy as np

from .actuators import ACTUATOR_MODES, make_actuator
from .currents import check_current_mode, current_series, to_ned
from .hull import HullModel, LinearHull
from .observation import ObservationLayout, make_layout
from .params import CaudalFinParams, CurrentParams, DorsalFinParams, HullParams, SimParams
from .plant import check_scenario_source
from .reference_mix import ReferenceMix
from .references import Reference, make_reference
from .reward import RewardWeights
from .scenario import as_scenario_source, scenario_groups
from .validation import boolean, check_keywords, choice, describe, integer, real, real_array

__all__ = [
    "TaskConfig",
    "make_config",
    "check_task_keywords",
    "TASK_KEYWORDS",
    "ReferenceTable",
    "draw_current",
    "extend_current",
    "draw_start",
    "START_MODES",
    "MAX_EPISODE_STEPS",
    "MAX_PREVIEW_STEPS",
    "MAX_PREVIEW_POINTS",
    "MAX_SUBSTEPS",
    "MAX_VECTOR_TABLE_BYTES",
    "CALLABLE_CHUNK_STEPS",
    "REFERENCE_WINDOW_STEPS",
    "check_vector_size",
    "initial_offsets",
]

START_MODES = ("rest", "on_reference")

# -- Bounds on the parameters that size an env's tables and its step, checked by make_config
# (and, for the vector env's batch, check_vector_size) before anything is tabulated.
#
# Control steps in one episode, one period of the reference over dt. An env tabulates the
# reference and the current on every control step of an episode, as arrays and as lists of
# Python floats: measured 0.9 kB a step in all, so 10**6 steps take 0.9 GB, 3.5 s to build the
# single env and 4.5 s a reset (gauss-markov current). The default tasks have 838 to 1676
# steps; dt = 1e-5 asked for 8.4 million (36 s and 7.5 GB), omega = 1e-300 for any memory.
MAX_EPISODE_STEPS = 10**6
# Control steps the preview reaches ahead of the present one (n_preview x preview_horizon / dt,
# default 60): tabulated beyond the episode's end, so bounded as the episode is.
MAX_PREVIEW_STEPS = 10**6
# Preview points (n_preview, default 3): each adds 3 entries to the observation; 100 points
# make an observation of 313 (a policy's input, not a table).
MAX_PREVIEW_POINTS = 100
# Hull sub-steps per control step of the time-resolved fins (20 per period of the fastest
# fin's f_max; 6 by default). Each integrates the foils and the hull (about 0.4 ms here), so
# 1000 make a control step of about half a second: more is no simulation one can run.
MAX_SUBSTEPS = 1000
# The actuator modes that resolve the flapping cycle (and so get TaskConfig.substeps > 1).
RESOLVED_MODES = ("fins-resolved", "fins-linear-resolved")
# The vector env tabulates every sub-env's current over its whole horizon at once:
# num_envs x (max_episode_steps + preview reach + 1) x 3 float64. 4 GiB is 100 000 envs at
# the default horizon; an --n-envs 200000 asked for 8.3 GB.
MAX_VECTOR_TABLE_BYTES = 4 * 2**30
# A user callable is evaluated once per control time (Python, scalar t), so the single env
# tabulates it lazily: at construction the preview's reach plus this many steps (5 s at the
# default dt), then doubling as the episode runs on (ReferenceTable.ensure). The named
# references are vectorised and tabulated over the whole horizon at once.
CALLABLE_CHUNK_STEPS = 100
# A reference drawn per episode (trajectory="mix") differs between the vector env's sub-envs,
# so each has its own table: over a window of this many control steps (6.4 s at the default
# dt; the preview's reach beyond), tabulated again from the present step when the episode runs
# past it. (9 + 3 n_preview) x 129 float64, 18.6 kB a sub-env at the default preview, against
# 182 kB for a whole 60 s episode (186 MB at 1024 sub-envs, beside their 31 MB of current);
# a refill (about 0.1 ms, mostly the reference's evaluation) every 128 steps costs a few per
# cent of the vector step.
REFERENCE_WINDOW_STEPS = 128


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines a BAUV task; built and validated by :func:`make_config`.

    ``reference`` is the task's reference, or a :class:`bauv_env.reference_mix.ReferenceMix`
    from which the envs draw one per episode (:attr:`mix`)."""

    reference: Reference | ReferenceMix
    actuator: str = "fins"
    current: str = "none"
    dt: float = 0.05
    observe_current: bool = True
    n_preview: int = 3
    preview_steps: int = 20  # control steps between preview points (1 s at dt = 0.05)
    random_offset: float = 0.0
    start: str = "rest"
    munk: bool = False
    linear: bool = False
    max_error: float = 20.0
    hull: HullParams = field(default_factory=HullParams)
    caudal: CaudalFinParams = field(default_factory=CaudalFinParams)
    dorsal: DorsalFinParams = field(default_factory=DorsalFinParams)
    current_params: CurrentParams = field(default_factory=CurrentParams)
    reward: RewardWeights = field(default_factory=RewardWeights)
    # None, a Scenario, a ScenarioDistribution, or (vector env) one per sub-env (a tuple)
    scenario: object = None

    @property
    def mix(self) -> bool:
        """Whether the reference is drawn per episode (``trajectory="mix"``)."""
        return isinstance(self.reference, ReferenceMix)

    @property
    def layout(self) -> ObservationLayout:
        return make_layout(self.n_preview, self.observe_current)

    @property
    def episode_steps(self) -> int:
        """Control steps in one period of the reference (the registry's max_episode_steps)."""
        return math.ceil(self.reference.period / self.dt - 1e-9)

    @property
    def reach(self) -> int:
        """Control steps between the present step and the preview's last point."""
        return self.n_preview * self.preview_steps

    @property
    def horizon_steps(self) -> int:
        """Control steps tabulated at a reset: one period plus the preview's reach."""
        return self.episode_steps + self.reach

    @property
    def first_table_steps(self) -> int:
        """Rows the single env tabulates the reference on at construction: the whole horizon
        for a named (vectorised) reference; for a user callable, evaluated per t, what the
        first steps read (the preview's reach plus :data:`CALLABLE_CHUNK_STEPS`), extended as
        the episode runs on."""
        if getattr(self.reference, "fn", None) is None:
            return self.horizon_steps
        return min(self.horizon_steps, self.reach + CALLABLE_CHUNK_STEPS)

    def make_actuator(self):
        """The actuator of this task (:func:`bauv_env.actuators.make_actuator`)."""
        return make_actuator(
            self.actuator,
            caudal=self.caudal,
            dorsal=self.dorsal,
            rho=self.hull.rho,
            dt=self.dt,
            substeps=self.substeps,
        )

    def make_hull(self):
        """(nonlinear HullModel, LinearHull or None) of this task."""
        linear = LinearHull(self.hull, dt=self.dt) if self.linear else None
        return HullModel(self.hull, munk=self.munk), linear

    @property
    def substeps(self) -> int:
        """Hull RK4 sub-steps per control step: one, except where the fins resolve their cycle.

        The time-resolved fins hand the hull one force per sub-step of about 1/20 of the fastest
        flapping period, so that the ripple reaches the hull.
        """
        if self.actuator not in RESOLVED_MODES:
            return 1
        f_max = max(self.caudal.f_max, self.dorsal.f_max)
        return max(1, math.ceil(self.dt * f_max * 20))


def make_config(
    trajectory="lemniscate",
    *,
    actuator: str = "fins",
    current: str = "none",
    amplitude: float | None = None,
    omega: float | None = None,
    dt: float = SimParams.dt,
    observe_current: bool = True,
    n_preview: int = 3,
    preview_horizon: float = 1.0,
    random_offset: float = 0.0,
    start: str = "rest",
    munk: bool = False,
    linear: bool = False,
    max_error: float = 20.0,
    hull: HullParams | None = None,
    caudal: CaudalFinParams | None = None,
    dorsal: DorsalFinParams | None = None,
    current_params: CurrentParams | None = None,
    reward: RewardWeights | None = None,
    reference_kwargs: dict | None = None,
    scenario=None,
) -> TaskConfig:
    """Validate the env's keyword arguments and build a :class:`TaskConfig`.

    ``trajectory`` is a reference name (``bauv_env.references.REFERENCES``), ``"mix"`` (a
    reference drawn per episode, :class:`bauv_env.reference_mix.ReferenceMix`) or a callable
    t -> (position, velocity, acceleration); ``amplitude`` and ``omega`` override the
    reference's defaults (not the mix's: it draws them); ``preview_horizon`` is the time
    between preview points, in s; ``scenario`` what differs from the nominal vehicle and sea
    (:func:`bauv_env.scenario.as_scenario_source`).
    """
    choice("actuator", actuator, ACTUATOR_MODES)
    check_current_mode(current)
    choice("start", start, START_MODES)
    dt = real("dt", dt, positive=True)
    if dt > 1.0:
        raise ValueError(f"dt must be <= 1 s (the fins' dynamics are ~0.2 s), got {dt!r}")
    observe_current = boolean("observe_current", observe_current)
    munk, linear = boolean("munk", munk), boolean("linear", linear)
    n_preview = integer(
        "n_preview",
        n_preview,
        minimum=0,
        maximum=MAX_PREVIEW_POINTS,
        why="preview points, 3 observation entries each",
    )
    preview_horizon = real("preview_horizon", preview_horizon, positive=True)
    preview_steps = _preview_steps(preview_horizon, dt, n_preview)
    random_offset = real("random_offset", random_offset, nonneg=True)
    # inf: never terminate on the error (the step compares distance > max_error)
    max_error = real("max_error", max_error, positive=True, allow_inf=True)
    for name, value, cls in (
        ("hull", hull, HullParams),
        ("caudal", caudal, CaudalFinParams),
        ("dorsal", dorsal, DorsalFinParams),
        ("current_params", current_params, CurrentParams),
        ("reward", reward, RewardWeights),
    ):
        if value is not None and not isinstance(value, cls):
            raise TypeError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")
    caudal, dorsal = caudal or CaudalFinParams(), dorsal or DorsalFinParams()
    if actuator in RESOLVED_MODES:
        _check_substeps(caudal, dorsal, dt, actuator)

    if reference_kwargs is None:
        ref_kwargs = {}
    elif isinstance(reference_kwargs, dict) and all(isinstance(k, str) for k in reference_kwargs):
        ref_kwargs = dict(reference_kwargs)
    else:
        raise TypeError(
            "reference_kwargs must be a dict of the reference's keyword arguments by name, "
            f"got {describe(reference_kwargs)}"
        )
    if amplitude is not None:
        ref_kwargs["amplitude"] = real("amplitude", amplitude, positive=True)
    if omega is not None:
        ref_kwargs["omega"] = real("omega", omega, positive=True)
    if isinstance(trajectory, (Reference, ReferenceMix)) and ref_kwargs:
        raise ValueError(
            f"{', '.join(ref_kwargs)} cannot override a Reference instance "
            f"(trajectory={trajectory!r}), which carries its own values: pass the reference's "
            f"name (trajectory={trajectory.name!r}) with the overrides, or build the instance "
            "with them"
        )
    if callable(trajectory) and not isinstance(trajectory, Reference):
        unknown = set(ref_kwargs) - {"period"}
        if unknown:
            raise ValueError(
                f"{', '.join(sorted(unknown))} apply to named references; a callable trajectory "
                "defines its own (reference_kwargs may give its period, in s)"
            )
    reference = make_reference(trajectory, **ref_kwargs)
    _check_episode_steps(reference, dt, ref_kwargs)
    scenario = as_scenario_source(scenario)
    check_scenario_source(
        scenario, current, current_params or CurrentParams(), hull or HullParams()
    )
    return TaskConfig(
        reference=reference,
        actuator=actuator,
        current=current,
        dt=dt,
        observe_current=observe_current,
        n_preview=n_preview,
        preview_steps=preview_steps,
        random_offset=random_offset,
        start=start,
        munk=munk,
        linear=linear,
        max_error=max_error,
        hull=hull or HullParams(),
        caudal=caudal,
        dorsal=dorsal,
        current_params=current_params or CurrentParams(),
        reward=reward or RewardWeights(),
        scenario=scenario,
    )


def _steps(ratio: float) -> str:
    return f"{ratio:.4g}" if ratio < 1e6 or not math.isfinite(ratio) else f"{ratio:.3e}"


def _check_episode_steps(reference: Reference, dt: float, ref_kwargs: dict) -> None:
    """An episode (one period over dt) of 1 to MAX_EPISODE_STEPS control steps, computed in
    floats before anything is tabulated (an inf or a huge period never reaches ceil)."""
    period = reference.period
    ratio = period / dt
    if ratio - 1e-9 <= MAX_EPISODE_STEPS and math.ceil(ratio - 1e-9) >= 1:  # as episode_steps
        return
    given = "".join(f"{k} = {v!r}, " for k, v in ref_kwargs.items())
    raise ValueError(
        f"{given}dt = {dt!r} s give an episode (one period of the {reference.name} reference, "
        f"{period:.4g} s) of {_steps(ratio)} control steps; it must be 1 to {MAX_EPISODE_STEPS} "
        "control steps (every step of it is tabulated, ~0.9 kB each)"
    )


def _preview_steps(preview_horizon: float, dt: float, n_preview: int) -> int:
    """Control steps between preview points, with the preview's reach bounded."""
    ratio = preview_horizon / dt
    if ratio <= MAX_PREVIEW_STEPS:
        steps = max(1, round(ratio))
        if n_preview * steps <= MAX_PREVIEW_STEPS:
            return steps
    raise ValueError(
        f"preview_horizon = {preview_horizon!r} s with n_preview = {n_preview} and dt = {dt!r} s "
        f"reaches {_steps(n_preview * ratio)} control steps ahead "
        f"(n_preview x preview_horizon / dt, one interval {_steps(ratio)}); the preview must "
        f"reach at most {MAX_PREVIEW_STEPS} steps (the reference is tabulated that far beyond "
        "the episode's end)"
    )


def _check_substeps(
    caudal: CaudalFinParams, dorsal: DorsalFinParams, dt: float, actuator: str
) -> None:
    """The time-resolved fins' sub-steps per control step (TaskConfig.substeps) <= MAX_SUBSTEPS."""
    name, f_max = max((("caudal", caudal.f_max), ("dorsal", dorsal.f_max)), key=lambda p: p[1])
    need = dt * f_max * 20
    if need <= MAX_SUBSTEPS:
        return
    raise ValueError(
        f"{name}.f_max = {f_max!r} Hz with dt = {dt!r} s needs {_steps(need)} hull sub-steps per "
        f"control step with actuator={actuator!r} (20 per flapping period); at most "
        f"{MAX_SUBSTEPS} (f_max <= {MAX_SUBSTEPS / (20 * dt):g} Hz at this dt): each sub-step "
        "integrates the foils and the hull"
    )


def check_vector_size(config: TaskConfig, num_envs: int, max_episode_steps: int) -> None:
    """Bound the vector env's tables before it builds them: ``max_episode_steps`` as an
    episode (:data:`MAX_EPISODE_STEPS`), and every sub-env's current over its horizon
    (:data:`MAX_VECTOR_TABLE_BYTES`)."""
    if max_episode_steps > MAX_EPISODE_STEPS:
        raise ValueError(
            f"max_episode_steps must be <= {MAX_EPISODE_STEPS} (every step of an episode is "
            f"tabulated), got {max_episode_steps!r}"
        )
    # 3 current components per step, 9 measurement errors where the sensors may err, and (a
    # mix) the reference's observed rows (p, v, a, the preview points) over each one's window
    components = 3 + (9 if "sensing" in scenario_groups(config.scenario) else 0)
    nbytes = num_envs * (max_episode_steps + config.reach + 1) * components * 8
    if config.mix:
        window = min(max_episode_steps, REFERENCE_WINDOW_STEPS) + 1
        nbytes += num_envs * window * (9 + 3 * config.n_preview) * 8
    if nbytes > MAX_VECTOR_TABLE_BYTES:
        raise ValueError(
            f"num_envs = {num_envs} with max_episode_steps = {max_episode_steps} (and a preview "
            f"reach of {config.reach} steps) needs {nbytes / 1e9:.3g} GB for the sub-envs' "
            f"current, sensor-noise and reference tables; at most "
            f"{MAX_VECTOR_TABLE_BYTES / 2**30:g} GiB: "
            "use fewer envs or shorter episodes"
        )


# The keyword arguments every env id takes (make_config's, after the trajectory).
TASK_KEYWORDS: tuple[str, ...] = tuple(inspect.signature(make_config).parameters)[1:]


def check_task_keywords(owner: str, kwargs, extra=()) -> None:
    """Raise TypeError naming each keyword of ``kwargs`` that is not a task keyword (or one
    of ``extra``), with the valid names and the nearest one."""
    check_keywords(owner, kwargs, ("trajectory", *TASK_KEYWORDS, *extra))


class ReferenceTable:
    """The reference tabulated at t_k = k dt, extended in chunks as an episode runs on.

    ``position[k]``, ``velocity[k]``, ``acceleration[k]`` are (3,) arrays in NED;
    ``position_rows[k]`` (and ``velocity_rows``, ``acceleration_rows``) the same as lists of 3
    Python floats, which the single env reads at every step (indexing a list costs a tenth of
    indexing an array and converting the row). ``size`` is the number of rows tabulated:
    ``n_steps + 1`` at construction, more after :meth:`ensure`. A user callable is evaluated
    once per t (the same numbers however the rows are chunked).
    """

    def __init__(self, reference: Reference, dt: float, n_steps: int):
        self.reference = reference
        self.dt = dt
        self.position = np.zeros((0, 3))
        self.velocity = np.zeros((0, 3))
        self.acceleration = np.zeros((0, 3))
        self.size = 0
        self.ensure(n_steps)

    def ensure(self, k_max: int) -> None:
        """Make sure indices 0..k_max are tabulated."""
        n = len(self.position)
        if k_max < n:
            return
        k = np.arange(n, max(k_max + 1, 2 * n))
        t = k * self.dt
        if getattr(self.reference, "fn", None) is not None:  # a user callable: scalar t only
            rows = [self.reference(float(ti)) for ti in t]
            pos, vel, acc = (np.array([r[i] for r in rows]) for i in range(3))
        else:
            pos, vel, acc = self.reference(t)
        self.position = np.concatenate([self.position, pos])
        self.velocity = np.concatenate([self.velocity, vel])
        self.acceleration = np.concatenate([self.acceleration, acc])
        self.position_rows = self.position.tolist()
        self.velocity_rows = self.velocity.tolist()
        self.acceleration_rows = self.acceleration.tolist()
        self.size = len(self.position)


def draw_current(
    config: TaskConfig, rng: np.random.Generator, n_steps: int, start=None, spec=None, k0: int = 0
):
    """The episode's current over t_k, k = 0..n_steps: (NED (n_steps + 1, 3) m/s, end).

    Drawn from ``rng`` (its first draw at a reset). ``end`` = (V_c, beta_c) of the last sample;
    passing it back as ``start`` continues the same realisation (row 0 is then that sample),
    for an episode that runs past the tabulated horizon. ``spec`` = (mode, CurrentParams, turn
    rate rad/s) of a scenario (:func:`bauv_env.scenario.episode_current`; None: the
    config's); a turn adds rate x t_k to the direction, row 0 at step ``k0``.
    """
    mode, params, turn = (config.current, config.current_params, 0.0) if spec is None else spec
    speed, direction = current_series(mode, params, config.dt, n_steps, rng, start=start)
    end = (float(speed[-1]), float(direction[-1]))
    if turn != 0.0:
        direction = direction + turn * (config.dt * np.arange(k0, k0 + n_steps + 1))
    return to_ned(speed, direction), end


def extend_current(
    config: TaskConfig, rng: np.random.Generator, current, end, n_rows: int, spec=None
):
    """Continue ``current`` (rows, 3), whose last sample is ``end``, to at least ``n_rows``
    rows, doubling its length each time. Returns (current, end).

    The single env calls it when an episode outruns its table, the vector env at a reset when
    its episodes are longer than the single env's: both draw the same numbers.
    """
    while len(current) < n_rows:
        k0 = len(current) - 1
        more, end = draw_current(config, rng, len(current), start=end, spec=spec, k0=k0)
        current = np.concatenate([current, more[1:]])
    return current, end


def draw_start(
    config: TaskConfig, rng: np.random.Generator, table: ReferenceTable, offset=None, scenario=None
) -> tuple[np.ndarray, np.ndarray]:
    """Initial (eta, nu_r) after the current is drawn (second draw, only if random).

    ``rest``: at rest at the origin, as in the paper (at rest relative to the ground, so
    nu_r = -nu_c at t = 0); ``on_reference``: on the reference point with its velocity.
    ``offset`` (4,) [x, y, z, psi] is added; else ``config.random_offset`` > 0 draws x, y, z
    uniformly in [-random_offset, random_offset] m. A ``scenario``'s start fields are added
    last: its offset to eta, its initial velocity (body axes at the start heading) to the
    ground velocity.
    """
    eta = np.zeros(4)
    velocity_ground = np.zeros(3)
    if config.start == "on_reference":
        eta[:3] = table.position[0]
        velocity_ground = table.velocity[0].copy()
    if offset is not None:
        eta = eta + initial_offsets(offset)
    elif config.random_offset > 0:
        eta[:3] += rng.uniform(-config.random_offset, config.random_offset, 3)
    if scenario is not None and "start" in scenario.differs:
        s = scenario
        eta = eta + np.array([s.start_x, s.start_y, s.start_z, s.start_heading])
        c, sn = math.cos(eta[3]), math.sin(eta[3])
        u, v, w = s.start_u, s.start_v, s.start_w
        velocity_ground = velocity_ground + np.array([c * u - sn * v, sn * u + c * v, w])
    return eta, velocity_ground


def initial_offsets(value, num_envs: int | None = None) -> np.ndarray:
    """``options['initial_offset']`` as float64: [x, y, z, psi] (m, m, m, rad), shape (4,);
    or, for ``num_envs`` sub-envs, one for all or one each, broadcast to (num_envs, 4).

    Real numbers only (TypeError otherwise, :func:`bauv_env.validation.real_array`); a wrong
    shape or a non-finite value raise ValueError.
    """
    name = "options['initial_offset']"
    shapes = ((4,),) if num_envs is None else ((4,), (num_envs, 4))
    wanted = "(4,) [x, y, z, psi]" + ("" if num_envs is None else f" or ({num_envs}, 4)")
    offset = real_array(name, value, wanted)
    with np.errstate(over="ignore"):
        offset = offset.astype(np.float64)
    if offset.shape not in shapes:
        raise ValueError(f"{name} must have shape {wanted}, got shape {offset.shape}")
    if not np.all(np.isfinite(offset)):
        raise ValueError(f"{name} must be finite, got {describe(value)}")
    return offset if num_envs is None else np.broadcast_to(offset, (num_envs, 4))
