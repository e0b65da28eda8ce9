"""Scenarios: what differs from the nominal vehicle and sea in one episode (docs/scenarios.md).

A :class:`Scenario` is a frozen, validated set of departures from the nominal task, each field
with its unit and a default that is the nominal value (nothing differs):

* hull (the TRUE plant only, :class:`bauv_env.params.HullParams`): mass, added mass, linear and
  quadratic damping scales, and an offset of the centre of gravity x_g;
* fins: a thrust efficiency per fin group (caudal, each dorsal fin, the heave pair); 0 is a
  dead fin, which delivers no force;
* current: the mode, speed, direction and Gauss-Markov level, and a slow turn of the
  direction (:mod:`bauv_env.currents`);
* sensing: white noise on the measured position, depth, heading and velocity, a bias and
  noise on the measured current, and a delay of whole control steps;
* start: an offset of the start pose and an initial velocity.

A :class:`ScenarioDistribution` draws one per episode: each field a fixed value (its base) or
uniform over one range or a union of ranges, optionally outside an excluded box (the
out-of-distribution sets of :mod:`bauv_env.protocol`). The envs take either as
``scenario=`` (or a protocol set's name, "robustness-v1/train"); :mod:`bauv_env.plant` applies
it to the true plant and the measurement. The classical agents are designed on the nominal
model and never see a scenario; the observation carries only what the sensors measure.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .currents import CURRENT_MODES
from .validation import check_keywords, choice, describe, integer, real

__all__ = [
    "Scenario",
    "ScenarioDistribution",
    "FIELD_NAMES",
    "FIELD_GROUPS",
    "SCENARIO_GROUPS",
    "TYPICAL_SENSING",
    "MAX_SENSING_DELAY",
    "MAX_TURN_RATE",
    "MAX_FIN_EFFICIENCY",
    "as_scenario_source",
    "scenario_stream",
    "scenario_groups",
    "max_sensing_delay",
]

SCENARIO_GROUPS = ("hull", "fins", "current", "sensing", "start")
# Control steps a measurement may be delayed: each is one more measurement buffered per
# vehicle; 50 steps are 2.5 s at the default dt, an order above acoustic (USBL) latencies.
MAX_SENSING_DELAY = 50
# rad/s: "slowly turning": at most a turn of the current's direction per minute (0.1 rad/s);
# tidal currents turn by about 2 pi in 12.4 h (1.4e-4 rad/s).
MAX_TURN_RATE = 0.1
# A fin's thrust efficiency scale: 0 is a dead fin; above 1 the fin makes more than its
# envelope (the most its physics allows, docs/model.md §7.7): an optimistic thrust model, up
# to twice.
MAX_FIN_EFFICIENCY = 2.0
# The tag that makes the scenario stream of an episode independent of its main stream (the
# current, the start): numpy SeedSequence(seed, spawn_key=(tag,)).
_STREAM_TAG = 0x5CE7A210

# [A] Sensor noise of the size of common AUV navigation sensors (docs/scenarios.md):
# USBL/INS position ~0.1-1 m, pressure depth ~0.01-0.1 m, DVL water-track velocity ~0.01-0.02
# m/s, magnetic compass heading ~0.5-1 deg, the current from ADCP/DVL ~0.02 m/s (orders of
# magnitude as surveyed by Kinsey, Eustice & Whitcomb, "A survey of underwater vehicle
# navigation: recent advances and new challenges", IFAC MCMC 2006; sensor models in Fossen,
# Handbook of Marine Craft Hydrodynamics and Motion Control, Wiley 2011, ch. 11-12). White
# per control step: the figures are 1-sigma of one navigation output, not of a filtered fix.
TYPICAL_SENSING = {
    "position_noise": 0.5,  # m
    "depth_noise": 0.05,  # m
    "velocity_noise": 0.01,  # m/s
    "heading_noise": math.radians(1.0),  # rad
    "current_noise": 0.02,  # m/s
}

_MORE = {"nonneg": True}
_EFFICIENCY = {"low": 0.0, "high": MAX_FIN_EFFICIENCY, "why": "0 dead .. 2x the envelope"}


def _f(default, group, unit, doc, kind="real", **check):
    return field(
        default=default,
        metadata={"group": group, "unit": unit, "doc": doc, "kind": kind, "check": check},
    )


@dataclass(frozen=True)
class Scenario:
    """What differs from the nominal task in one episode; every default is nominal.

    Hull fields act on the true plant only (the env's ``hull`` parameters scaled); fin fields
    on the delivered force of every actuator mode, by the allocation of docs/model.md §7.2;
    current fields replace the env's current (None: the env's own); sensing fields on the
    observation only; start fields on the first state. ``Scenario()`` is the nominal task.
    """

    # -- hull (true plant) -----------------------------------------------------------------
    mass_scale: float = _f(1.0, "hull", "-", "x m and I_z (rigid-body inertia)", positive=True)
    added_mass_scale: float = _f(1.0, "hull", "-", "x X_udot, Y_vdot, Z_wdot, N_rdot", **_MORE)
    linear_damping_scale: float = _f(1.0, "hull", "-", "x X_u, Y_v, Z_w, N_r", **_MORE)
    quadratic_damping_scale: float = _f(1.0, "hull", "-", "x X_u|u|", **_MORE)
    x_g_offset: float = _f(0.0, "hull", "m", "added to x_g (centre of gravity ahead of the CO)")
    # -- fins --------------------------------------------------------------------------------
    caudal_efficiency: float = _f(1.0, "fins", "-", "x the caudal fin's thrust", **_EFFICIENCY)
    dorsal_port_efficiency: float = _f(
        1.0, "fins", "-", "x the port dorsal fin(s)' force", **_EFFICIENCY
    )
    dorsal_starboard_efficiency: float = _f(
        1.0, "fins", "-", "x the starboard dorsal fin(s)' force", **_EFFICIENCY
    )
    heave_efficiency: float = _f(1.0, "fins", "-", "x the heave pair's force", **_EFFICIENCY)
    # -- current (None: the env's own) ------------------------------------------------------
    current: str | None = _f(None, "current", "-", "current mode", kind="mode")
    current_speed: float | None = _f(
        None, "current", "m/s", "speed (Gauss-Markov mean)", kind="optional", nonneg=True
    )
    current_direction: float | None = _f(
        None, "current", "rad", "direction beta_c the water flows towards, NED", kind="optional"
    )
    current_std: float | None = _f(
        None, "current", "m/s", "Gauss-Markov stationary std", kind="optional", nonneg=True
    )
    current_turn_rate: float = _f(
        0.0,
        "current",
        "rad/s",
        "beta_c(t) = beta_c + rate t",
        low=-MAX_TURN_RATE,
        high=MAX_TURN_RATE,
        why="a slowly turning current",
    )
    # -- sensing (observation only) ---------------------------------------------------------
    position_noise: float = _f(0.0, "sensing", "m", "std of x and y (USBL/INS)", **_MORE)
    depth_noise: float = _f(0.0, "sensing", "m", "std of z (pressure)", **_MORE)
    heading_noise: float = _f(0.0, "sensing", "rad", "std of psi (compass)", **_MORE)
    velocity_noise: float = _f(0.0, "sensing", "m/s", "std of u_r, v_r, w_r (DVL)", **_MORE)
    current_noise: float = _f(0.0, "sensing", "m/s", "std of the measured current N, E", **_MORE)
    current_bias_north: float = _f(0.0, "sensing", "m/s", "bias of the measured current, N")
    current_bias_east: float = _f(0.0, "sensing", "m/s", "bias of the measured current, E")
    sensing_delay: int = _f(
        0,
        "sensing",
        "steps",
        "measurements k control steps old",
        kind="int",
        maximum=MAX_SENSING_DELAY,
    )
    # -- start -------------------------------------------------------------------------------
    start_x: float = _f(0.0, "start", "m", "added to the start position, north")
    start_y: float = _f(0.0, "start", "m", "added to the start position, east")
    start_z: float = _f(0.0, "start", "m", "added to the start position, down")
    start_heading: float = _f(0.0, "start", "rad", "added to the start heading")
    start_u: float = _f(0.0, "start", "m/s", "initial ground velocity, body x")
    start_v: float = _f(0.0, "start", "m/s", "initial ground velocity, body y")
    start_w: float = _f(0.0, "start", "m/s", "initial ground velocity, body z")

    def __post_init__(self):
        for f in fields(self):
            name, value, meta = f"Scenario.{f.name}", getattr(self, f.name), f.metadata
            kind, check = meta["kind"], meta["check"]
            if kind == "mode":
                if value is not None:
                    if not isinstance(value, str):
                        raise TypeError(f"{name} must be None or a str, got {describe(value)}")
                    choice(name, value, CURRENT_MODES)
                continue
            if kind == "int":
                value = integer(
                    name, value, minimum=0, maximum=check["maximum"], why="control steps"
                )
            elif kind == "optional" and value is None:
                continue
            else:
                value = real(name, value, **check)
            object.__setattr__(self, f.name, value)

    # -- what differs --------------------------------------------------------------------------

    @property
    def differs(self) -> frozenset:
        """The groups (:data:`SCENARIO_GROUPS`) in which this scenario is not nominal."""
        return frozenset(
            f.metadata["group"] for f in fields(self) if getattr(self, f.name) != f.default
        )

    def to_dict(self) -> dict:
        """The fields that are not nominal, by name (what a record or the JSON stores)."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) != f.default
        }

    @classmethod
    def from_dict(cls, values: Mapping, owner: str = "Scenario") -> Scenario:
        """A scenario from its non-nominal fields by name (a misspelled name is answered with
        the valid ones and the nearest)."""
        if not isinstance(values, Mapping):
            raise TypeError(f"{owner} must be a dict of fields by name, got {describe(values)}")
        check_keywords(owner, values, FIELD_NAMES, error=ValueError)
        return cls(**values)

    @staticmethod
    def describe_fields() -> list[tuple[str, str, str, object, str]]:
        """(name, group, unit, default, meaning) of every field, in order."""
        return [
            (f.name, f.metadata["group"], f.metadata["unit"], f.default, f.metadata["doc"])
            for f in fields(Scenario)
        ]


FIELD_NAMES = tuple(f.name for f in fields(Scenario))
_FIELDS = {f.name: f for f in fields(Scenario)}
FIELD_GROUPS = {f.name: f.metadata["group"] for f in fields(Scenario)}
# Fields a distribution may draw: the numeric ones (the current mode is fixed in its base).
RANGED_FIELDS = tuple(n for n in FIELD_NAMES if _FIELDS[n].metadata["kind"] != "mode")


def _intervals(owner: str, name: str, spec) -> tuple[tuple[float, float], ...]:
    """A range [low, high] or a union [[a, b], [c, d], ...] as a tuple of checked intervals."""
    bad = TypeError(
        f"{owner} must be [low, high] or a list of such ranges (their union), got {describe(spec)}"
    )
    if not isinstance(spec, (list, tuple)) or not spec:
        raise bad
    pairs = [spec] if not isinstance(spec[0], (list, tuple)) else list(spec)
    out = []
    for pair in pairs:
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise bad
        lo, hi = (_checked_value(owner, name, v) for v in pair)
        if not lo <= hi:
            raise ValueError(f"{owner} must have low <= high, got [{lo!r}, {hi!r}]")
        out.append((lo, hi))
    out.sort()
    for (_, b), (c, _) in itertools.pairwise(out):
        if c < b:
            raise ValueError(f"{owner}: the ranges of a union must not overlap, got {out}")
    return tuple(out)


def _checked_value(owner: str, name: str, value):
    """``value`` checked as the field ``name`` would check it (its bounds, named ``owner``)."""
    try:
        return getattr(Scenario(**{name: value}), name)
    except (TypeError, ValueError) as err:
        raise type(err)(f"{owner}: {err}") from None


def _as_items(owner: str, spec) -> tuple:
    if isinstance(spec, Mapping):
        return tuple(spec.items())
    if isinstance(spec, tuple) and all(isinstance(i, tuple) and len(i) == 2 for i in spec):
        return spec
    raise TypeError(f"{owner} must be a dict of ranges by field name, got {describe(spec)}")


@dataclass(frozen=True)
class ScenarioDistribution:
    """A scenario per episode: ``base`` with the fields in ``ranges`` drawn uniformly.

    ``ranges``: {field: [low, high]} (an int field: the integers low..high) or {field:
    [[a, b], [c, d]]} (uniform over the union, by length; an int field: its integers).
    ``exclude``: {field: [low, high]}: a draw inside this box (every named field in its range)
    is drawn again, so the draws lie outside it (the out-of-distribution sets). Fields are
    drawn in the dataclass's order, one random number each, from the episode's scenario
    stream (:func:`scenario_stream`).
    """

    base: Scenario = field(default_factory=Scenario)
    ranges: Mapping | tuple = ()
    exclude: Mapping | tuple = ()
    name: str = ""  # e.g. "robustness-v1/train", for records

    def __post_init__(self):
        if not isinstance(self.base, Scenario):
            raise TypeError(
                f"ScenarioDistribution.base must be a Scenario, got {describe(self.base)}"
            )
        ranges = {}
        for key, spec in _as_items("ScenarioDistribution.ranges", self.ranges):
            owner = f"ScenarioDistribution.ranges[{key!r}]"
            choice("ScenarioDistribution.ranges field", key, RANGED_FIELDS)
            ranges[key] = _intervals(owner, key, spec)
        exclude = {}
        for key, spec in _as_items("ScenarioDistribution.exclude", self.exclude):
            owner = f"ScenarioDistribution.exclude[{key!r}]"
            choice("ScenarioDistribution.exclude field", key, RANGED_FIELDS)
            if not isinstance(spec, (list, tuple)) or len(spec) != 2:
                raise TypeError(f"{owner} must be one range [low, high], got {describe(spec)}")
            (exclude[key],) = _intervals(owner, key, spec)
        order = {n: i for i, n in enumerate(FIELD_NAMES)}
        object.__setattr__(self, "ranges", tuple(sorted(ranges.items(), key=lambda i: order[i[0]])))
        object.__setattr__(
            self, "exclude", tuple(sorted(exclude.items(), key=lambda i: order[i[0]]))
        )
        if self.exclude and all(_inside(self.base, ranges, n, box) for n, box in self.exclude):
            raise ValueError(
                "ScenarioDistribution: every draw of these ranges lies inside the excluded box "
                f"{dict(self.exclude)}"
            )

    @property
    def differs(self) -> frozenset:
        """The groups in which a draw may differ from nominal."""
        drawn = {_FIELDS[n].metadata["group"] for n, _ in self.ranges}
        return self.base.differs | drawn

    @property
    def max_sensing_delay(self) -> int:
        ranges = dict(self.ranges)
        if "sensing_delay" in ranges:
            return int(ranges["sensing_delay"][-1][1])
        return self.base.sensing_delay

    def sample(self, rng: np.random.Generator) -> Scenario:
        """One scenario, drawn from ``rng`` (redrawn while inside ``exclude``)."""
        for _ in range(_MAX_TRIES):
            values = {name: _draw(rng, name, spans) for name, spans in self.ranges}
            if not self.exclude or not all(
                box[0] <= values.get(n, getattr(self.base, n)) <= box[1] for n, box in self.exclude
            ):
                return replace(self.base, **values)
        raise RuntimeError(  # pragma: no cover - __post_init__ refuses an empty support
            f"ScenarioDistribution {self.name!r}: no draw outside the excluded box in "
            f"{_MAX_TRIES} tries"
        )

    def contains(self, scenario: Scenario) -> bool:
        """Whether ``scenario`` lies in this distribution's support (ignoring ``exclude``)."""
        ranges = dict(self.ranges)
        for name in FIELD_NAMES:
            value = getattr(scenario, name)
            if name in ranges:
                if not any(lo <= value <= hi for lo, hi in ranges[name]):
                    return False
            elif value != getattr(self.base, name):
                return False
        return True

    def corners(self, group: str):
        """The scenarios at every combination of the range ends of ``group``'s fields."""
        spans = [
            (n, sorted({x for span in s for x in span}))
            for n, s in self.ranges
            if _FIELDS[n].metadata["group"] == group
        ]
        for combo in itertools.product(*(ends for _, ends in spans)):
            yield replace(self.base, **dict(zip((n for n, _ in spans), combo, strict=True)))

    @classmethod
    def from_dict(cls, spec: Mapping, name: str = "") -> ScenarioDistribution:
        """From ``{"base": {...}, "ranges": {...}, "exclude": {...}}`` (the protocol's JSON)."""
        owner = f"distribution {name!r}" if name else "distribution"
        if not isinstance(spec, Mapping):
            raise TypeError(f"{owner} must be a dict, got {describe(spec)}")
        check_keywords(owner, spec, ("base", "ranges", "exclude"), error=ValueError)
        base = Scenario.from_dict(spec.get("base", {}), owner=f"{owner} base")
        return cls(base, spec.get("ranges", {}), spec.get("exclude", {}), name=name)

    def to_dict(self) -> dict:
        return {
            "base": self.base.to_dict(),
            "ranges": {n: [list(s) for s in spans] for n, spans in self.ranges},
            "exclude": {n: list(box) for n, box in self.exclude},
        }


_MAX_TRIES = 10_000


def _inside(base, ranges, name, box) -> bool:
    """Whether every value field ``name`` can take lies in ``box``."""
    value = getattr(base, name)
    spans = ranges.get(name, ((value, value),))
    return all(box[0] <= lo and hi <= box[1] for lo, hi in spans)


def _draw(rng: np.random.Generator, name: str, spans):
    """One value of field ``name`` uniform over the union ``spans`` (one random number)."""
    if _FIELDS[name].metadata["kind"] == "int":
        values = [v for lo, hi in spans for v in range(int(lo), int(hi) + 1)]
        return values[int(rng.integers(len(values)))]
    if len(spans) == 1:
        return float(rng.uniform(spans[0][0], spans[0][1]))
    widths = [hi - lo for lo, hi in spans]
    x = float(rng.uniform(0.0, sum(widths)))
    for (lo, hi), w in zip(spans, widths, strict=True):
        if x <= w:
            return min(lo + x, hi)
        x -= w
    return spans[-1][1]  # pragma: no cover - rounding at the very end


# -- what the envs use -----------------------------------------------------------------------


def as_scenario_source(value):
    """The env keyword ``scenario``: None, a :class:`Scenario`, a :class:`ScenarioDistribution`,
    a dict (a scenario's fields, or a distribution's base/ranges/exclude), a protocol set's
    name ("robustness-v1/train", :mod:`bauv_env.protocol`), or (the vector env) a list of
    these, one per sub-env (returned as a tuple)."""
    if value is None or isinstance(value, (Scenario, ScenarioDistribution)):
        return value
    if isinstance(value, str):
        from .protocol import scenario_named

        return scenario_named(value)
    if isinstance(value, Mapping):
        if set(value) & {"base", "ranges", "exclude"}:
            return ScenarioDistribution.from_dict(value)
        return Scenario.from_dict(value, owner="scenario")
    if isinstance(value, (list, tuple)):
        items = tuple(as_scenario_source(v) for v in value)
        if not items or any(isinstance(v, tuple) for v in items):
            raise ValueError(
                "scenario as a list must hold one scenario (or distribution) per sub-env, "
                f"got {describe(value)}"
            )
        return items
    raise TypeError(
        "scenario must be None, a Scenario, a ScenarioDistribution, a dict of fields, a "
        f"protocol set's name or (vector env) one per sub-env; got {describe(value)}"
    )


def scenario_groups(source) -> frozenset:
    """The groups a scenario source (:func:`as_scenario_source`'s) may change."""
    items = source if isinstance(source, tuple) else (source,)
    return frozenset().union(*(item.differs for item in items if item is not None))


def max_sensing_delay(source) -> int:
    """The longest sensing delay a scenario source may draw, in control steps."""
    items = source if isinstance(source, tuple) else (source,)
    delays = [
        item.sensing_delay if isinstance(item, Scenario) else item.max_sensing_delay
        for item in items
        if item is not None
    ]
    return max(delays, default=0)


def scenario_stream(seed: int) -> np.random.Generator:
    """The episode's scenario stream for ``seed``: independent of its main stream (which
    draws the current and the start), so that a scenario changes neither."""
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(_STREAM_TAG,)))
    )
