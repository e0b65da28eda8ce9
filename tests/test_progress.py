"""Progress in a log: plain lines at intervals when the output is not a terminal."""

from __future__ import annotations

import io

import pytest

from agents.progress import Progress, format_duration


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_log_gets_a_line_per_interval_with_rate_and_time_left():
    clock, out = _Clock(), io.StringIO()  # StringIO is not a terminal
    bar = Progress(1000, "train", "steps", stream=out, interval=30, clock=clock)
    clock.t = 10.0
    bar.set(100)  # before the first interval: nothing yet
    assert out.getvalue() == ""
    clock.t = 40.0
    bar.note("eval itae 158.5")
    bar.set(400)  # 400 steps in 40 s: 10 steps/s, 600 left = 1 min 0 s
    assert out.getvalue() == (
        "train: 400/1,000 steps (40%), 10.0 steps/s, 1 min 0 s left; eval itae 158.5\n"
    )
    clock.t = 100.0
    bar.set(1000)
    bar.close()
    assert out.getvalue().splitlines()[-1].startswith("train: 1,000/1,000 steps (100%)")
    assert "done in 1 min 40 s" in out.getvalue().splitlines()[-1]


def test_a_resumed_job_rates_only_its_own_part():
    clock, out = _Clock(), io.StringIO()
    bar = Progress(1000, "train", "steps", stream=out, initial=500, clock=clock)
    clock.t = 50.0
    bar.set(600)
    assert "2.0 steps/s" in bar.line() and "3 min 20 s left" in bar.line()


def test_disabled_progress_writes_nothing():
    out = io.StringIO()
    with Progress(10, "evaluate", "episodes", stream=out, enabled=False) as bar:
        bar.update(10)
    assert out.getvalue() == ""


def test_durations():
    assert format_duration(12.4) == "12 s"
    assert format_duration(469) == "7 min 49 s"
    assert format_duration(3900) == "1 h 05 min"


def test_a_message_is_one_line_and_nothing_when_disabled():
    out = io.StringIO()
    bar = Progress(10, "train", "steps", stream=out)
    bar.message("train: 300 steps asked")
    assert out.getvalue() == "train: 300 steps asked\n"
    quiet = io.StringIO()
    Progress(10, "train", "steps", stream=quiet, enabled=False).message("x")
    assert quiet.getvalue() == ""


def test_a_budget_is_rounded_up_to_whole_rollouts_of_control_steps():
    from agents.hyperparams import steps_run

    # the default: 5 M control steps, 4 per decision, 128 decisions x 32 envs per rollout
    assert steps_run(5_000_000, 4, 128, 32) == 306 * 16_384 == 5_013_504
    assert steps_run(16_384 * 3, 4, 128, 32) == 16_384 * 3  # whole rollouts: as asked
    assert steps_run(1, 4, 128, 32) == 16_384
    assert steps_run(300, 1, 16, 2) == 320
    assert steps_run(5_000_000, 4, 128, 32, done=16_384 * 300) == 5_013_504  # a resume
    assert steps_run(100, 4, 128, 32, done=16_384) == 16_384  # nothing left


# A zoo-form file (agents/hyperparams/ppo.yml's form): 75 decisions = 300 control steps, in
# rollouts of 16 decisions x 2 envs x 4 control steps = 128: 3 rollouts, 384 steps.
TINY_ZOO_YAML = """
BAUV-Helix-v0:
  n_timesteps: 75
  n_envs: 2
  env_wrapper: [{bauv_env.wrappers.ActionRepeat: {k: 4}}]
  n_steps: 16
  batch_size: 32
  n_epochs: 1
  policy_kwargs: {net_arch: [16]}
bauv:
  BAUV-Helix-v0: {eval_freq: 1000000000, n_eval_seeds: 1}
"""


@pytest.mark.slow
def test_the_training_bar_counts_control_steps_up_to_the_step_the_run_ends_at(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from agents.training import TrainConfig, train

    hp = tmp_path / "hp.yml"
    hp.write_text(TINY_ZOO_YAML)
    cfg = TrainConfig(env_id="BAUV-Helix-v0", out=tmp_path / "run", hyperparams=str(hp))
    result = train(cfg)
    assert result["num_timesteps"] == 384  # control steps: SB3's 96 decisions x 4
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == (
        "train: 300 steps asked, rounded up to whole rollouts of 128 steps (16 decisions x 2 "
        "envs x action repeat 4): 384 steps"
    )
    assert lines[-1].startswith("train: 384/384 steps (100%)")
