"""The constrained fin envelope (bauv_env/fin_kinematics.py, docs/model.md §7.7)."""

import math

import numpy as np
import pytest
from scipy.special import hankel2

from bauv_env.fin_kinematics import fin_envelope
from bauv_env.fin_quasi_steady import stroke_kinematics, stroke_loads
from bauv_env.params import CaudalFinParams, DorsalFinParams

RHO = 1025.0  # kg/m^3, docs/model.md §3.6
FINS = [CaudalFinParams(), DorsalFinParams()]
IDS = ["caudal", "dorsal"]


def garrick_1936(rho, b, a, span, u, f, h0, alpha0, phi, c=None, n=512, series=False):
    """Mean thrust (N) by Garrick, NACA Report 567 (1936), evaluated in the time domain.

    Independent of the project's phasor code: h = h0 sin(wt), alpha = alpha0 sin(wt + phi)
    (h down, alpha nose up, pivot a semichords aft of mid-chord), C(k) from the Hankel
    functions, L = pi rho b^2 (h'' + U alpha' - b a alpha'') + 2 pi rho U b C Q,
    Q = h' + U alpha + b (1/2 - a) alpha', leading-edge suction S = (sqrt 2 / 2)(2 C Q - b alpha'),
    P_x = pi rho b S^2 - alpha L, averaged over one period, times the span. ``series``: the
    instantaneous thrust at t = j / (n f) instead (N, n samples).
    """
    w = 2 * math.pi * f
    if c is None:
        k = w * b / u
        c = hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))
    t = np.arange(n) / (n * f)
    e = np.exp(1j * w * t)
    hh = -1j * h0  # sin(wt) = Re(-i e^{iwt})
    aa = -1j * alpha0 * np.exp(1j * phi)

    def re(z):
        return (z * e).real

    h_dd = re(-(w**2) * hh)
    al, al_d, al_dd = re(aa), re(1j * w * aa), re(-(w**2) * aa)
    q_hat = 1j * w * hh + u * aa + b * (0.5 - a) * 1j * w * aa
    cq = re(c * q_hat)
    lift = math.pi * rho * b**2 * (h_dd + u * al_d - b * a * al_dd) + 2 * math.pi * rho * u * b * cq
    suction = math.sqrt(2) / 2 * (2 * cq - b * al_d)
    thrust = span * (math.pi * rho * b * suction**2 - al * lift)
    return thrust if series else float(np.mean(thrust))


@pytest.mark.parametrize("fin", FINS, ids=IDS)
def test_envelope_inside_limits_0_to_3(fin):
    env = fin_envelope(fin, RHO)
    m = env.speed <= 3.0 + 1e-9
    assert np.all(env.aoa[m] <= fin.alpha_max * (1 + 1e-9))
    assert np.all(env.drive_force[m] <= fin.drive_force_max * (1 + 1e-9))
    assert np.all(env.drive_moment[m] <= fin.drive_moment_max * (1 + 1e-9))
    assert np.all(env.heave[m] <= fin.stroke_ratio * fin.chord * (1 + 1e-9))
    assert np.all(env.frequency[m] <= fin.f_max * (1 + 1e-9))
    assert np.all(env.thrust[m] > 0)  # it pushes from rest to 3 m/s
    assert np.all(env.pitch[m] <= fin.pitch_amplitude_max * (1 + 1e-9))
    garrick = m & ~env.quasi_steady
    st = 2 * env.frequency[garrick] * env.heave[garrick] / env.speed[garrick]
    assert np.all(st <= fin.strouhal_max * (1 + 1e-9))
    # No step of more than 5 % between neighbouring table nodes (0.025 / 0.01 m/s apart;
    # computed 4.9 %, near the hand-over, where the capacity changes fastest)
    assert np.max(np.abs(np.diff(env.thrust[m])) / env.thrust[m][:-1]) < 0.05


@pytest.mark.parametrize("fin", FINS, ids=IDS)
def test_garrick_regime_thrust_is_garricks(fin):
    env = fin_envelope(fin, RHO)
    for i in np.flatnonzero(~env.quasi_steady & (env.speed <= 3.0 + 1e-9))[::4]:
        ref = garrick_1936(
            RHO, fin.semichord, fin.pivot, fin.span, env.speed[i],
            env.frequency[i], env.heave[i], env.pitch[i], env.phase[i],
        )  # fmt: skip
        assert env.thrust[i] == pytest.approx(ref, rel=0.01)


@pytest.mark.parametrize("fin", FINS, ids=IDS)
def test_continuity_at_the_handover(fin):
    env = fin_envelope(fin, RHO)
    assert env.handover == fin.handover_inflow
    assert abs(env.handover_mismatch) <= 0.01  # QS vs Garrick at U_h: computed 0.3 %, 0.6 %
    assert 0.3 < env.kappa < 1.5


@pytest.mark.parametrize("fin", FINS, ids=IDS)
def test_quasi_steady_thrust_obeys_momentum(fin):
    env = fin_envelope(fin, RHO)
    qs = env.quasi_steady
    assert qs.sum() >= 5 and env.speed[qs].min() == 0.0
    area = 2 * env.heave[qs] * fin.span  # A_d = 2 h0 s
    u, v = env.speed[qs], env.induced[qs]
    np.testing.assert_allclose(env.thrust[qs], 2 * RHO * area * (u + v) * v, rtol=1e-3)


def test_quasi_steady_small_amplitude_limit_is_quasi_steady_theodorsen():
    # kappa = 1, no drag, small angles, fast flow: Theodorsen's loads with C = 1.
    fin = CaudalFinParams()
    kin = stroke_kinematics(fin, 2.0, 0.002, 0.01, 10.0)
    out = stroke_loads(fin, RHO, kin, 10.0, 1.0, 0.0)
    a1 = np.fft.rfft(kin["alpha"])[1] / 32  # first harmonic, as a sine phasor
    alpha0, phi = abs(a1), np.angle(a1 * 1j)
    ref = garrick_1936(
        RHO, fin.semichord, fin.pivot, fin.span, 10.0, 2.0, 0.002, alpha0, phi, c=1.0
    )
    assert float(out["thrust"]) == pytest.approx(ref, rel=0.01)


def test_fins_command_writes_its_files(tmp_path):
    from agents.cli import main

    assert main(["fins", "--out", str(tmp_path)]) == 0
    for name in ("fins.png", "fins.md", "fins.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert "feasib" in (tmp_path / "fins.md").read_text()


# --------------------------------------- the default actuator "fins" (its operating points)

# m/s: both regimes, the hand-over, and speeds between table nodes (the step interpolates there)
SPEEDS = (0.0, 0.4, 0.9337, 1.1, 1.7097, 1.99, 2.0, 2.2831, 2.57, 3.0)
COMMANDS = (
    (1.0, 1.0, 1.0, 1.0),  # every channel at capacity (sway and yaw share the dorsal strokes)
    (0.35, -1.0, 0.4, 0.8),
    (-1.0, 0.3, -0.05, -1.0),  # reverse thrust
    (0.04, 0.02, 0.0, 0.1),  # small strokes
)


def _fins(**kwargs):
    from bauv_env.actuators import make_actuator

    return make_actuator("fins", dt=0.05, substeps=1, **kwargs)


@pytest.mark.slow  # 36 operating points: ~30 s
def test_operating_points_stay_inside_the_limits_and_deliver_their_kinematics_thrust():
    from bauv_env.fin_operating_point import FIN_NAMES

    act = _fins()
    seen = set()
    for u in SPEEDS:
        for c in COMMANDS:
            op = act.operating_point(c, u)
            for name in FIN_NAMES:
                r, fin = op[name], act.caudal if name == "caudal" else act.dorsal
                assert r["aoa"] <= fin.alpha_max * (1 + 1e-9), (name, u, c)
                assert r["drive_force"] <= fin.drive_force_max * (1 + 1e-9), (name, u, c)
                assert r["drive_moment"] <= fin.drive_moment_max * (1 + 1e-9), (name, u, c)
                assert r["heave"] <= fin.stroke_ratio * fin.chord * (1 + 1e-9)
                assert r["pitch"] <= fin.pitch_amplitude_max * (1 + 1e-9)
                assert 0.0 < r["frequency"] <= fin.f_max * (1 + 1e-9)
                assert (r["pivot"], r["semichord"], r["span"]) == (
                    fin.pivot, fin.semichord, fin.span
                )  # fmt: skip
                if r["force"] == 0.0:
                    assert r["thrust"] == 0.0 and r["heave"] == 0.0
                    continue
                seen.add(r["regime"])
                if r["regime"] == "garrick":
                    ref = garrick_1936(
                        RHO, fin.semichord, fin.pivot, fin.span, u,
                        r["frequency"], r["heave"], r["pitch"], r["phase"],
                    )  # fmt: skip
                    assert r["force"] == pytest.approx(ref, rel=0.01), (name, u, c)
                    assert 2 * r["frequency"] * r["heave"] / u <= fin.strouhal_max * (1 + 1e-9)
                else:  # the quasi-steady stroke's thrust is the momentum of its induced flow
                    area = 2 * r["heave"] * fin.span
                    v = r["induced"]
                    momentum = 2 * RHO * area * (u + v) * v
                    assert r["thrust"] == pytest.approx(momentum, rel=1e-3), (name, u, c)
                    assert r["force"] == pytest.approx(r["thrust"], rel=0.01), (name, u, c)
            # The fins' forces add up to the delivered generalized force (the pair's geometry:
            # fore-aft components at -+ yaw_lever_arm to port and starboard).
            tau = op["tau"]
            lever = act.dorsal.yaw_lever_arm
            port, stbd = op["dorsal_port"], op["dorsal_starboard"]
            assert tau[1] == pytest.approx(
                port["force"] * math.cos(port["direction"])
                + stbd["force"] * math.cos(stbd["direction"]), abs=1e-9
            )  # fmt: skip
            assert tau[3] == pytest.approx(
                lever * (port["force"] * math.sin(port["direction"])
                         - stbd["force"] * math.sin(stbd["direction"])), abs=1e-9
            )  # fmt: skip
            heave = op["heave_port"]
            assert tau[2] == pytest.approx(2 * heave["force"] * math.cos(heave["direction"]))
            assert abs(tau[0]) == pytest.approx(op["caudal"]["force"])
    assert seen == {"garrick", "quasi-steady"}


def test_operating_point_is_what_the_step_settles_on():
    act = _fins(caudal=CaudalFinParams(reverse_thrust_ratio=0.6))
    for u, c in ((0.6, (0.5, -0.7, 0.2, 0.9)), (2.57, (-1.0, 0.3, -1.0, -0.2))):
        state = act.initial_state()
        for _ in range(200):  # 10 s: 50 lag time constants
            state, tau = act.step(state, np.array(c), u)
        op = act.operating_point(c, u)
        np.testing.assert_allclose(tau[0], op["tau"], rtol=1e-12, atol=1e-12)
        assert op["caudal"]["force"] == pytest.approx(abs(tau[0][0]), rel=1e-12)
        if c[0] < 0:  # a reversed stroke delivers reverse_thrust_ratio of its own thrust
            assert op["caudal"]["force"] == pytest.approx(0.6 * op["caudal"]["thrust"], rel=0.01)


def test_resolved_ripple_follows_the_scaled_frequency_below_the_handover():
    from bauv_env.actuators import make_actuator

    act = make_actuator("fins-resolved", dt=0.05, substeps=7)
    f_full = act.caudal_envelope.frequency[0]  # the full stroke's at rest
    state, forces = act.initial_state(), []
    for _ in range(1200):  # 60 s at a quarter of the force: |A| = 0.5, f = f(0) / 2
        state, tau = act.step(state, np.array([0.25 * 41.0 / 100.0, 0.0, 0.0, 0.0]), 0.0)
        forces.append(tau[:, 0])
    x = np.concatenate(forces[200:])
    spec = np.abs(np.fft.rfft(x - x.mean()))
    freq = np.fft.rfftfreq(x.size, 0.05 / 7)
    a = np.sqrt(0.25 * 41.0 / float(act.capacity(0.0)[0]))  # the settled amplitude fraction
    # Thrust pulses twice per stroke (the 2nd harmonic dominates): 2 f(0) |A|.
    assert freq[np.argmax(spec)] == pytest.approx(2 * f_full * a, rel=0.02)


def _SCALAR():
    from bauv_env.elementwise import SCALAR

    return SCALAR


def test_sway_and_yaw_share_the_dorsal_strokes():
    act = _fins()
    u = 1.0
    cap = act.capacity(u)
    nominal = act.capacities

    def settled(c):
        state = act.initial_state()
        for _ in range(200):
            state, tau = act.step(state, np.array(c), u)
        return tau[0]

    # Inside the disc: delivered as asked.
    ask = np.array([0.0, 0.3, 0.0, 0.5])
    got = settled(ask)
    assert (ask[1] * nominal[1] / cap[1]) ** 2 + (ask[3] * nominal[3] / cap[3]) ** 2 < 1
    np.testing.assert_allclose(got[[1, 3]], ask[[1, 3]] * nominal[[1, 3]], rtol=1e-9)
    # Outside: on the circle, in the asked direction (normalised units).
    ask = np.array([0.0, 1.0, 0.0, 1.0])
    got = settled(ask)
    d = got[[1, 3]] / cap[[1, 3]]
    assert np.hypot(*d) == pytest.approx(1.0, rel=1e-9)
    want = ask[[1, 3]] * nominal[[1, 3]] / cap[[1, 3]]
    assert d[0] / d[1] == pytest.approx(want[0] / want[1], rel=1e-9)
    # During transients the pair never leaves the disc: |A_Y|^4 + |A_N|^4 <= 1 is convex and
    # the lag moves the amplitudes on straight lines between points inside it.
    rng = np.random.default_rng(3)
    state = act.initial_state()
    for _ in range(300):
        state, tau = act.step(state, rng.uniform(-1, 1, 4), rng.uniform(0.0, 3.0))
        assert state[1] ** 4 + state[3] ** 4 <= 1 + 1e-12


def test_odd_dorsal_fins_are_refused():
    with pytest.raises(ValueError, match="n_fins = 3.*even"):
        _fins(dorsal=DorsalFinParams(n_fins=3))


def test_operating_point_rejects_bad_input():
    act = _fins()
    with pytest.raises(ValueError, match=r"command must have shape \(4,\)"):
        act.operating_point([1.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="inflow_speed"):
        act.operating_point([1.0, 0.0, 0.0, 0.0], float("nan"))


def test_the_linear_fins_stay_available_and_differ():
    from bauv_env.actuators import make_actuator

    linear = make_actuator("fins-linear", dt=0.05, substeps=1)
    # Today's model is kept as it was: 84 N at rest and the nominal 100 N at 2.57 m/s (its own
    # tests are tests/test_actuators.py); the envelope makes less.
    assert linear.capacity(0.0)[0] == pytest.approx(84.0, abs=0.05)
    assert linear.capacity(2.57)[0] == pytest.approx(100.0)
    assert _fins().capacity(2.57)[0] < 0.65 * 100.0


# ------------------------------------------------------------ "fins-resolved": the stroke's ripple


def test_resolved_waveform_is_garricks_instantaneous_thrust():
    env = fin_envelope(CaudalFinParams(), RHO)
    fin = CaudalFinParams()
    i = int(np.flatnonzero(env.speed == 2.57)[0])  # a Garrick node
    n = 256
    ref = garrick_1936(
        RHO, fin.semichord, fin.pivot, fin.span, 2.57,
        env.frequency[i], env.heave[i], env.pitch[i], env.phase[i], n=n, series=True,
    )  # fmt: skip
    phase = 2 * math.pi * np.arange(n) / n
    orders = np.arange(env.harmonics.shape[1])
    wave = np.real(np.exp(1j * np.outer(phase, orders)) @ env.harmonics[i])
    np.testing.assert_allclose(wave, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


@pytest.mark.parametrize("u", [0.5, 2.57])
def test_resolved_fins_average_to_the_cycle_mean(u):
    from bauv_env.actuators import make_actuator

    c = np.array([1.0, 0.4, -0.6, 0.7])
    mean = make_actuator("fins", dt=0.05, substeps=7)
    resolved = make_actuator("fins-resolved", dt=0.05, substeps=7)
    sm, sr = mean.initial_state(), resolved.initial_state()
    tm, tr = [], []
    for _ in range(1000):  # 50 s: about 200 caudal cycles
        sm, a = mean.step(sm, c, u)
        sr, b = resolved.step(sr, c, u)
        tm.append(a)
        tr.append(b)
    tm, tr = np.concatenate(tm[100:]), np.concatenate(tr[100:])
    np.testing.assert_allclose(tr.mean(axis=0), tm.mean(axis=0), rtol=5e-3)
    assert np.all(np.abs(tr).max(axis=0) > 1.2 * np.abs(tm.mean(axis=0)))  # it ripples


# ------------------------------------------------------------------- the shipped tables


def test_every_table_node_is_its_own_strokes_thrust():
    """The shipped tables against the physics code, node by node: each node's stroke,
    evaluated afresh, makes the node's thrust (and stays inside the limits)."""
    from bauv_env.fin_kinematics import _qs_best, shape_capability

    for fin in FINS:
        env = fin_envelope(fin, RHO)
        g = ~env.quasi_steady
        ratio = env.pitch[g] / env.heave[g]
        _, thrust, _, _ = shape_capability(
            fin, RHO, env.speed[g], env.frequency[g], ratio, env.phase[g]
        )
        np.testing.assert_allclose(thrust, env.thrust[g], rtol=1e-12)
        q = np.flatnonzero(env.quasi_steady)[::4]
        for i in q:
            best = _qs_best(fin, RHO, [env.speed[i]], env.kappa,
                            shapes=([env.frequency[i]], [env.alpha_m[i]]))  # fmt: skip
            assert best["thrust"][0] == pytest.approx(env.thrust[i], rel=1e-12)


@pytest.mark.expensive  # recomputes both default envelopes: ~2 min
def test_shipped_tables_are_the_computation():
    from bauv_env.fin_kinematics import ARRAYS, compute_envelope

    for fin in FINS:
        shipped, computed = fin_envelope(fin, RHO), compute_envelope(fin, RHO)
        assert shipped is not computed
        for k in (*ARRAYS, "harmonics"):
            a, b = getattr(shipped, k), getattr(computed, k)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=k)
        np.testing.assert_array_equal(shipped.quasi_steady, computed.quasi_steady)
        for k in ("pivot", "semichord", "span", "handover", "kappa", "handover_mismatch"):
            assert getattr(shipped, k) == pytest.approx(getattr(computed, k), rel=1e-12)


def test_a_fin_not_in_the_file_is_not_taken_from_it():
    from bauv_env.fin_kinematics import envelope_key
    from bauv_env.fin_tables import shipped_envelope

    assert shipped_envelope(envelope_key(CaudalFinParams(), RHO)) is not None
    for fin, rho in (
        (CaudalFinParams(profile_drag_coefficient=0.03), RHO),
        (CaudalFinParams(), 1000.0),
        (DorsalFinParams(alpha_max=0.3), RHO),
    ):
        assert shipped_envelope(envelope_key(fin, rho)) is None


# ------------------------------------- the references the fins can fly (docs/model.md §5.3)


def test_default_references_are_within_the_fins_margin():
    from bauv_env.feasibility import path_feasibility
    from bauv_env.references import make_reference

    act = _fins()
    for name in ("lemniscate", "helix", "circle", "paper_literal"):
        assert path_feasibility(make_reference(name), act)["worst"] <= 0.8, name
    # Why the figure-eight is flown at 0.125 rad/s: at 0.15 its surge demand where the path
    # turns back in x is above the 0.8 margin (computed 1.12; the fins' capacity there is
    # uncertain by several per cent, docs/model.md §5.3).
    slow = path_feasibility(make_reference("lemniscate", omega=0.15), act)
    assert slow["ratio"][0] > 0.8 and abs(slow["at_speed"]) < 0.15
