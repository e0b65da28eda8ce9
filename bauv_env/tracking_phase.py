"""Scores that separate catching up from tracking: the acquisition time and the tracking phase.

From rest, the start-up transient dominates the whole-run integrals of every agent: the
reference starts at 0.75 m/s, the fins make at most 84 N of surge and 35 N of sway at low speed,
and every controller lags by about 1.5 m for the first seconds (on BAUV-Lemniscate-v0, seed 0,
the first 10 s hold 90-95 % of the classical agents' whole-run ISE). The whole-run ISE, IAE and
ITAE therefore mostly rank how fast an agent catches up. Two kinds of number tell the phases
apart; both use the error of the whole-run integrals, ``e = ||p_ref - p||`` in 3-D
(:func:`bauv_env.metrics.tracking_error`), and the conventions of :mod:`bauv_env.metrics`
(trapezoids on the recorded grid, a limit between samples cut there with ``e`` interpolated):

``acquisition_time`` (s, from ``t0 = t[0]``) and ``acquired`` (1 or 0)
    The time after which ``e(t) < ACQUISITION_THRESHOLD`` for the rest of the record: the
    *last* entry below the threshold, not the first (an error that dips below and leaves again
    has not acquired), found on the linear interpolant between the last sample at or above the
    threshold and the next, so it does not snap to the grid. It is 0 if every sample is below.
    The record must then show at least ``ACQUISITION_HOLD`` s below the threshold: an entry
    later than ``t[-1] - t0 - ACQUISITION_HOLD`` is a pass, not an acquisition (the figure-eight
    returns through its start at the end of the period, so the ``zero`` agent, parked there,
    would otherwise "acquire" it at 83.5 s of 83.8). An episode that does not acquire (its
    last sample not below the threshold, or too short a stay below) has ``acquisition_time``
    NaN and ``acquired`` 0. NaN rather than inf or the record length because the record does
    not show when (or whether) it would acquire, as the step response's settling time
    (:func:`bauv_env.step_response.step_metrics`) is NaN when the record ends outside the band.
    The mean of ``acquired`` over seeds is the fraction acquired; the summary averages
    ``acquisition_time`` over the acquired episodes only and says over how many
    (``agents.report``), so a never-acquired episode neither crashes a mean nor silently drops
    out of it.

``ise_track``, ``iae_track``, ``itae_track``, ``rmse_track``
    ISE, IAE, ITAE and RMSE over the fixed tracking window ``[t0 + TRACK_START, t[-1]]``. A
    fixed start, the same for every agent, and not ``t_acq``: integrals from each agent's own
    acquisition would cover different intervals (a late acquisition would be rewarded with a
    shorter one) and their RMSE is below the threshold by construction; a fixed time is also
    not a fraction of the record, which would move with the length of an episode that ended
    early. ITAE weights by ``t - (t0 + TRACK_START)``, the time since the window opened (the
    window is scored as a record of its own, as the whole-run ITAE weights by the time since
    ``t0``): weighted from ``t0`` it would be about 57 s times the IAE on the figure-eight,
    a rescaled IAE that says nothing new, while from the window's start it grows through the
    tracking phase and so weighs an error that persists or drifts. RMSE is
    ``sqrt(ise_track / (t[-1] - t0 - TRACK_START))``. A record that ends at or before the window
    opens (within round-off) has no tracking phase: the four keys are left out, as the 10 s
    window's keys are for a record shorter than 10 s.

The three constants, with their reasons (measured on the four classical agents on every env id:
seeds 0-9 on the two with a current, seed 0 on the others, which have no randomness; with the
default fin model of commit 5d06af0, before the fin actuator's rewrite for issue #12, whose
weaker fins change these numbers and must be re-checked against them):

* ``ACQUISITION_THRESHOLD = 0.25 m``: a quarter of the helix's radius (1 m, the smallest
  reference feature) and of the 1 m step, 5 % of the figure-eight's 5 m amplitude, and above
  the error of every classical agent once it has caught up (at most 0.17 m after 30 s), so that
  ``t_acq`` marks the end of the catch-up and not the last time a steady tracking error brushed
  the threshold. At 0.1 m it would (the H-infinity agent's steady error on the figure-eight is
  0.16 m: "acquired" at 74 s of 84), and at 0.5 m a vehicle half the helix's radius away would
  count as tracking it. A distance in metres is what a user of the vehicle would state.
* ``ACQUISITION_HOLD = 5 s``: twice the longest time the reference takes to pass through the
  threshold's 0.5 m disc around a fixed point on these tasks (2.4 s on the helix at its
  0.21 m/s, at most 1.9 s on the figure-eight, whose speed is at least 0.26 m/s), and short
  against the records (42-84 s).
* ``TRACK_START = 30 s``: the latest acquisition measured is 23.2 s (the PID on the
  figure-eight in a current, seed 3: its error dips to 0.17 m at 12 s and rises again to 0.6 m
  at 16-18 s before it is caught up; 9.7-23.2 s on that env, 12.5-13.9 s without the current,
  3.5-9.2 s on the helix and the step), so the window opens after every measured catch-up with
  7 s to spare, and the whole-run ISE after 30 s is at most 3.5 % of the total. The window is
  53.8 s of the 83.8 s figure-eight, 11.9 s of the 41.9 s helix (which every classical agent
  has caught up by 7.2 s) and 30 s of the 60 s step. 20 s would open inside the catch-up of 3
  of the 10 seeds with a current.

Like :mod:`bauv_env.metrics`, this module imports neither gymnasium nor the env.
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import _T_SLACK, _check_signal, _check_time, _trapezoid, tracking_error

__all__ = [
    "ACQUISITION_THRESHOLD",
    "ACQUISITION_HOLD",
    "TRACK_START",
    "ACQUISITION_KEYS",
    "TRACK_KEYS",
    "acquisition_time",
    "window_integrals",
    "tracking_phase_metrics",
]

#: Distance below which the error must stay, to the end, for the vehicle to have acquired the
#: reference, m (module docstring: why 0.25 m).
ACQUISITION_THRESHOLD = 0.25
#: How long the record must show the error below the threshold, to its end, for an entry to be an
#: acquisition and not a pass, s (module docstring: why 5 s).
ACQUISITION_HOLD = 5.0
#: Start of the tracking window, s after ``t0``; the window runs to the end of the record
#: (module docstring: why 30 s).
TRACK_START = 30.0
#: Keys of :func:`tracking_phase_metrics` on every record, and those of the tracking window
#: (left out if the record ends before the window opens).
ACQUISITION_KEYS = ("acquisition_time", "acquired")
TRACK_KEYS = ("ise_track", "iae_track", "itae_track", "rmse_track")


def _positive(name: str, value, minimum_ok: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a real number, got {value!r}") from exc
    ok = v >= 0 if minimum_ok else v > 0
    if not (math.isfinite(v) and ok):
        raise ValueError(
            f"{name}: expected a finite value {'>=' if minimum_ok else '>'} 0, got {v}"
        )
    return v


def acquisition_time(t, e, threshold=ACQUISITION_THRESHOLD, hold=ACQUISITION_HOLD) -> float:
    """Time from ``t[0]`` after which ``e(t) < threshold`` for the rest of the record.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, finite and strictly increasing, N >= 2.
    e : array_like, shape (N,)
        Error samples (the tracking error norm, m), finite.
    threshold : float, optional
        The distance, > 0 (default :data:`ACQUISITION_THRESHOLD`).
    hold : float, optional
        The least time below the threshold, to the end of the record, that counts as an
        acquisition, >= 0 s (default :data:`ACQUISITION_HOLD`; 0 takes any last entry).

    Returns
    -------
    float
        With k the last sample at which ``e[k] >= threshold``: the time at which the linear
        interpolant of ``e`` crosses the threshold between ``t[k]`` and ``t[k + 1]``, minus
        ``t[0]`` (the *last* entry below, not the first); 0 if every sample is below. NaN if the
        record does not show an acquisition: the last sample is not below, or the time from the
        entry to the end of the record is shorter than ``hold``.

    Raises
    ------
    ValueError
        For a bad ``t`` or ``e`` (see :func:`bauv_env.metrics.ise`), a threshold that is not
        finite and > 0, or a hold that is not finite and >= 0.
    """
    t = _check_time(t)
    e = _check_signal("e", e, t.size)
    thr = _positive("threshold", threshold)
    hold = _positive("hold", hold, minimum_ok=True)
    outside = np.flatnonzero(e >= thr)
    if outside.size == 0:
        t_acq = 0.0
    elif outside[-1] == t.size - 1:
        return math.nan
    else:
        k = int(outside[-1])
        theta = (e[k] - thr) / (e[k] - e[k + 1])  # e[k] >= thr > e[k + 1]: theta in [0, 1)
        t_acq = float(t[k] + theta * (t[k + 1] - t[k]) - t[0])
    return t_acq if (t[-1] - t[0]) - t_acq >= hold else math.nan


def window_integrals(t, e, start=TRACK_START) -> tuple[float, float, float, float] | None:
    """ISE, IAE, ITAE and the length of the window ``[t[0] + start, t[-1]]``.

    ITAE weights by the time since the window opened, ``t - (t[0] + start)``. If the window
    opens between samples, ``e`` there is linearly interpolated (as :func:`bauv_env.metrics.ise`
    cuts an upper limit), so the window starts exactly at ``t[0] + start``.

    Parameters
    ----------
    t, e : array_like, shape (N,)
        As :func:`acquisition_time`.
    start : float, optional
        Where the window opens, s after ``t[0]``, >= 0 (default :data:`TRACK_START`; 0 gives the
        whole record).

    Returns
    -------
    (ise, iae, itae, length) or None
        None if the record ends at or before the window opens (a window shorter than
        ``1e-9 * max(t[-1] - t[0], 1)`` s is round-off, not a window).

    Raises
    ------
    ValueError
        As :func:`acquisition_time`, or a ``start`` that is not finite and >= 0.
    """
    t = _check_time(t)
    e = _check_signal("e", e, t.size)
    ts = t[0] + _positive("start", start, minimum_ok=True)
    if t[-1] - ts <= _T_SLACK * max(t[-1] - t[0], 1.0):
        return None
    j = int(np.searchsorted(t, ts, side="left"))  # t[j-1] < ts <= t[j]
    if t[j] == ts:
        tw, ew = t[j:], e[j:]
    else:
        theta = (ts - t[j - 1]) / (t[j] - t[j - 1])
        es = (1.0 - theta) * e[j - 1] + theta * e[j]
        tw, ew = np.insert(t[j:], 0, ts), np.insert(e[j:], 0, es)
    a = np.abs(ew)
    return (
        _trapezoid(tw, ew * ew),
        _trapezoid(tw, a),
        _trapezoid(tw, (tw - ts) * a),
        float(t[-1] - ts),
    )


def tracking_phase_metrics(
    t,
    reference,
    position,
    start=TRACK_START,
    threshold=ACQUISITION_THRESHOLD,
    hold=ACQUISITION_HOLD,
) -> dict[str, float]:
    """The acquisition and the tracking window of a recorded tracking episode.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, strictly increasing, N >= 2.
    reference, position : array_like, shape (N, d)
        Reference and vehicle positions, m (d = 3 on every task, as the whole-run integrals).
    start, threshold, hold : float, optional
        :data:`TRACK_START`, :data:`ACQUISITION_THRESHOLD` and :data:`ACQUISITION_HOLD` by
        default.

    Returns
    -------
    dict of str to float
        ``acquisition_time`` (:func:`acquisition_time` of ``e = ||p_ref - p||``; NaN if not
        acquired) and ``acquired`` (1.0 if ``acquisition_time`` is finite, else 0.0), then, if
        the record is longer than ``start``, ``ise_track``, ``iae_track``, ``itae_track``
        (:func:`window_integrals`) and ``rmse_track = sqrt(ise_track / length)``.

    Raises
    ------
    ValueError
        For bad arrays (see :func:`bauv_env.metrics.tracking_metrics`), ``start``,
        ``threshold`` or ``hold``.
    """
    t = _check_time(t)
    e = tracking_error(reference, position)
    if e.size != t.size:
        raise ValueError(f"reference: expected {t.size} samples (one per entry of t), got {e.size}")
    t_acq = acquisition_time(t, e, threshold, hold)
    out = {"acquisition_time": t_acq, "acquired": float(math.isfinite(t_acq))}
    window = window_integrals(t, e, start)
    if window is not None:
        ise, iae, itae, length = window
        out |= {"ise_track": ise, "iae_track": iae, "itae_track": itae}
        out["rmse_track"] = math.sqrt(ise / length)
    return out
