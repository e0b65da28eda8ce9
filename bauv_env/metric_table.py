"""The metric table: one entry per number that an evaluation record reports.

Each :class:`Metric` says what a record key means (title, unit, display format, which way is
better), which function computes it from the recorded episode, and where it is shown. The table
drives everything downstream, so adding a metric is one entry here (plus its function in
:mod:`bauv_env.metrics` or :mod:`bauv_env.step_response` if none computes it yet):

* ``agents.evaluation.score``: a record holds every entry that applies to the episode, in table
  order (:func:`compute`);
* ``agents.report``: the summary has a column per ``summary`` entry that the records hold, the
  bar charts a panel per ``plot`` entry, with the unit on the axis;
* the learning curve: :func:`curve_metrics` (``curve`` entries, the ``primary`` one first).

Beside the whole-run figures the table holds the scores that separate catching up from
tracking (:mod:`bauv_env.tracking_phase`, which says why its threshold and window are what they
are): ``ise_track``, ``iae_track``, ``itae_track``, ``rmse_track`` over the fixed window from
``TRACK_START`` = 30 s to the end, the same interval for every agent, and ``acquisition_time``
(NaN for an episode that never acquires) with ``acquired`` (1 or 0: its mean is the fraction
acquired).

An entry's ``compute`` takes the episode (see :class:`Episode`) and returns either the value or
a dict of several values (a group function: ``tracking`` computes the ISE, IAE, ITAE family,
RMSE, effort and force saturation in one pass). Entries that share a function share one call.
A key that the function leaves out (the early window of a run shorter than it, the step
response of a task that is not a set point) is left out of the record.

Like the rest of the metrics, this module imports neither gymnasium nor the env.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .metrics import _window_suffix, command_saturation, tracking_metrics
from .step_response import STEP_PREFIX, SetPoint, set_point_response
from .tracking_phase import ACQUISITION_THRESHOLD, TRACK_START, tracking_phase_metrics

__all__ = [
    "Metric",
    "Episode",
    "METRICS",
    "EARLY_WINDOW",
    "BETTER",
    "compute",
    "metric",
    "curve_metrics",
    "primary_metric",
    "check_table",
]

#: Length of the early window of the ``*_10s`` metrics, s: the paper's T = 10 s
#: (docs/model.md §10.1).
EARLY_WINDOW = 10.0
#: Values of :attr:`Metric.better`: lower, higher, closer to zero (a signed error), or neither
#: (None: a descriptive number such as the duration or the peak).
BETTER = ("lower", "higher", "zero", None)


class Episode(Protocol):
    """What the table's functions read from a recorded episode (``agents.evaluation.Trajectory``).

    ``t`` (N + 1,) s; ``reference``, ``position`` (N + 1, 3) m; ``tau`` (N, 4) delivered forces
    held over each step, in the units of ``capacities`` (4,); ``command`` (N, 4) the clipped
    normalised commands; ``set_point``: the task's set point (read from its reference when the
    episode ran) or None.
    """

    t: np.ndarray
    reference: np.ndarray
    position: np.ndarray
    tau: np.ndarray
    command: np.ndarray
    capacities: np.ndarray
    set_point: SetPoint | None


@dataclass(frozen=True)
class Metric:
    """One reported metric.

    key : record key (``metrics.json``, ``metrics.csv``).
    title, unit : column and axis title, and the unit ("" for a fraction); see :attr:`label`.
    fmt : format spec of the summary cells (``format(value, fmt)``).
    compute : ``episode -> value`` or ``episode -> {key: value, ...}`` (a group function).
    better : "lower", "higher", "zero" (closer to 0) or None.
    summary, plot, curve : shown in the summary table, in the bar charts, in the learning curve.
    primary : the headline metric (one in the table): first in the learning curve.
    doc : the definition, one line.
    """

    key: str
    title: str
    unit: str
    fmt: str
    compute: Callable[[Episode], Mapping[str, float] | float | None]
    better: str | None = "lower"
    summary: bool = False
    plot: bool = False
    curve: bool = False
    primary: bool = False
    doc: str = ""

    @property
    def label(self) -> str:
        """``"ITAE (m s²)"``: the title with its unit, for column headers and axes."""
        return f"{self.title} ({self.unit})" if self.unit else self.title


# -- the functions the table calls -----------------------------------------------------------


def tracking(ep: Episode) -> dict[str, float]:
    """:func:`bauv_env.metrics.tracking_metrics` of the episode, with the early window if the
    record is long enough for it. The error is the 3-D one on every task, planar references
    included (the module docstring of :mod:`bauv_env.metrics` says why)."""
    window = EARLY_WINDOW if ep.t[-1] >= EARLY_WINDOW else None
    return tracking_metrics(ep.t, ep.reference, ep.position, ep.tau, ep.capacities, window=window)


def tracking_phase(ep: Episode) -> dict[str, float]:
    """:func:`bauv_env.tracking_phase.tracking_phase_metrics` of the episode: the acquisition
    time (threshold ``ACQUISITION_THRESHOLD``) and the tracking window from ``TRACK_START`` to
    the end (left out if the record ends before it opens), on the whole-run integrals' 3-D
    error."""
    return tracking_phase_metrics(ep.t, ep.reference, ep.position)


def commanded(ep: Episode) -> float:
    """:func:`bauv_env.metrics.command_saturation` of the episode's commands."""
    return command_saturation(ep.command)


def step_response(ep: Episode) -> dict[str, float]:
    """The step response of a set-point task (:func:`set_point_response`); {} for other tasks."""
    if ep.set_point is None:
        return {}
    return set_point_response(ep.t, ep.position, ep.set_point)


# -- the table -------------------------------------------------------------------------------

_W = _window_suffix(EARLY_WINDOW)  # "10s", as tracking_metrics names the window keys
_S = STEP_PREFIX  # "step_"
# the three integrals: key, title, unit, integrand (e = |p_ref - p|, the Euclidean error in 3-D
# on every task, the planar figure-eight too: see bauv_env.metrics, why)
_INTEGRALS = (
    ("ise", "ISE", "m² s", "e²"),
    ("iae", "IAE", "m s", "|e|"),
    ("itae", "ITAE", "m s²", "(t - t0) |e|"),
)
# the same over the tracking window [t_s, end], t_s = t0 + TRACK_START: ITAE weights by the time
# since the window opened (bauv_env.tracking_phase, why)
_TRACK_INTEGRALS = (
    *_INTEGRALS[:2],
    ("itae", "ITAE", "m s²", "(t - t_s) |e|, t_s the window start"),
)

METRICS: tuple[Metric, ...] = (
    # whole-record integrals of the error against the moving reference
    Metric("ise", "ISE", "m² s", ".3g", tracking, summary=True, plot=True, doc="integral of e²"),
    Metric(
        "iae",
        "IAE",
        "m s",
        ".3g",
        tracking,
        summary=True,
        plot=True,
        curve=True,
        doc="integral of |e|",
    ),
    Metric(
        "itae",
        "ITAE",
        "m s²",
        ".4g",
        tracking,
        summary=True,
        plot=True,
        curve=True,
        primary=True,
        doc="integral of (t - t0) |e|",
    ),
    # the same over [t0, t0 + EARLY_WINDOW] (the paper's Table 8)
    *(
        Metric(
            f"{key}_{_W}",
            f"{title} {EARLY_WINDOW:g} s",
            unit,
            ".3g",
            tracking,
            summary=True,
            doc=f"integral of {e} over the first {EARLY_WINDOW:g} s",
        )
        for key, title, unit, e in _INTEGRALS
    ),
    # per axis, over the whole record, of the signed error p_ref,i - p_i instead of e
    *(
        Metric(
            f"{key}_{axis}",
            f"{title} {axis}",
            unit,
            ".3g",
            tracking,
            doc=f"integral of {e} with e = p_ref,{axis} - p_{axis}",
        )
        for axis in "xyz"
        for key, title, unit, e in _INTEGRALS
    ),
    Metric(
        "rmse",
        "RMSE",
        "m",
        ".3g",
        tracking,
        summary=True,
        plot=True,
        curve=True,
        doc="sqrt(ISE / duration), the time-averaged RMS error",
    ),
    # the tracking phase: the same integrals over [t0 + TRACK_START, end], the same window for
    # every agent (ITAE weighted by the time since the window opened), and the acquisition
    *(
        Metric(
            f"{key}_track",
            f"{title} from {TRACK_START:g} s",
            unit,
            ".3g",
            tracking_phase,
            summary=True,
            plot=True,
            doc=f"integral of {e} from t0 + {TRACK_START:g} s to the end",
        )
        for key, title, unit, e in _TRACK_INTEGRALS
    ),
    Metric(
        "rmse_track",
        f"RMSE from {TRACK_START:g} s",
        "m",
        ".3g",
        tracking_phase,
        summary=True,
        plot=True,
        doc=f"sqrt(ise_track / window length), the RMS error from t0 + {TRACK_START:g} s",
    ),
    Metric(
        "acquisition_time",
        f"acq. <{ACQUISITION_THRESHOLD:g} m",
        "s",
        ".3g",
        tracking_phase,
        summary=True,
        plot=True,
        doc=f"time after which e < {ACQUISITION_THRESHOLD:g} m to the end (the last entry); "
        "NaN if the episode never acquires",
    ),
    Metric(
        "acquired",
        "acquired",
        "",
        ".2f",
        tracking_phase,
        better="higher",
        summary=True,
        doc=f"1 if e < {ACQUISITION_THRESHOLD:g} m from some time to the end, else 0 (mean: the "
        "fraction acquired)",
    ),
    Metric("max_error", "max err", "m", ".3g", tracking, summary=True, doc="largest sampled e"),
    Metric(
        "effort",
        "effort",
        "s",
        ".3g",
        tracking,
        summary=True,
        doc="integral of ||tau / tau_max||², delivered force against capacity",
    ),
    Metric(
        "saturation",
        "force sat.",
        "",
        ".2f",
        tracking,
        summary=True,
        doc="fraction of steps in which some delivered |tau_i| is at its capacity tau_max_i",
    ),
    Metric(
        "command_saturation",
        "cmd sat.",
        "",
        ".2f",
        commanded,
        summary=True,
        doc="fraction of steps in which the agent commanded some channel at its limit, |a_i| = 1",
    ),
    Metric("duration", "duration", "s", ".4g", tracking, better=None, doc="t[-1] - t[0]"),
    # the step response of the stepped axis (set-point tasks only)
    Metric(
        _S + "rise_time",
        "rise",
        "s",
        ".3g",
        step_response,
        summary=True,
        doc="10-90 % rise time",
    ),
    Metric(
        _S + "rise_start_time",
        "rise start",
        "s",
        ".3g",
        step_response,
        better=None,
        doc="time of the 10 % crossing",
    ),
    Metric(
        _S + "rise_end_time",
        "rise end",
        "s",
        ".3g",
        step_response,
        doc="time of the 90 % crossing",
    ),
    Metric(
        _S + "settling_time",
        "settle",
        "s",
        ".3g",
        step_response,
        summary=True,
        doc="last entry into the 2 % band around the final value",
    ),
    Metric(
        _S + "overshoot",
        "overshoot",
        "%",
        ".3g",
        step_response,
        summary=True,
        doc="largest sampled excursion past the final value, in % of the step",
    ),
    Metric(
        _S + "peak",
        "peak",
        "m",
        ".3g",
        step_response,
        better=None,
        doc="extreme sample in the step direction",
    ),
    Metric(
        _S + "peak_time",
        "peak time",
        "s",
        ".3g",
        step_response,
        better=None,
        doc="time of the peak",
    ),
    Metric(
        _S + "steady_state_error",
        "ss error",
        "m",
        ".2g",
        step_response,
        better="zero",
        summary=True,
        doc="target - final sample",
    ),
    Metric(
        _S + "y0",
        "initial value",
        "m",
        ".3g",
        step_response,
        better=None,
        doc="value before the step",
    ),
    Metric(
        _S + "y_final",
        "final value",
        "m",
        ".3g",
        step_response,
        better=None,
        doc="last sample of the stepped axis",
    ),
)


# -- using it --------------------------------------------------------------------------------


def compute(episode: Episode, table: tuple[Metric, ...] | None = None) -> dict[str, float]:
    """The value of every entry of ``table`` (default :data:`METRICS`) that applies, in order.

    Each distinct ``compute`` function runs once. An entry whose function returns None, or a
    dict without its key, does not apply to this episode and is left out.
    """
    table = METRICS if table is None else table
    results: dict[Callable, object] = {}
    out: dict[str, float] = {}
    for m in table:
        if m.compute not in results:
            results[m.compute] = m.compute(episode)
        r = results[m.compute]
        value = r.get(m.key) if isinstance(r, Mapping) else r
        if value is not None:
            out[m.key] = value
    return out


def metric(key: str, table: tuple[Metric, ...] | None = None) -> Metric:
    """The entry of ``key``; KeyError naming the valid keys if there is none."""
    table = METRICS if table is None else table
    for m in table:
        if m.key == key:
            return m
    raise KeyError(f"no metric {key!r} in the table; valid: {[m.key for m in table]}")


def curve_metrics(table: tuple[Metric, ...] | None = None) -> tuple[str, ...]:
    """Keys the learning curve tracks (``curve`` entries): the primary one first, then table
    order. Today ``("itae", "iae", "rmse")``."""
    table = METRICS if table is None else table
    keys = [m.key for m in table if m.curve]
    return tuple(sorted(keys, key=lambda k: not metric(k, table).primary))


def primary_metric(table: tuple[Metric, ...] | None = None) -> str:
    """Key of the headline metric (``"itae"``): the README's results, the curve's first column."""
    table = METRICS if table is None else table
    (key,) = [m.key for m in table if m.primary]
    return key


def check_table(table: tuple[Metric, ...]) -> None:
    """Raise ValueError unless keys are unique, formats work, ``better`` is one of
    :data:`BETTER` and exactly one entry is primary."""
    keys = [m.key for m in table]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"metric keys must be unique, got duplicates {dup}")
    for m in table:
        try:
            format(1.0, m.fmt)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{m.key}: fmt {m.fmt!r} does not format a float") from exc
        if m.better not in BETTER:
            raise ValueError(f"{m.key}: better must be one of {BETTER}, got {m.better!r}")
        if not callable(m.compute):
            raise ValueError(f"{m.key}: compute must be callable, got {m.compute!r}")
    primary = [m.key for m in table if m.primary]
    if len(primary) != 1:
        raise ValueError(f"exactly one metric must be primary, got {primary}")


check_table(METRICS)
