"""Metrics against closed forms, inequalities and python-control's step_info (docs/model.md §10).

Tolerances are derived from the trapezoidal error bound ``(b - a) h^2 / 12 max|f''|`` or from
the grid step h. A test that passed only because of a loose tolerance would not catch a grid
snap.
"""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bauv_env import metric_table as MT
from bauv_env import metrics as M
from bauv_env import step_response as S
from bauv_env import tracking_phase as TP
from bauv_env.params import CAPACITIES

LN9, LN50 = math.log(9.0), math.log(50.0)


def grid(T, h, t0=0.0):
    """Grid t_k = t0 + k h as the env records it, ending at or just below t0 + T."""
    n = int(math.floor(T / h + 1e-9))
    return t0 + h * np.arange(n + 1)


# --------------------------------------------------------------------------------------------
# integrals: closed forms


@pytest.mark.parametrize("T", [1.0, 10.0, 37.5])
def test_constant_error(T):
    t = grid(T, 0.05)
    e = np.ones_like(t)
    assert M.ise(t, e) == pytest.approx(T, rel=1e-12)
    assert M.iae(t, e) == pytest.approx(T, rel=1e-12)
    assert M.itae(t, e) == pytest.approx(T**2 / 2, rel=1e-12)  # integrand t is linear: exact


def test_itae_uses_time_since_start():
    # Same signal on a clock that starts at 100 s: ITAE uses t - t0, not t.
    t = grid(10.0, 0.05, t0=100.0)
    e = np.ones_like(t)
    assert M.itae(t, e) == pytest.approx(50.0, rel=1e-12)
    assert M.ise(t, e) == pytest.approx(10.0, rel=1e-12)


@pytest.mark.parametrize("tau,T", [(2.0, 10.0), (0.5, 3.0)])
def test_exponential_error_closed_forms(tau, T):
    h = 1e-3
    t = grid(T, h)
    assert t[-1] == pytest.approx(T)
    e = np.exp(-t / tau)
    x = np.exp(-T / tau)
    exact = {
        "ise": tau / 2 * (1 - x**2),
        "iae": tau * (1 - x),
        "itae": tau**2 - tau * (T + tau) * x,
    }
    # Bounds on |f''| over [0, T]: f = e^{-2t/tau}, e^{-t/tau}, t e^{-t/tau}.
    f2max = {"ise": 4 / tau**2, "iae": 1 / tau**2, "itae": 2 / tau}
    got = {"ise": M.ise(t, e), "iae": M.iae(t, e), "itae": M.itae(t, e)}
    for k in exact:
        bound = T * h**2 / 12 * f2max[k]
        assert abs(got[k] - exact[k]) <= bound, (k, got[k], exact[k], bound)
    # Convex integrands: the trapezoid overestimates (sign check).
    assert got["ise"] >= exact["ise"] and got["iae"] >= exact["iae"]


def test_negative_error_uses_magnitude():
    t = grid(5.0, 0.01)
    e = -np.exp(-t)
    assert M.iae(t, e) == pytest.approx(M.iae(t, -e), rel=1e-15)
    assert M.iae(t, e) > 0 and M.itae(t, e) > 0


# --------------------------------------------------------------------------------------------
# integrals: cutting the record at T


def test_window_off_grid_interpolates_exactly():
    t = grid(20.0, 0.03)  # 10 / 0.03 = 333.33: the grid misses 10 s
    assert not np.any(np.isclose(t, 10.0, atol=1e-3))
    one = np.ones_like(t)
    assert M.ise(t, one, T=10.0) == pytest.approx(10.0, rel=1e-13)
    assert M.itae(t, one, T=10.0) == pytest.approx(50.0, rel=1e-13)
    # Linear e: |e| and the interpolated e(T) are exact, so IAE = T^2 / 2 exactly.
    assert M.iae(t, t, T=10.0) == pytest.approx(50.0, rel=1e-13)
    # Snapping to the grid would be off by up to h * e(10) = 0.3; we are at round-off.
    assert M.iae(t, t, T=10.0) != pytest.approx(M.iae(t[t <= 10], t[t <= 10]), abs=1e-3)


def test_window_on_grid_and_endpoints():
    t = grid(20.0, 0.05)
    e = np.sin(t) + 2.0
    k = int(np.argmin(np.abs(t - 10.0)))
    assert M.ise(t, e, T=t[k]) == pytest.approx(M.ise(t[: k + 1], e[: k + 1]), rel=1e-14)
    assert M.ise(t, e, T=0.0) == 0.0
    assert M.ise(t, e, T=None) == M.ise(t, e, T=t[-1])
    # Round-off beyond the end is accepted, a real overshoot of the record is not.
    assert M.iae(t, e, T=t[-1] * (1 + 1e-13)) == M.iae(t, e)
    with pytest.raises(ValueError, match=r"^T: expected T <= t\[-1\]"):
        M.iae(t, e, T=20.01)
    with pytest.raises(ValueError, match=r"^T: "):
        M.iae(t, e, T=-0.1)
    with pytest.raises(ValueError, match=r"^T: "):
        M.iae(t, e, T=float("nan"))


def test_window_is_monotone_and_continuous_in_T():
    t = grid(5.0, 0.1)
    e = 1 + np.cos(3 * t)
    Ts = np.linspace(0, 5, 401)
    v = np.array([M.iae(t, e, T=T) for T in Ts])
    assert np.all(np.diff(v) >= 0)
    assert np.max(np.abs(np.diff(v))) <= 2.0 * (Ts[1] - Ts[0]) + 1e-12  # |e| <= 2


# --------------------------------------------------------------------------------------------
# integrals: inequalities (docs/model.md §10.4; the paper's Table 8 breaks one, §12)

_signals = st.integers(2, 60).flatmap(
    lambda n: st.tuples(
        st.lists(st.floats(1e-3, 1.0), min_size=n - 1, max_size=n - 1),
        st.lists(st.floats(0.0, 1e3), min_size=n, max_size=n),
        st.floats(0.0, 1.0),
    )
)


@settings(max_examples=150, deadline=None)
@given(_signals)
def test_cauchy_schwarz_and_itae_bound(data):
    steps, values, frac = data
    t = np.concatenate([[0.0], np.cumsum(steps)])
    e = np.asarray(values)
    for T in (None, frac * t[-1]):
        L = t[-1] if T is None else T
        s, a, w = M.ise(t, e, T), M.iae(t, e, T), M.itae(t, e, T)
        assert s * L >= a**2 * (1 - 1e-12) - 1e-300
        assert w <= L * a * (1 + 1e-12) + 1e-300
        assert M.cauchy_schwarz_holds(s, a, L) if L > 0 else True


def test_paper_table8_violates_cauchy_schwarz():
    # PID row of Table 8: ISE 19.48, IAE 29.78 over T = 10 s; 194.8 < 886.8.
    assert not M.cauchy_schwarz_holds(19.48, 29.78, 10.0)
    assert M.cauchy_schwarz_holds(10.0, 10.0, 10.0)  # e = 1: equality holds
    with pytest.raises(ValueError, match=r"^T: "):
        M.cauchy_schwarz_holds(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match=r"^ise_value: "):
        M.cauchy_schwarz_holds(-1.0, 1.0, 1.0)


# --------------------------------------------------------------------------------------------
# integrals: validation


@pytest.mark.parametrize(
    "t,e,pattern",
    [
        ([0.0, 0.1, 0.1, 0.3], [1, 1, 1, 1], r"^t: expected strictly increasing.*t\[2\]"),
        ([0.0, 0.2, 0.1], [1, 1, 1], r"^t: expected strictly increasing"),
        ([0.0, 0.1, 0.2], [1, 1], r"^e: expected 3 samples"),
        ([0.0, 0.1, 0.2], [1, np.nan, 1], r"^e: expected finite.*e\[1\]"),
        ([0.0, np.inf], [1, 1], r"^t: expected finite"),
        ([], [], r"^t: expected at least 2"),
        ([0.0], [1.0], r"^t: expected at least 2"),
        ([[0.0, 1.0]], [1.0, 1.0], r"^t: expected a 1-D"),
        ([0.0, 1.0], [[1.0, 1.0]], r"^e: expected shape \(N,\)"),
        ([0.0, 1.0], ["a", "b"], r"^e: expected an array of real numbers"),
    ],
)
@pytest.mark.parametrize("fn", [M.ise, M.iae, M.itae])
def test_integral_validation(fn, t, e, pattern):
    with pytest.raises(ValueError, match=pattern):
        fn(t, e)


# --------------------------------------------------------------------------------------------
# tracking


def _record(T=20.0, h=0.1):
    t = grid(T, h)
    ref = np.column_stack([np.sin(t), np.cos(t), 0.1 * t])
    pos = ref - np.array([3.0, 4.0, 0.0])  # constant offset: e = 5, axis errors (3, 4, 0)
    return t, ref, pos


def test_tracking_error_shapes_and_values():
    t, ref, pos = _record()
    e = M.tracking_error(ref, pos)
    assert e.shape == t.shape
    np.testing.assert_allclose(e, 5.0, rtol=1e-12)
    ax = M.axis_errors(ref, pos)
    assert ax.shape == ref.shape
    np.testing.assert_allclose(ax, np.broadcast_to([3.0, 4.0, 0.0], ax.shape), atol=1e-12)


def test_tracking_metrics_constant_offset():
    t, ref, pos = _record(T=20.0, h=0.1)
    tau = np.tile(0.5 * CAPACITIES, (t.size, 1))
    tau[:5, 1] = CAPACITIES[1]  # 5 of 201 samples at the sway limit
    tau[5, 3] = -CAPACITIES[3] * (1 - 1e-9)  # within SATURATION_RTOL: saturated, negative
    tau[6, 0] = CAPACITIES[0] * (1 - 1e-3)  # clearly below: not saturated
    m = M.tracking_metrics(t, ref, pos, tau, CAPACITIES)
    D = 20.0
    expect = {
        "ise": 25 * D,
        "iae": 5 * D,
        "itae": 5 * D**2 / 2,
        "ise_10s": 250.0,
        "iae_10s": 50.0,
        "itae_10s": 250.0,
        "iae_x": 3 * D,
        "iae_y": 4 * D,
        "iae_z": 0.0,
        "ise_x": 9 * D,
        "ise_y": 16 * D,
        "itae_x": 3 * D**2 / 2,
        "rmse": 5.0,
        "max_error": 5.0,
        "saturation": 6 / 201,
        "duration": D,
    }
    for k, v in expect.items():
        assert m[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    # Effort: ||tau / tau_max||^2 = 4 * 0.25 = 1, so 1 per second, plus the perturbed samples
    # weighted by the trapezoid (h/2 for sample 0, h for samples 1 to 6).
    extra = 0.05 * 0.75 + 0.1 * (4 * 0.75 + ((1 - 1e-9) ** 2 - 0.25) + (0.999**2 - 0.25))
    assert m["effort"] == pytest.approx(D + extra, rel=1e-12)
    assert all(isinstance(v, float) for v in m.values())


def test_tracking_metrics_zoh_effort_window_and_keys():
    t, ref, pos = _record(T=20.0, h=0.1)
    tau = np.tile(CAPACITIES, (t.size - 1, 1))  # one action per interval, all at full scale
    m = M.tracking_metrics(t, ref, pos, tau, CAPACITIES, window=2.5)
    assert m["effort"] == pytest.approx(4 * 20.0, rel=1e-12)  # exact under zero-order hold
    assert m["saturation"] == 1.0
    assert m["ise_2.5s"] == pytest.approx(25 * 2.5, rel=1e-12)
    assert "ise_10s" not in m
    m2 = M.tracking_metrics(t, ref[:, :2], pos[:, :2], tau, CAPACITIES, window=None)
    assert "iae_z" not in m2 and not any(k.endswith("s") and k[-2].isdigit() for k in m2)
    assert m2["iae"] == pytest.approx(100.0, rel=1e-12)


def test_tracking_metrics_moving_reference_not_final_target():
    # The vehicle sits on the final point of a moving reference: the error is the distance to the
    # reference at each instant (here |t - T|), not zero.
    t = grid(10.0, 0.01)
    ref = np.column_stack([t, 0 * t, 0 * t])
    pos = np.tile([10.0, 0.0, 0.0], (t.size, 1))
    m = M.tracking_metrics(t, ref, pos, np.zeros((t.size, 4)), CAPACITIES)
    assert m["iae"] == pytest.approx(50.0, rel=1e-12)
    assert m["itae"] == pytest.approx(1000 / 6, rel=1e-4)  # int t (10 - t) dt
    # RMSE is the time average sqrt(ISE / D) = sqrt(100 / 3), not the plain sample mean (which
    # gives the endpoints full weight: about 7e-4 relative off here).
    assert m["rmse"] == pytest.approx(math.sqrt(100 / 3), rel=1e-5)
    assert m["rmse"] == pytest.approx(math.sqrt(m["ise"] / 10.0), rel=1e-14)
    assert m["effort"] == 0.0 and m["saturation"] == 0.0


@pytest.mark.parametrize(
    "kw,pattern",
    [
        ({"position": np.zeros((201, 2))}, r"^position: expected the shape of reference"),
        ({"reference": np.zeros((200, 3)), "position": np.zeros((200, 3))}, r"^reference: "),
        ({"reference": np.zeros((201, 4)), "position": np.zeros((201, 4))}, r"^reference: .*<= 3"),
        ({"tau": np.zeros((201, 3))}, r"^tau: expected shape \(201, 4\) or \(200, 4\)"),
        ({"tau": np.zeros((199, 4))}, r"^tau: "),
        ({"capacities": [100.0, 0.0, 50.0, 1.0]}, r"^capacities: .*capacities\[1\]"),
        ({"capacities": [[1.0]]}, r"^capacities: "),
        ({"window": 30.0}, r"^window: expected at most"),
        ({"window": 0.0}, r"^window: "),
        ({"window": "ten"}, r"^window: "),
        ({"t": grid(20.0, 0.1)[::-1]}, r"^t: expected strictly increasing"),
    ],
)
def test_tracking_metrics_validation(kw, pattern):
    t, ref, pos = _record()
    args = {"t": t, "reference": ref, "position": pos}
    args |= {"tau": np.zeros((t.size, 4)), "capacities": CAPACITIES}
    args |= kw
    with pytest.raises(ValueError, match=pattern):
        M.tracking_metrics(**args)


def test_tracking_error_rejects_nan():
    ref = np.zeros((3, 3))
    pos = np.zeros((3, 3))
    pos[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"^position: expected finite.*\(2, 1\)"):
        M.tracking_error(ref, pos)
    with pytest.raises(ValueError, match=r"^reference: expected shape \(N, d\)"):
        M.tracking_error(np.zeros(3), np.zeros(3))


# --------------------------------------------------------------------------------------------
# step response: closed forms


@pytest.mark.parametrize("h", [0.001, 0.05, 0.25, 0.37])
def test_first_order_step(h):
    tau = 1.0
    t = grid(12.0, h)
    y = 1 - np.exp(-t / tau)
    m = S.step_metrics(t, y, y_final=1.0)
    # Linear interpolation of a crossing of e^{-t}: error <= h^2 / 8 * |y''/y'| = h^2 / 8.
    tol = h**2 / 8 + 1e-12
    assert m["rise_time"] == pytest.approx(tau * LN9, abs=tol)
    assert m["settling_time"] == pytest.approx(tau * LN50, abs=tol)
    assert m["rise_start_time"] == pytest.approx(tau * math.log(1 / 0.9), abs=tol)
    assert m["overshoot"] == 0.0
    assert m["peak"] == y[-1] and m["peak_time"] == t[-1]
    # On the coarse grids the tolerance is tight enough to reject a grid-snapped answer (the
    # first sample at or after each level, as step_info takes it).
    if h >= 0.25:
        snap_rise = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
        snap_settle = t[np.flatnonzero(np.abs(y - 1) > 0.02)[-1] + 1]
        assert abs(snap_rise - tau * LN9) > tol and abs(snap_settle - tau * LN50) > tol


def test_first_order_default_final_value_and_steady_state_error():
    t = grid(30.0, 0.01)
    y = 2.0 * (1 - np.exp(-t / 3.0))
    m = S.step_metrics(t, y, reference=2.0)
    assert m["y_final"] == y[-1] and m["y0"] == 0.0
    assert m["steady_state_error"] == pytest.approx(2.0 * math.exp(-10.0), rel=1e-9)
    assert m["rise_time"] == pytest.approx(3.0 * LN9, rel=1e-3)
    assert math.isnan(S.step_metrics(t, y)["steady_state_error"])


@pytest.mark.parametrize("zeta,wn", [(0.3, 2.0), (0.1, 1.0), (0.7, 5.0)])
def test_second_order_overshoot_and_peak_time(zeta, wn):
    h = 1e-3
    t = grid(40.0 / (zeta * wn), h)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    m = S.step_metrics(t, y, y_final=1.0)
    assert m["overshoot"] == pytest.approx(
        100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), abs=1e-3
    )
    assert m["peak_time"] == pytest.approx(math.pi / wd, abs=h / 2 + 1e-12)
    assert m["peak"] == pytest.approx(1 + m["overshoot"] / 100, rel=1e-12)


# --------------------------------------------------------------------------------------------
# step response: python-control agreement

_SYSTEMS = {
    "2nd order zeta=0.3 wn=2": control.tf([4.0], [1.0, 1.2, 4.0]),
    "3rd order with zero": control.tf([5.0, 5.0], np.polymul([1.0, 5.0], [1.0, 0.8, 1.0])),
    "3rd order real poles": control.tf([6.0], np.polymul([1.0, 1.0], [1.0, 5.0, 6.0])),
    "negative gain 2nd order": control.tf([-8.0], [1.0, 2.0, 4.0]),
}


@pytest.mark.parametrize("name", list(_SYSTEMS))
@pytest.mark.parametrize("h", [0.01, 0.1])
def test_agrees_with_control_step_info(name, h):
    sys = _SYSTEMS[name]
    T = grid(40.0, h)
    resp = control.step_response(sys, T)
    t, y = resp.time, np.squeeze(resp.outputs)
    dc = float(np.real(sys.dcgain()))
    info = control.step_info(sys, T=T)  # final value: the DC gain
    m = S.step_metrics(t, y, y0=0.0, y_final=dc)
    # Crossings: step_info takes the first sample at/after each level (error in [0, h)).
    assert abs(m["rise_time"] - info["RiseTime"]) < h
    # Settling: step_info takes the sample after the last one outside; we take the crossing
    # inside that interval, so we are earlier by less than one step, never later.
    assert 0.0 <= info["SettlingTime"] - m["settling_time"] < h
    # Peak and overshoot are sample-based in both.
    assert m["overshoot"] == pytest.approx(info["Overshoot"], rel=1e-9, abs=1e-12)
    assert abs(m["peak"]) == pytest.approx(info["Peak"], rel=1e-12)  # step_info: |y| max
    if info["Overshoot"] > 0:
        assert m["peak_time"] == pytest.approx(info["PeakTime"], abs=1e-12)
    # The data form of step_info uses y[-1] as final value, as our default does.
    info_data = control.step_info(y, t)
    m_data = S.step_metrics(t, y, y0=0.0)
    assert m_data["overshoot"] == pytest.approx(info_data["Overshoot"], rel=1e-9, abs=1e-12)
    assert 0.0 <= info_data["SettlingTime"] - m_data["settling_time"] < h


def test_interpolation_beats_grid_on_second_order():
    # Reference values from a 1e-4 s grid; at h = 0.1 ours stays within O(h^2), step_info by O(h).
    sys = _SYSTEMS["2nd order zeta=0.3 wn=2"]
    fine = control.step_response(sys, grid(20.0, 1e-4))
    ref = S.step_metrics(fine.time, np.squeeze(fine.outputs), y0=0.0, y_final=1.0)
    coarse = control.step_response(sys, grid(20.0, 0.1))
    m = S.step_metrics(coarse.time, np.squeeze(coarse.outputs), y0=0.0, y_final=1.0)
    assert m["rise_time"] == pytest.approx(ref["rise_time"], abs=0.01)
    assert m["settling_time"] == pytest.approx(ref["settling_time"], abs=0.01)


# --------------------------------------------------------------------------------------------
# step response: edge cases


def test_settling_is_last_entry_not_first():
    # Enters the 2 % band at t = 0.98/0.99, leaves at t = 2.4 (crosses 1.02), re-enters at 3.6.
    t = np.arange(7.0)
    y = np.array([0.0, 0.99, 1.0, 1.05, 1.0, 1.0, 1.0])
    m = S.step_metrics(t, y)
    assert m["settling_time"] == pytest.approx(3.6, abs=1e-12)
    # Leaving below the band: crossing of the lower edge 0.98.
    y2 = np.array([0.0, 0.99, 1.0, 0.95, 1.0, 1.0, 1.0])
    assert S.step_metrics(t, y2)["settling_time"] == pytest.approx(3.6, abs=1e-12)


def test_settling_nan_when_record_ends_outside_and_zero_when_always_inside():
    t = grid(3.0, 0.01)
    y = 1 - np.exp(-t)  # at 3 s still 5 % short of 1
    assert math.isnan(S.step_metrics(t, y, y_final=1.0)["settling_time"])
    # Default y_final = y[-1]: the last sample is inside by construction.
    assert math.isfinite(S.step_metrics(t, y)["settling_time"])
    # A feedthrough response that starts inside the band: settled from the start.
    m = S.step_metrics(t, 1 + 0.01 * np.sin(t), y0=0.0, y_final=1.0)
    assert m["settling_time"] == 0.0 and m["rise_time"] == 0.0


@pytest.mark.parametrize("h", [0.01, 0.3])
def test_negative_step_mirrors_positive(h):
    t = grid(15.0, h)
    y = 3.0 - 2.0 * (1 - np.exp(-t))  # 3 -> 1
    m = S.step_metrics(t, y, y_final=1.0)
    tol = h**2 / 8 + 1e-12
    assert m["rise_time"] == pytest.approx(LN9, abs=tol)
    assert m["settling_time"] == pytest.approx(LN50, abs=tol)
    assert m["overshoot"] == 0.0
    # Underdamped: y and -y give the same times and overshoot, and the peak is negated.
    yu = 1 - np.exp(-0.6 * t) * np.cos(1.9 * t)
    pos, neg = S.step_metrics(t, yu, y_final=1.0), S.step_metrics(t, -yu, y_final=-1.0)
    for k in ("rise_time", "settling_time", "overshoot", "peak_time"):
        assert neg[k] == pytest.approx(pos[k], rel=1e-12, abs=1e-12), k
    assert neg["peak"] == -pos["peak"] and pos["overshoot"] > 0


def test_non_strictly_proper_responses():
    t = grid(10.0, 0.01)
    # (2s + 1)/(s + 1): y = 1 + e^{-t}, jumps to 2 at t = 0.
    m = S.step_metrics(t, 1 + np.exp(-t), y0=0.0, y_final=1.0)
    assert m["rise_time"] == 0.0 and m["rise_end_time"] == 0.0
    assert m["overshoot"] == pytest.approx(100.0, rel=1e-12)
    assert m["peak"] == 2.0 and m["peak_time"] == 0.0
    assert m["settling_time"] == pytest.approx(LN50, abs=1e-4)
    # (0.5 s + 1)/(s + 1): jumps to 0.5 (past 10 %, short of 90 %): rise = ln 5 from t = 0.
    m = S.step_metrics(t, 1 - 0.5 * np.exp(-t), y0=0.0, y_final=1.0)
    assert m["rise_start_time"] == 0.0
    assert m["rise_time"] == pytest.approx(math.log(5.0), abs=1e-4)
    assert m["overshoot"] == 0.0
    # Without y0 the jump is not part of the step: 0.5 -> 1 looks like a first-order step.
    m = S.step_metrics(t, 1 - 0.5 * np.exp(-t), y_final=1.0)
    assert m["rise_time"] == pytest.approx(LN9, abs=1e-4)
    # And through python-control: the same numbers.
    sys = control.tf([2.0, 1.0], [1.0, 1.0])
    r = control.step_response(sys, t)
    info = control.step_info(sys, T=t)
    m = S.step_metrics(r.time, np.squeeze(r.outputs), y0=0.0, y_final=1.0)
    assert m["rise_time"] == info["RiseTime"] == 0.0
    assert m["overshoot"] == pytest.approx(info["Overshoot"], rel=1e-12)


def test_levels_never_reached_give_nan():
    t = grid(5.0, 0.1)
    y = 0.5 * (1 - np.exp(-t))  # reaches 50 % of a unit step only
    m = S.step_metrics(t, y, y_final=1.0)
    assert math.isnan(m["rise_time"]) and math.isnan(m["settling_time"])
    assert math.isfinite(m["rise_start_time"])


_responses = st.integers(3, 40).flatmap(
    lambda n: st.tuples(
        st.lists(st.floats(1e-2, 1.0), min_size=n - 1, max_size=n - 1),
        st.lists(st.floats(-0.5, 1.5), min_size=n - 1, max_size=n - 1),
        st.sampled_from([1.0, -2.0]),
    )
)


@settings(max_examples=150, deadline=None)
@given(_responses)
def test_settle_ge_t90_ge_rise_on_arbitrary_records(data):
    # docs/model.md §10.4: settle >= t90 >= rise, for any record, when band < 1 - hi.
    steps, values, scale = data
    t = np.concatenate([[0.0], np.cumsum(steps)])
    y = scale * np.concatenate([[0.0], values])
    m = S.step_metrics(t, y, y0=0.0, y_final=scale)
    if math.isfinite(m["settling_time"]):
        assert math.isfinite(m["rise_end_time"])
        assert m["settling_time"] >= m["rise_end_time"] - 1e-12
    if math.isfinite(m["rise_time"]):
        assert m["rise_end_time"] >= m["rise_time"] - 1e-12 >= -1e-12
    assert m["overshoot"] >= 0.0


@pytest.mark.parametrize(
    "kw,pattern",
    [
        ({"y": [0.0, 1.0]}, r"^y: expected 4 samples"),
        ({"y": [0.0, np.nan, 1.0, 1.0]}, r"^y: expected finite"),
        ({"t": [0.0, 1.0, 1.0, 2.0]}, r"^t: expected strictly increasing"),
        ({"y": [1.0, 0.5, 0.7, 1.0]}, r"^y_final: expected a value different from y0"),
        ({"y_final": 0.0}, r"^y_final: "),
        ({"y_final": np.inf}, r"^y_final: expected a finite"),
        ({"y0": "zero"}, r"^y0: "),
        ({"reference": np.nan}, r"^reference: "),
        ({"settling_band": 0.0}, r"^settling_band: "),
        ({"settling_band": 1.5}, r"^settling_band: "),
        ({"rise_limits": (0.9, 0.1)}, r"^rise_limits: "),
        ({"rise_limits": (0.1, 1.2)}, r"^rise_limits: "),
        ({"rise_limits": 0.5}, r"^rise_limits: "),
    ],
)
def test_step_metrics_validation(kw, pattern):
    args = {"t": [0.0, 1.0, 2.0, 3.0], "y": [0.0, 0.5, 0.9, 1.0]} | kw
    with pytest.raises(ValueError, match=pattern):
        S.step_metrics(**args)


def test_module_has_no_env_or_gymnasium_import():
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(M))
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert names <= {"__future__", "math", "numpy"}, names
    # the step response and the metric table: the standard library, numpy and each other only
    allowed = {"__future__", "math", "numpy", "dataclasses", "collections.abc", "typing"}
    for module in (S, MT, TP):
        tree = ast.parse(inspect.getsource(module))
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        for n in ast.walk(tree):
            if isinstance(n, ast.ImportFrom):
                names.add(n.module if n.level == 0 else f".{n.module}")
        assert names <= allowed | {".metrics", ".step_response", ".tracking_phase"}, (
            module.__name__,
            names,
        )


# --------------------------------------------------------------------------------------------
# command saturation, set points


def test_command_saturation_counts_commands_at_the_limit():
    a = np.zeros((8, 4))
    a[0, 0] = 1.0
    a[1, 3] = -1.0
    a[2, 1] = np.nextafter(1.0, 0.0)  # inside the range by one ulp: delivered as asked
    a[3, 2] = -(1 - 1e-7)
    a[4] = [1.0, -1.0, 1.0, -1.0]  # one step, however many channels
    assert M.command_saturation(a) == 3 / 8
    assert M.command_saturation(np.ones((3, 4))) == 1.0
    with pytest.raises(ValueError, match=r"^command: expected shape \(N, m\)"):
        M.command_saturation(np.zeros(4))
    with pytest.raises(ValueError, match=r"^command: expected finite"):
        M.command_saturation([[0.0, np.nan]])


def test_set_point_is_read_from_the_reference():
    from bauv_env.references import Lemniscate, Step

    assert S.set_point_of(Step()) == S.SetPoint(axis=1, target=1.0, initial=0.0)
    assert S.set_point_of(Step(target=(0.0, 0.5, -2.0), amplitude=1.5)) == S.SetPoint(2, -3.0)
    assert S.set_point_of(Lemniscate()) is None
    assert S.set_point_of(Step(target=(0.0, 0.0, 0.0))) is None  # no step to respond to


def test_set_point_response_of_an_agent_that_never_moves():
    t = grid(5.0, 0.1)
    pos = np.zeros((t.size, 3))
    m = S.set_point_response(t, pos, S.SetPoint(axis=1, target=2.0))
    assert set(m) == {f"step_{k}" for k in S.STEP_KEYS}
    assert m["step_steady_state_error"] == 2.0
    assert all(math.isnan(v) for k, v in m.items() if k != "step_steady_state_error")


# --------------------------------------------------------------------------------------------
# the metric table


def _episode(c=1.0, lam=1.0, h=0.05, T=40.0):
    """A synthetic set-point episode on y (an underdamped step to 1 m, with x and z wandering),
    its times scaled by ``c`` and its lengths by ``lam``."""
    from types import SimpleNamespace

    t = grid(T, h)
    y = 1 - np.exp(-0.5 * t) * np.cos(1.5 * t)
    pos = np.column_stack([0.2 * np.sin(t), y, 0.1 * np.cos(0.5 * t) - 0.1])
    ref = np.tile([0.0, 1.0, 0.0], (t.size, 1))
    rng = np.random.default_rng(0)
    command = np.clip(rng.uniform(-1.2, 1.2, (t.size - 1, 4)), -1.0, 1.0)
    return SimpleNamespace(
        t=c * t,
        reference=lam * ref,
        position=lam * pos,
        tau=command * CAPACITIES,
        command=command,
        capacities=np.asarray(CAPACITIES, dtype=float),
        set_point=S.SetPoint(axis=1, target=lam * 1.0),
    )


@pytest.fixture(scope="module")
def step_record():
    """A scored record of a full BAUV-Step-v0 episode (PID)."""
    import bauv_env
    from agents import make_agent
    from agents.evaluation import rollout, score

    env = bauv_env.make("BAUV-Step-v0")
    traj = rollout(env, make_agent("pid", env), seed=0, env_id="BAUV-Step-v0")
    env.close()
    return traj, score(traj)


def test_table_keys_and_flags():
    MT.check_table(MT.METRICS)
    keys = [m.key for m in MT.METRICS]
    assert len(keys) == len(set(keys))
    assert MT.curve_metrics() == ("itae", "iae", "rmse")
    assert MT.primary_metric() == "itae"
    units = {m.key: m.unit for m in MT.METRICS}
    assert (units["ise"], units["iae"], units["itae"]) == ("m² s", "m s", "m s²")
    assert (
        MT.metric("itae").label == "ITAE (m s²)" and MT.metric("saturation").label == "force sat."
    )
    with pytest.raises(KeyError, match="no metric 'nope'.*'itae'"):
        MT.metric("nope")
    bad = [
        (MT.METRICS + (MT.METRICS[0],), "unique"),
        ((MT.Metric("a", "A", "", ".3q", len, primary=True),), "fmt"),
        ((MT.Metric("a", "A", "", ".3g", len, better="less", primary=True),), "better"),
        ((MT.Metric("a", "A", "", ".3g", len),), "exactly one metric must be primary"),
    ]
    for table, pattern in bad:
        with pytest.raises(ValueError, match=pattern):
            MT.check_table(table)


def test_units_agree_with_the_computation():
    """Scaling lengths by lam and times by c scales each metric by lam^a c^b, as its unit
    m^a s^b says (fractions and % by 1). The early-window and tracking-window metrics are left
    out of the time scaling (their windows are a fixed 10 s and a fixed start, 30 s), and the
    acquisition out of both (its threshold is a fixed 0.25 m and its hold a fixed 5 s):
    tests/test_tracking_phase.py scales them with their constants."""
    powers = {"m² s": (2, 1), "m s": (1, 1), "m s²": (1, 2), "m": (1, 0), "s": (0, 1)}
    powers |= {"": (0, 0), "%": (0, 0)}
    lam, c = 2.0, 4.0
    base = MT.compute(_episode())
    assert set(base) == {m.key for m in MT.METRICS}  # a set-point episode: every entry
    for scale_time in (False, True):
        cc = c if scale_time else 1.0
        scaled = MT.compute(_episode(c=cc, lam=lam))
        for m in MT.METRICS:
            if m.key in TP.ACQUISITION_KEYS:
                continue
            if scale_time and (m.key.endswith(f"_{MT.EARLY_WINDOW:g}s") or m.key in TP.TRACK_KEYS):
                continue
            a, b = powers[m.unit]
            want = base[m.key] * lam**a * cc**b
            assert scaled[m.key] == pytest.approx(want, rel=1e-12, abs=1e-15), (m.key, m.unit)


def test_table_group_functions_report_no_key_outside_the_table():
    ep = _episode()
    keys = {m.key for m in MT.METRICS}
    for fn in {m.compute for m in MT.METRICS}:
        out = fn(ep)
        if isinstance(out, dict):  # a group function: every key it computes has an entry
            assert set(out) <= keys, (fn.__name__, set(out) - keys)


def test_every_table_entry_is_in_a_scored_record(step_record):
    traj, record = step_record
    assert traj.set_point == S.SetPoint(axis=1, target=1.0)  # from the env's reference
    metric_keys = [k for k in record if k not in ("agent", "env_id", "seed", "terminated")]
    assert metric_keys == [m.key for m in MT.METRICS]  # every entry, in table order
    assert all(isinstance(record[k], float) for k in metric_keys)
    # the two saturations, each its own definition
    assert record["command_saturation"] == M.command_saturation(traj.command)
    m = M.tracking_metrics(traj.t, traj.reference, traj.position, traj.tau, traj.capacities)
    assert record["saturation"] == m["saturation"]


def test_tracking_task_has_no_step_response():
    import bauv_env
    from agents import make_agent
    from agents.evaluation import rollout, score

    env = bauv_env.make("BAUV-Lemniscate-v0")
    traj = rollout(env, make_agent("zero", env), seed=0, max_steps=300)  # 15 s: the window fits
    env.close()
    assert traj.set_point is None
    record = score(traj)
    # 15 s: the 10 s window fits, the tracking window (from 30 s) does not and is left out
    want = [
        m.key
        for m in MT.METRICS
        if not m.key.startswith(S.STEP_PREFIX) and m.key not in TP.TRACK_KEYS
    ]
    assert [k for k in record if k in {m.key for m in MT.METRICS}] == want


def test_summary_has_a_column_per_summary_entry(step_record):
    from agents.report import summary_markdown

    _, record = step_record
    header = summary_markdown([record]).splitlines()[2]
    want = [m.label for m in MT.METRICS if m.summary]
    assert header == "| agent | " + " | ".join(want) + " |"
    tracking = {k: v for k, v in record.items() if not k.startswith(S.STEP_PREFIX)}
    header = summary_markdown([tracking]).splitlines()[2]
    want = [m.label for m in MT.METRICS if m.summary and not m.key.startswith(S.STEP_PREFIX)]
    assert header == "| agent | " + " | ".join(want) + " |"


def test_a_metric_added_to_the_table_reaches_score_summary_and_plots(step_record, monkeypatch):
    """The extension point: one table entry, no other edit."""
    from agents.evaluation import score
    from agents.report import plot_metrics, summary_markdown

    traj, _ = step_record

    def final_error(ep):
        return float(np.linalg.norm(ep.reference[-1] - ep.position[-1]))

    toy = MT.Metric("final_error", "final err", "m", ".3g", final_error, summary=True, plot=True)
    monkeypatch.setattr(MT, "METRICS", MT.METRICS + (toy,))
    record = score(traj)
    assert record["final_error"] == final_error(traj)
    header, _, row = summary_markdown([record]).splitlines()[2:5]
    assert header.endswith("| final err (m) |")
    assert row.endswith(f"| {record['final_error']:.3g} |")
    assert plot_metrics([record])[-1] is toy
