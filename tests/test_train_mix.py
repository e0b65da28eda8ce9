"""The training env mix in ONE native vector env (issue #15, item 5): per-sub-env start modes and
currents in BAUVVectorEnv, bit for bit the single envs they stand for, and BAUVBatchVecEnv
running the ppo.yml mix as one vector env with the same numbers as one vector env per group."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scenario_helpers import INFO_KEYS, vector_parity

import bauv_env
from agents.hyperparams import load_hyperparams
from agents.train_env import BAUVBatchVecEnv, make_train_env
from bauv_env.scenario import Scenario

ENV_ID = "BAUV-Lemniscate-v0"
GM = Scenario(current="gauss-markov")
# (start mode, scenario) per sub-env: the four groups of the ppo.yml mix, and a scenario
# with more than a current on top of a start mode.
SPECS = [
    ("on_reference", None),
    ("on_reference", GM),
    ("rest", None),
    ("rest", GM),
    ("on_reference", Scenario(current="constant", position_noise=0.2, start_x=0.5)),
]


def _vector(specs, **kwargs):
    return gym.make_vec(
        ENV_ID,
        num_envs=len(specs),
        vectorization_mode="vector_entry_point",
        start=[m for m, _ in specs],
        scenario=[s for _, s in specs],
        **kwargs,
    )


def _parity(venv, envs, steps, seed, keys=INFO_KEYS):
    return vector_parity(venv, envs, steps, seed, keys=keys, action_seed=3)


def test_sub_env_i_is_the_single_env_with_its_start_and_scenario():
    kwargs = {"random_offset": 0.5, "max_error": 0.8}  # small: episodes end, autoresets
    venv = _vector(SPECS, **kwargs)
    assert venv.unwrapped.starts == tuple(m for m, _ in SPECS)
    envs = [bauv_env.make(ENV_ID, start=m, scenario=s, **kwargs) for m, s in SPECS]
    assert _parity(venv, envs, 200, 13) > 0


def test_a_scenario_current_is_the_env_made_with_that_current():
    """Scenario(current=mode) on an env without a current draws the current an env made with
    ``current=mode`` draws, from the same (main) stream: what lets BAUVBatchVecEnv run the mix
    in one vector env with the same numbers."""
    specs = SPECS[:4]
    kwargs = {"random_offset": 0.5, "max_error": 0.8}
    venv = _vector(specs, **kwargs)
    envs = [
        bauv_env.make(ENV_ID, start=m, current=s.current if s else "none", **kwargs)
        for m, s in specs
    ]
    assert _parity(venv, envs, 200, 21) > 0
    # and the Gauss-Markov current does run (it varies in time, in the sub-envs given it)
    _, info = venv.reset(seed=0)
    first = info["current"].copy()
    for _ in range(20):
        _, _, _, _, info = venv.step(np.zeros((4, 4), np.float32))
    moved = np.abs(info["current"] - first).max(axis=1)
    assert np.all(moved[[1, 3]] > 0) and np.all(moved[[0, 2]] == 0)
    speed = np.hypot(first[:, 0], first[:, 1])  # horizontal (the vertical current is 0)
    assert np.all(speed[[0, 2]] == 0) and np.all(speed[[1, 3]] > 0.05)


def test_one_start_for_all_is_the_start_of_every_sub_env():
    one = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert one.unwrapped.starts == ("rest",) * 3 and one.unwrapped.config.start == "rest"
    a = gym.make_vec(
        ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", start="on_reference"
    )
    b = gym.make_vec(
        ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", start=["on_reference"] * 3
    )
    oa, ob = a.reset(seed=4)[0], b.reset(seed=4)[0]
    assert np.array_equal(oa, ob)
    for _ in range(30):
        act = np.full((3, 4), 0.3, np.float32)
        assert np.array_equal(a.step(act)[0], b.step(act)[0])


@pytest.mark.parametrize(
    ("start", "match"),
    [
        (["rest", "on_reference"], r"start: a list of 2 start modes for num_envs = 3"),
        ([], r"start: a list of 0 start modes for num_envs = 3"),
        (["rest", "on_ref", "rest"], r"start\[1\] must be one of \('rest', 'on_reference'\)"),
        (["rest", None, "rest"], r"start\[1\] must be one of"),
    ],
)
def test_a_bad_start_list_is_refused_by_name(start, match):
    with pytest.raises(ValueError, match=match):
        gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", start=start)


# -- BAUVBatchVecEnv: the mix in one vector env -------------------------------------------------


def _mix_envs(env_id, n_envs):
    hp = load_hyperparams(env_id)
    return (
        make_train_env(env_id, n_envs, hp),
        make_train_env(env_id, n_envs, hp, merge_groups=False),
    )


@pytest.mark.parametrize("env_id", ["BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0"])
def test_the_default_mix_runs_in_one_vector_env_with_the_same_numbers(env_id):
    """obs, rewards, dones, terminal observations and VecMonitor's episode stats of the merged
    env are those of one vector env per group, bit for bit, through many episode ends."""
    merged, grouped = _mix_envs(env_id, 8)
    m, g = merged.venv, grouped.venv
    assert len(m.vector_envs) == 1 and len(g.vector_envs) == 4
    assert m.num_envs == g.num_envs == 8
    assert [kw.get("start", "rest") for kw in m.sub_env_kwargs] == ["on_reference"] * 4 + [
        "rest"
    ] * 4
    assert m.groups == g.groups
    assert m.sub_env_kwargs == [kw for _, kw in g.groups for _ in range(2)]
    native = m.vector_envs[0]
    assert native.starts == tuple(kw.get("start", "rest") for kw in m.sub_env_kwargs)
    merged.seed(5)
    grouped.seed(5)
    assert np.array_equal(merged.reset(), grouped.reset())
    rng = np.random.default_rng(0)
    ends, episodes = np.zeros(8, int), 0
    for _ in range(300):
        a = rng.uniform(-1, 1, (8, 4)).astype(np.float32)
        merged.step_async(a)
        grouped.step_async(a)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = merged.step_wait(), grouped.step_wait()
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        assert o1.dtype == np.float32 and r1.dtype == np.float32 and o1.shape == (8, 30)
        for x, y in zip(i1, i2, strict=True):
            assert x.keys() == y.keys()
            for key in x:
                if key == "episode":  # VecMonitor's: return and length ("t" is wall time)
                    assert (x[key]["r"], x[key]["l"]) == (y[key]["r"], y[key]["l"])
                    episodes += 1
                else:
                    assert np.array_equal(x[key], y[key]), key
        ends += d1
    assert np.all(ends >= 2) and episodes == ends.sum()  # max_error 3 m: every sub-env ends


def test_groups_that_differ_in_more_keep_one_vector_env_each():
    two = BAUVBatchVecEnv(ENV_ID, [(2, {"start": "on_reference"}), (1, {"omega": 1.5})])
    assert len(two.vector_envs) == 2
    # a scenario the groups carry: merged only where it need not carry each group's current
    sc = Scenario(position_noise=0.1)
    same_current = BAUVBatchVecEnv(
        ENV_ID, [(2, {"start": "on_reference", "scenario": sc}), (2, {"scenario": sc})]
    )
    assert len(same_current.vector_envs) == 1
    assert same_current.vector_envs[0]._sources == (sc,) * 4
    currents = BAUVBatchVecEnv(
        ENV_ID, [(2, {"scenario": sc}), (2, {"scenario": sc, "current": "gauss-markov"})]
    )
    assert len(currents.vector_envs) == 2
    # a current given in one group only, the env id's default in the other
    mixed = BAUVBatchVecEnv("BAUV-LemniscateCurrent-v0", [(1, {}), (1, {"current": "none"})])
    native = mixed.vector_envs[0]
    assert len(mixed.vector_envs) == 1 and native.config.current == "gauss-markov"
    assert native._sources == (None, Scenario(current="none"))
    # a bad value is answered as before, by the group's own env
    with pytest.raises(ValueError, match="current must be one of"):
        BAUVBatchVecEnv(ENV_ID, [(1, {}), (1, {"current": "gauss_markov"})])


def test_training_on_the_merged_env_is_the_training_on_one_env_per_group():
    """The same seed gives the same training run, merged or not (and merged twice)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    def train(merge):
        hp = load_hyperparams(ENV_ID)
        venv = VecNormalize(make_train_env(ENV_ID, 8, hp, merge_groups=merge))
        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=3, device="cpu")
        model.learn(512)
        params = [p.detach().clone() for p in model.policy.parameters()]
        venv.close()
        return params, venv.obs_rms.mean.copy()

    (pa, ma), (pb, mb), (pc, mc) = train(True), train(True), train(False)
    for x, y, z in zip(pa, pb, pc, strict=True):
        assert torch.equal(x, y) and torch.equal(x, z)
    assert np.array_equal(ma, mb) and np.array_equal(ma, mc)
