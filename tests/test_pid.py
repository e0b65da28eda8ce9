"""Nominal models, the discrete PID, and PID tuning against theory and pinned numbers.

Pinned values: docs/model.md §3.7 (sway-yaw model), §8.6 (paper gain sets), and this package's own
tuning (controllers.tuning docstrings, computed with python-control 0.10.2).
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bauv_env.params import CAPACITIES, HullParams
from controllers.analysis import feedback_poles, sampled_margins
from controllers.models import (
    ChannelModel,
    channel_model,
    channel_models,
    delay_tf,
    discrete_channel,
    paper_plants,
    position_plant,
    sway_yaw_matrices,
    sway_yaw_model,
    tracking_plant,
    velocity_plant,
)
from controllers.pid import PAPER_GAINS, PID, PIDGains
from controllers.simulation import simulate_tracking
from controllers.tuning import (
    ULTIMATE_RULES,
    channel_closed_loop_poles,
    pid_discrete_ss,
    pid_loop,
    pid_loop_margins,
    pole_placement_gains,
    tune_tracking_pid,
    ultimate_point,
    ultimate_rule_gains,
)

# ------------------------------------------------------------------------------------------
# models


def test_paper_plants_are_derived_from_hull():
    P = paper_plants()
    np.testing.assert_allclose(P["G_p1"].den[0][0], [555.62, 32.05])
    np.testing.assert_allclose(P["G_p2"].den[0][0], [126.35, 83.23])
    # a different hull gives different plants: nothing is typed in
    P2 = paper_plants(HullParams(m=300.0, Y_v=-40.0))
    np.testing.assert_allclose(P2["G_p1"].den[0][0], [535.62, 40.0])


def test_sway_yaw_model_matches_model_b_1_3():
    A, B = sway_yaw_matrices(u0=2.57)
    np.testing.assert_allclose(A, [[-0.058161, -1.442443], [0.011048, -0.872904]], atol=2e-6)
    np.testing.assert_allclose(B, [[0.00181468, -0.0003447], [-0.0003447, 0.00798]], atol=2e-7)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), [-0.85285, -0.07821], atol=1e-5)
    A0, _ = sway_yaw_matrices(u0=0.0)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A0).real), [-0.66470, -0.05764], atol=1e-5)
    dc = control.dcgain(sway_yaw_model())
    np.testing.assert_allclose(dc, [[0.031201, -0.17707], [0.0, 0.0069008]], rtol=5e-5, atol=1e-9)
    d = control.c2d(sway_yaw_model(), 0.05, "zoh")
    np.testing.assert_allclose(
        d.A, [[0.9970766, -0.0704672], [5.397e-4, 0.9572742]], rtol=1e-5, atol=1e-8
    )
    np.testing.assert_allclose(
        d.B, [[9.1214e-5, -3.1377e-5], [-1.6839e-5, 3.9041e-4]], rtol=1e-4, atol=1e-9
    )


def test_channel_models_and_surge_linearisation():
    x, y, z, psi = channel_models()
    assert (x.mass, x.damping, x.capacity) == pytest.approx((401.81, 11.91, 100.0))
    assert (y.mass, y.damping) == pytest.approx((555.62, 32.05))
    assert (z.mass, z.damping, z.capacity) == pytest.approx((555.62, 32.05, 50.0))
    assert (psi.mass, psi.damping, psi.capacity) == pytest.approx((126.35, 83.23, 1.0))
    # d/du (|X_u| u + |X_uu| |u| u) at u0 = 1 m/s
    assert channel_model(channel="x", u0=1.0).damping == pytest.approx(11.91 + 2 * 10.506)
    assert channel_model(channel="y", u0=1.0).damping == pytest.approx(32.05)


def test_plants_lag_delay_and_exact_zoh():
    m = channel_model(channel="y")
    G = velocity_plant(m, actuator_lag=0.2, delay=0.025)
    assert control.dcgain(G) == pytest.approx(1 / 32.05)
    assert len(G.poles()) == 4  # hull, lag, 2nd-order Pade
    # discrete_channel is the exact ZOH of position_plant with the lag
    Ad, Bd = discrete_channel(m, 0.05, 0.2)
    ref = control.c2d(control.ss(position_plant(m, actuator_lag=0.2)), 0.05, "zoh")
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Ad)), np.sort(ref.poles()), atol=1e-12)
    Ad4, Bd4, C4 = tracking_plant(dt=0.05)
    assert Ad4.shape == (12, 12) and Bd4.shape == (12, 4) and C4.shape == (4, 12)
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(Ad4))).max(), 1.0, atol=1e-12)


def test_model_input_errors():
    with pytest.raises(ValueError, match="channel"):
        channel_model(channel="roll")
    with pytest.raises(TypeError, match="hull"):
        paper_plants("hull")
    with pytest.raises(ValueError, match="actuator_lag"):
        velocity_plant(actuator_lag=-0.1)
    with pytest.raises(ValueError, match="dt"):
        discrete_channel(channel_model(), 0.0)
    with pytest.raises(ValueError, match="order"):
        delay_tf(0.1, order=0)
    with pytest.raises(ValueError, match="mass"):
        ChannelModel("y", -1.0, 1.0, 1.0)


def test_feedback_poles_match_polynomial_route_on_simple_loop():
    G = control.tf([1.0], [1.0, 3.0, 2.0])
    K = control.tf([2.0, 1.0], [1.0, 5.0])
    ref = control.feedback(G * K, 1).poles()
    np.testing.assert_allclose(np.sort_complex(feedback_poles(G, K)), np.sort_complex(ref))


# ------------------------------------------------------------------------------------------
# PID


def test_paper_gain_sets_as_model_b_4():
    expect = {
        ("A", "G_p1"): (1031.4, 766.14, 11.75),
        ("A", "G_p2"): (1830.54, 781.04, 18.81),
        ("B", "G_p1"): (2807.53, 264.84, 27.92),
        ("B", "G_p2"): (1937.0, 592.95, 16.95),
    }
    for (case, plant), (kp, ki, kd) in expect.items():
        g = PAPER_GAINS[case][plant]
        assert (g.kp[0], g.ki[0], g.kd[0]) == (kp, ki, kd)
        assert g.tf[0] == 1e-3  # N = 1000 rad/s
        assert "docs/model.md §8.6" in g.source


def test_discrete_pid_matches_continuous_loop_on_paper_plant():
    """Backward Euler at dt = 1 ms reproduces the continuous loop (rise 0.73 s) of the paper's
    set A on G_p1 (docs/model.md §8.6)."""
    g = PAPER_GAINS["A"]["G_p1"]
    dt, n = 1e-3, 3000
    Ad, Bd = np.exp(-32.05 / 555.62 * dt), (1 - np.exp(-32.05 / 555.62 * dt)) / 32.05
    pid = PID(g, dt)
    v, ys = 0.0, []
    for _ in range(n):
        ys.append(v)
        u = pid.update(np.array([1.0 - v]))[0]
        v = Ad * v + Bd * u
    t = np.arange(n) * dt
    _, yc = control.step_response(
        control.feedback(g.transfer_function() * paper_plants()["G_p1"]), t
    )
    # the discrete loop starts one sample later (its first command acts after the first sample)
    assert np.max(np.abs(np.array(ys)[1:] - yc[:-1])) < 0.02


def test_paper_sets_stable_in_discrete_time_at_005():
    """The backward-Euler PID (docs/model.md §8.2) is stable at dt = 0.01 and 0.05 s for all the
    paper's sets (docs/model.md §8.6)."""
    for case in "AB":
        for plant, G in paper_plants().items():
            g = PAPER_GAINS[case][plant]
            for dt in (0.01, 0.05):
                Gd = control.c2d(control.ss(G), dt, "zoh")
                z = feedback_poles(Gd, pid_discrete_ss(g.kp[0], g.ki[0], g.kd[0], g.tf[0], dt))
                assert np.max(np.abs(z)) < 1.0, (case, plant, dt)


def test_pid_integral_and_filtered_derivative_closed_forms():
    g = PIDGains([2.0], [3.0], [5.0], [0.2])
    pid = PID(g, 0.1)
    # constant error: u_k = kp + ki dt (k + 1), derivative stays 0 (no kick after reset)
    us = [pid.update([1.0])[0] for _ in range(5)]
    np.testing.assert_allclose(us, 2.0 + 3.0 * 0.1 * np.arange(1, 6))
    # a unit ramp of the error: the filtered derivative converges to kd * slope
    pid = PID(PIDGains([0.0], [0.0], [5.0], [0.2]), 0.1)
    u = [pid.update([0.1 * k])[0] for k in range(200)]
    assert u[-1] == pytest.approx(5.0, rel=1e-9)
    # error_rate given directly: same filtered derivative
    pid2 = PID(PIDGains([0.0], [0.0], [5.0], [0.2]), 0.1)
    u2 = [pid2.update([0.1 * k], error_rate=[1.0 if k else 0.0])[0] for k in range(200)]
    np.testing.assert_allclose(u2, u, atol=1e-12)


def test_anti_windup_schemes():
    g = PIDGains([1.0], [1.0], [0.0], [0.0])
    runs = {}
    for aw in ("back-calculation", "conditional", "none"):
        pid = PID(g, 0.1, u_min=-2.0, u_max=2.0, anti_windup=aw)
        for _ in range(1000):
            u = pid.update([5.0])
        assert u[0] == 2.0
        runs[aw] = pid.integral[0]
    assert runs["none"] == pytest.approx(500.0)  # winds up without bound
    # conditional: integration stopped once saturated with the error pushing outwards
    assert runs["conditional"] < 2.0
    # back-calculation equilibrium (T_t = T_i = 1 s): ki e + (u_max - v)/T_t = 0, so
    # v = u_max + ki e T_t = 7 and the integral used in v is v - kp e = 2; the stored one has
    # this step's correction dt/T_t (u_max - v) = -0.5 applied already: 1.5
    assert runs["back-calculation"] == pytest.approx(1.5, abs=1e-6)
    # and the integral leaves saturation as soon as the error reverses
    pid = PID(g, 0.1, u_min=-2.0, u_max=2.0)
    for _ in range(1000):
        pid.update([5.0])
    assert pid.update([-1.0])[0] < 2.0


def test_pid_vectorised_equals_per_channel_and_feedforward_saturates_total():
    g = tune_tracking_pid(omega_n=[0.4, 0.5, 0.5, 0.8])
    rng = np.random.default_rng(1)
    errs = rng.normal(size=(30, 3, 4))
    batch = PID(g, 0.05, u_min=-CAPACITIES, u_max=CAPACITIES)
    out = np.stack([batch.update(e) for e in errs])
    for j in range(4):
        single = PID(g[j], 0.05, u_min=-CAPACITIES[j], u_max=CAPACITIES[j])
        for b in range(3):
            single.reset()
            ref = [single.update(errs[k, b, j : j + 1])[0] for k in range(30)]
            np.testing.assert_allclose(out[:, b, j], ref, rtol=1e-12, atol=1e-12)
    pid = PID(PIDGains([1.0], [0.0], [0.0], [0.0]), 0.05, u_min=-1.0, u_max=1.0)
    assert pid.update([0.5], feedforward=[0.8])[0] == 1.0


def test_pid_input_errors():
    g = PIDGains([1.0, 2.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="dt"):
        PID(g, -0.1)
    with pytest.raises(ValueError, match="anti_windup"):
        PID(g, 0.1, anti_windup="clamp")
    with pytest.raises(TypeError, match="gains"):
        PID((1.0, 2.0, 3.0), 0.1)
    with pytest.raises(ValueError, match="u_min"):
        PID(g, 0.1, u_min=1.0, u_max=0.0)
    pid = PID(g, 0.1)
    with pytest.raises(ValueError, match=r"error must have shape \(\.\.\., 2\)"):
        pid.update([1.0, 2.0, 3.0])
    pid.update([[1.0, 2.0]])
    with pytest.raises(ValueError, match="reset"):
        pid.update([1.0, 2.0])
    pid.reset()
    pid.update([1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        pid.update([np.nan, 1.0])
    with pytest.raises(ValueError, match="PIDGains.ki"):
        PIDGains([1.0], [-1.0], [0.0], [0.0])
    with pytest.raises(ValueError, match="2 entries"):
        PIDGains([1.0, 2.0], [1.0, 2.0, 3.0], [0.0], [0.0])


@settings(max_examples=25, deadline=None)
@given(
    kp=st.floats(0, 1e3),
    ki=st.floats(0, 1e2),
    kd=st.floats(0, 1e3),
    tf=st.floats(0, 1.0),
    seed=st.integers(0, 2**16),
)
def test_pid_state_space_equals_pid_class(kp, ki, kd, tf, seed):
    """pid_discrete_ss (used for every stability check) is the PID class, unsaturated."""
    dt = 0.05
    A, B, C, D = pid_discrete_ss(kp, ki, kd, tf, dt)
    pid = PID(PIDGains([kp], [ki], [kd], [tf]), dt)
    e = np.random.default_rng(seed).normal(size=40)
    x = np.zeros((3, 1))
    x[2, 0] = e[0]  # the class starts with e_prev = e_0
    for ek in e:
        u_ss = (C @ x + D * ek).item()
        x = A @ x + B * ek
        assert pid.update([ek])[0] == pytest.approx(u_ss, rel=1e-9, abs=1e-9)


# ------------------------------------------------------------------------------------------
# tuning


def test_ultimate_points_pinned_and_pade_agrees():
    expect = {"x": (53.215, 17.317), "y": (143.918, 12.417), "psi": (413.07, 3.6991)}
    for m in channel_models():
        pt = ultimate_point(m, 0.05, 0.2)
        if m.name in expect:
            assert (pt.gain, pt.period) == pytest.approx(expect[m.name], rel=1e-3)
        # continuous loop with a Pade delay of dt/2 gives the same point
        gm, _pm, wpc, _wgc = control.margin(position_plant(m, actuator_lag=0.2, delay=0.025))
        assert pt.gain == pytest.approx(gm, rel=2e-3)
        assert pt.frequency == pytest.approx(wpc, rel=2e-3)
    # omega_u ~ sqrt(d / (M (T_a + dt/2))): the ultimate point measures the hull's damping
    y = channel_model(channel="y")
    assert ultimate_point(y).frequency == pytest.approx(np.sqrt(32.05 / 555.62 / 0.225), rel=0.02)
    # a faster fin moves the ultimate point up; it stays finite through the hold alone
    assert ultimate_point(y, 0.05, None).gain > ultimate_point(y, 0.05, 0.05).gain > 143.9


def test_pole_placement_is_a_triple_pole():
    m = channel_model(channel="x")
    kp, ki, kd = pole_placement_gains(m, 0.5)
    roots = np.roots([m.mass, m.damping + kd, kp, ki])
    np.testing.assert_allclose(roots, -0.5, atol=1e-4)
    with pytest.raises(ValueError, match="omega_n"):
        pole_placement_gains(channel_model(channel="psi"), 0.1)


def test_sampled_margins_agree_with_python_control():
    m = channel_model(channel="y")
    g = tune_tracking_pid(rule="ziegler-nichols")
    L, _ = pid_loop(m, (g.kp[1], g.ki[1], g.kd[1], g.tf[1]))
    mine = sampled_margins(L, 0.05)
    with warnings.catch_warnings():  # its "falling back to frd" note
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(L, returnall=True)
    assert mine.phase_margin == pytest.approx(np.min(pm), abs=0.05)
    assert mine.crossover == pytest.approx(wgc[np.argmin(pm)], rel=1e-3)
    assert mine.gain_margin == pytest.approx(np.min(gm[gm > 1]), rel=1e-3)
    assert mine.gain_reduction_margin == pytest.approx(np.max(gm[gm < 1]), rel=1e-3)


@pytest.fixture(scope="module")
def tuned():
    return tune_tracking_pid()


def test_default_tuning_pinned_and_stable(tuned):
    g = tuned
    assert g.channels == ("x", "y", "z", "psi")
    np.testing.assert_allclose(g.kp, [258.0, 382.7, 382.7, 225.1], rtol=5e-3)
    np.testing.assert_allclose(g.ki, [39.78, 61.12, 61.12, 57.82], rtol=1e-2)
    np.testing.assert_allclose(g.kd, [545.7, 766.6, 766.6, 208.9], rtol=5e-3)
    np.testing.assert_allclose(g.tf, 0.1)
    for i, m in enumerate(channel_models()):
        gains = (g.kp[i], g.ki[i], g.kd[i], g.tf[i])
        z = channel_closed_loop_poles(m, gains, 0.05, 0.2)
        assert np.max(np.abs(z)) < 0.99, m.name
        mg = pid_loop_margins(m, gains)
        assert mg.phase_margin >= 44.9 and mg.gain_margin >= 2.0
        # the continuous loop with a Pade delay of dt/2 is stable as well
        L = control.series(
            control.ss(g[i].transfer_function()),
            control.ss(position_plant(m, actuator_lag=0.2, delay=0.025)),
        )
        assert np.max(feedback_poles(L, control.tf([1.0], [1.0])).real) < 0
    assert "pole-placement" in g.source


def test_tuned_pid_tracks_figure_eight_channels(tuned):
    """The practical check (controllers.tuning docstring): from rest, saturating, with the lag."""
    r = simulate_tracking(tuned)
    x, y, z, psi = range(4)
    assert r["rms"][x] < 0.30 and r["rms"][y] < 0.25  # start-up transient included
    assert r["rms_second_half"][x] < 0.12 and r["rms_second_half"][y] < 0.02
    assert r["rms"][z] < 0.05 and r["rms_second_half"][z] < 1e-3  # the helix's ramp
    assert r["rms"][psi] < 0.02 and r["max_abs"][psi] < 0.08  # rad, against 24 v'
    # saturation only in the start-up transient, and no chatter / limit cycle after it
    assert np.all(r["saturated_second_half"] == 0)
    assert np.all(r["reversals_second_half"] <= 4)
    assert np.all(np.abs(r["tau"]) <= CAPACITIES + 1e-12)


def test_ziegler_nichols_is_too_slow_here():
    """Pinned finding: the ultimate-point rules do not track the surge channel."""
    g = tune_tracking_pid(rule="ziegler-nichols")
    kp, ki, kd = ultimate_rule_gains(ultimate_point(channel_model(channel="x")))
    assert (g.kp[0], g.ki[0], g.kd[0]) == pytest.approx((kp, ki, kd))
    assert kp == pytest.approx(0.6 * 53.215, rel=1e-3)
    r = simulate_tracking(g)
    # measured on the default figure-eight (omega = 0.125): 1.09 m and 0.74 m, against the
    # tuned rule's < 0.30 m and < 0.12 m (test_tuned_pid_tracks_figure_eight_channels)
    assert r["rms"][0] > 1.0 and r["rms_second_half"][0] > 0.5
    for i, m in enumerate(channel_models()):  # stable, but with little phase margin
        z = channel_closed_loop_poles(m, (g.kp[i], g.ki[i], g.kd[i], g.tf[i]))
        assert np.max(np.abs(z)) < 1.0
    assert set(ULTIMATE_RULES) >= {"ziegler-nichols", "tyreus-luyben", "zn-no-overshoot"}


def test_tuning_input_errors():
    with pytest.raises(ValueError, match="rule"):
        tune_tracking_pid(rule="cohen-coon")
    with pytest.raises(ValueError, match="omega_n"):
        tune_tracking_pid(omega_n=[0.5, 0.5])
    with pytest.raises(ValueError, match="dt"):
        tune_tracking_pid(dt=0.0)
    with pytest.raises(TypeError, match="hull"):
        tune_tracking_pid(hull=None)
    with pytest.raises(TypeError, match="controller"):
        simulate_tracking(object())
