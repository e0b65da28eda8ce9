"""Reference trajectories with analytic velocity and acceleration, and a feasibility check.

Every reference maps time t (s, a float or an array of shape (n,)) to (position, velocity,
acceleration) in NED, each of shape (3,) or (n, 3), in m, m/s and m/s^2. Heading is held at
psi_ref = 0 for all of them (docs/model.md §5.1, departure D3: the only reading under which the
paper's tasks can be flown).

Defaults are those of docs/model.md §5.1: the paper's shapes, time-scaled so that the peak
force demand stays within 0.8 of what the fins can make along the path (docs/model.md §5.3: at
the paper's omega = 1 rad/s the lemniscate needs 20x the available thrust): omega = 0.125 rad/s
for the figure-eight, 0.14 for the circle, 0.15 for the helix. ``lawnmower`` is a survey
pattern kept out of the training mix (the held-out shape of docs/model.md §5.4);
:class:`SmoothRandom` is the mix's random smooth reference, drawn by
:mod:`bauv_env.reference_mix`, whose ``"mix"`` :func:`make_reference` also builds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .inverse_dynamics import inverse_dynamics
from .params import CAPACITIES, HullParams
from .validation import describe, did_you_mean, integer, real, real_array

__all__ = [
    "Reference",
    "Lemniscate",
    "PaperLemniscate",
    "Helix",
    "Circle",
    "Step",
    "Lawnmower",
    "SmoothRandom",
    "REFERENCES",
    "make_reference",
    "CallableReference",
    "force_demand",
    "feasibility",
    "max_time_scale",
]


def _t(t):
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"t must be finite, got {t!r}")
    return t


def _stack(x, y, z):
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def _check(obj, name, **bounds) -> None:
    """validation.real on the field ``name`` of the frozen ``obj``; stores the float."""
    value = real(f"{type(obj).__name__}.{name}", getattr(obj, name), **bounds)
    object.__setattr__(obj, name, value)


class Reference:
    """Base class: ``ref(t) -> (position, velocity, acceleration)``; ``period`` in s."""

    name: str = "reference"
    period: float = math.inf
    # A set-point task (the reference holds one point away from the start): scored by its step
    # response as well (rise and settling time, overshoot). Declared by the reference, never
    # guessed from the recorded data.
    set_point: bool = False

    def __call__(self, t):
        raise NotImplementedError


@dataclass(frozen=True)
class Lemniscate(Reference):
    """Figure-eight [A sin wt, A sin(wt/2), 0] through the origin (docs/model.md §5.1, §12).

    The default: A = 5 m, omega = 0.125 rad/s, period 4 pi / omega = 100.5 s.
    """

    amplitude: float = 5.0  # m, paper §4 ("5 units")
    # rad/s, docs/model.md §5.3: the paper's 1 rad/s is infeasible, and at 0.15 the surge demand
    # where the path turns back in x (u_r ~ 0) is 1.12x the caudal fin's capacity there; 0.125
    # keeps every channel within 0.8 of the fins' capacity along the path (0.78; computed,
    # bauv_env.feasibility.path_feasibility).
    omega: float = 0.125
    name = "lemniscate"

    def __post_init__(self):
        _check(self, "amplitude", positive=True)
        _check(self, "omega", positive=True)

    @property
    def period(self) -> float:
        return 4.0 * math.pi / self.omega

    def __call__(self, t):
        t = _t(t)
        A, w = self.amplitude, self.omega
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(0.5 * w * t), np.cos(0.5 * w * t)
        zero = np.zeros_like(t)
        return (
            _stack(A * s1, A * s2, zero),
            _stack(A * w * c1, 0.5 * A * w * c2, zero),
            _stack(-A * w * w * s1, -0.25 * A * w * w * s2, zero),
        )


@dataclass(frozen=True)
class PaperLemniscate(Reference):
    """The paper's literal [A cos wt, A sin(wt/2), 0] (§4).

    Not a figure-eight: cos wt = 1 - 2 sin^2(wt/2), so x = A - 2 y^2 / A, a parabolic arc flown
    back and forth, starting 5 m from a vehicle at rest at the origin (docs/model.md §5.1, §12).
    """

    amplitude: float = 5.0  # m
    omega: float = 0.125  # rad/s, as Lemniscate
    name = "paper_literal"

    def __post_init__(self):
        _check(self, "amplitude", positive=True)
        _check(self, "omega", positive=True)

    @property
    def period(self) -> float:
        return 4.0 * math.pi / self.omega

    def __call__(self, t):
        t = _t(t)
        A, w = self.amplitude, self.omega
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(0.5 * w * t), np.cos(0.5 * w * t)
        zero = np.zeros_like(t)
        return (
            _stack(A * c1, A * s2, zero),
            _stack(-A * w * s1, 0.5 * A * w * c2, zero),
            _stack(-A * w * w * c1, -0.25 * A * w * w * s2, zero),
        )


@dataclass(frozen=True)
class Helix(Reference):
    """[A cos wt, A sin wt, c t] (z down: the helix descends); the paper's [cos t, sin t, t]
    time-scaled (docs/model.md §5.1): A = 1 m, omega = 0.15 rad/s, c = 0.15 m/s; one turn is
    41.9 s."""

    amplitude: float = 1.0  # m, paper §4
    omega: float = 0.15  # rad/s, docs/model.md §5.3
    climb_rate: float = 0.15  # m/s, = omega so that z = omega t as in the paper's z = t
    name = "helix"

    def __post_init__(self):
        _check(self, "amplitude", positive=True)
        _check(self, "omega", positive=True)
        _check(self, "climb_rate")

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    def __call__(self, t):
        t = _t(t)
        A, w, c = self.amplitude, self.omega, self.climb_rate
        s, co = np.sin(w * t), np.cos(w * t)
        zero = np.zeros_like(t)
        return (
            _stack(A * co, A * s, c * t),
            _stack(-A * w * s, A * w * co, c + zero),
            _stack(-A * w * w * co, -A * w * w * s, zero),
        )


@dataclass(frozen=True)
class Circle(Reference):
    """Circle of radius A through the origin: [A sin wt, A (1 - cos wt), 0]."""

    amplitude: float = 2.0  # m
    # rad/s, docs/model.md §5.3: at 0.15 the yaw demand, 1.08 N m, exceeds the 1 N m command
    # range and the dorsal pair's joint sway-yaw demand is 0.85 of its capacity; at 0.14 they
    # are 0.94 N m and 0.75 (computed, bauv_env.feasibility.path_feasibility).
    omega: float = 0.14
    name = "circle"

    def __post_init__(self):
        _check(self, "amplitude", positive=True)
        _check(self, "omega", positive=True)

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    def __call__(self, t):
        t = _t(t)
        A, w = self.amplitude, self.omega
        s, co = np.sin(w * t), np.cos(w * t)
        zero = np.zeros_like(t)
        return (
            _stack(A * s, A * (1.0 - co), zero),
            _stack(A * w * co, A * w * s, zero),
            _stack(-A * w * w * s, A * w * w * co, zero),
        )


@dataclass(frozen=True)
class Step(Reference):
    """A set-point step: the target jumps from the origin to ``target`` (m, NED) at t = 0.

    Default 1 m in y (sway), for rise time, settling time and overshoot. ``amplitude`` scales
    the target; ``omega`` is unused (a step has no time scale). The episode lasts ``period``.
    """

    target: tuple[float, float, float] = (0.0, 1.0, 0.0)  # m
    amplitude: float = 1.0  # scale of the target
    duration: float = 60.0  # s, the paper's 60 s runs (docs/model.md §5.1)
    omega: float = 0.15  # unused; kept so every reference takes the same keywords
    name = "step"
    set_point = True

    def __post_init__(self):
        target = real_array("Step.target", self.target, "(3,)").astype(float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f"Step.target must be 3 finite numbers, got {describe(self.target)}")
        _check(self, "amplitude", positive=True)
        _check(self, "duration", positive=True)

    @property
    def period(self) -> float:
        return self.duration

    def __call__(self, t):
        t = _t(t)
        target = self.amplitude * np.asarray(self.target, dtype=float)
        ones = np.ones(t.shape + (1,))
        return ones * target, ones * np.zeros(3), ones * np.zeros(3)


@dataclass(frozen=True)
class Lawnmower(Reference):
    """A boustrophedon survey: legs along x, each the next track over in y, with rounded turns.

    With theta = omega t, g = asin(k) and W the track spacing (docs/model.md §5.4):
    x = A asin(k sin theta) / g, a triangle wave rounded at its peaks (k -> 1: straight legs at
    constant speed, sharp reversals); y = (W / pi) (theta + sum_j c_j sin(2 j theta) / j), a
    staircase whose rate (W / pi) omega h(theta), h = sin^(2n) theta / mean(sin^(2n)), is
    zero at mid-leg and peaks where x turns back (c_j = (-1)^j C(2n, n - j) / C(2n, n)); z = 0.
    Every term is analytic (C-infinity). It starts at the origin at mid-leg heading north; one
    period, 2 pi / omega, flies two legs and two turns and ends 2 W further east.

    The default: legs 20 m long (A = 10 m), 3 m apart, k = 0.9, n = 3, omega = 0.0625 rad/s
    (period 100.5 s, as the figure-eight's): 0.50 m/s along the legs, peak accelerations
    0.072 m/s^2 in x (where the path turns back in x, u_r = 0) and 0.019 m/s^2 in y; worst
    demand 0.71 of the fins' capacity (0.44 of the command range).
    """

    amplitude: float = 10.0  # m, half the leg length
    spacing: float = 3.0  # m, between adjacent legs
    omega: float = 0.0625  # rad/s
    sharpness: float = 0.9  # k in (0, 1): how straight the legs are
    turn_order: int = 3  # n >= 1: how much of the track change is made in the turns
    name = "lawnmower"

    def __post_init__(self):
        _check(self, "amplitude", positive=True)
        _check(self, "spacing", positive=True)
        _check(self, "omega", positive=True)
        _check(self, "sharpness", positive=True)
        if not self.sharpness < 1.0:
            raise ValueError(f"Lawnmower.sharpness must be < 1, got {self.sharpness!r}")
        n = integer("Lawnmower.turn_order", self.turn_order, minimum=1, maximum=20)
        object.__setattr__(self, "turn_order", n)
        c0 = math.comb(2 * n, n)
        coef = tuple((-1) ** j * math.comb(2 * n, n - j) / c0 for j in range(1, n + 1))
        object.__setattr__(self, "_coef", coef)

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    def __call__(self, t):
        t = _t(t)
        A, w, k = self.amplitude, self.omega, self.sharpness
        g = math.asin(k)
        theta = w * t
        s, c = np.sin(theta), np.cos(theta)
        q = 1.0 - k * k * s * s
        x = A / g * np.arcsin(k * s)
        vx = A * w * k / g * c / np.sqrt(q)
        ax = A * w * w * k * (k * k - 1.0) / g * s / q**1.5
        y, vy, ay = theta.copy(), np.ones_like(theta), np.zeros_like(theta)
        for j, cj in enumerate(self._coef, start=1):
            s2, c2 = np.sin(2 * j * theta), np.cos(2 * j * theta)
            y = y + cj / j * s2
            vy = vy + 2.0 * cj * c2
            ay = ay - 4.0 * j * cj * s2
        W = self.spacing / math.pi
        zero = np.zeros_like(t)
        return (
            _stack(x, W * y, zero),
            _stack(vx, W * w * vy, zero),
            _stack(ax, W * w * w * ay, zero),
        )


def _components(name, value) -> tuple:
    """A (3, K) table of finite reals as a tuple of 3 tuples of K floats."""
    array = real_array(name, value, "(3, K)").astype(float)
    if array.ndim != 2 or array.shape[0] != 3 or array.shape[1] < 1:
        raise ValueError(f"{name} must have shape (3, K), K >= 1, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {describe(value)}")
    return tuple(tuple(float(v) for v in row) for row in array)


@dataclass(frozen=True)
class SmoothRandom(Reference):
    """A smooth wander: per axis a drift and a sum of K sinusoids, starting at the origin.

    p_i(t) = d_i t + sum_k A_ik (sin(w_ik t + phi_ik) - sin phi_ik), so v_i = d_i +
    sum_k A_ik w_ik cos(.), a_i = -sum_k A_ik w_ik^2 sin(.): analytic, and bounded for every t
    by :meth:`speed_bound` (|d_i| + sum_k |A_ik| w_ik) and :meth:`acceleration_bound`
    (sum_k |A_ik| w_ik^2). Drawn by :func:`bauv_env.reference_mix.draw_smooth` within the
    mix's bounds (docs/model.md §5.4); ``duration`` (s) is its episode (``period``).
    """

    amplitudes: tuple  # (3, K) m
    omegas: tuple  # (3, K) rad/s, > 0
    phases: tuple  # (3, K) rad
    drift: tuple = (0.0, 0.0, 0.0)  # m/s
    duration: float = 60.0  # s
    name = "smooth"

    def __post_init__(self):
        amplitudes = _components("SmoothRandom.amplitudes", self.amplitudes)
        omegas = _components("SmoothRandom.omegas", self.omegas)
        phases = _components("SmoothRandom.phases", self.phases)
        if not len(amplitudes[0]) == len(omegas[0]) == len(phases[0]):
            raise ValueError(
                "SmoothRandom.amplitudes, omegas and phases must have the same shape (3, K)"
            )
        if min(min(row) for row in omegas) <= 0:
            raise ValueError(f"SmoothRandom.omegas must be > 0, got {describe(self.omegas)}")
        drift = real_array("SmoothRandom.drift", self.drift, "(3,)").astype(float)
        if drift.shape != (3,) or not np.all(np.isfinite(drift)):
            raise ValueError(f"SmoothRandom.drift must be 3 finite numbers, got {describe(drift)}")
        for field_name, value in (
            ("amplitudes", amplitudes),
            ("omegas", omegas),
            ("phases", phases),
            ("drift", tuple(float(v) for v in drift)),
        ):
            object.__setattr__(self, field_name, value)
        _check(self, "duration", positive=True)
        A, w, phi = np.array(amplitudes), np.array(omegas), np.array(phases)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_phi", phi)
        object.__setattr__(self, "_A", A)
        object.__setattr__(self, "_Aw", A * w)
        object.__setattr__(self, "_Aww", A * w * w)
        object.__setattr__(self, "_sin0", A * np.sin(phi))
        object.__setattr__(self, "_d", drift)

    @property
    def period(self) -> float:
        return self.duration

    def speed_bound(self) -> np.ndarray:
        """(3,) m/s: |v_i(t)| <= |d_i| + sum_k |A_ik| w_ik for every t."""
        return np.abs(self._d) + np.abs(self._Aw).sum(axis=1)

    def acceleration_bound(self) -> np.ndarray:
        """(3,) m/s^2: |a_i(t)| <= sum_k |A_ik| w_ik^2 for every t."""
        return np.abs(self._Aww).sum(axis=1)

    def __call__(self, t):
        t = _t(t)
        arg = t[..., None, None] * self._w + self._phi  # (..., 3, K)
        s, c = np.sin(arg), np.cos(arg)
        d = self._d
        return (
            (self._A * s - self._sin0).sum(axis=-1) + d * t[..., None],
            (self._Aw * c).sum(axis=-1) + d,
            -(self._Aww * s).sum(axis=-1),
        )


REFERENCES: dict[str, type[Reference]] = {
    "lemniscate": Lemniscate,
    "paper_literal": PaperLemniscate,
    "helix": Helix,
    "circle": Circle,
    "step": Step,
    "lawnmower": Lawnmower,
}


class CallableReference(Reference):
    """Wraps a user callable t -> (position, velocity, acceleration), checking its output."""

    name = "custom"

    def __init__(self, fn: Callable, period: float = 60.0):
        if not callable(fn):
            raise TypeError(f"trajectory must be a reference name or a callable, got {fn!r}")
        self.fn = fn
        self.period = real("CallableReference.period", period, positive=True)
        self(0.0)  # fail now, at construction, rather than in the middle of an episode

    def __call__(self, t):
        out = self.fn(t)
        if not (isinstance(out, tuple) and len(out) == 3):
            raise ValueError(
                "trajectory callable must return (position, velocity, acceleration), "
                f"got {type(out).__name__}"
            )
        expected = np.shape(t) + (3,)
        arrays = []
        for label, value in zip(("position", "velocity", "acceleration"), out, strict=True):
            value = real_array(f"trajectory callable's {label}", value, expected)
            value = value.astype(float)
            if value.shape != expected:
                raise ValueError(
                    f"trajectory callable's {label} must have shape {expected}, got {value.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise ValueError(f"trajectory callable's {label} is not finite at t = {t!r}")
            arrays.append(value)
        return tuple(arrays)


def make_reference(trajectory="lemniscate", **kwargs) -> Reference:
    """Build a reference by name (``REFERENCES``) with keyword overrides, or wrap a callable.

    Keywords a reference does not take are rejected, naming the reference and what it takes.
    ``"mix"`` is the reference mix (:class:`bauv_env.reference_mix.ReferenceMix`, a reference
    drawn per episode; its keywords are ``weights`` and ``duration``).
    """
    from .reference_mix import ReferenceMix  # it builds on this module

    if isinstance(trajectory, (Reference, ReferenceMix)):
        return trajectory
    if trajectory == "mix":
        accepted = set(ReferenceMix.__dataclass_fields__)
        unknown = set(kwargs) - accepted
        if unknown:
            raise ValueError(
                f"reference 'mix' takes {sorted(accepted)}, got unknown {sorted(unknown)} "
                "(the mix draws each episode's shape, amplitude and omega itself)"
            )
        return ReferenceMix(**kwargs)
    if callable(trajectory):
        return CallableReference(trajectory, **kwargs)
    if not isinstance(trajectory, str):
        raise TypeError(
            f"trajectory must be a reference name or a callable, got {type(trajectory).__name__}"
        )
    if trajectory not in REFERENCES:
        raise ValueError(
            f"trajectory must be one of {(*REFERENCES, 'mix')} or a callable, got "
            f"{trajectory!r}{did_you_mean(trajectory, (*REFERENCES, 'mix'))}"
        )
    cls = REFERENCES[trajectory]
    accepted = set(cls.__dataclass_fields__)
    unknown = set(kwargs) - accepted
    if unknown:
        raise ValueError(
            f"reference {trajectory!r} takes {sorted(accepted)}, got unknown {sorted(unknown)}"
        )
    return cls(**kwargs)


def force_demand(
    reference: Reference,
    t,
    *,
    hull: HullParams | None = None,
    current_ned=(0.0, 0.0, 0.0),
    surge_quadratic: bool = True,
) -> np.ndarray:
    """Generalized force [tau_X, tau_Y, tau_Z, tau_N] needed to fly ``reference`` exactly.

    Inverse dynamics at psi = 0 and r = 0 (docs/model.md §5.2): the body axes are the NED axes, the
    relative velocity is the reference velocity minus the current, and
    tau = M a_ref + C_RB(nu_r) nu_r + D(nu_r) nu_r
    (:func:`bauv_env.inverse_dynamics.inverse_dynamics`, the code the model-based feedforward
    runs too).
    """
    _, vel, acc = reference(t)
    current = np.asarray(current_ned, float)
    return inverse_dynamics(
        hull or HullParams(), vel, acc, current, surge_quadratic=surge_quadratic
    )


def feasibility(
    reference: Reference,
    *,
    hull: HullParams | None = None,
    capacities=CAPACITIES,
    current_ned=(0.0, 0.0, 0.0),
    surge_quadratic: bool = True,
    n_samples: int = 4001,
) -> dict:
    """Peak force demand of each channel over one period against its capacity.

    Returns ``{"peak": (4,), "capacity": (4,), "ratio": (4,), "feasible": bool}`` with channels
    [tau_X N, tau_Y N, tau_Z N, tau_N N m]; ``ratio`` > 1 means the channel must saturate.
    """
    period = reference.period if math.isfinite(reference.period) else 60.0
    t = np.linspace(0.0, period, n_samples)
    tau = force_demand(
        reference, t, hull=hull, current_ned=current_ned, surge_quadratic=surge_quadratic
    )
    peak = np.max(np.abs(tau), axis=0)
    capacities = np.asarray(capacities, float)
    ratio = peak / capacities
    return {
        "peak": peak,
        "capacity": capacities,
        "ratio": ratio,
        "feasible": bool(np.all(ratio <= 1)),
    }


def max_time_scale(
    trajectory: str, *, margin: float = 0.8, amplitude: float | None = None, **kwargs
) -> float:
    """Largest omega (rad/s) at which every channel's peak demand is <= margin x capacity.

    Found by bisection (the demand grows monotonically with omega). docs/model.md §5.3 gives
    0.163 for the lemniscate and 0.183 for the helix at margin 0.8, both bound by tau_N.
    """
    extra = {} if amplitude is None else {"amplitude": amplitude}

    def worst(omega):
        ref = make_reference(trajectory, omega=omega, **extra)
        return float(np.max(feasibility(ref, **kwargs)["ratio"]))

    lo, hi = 1e-4, 10.0
    if worst(lo) > margin:
        return 0.0
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if worst(mid) <= margin else (lo, mid)
    return lo
