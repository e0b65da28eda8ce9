"""Scoring metrics computed from recorded arrays.

These are pure numpy functions of what a rollout recorded. They import neither gymnasium nor
the env and draw no random numbers. Every agent (PID, H-infinity, feedforward, PPO) is scored by
these functions and never by the RL reward (STYLE item 7).

Conventions used by every function here
---------------------------------------
* ``t`` holds the sample times, a 1-D array that is finite and strictly increasing. The env
  records ``t_k = k * dt`` from 0, but any grid is accepted, uniform or not. ``t0 = t[0]`` is the
  start of the episode or step.
* Integrals are taken over the recorded grid by the trapezoidal rule, i.e. they are exact
  integrals of the piecewise-linear interpolant of the samples. If the upper limit ``T`` lies
  inside the record, the record is cut at ``T``: the integrand's sample at ``T`` comes from
  linear interpolation of the signal over the interval that contains ``T``. So ``T = 10 s`` is
  hit exactly even when the grid misses it.
* Tracking integrals (ISE, IAE, ITAE) measure the error against the *moving* reference
  ``p_ref(t)`` at every sample, not against a final target. ITAE weights by ``t - t0``, the time
  since the episode started, so the result does not depend on the clock's origin.
* Step-response times (rise, settling, peak) are counted from ``t0``, and the step is taken to be
  applied at ``t0``. Level crossings are found by linear interpolation between samples, so rise
  and settling times do not snap to the grid. Peak and overshoot use the largest *sample*.

Why ``ISE * T >= IAE**2`` is tested: by Cauchy-Schwarz, ``(int |e|)^2 <= T * int e^2`` for any
signal on ``[t0, t0 + T]``. The trapezoidal sums obey it too, because they are sums with
non-negative weights that add up to ``T``. The PID rows of the paper's Table 8 break it
(``19.48 * 10 = 194.8 < 29.78**2 = 886.8``; MODEL B §1.7 #18), so those numbers cannot come from
one error signal. See :func:`cauchy_schwarz_holds`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ise",
    "iae",
    "itae",
    "tracking_error",
    "axis_errors",
    "tracking_metrics",
    "step_metrics",
    "cauchy_schwarz_holds",
    "SATURATION_RTOL",
]

#: A sample counts as saturated when ``|tau_i| >= (1 - SATURATION_RTOL) * tau_max_i``. The slack
#: covers float round-off in the clip ``capacity * clip(a, -1, 1)``.
SATURATION_RTOL = 1e-6

# An upper limit T at most this fraction of the record length beyond t[-1] is taken as t[-1].
# This covers round-off such as 200 * 0.05 against 10.0; anything larger is an error.
_T_SLACK = 1e-9


# --------------------------------------------------------------------------------------------
# validation


def _as_float_array(name: str, x) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of real numbers, got {x!r:.80}") from exc
    return a


def _check_finite(name: str, a: np.ndarray) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = idx[0] if len(idx) == 1 else idx
        raise ValueError(
            f"{name}: expected finite values, got {name}[{where}] = {a[idx]} "
            f"({int(bad.sum())} non-finite of {a.size})"
        )


def _check_time(t, min_len: int = 2) -> np.ndarray:
    t = _as_float_array("t", t)
    if t.ndim != 1:
        raise ValueError(f"t: expected a 1-D array of sample times, got shape {t.shape}")
    if t.size < min_len:
        raise ValueError(
            f"t: expected at least {min_len} samples (an interval to integrate over), got {t.size}"
        )
    _check_finite("t", t)
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.argmax(dt <= 0)) + 1
        raise ValueError(
            f"t: expected strictly increasing sample times, got t[{k}] = {t[k]!r} "
            f"<= t[{k - 1}] = {t[k - 1]!r}"
        )
    return t


def _check_signal(name: str, x, n: int, ndim: int = 1) -> np.ndarray:
    a = _as_float_array(name, x)
    if a.ndim != ndim:
        want = "(N,)" if ndim == 1 else "(N, d)"
        raise ValueError(f"{name}: expected shape {want}, got shape {a.shape}")
    if a.shape[0] != n:
        raise ValueError(
            f"{name}: expected {n} samples (one per entry of t), got {a.shape[0]} (shape {a.shape})"
        )
    _check_finite(name, a)
    return a


def _check_upper_limit(t: np.ndarray, T) -> float:
    if T is None:
        return float(t[-1])
    try:
        T = float(T)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"T: expected a real number or None, got {T!r}") from exc
    if not math.isfinite(T):
        raise ValueError(f"T: expected a finite upper limit, got {T}")
    if T < t[0]:
        raise ValueError(f"T: expected t[0] <= T <= t[-1] = [{t[0]}, {t[-1]}], got {T}")
    if T > t[-1]:
        if T - t[-1] <= _T_SLACK * max(t[-1] - t[0], 1.0):
            return float(t[-1])
        raise ValueError(
            f"T: expected T <= t[-1] = {t[-1]} (the record ends there and is not "
            f"extrapolated), got {T}"
        )
    return T


# --------------------------------------------------------------------------------------------
# integration


def _trapezoid(t: np.ndarray, f: np.ndarray) -> float:
    # Own loop-free trapezoid: np.trapezoid is numpy >= 2.0 only and np.trapz is gone in 2.4.
    return float(0.5 * np.sum(np.diff(t) * (f[1:] + f[:-1])))


def _cut(t: np.ndarray, e: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the record on [t0, T], with e(T) linearly interpolated if T is off the grid."""
    if T >= t[-1]:
        return t, e
    j = int(np.searchsorted(t, T, side="right"))  # t[j-1] <= T < t[j]
    if t[j - 1] == T:
        return t[:j], e[:j]
    theta = (T - t[j - 1]) / (t[j] - t[j - 1])
    eT = (1.0 - theta) * e[j - 1] + theta * e[j]
    return np.append(t[:j], T), np.append(e[:j], eT)


def _integrals(t: np.ndarray, e: np.ndarray, T: float) -> tuple[float, float, float]:
    tc, ec = _cut(t, e, T)
    a = np.abs(ec)
    return (
        _trapezoid(tc, ec * ec),
        _trapezoid(tc, a),
        _trapezoid(tc, (tc - tc[0]) * a),
    )


_INTEGRAL_PARAMS = """
    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, finite and strictly increasing, N >= 2. ``t0 = t[0]``.
    e : array_like, shape (N,)
        Error samples ``e(t_k)``, finite. For tracking use ``tracking_error``, which is measured
        against the moving reference.
    T : float, optional
        Upper limit of integration, with ``t0 <= T <= t[-1]``. The default None integrates over
        the whole record. If T falls between samples, ``e(T)`` is linearly interpolated and the
        record is cut there, so the integral ends exactly at T. A T beyond ``t[-1]`` raises
        ValueError (the record is never extrapolated), apart from round-off of
        ``1e-9 * max(t[-1] - t0, 1)``, which is treated as ``t[-1]``.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``t`` is not 1-D, has fewer than 2 samples, is not strictly increasing, or if ``t`` or
        ``e`` hold NaN/inf, if the lengths differ, or if ``T`` is outside ``[t0, t[-1]]``.

    Notes
    -----
    The integral is computed by the trapezoidal rule on the recorded grid (cut at T as described
    above). For a smooth integrand f the error is at most ``(T - t0) * h**2 / 12 * max|f''|``,
    where h is the largest step.
"""


def ise(t, e, T=None) -> float:
    r"""Integral of squared error, :math:`\mathrm{ISE} = \int_{t_0}^{T} e(t)^2\,dt`."""
    t = _check_time(t)
    e = _check_signal("e", e, t.size)
    return _integrals(t, e, _check_upper_limit(t, T))[0]


def iae(t, e, T=None) -> float:
    r"""Integral of absolute error, :math:`\mathrm{IAE} = \int_{t_0}^{T} |e(t)|\,dt`."""
    t = _check_time(t)
    e = _check_signal("e", e, t.size)
    return _integrals(t, e, _check_upper_limit(t, T))[1]


def itae(t, e, T=None) -> float:
    r"""Integral of time-weighted absolute error, :math:`\int_{t_0}^{T} (t - t_0)\,|e(t)|\,dt`.

    The weight is the time since the start of the record, ``t - t[0]``, not the clock value.
    """
    t = _check_time(t)
    e = _check_signal("e", e, t.size)
    return _integrals(t, e, _check_upper_limit(t, T))[2]


for _f in (ise, iae, itae):
    if _f.__doc__ is not None:  # None under python -OO
        _f.__doc__ += _INTEGRAL_PARAMS
del _f


def cauchy_schwarz_holds(ise_value: float, iae_value: float, T: float, rtol: float = 1e-9) -> bool:
    """Whether an (ISE, IAE) pair over a window of length T could come from one signal.

    By Cauchy-Schwarz, ``IAE**2 <= T * ISE`` for every error signal on a window of length T.
    The trapezoidal sums of :func:`ise` and :func:`iae` obey it exactly.

    Parameters
    ----------
    ise_value, iae_value : float
        ISE and IAE over the same window; both must be non-negative.
    T : float
        Window length (``T - t0`` in the integral functions), > 0.
    rtol : float, optional
        Relative slack for round-off, applied to ``IAE**2``.

    Returns
    -------
    bool
        ``T * ise_value >= (1 - rtol) * iae_value**2``.

    Raises
    ------
    ValueError
        If an argument is negative or not finite, or T is not positive.

    Examples
    --------
    The PID row of the paper's Table 8 (MODEL B §1.7 #18) fails:

    >>> cauchy_schwarz_holds(19.48, 29.78, 10.0)  # 194.8 < 886.8
    False
    """
    for name, v in (("ise_value", ise_value), ("iae_value", iae_value)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name}: expected a finite value >= 0, got {v}")
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f"T: expected a finite window length > 0, got {T}")
    return bool(T * ise_value >= (1.0 - rtol) * iae_value**2)


# --------------------------------------------------------------------------------------------
# tracking


def _check_positions(reference, position) -> tuple[np.ndarray, np.ndarray]:
    r = _as_float_array("reference", reference)
    if r.ndim != 2 or r.shape[0] == 0 or r.shape[1] == 0:
        raise ValueError(f"reference: expected shape (N, d) with N, d >= 1, got shape {r.shape}")
    _check_finite("reference", r)
    p = _as_float_array("position", position)
    if p.shape != r.shape:
        raise ValueError(
            f"position: expected the shape of reference {r.shape}, got shape {p.shape}"
        )
    _check_finite("position", p)
    return r, p


def axis_errors(reference, position) -> np.ndarray:
    """Signed per-axis tracking error ``p_ref - p`` at every sample.

    Parameters
    ----------
    reference : array_like, shape (N, d)
        Reference positions ``p_ref(t_k)``, sampled at the same times as ``position``.
    position : array_like, shape (N, d)
        Vehicle positions ``p(t_k)`` (NED, m).

    Returns
    -------
    numpy.ndarray, shape (N, d)

    Raises
    ------
    ValueError
        If the shapes are not (N, d) and equal, or if a value is NaN/inf.
    """
    r, p = _check_positions(reference, position)
    return r - p


def tracking_error(reference, position) -> np.ndarray:
    """Euclidean tracking error ``e(t_k) = ||p_ref(t_k) - p(t_k)||_2`` at every sample.

    The error is taken against the moving reference at the same instant, not against the
    trajectory's final point.

    Parameters
    ----------
    reference : array_like, shape (N, d)
        Reference positions, e.g. d = 3 for (x, y, z) in NED, m.
    position : array_like, shape (N, d)
        Vehicle positions at the same sample times.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Non-negative error, m.

    Raises
    ------
    ValueError
        As :func:`axis_errors`.
    """
    return np.linalg.norm(axis_errors(reference, position), axis=1)


def _window_suffix(window: float) -> str:
    return f"{window:g}s"


def tracking_metrics(t, reference, position, tau, capacities, window=10.0) -> dict[str, float]:
    r"""Score a recorded tracking episode.

    All error integrals use :func:`tracking_error` / :func:`axis_errors`, so they are measured
    against the moving reference ``p_ref(t)``, never against a final target. Integrals are
    trapezoidal on the recorded grid (see :func:`ise`).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times of ``reference`` and ``position``, strictly increasing, N >= 2.
    reference : array_like, shape (N, d)
        Reference positions ``p_ref(t_k)``, m; d = 3 for (x, y, z), d = 2 for planar (x, y).
    position : array_like, shape (N, d)
        Vehicle positions ``p(t_k)``, m.
    tau : array_like, shape (N, m) or (N - 1, m)
        Generalised forces applied by the actuators, in the units of ``capacities``.
        With N rows, ``tau[k]`` is the force at ``t[k]`` and the effort is integrated by the
        trapezoidal rule. With N - 1 rows, ``tau[k]`` is held over ``[t[k], t[k+1])``
        (zero-order hold, as a discrete-time env applies it) and the effort integral is exact:
        ``sum_k ||tau[k] / tau_max||^2 (t[k+1] - t[k])``.
    capacities : array_like, shape (m,)
        Actuator limits ``tau_max`` (e.g. ``params.CAPACITIES`` = 100 N, 50 N, 50 N, 1 N m),
        finite and > 0.
    window : float or None, optional
        Length of the early window in seconds, from ``t0``. The default 10 s is the paper's
        T = 10 s (MODEL A). It must not be longer than the record. None leaves out the window
        keys.

    Returns
    -------
    dict of str to float
        With ``e = tracking_error(reference, position)`` and ``D = t[-1] - t0``:

        ``ise``, ``iae``, ``itae``
            :math:`\int e^2`, :math:`\int |e|` and :math:`\int (t - t_0)|e|` over the whole
            record.
        ``ise_<w>s``, ``iae_<w>s``, ``itae_<w>s``
            The same over ``[t0, t0 + window]``, with ``<w>`` the window formatted by ``:g``
            (``window=10.0`` gives ``ise_10s``, ``2.5`` gives ``ise_2.5s``).
        ``ise_x``, ``iae_x``, ``itae_x``, ``..._y``, ``..._z``
            The same whole-record integrals of the signed axis errors ``p_ref,i - p_i``
            (axes x, y, z, in the order of the columns).
        ``rmse``
            ``sqrt(ise / D)``, the time-averaged RMS error. It is consistent with ISE and does not
            depend on the grid (the endpoint samples get half weight, as in the trapezoid).
        ``max_error``
            ``max_k e(t_k)``, the largest sample.
        ``effort``
            :math:`\int_{t_0}^{t_{N-1}} \lVert \tau / \tau_{max} \rVert_2^2\,dt` (s), where the
            division is element-wise. A constant full-scale command on m channels gives ``m * D``.
        ``saturation``
            Fraction of the rows of ``tau`` in which some
            ``|tau_i| >= (1 - SATURATION_RTOL) * tau_max_i``; in ``[0, 1]``.
        ``duration``
            ``D``, s.

    Raises
    ------
    ValueError
        For a bad ``t`` (see :func:`ise`), shapes that do not match, NaN/inf values, non-positive
        capacities, more than 3 position axes, or a window that is not in ``(0, D]``.
    """
    t = _check_time(t)
    r, p = _check_positions(reference, position)
    if r.shape[0] != t.size:
        raise ValueError(
            f"reference: expected {t.size} samples (one per entry of t), got {r.shape[0]}"
        )
    if r.shape[1] > 3:
        raise ValueError(f"reference: expected d <= 3 position axes (x, y, z), got {r.shape[1]}")

    cap = _as_float_array("capacities", capacities)
    if cap.ndim != 1 or cap.size == 0:
        raise ValueError(f"capacities: expected shape (m,) with m >= 1, got shape {cap.shape}")
    _check_finite("capacities", cap)
    if (cap <= 0).any():
        i = int(np.argmax(cap <= 0))
        raise ValueError(f"capacities: expected limits > 0, got capacities[{i}] = {cap[i]}")
    u = _as_float_array("tau", tau)
    if u.ndim != 2 or u.shape[1] != cap.size or u.shape[0] not in (t.size, t.size - 1):
        raise ValueError(
            f"tau: expected shape ({t.size}, {cap.size}) or ({t.size - 1}, {cap.size}) "
            f"(one row per sample, or per interval under zero-order hold), got shape {u.shape}"
        )
    _check_finite("tau", u)

    duration = float(t[-1] - t[0])
    if window is not None:
        try:
            window = float(window)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"window: expected a length in seconds or None, got {window!r}"
            ) from exc
        if not (math.isfinite(window) and window > 0):
            raise ValueError(f"window: expected a finite length > 0 s, got {window}")
        if window > duration * (1.0 + _T_SLACK):
            raise ValueError(
                f"window: expected at most the record length t[-1] - t[0] = {duration} s, "
                f"got {window} s"
            )

    e = np.linalg.norm(r - p, axis=1)
    out: dict[str, float] = {}
    out["ise"], out["iae"], out["itae"] = _integrals(t, e, float(t[-1]))
    if window is not None:
        sfx = _window_suffix(window)
        T = _check_upper_limit(t, t[0] + window)
        out[f"ise_{sfx}"], out[f"iae_{sfx}"], out[f"itae_{sfx}"] = _integrals(t, e, T)
    for i, axis in enumerate("xyz"[: r.shape[1]]):
        ei = r[:, i] - p[:, i]
        out[f"ise_{axis}"], out[f"iae_{axis}"], out[f"itae_{axis}"] = _integrals(t, ei, t[-1])
    out["rmse"] = math.sqrt(out["ise"] / duration)
    out["max_error"] = float(e.max())

    sq = np.sum((u / cap) ** 2, axis=1)
    if u.shape[0] == t.size:
        out["effort"] = _trapezoid(t, sq)
    else:
        out["effort"] = float(np.sum(sq * np.diff(t)))
    saturated = np.any(np.abs(u) >= (1.0 - SATURATION_RTOL) * cap, axis=1)
    out["saturation"] = float(saturated.mean())
    out["duration"] = duration
    return out


# --------------------------------------------------------------------------------------------
# step response


def _first_crossing(t: np.ndarray, s: np.ndarray, level: float) -> float:
    """Time at which the piecewise-linear s(t) first reaches ``level`` from below; nan if never.

    ``s`` is the response normalised so that the step goes upwards.
    """
    hit = np.flatnonzero(s >= level)
    if hit.size == 0:
        return math.nan
    k = int(hit[0])
    if k == 0:
        return float(t[0])
    theta = (level - s[k - 1]) / (s[k] - s[k - 1])
    return float(t[k - 1] + theta * (t[k] - t[k - 1]))


def step_metrics(
    t,
    y,
    y0=None,
    y_final=None,
    settling_band=0.02,
    rise_limits=(0.1, 0.9),
    reference=None,
) -> dict[str, float]:
    r"""Rise time, settling time, overshoot and peak of a recorded step response.

    The step runs from ``y0`` to ``y_final``, with ``step = y_final - y0`` and
    ``s = sign(step)``. The step is applied at ``t0 = t[0]`` and every time is counted from
    ``t0``. The record is read as its piecewise-linear interpolant ``y(t)``. Negative steps are
    handled by the sign ``s``, so for all the definitions below the response of ``-y`` gives the
    same times and overshoot as that of ``y``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, strictly increasing, N >= 2.
    y : array_like, shape (N,)
        Response samples.
    y0 : float, optional
        Value before the step. The default ``y[0]`` is right for a strictly proper response
        recorded from rest. For a non-strictly-proper response (direct feedthrough, D != 0), y
        jumps at ``t0``, so ``y[0]`` is already the post-jump value. Pass the pre-step value
        (e.g. 0) so the jump counts as part of the step.
    y_final : float, optional
        Final value. The default ``y[-1]``, the last sample, matches
        ``control.step_info(y, t)`` on data and suits noise-free LTI comparisons. Pass the DC gain
        or the commanded value to score against that instead, or the mean of the record's tail
        for a noisy record. With the default the last sample is inside the band by
        construction, so a record that is too short is not flagged. An explicit ``y_final`` is
        what lets ``settling_time`` come out nan.
    settling_band : float, optional
        Half-width of the settling band relative to ``|step|``, in (0, 1); the default is 2 %.
    rise_limits : tuple of float, optional
        ``(lo, hi)``, with ``0 <= lo < hi <= 1``: rise time goes from ``lo`` to ``hi`` of the
        step. The default is 10-90 %.
    reference : float, optional
        Commanded final value, used only for ``steady_state_error``.

    Returns
    -------
    dict of str to float
        ``rise_start_time``, ``rise_end_time``
            The first times at which ``y(t)`` reaches ``y0 + lo * step`` and
            ``y0 + hi * step`` (``s * y`` reaching the level from below). Each is the linear
            interpolant's crossing between the two samples around it, so it does not snap to the
            grid (the error is O(h^2) for a smooth response). If ``y[0]`` is already at or beyond
            the level (a response that jumps at ``t0``), the time is 0. If the level is never
            reached, the time is nan.
        ``rise_time``
            ``rise_end_time - rise_start_time``. It is 0 when the jump at ``t0`` already exceeds
            ``hi`` of the step.
        ``settling_time``
            The time after which ``|y(t) - y_final| <= settling_band * |step|`` for the rest of
            the record. Take the last sample k outside the band. The settling time is where the
            interpolant crosses the band edge between samples k and k+1, i.e. the *last* entry
            into the band, not the first. It is 0 if every sample is inside. It is **nan if the
            last sample is outside**: the record does not show the response staying inside, and
            reporting the record length would make a truncated run look settled. This matches
            ``control.step_info``'s definition (the last sample outside the band), which returns
            the next sample time instead of the crossing, so it is later by less than one step.
        ``overshoot``
            ``100 * max(0, max_k s * (y[k] - y_final)) / |step|``, in percent of the step. This
            is the largest sampled excursion beyond the final value in the step direction, 0 if
            none. For ``y0 = 0`` it equals ``step_info``'s Overshoot (relative to the final
            value). A jump at ``t0`` past the final value counts (e.g. (2s+1)/(s+1) gives
            100 %).
        ``peak``, ``peak_time``
            The sample ``y[k]`` with the largest ``s * y[k]`` (a signed value: negative for a
            downward step from 0), and ``t[k] - t0``. They are sample-based, not interpolated.
        ``steady_state_error``
            ``reference - y_final``; nan if ``reference`` is None.
        ``y0``, ``y_final``
            The values used.

    Raises
    ------
    ValueError
        For a bad ``t`` or ``y`` (see :func:`ise`), a non-finite ``y0``, ``y_final`` or
        ``reference``, a zero step (``y_final == y0``), ``settling_band`` outside (0, 1), or bad
        ``rise_limits``.

    Notes
    -----
    When ``settling_band < 1 - hi``, the results satisfy
    ``settling_time >= rise_end_time >= rise_time`` whenever they are finite: before
    ``rise_end_time`` the response is at least ``(1 - hi) * |step|`` away from ``y_final``.
    The paper's Table 7 breaks this in four entries (MODEL B §1.7 #17).
    """
    t = _check_time(t)
    y = _check_signal("y", y, t.size)

    def scalar(name, v, default):
        if v is None:
            return float(default)
        try:
            v = float(v)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected a real number or None, got {v!r}") from exc
        if not math.isfinite(v):
            raise ValueError(f"{name}: expected a finite value, got {v}")
        return v

    y0 = scalar("y0", y0, y[0])
    yf = scalar("y_final", y_final, y[-1])
    ref = scalar("reference", reference, math.nan)
    try:
        band = float(settling_band)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"settling_band: expected a fraction in (0, 1), got {settling_band!r}"
        ) from exc
    if not (0.0 < band < 1.0):
        raise ValueError(f"settling_band: expected a fraction in (0, 1), got {settling_band}")
    try:
        lo, hi = (float(v) for v in rise_limits)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"rise_limits: expected a pair (lo, hi) with 0 <= lo < hi <= 1, got {rise_limits!r}"
        ) from exc
    if not (0.0 <= lo < hi <= 1.0):
        raise ValueError(
            f"rise_limits: expected a pair (lo, hi) with 0 <= lo < hi <= 1, got {rise_limits!r}"
        )
    step = yf - y0
    if step == 0.0:
        raise ValueError(
            f"y_final: expected a value different from y0 = {y0} (a non-zero step), got {yf}; "
            "with the defaults the record ends where it starts"
        )
    sgn = 1.0 if step > 0 else -1.0
    mag = abs(step)

    # Normalised response: 0 before the step, 1 at the final value, step direction upwards.
    z = sgn * (y - y0) / mag
    t_lo = _first_crossing(t, z, lo) - t[0]
    t_hi = _first_crossing(t, z, hi) - t[0]

    d = sgn * (y - yf) / mag  # signed deviation from the final value, in units of |step|
    outside = np.flatnonzero(np.abs(d) > band)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == t.size - 1:
        settling = math.nan
    else:
        k = int(outside[-1])
        edge = band if d[k] > 0 else -band
        theta = (d[k] - edge) / (d[k] - d[k + 1])
        settling = float(t[k] + theta * (t[k + 1] - t[k]) - t[0])

    kp = int(np.argmax(sgn * y))
    return {
        "rise_time": float(t_hi - t_lo),
        "rise_start_time": float(t_lo),
        "rise_end_time": float(t_hi),
        "settling_time": settling,
        "overshoot": float(100.0 * max(0.0, d[kp])),
        "peak": float(y[kp]),
        "peak_time": float(t[kp] - t[0]),
        "steady_state_error": float(ref - yf),
        "y0": y0,
        "y_final": yf,
    }
