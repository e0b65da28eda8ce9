"""PPO: training smoke runs in a subprocess, loading, determinism, resume, errors, protocol.

The training runs are tiny (a few thousand steps, one short evaluation): they check the
plumbing (files, statistics saved with the model, resume at the right step, same seed -> same
run), not that PPO learns; ``benchmarks/bench_ppo.py`` and ``train.py compare`` measure that.
"""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import train_small_ppo

import bauv_env

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "BAUV-Lemniscate-v0"

# Small and fast: 4 envs x 128 decisions x 2 control steps (1024 steps) per update, one
# evaluation episode. The entry has the same form as agents/hyperparams/ppo.yml.
SMALL_YAML = f"""
{ENV_ID}:
  total_timesteps: 2048
  n_envs: 4
  vec_env: native
  action_repeat: 2
  n_steps: 128
  batch_size: 256
  n_epochs: 2
  policy_kwargs: {{net_arch: [32, 32], log_std_init: -1.0}}
  env_kwargs: {{random_offset: 0.5}}
  env_mix: [{{}}, {{current: gauss-markov}}]
  eval_freq: 1024
  n_eval_seeds: 1
  eval_env_ids: [{ENV_ID}]
"""


def _env():
    return {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "PYTHONPATH": str(ROOT),
    }


def _train_cmd(out, hp, *extra):
    return [
        sys.executable,
        str(ROOT / "train.py"),
        "train",
        "--env",
        ENV_ID,
        "--out",
        str(out),
        "--hyperparams",
        str(hp),
        "--seed",
        "0",
        "--quiet",
        *extra,
    ]


def _train(out, hp, *extra) -> dict:
    proc = subprocess.run(
        _train_cmd(out, hp, *extra),
        capture_output=True,
        text=True,
        env=_env(),
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout[proc.stdout.index("{") :])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run A: 2048 steps; run B: 1024 steps (same seed), then resumed to 2048."""
    tmp = tmp_path_factory.mktemp("ppo")
    hp = tmp / "small.yml"
    hp.write_text(SMALL_YAML)
    a = _train(tmp / "a", hp, "--total-timesteps", "2048")
    b1 = _train(tmp / "b", hp, "--total-timesteps", "1024")
    curve_b1 = (tmp / "b" / "curve.csv").read_text()
    b2 = _train(tmp / "b", hp, "--total-timesteps", "2048", "--resume")
    return {"tmp": tmp, "hp": hp, "a": a, "b1": b1, "b2": b2, "curve_b1": curve_b1}


def _lemniscate():
    return bauv_env.make(ENV_ID)


# -- a trained run ---------------------------------------------------------------------------


@pytest.mark.slow  # the three training subprocesses of `runs`: ~20 s
def test_train_writes_a_model_that_loads_and_acts_in_the_action_space(runs):
    from agents import make_agent

    out = runs["tmp"] / "a"
    for name in ("policy.json", "model.zip", "vecnormalize.json", "config.json", "curve.csv"):
        assert (out / name).is_file(), name
    assert runs["a"]["num_timesteps"] == 2048 and not runs["a"]["interrupted"]
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["seed"] == 0 and config["versions"]["stable-baselines3"]
    env = _lemniscate()
    agent = make_agent("ppo", env, path=out)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        action, state = agent.predict(obs)
        assert state is None
        assert env.action_space.contains(action), action
        obs, *_ = env.step(action)
    # the model .zip, the best policy and the checkpoint folder load as well
    for path in (out / "model.zip", out / "best", out / "checkpoint"):
        make_agent("ppo", env, path=path)


@pytest.mark.slow  # the three training subprocesses of `runs`: ~20 s
def test_same_seed_gives_the_same_run(runs):
    from agents.training import read_curve

    a, b1 = runs["a"], runs["b1"]
    assert len(a["first_action"]) == 4
    np.testing.assert_array_equal(a["first_action"], b1["first_action"])
    # every env's first action, as the checkpoints record them
    first = [
        json.loads((runs["tmp"] / r / "checkpoint" / "state.json").read_text())["first_actions"]
        for r in ("a", "b")
    ]
    assert np.shape(first[0]) == (4, 4)
    np.testing.assert_array_equal(first[0], first[1])
    # the first 1024 steps of both runs are identical, so is the policy evaluated there
    row_a = read_curve(runs["tmp"] / "a" / "curve.csv")[0]
    row_b = read_curve(runs["tmp"] / "b" / "curve.csv")[0]
    assert row_a["timesteps"] == row_b["timesteps"] == 1024
    assert row_a["eval_itae"] == row_b["eval_itae"]


@pytest.mark.slow  # the three training subprocesses of `runs`: ~20 s
def test_resume_continues_from_the_step_it_stopped(runs):
    from agents.training import read_curve

    b1, b2 = runs["b1"], runs["b2"]
    assert b1["num_timesteps"] == 1024
    assert b2["num_timesteps"] == 2048 and b2["timesteps_this_run"] == 1024
    state = json.loads((runs["tmp"] / "b" / "checkpoint" / "state.json").read_text())
    assert state["num_timesteps"] == 2048
    curve = read_curve(runs["tmp"] / "b" / "curve.csv")
    assert [r["timesteps"] for r in curve] == [1024, 2048]
    # the rows written before the interruption are kept as they were
    resumed = (runs["tmp"] / "b" / "curve.csv").read_text().splitlines()
    assert resumed[:2] == runs["curve_b1"].splitlines()[:2]
    assert curve[1]["wall_time_s"] > curve[0]["wall_time_s"]
    assert b2["total_wall_time_s"] > b1["total_wall_time_s"]


@pytest.mark.expensive  # once seen to miss its SIGINT on a loaded machine and train on
def test_ctrl_c_leaves_a_resumable_checkpoint(tmp_path):
    """KeyboardInterrupt anywhere in training: checkpoint written, train() returns."""
    import threading

    import yaml

    from agents.training import TrainConfig, train

    hp = yaml.safe_load(SMALL_YAML)[ENV_ID]
    state = tmp_path / "checkpoint" / "state.json"

    def interrupt():  # Ctrl-C once the first checkpoint is there
        deadline = time.monotonic() + 60
        while not state.is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()
    result = train(
        TrainConfig(
            env_id=ENV_ID, total_timesteps=10**6, out=tmp_path, hyperparams=hp, progress=False
        )
    )
    assert result["interrupted"] and not (tmp_path / "model.zip").exists()
    assert json.loads(state.read_text())["num_timesteps"] == result["num_timesteps"] >= 1024
    resumed = train(
        TrainConfig(
            env_id=ENV_ID,
            total_timesteps=result["num_timesteps"] + 1024,
            out=tmp_path,
            resume=True,
            progress=False,
        )
    )
    assert resumed["num_timesteps"] >= result["num_timesteps"] + 1024
    assert (tmp_path / "model.zip").is_file()


@pytest.mark.slow
def test_sigterm_leaves_a_resumable_checkpoint(runs, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        _train_cmd(out, runs["hp"], "--total-timesteps", "1000000", "--eval-freq", "1024"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        cwd=ROOT,
    )
    state = out / "checkpoint" / "state.json"
    try:
        deadline = time.monotonic() + 300  # generous: a busy 2-core machine is slow
        while not state.is_file() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:  # never leave a million-step run behind a failed test
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr[-3000:]
    result = json.loads(stdout[stdout.index("{") :])
    assert result["interrupted"]
    steps = json.loads(state.read_text())["num_timesteps"]
    assert steps == result["num_timesteps"] and 1024 <= steps < 1_000_000
    assert not (out / "model.zip").exists()  # only a finished run writes the final model
    from agents import make_agent

    make_agent("ppo", _lemniscate(), path=out / "checkpoint")


# -- in memory and loaded --------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    """A model trained in this process for 512 steps, saved the way train() saves it."""
    out = tmp_path_factory.mktemp("small")
    model, venv = train_small_ppo(out, seed=1, net_arch=(16, 16), env_id=ENV_ID)
    return model, venv, out


def test_loaded_agent_acts_like_the_in_memory_one(small_model):
    from agents import make_agent
    from agents.ppo import PPOAgent

    model, venv, out = small_model
    live = PPOAgent.from_vecnormalize(model, venv)
    env = bauv_env.make("BAUV-LemniscateCurrent-v0")
    loaded = make_agent("ppo", env, path=out)
    assert loaded.action_repeat == live.action_repeat == 2
    obs, _ = env.reset(seed=0)
    live.reset()
    previous = None
    for step in range(50):
        a_live, _ = live.predict(obs)
        a_loaded, _ = loaded.predict(obs)
        np.testing.assert_array_equal(a_live, a_loaded)
        # both normalise exactly as VecNormalize does in training, and decide every 2nd step
        np.testing.assert_array_equal(live.normalize(obs), venv.normalize_obs(obs[None])[0])
        if step % 2 == 0:
            expected, _ = model.predict(venv.normalize_obs(obs[None])[0], deterministic=True)
            # SB3's action up to float32 roundings: the agent evaluates the policy with
            # agents.policy_forward.ExactMLP, whose rows do not depend on the batch
            np.testing.assert_allclose(a_live, np.clip(expected, -1, 1), rtol=0, atol=1e-5)
        else:
            np.testing.assert_array_equal(a_live, previous)
        previous = a_live
        obs, *_ = env.step(a_live)
    # the statistics are frozen: training on changes the env's, not the agent's
    before = live.normalize(obs)
    venv.obs_rms.update(np.full((4, obs.size), 100.0))
    np.testing.assert_array_equal(before, live.normalize(obs))


def test_ppo_agent_satisfies_the_protocol(small_model):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents import Agent, make_agent

    _, _, out = small_model
    env = _lemniscate()
    agent = make_agent("ppo", env, path=out)
    assert isinstance(agent, Agent)
    params = list(inspect.signature(agent.predict).parameters)
    assert params == ["observation", "state", "episode_start", "deterministic"]
    assert inspect.signature(agent.predict).parameters["deterministic"].default is True
    assert agent.reset() is None
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs = rng.normal(size=env.observation_space.shape).astype(np.float32) * 5
        action, _ = agent.predict(obs)
        assert action.shape == (4,) and env.action_space.contains(action)
    batch, _ = agent.predict(np.zeros((3, env.observation_space.shape[0]), np.float32))
    assert batch.shape == (3, 4)
    # SB3's own evaluation loop scores it (a short lemniscate: 252 steps per episode)
    venv = DummyVecEnv([lambda: Monitor(bauv_env.make(ENV_ID, omega=1.0))])
    mean, _ = evaluate_policy(agent, venv, n_eval_episodes=1)
    assert np.isfinite(mean)


# -- errors ----------------------------------------------------------------------------------


def test_missing_files_give_clear_errors(small_model, tmp_path):
    from agents import make_agent

    env = _lemniscate()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        make_agent("ppo", env, path=tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="model.zip"):
        make_agent("ppo", env, path=tmp_path)  # an empty folder
    with pytest.raises(ValueError, match="path"):
        make_agent("ppo", env)
    _, _, out = small_model
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "model.zip").write_bytes((out / "model.zip").read_bytes())
    with pytest.raises(FileNotFoundError, match="no policy.json"):
        make_agent("ppo", env, path=lone)
    (lone / "policy.json").write_bytes((out / "policy.json").read_bytes())
    with pytest.raises(FileNotFoundError, match="vecnormalize.json"):
        make_agent("ppo", env, path=lone)


def test_observation_layout_mismatch_is_reported(small_model):
    from agents import make_agent

    _, _, out = small_model
    env = bauv_env.make(ENV_ID, n_preview=2)
    with pytest.raises(ValueError, match=r"observation layout has 27 entries"):
        make_agent("ppo", env, path=out)


def test_resume_without_a_checkpoint_is_an_error(tmp_path):
    from agents.training import TrainConfig, train

    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(TrainConfig(out=tmp_path, resume=True))


# -- hyperparameters and the training env ----------------------------------------------------


def test_every_env_id_has_hyperparameters():
    from agents.hyperparams import load_hyperparams

    for env_id in bauv_env.ENV_IDS:
        hp = load_hyperparams(env_id)
        assert hp["total_timesteps"] > 0 and hp["n_envs"] > 0
        for env_kwargs in hp["env_mix"]:
            assert "random_offset" not in env_kwargs  # only in env_kwargs (training-only)
    with pytest.raises(ValueError, match="did you mean 'n_steps'"):
        load_hyperparams(ENV_ID, {"n_step": 64})
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("BAUV-Nope-v0")


def test_eval_envs_never_get_the_training_offsets():
    from agents.hyperparams import eval_env_kwargs, load_hyperparams

    hp = load_hyperparams(ENV_ID, {"env_kwargs": {"random_offset": 2.0, "n_preview": 3}})
    assert eval_env_kwargs(hp) == {"n_preview": 3}


def test_agent_holds_its_action_for_the_trained_repeat(small_model):
    from agents import make_agent

    _, _, out = small_model
    agent = make_agent("ppo", _lemniscate(), path=out)
    rng = np.random.default_rng(1)
    obs = [rng.normal(size=30).astype(np.float32) for _ in range(4)]
    a = [agent.predict(o)[0] for o in obs]
    np.testing.assert_array_equal(a[0], a[1])
    np.testing.assert_array_equal(a[2], a[3])
    assert not np.array_equal(a[1], a[2])
    # a new episode decides at once, through episode_start or reset()
    fresh = make_agent("ppo", _lemniscate(), path=out).predict(obs[1])[0]
    agent.predict(obs[0])
    np.testing.assert_array_equal(agent.predict(obs[1], episode_start=np.ones(1, bool))[0], fresh)
    agent.reset()
    np.testing.assert_array_equal(agent.predict(obs[2])[0], a[2])


@pytest.mark.parametrize("action_repeat", [1, 4])
def test_batched_env_matches_dummy_vec_env_across_resets(action_repeat):
    """The native adapter gives SB3 the same data as DummyVecEnv of single envs."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.train_env import BAUVBatchVecEnv, MakeEnv

    kw = {"omega": 1.5, "random_offset": 0.5, "current": "gauss-markov"}  # 168-step episodes
    native = BAUVBatchVecEnv(ENV_ID, [(2, kw), (1, {"omega": 1.5})], action_repeat=action_repeat)
    dummy = DummyVecEnv([MakeEnv(ENV_ID, k, action_repeat) for k in (kw, kw, {"omega": 1.5})])
    native.seed(7)
    dummy.seed(7)
    o1, o2 = native.reset(), dummy.reset()
    np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(400 // action_repeat):
        a = rng.uniform(-1, 1, (3, 4)).astype(np.float32)
        native.step_async(a)
        dummy.step_async(a)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = native.step_wait(), dummy.step_wait()
        np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(r1, r2, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            assert x.get("TimeLimit.truncated", False) == y.get("TimeLimit.truncated", False)
            if "terminal_observation" in y:
                np.testing.assert_allclose(
                    x["terminal_observation"], y["terminal_observation"], rtol=1e-5, atol=1e-5
                )
        n_done += int(d2.sum())
    assert n_done >= 6  # crossed two episode boundaries in every env


@pytest.mark.expensive
def test_compare_writes_the_report(tmp_path):
    """`train.py compare` end to end with a tiny budget (about a minute: 5 agents x 4 envs)."""
    from agents.compare import COMPARE_ENV_IDS, compare

    text = compare(tmp_path, total_timesteps=4096, seeds=[0], progress=False)
    assert (tmp_path / "report.md").read_text() == text
    assert (tmp_path / "learning_curve.png").stat().st_size > 0
    assert (tmp_path / "ppo" / "model.zip").is_file()
    assert (tmp_path / "evaluate" / "metrics.json").is_file()
    for env_id in COMPARE_ENV_IDS:
        assert env_id in text
    assert any(w in text for w in ("ppo beat pid", "ppo did not beat pid", "not separated"))


def test_sb3_trains_on_the_native_vector_env_adapter():
    """The documented route: SB3's PPO on BAUVBatchVecEnv (gym.make_vec's VectorEnv is not a
    VecEnv SB3 accepts)."""
    from stable_baselines3 import PPO

    from agents.train_env import BAUVBatchVecEnv

    venv = BAUVBatchVecEnv(ENV_ID, 4, current="gauss-markov")
    assert venv.num_envs == 4 and venv.observation_space.shape == (30,)
    assert [g.config.current for g in venv.vector_envs] == ["gauss-markov"]
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(512)
    assert model.num_timesteps == 512
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 4)
    venv.close()
    with pytest.raises(ValueError, match="did you mean 'BAUV-Lemniscate-v0'"):
        BAUVBatchVecEnv("BAUV-Lemniscat-v0", 2)


@pytest.mark.parametrize(
    "envs, kwargs, error, match",
    [
        (2.5, {}, TypeError, "envs must be an int or a list"),
        (True, {}, TypeError, "envs must be an int"),
        ([], {}, ValueError, "at least one group"),
        ([(2.7, {})], {}, TypeError, r"envs\[0\] must be an int"),
        ([(2,)], {}, TypeError, r"envs\[0\] must be a \(number of envs, env kwargs\) pair"),
        ([(2, {})], {"current": "constant"}, TypeError, "give them per group"),
        (2, {"actuatr": "fins"}, TypeError, "did you mean 'actuator'"),
    ],
)
def test_the_adapter_answers_bad_envs_clearly(envs, kwargs, error, match):
    from agents.train_env import BAUVBatchVecEnv

    with pytest.raises(error, match=match):
        BAUVBatchVecEnv(ENV_ID, envs, **kwargs)
