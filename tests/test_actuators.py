"""Actuator modes: ideal, cycle-averaged fins, time-resolved fins."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from bauv_env.actuators import (
    ACTUATOR_MODES,
    NOMINAL_INFLOW,
    denormalize,
    make_actuator,
    normalize,
)
from bauv_env.fins import FlappingKinematics, foil_performance, pure_heave_thrust
from bauv_env.params import CAPACITIES, CaudalFinParams, DorsalFinParams
from bauv_env.theodorsen import theodorsen, theodorsen_approx, theodorsen_filter

DT, SUBSTEPS = 0.05, 5  # several hull sub-steps per control step
H = DT / SUBSTEPS


def _make(mode, **kwargs):
    return make_actuator(mode, dt=DT, substeps=SUBSTEPS, **kwargs)


def _run(act, commands, speeds, state=None):
    """Step through a sequence of commands; returns (state, forces (..., n * S, 4))."""
    if state is None:
        state = act.initial_state(np.shape(speeds[0]))
    out = []
    for c, u in zip(commands, speeds, strict=True):
        state, tau = act.step(state, c, u)
        out.append(tau)
    return state, np.concatenate(out, axis=-2)


# ------------------------------------------------------------------ factory and interface


def test_unknown_mode_names_the_nearest():
    with pytest.raises(ValueError, match=r"did you mean 'fins-resolved'\?") as info:
        make_actuator("fins_resolved", dt=DT, substeps=SUBSTEPS)
    assert "('fins', 'ideal', 'fins-resolved', 'fins-linear', 'fins-linear-resolved')" in str(
        info.value
    )
    with pytest.raises(ValueError, match=r"'idael'.*did you mean 'ideal'\?"):
        make_actuator("idael", dt=DT, substeps=SUBSTEPS)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"dt": 0.0}, ValueError, "dt must be > 0, got 0.0"),
        ({"substeps": 0}, ValueError, "substeps must be >= 1, got 0"),
        ({"substeps": 2.5}, TypeError, "substeps must be an int"),
        ({"capacities": [100, 50, 50]}, ValueError, r"capacities must have shape \(4,\)"),
        ({"capacities": [100, 50, -1, 1]}, ValueError, "capacities must be finite and > 0"),
        ({"rho": -1.0}, ValueError, "rho must be > 0, got -1.0"),
        ({"caudal": DorsalFinParams()}, TypeError, "caudal must be CaudalFinParams"),
    ],
)
def test_factory_rejects_bad_arguments(kwargs, error, message):
    args = {"dt": DT, "substeps": SUBSTEPS} | kwargs
    with pytest.raises(error, match=message):
        make_actuator("fins", **args)


@pytest.mark.parametrize(
    ("mode", "size"),
    [
        ("ideal", 0),
        ("fins", 4),
        ("fins-resolved", 7),
        ("fins-linear", 4),
        ("fins-linear-resolved", 20),
    ],
)
def test_interface(mode, size):
    act = _make(mode)
    assert act.mode == mode and act.state_size == size
    np.testing.assert_array_equal(act.capacities, [100.0, 50.0, 50.0, 1.0])
    assert act.initial_state().shape == (size,)
    assert act.initial_state((3, 5)).shape == (3, 5, size)
    assert act.initial_state(7).shape == (7, size)
    assert not np.any(act.initial_state((2,)))
    state, tau = act.step(act.initial_state((2,)), np.zeros((2, 4)), np.ones(2))
    assert state.shape == (2, size) and tau.shape == (2, SUBSTEPS, 4)
    assert act.capacity(np.zeros((3, 2))).shape == (3, 2, 4)
    assert set(ACTUATOR_MODES) == {
        *("ideal", "fins", "fins-resolved", "fins-linear", "fins-linear-resolved")
    }


@pytest.mark.parametrize("mode", ACTUATOR_MODES)
def test_step_rejects_bad_input(mode):
    act = _make(mode)
    s = act.initial_state()
    with pytest.raises(ValueError, match=r"command must have shape \(\.\.\., 4\)"):
        act.step(s, np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="inflow_speed must be finite"):
        act.step(s, np.zeros(4), np.nan)
    with pytest.raises(ValueError, match="command must be finite"):
        act.step(s, np.array([0, np.inf, 0, 0]), 1.0)
    with pytest.raises(ValueError, match=rf"state must have shape \(\.\.\., {act.state_size}\)"):
        act.step(np.zeros(act.state_size + 1), np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="incompatible batch shapes"):
        act.step(act.initial_state((3,)), np.zeros((2, 4)), 1.0)


# ------------------------------------------------------------------ ideal and normalisation


def test_ideal_is_command_times_capacity_clipped():
    act = _make("ideal")
    cmd = np.array([[0.3, -1.7, 0.0, 2.0], [-0.25, 0.5, 1.0, -0.999]])
    _, tau = act.step(act.initial_state((2,)), cmd, np.array([0.0, 3.0]))
    expected = np.clip(cmd, -1, 1) * CAPACITIES
    for j in range(SUBSTEPS):
        np.testing.assert_array_equal(tau[:, j], expected)


def test_normalize_roundtrip_and_clip():
    tau = np.array([[40.0, -25.0, 5.0, 0.5], [250.0, -80.0, 0.0, -3.0]])
    a = normalize(tau)
    np.testing.assert_allclose(a[0], [0.4, -0.5, 0.1, 0.5])
    np.testing.assert_array_equal(a[1], [1.0, -1.0, 0.0, -1.0])
    np.testing.assert_allclose(denormalize(a[0]), tau[0])
    np.testing.assert_allclose(normalize(tau, clip=False)[1], [2.5, -1.6, 0.0, -3.0])
    np.testing.assert_allclose(denormalize([2.0, 0, 0, 0], clip=False), [200.0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"tau must have shape \(\.\.\., 4\)"):
        normalize([1.0, 2.0])


# ------------------------------------------------------------------ fin capacities


def test_fin_capacities_are_garrick_at_the_amplitude_limit():
    act = _make("fins-linear")
    caudal, dorsal = CaudalFinParams(), DorsalFinParams()
    # docs/model.md §6.5: 100 N at 2.57 m/s and 5.27 Hz needs h0 = 0.0720 m.
    assert act.amplitude_limits[0] == pytest.approx(0.0720, abs=5e-5)
    speeds = np.array([0.0, 0.3, 0.5, 0.8, 1.0, NOMINAL_INFLOW, 4.0])
    cap = act.capacity(speeds)
    # Against the closed form fins.pure_heave_thrust (exact C, no tables) at the clamped speed:
    # checks the speed tables and the clamp (the amplitude limits come from the same gain).
    n, lever = dorsal.n_fins, dorsal.yaw_lever_arm
    u = np.maximum(speeds, 0.3)
    garrick = np.stack(
        [
            pure_heave_thrust(caudal, 1025.0, u, 5.27, act.amplitude_limits[0]),
            n * pure_heave_thrust(dorsal, 1025.0, u, 6.0, act.amplitude_limits[1]),
            n * pure_heave_thrust(dorsal, 1025.0, u, 6.0, act.amplitude_limits[2]),
            n * lever * pure_heave_thrust(dorsal, 1025.0, u, 6.0, act.amplitude_limits[3]),
        ],
        axis=-1,
    )
    np.testing.assert_allclose(cap, np.minimum(garrick, CAPACITIES), rtol=2e-5)
    np.testing.assert_array_equal(act.capacity(NOMINAL_INFLOW), CAPACITIES)  # exact node
    np.testing.assert_array_equal(act.capacity(-1.0), act.capacity(1.0))  # |u_r|
    # Measured (default fins), N, N, N, N m:
    #   U = 0 (and <= 0.3): 84.01, 35.37, 35.37, 0.7074
    #   U = 0.5:            84.58, 36.05, 36.05, 0.7211
    #   U = 1.0:            87.01, 38.70, 38.70, 0.7740
    #   U = 2.57:           100,   50,    50,    1
    # Garrick's static thrust (C -> 1/2 as k -> inf) keeps 84 % (caudal) and 71 % (dorsal)
    # of nominal at rest: enough for the default tasks' 46 N surge, 20 N sway, 5 N heave; the
    # 0.675 N m yaw peak of the fig-8 is within the 0.707-0.750 N m available at |u_r| <= 0.8.
    np.testing.assert_allclose(cap[0], [84.01, 35.37, 35.37, 0.7074], rtol=2e-4)
    np.testing.assert_allclose(cap[2], [84.58, 36.05, 36.05, 0.7211], rtol=2e-4)
    np.testing.assert_allclose(cap[4], [87.01, 38.70, 38.70, 0.7740], rtol=2e-4)
    assert np.all(cap[:4] >= [46.1, 19.7, 4.81, 0.675])  # docs/model.md §5.3: demands at 0.15
    np.testing.assert_array_equal(cap[-1], CAPACITIES)  # faster than cruise: drive-limited


@pytest.mark.parametrize("mode", ["fins-linear", "fins-linear-resolved"])
def test_full_command_settles_at_capacity(mode):
    act = _make(mode)
    speeds = np.array([0.0, 0.8, 2.57, 3.5])
    cmd = np.array([1.0, -1.0, 1.0, -1.0])
    _, tau = _run(act, [np.broadcast_to(cmd, (4, 4))] * 100, [speeds] * 100)
    cap = act.capacity(speeds) * np.sign(cmd)
    window = tau[:, -round(20 / 6.0 / H) :]  # last 3.33 s: 20 dorsal cycles, 17.6 caudal
    tol = 2e-3 if mode == "fins-linear" else 1.2e-2  # the resolved fins carry the fit's error
    np.testing.assert_allclose(window.mean(axis=1), cap, rtol=tol)


# ------------------------------------------------------------------ cycle mean vs resolved


def test_fins_agree_with_resolved_fins_over_whole_cycles():
    commands = np.array(
        [[1.0, 1.0, 1.0, 1.0], [0.5, -0.5, 0.25, -1.0], [-1.0, 0.1, -0.7, 0.3], [0.05, -1, 1, 0.6]]
    )
    speeds = np.array([0.0, 0.5, 1.0, 2.57, 4.0, -1.5])
    cmd = np.repeat(commands, len(speeds), axis=0)  # batch of 24 cases
    u = np.tile(speeds, len(commands))
    fins, resolved = _make("fins-linear"), _make("fins-linear-resolved")
    n_steps, warm = 160, 60  # 3 s of settling (16 amplitude time constants), 5 s recorded
    _, tf = _run(fins, [cmd] * n_steps, [u] * n_steps)
    _, tr = _run(resolved, [cmd] * n_steps, [u] * n_steps)
    tf, tr = tf[:, warm * SUBSTEPS :], tr[:, warm * SUBSTEPS :]
    worst = 0.0
    for ch, freq in enumerate(resolved.frequencies):
        n = round(np.floor(tr.shape[1] * H * freq) / freq / H)  # whole cycles (to 0.5 sub-step)
        mean_f, mean_r = tf[:, :n, ch].mean(axis=1), tr[:, :n, ch].mean(axis=1)
        # fins is constant at steady amplitude; the resolved ripple is large.
        assert np.all(np.abs(tf[:, :n, ch] - mean_f[:, None]) <= 1e-6 * np.abs(mean_f[:, None]))
        assert np.all(tr[:, :n, ch].std(axis=1) > 0.5 * np.abs(mean_r))
        rel = mean_r / mean_f - 1.0
        worst = max(worst, np.max(np.abs(rel)))
        # The disagreement is the Theodorsen fit's |C|^2 error at this channel's k
        # (resolved = fit filter, fins = exact C): pinned to 1e-3.
        speed = np.clip(np.abs(u), 0.3, 25.0)
        k = 2 * np.pi * freq * resolved._semichord[ch] / speed
        fit_ratio = np.abs(theodorsen_approx(k)) ** 2 / np.abs(theodorsen(k)) ** 2
        np.testing.assert_allclose(mean_r / mean_f, fit_ratio, atol=1e-3)
    # Largest disagreement measured: 1.07 % (dorsal channels at 1 m/s, k = 1.50). The
    # tolerance is the fit's worst |C|^2 error over the fins' k range, 1.1 %, plus the
    # whole-cycle window's 0.1 %.
    assert worst < 1.2e-2
    print(f"largest fins vs fins-resolved disagreement: {worst:.4%}")


def test_resolved_ripple_is_at_twice_the_flapping_frequency():
    act = _make("fins-linear-resolved")
    _, tau = _run(act, [np.array([1.0, 0, 0, 0])] * 120, [np.array(2.57)] * 120)
    x = tau[-1000:, 0]  # 10 s of caudal force
    spec = np.abs(np.fft.rfft(x - x.mean()))
    freqs = np.fft.rfftfreq(x.size, H)
    assert freqs[np.argmax(spec)] == pytest.approx(2 * 5.27, abs=0.1)
    assert x.min() >= -1e-9 and x.max() > 1.8 * x.mean()  # pure heave: 0 ... 2 T_bar


def test_resolved_force_matches_independent_filter_simulation():
    # The resolved caudal force during a rise from rest, reproduced independently: the
    # prescribed heave h(t) = h0_max |A(t)| sin(omega t) on a fine grid, its numerical
    # derivative as downwash, the Theodorsen filter by scipy.signal.lsim (exact for the
    # interpolated input), T = 2 pi rho b s_p y_f^2 times the reverse ratio, averaged per
    # hull sub-step.
    caudal = CaudalFinParams(reverse_thrust_ratio=0.5)
    act = _make("fins-linear-resolved", caudal=caudal)
    speed, command, n_steps = 1.2, -0.6, 8
    _, tau = _run(act, [np.array([command, 0, 0, 0])] * n_steps, [np.array(speed)] * n_steps)

    r = act.speed_ratio(speed)[0]
    target = -min(np.sqrt(0.6 / (0.5 * r)), 1.0)
    n_fine = 400  # per hull sub-step
    t = np.linspace(0.0, n_steps * DT, n_steps * SUBSTEPS * n_fine + 1)
    amp = target * (1.0 - np.exp(-t / caudal.amplitude_time_constant))
    h = act.amplitude_limits[0] * np.abs(amp) * np.sin(2 * np.pi * caudal.f_max * t)
    q = np.gradient(h, t, edge_order=2)
    a, b, c, d = theodorsen_filter(speed, caudal.semichord)
    _, y, _ = signal.lsim((a, b, c, d), q, t)
    force = -0.5 * 2 * np.pi * 1025.0 * caudal.semichord * caudal.span * y**2
    cells = force[:-1].reshape(-1, n_fine)
    ends = np.append(cells[1:, 0], force[-1])
    reference = (cells.sum(axis=1) - 0.5 * cells[:, 0] + 0.5 * ends) / n_fine  # trapezoid
    # Measured agreement 3.5e-5 of the peak (RK4 at 38 steps per cycle vs lsim on 400 per
    # sub-step); leaving out the reverse ratio, the h' = d|A|/dt sin term or the lag fails it.
    np.testing.assert_allclose(tau[:, 0], reference, rtol=2e-4, atol=2e-4 * abs(reference).max())


def test_amplitude_limits_make_the_nominal_capacity_by_phasor_garrick():
    """Independent of the closed form the actuator sizes its strokes with: Garrick's general
    phasor thrust (fins.foil_performance) at each amplitude limit, nominal speed and f_max."""
    act = _make("fins-linear")
    multiplier = [1.0, act.dorsal.n_fins, act.dorsal.n_fins, act.dorsal.n_fins]
    multiplier[3] *= act.dorsal.yaw_lever_arm
    fins = (act.caudal, act.dorsal, act.dorsal, act.dorsal)
    for fin, h0, k, cap in zip(fins, act.amplitude_limits, multiplier, CAPACITIES, strict=True):
        kin = FlappingKinematics(heave_amplitude=float(h0), frequency=fin.f_max)
        thrust = foil_performance(fin, 1025.0, NOMINAL_INFLOW, kin).thrust
        assert k * thrust == pytest.approx(cap, rel=1e-12)


@pytest.mark.parametrize("mode", ["fins-linear", "fins-linear-resolved"])
def test_amplitude_is_drive_limited_above_cruise(mode):
    # Flapping at full amplitude at low speed, then the inflow jumps above cruise: the drive
    # cuts the amplitude to 1/sqrt(r) at once, so the force stays at its nominal value.
    act = _make(mode)
    state, _ = _run(act, [np.ones(4)] * 40, [np.array(0.5)] * 40)
    assert np.all(state[:4] > 0.999)
    state, tau = act.step(state, np.ones(4), 4.0)
    r = act.speed_ratio(4.0)
    assert np.all(r > 1.02)
    assert np.all(state[:4] <= 1.0 / np.sqrt(r) + 1e-12)
    if mode == "fins-linear":
        np.testing.assert_allclose(tau, np.broadcast_to(CAPACITIES, tau.shape), rtol=1e-12)


# ------------------------------------------------------------------ capacity never exceeded

_cmd = st.lists(
    st.lists(st.floats(-1.5, 1.5, allow_nan=False), min_size=4, max_size=4),
    min_size=1,
    max_size=12,
)
_speed = st.lists(st.floats(-6.0, 30.0, allow_nan=False), min_size=12, max_size=12)


@settings(max_examples=60, deadline=None)
@given(
    commands=_cmd,
    speeds=_speed,
    reverse=st.sampled_from([1.0, 0.4, 0.0]),
    mode=st.sampled_from(["fins", "fins-linear", "ideal"]),
)
def test_no_channel_exceeds_its_capacity(commands, speeds, reverse, mode):
    act = _make(mode, caudal=CaudalFinParams(reverse_thrust_ratio=reverse))
    state = act.initial_state()
    for c, u in zip(commands, speeds, strict=False):
        state, tau = act.step(state, np.array(c), u)
        cap = act.capacity(u)
        assert np.all(np.abs(tau) <= cap)
        if mode != "ideal":
            assert np.all(tau[:, 0] >= -reverse * cap[0])  # reverse thrust ratio
        if mode == "fins":  # sway and yaw share the dorsal strokes: the unit disc
            assert np.all((tau[:, 1] / cap[1]) ** 2 + (tau[:, 3] / cap[3]) ** 2 <= 1 + 1e-12)


# ------------------------------------------------------------------ fin dynamics


@pytest.mark.parametrize("mode", ["fins-linear", "fins-linear-resolved"])
def test_step_command_rises_over_several_steps(mode):
    act = _make(mode)
    _, tau = _run(act, [np.ones(4)] * 30, [np.array(1.0)] * 30)
    per_step = tau.reshape(30, SUBSTEPS, 4).mean(axis=1)  # mean force per control step
    final = act.capacity(1.0)
    # (1 - exp(-t/T_a))^2 with T_a = 0.19 s: under 10 % in the first step, under 75 % after
    # four, within 2 % (resolved: 3 %) by 1.5 s.
    assert np.all(per_step[0] < 0.1 * final)
    assert np.all(per_step[3] < 0.75 * final)
    assert np.all(per_step[1] > per_step[0]) and np.all(per_step[3] > per_step[1])
    last = tau[-round(3 / 5.27 / H) :].mean(axis=0)  # last 3 caudal cycles (3.4 dorsal)
    np.testing.assert_allclose(last, final, rtol=0.02 if mode == "fins-linear" else 0.04)
    if mode == "fins-linear":
        assert np.all(np.diff(tau, axis=0) >= 0)  # monotone rise, no overshoot


def test_sign_reversal_passes_through_zero():
    act = _make("fins-linear")
    state, _ = _run(act, [np.ones(4)] * 40, [np.array(1.0)] * 40)
    _, tau = _run(act, [-np.ones(4)] * 40, [np.array(1.0)] * 40, state=state)
    cap = act.capacity(1.0)
    jumps = np.abs(np.diff(tau, axis=0)) / cap
    # Per 10 ms sub-step at most d(A|A|) = 2 |A| (2 / T_a) h = 0.21 of capacity (T_a = 0.19 s,
    # A from 1 to -1); an instant flip would be 2.0.
    assert jumps.max() < 0.22
    for ch in range(4):
        sign_change = np.nonzero(np.diff(np.sign(tau[:, ch])))[0]
        assert sign_change.size == 1  # crosses once, through small values
        assert np.abs(tau[sign_change[0], ch]) < 0.02 * cap[ch]
    np.testing.assert_allclose(tau[-1], -cap, rtol=1e-3)


@pytest.mark.parametrize("mode", ACTUATOR_MODES)
def test_zero_command_gives_zero_force(mode):
    act = _make(mode)
    _, tau = _run(act, [np.zeros(4)] * 10, [np.array(0.7)] * 10)
    assert np.all(tau == 0.0)
    if mode != "ideal":
        # After flapping, a zero command lets the fins come to rest.
        state, _ = _run(act, [np.ones(4)] * 20, [np.array(0.7)] * 20)
        _, tau = _run(act, [np.zeros(4)] * 40, [np.array(0.7)] * 40, state=state)
        assert np.all(np.abs(tau[-SUBSTEPS:]) < 1e-3 * act.capacity(0.7))


# ------------------------------------------------------------------ batching and purity


@pytest.mark.parametrize("mode", ACTUATOR_MODES)
@pytest.mark.parametrize("batch", [(7,), (3, 5)])
def test_batch_equals_loop_of_singles(mode, batch):
    act = _make(mode)
    rng = np.random.default_rng(12)
    n_steps = 6
    cmds = rng.uniform(-1, 1, (n_steps, *batch, 4))
    speeds = rng.uniform(-1.0, 3.0, (n_steps, *batch))
    state_b, tau_b = _run(act, list(cmds), list(speeds))
    assert state_b.shape == (*batch, act.state_size)
    assert tau_b.shape == (*batch, n_steps * SUBSTEPS, 4)
    for idx in np.ndindex(batch):
        state_1, tau_1 = _run(act, [c[idx] for c in cmds], [u[idx] for u in speeds])
        np.testing.assert_allclose(state_b[idx], state_1, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(tau_b[idx], tau_1, rtol=1e-13, atol=1e-13)
    # A scalar speed broadcasts over the batch.
    state, tau = act.step(act.initial_state(batch), cmds[0], 1.0)
    assert tau.shape == (*batch, SUBSTEPS, 4)


@pytest.mark.parametrize("mode", ACTUATOR_MODES)
def test_inputs_are_not_mutated(mode):
    act = _make(mode)
    state, _ = _run(act, [np.full(4, 0.6)] * 3, [np.array(1.0)] * 3)
    cmd = np.array([0.9, -0.4, 1.4, -0.2])
    speed = np.array(0.8)
    copies = state.copy(), cmd.copy(), speed.copy()
    for arr in (state, cmd, speed):
        arr.setflags(write=False)  # a write would raise
    new_state, tau = act.step(state, cmd, speed)
    for arr, ref in zip((state, cmd, speed), copies, strict=True):
        np.testing.assert_array_equal(arr, ref)
    assert not np.shares_memory(new_state, state) and new_state.flags.writeable
    assert tau.flags.writeable


def test_custom_capacities_and_fins():
    # A bigger nominal needs a bigger amplitude, in proportion to sqrt(capacity).
    base = _make("fins-linear")
    big = _make("fins-linear", capacities=[200.0, 50.0, 50.0, 4.0])
    np.testing.assert_allclose(
        big.amplitude_limits / base.amplitude_limits, np.sqrt([2.0, 1.0, 1.0, 4.0])
    )
    # A longer amplitude lag slows the rise.
    slow = _make(
        "fins-linear", caudal=dataclasses.replace(CaudalFinParams(), amplitude_lag_cycles=3.0)
    )
    _, fast_tau = _run(base, [np.ones(4)] * 4, [np.array(1.0)] * 4)
    _, slow_tau = _run(slow, [np.ones(4)] * 4, [np.array(1.0)] * 4)
    assert slow_tau[-1, 0] < fast_tau[-1, 0]
    np.testing.assert_array_equal(slow_tau[:, 1:], fast_tau[:, 1:])


@settings(max_examples=40, deadline=None)
@given(
    commands=_cmd,
    speeds=_speed,
    reverse=st.sampled_from([1.0, 0.4, 0.0]),
    mode=st.sampled_from(ACTUATOR_MODES),
    substeps=st.sampled_from([1, 3]),
)
def test_one_vehicle_on_floats_matches_the_arrays_bit_for_bit(
    commands, speeds, reverse, mode, substeps
):
    # step_components (the single env's path) and a batch of three copies (the vector env's)
    # must give the same numbers, not merely close ones.
    act = make_actuator(
        mode, dt=DT, substeps=substeps, caudal=CaudalFinParams(reverse_thrust_ratio=reverse)
    )
    floats = act.initial_state().tolist()
    batch = act.initial_state((3,))
    for c, u in zip(commands[:4] if mode.endswith("resolved") else commands, speeds, strict=False):
        c = np.clip(c, -1.0, 1.0)
        floats, tau_floats = act.step_components(floats, c.tolist(), u)
        batch, tau_batch = act.step_trusted(batch, np.tile(c, (3, 1)), np.full(3, u))
        assert all(type(v) is float for v in floats)
        for i in range(3):
            assert batch[i].tolist() == floats
            assert tau_batch[i].tolist() == [list(t) for t in tau_floats]
