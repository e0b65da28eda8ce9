"""Domain-randomised training (issue #15 item 2): ``train.py train --randomise PROTOCOL`` draws
each training episode's scenario from the protocol's training distribution, and only the
training envs do (the learning curve's evaluation envs stay nominal)."""

from __future__ import annotations

import json

import pytest

from agents.cli import main
from agents.hyperparams import eval_env_kwargs, load_hyperparams
from agents.train_env import make_train_env
from agents.training import TrainConfig, train
from bauv_env.protocol import load_protocol

ENV_ID = "BAUV-Lemniscate-v0"
TINY = {"n_envs": 4, "n_steps": 16, "batch_size": 32, "n_epochs": 1, "eval_freq": 10**9}


def test_the_training_envs_draw_the_protocols_training_scenarios():
    hp = load_hyperparams(ENV_ID, {"env_kwargs": {"scenario": "robustness-v1/train"}})
    venv = make_train_env(ENV_ID, 8, hp)
    venv.reset()
    drawn = [s for native in venv.vector_envs for s in native.scenarios]
    train_set = load_protocol("robustness-v1").distribution("train")
    assert len(drawn) == 8 and all(s is not None and train_set.contains(s) for s in drawn)
    assert len(set(drawn)) == 8  # one draw per sub-env, from its own seed's stream
    venv.close()
    assert "scenario" not in eval_env_kwargs(hp)  # the learning curve scores the nominal task


def test_train_applies_it_and_records_it(tmp_path):
    out = tmp_path / "run"
    train(
        TrainConfig(
            total_timesteps=64,
            out=out,
            hyperparams=TINY,
            randomise="robustness-v1",
            progress=False,
        )
    )
    config = json.loads((out / "config.json").read_text())["config"]
    assert config["hyperparams"]["env_kwargs"]["scenario"] == "robustness-v1/train"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--randomise", "robustness-v9"], "robustness-v9"),
        (["--randomise", "robustness-v1", "--resume"], "--randomise"),
    ],
)
def test_bad_input_is_refused_by_name(tmp_path, capsys, argv, message):
    out = tmp_path / "o"
    assert main(["train", "--out", str(out), "--quiet", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
