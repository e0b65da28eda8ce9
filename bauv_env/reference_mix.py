"""The reference mix: one reference drawn per episode, so that a policy trained on it can track
shapes it never saw (issue #15, item 3; docs/model.md §5.4).

:class:`ReferenceMix` (``trajectory="mix"``) draws, at every reset, one of

* ``lemniscate``: the figure-eight, amplitude and omega drawn in :data:`SHAPE_RANGES`;
* ``helix``: amplitude, omega and climb rate drawn;
* ``circle``: amplitude and omega drawn;
* ``smooth``: a random smooth reference (:class:`bauv_env.references.SmoothRandom`,
  :func:`draw_smooth`) within the per-axis bounds :data:`SPEED_BOUND` and
  :data:`ACCELERATION_BOUND`;

with :data:`MIX_WEIGHTS` (equal by default). The three periodic shapes are flown from a random
phase of their period and mirrored in x and in y with probability 1/2 each
(:class:`Placed`); every drawn reference lasts the mix's ``duration`` (60 s). Each draw is
within 0.8 of the fins' capacity along the path and of the command range (the rule of
docs/model.md §5.3), as the tests check over many draws. The held-out shape,
:class:`bauv_env.references.Lawnmower`, is never drawn.

The draw comes from the episode's reference stream (:func:`reference_stream`), seeded by the
reset seed and independent of the main stream (the current, the start) and of the scenario
stream, so the mix changes neither, and no env that does not use it draws anything more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, is_dataclass

import numpy as np

from .references import Reference, SmoothRandom, make_reference
from .validation import real, real_array

__all__ = [
    "MIX_SHAPES",
    "MIX_WEIGHTS",
    "MIX_DURATION",
    "SHAPE_RANGES",
    "SPEED_BOUND",
    "ACCELERATION_BOUND",
    "SMOOTH_COMPONENTS",
    "SMOOTH_OMEGA",
    "ReferenceMix",
    "Placed",
    "draw_smooth",
    "reference_stream",
    "describe_reference",
]

MIX_SHAPES = ("lemniscate", "helix", "circle", "smooth")
MIX_WEIGHTS = (0.25, 0.25, 0.25, 0.25)
# s: the paper's 60 s runs (and the step's): every sub-env of a vector env then shares one
# max_episode_steps (1200 at dt = 0.05 s). The periodic shapes start at a random phase, so
# across episodes every part of the figure-eight's 100.5 s period is flown.
MIX_DURATION = 60.0

# Ranges (uniform) of the periodic shapes' parameters: m, rad/s, m/s. Each reaches its env's
# default from below, except the circle, whose default (A = 2 m at 0.14 rad/s) asks 0.94 N m of
# the 1 N m yaw command (tau_N = m x_g A omega^2): A <= 1.7 m keeps it within 0.8. The
# figure-eight's 0.125 rad/s is at the 0.8 rule already (0.78), so nothing above it.
SHAPE_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "lemniscate": {"amplitude": (3.0, 5.0), "omega": (0.1, 0.125)},
    "helix": {"amplitude": (0.5, 1.4), "omega": (0.12, 0.15), "climb_rate": (0.05, 0.15)},
    "circle": {"amplitude": (1.0, 1.7), "omega": (0.11, 0.14)},
}

# Per-axis bounds [x, y, z] of the random smooth reference, m/s and m/s^2 (docs/model.md
# §5.4). From what the tuned references ask: the figure-eight's peak x speed and acceleration
# (0.625 m/s, 0.078 m/s^2) and y speed and acceleration (0.31 m/s, 0.020 m/s^2), the
# helix's climb (0.15 m/s). They hold as sums over the components, so both peaks may come at
# once: with the demands of §5.2 and the fins' capacity at the least favourable inflow, the
# worst corner is 0.74 in x (0.075 m/s^2 at u_r = 0: 30.1 N of 40.5 N; at 0.6 m/s
# 30.1 N + 10.9 N of drag against 56.7 N), 0.74 for sway and yaw together (0.02 m/s^2 and
# 0.3 m/s: 20.7 N of 28.4 N, and 0.48 N m of yaw), 0.56 in heave, and 0.48 of the 1 N m yaw
# command range.
SPEED_BOUND = (0.6, 0.3, 0.15)
ACCELERATION_BOUND = (0.075, 0.02, 0.02)
SMOOTH_COMPONENTS = 3  # sinusoids per axis
# rad/s, log-uniform: around the tuned shapes' 0.0625 to 0.15 rad/s, periods 25 s to 157 s
SMOOTH_OMEGA = (0.04, 0.25)
# Each axis's share of its bounds, uniform: from gentle to the bound itself.
SMOOTH_INTENSITY = (0.4, 1.0)
# The drift's share of an axis's speed budget, uniform in [-x, x].
SMOOTH_DRIFT = 0.5

# The tag that makes the reference stream of an episode independent of its main stream and of
# its scenario stream: numpy SeedSequence(seed, spawn_key=(tag,)).
_STREAM_TAG = 0x2EF3A1C5


def reference_stream(seed: int) -> np.random.Generator:
    """The episode's reference stream for ``seed`` (the mix draws from it)."""
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(_STREAM_TAG,)))
    )


@dataclass(frozen=True)
class Placed(Reference):
    """A periodic ``shape`` flown from t = ``phase`` (s) of its own time, mirrored in x and/or y.

    p(t) = S (shape(t + phase) - shape(phase) + shape(0)) with S = diag(+-1, +-1, 1): it starts
    where the shape starts (the origin for the figure-eight and the circle, (A, 0, 0) for the
    helix), mirrored. Mirrors change no channel's peak demand (the capacity and the drag are
    even in the surge speed, docs/model.md §5.4). ``duration`` (s) is its episode.
    """

    shape: Reference
    phase: float = 0.0  # s
    mirror_x: bool = False
    mirror_y: bool = False
    duration: float = MIX_DURATION  # s

    def __post_init__(self):
        if not isinstance(self.shape, Reference):
            raise TypeError(f"Placed.shape must be a Reference, got {type(self.shape).__name__}")
        phase = real("Placed.phase", self.phase)
        object.__setattr__(self, "phase", phase)
        object.__setattr__(self, "mirror_x", bool(self.mirror_x))
        object.__setattr__(self, "mirror_y", bool(self.mirror_y))
        object.__setattr__(self, "duration", real("Placed.duration", self.duration, positive=True))
        sign = np.array([-1.0 if self.mirror_x else 1.0, -1.0 if self.mirror_y else 1.0, 1.0])
        start = self.shape(np.array([0.0, phase]))[0]  # one call: a reset draws one
        offset = start[0] - start[1]
        object.__setattr__(self, "_sign", sign)
        object.__setattr__(self, "_offset", offset)

    @property
    def name(self) -> str:
        return self.shape.name

    @property
    def period(self) -> float:
        return self.duration

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        p, v, a = self.shape(t + self.phase)
        s = self._sign
        return s * (p + self._offset), s * v, s * a


def draw_smooth(
    rng: np.random.Generator,
    duration: float = MIX_DURATION,
    *,
    speed_bound=SPEED_BOUND,
    acceleration_bound=ACCELERATION_BOUND,
    components: int = SMOOTH_COMPONENTS,
) -> SmoothRandom:
    """A random smooth reference within the per-axis bounds (m/s, m/s^2), drawn from ``rng``.

    Per axis: ``components`` sinusoids with omega log-uniform in :data:`SMOOTH_OMEGA`, phases
    uniform, velocity shares c_k uniform in [0.1, 1]; an intensity lambda uniform in
    :data:`SMOOTH_INTENSITY` and a drift d = f lambda v_max, f uniform in +-:data:`SMOOTH_DRIFT`.
    The sinusoids' velocity amplitudes are s c_k with s the largest for which
    |d| + s sum c_k <= lambda v_max and s sum c_k w_k <= lambda a_max: the bounds of
    :meth:`SmoothRandom.speed_bound` and :meth:`SmoothRandom.acceleration_bound` hold for every
    t, one of them with equality at lambda.
    """
    vmax = np.asarray(speed_bound, float)
    amax = np.asarray(acceleration_bound, float)
    shape = (3, components)
    lo, hi = SMOOTH_OMEGA
    omega = np.exp(rng.uniform(math.log(lo), math.log(hi), shape))
    phase = rng.uniform(0.0, 2.0 * math.pi, shape)
    share = rng.uniform(0.1, 1.0, shape)
    intensity = rng.uniform(*SMOOTH_INTENSITY, 3)
    drift = rng.uniform(-SMOOTH_DRIFT, SMOOTH_DRIFT, 3) * intensity * vmax
    scale = np.minimum(
        (intensity * vmax - np.abs(drift)) / share.sum(axis=1),
        intensity * amax / (share * omega).sum(axis=1),
    )
    amplitude = share * scale[:, None] / omega  # m: velocity amplitude over omega
    return SmoothRandom(
        amplitudes=amplitude, omegas=omega, phases=phase, drift=drift, duration=duration
    )


@dataclass(frozen=True)
class ReferenceMix:
    """A reference drawn per episode (``trajectory="mix"``): :meth:`sample` draws one.

    ``weights``: the probabilities of :data:`MIX_SHAPES` (normalised); ``duration`` (s): every
    drawn reference's episode, the env's ``period``. Not itself a reference: the envs draw one
    at each reset (``env.reference``, ``info["trajectory"]``).
    """

    weights: tuple = MIX_WEIGHTS
    duration: float = MIX_DURATION
    name = "mix"
    set_point = False

    def __post_init__(self):
        w = real_array("ReferenceMix.weights", self.weights, f"({len(MIX_SHAPES)},)").astype(float)
        if w.shape != (len(MIX_SHAPES),) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(
                f"ReferenceMix.weights must be {len(MIX_SHAPES)} finite numbers >= 0 (for "
                f"{MIX_SHAPES}), got {self.weights!r}"
            )
        if w.sum() <= 0:
            raise ValueError(f"ReferenceMix.weights must not all be 0, got {self.weights!r}")
        object.__setattr__(self, "weights", tuple(float(v) for v in w))
        object.__setattr__(
            self, "duration", real("ReferenceMix.duration", self.duration, positive=True)
        )
        object.__setattr__(self, "_cumulative", np.cumsum(w) / w.sum())

    @property
    def period(self) -> float:
        return self.duration

    def sample(self, rng: np.random.Generator) -> Reference:
        """One episode's reference: the shape (one uniform draw), then its parameters."""
        index = int(np.searchsorted(self._cumulative, rng.random(), side="right"))
        shape = MIX_SHAPES[min(index, len(MIX_SHAPES) - 1)]
        if shape == "smooth":
            return draw_smooth(rng, self.duration)
        kwargs = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in SHAPE_RANGES[shape].items()}
        base = make_reference(shape, **kwargs)
        phase = float(rng.uniform(0.0, base.period))
        mirror_x, mirror_y = (bool(m) for m in rng.random(2) < 0.5)
        return Placed(base, phase, mirror_x, mirror_y, self.duration)


def describe_reference(reference) -> dict:
    """``{"name": ..., parameter: value, ...}`` of a reference (for evaluation reports): a
    dataclass reference's fields, a :class:`Placed` shape's fields with its placement."""
    if isinstance(reference, Placed):
        return {
            **describe_reference(reference.shape),
            "phase": reference.phase,
            "mirror_x": reference.mirror_x,
            "mirror_y": reference.mirror_y,
            "duration": reference.duration,
        }
    out = {"name": reference.name}
    if is_dataclass(reference):
        out.update({f.name: getattr(reference, f.name) for f in fields(reference)})
    return out
