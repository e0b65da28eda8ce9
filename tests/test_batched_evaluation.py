"""The batched evaluation (issue #13 item 5) gives the one-env evaluation's records, bit for bit.

:func:`agents.evaluation.rollout_batch` runs N episodes at once on the native vector env, the
agent acting on the batch of observations with one controller state per row. Every record and
every recorded array must equal what :func:`agents.evaluation.rollout` records for the same
seed on the single env: exactly, for every agent (no tolerance is needed: the classical laws
are elementwise per row or sum each row in the same order, and the PPO agent evaluates its
policy with :class:`agents.policy_forward.ExactMLP`, whose rows do not depend on the batch).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import train_small_ppo

import bauv_env
from agents import make_agent
from agents.evaluation import evaluate, make_vector_env, rollout, rollout_batch, score
from agents.policy_forward import ExactDense, ExactMLP

CLASSICAL = ("pid", "hinf", "ff-disturbance", "ff-inverse-dynamics")
ENV_IDS = ("BAUV-LemniscateCurrent-v0", "BAUV-Step-v0")
SEEDS = [0, 1, 2]
# The figure-eight flown at omega = 1.5 rad/s: 168-step episodes instead of 2 011, the same
# code path (current, feedforward, PID state) at a twelfth of the one-env side's cost; the
# step env keeps its whole 1 200 steps.
SHORT = {"BAUV-LemniscateCurrent-v0": {"omega": 1.5}}


def _same_records(one_env, batched):
    """Records equal bit for bit (repr: NaN equal to NaN), in the same order."""
    assert [(r["agent"], r["env_id"], r["seed"]) for r in batched] == [
        (r["agent"], r["env_id"], r["seed"]) for r in one_env
    ]
    for a, b in zip(one_env, batched, strict=True):
        assert {k: repr(v) for k, v in b.items()} == {k: repr(v) for k, v in a.items()}, a["seed"]


def _same_trajectories(one_env, batched):
    for a, b in zip(one_env, batched, strict=True):
        fields = ("agent", "env_id", "seed", "terminated", "set_point")
        assert [getattr(b, f) for f in fields] == [getattr(a, f) for f in fields]
        got_arrays = b.arrays()
        for key, want in a.arrays().items():
            got = got_arrays[key]
            assert got.shape == want.shape and got.dtype == want.dtype, key
            np.testing.assert_array_equal(got, want, err_msg=f"{key}, seed {a.seed}")


def _evaluate_both(agents, env_id, seeds=SEEDS, env_kwargs=None):
    if env_kwargs is None:
        env_kwargs = SHORT.get(env_id)
    kwargs = {"progress": False, "keep_trajectories": True, "env_kwargs": env_kwargs}
    one_env = evaluate(agents, [env_id], seeds, batch_size=None, **kwargs)
    # batches of 2: seeds [0, 1] then [2], two vector envs and a batch boundary
    batched = evaluate(agents, [env_id], seeds, batch_size=2, **kwargs)
    return one_env, batched


@pytest.mark.slow  # 4 agents x 2 envs x 3 seeds, each way: ~1 min
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_classical_agents_batched_equal_one_env(env_id):
    (records, trajs), (b_records, b_trajs) = _evaluate_both(list(CLASSICAL), env_id)
    _same_records(records, b_records)
    _same_trajectories(trajs, b_trajs)
    if env_id == "BAUV-LemniscateCurrent-v0":
        # the seeds draw different currents, so a batch that gave sub-env i another seed's
        # episode, or one agent's rows to another, could not pass the comparison above
        for agent in CLASSICAL:
            assert len({r["ise"] for r in records if r["agent"] == agent}) == len(SEEDS)


@pytest.fixture(scope="module")
def tiny_ppo(tmp_path_factory):
    """A PPO policy trained here for 512 steps (with observation statistics and an action
    repeat of 2, as training saves them), loaded the way ``ppo=PATH`` loads it."""
    out = tmp_path_factory.mktemp("tiny_ppo")
    train_small_ppo(out, seed=3, net_arch=(32, 32))
    return out


@pytest.mark.slow  # a 512-step training, then 2 envs x 3 seeds each way: ~40 s
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_ppo_batched_equals_one_env(tiny_ppo, env_id):
    (records, trajs), (b_records, b_trajs) = _evaluate_both([("ppo", {"path": tiny_ppo})], env_id)
    _same_records(records, b_records)
    _same_trajectories(trajs, b_trajs)
    agent = make_agent("ppo", bauv_env.make(env_id), path=tiny_ppo)
    assert agent._mlp is not None  # the batch-invariant forward, not SB3's row-by-row path


@pytest.mark.slow  # ~40 s
def test_episodes_that_end_at_different_steps_are_recorded_to_their_own_end():
    """Random starts and a tight error bound end episodes at different steps (terminated):
    each is recorded to its own last step, and the next episode of its sub-env (which the
    vector env starts on the step after, and runs while the batch goes on) is not mixed in."""
    kwargs = {"random_offset": 1.0, "max_error": 2.5}
    seeds = [0, 1, 2, 3, 4]
    (records, trajs), (b_records, b_trajs) = _evaluate_both(
        ["zero", "pid"], "BAUV-LemniscateCurrent-v0", seeds, kwargs
    )
    _same_records(records, b_records)
    _same_trajectories(trajs, b_trajs)
    zero = [t for t in trajs if t.agent == "zero"]
    assert all(t.terminated for t in zero)
    assert len({len(t.t) for t in zero}) == len(seeds)  # five different lengths (48-103)
    # the PID's seed 3 ends at step 62, in a batch with seed 2, which runs to the end (2011)
    pid = {t.seed: t for t in trajs if t.agent == "pid"}
    assert pid[3].terminated and len(pid[3].t) < 100
    assert not pid[2].terminated and len(pid[2].t) == 2012


@pytest.mark.slow  # ~15 s
def test_batched_equals_one_env_under_the_protocols_scenarios():
    """A scenario drawn per episode (the robustness protocol's training distribution: model
    mismatch, fin efficiencies, currents, sensor noise) is drawn from the episode's seed by
    either loop, and the records stay equal (a short lemniscate, omega = 1)."""
    kwargs = {"scenario": "robustness-v1/train", "omega": 1.0}
    (records, trajs), (b_records, b_trajs) = _evaluate_both(
        ["pid", "hinf", "ff-inverse-dynamics"], "BAUV-LemniscateCurrent-v0", env_kwargs=kwargs
    )
    _same_records(records, b_records)
    _same_trajectories(trajs, b_trajs)


def test_rollout_batch_keeps_the_order_of_its_seeds():
    """Seeds in any order, not consecutive: trajectory i is seed i's single-env episode."""
    env_id = "BAUV-LemniscateCurrent-v0"
    env = bauv_env.make(env_id)
    seeds = [7, 3, 11]
    venv = make_vector_env(env_id, len(seeds))
    agent = make_agent("pid", env)
    batched = rollout_batch(venv, agent, seeds, agent_name="pid", env_id=env_id, max_steps=150)
    alone = [rollout(env, agent, s, agent_name="pid", env_id=env_id, max_steps=150) for s in seeds]
    _same_trajectories(alone, batched)
    assert [len(t.t) for t in batched] == [151] * 3
    _same_records([score(t) for t in alone], [score(t) for t in batched])
    with pytest.raises(ValueError, match="one seed per sub-env"):
        rollout_batch(venv, agent, [0, 1])


# -- the agents on a batch -------------------------------------------------------------------


@pytest.mark.parametrize("name", [*CLASSICAL, "zero"])
def test_a_classical_agent_on_a_batch_is_n_agents_alone(name):
    """Row i of a batched agent acts as an agent of its own fed row i's observations, restarts
    included (episode_start for some rows only), bit for bit."""
    env = bauv_env.make("BAUV-LemniscateCurrent-v0")
    rng = np.random.default_rng(0)
    n, steps = 4, 40
    obs = rng.normal(size=(steps, n, env.observation_space.shape[0])).astype(np.float32) * 0.5
    starts = np.zeros((steps, n), dtype=bool)
    starts[0] = True
    starts[15, 1] = starts[27, [0, 3]] = True  # rows restart at different steps
    batched = make_agent(name, env)
    alone = [make_agent(name, env) for _ in range(n)]
    for k in range(steps):
        got, _ = batched.predict(obs[k], episode_start=starts[k])
        assert got.shape == (n, 4) and got.dtype == np.float32
        for i in range(n):
            want, _ = alone[i].predict(obs[k, i], episode_start=starts[k, i : i + 1])
            np.testing.assert_array_equal(got[i], want, err_msg=f"{name} step {k} row {i}")


def test_a_restarted_row_starts_from_scratch():
    """The restart test above can fail: without the restart a PID row keeps its integral and
    previous error, and its action differs from a fresh agent's."""
    env = bauv_env.make("BAUV-LemniscateCurrent-v0")
    obs = np.random.default_rng(1).normal(size=(3, 2, env.observation_space.shape[0]))
    agent, fresh = make_agent("pid", env), make_agent("pid", env)
    agent.predict(obs[0], episode_start=np.ones(2, bool))
    agent.predict(obs[1], episode_start=np.zeros(2, bool))
    kept, _ = agent.predict(obs[2], episode_start=np.zeros(2, bool))
    want, _ = fresh.predict(obs[2, 1], episode_start=np.ones(1, bool))
    assert not np.array_equal(kept[1], want)


def test_episode_start_must_match_the_batch():
    env = bauv_env.make("BAUV-Lemniscate-v0")
    agent = make_agent("hinf", env)
    obs = np.zeros((3, env.observation_space.shape[0]))
    with pytest.raises(ValueError, match="episode_start"):
        agent.predict(obs, episode_start=np.ones(2, bool))
    agent.predict(obs, episode_start=np.ones(3, bool))
    with pytest.raises(ValueError, match="batch shape"):
        agent.law.reset(np.ones(2, bool))


# -- the batch-invariant policy forward ------------------------------------------------------


def _exact_reference(layer: ExactDense, x: np.ndarray) -> np.ndarray:
    """float32(float64(exact x W^T + b)), element by element with math.fsum."""
    import math

    out = np.empty((x.shape[0], layer.shape[0]), np.float32)
    for i in range(x.shape[0]):
        for j in range(layer.shape[0]):
            terms = [float(a) * float(w) for a, w in zip(x[i], layer.weight[j], strict=True)]
            out[i, j] = np.float32(math.fsum([*terms, float(layer.bias[j])]))
    return out


@pytest.mark.parametrize(("d", "h"), [(30, 16), (16, 128), (128, 4)])
def test_exact_dense_is_the_exactly_rounded_layer(d, h):
    rng = np.random.default_rng(d + h)
    layer = ExactDense(rng.normal(size=(h, d)).astype(np.float32), rng.normal(size=h) * 0.1)
    x = rng.normal(size=(40, d)).astype(np.float32)
    np.testing.assert_array_equal(layer(x), _exact_reference(layer, x))


def test_exact_dense_sums_exactly_where_float64_cannot_decide():
    """Sums whose exact value lies at or just past a float32 rounding boundary (half-way
    between 1 and the next float32, 1 + 2^-23): the interval around the float64 sum holds the
    boundary, so they are summed exactly. In the second, the order of a float64 sum decides
    the float32: left to right, each 2^-53 is lost (a tie to even) and the result would be 1."""
    layer = ExactDense(np.ones((1, 4), np.float32), np.zeros(1, np.float32))
    x = np.array([[1.0, 2.0**-24, 0.0, 0.0], [1.0, 2.0**-24, 2.0**-53, 2.0**-53]], np.float32)
    assert np.float32(((1.0 + 2.0**-24) + 2.0**-53) + 2.0**-53) == np.float32(1.0)
    out = layer(x)
    assert out[0, 0] == np.float32(1.0)  # exactly half-way: to even
    assert out[1, 0] == np.nextafter(np.float32(1.0), np.float32(2.0))  # 2^-52 past it


@pytest.mark.parametrize("arch", [[], [16, 16], [128, 128]])
def test_exact_mlp_rows_do_not_depend_on_the_batch(arch):
    rng = np.random.default_rng(len(arch))
    sizes = [30, *arch, 4]
    layers = [
        (rng.normal(size=(o, i)).astype(np.float32) / np.sqrt(i), rng.normal(size=o) * 0.1)
        for i, o in zip(sizes[:-1], sizes[1:], strict=True)
    ]
    mlp = ExactMLP(layers, "tanh")
    x = (rng.normal(size=(257, 30)) * 3).astype(np.float32)
    whole = mlp(x)
    alone = np.concatenate([mlp(x[i : i + 1]) for i in range(len(x))])
    np.testing.assert_array_equal(whole, alone)
    np.testing.assert_array_equal(mlp(x[100:103]), whole[100:103])


def test_ppo_agent_rows_do_not_depend_on_the_batch_and_stay_close_to_sb3(tiny_ppo):
    env = bauv_env.make("BAUV-LemniscateCurrent-v0")
    agent = make_agent("ppo", env, path=tiny_ppo)
    rng = np.random.default_rng(2)
    obs = rng.normal(size=(64, env.observation_space.shape[0])).astype(np.float32) * 3
    whole = agent._act(obs, True)
    alone = np.stack([agent._act(o, True) for o in obs])
    np.testing.assert_array_equal(whole, alone)
    # SB3's predict, up to float32 roundings of its own products
    sb3, _ = agent.model.predict(agent.normalize(obs), deterministic=True)
    np.testing.assert_allclose(whole, np.clip(sb3, -1, 1), rtol=0, atol=1e-5)


def test_a_policy_exactmlp_cannot_evaluate_is_predicted_row_by_row():
    import torch
    from stable_baselines3 import PPO

    from agents.ppo import PPOAgent

    env = bauv_env.make("BAUV-Lemniscate-v0")
    model = PPO(
        "MlpPolicy",
        env,
        device="cpu",
        seed=0,
        policy_kwargs={"net_arch": [8], "activation_fn": torch.nn.GELU},
    )
    agent = PPOAgent(model)
    assert agent._mlp is None
    obs = np.random.default_rng(3).normal(size=(5, 30)).astype(np.float32)
    whole = agent._act(obs, True)
    np.testing.assert_array_equal(whole, np.stack([agent._act(o, True) for o in obs]))


def test_an_agent_that_does_not_act_on_batches_runs_one_episode_at_a_time(monkeypatch):
    """An agent without ``batched = True`` (agents.base), such as the README's minimal one, is
    never handed a batch: evaluate runs it on the single env whatever the batch size."""
    from agents import registry

    class OneAtATime:
        def __init__(self, env):
            self.size = env.observation_space.shape

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            assert np.shape(observation) == self.size
            return np.array([0.5, 0.0, 0.0, 0.0], np.float32), state

        def reset(self):
            pass

    spec = registry.AgentSpec("one-at-a-time", OneAtATime, "reference")
    monkeypatch.setitem(registry._REGISTRY, "one-at-a-time", spec)
    kwargs = {"progress": False, "env_kwargs": {"omega": 1.0}}  # a short lemniscate
    records, _ = evaluate(["one-at-a-time"], ["BAUV-Lemniscate-v0"], [0, 1], batch_size=2, **kwargs)
    alone, _ = evaluate(
        ["one-at-a-time"], ["BAUV-Lemniscate-v0"], [0, 1], batch_size=None, **kwargs
    )
    _same_records(alone, records)


@pytest.mark.slow  # four evaluation subprocesses: ~20 s
def test_cli_batch_flags_give_the_same_metrics(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def run(*flags, out):
        cmd = [sys.executable, "train.py", "evaluate", "--env", "BAUV-LemniscateCurrent-v0"]
        cmd += ["--agents", "pid", "--seeds", "4", "5", "6", "--env-kwargs", '{"omega": 1.0}']
        cmd += ["--out", str(tmp_path / out), "--no-plots", "--quiet", *flags]
        return subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=300)

    files = {}
    for out, flags in {"one": ["--one-env"], "two": ["--batch-size", "2"], "default": []}.items():
        proc = run(*flags, out=out)
        assert proc.returncode == 0, proc.stderr[-2000:]
        files[out] = [(tmp_path / out / f).read_text() for f in ("metrics.json", "metrics.csv")]
    assert files["two"] == files["one"] == files["default"]  # floats as repr writes them
    assert len({r["ise"] for r in json.loads(files["one"][0])}) == 3
    for flags, message in [
        (["--batch-size", "0"], "batch size must be >= 1"),
        (["--batch-size", "2", "--one-env"], "not allowed with argument"),
    ]:
        proc = run(*flags, out="bad")
        assert proc.returncode == 2 and message in proc.stderr, proc.stderr[-2000:]
