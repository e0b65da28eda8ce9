"""Residual RL (agents/residual.py): the sum, the untrained residual = its base, the base agent
inside the training envs, the saved run loaded as residual-ppo, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import bauv_env
from agents import make_agent
from agents.evaluation import rollout, rollout_batch
from agents.residual import (
    DEFAULT_AUTHORITY,
    ResidualAction,
    ResidualAgent,
    check_residual,
    residual_action,
)

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "BAUV-LemniscateCurrent-v0"
SHORT = {"omega": 1.5}  # 168-step episodes


def test_residual_action_is_the_clipped_sum():
    base = np.array([[0.5, -0.9, 0.0, 1.0]], np.float32)
    res = np.array([[1.0, -1.0, 2.0, 0.4]], np.float32)  # 2.0: clipped to 1 first
    got = residual_action(base, res, 0.25)
    want = np.array([[0.75, -1.0, 0.25, 1.0]], np.float32)  # -1.15 and 1.1 clipped to +-1
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.float32
    # zero residual: the base action itself, to the bit
    a = np.random.default_rng(0).uniform(-1, 1, (5, 4)).astype(np.float32)
    np.testing.assert_array_equal(residual_action(a, np.zeros_like(a), 0.25), a)


def _base_trajectory(seed):
    env = bauv_env.make(ENV_ID, **SHORT)
    return rollout(env, make_agent("ff-inverse-dynamics", env), seed)


def test_a_zero_residual_steps_the_env_as_the_base_agent():
    """ResidualAction(env) with action 0 is the base agent's closed loop, bit for bit."""
    env = ResidualAction(bauv_env.make(ENV_ID, **SHORT), base="ff-inverse-dynamics")
    want = _base_trajectory(3)
    env.reset(seed=3)
    rewards, commands, done = [], [], False
    while not done:
        _, r, term, trunc, info = env.step(np.zeros(4, np.float32))
        rewards.append(r)
        commands.append(info["command"])
        done = term or trunc
    np.testing.assert_array_equal(np.asarray(rewards), want.reward)
    np.testing.assert_array_equal(np.asarray(commands), want.command)


def test_native_training_env_with_a_residual_matches_the_wrapped_single_envs():
    """The batched base agent inside BAUVBatchVecEnv gives SB3 what DummyVecEnv of
    ResidualAction envs gives, across episode ends and with an action repeat."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.train_env import BAUVBatchVecEnv, MakeEnv

    spec = {"base": "ff-inverse-dynamics", "authority": 0.3}
    kw = {**SHORT, "random_offset": 0.5}
    native = BAUVBatchVecEnv(ENV_ID, [(2, kw), (1, SHORT)], action_repeat=4, residual=spec)
    dummy = DummyVecEnv([MakeEnv(ENV_ID, k, 4, spec) for k in (kw, kw, SHORT)])
    native.seed(5)
    dummy.seed(5)
    np.testing.assert_allclose(native.reset(), dummy.reset(), rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(1)
    n_done = 0
    for _ in range(100):
        a = rng.uniform(-1, 1, (3, 4)).astype(np.float32)
        native.step_async(a)
        dummy.step_async(a)
        (o1, r1, d1, _), (o2, r2, d2, _) = native.step_wait(), dummy.step_wait()
        np.testing.assert_allclose(o1, o2, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(r1, r2, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(d1, d2)
        n_done += int(d2.sum())
    assert n_done >= 3  # every env crossed an episode boundary (the base agent restarted)


def _untrained_run(out):
    """A residual PPO as training builds it (zero output layer), saved as OUT's policy."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import save_policy
    from agents.hyperparams import load_hyperparams
    from agents.train_env import make_train_env
    from agents.training import _new_model

    hp = load_hyperparams(
        ENV_ID, {"n_envs": 2, "batch_size": 256, "env_mix": [{}, {"start": "on_reference"}]}
    )
    hp["residual"] = {"base": "ff-inverse-dynamics", "authority": DEFAULT_AUTHORITY}
    venv = VecNormalize(make_train_env(ENV_ID, 2, hp))
    venv.reset()
    model = _new_model(hp, venv, 0, Path(out))
    save_policy(out, model, venv, fixed_names=True)
    return model


def test_the_untrained_residual_is_its_base_agent_exactly(tmp_path):
    _untrained_run(tmp_path)
    env = bauv_env.make(ENV_ID, **SHORT)
    agent = make_agent("residual-ppo", env, path=tmp_path)
    assert isinstance(agent, ResidualAgent) and agent.base_name == "ff-inverse-dynamics"
    got, want = rollout(env, agent, 3), _base_trajectory(3)
    np.testing.assert_array_equal(got.position, want.position)
    np.testing.assert_array_equal(got.command, want.command)


def test_a_residual_run_loads_only_as_residual_ppo(tmp_path):
    _untrained_run(tmp_path)
    env = bauv_env.make(ENV_ID, **SHORT)
    with pytest.raises(
        ValueError, match="residual policy on the 'ff-inverse-dynamics'.*residual-ppo"
    ):
        make_agent("ppo", env, path=tmp_path)


def test_a_plain_ppo_run_is_refused_as_residual_ppo(tmp_path):
    from conftest import train_small_ppo

    train_small_ppo(tmp_path, seed=0, net_arch=(8,), env_id=ENV_ID)
    with pytest.raises(ValueError, match="plain PPO policy.*ppo=PATH"):
        make_agent("residual-ppo", bauv_env.make(ENV_ID), path=tmp_path)


def test_trained_residual_batched_evaluation_matches_one_env_at_a_time(tmp_path):
    """A residual policy with non-zero output: each row of a batch acts as alone."""
    import torch

    model = _untrained_run(tmp_path)
    with torch.no_grad():  # a residual that does something
        g = torch.Generator().manual_seed(0)
        w = model.policy.action_net.weight
        w.copy_(0.3 * torch.randn(w.shape, generator=g))
    from agents.checkpoints import save_policy

    save_policy(tmp_path, model, model.get_vec_normalize_env(), fixed_names=True)
    env = bauv_env.make(ENV_ID, **SHORT)
    agent = make_agent("residual-ppo", env, path=tmp_path)
    from bauv_env.vector_env import BAUVVectorEnv

    venv = BAUVVectorEnv(num_envs=3, **{**bauv_env.ENV_IDS[ENV_ID], **SHORT})
    batch = rollout_batch(venv, agent, [0, 1, 2])
    base = _base_trajectory(1)
    for i, seed in enumerate([0, 1, 2]):
        alone = rollout(env, agent, seed)
        np.testing.assert_array_equal(batch[i].command, alone.command)
    assert not np.array_equal(rollout(env, agent, 1).command, base.command)


@pytest.mark.parametrize(
    "spec, match",
    [
        ({"base": "ppo"}, "residual base must be a classical agent"),
        ({"base": "pdi"}, "did you mean"),
        ({"authority": 0.0}, "residual authority must be > 0"),
        ({"authority": 1.5}, r"residual authority must be in \[-inf, 1\]"),
        ({"authority": float("nan")}, "residual authority must be finite"),
        ({"gain": 1}, "residual must be a mapping of base"),
    ],
)
def test_bad_residual_settings_are_named(spec, match):
    with pytest.raises(ValueError, match=match):
        check_residual(spec)


@pytest.mark.parametrize(
    "args, match",
    [
        (["--base", "pid"], "--base and --authority configure a residual run"),
        (["--agent", "residual-ppo", "--authority", "2"], "residual authority must be in"),
        (["--agent", "residual-ppo", "--base", "zero"], "invalid choice: 'zero'"),
    ],
)
def test_train_refuses_bad_residual_flags_before_any_work(tmp_path, capsys, args, match):
    from agents.cli import main

    try:
        status = main(["train", "--out", str(tmp_path / "run"), "--quiet", *args])
    except SystemExit as exit_:
        status = exit_.code
    assert status == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_tiny_residual_training_run_writes_a_loadable_agent(tmp_path):
    """train(agent="residual-ppo") end to end, with residual-ppo.yml's changes to ppo.yml's
    entry under the caller's: the folder loads as residual-ppo and its description names the
    base agent and the authority."""
    from agents.residual import residual_overrides
    from agents.training import TrainConfig, train

    out = tmp_path / "run"
    small = {"n_steps": 32, "batch_size": 64, "n_eval_seeds": 1, "eval_env_ids": [ENV_ID]}
    train(
        TrainConfig(
            env_id=ENV_ID, agent="residual-ppo", base="pid", authority=0.2, n_envs=2,
            total_timesteps=256, out=out, hyperparams=small, progress=False,
        )
    )  # fmt: skip
    hp = json.loads((out / "config.json").read_text())["config"]["hyperparams"]
    assert hp["residual"] == {"base": "pid", "authority": 0.2}
    changes = residual_overrides()
    assert hp["env_mix"] == changes["env_mix"] and hp["n_steps"] == 32
    assert hp["env_kwargs"]["reward"] == changes["env_kwargs"]["reward"]
    agent = make_agent("residual-ppo", bauv_env.make(ENV_ID), path=out)
    assert agent.base_name == "pid" and agent.authority == 0.2
