"""Checkpoint integrity (issue 14, item 6), file by file: the model and its statistics stay a
pair through an interrupted save, the resume restores what SB3's PPO.load restored, and a stop
request waits for the update boundary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_checkpoints import ENV_ID, ROLLOUT, _cli, _one_error_line, _yaml

pytest.importorskip("stable_baselines3")


# -- the pair: model and statistics -----------------------------------------------------------


@pytest.fixture
def tiny():
    """An untrained PPO and its VecNormalize (enough to save and load)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import bauv_env

    vec = VecNormalize(DummyVecEnv([lambda: bauv_env.make(ENV_ID)]))
    model = PPO("MlpPolicy", vec, n_steps=8, batch_size=8, device="cpu", seed=0)
    return model, vec


def _interrupt_the_model_write(monkeypatch):
    """The next save stops after writing the statistics, as a kill would."""
    import agents.checkpoints as checkpoints

    real = checkpoints.atomic_write_bytes

    def write(path, data):
        if Path(path).suffix == ".zip":
            raise KeyboardInterrupt  # the process is gone before the model is written
        return real(path, data)

    monkeypatch.setattr(checkpoints, "atomic_write_bytes", write)


def test_an_interrupted_checkpoint_leaves_the_previous_pair(tiny, tmp_path, monkeypatch):
    from agents.checkpoints import (
        load_checkpoint,
        load_policy,
        read_checkpoint_state,
        save_checkpoint,
    )

    model, vec = tiny
    save_checkpoint(tmp_path, model, vec, {})
    first = (tmp_path / read_checkpoint_state(tmp_path)["vecnormalize"]).read_bytes()
    vec.obs_rms.update(np.full((4, 30), 5.0))  # new statistics, and more steps
    model.num_timesteps = 8
    _interrupt_the_model_write(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path, model, vec, {})
    monkeypatch.undo()
    state = read_checkpoint_state(tmp_path)
    assert state["num_timesteps"] == 0
    assert (tmp_path / state["vecnormalize"]).read_bytes() == first
    stats, _ = load_checkpoint(tmp_path, state)
    assert float(stats.obs_rms.mean[0]) == 0.0  # the first pair's statistics, not the new ones
    _, stats, _ = load_policy(tmp_path)
    assert float(stats.obs_rms.mean[0]) == 0.0


def test_a_mismatched_final_pair_is_refused(tiny, tmp_path, monkeypatch, capsys):
    """OUT's fixed names: a save interrupted between the statistics and the model leaves a
    pair the manifest does not name, refused on load (never used as a pair)."""
    import bauv_env
    from agents import make_agent
    from agents.checkpoints import save_policy

    model, vec = tiny
    save_policy(tmp_path, model, vec, fixed_names=True)
    make_agent("ppo", bauv_env.make(ENV_ID), path=tmp_path)
    vec.obs_rms.update(np.full((4, 30), 5.0))
    _interrupt_the_model_write(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        save_policy(tmp_path, model, vec, fixed_names=True)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="vecnormalize.json.*does not match the SHA-256"):
        make_agent("ppo", bauv_env.make(ENV_ID), path=tmp_path)
    code, err = _cli(
        ["evaluate", "--agents", f"ppo={tmp_path}", "--out", str(tmp_path / "e")], capsys
    )
    _one_error_line(code, err, "does not match the SHA-256")


# -- the resume restores what PPO.load restored -----------------------------------------------


@pytest.mark.slow  # three short trainings in this process: ~10 s
def test_a_resume_trains_on_as_the_pickled_model_would(tmp_path):
    """The resume rebuilds the model from the run's hyperparameters and loads the weights and
    the optimizer state without pickle; training on from it gives the same bits as training
    on from SB3's PPO.load of the same checkpoint (the resume before safe loading)."""
    import pickle

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import load_checkpoint, read_checkpoint_state, save_checkpoint
    from agents.hyperparams import load_hyperparams
    from agents.resume import restore_model
    from agents.train_env import make_train_env
    from agents.training import _new_model

    torch.set_num_threads(1)
    # 168-step episodes, so that training episodes end in each rollout (the resume restores
    # the recent ones: the learning curve's training return)
    env_kwargs = {"random_offset": 0.5, "omega": 1.5}
    hp = load_hyperparams(ENV_ID, str(_yaml(tmp_path / "hp.yml", env_kwargs=env_kwargs)))
    vec = VecNormalize(make_train_env(ENV_ID, 4, hp), gamma=hp.get("gamma", 0.99))
    model = _new_model(hp, vec, 0, tmp_path)
    model.learn(ROLLOUT // 2)
    save_checkpoint(tmp_path / "ck", model, vec, {})
    model.save(tmp_path / "legacy.zip")
    legacy_stats = pickle.dumps(vec)

    state = read_checkpoint_state(tmp_path / "ck")
    stats, params = load_checkpoint(tmp_path / "ck", state)
    new = _new_model(hp, stats.vecnormalize(make_train_env(ENV_ID, 4, hp)), 0, tmp_path)
    restore_model(new, params, state, "ck")
    old_vec = pickle.loads(legacy_stats)
    old_vec.set_venv(make_train_env(ENV_ID, 4, hp))
    old = PPO.load(tmp_path / "legacy.zip", env=old_vec, device="cpu")
    for m in (new, old):
        m.set_random_seed(7)
        m.env.seed(123)
        m.learn(ROLLOUT // 2, reset_num_timesteps=False)
    assert new.num_timesteps == old.num_timesteps and new._n_updates == old._n_updates
    episodes = [[(e["r"], e["l"]) for e in m.ep_info_buffer] for m in (new, old)]
    assert len(episodes[0]) >= 8 and episodes[0] == episodes[1]
    assert {type(r) for r, _ in episodes[0]} == {type(r) for r, _ in episodes[1]}
    a, b = new.policy.state_dict(), old.policy.state_dict()
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    sa, sb = new.policy.optimizer.state_dict()["state"], old.policy.optimizer.state_dict()["state"]
    for k in sa:
        for key in sa[k]:
            assert torch.equal(sa[k][key], sb[k][key]), (k, key)
    for x, y in ((new.env.obs_rms, old.env.obs_rms), (new.env.ret_rms, old.env.ret_rms)):
        assert np.asarray(x.mean).tobytes() == np.asarray(y.mean).tobytes()
        assert np.asarray(x.var).tobytes() == np.asarray(y.var).tobytes() and x.count == y.count


def test_a_first_ctrl_c_asks_for_a_stop_and_a_second_one_stops_at_once(capsys):
    """SIGTERM and a first Ctrl-C set the run's stop request (it stops at the next update
    boundary, after a checkpoint); a second Ctrl-C is the usual KeyboardInterrupt."""
    import os
    import signal
    import time
    from types import SimpleNamespace

    from agents.training import _StopOnSignal

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    run = SimpleNamespace(stop_requested=False)
    with _StopOnSignal(run):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert run.stop_requested
        run.stop_requested = False
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        assert run.stop_requested
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert "stopping at the end of the update" in capsys.readouterr().err
