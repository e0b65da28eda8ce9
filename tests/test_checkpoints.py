"""Checkpoint integrity (issue 14, item 6): what a training run's folder holds after each way
a run can start, stop, resume or be damaged.

One small run (2 updates of 1024 steps, trained in this process) is shared; each test works on
a copy of its folder. The runs check the plumbing, not that PPO learns.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

ENV_ID = "BAUV-Lemniscate-v0"
ROLLOUT = 4 * 128 * 2  # n_envs x n_steps x action_repeat: env steps per update
HP = {
    "total_timesteps": 2 * ROLLOUT,
    "n_envs": 4,
    "vec_env": "native",
    "action_repeat": 2,
    "n_steps": 128,
    "batch_size": 256,
    "n_epochs": 2,
    "policy_kwargs": {"net_arch": [32, 32], "log_std_init": -1.0},
    "env_kwargs": {"random_offset": 0.5},
    "env_mix": [{}, {"current": "gauss-markov"}],
    "eval_freq": ROLLOUT,
    "n_eval_seeds": 1,
    "eval_env_ids": [ENV_ID],
}


def _yaml(path: Path, **changes) -> Path:
    import yaml

    path.write_text(yaml.safe_dump({ENV_ID: {**HP, **changes}}))
    return path


def _files(folder: Path) -> dict:
    """Every file of a run folder but the TensorBoard logs, with its SHA-256."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "tb" not in p.relative_to(folder).parts
    }


def _state(folder: Path) -> dict:
    return json.loads((folder / "checkpoint" / "state.json").read_text())


def _cli(argv, capsys) -> tuple[int, str]:
    """Run the command line in this process: (exit status, stderr)."""
    from agents.cli import main

    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code
    return code, capsys.readouterr().err


def _one_error_line(code, err, *names):
    assert code == 2, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("error:"), err
    for name in names:
        assert name in last, (name, last)
    return last


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run of two updates, with every checkpoint it wrote recorded as it was
    written: (steps, SB3's update count)."""
    import agents.training as training
    from agents.training import TrainConfig, train

    tmp = tmp_path_factory.mktemp("run")
    hp = _yaml(tmp / "hp.yml")
    seen, real = [], training.save_checkpoint

    def recording(folder, model, vecnorm, extra):
        seen.append((training.env_steps(model), model._n_updates))
        return real(folder, model, vecnorm, extra)

    training.save_checkpoint = recording
    try:
        result = train(
            TrainConfig(env_id=ENV_ID, out=tmp / "run", hyperparams=str(hp), progress=False)
        )
    finally:
        training.save_checkpoint = real
    return {"out": tmp / "run", "hp": hp, "result": result, "checkpoints": seen}


@pytest.fixture
def run(finished, tmp_path):
    """A copy of the finished run's folder, for a test to change."""
    out = tmp_path / "run"
    shutil.copytree(finished["out"], out)
    return out


# -- checkpoints at update boundaries ---------------------------------------------------------


@pytest.mark.slow  # the shared run: ~15 s
def test_checkpoints_are_taken_at_update_boundaries(finished):
    """Each checkpoint holds every step it counts, trained on: n_epochs (2) updates per
    rollout counted, so no collected step is left out of the weights (a checkpoint taken
    mid-rollout, as before, counted 1024 steps with no update: (1024, 0))."""
    assert finished["checkpoints"] == [(ROLLOUT, 2), (2 * ROLLOUT, 4)]
    state = _state(finished["out"])
    assert state["num_timesteps"] == 2 * ROLLOUT and state["n_updates"] == 4
    # the final policy is the last checkpoint's, byte for byte
    final = json.loads((finished["out"] / "policy.json").read_text())
    for key in ("model_sha256", "vecnormalize_sha256"):
        assert final[key] == state[key]


@pytest.mark.slow
def test_the_last_curve_row_scores_the_final_policy(finished):
    """The learning curve's rows score the policy updated with the steps they count (it used
    to score the policy before its last update)."""
    import bauv_env
    from agents import make_agent
    from agents.evaluation import rollout, score
    from agents.hyperparams import eval_env_kwargs, load_hyperparams
    from agents.training import EVAL_SEED_BASE, read_curve

    curve = read_curve(finished["out"] / "curve.csv")
    assert [r["timesteps"] for r in curve] == [ROLLOUT, 2 * ROLLOUT]
    hp = load_hyperparams(ENV_ID, str(finished["hp"]))
    env = bauv_env.make(ENV_ID, **eval_env_kwargs(hp))
    agent = make_agent("ppo", env, path=finished["out"])
    record = score(rollout(env, agent, EVAL_SEED_BASE, agent_name="ppo", env_id=ENV_ID))
    assert record["itae"] == curve[-1]["eval_itae"]


# -- a new run in a used folder ---------------------------------------------------------------


@pytest.mark.slow
def test_a_new_run_never_replaces_a_previous_one_without_overwrite(run, finished, capsys):
    before = _files(run)
    base = ["train", "--env", ENV_ID, "--out", str(run), "--quiet"]
    code, err = _cli([*base, "--hyperparams", str(finished["hp"])], capsys)
    _one_error_line(code, err, "finished run (2048 steps)", "--resume", "--overwrite")
    assert _files(run) == before
    # --overwrite checks every input first: a bad one leaves the run as it was
    bad = _yaml(run.parent / "bad.yml", gamma=1.5)
    code, err = _cli([*base, "--hyperparams", str(bad), "--overwrite"], capsys)
    _one_error_line(code, err, "gamma")
    assert _files(run) == before
    code, err = _cli([*base, "--resume", "--overwrite"], capsys)
    _one_error_line(code, err, "--resume", "--overwrite")
    assert _files(run) == before


@pytest.mark.slow
def test_overwrite_removes_the_old_run_only_once_the_new_model_is_built(run, finished, monkeypatch):
    import agents.training as training
    from agents.training import TrainConfig, train

    before = _files(run)
    cfg = TrainConfig(
        env_id=ENV_ID, out=run, hyperparams=str(finished["hp"]), overwrite=True, progress=False
    )

    def failing(*args, **kwargs):
        raise RuntimeError("the env could not be built")

    monkeypatch.setattr(training, "make_train_env", failing)
    with pytest.raises(RuntimeError, match="could not be built"):
        train(cfg)
    assert _files(run) == before
    monkeypatch.undo()
    result = train(dataclasses_replace(cfg, total_timesteps=ROLLOUT))
    assert result["num_timesteps"] == ROLLOUT
    after = _files(run)
    assert _state(run)["num_timesteps"] == ROLLOUT
    assert after["model.zip"] != before["model.zip"]
    assert not set(after) & {k for k in before if "-2048-" in k}  # the old tagged files went


def dataclasses_replace(cfg, **changes):
    import dataclasses

    return dataclasses.replace(cfg, **changes)


# -- resuming ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_finished_run_resumes_to_nothing(run, capsys):
    from agents.training import TrainConfig, train

    before = _files(run)
    cfg = TrainConfig(env_id=ENV_ID, out=run, resume=True, progress=False)
    result = train(cfg)
    assert result["timesteps_this_run"] == 0 and result["num_timesteps"] == 2 * ROLLOUT
    assert "nothing to resume" in capsys.readouterr().err
    assert _files(run) == before  # the final model is not replaced by anything
    # a kill between the last checkpoint and the final copy: the resume finishes the copy
    (run / "model.zip").unlink()
    (run / "policy.json").write_text("{}")
    result = train(cfg)
    assert result["timesteps_this_run"] == 0
    assert "now the checkpoint's" in result["note"]
    assert _files(run) == before


@pytest.mark.slow
def test_a_finished_run_trains_on_with_a_larger_budget(run):
    from agents.training import TrainConfig, read_curve, train

    result = train(
        TrainConfig(
            env_id=ENV_ID, out=run, resume=True, total_timesteps=3 * ROLLOUT, progress=False
        )
    )
    assert result["timesteps_this_run"] == ROLLOUT and result["num_timesteps"] == 3 * ROLLOUT
    state = _state(run)
    assert state["num_timesteps"] == 3 * ROLLOUT and state["n_updates"] == 6
    assert json.loads((run / "policy.json").read_text())["model_sha256"] == state["model_sha256"]
    assert [r["timesteps"] for r in read_curve(run / "curve.csv")] == [1024, 2048, 3072]


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags, names",
    [
        (["--seed", "1"], ["--seed 1", "seed is 0"]),
        (["--n-envs", "2"], ["--n-envs 2", "4 envs"]),
        (["--hyperparams", "OTHER"], ["--hyperparams", "n_steps 128 -> 64"]),
        (["--env", "BAUV-Helix-v0"], ["BAUV-Lemniscate-v0", "--env"]),
    ],
)
def test_resume_refuses_a_flag_that_would_change_the_run(run, capsys, flags, names):
    other = _yaml(run.parent / "other.yml", n_steps=64)
    flags = [str(other) if f == "OTHER" else f for f in flags]
    before = _files(run)
    argv = ["train", "--out", str(run), "--resume", "--total-timesteps", "4096", "--quiet"]
    if "--env" not in flags:
        argv += ["--env", ENV_ID]
    code, err = _cli([*argv, *flags], capsys)
    _one_error_line(code, err, *names)
    assert _files(run) == before


@pytest.mark.slow
def test_resume_accepts_the_runs_own_settings(finished):
    """The flags a resume refuses are refused only where they differ (same seed, envs and
    hyperparameter file: accepted, and the budget applied)."""
    from agents.train_checks import resume_settings
    from agents.training import TrainConfig

    state = _state(finished["out"])
    cfg = TrainConfig(
        env_id=ENV_ID,
        seed=0,
        n_envs=4,
        hyperparams=str(finished["hp"]),
        total_timesteps=5000,
        resume=True,
    )
    hp, seed = resume_settings(cfg, state, "state.json")
    assert seed == 0 and hp["total_timesteps"] == 5000 and hp["n_steps"] == 128


# -- damaged checkpoints ----------------------------------------------------------------------


def _damage(run: Path, how: str) -> str:
    """Damage the checkpoint of ``run``; returns what the error must name."""
    ck = run / "checkpoint"
    state = _state(run)
    model, stats = ck / state["model"], ck / state["vecnormalize"]
    if how == "truncated model":
        model.write_bytes(model.read_bytes()[:5000])
        return state["model"]
    if how == "truncated model, manifest rewritten":
        data = model.read_bytes()[:5000]
        model.write_bytes(data)
        state["model_sha256"] = hashlib.sha256(data).hexdigest()
    elif how == "truncated statistics":
        stats.write_bytes(stats.read_bytes()[:100])
        return state["vecnormalize"]
    elif how == "state not JSON":
        (ck / "state.json").write_text('{"model": ')
        return "state.json"
    elif how.startswith("state without "):
        del state[how.removeprefix("state without ")]
    elif how == "missing model file":
        model.unlink()
        return state["model"]
    (ck / "state.json").write_text(json.dumps(state))
    return {
        "truncated model, manifest rewritten": "may be truncated",
        "state without model": "'model'",
        "state without hyperparams": "hyperparams",
        "state without seed": "seed",
        "state without model_sha256": "'model_sha256'",
    }[how]


DAMAGE = [
    "truncated model",
    "truncated model, manifest rewritten",
    "truncated statistics",
    "state not JSON",
    "state without model",
    "state without hyperparams",
    "state without seed",
    "state without model_sha256",
    "missing model file",
]


@pytest.mark.slow
@pytest.mark.parametrize("how", DAMAGE)
def test_a_damaged_checkpoint_gives_one_clear_error(run, capsys, how):
    name = _damage(run, how)
    argv = ["train", "--env", ENV_ID, "--out", str(run), "--resume", "--quiet"]
    code, err = _cli([*argv, "--total-timesteps", "4096"], capsys)
    _one_error_line(code, err, name)
    if how not in ("state without hyperparams", "state without seed"):  # the run state only
        code, err = _cli(
            ["evaluate", "--agents", f"ppo={run / 'checkpoint'}", "--out", str(run / "ev")],
            capsys,
        )
        _one_error_line(code, err, name)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["../../elsewhere.zip", "ABSOLUTE", "sub/model.zip", ".."])
def test_state_names_must_be_plain_names_inside_the_folder(run, capsys, name):
    """A manifest's names are refused unless they are plain file names in its folder, even
    where the file they lead to is a valid copy of the model (so following it would work)."""
    ck = run / "checkpoint"
    state = _state(run)
    target = run.parent / "elsewhere.zip" if name != "sub/model.zip" else ck / "sub" / "model.zip"
    target.parent.mkdir(exist_ok=True)
    shutil.copyfile(ck / state["model"], target)
    state["model"] = str(target) if name == "ABSOLUTE" else name
    (ck / "state.json").write_text(json.dumps(state))
    for argv in (
        ["train", "--env", ENV_ID, "--out", str(run), "--resume", "--total-timesteps", "4096"],
        ["evaluate", "--agents", f"ppo={ck}", "--out", str(run / "ev")],
    ):
        code, err = _cli([*argv, "--quiet"], capsys)
        _one_error_line(code, err, "plain file name")


@pytest.mark.slow
def test_a_symlinked_name_leading_outside_is_refused(run, capsys):
    ck = run / "checkpoint"
    state = _state(run)
    outside = run.parent / "outside.zip"
    shutil.copyfile(ck / state["model"], outside)
    (ck / "link.zip").symlink_to(outside)
    state["model"] = "link.zip"
    (ck / "state.json").write_text(json.dumps(state))
    code, err = _cli(["evaluate", "--agents", f"ppo={ck}", "--out", str(run / "ev")], capsys)
    _one_error_line(code, err, "leads outside")


@pytest.mark.slow  # one more update: ~5 s
def test_a_checkpoint_of_the_format_before_resumes_only_with_allow_pickle(run, capsys):
    """A checkpoint as the code before safe loading wrote it (a VecNormalize pickle, a
    state.json without hashes): refused, naming the flag; with --allow-pickle it trains on,
    and the run is in the current format afterwards."""
    import pickle

    from agents.checkpoints import load_policy
    from agents.policy_files import read_stats
    from agents.train_env import BAUVBatchVecEnv

    ck = run / "checkpoint"
    state = _state(run)
    stats = read_stats((ck / state["vecnormalize"]).read_bytes(), "stats")
    (ck / "vecnormalize-2048.pkl").write_bytes(
        pickle.dumps(stats.vecnormalize(BAUVBatchVecEnv(ENV_ID, 1)))
    )
    (ck / state["model"]).rename(ck / "model-2048.zip")
    (ck / state["vecnormalize"]).unlink()
    for key in ("format", "model_sha256", "vecnormalize_sha256", "sb3_num_timesteps"):
        del state[key]
    state |= {"model": "model-2048.zip", "vecnormalize": "vecnormalize-2048.pkl"}
    (ck / "state.json").write_text(json.dumps(state))
    argv = ["train", "--env", ENV_ID, "--out", str(run), "--resume", "--quiet"]
    argv += ["--total-timesteps", str(3 * ROLLOUT)]
    code, err = _cli(argv, capsys)
    _one_error_line(code, err, "--allow-pickle")
    code, err = _cli([*argv, "--allow-pickle"], capsys)
    assert code == 0, err
    state = _state(run)
    assert state["format"] == "bauv-run/1" and state["num_timesteps"] == 3 * ROLLOUT
    assert sorted(p.suffix for p in ck.iterdir()) == [".json", ".json", ".zip"]
    load_policy(ck)  # and loads without pickle
    load_policy(run)
