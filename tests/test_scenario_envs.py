"""Scenarios in the envs (issue #13, item 1): a seed fixes the draw, sub-env i of a vector env
is the single env seeded s + i bit for bit (with a scenario, a distribution or a mixed list),
every id takes one, and bad scenario values are refused by name, before any work."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from scenario_helpers import EVERYTHING, INFO_KEYS, rollout, vector_parity

import bauv_env
from bauv_env.params import CurrentParams
from bauv_env.scenario import Scenario, ScenarioDistribution, scenario_stream

# -- draws, seeds, parity -----------------------------------------------------------------------


def test_the_same_seed_gives_the_same_scenario_and_trajectory():
    env = bauv_env.make("BAUV-Lemniscate-v0", scenario=EVERYTHING)
    actions = np.random.default_rng(0).uniform(-1, 1, (100, 4)).astype(np.float32)
    a, ra, ia = rollout(env, actions, 9)
    b, rb, ib = rollout(env, actions, 9)
    assert ia[0]["scenario"] == ib[0]["scenario"] == EVERYTHING.sample(scenario_stream(9))
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    _, info = env.reset(seed=10)
    assert info["scenario"] != ia[0]["scenario"]
    _, info = env.reset()  # unseeded: the stream continues, a new draw
    assert EVERYTHING.contains(info["scenario"]) and info["scenario"] != ia[0]["scenario"]


def _parity(actuator, specs, steps, seed, **kwargs):
    n = len(specs)
    venv = gym.make_vec(
        "BAUV-LemniscateCurrent-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        actuator=actuator,
        scenario=list(specs),
        **kwargs,
    )
    envs = [
        bauv_env.make("BAUV-LemniscateCurrent-v0", actuator=actuator, scenario=s, **kwargs)
        for s in specs
    ]

    def same_scenarios(vector_info, infos):
        for i, info in enumerate(infos):
            assert vector_info["scenario"][i] == info.get("scenario")

    return vector_parity(venv, envs, steps, seed, keys=INFO_KEYS, on_reset=same_scenarios)


@pytest.mark.parametrize("actuator", ["fins", "ideal", "fins-resolved"])
def test_vector_sub_env_i_is_the_single_env_seeded_s_plus_i(actuator):
    """A distribution of every factor (each sub-env draws its own), and a mixed batch (one
    nominal, one fixed, one drawn) through autoresets (a small max_error ends episodes)."""
    steps = 25 if actuator == "fins-resolved" else 150
    _parity(actuator, [EVERYTHING] * 3, steps, 5)
    mixed = [
        None,
        Scenario(position_noise=0.3, dorsal_port_efficiency=0.0, sensing_delay=2),
        EVERYTHING,
    ]
    resets = _parity(actuator, mixed, steps, 11, max_error=0.6)
    assert resets > 0 or actuator == "fins-resolved"


def test_a_vector_env_takes_one_distribution_for_all():
    venv = gym.make_vec(
        "BAUV-Lemniscate-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        scenario=EVERYTHING,
    )
    _, info = venv.reset(seed=20)
    assert [
        s == EVERYTHING.sample(scenario_stream(20 + i)) for i, s in enumerate(info["scenario"])
    ] == [True] * 3


def test_linear_hull_under_a_scenario():
    """linear=True: its matrix product differs in last bits between one vehicle and a batch."""
    sc = Scenario(mass_scale=1.3, linear_damping_scale=0.7)
    venv = gym.make_vec(
        "BAUV-Lemniscate-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        scenario=[None, sc],
        linear=True,
    )
    envs = [bauv_env.make("BAUV-Lemniscate-v0", linear=True, scenario=s) for s in (None, sc)]
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 2, 4)).astype(np.float32)
    venv.reset(seed=0)
    for i, e in enumerate(envs):
        e.reset(seed=i)
    for a in actions:
        vo = venv.step(a)[0]
        for i, e in enumerate(envs):
            np.testing.assert_allclose(vo[i], e.step(a[i])[0], rtol=1e-5, atol=1e-6)
    assert not np.allclose(envs[0].unwrapped._state, envs[1].unwrapped._state)


def test_a_pickled_env_with_a_scenario_continues_bit_for_bit():
    env = bauv_env.make("BAUV-Lemniscate-v0", scenario=EVERYTHING)
    env.reset(seed=2)
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 4)).astype(np.float32)
    for a in actions[:20]:
        env.step(a)
    copy = pickle.loads(pickle.dumps(env))
    for a in actions[20:]:
        assert np.array_equal(env.step(a)[0], copy.step(a)[0])
    venv = gym.make_vec(
        "BAUV-Lemniscate-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        scenario=EVERYTHING,
    )
    venv.reset(seed=2)
    vcopy = pickle.loads(pickle.dumps(venv))
    for a in actions[:10]:
        assert np.array_equal(venv.step(np.stack([a, a]))[0], vcopy.step(np.stack([a, a]))[0])


def test_every_registered_id_takes_a_scenario():
    sc = Scenario(mass_scale=1.1, position_noise=0.1)
    for env_id in bauv_env.ENV_IDS:
        assert bauv_env.make(env_id, scenario=sc).reset(seed=0)[1]["scenario"] == sc
        assert gym.make(env_id, scenario="robustness-v1/train").reset(seed=0)[1]["scenario"]


# -- bad values ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"mass_scale": -1.0}, ValueError, r"Scenario\.mass_scale must be > 0, got -1\.0"),
        ({"mass_scale": "2"}, TypeError, r"Scenario\.mass_scale must be a real number, got str"),
        ({"added_mass_scale": -0.5}, ValueError, r"Scenario\.added_mass_scale must be >= 0"),
        (
            {"caudal_efficiency": 3.0},
            ValueError,
            r"caudal_efficiency must be in \[0, 2\].*got 3\.0",
        ),
        (
            {"dorsal_port_efficiency": math.nan},
            ValueError,
            r"dorsal_port_efficiency must be finite",
        ),
        (
            {"current": "gauss_markov"},
            ValueError,
            r"Scenario\.current must be one of .*did you mean 'gauss-markov'",
        ),
        ({"current_speed": -0.1}, ValueError, r"Scenario\.current_speed must be >= 0, got -0\.1"),
        ({"current_turn_rate": 1.0}, ValueError, r"current_turn_rate must be in \[-0\.1, 0\.1\]"),
        ({"position_noise": -0.1}, ValueError, r"Scenario\.position_noise must be >= 0"),
        ({"heading_noise": math.inf}, ValueError, r"Scenario\.heading_noise must be finite"),
        ({"sensing_delay": 1.5}, TypeError, r"Scenario\.sensing_delay must be an int, got float"),
        (
            {"sensing_delay": 99},
            ValueError,
            r"Scenario\.sensing_delay must be in \[0, 50\].*got 99",
        ),
        ({"start_x": None}, TypeError, r"Scenario\.start_x must be a real number"),
    ],
)
def test_bad_scenario_values_are_refused_by_name(kwargs, error, match):
    with pytest.raises(error, match=match):
        Scenario(**kwargs)


@pytest.mark.parametrize(
    ("scenario", "error", "match"),
    [
        (
            Scenario(x_g_offset=2.0),
            ValueError,
            r"Scenario hull fields .*'x_g_offset': 2\.0.*singular",
        ),
        (
            Scenario(linear_damping_scale=0, quadratic_damping_scale=0),
            ValueError,
            r"Scenario hull fields .*surge would be undamped",
        ),
        (
            Scenario(current_speed=0.3),
            ValueError,
            r"Scenario\.current_speed = 0\.3 has no effect with current='none'",
        ),
        (
            Scenario(current="constant", current_std=0.1),
            ValueError,
            r"Scenario\.current_std = 0\.1 has no effect with current='constant'",
        ),
        (
            Scenario(current="constant", current_speed=2.0),
            ValueError,
            r"Scenario current fields \{'speed': 2\.0\}.*exceeds speed_max",
        ),
        (
            ScenarioDistribution(ranges={"x_g_offset": [0.0, 3.0]}),
            ValueError,
            r"'x_g_offset': 3\.0.*singular",
        ),
        (3, TypeError, r"scenario must be None, a Scenario.*got int 3"),
        ({"mass_scal": 2}, ValueError, r"'mass_scal'; did you mean 'mass_scale'"),
        ("train", ValueError, r"'<protocol>/<set>'"),
        ("robustness-v1/trian", ValueError, r"did you mean 'train'"),
        ("robustness-v9/train", ValueError, r"protocol must be one of .*robustness-v1"),
        ([Scenario()], ValueError, r"a single env takes one Scenario"),
    ],
)
def test_bad_env_scenarios_are_refused_before_any_work(scenario, error, match):
    with pytest.raises(error, match=match):
        bauv_env.make("BAUV-Lemniscate-v0", scenario=scenario)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (
            {"ranges": {"mass_scale": [1.2, 0.8]}},
            ValueError,
            r"ranges\['mass_scale'\] must have low <= high",
        ),
        ({"ranges": {"mas_scale": [1, 2]}}, ValueError, r"did you mean 'mass_scale'"),
        ({"ranges": {"current": ["none", "constant"]}}, ValueError, r"ranges field must be one of"),
        (
            {"ranges": {"mass_scale": [-1.0, 1.0]}},
            ValueError,
            r"ranges\['mass_scale'\]: Scenario\.mass_scale must be > 0",
        ),
        ({"ranges": {"mass_scale": 1.0}}, TypeError, r"must be \[low, high\]"),
        ({"ranges": {"mass_scale": [[0.5, 1.0], [0.8, 1.2]]}}, ValueError, r"must not overlap"),
        ({"ranges": {"sensing_delay": [0, 60]}}, ValueError, r"sensing_delay must be in \[0, 50\]"),
        (
            {"ranges": {"mass_scale": [0.9, 1.1]}, "exclude": {"mass_scale": [0.8, 1.2]}},
            ValueError,
            r"every draw of these ranges lies inside the excluded box",
        ),
        ({"base": {"mass_scale": 1.0}}, TypeError, r"base must be a Scenario"),
    ],
)
def test_bad_distributions_are_refused_by_name(kwargs, error, match):
    with pytest.raises(error, match=match):
        ScenarioDistribution(**kwargs)


def test_a_vector_env_refuses_a_list_of_the_wrong_length():
    with pytest.raises(ValueError, match=r"a list of 2 scenarios for num_envs = 3"):
        gym.make_vec(
            "BAUV-Lemniscate-v0",
            num_envs=3,
            vectorization_mode="vector_entry_point",
            scenario=[None, Scenario()],
        )


def test_distribution_draws_follow_their_ranges():
    d = ScenarioDistribution(
        Scenario(current="constant"),
        ranges={
            "mass_scale": [[0.5, 0.6], [1.4, 1.5]],
            "sensing_delay": [1, 3],
            "current_speed": [0.1, 0.2],
        },
        exclude={"sensing_delay": [2, 2]},
    )
    draws = [d.sample(scenario_stream(s)) for s in range(400)]
    m = np.array([x.mass_scale for x in draws])
    assert np.all(((m >= 0.5) & (m <= 0.6)) | ((m >= 1.4) & (m <= 1.5)))
    assert 0.3 < np.mean(m < 1) < 0.7  # the two bands, by length
    v = np.array([x.current_speed for x in draws])  # uniform on [0.1, 0.2]: mean 0.15, sd 0.029
    assert abs(np.mean(v) - 0.15) < 4 * 0.1 / math.sqrt(12 * len(v))
    assert v.min() < 0.105 and v.max() > 0.195
    assert {x.sensing_delay for x in draws} == {1, 3}
    assert all(d.contains(x) and x.current == "constant" for x in draws)
    assert not d.contains(Scenario(current="constant", mass_scale=1.0))
    assert ScenarioDistribution.from_dict(d.to_dict()) == ScenarioDistribution(
        d.base, d.ranges, d.exclude
    )
    assert d.differs == {"hull", "sensing", "current"}
    assert CurrentParams().speed_max >= 0.2
