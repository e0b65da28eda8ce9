"""Scenarios (issue #13, item 1): each factor changes the plant or the observation as documented
(docs/scenarios.md), and the nominal case keeps today's bits. The envs' side (seeds, the
single/vector parity, bad values) is tests/test_scenario_envs.py."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scenario_helpers import INFO_KEYS, rollout, stacked

import bauv_env
from bauv_env.hull import HullModel
from bauv_env.params import DorsalFinParams, HullParams
from bauv_env.plant import fin_coefficients, true_hull
from bauv_env.scenario import Scenario, ScenarioDistribution

sys.path.insert(0, str(Path(__file__).with_name("golden")))
import record  # noqa: E402

GOLDEN = json.loads(record.GOLDEN.read_text())


# -- the nominal case ---------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", [None, Scenario()])
def test_no_scenario_and_the_nominal_scenario_keep_the_golden_bits(scenario):
    kwargs = {} if scenario is None else {"scenario": scenario}
    assert record.single_env_hash("fins", **kwargs) == GOLDEN["single_env"]["fins"]
    assert record.vector_env_hash("fins", **kwargs) == GOLDEN["vector_env"]["fins"]


def test_a_scenario_leaves_the_main_stream_alone():
    """Hull, fins and sensing (fixed or drawn) take nothing from the episode's main stream: a
    seed's current realisation and random start are the nominal ones, in this episode and the
    next (common random numbers across scenarios)."""
    drawn = ScenarioDistribution(
        ranges={"mass_scale": [0.8, 1.2], "caudal_efficiency": [0.5, 1.0], "position_noise": [0, 1]}
    )
    fixed = Scenario(mass_scale=1.2, caudal_efficiency=0.5, position_noise=0.3, sensing_delay=2)
    actions = np.zeros((30, 4))
    runs = []
    for sc in (None, fixed, drawn):
        env = bauv_env.make("BAUV-LemniscateCurrent-v0", scenario=sc, random_offset=0.5)
        first = rollout(env, actions, 4)[2]
        second = rollout(env, actions, None)[2]  # unseeded: the streams continue
        runs.append([stacked(i, k) for i in (first, second) for k in ("current", "position")])
    for other in runs[1:]:
        for a, b in zip(runs[0][::2], other[::2], strict=True):  # the currents
            assert np.array_equal(a, b)
        for a, b in zip(runs[0][1::2], other[1::2], strict=True):  # the random starts
            assert np.array_equal(a[0], b[0])


# -- hull -------------------------------------------------------------------------------------


def test_doubling_mass_and_added_mass_halves_the_initial_acceleration():
    sc = Scenario(mass_scale=2.0, added_mass_scale=2.0)
    tau = np.array([50.0, 20.0, -30.0, 0.4])
    nominal, doubled = HullModel(HullParams()), HullModel(true_hull(sc, HullParams()))
    a0, a1 = nominal.acceleration(np.zeros(4), tau), doubled.acceleration(np.zeros(4), tau)
    np.testing.assert_allclose(a1, 0.5 * a0, rtol=1e-12)
    # The env's first step from rest (ideal actuator: the same force at once). Over one step
    # the damping takes a fraction ~dt D/M of the velocity gained, half as much with 2 M:
    # the ratio is 0.5 (1 + dt D / 4M), within 0.1 % at dt = 0.005 s (D/M <= 0.66 1/s).
    action = tau / np.array([100.0, 50.0, 50.0, 1.0])
    dv = []
    for s in (None, sc):
        env = bauv_env.make("BAUV-Step-v0", actuator="ideal", dt=0.005, scenario=s)
        env.reset(seed=0)
        env.step(action)
        dv.append(np.array(env.unwrapped._state[4:]))
    np.testing.assert_allclose(dv[1], 0.5 * dv[0], rtol=1e-3)
    assert not np.allclose(dv[1], dv[0], rtol=0.1)


def test_hull_scales_reach_the_true_plant_only():
    sc = Scenario(
        mass_scale=1.1,
        added_mass_scale=0.8,
        linear_damping_scale=1.5,
        quadratic_damping_scale=0.5,
        x_g_offset=0.01,
    )
    h, t = HullParams(), true_hull(sc, HullParams())
    assert (t.m, t.I_z) == (h.m * 1.1, h.I_z * 1.1)
    assert (t.X_udot, t.Y_vdot, t.Z_wdot, t.N_rdot) == tuple(
        x * 0.8 for x in (h.X_udot, h.Y_vdot, h.Z_wdot, h.N_rdot)
    )
    assert (t.X_u, t.Y_v, t.Z_w, t.N_r) == tuple(x * 1.5 for x in (h.X_u, h.Y_v, h.Z_w, h.N_r))
    assert t.X_uu == h.X_uu * 0.5 and t.x_g == h.x_g + 0.01
    env = bauv_env.make("BAUV-Lemniscate-v0", scenario=sc)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    assert base.config.hull == HullParams() and base.model.hull.params == HullParams()
    assert base._plant.hull.params == t
    # nothing of the plant is in the observation: from rest, the first one is the nominal one
    nominal, _ = bauv_env.make("BAUV-Lemniscate-v0").reset(seed=0)
    assert np.array_equal(obs, nominal) and obs.shape == nominal.shape


# -- fins ----------------------------------------------------------------------------------------


def _first_tau(actuator, scenario, action=(0.6, -0.5, 0.4, 0.7)):
    env = bauv_env.make("BAUV-Lemniscate-v0", actuator=actuator, scenario=scenario)
    env.reset(seed=0)
    return env.step(np.array(action, dtype=np.float32))[4]["tau"]


@pytest.mark.parametrize("actuator", ["fins", "ideal"])
def test_a_dead_fin_delivers_no_force(actuator):
    nominal = _first_tau(actuator, None)
    assert np.all(nominal != 0)
    caudal = _first_tau(actuator, Scenario(caudal_efficiency=0.0))
    assert caudal[0] == 0 and np.array_equal(caudal[1:], nominal[1:])
    heave = _first_tau(actuator, Scenario(heave_efficiency=0.0))
    assert heave[2] == 0
    both = _first_tau(actuator, Scenario(dorsal_port_efficiency=0, dorsal_starboard_efficiency=0))
    assert both[1] == 0 and both[3] == 0 and both[0] == nominal[0]
    weak = _first_tau(actuator, Scenario(caudal_efficiency=0.5))
    assert weak[0] == 0.5 * nominal[0]


@pytest.mark.parametrize("actuator", ["fins", "ideal"])
def test_one_dead_dorsal_fin_halves_the_pair_and_leaks_into_surge(actuator):
    """Port fin dead: the starboard fin alone makes half the pair's sway force and yaw moment,
    and its fore-aft component, uncancelled, a surge force tau_N / (2 l)."""
    nominal = _first_tau(actuator, None)
    tau = _first_tau(actuator, Scenario(dorsal_port_efficiency=0.0))
    lever = DorsalFinParams().yaw_lever_arm
    np.testing.assert_allclose(tau[[1, 3]], 0.5 * nominal[[1, 3]], rtol=1e-15)
    np.testing.assert_allclose(tau[0], nominal[0] - nominal[3] / (2 * lever), rtol=1e-12)
    assert fin_coefficients(Scenario(dorsal_starboard_efficiency=0.0), lever)[2] > 0


# -- current ---------------------------------------------------------------------------------------


def test_constant_and_turning_current():
    dt, rate = 0.05, 0.01
    sc = Scenario(current="constant", current_speed=0.4, current_direction=0.3)
    _, _, infos = rollout(bauv_env.make("BAUV-Lemniscate-v0", scenario=sc), np.zeros((20, 4)), 0)
    np.testing.assert_allclose(
        stacked(infos, "current"), [[0.4 * math.cos(0.3), 0.4 * math.sin(0.3), 0]] * 21, rtol=1e-15
    )
    turning = Scenario(
        current="constant", current_speed=0.4, current_direction=0.3, current_turn_rate=rate
    )
    env = bauv_env.make("BAUV-Lemniscate-v0", scenario=turning)
    _, _, infos = rollout(env, np.zeros((200, 4)), 0)
    beta = 0.3 + rate * dt * np.arange(201)
    want = np.stack([0.4 * np.cos(beta), 0.4 * np.sin(beta), 0 * beta], axis=1)
    np.testing.assert_allclose(stacked(infos, "current"), want, rtol=0, atol=1e-15)


def test_gauss_markov_level():
    still = Scenario(current="gauss-markov", current_speed=0.2, current_std=0.0)
    _, _, infos = rollout(
        bauv_env.make("BAUV-Lemniscate-v0", scenario=still), np.zeros((100, 4)), 1
    )
    speed = np.linalg.norm(stacked(infos, "current"), axis=1)
    np.testing.assert_allclose(speed, 0.2, rtol=1e-15)
    gusty = Scenario(current="gauss-markov", current_speed=0.2, current_std=0.1)
    _, _, infos = rollout(
        bauv_env.make("BAUV-Lemniscate-v0", scenario=gusty), np.zeros((100, 4)), 1
    )
    assert np.ptp(np.linalg.norm(stacked(infos, "current"), axis=1)) > 0.01


# -- sensing ---------------------------------------------------------------------------------------


def _paired(scenario, env_id="BAUV-Lemniscate-v0", steps=None, actions=None, seed=3, **kwargs):
    """(nominal, scenario) rollouts under the same actions and seed."""
    n = bauv_env.make(env_id, actuator="ideal", **kwargs)
    s = bauv_env.make(env_id, actuator="ideal", scenario=scenario, **kwargs)
    if actions is None:
        actions = np.zeros((steps or n.spec.max_episode_steps, 4), dtype=np.float32)
    return rollout(n, actions, seed), rollout(s, actions, seed), s.unwrapped.layout


def test_position_noise_shows_with_its_standard_deviation():
    """With no force the vehicle rests at the origin (psi = 0, body = NED), so the observed
    error's change is minus the noise: one period, 2012 observations x 2 axes of N(0, 0.3^2).
    The sample std of n = 4024 normals has a relative standard error 1/sqrt(2n) = 1.1 %; 5 %
    is 4.5 of them. The reward and every info value are the true ones, unchanged."""
    sigma = 0.3
    (on, rn, inn), (os_, rs, ins), layout = _paired(Scenario(position_noise=sigma))
    d = layout.get(os_, "error_body").astype(float) - layout.get(on, "error_body")
    noise = d[:, :2].ravel()
    assert abs(np.std(noise) / sigma - 1) < 0.05
    for axis in (0, 1):  # each alone: 2012 samples, 4 standard errors = 6.3 %
        assert abs(np.std(d[:, axis]) / sigma - 1) < 4 / math.sqrt(2 * len(d))
    assert abs(np.mean(noise)) < 4 * sigma / math.sqrt(noise.size)
    assert np.array_equal(d[:, 2], np.zeros(len(d)))  # depth is exact (depth_noise = 0)
    assert np.array_equal(rn, rs)
    for key in INFO_KEYS:
        assert np.array_equal(stacked(inn, key), stacked(ins, key)), key


@pytest.mark.parametrize(
    ("field", "sigma", "name", "index"),
    [
        ("velocity_noise", 0.02, "velocity_rel", slice(0, 3)),
        ("heading_noise", 0.01, "heading_error", slice(0, 1)),
        ("depth_noise", 0.05, "error_body", slice(2, 3)),
    ],
)
def test_velocity_heading_and_depth_noise(field, sigma, name, index):
    (on, rn, _), (os_, rs, _), layout = _paired(Scenario(**{field: sigma}))
    d = (layout.get(os_, name).astype(float) - layout.get(on, name))[:, index].ravel()
    # 4 standard errors of a sample std; float32 rounding (~1e-8 here) is far below sigma
    assert abs(np.std(d) / sigma - 1) < 4 / math.sqrt(2 * d.size) + 0.01
    assert np.array_equal(rn, rs)  # the reward is the true state's (its heading error too)


def test_current_bias_shows_as_that_bias_in_the_observed_current():
    current = {"current": "constant", "current_speed": 0.3, "current_direction": 1.2}
    bias = np.array([0.05, -0.02, 0.0])
    sc = Scenario(**current, current_bias_north=bias[0], current_bias_east=bias[1])
    (on, _, inn), (os_, _, ins), layout = _paired_current(Scenario(**current), sc)
    psi = stacked(ins, "heading")
    c, s = np.cos(psi), np.sin(psi)
    bias_body = np.stack([c * bias[0] + s * bias[1], c * bias[1] - s * bias[0], 0 * psi], axis=1)
    d = layout.get(os_, "current_body").astype(float) - layout.get(on, "current_body")
    np.testing.assert_allclose(d, bias_body, atol=1e-7)  # float32 observations
    assert np.array_equal(stacked(inn, "current"), stacked(ins, "current"))  # the true current


def _paired_current(nominal, scenario, steps=300):
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (steps, 4)).astype(np.float32)
    n = bauv_env.make("BAUV-Lemniscate-v0", actuator="ideal", scenario=nominal)
    s = bauv_env.make("BAUV-Lemniscate-v0", actuator="ideal", scenario=scenario)
    return rollout(n, actions, 2), rollout(s, actions, 2), s.unwrapped.layout


def test_current_noise_shows_with_its_standard_deviation():
    current = {"current": "constant", "current_speed": 0.3, "current_direction": 1.2}
    (on, _, _), (os_, _, ins), layout = _paired_current(
        Scenario(**current), Scenario(**current, current_noise=0.02), steps=1500
    )
    d = layout.get(os_, "current_body").astype(float) - layout.get(on, "current_body")
    # rotated into the body frame: still N(0, 0.02^2) on x and y (a rotation keeps it), z exact
    assert abs(np.std(d[:, :2]) / 0.02 - 1) < 0.05
    assert np.all(d[:, 2] == 0)


@pytest.mark.parametrize("k", [1, 3])
def test_a_delay_of_k_steps_shifts_the_observation_by_k_steps(k):
    actions = np.random.default_rng(5).uniform(-1, 1, (120, 4)).astype(np.float32)
    (on, _, inn), (os_, _, ins), layout = _paired(
        Scenario(sensing_delay=k), env_id="BAUV-LemniscateCurrent-v0", actions=actions
    )
    # what is measured (velocity, current, heading) is the nominal observation k steps back
    # (the first measurement held before that); the reference and the last action are now
    lag = np.r_[np.zeros(k, dtype=int), np.arange(len(on) - k)]
    for name in ("velocity_rel", "current_body", "heading_error"):
        assert np.array_equal(layout.get(os_, name), layout.get(on, name)[lag]), name
    assert np.array_equal(layout.get(os_, "previous_action"), layout.get(on, "previous_action"))
    # the error: the present reference against the position and heading measured k steps ago
    p, ref, psi = (
        stacked(inn, "position")[lag],
        stacked(inn, "reference"),
        stacked(inn, "heading")[lag],
    )
    e = ref - p
    c, s = np.cos(psi), np.sin(psi)
    want = np.stack([c * e[:, 0] + s * e[:, 1], c * e[:, 1] - s * e[:, 0], e[:, 2]], axis=1)
    np.testing.assert_allclose(layout.get(os_, "error_body"), want, atol=1e-5)
    assert not np.allclose(layout.get(os_, "error_body"), layout.get(on, "error_body"))
    assert np.array_equal(stacked(inn, "position"), stacked(ins, "position"))


# -- start -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ["BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0"])
def test_start_offset_and_initial_velocity_are_the_first_state(env_id):
    sc = Scenario(
        start_x=1.0,
        start_y=-2.0,
        start_z=0.5,
        start_heading=0.3,
        start_u=0.4,
        start_v=-0.1,
        start_w=0.05,
    )
    _, info = bauv_env.make(env_id, scenario=sc).reset(seed=0)
    np.testing.assert_array_equal(info["position"], [1.0, -2.0, 0.5])
    assert info["heading"] == 0.3
    np.testing.assert_allclose(info["velocity"], [0.4, -0.1, 0.05, 0.0], atol=1e-15)
