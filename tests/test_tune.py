"""``train.py tune`` (agents/tune.py) and the tuned agents (agents/tuned.py).

A study on a toy budget is at least as good as the rule on its training episodes, and the saved
agent, evaluated independently, scores exactly the reported value; the median pruner stops bad
trials after their first episode and the steps they did not run fund more trials, counted
exactly; the same seed gives the same study, pruning included (in this process and on two Ray
workers); a saved agent reloads bit for bit; the feedforward agents tune (on the whole run's
ITAE too) and load as ``ff-*-tuned=DIR``; an unstable candidate is rejected before simulation
and a design that raises does not stop the study; bad inputs are refused by name before any
work.

Toy studies: BAUV-HelixCurrent-v0 (838 steps, the tracking window from 30 s of its 41.9 s),
two training episodes per trial, budgets of a few trials.
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

import bauv_env
from agents import make_agent
from agents import tune as tune_module
from agents.cli import main
from agents.evaluation import evaluate
from agents.tune import TRAIN_SEED_BASE, training_seeds, trial_cost, trial_unit, tune
from agents.tuned import make_design, read_tuned, rule_params

ENV_ID = "BAUV-HelixCurrent-v0"
EPISODES = 2
COST = trial_cost(ENV_ID, EPISODES)  # 2 x 838 steps
# prune_startup=1: the pruner acts from the second batch on (the rule's trial has completed)
STUDY = dict(budget=3 * COST, episodes=EPISODES, batch=2, seed=3, prune_startup=1, progress=False)


@pytest.fixture(scope="module")
def pid_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("pid-study")
    return out, tune("pid", ENV_ID, out, **STUDY)


def _trials(out):
    return (out / "trials.csv").read_text()


def _rows(out):
    import csv

    with open(out / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_the_study_beats_the_rule_and_its_agent_scores_the_reported_value(pid_study):
    out, record = pid_study
    assert record["trials"] >= 4 and record["trials_by_status"]["complete"] >= 1
    assert record["rule_status"] == "complete"
    assert record["best_value"] <= record["rule_value"]
    assert record["steps_used"] <= record["budget"]
    assert record["objective"] == "tracking" and record["objective_metric"] == "itae_track"
    rows = _rows(out)
    assert list(rows[0])[:9] == [
        *("number", "state", "status", "value", "steps", "episodes", "intermediate"),
        *("reason", "omega_scale_x"),
    ]
    assert sum(int(r["steps"]) for r in rows) == record["steps_used"]
    # trial 0 is the rule's own design: the pid agent's gains, bit for bit
    assert (rows[0]["number"], rows[0]["state"], rows[0]["status"]) == ("0", "COMPLETE", "complete")
    rule = make_design("pid", rule_params("pid", 0.05), 0.05)
    gains = make_agent("pid", bauv_env.make(ENV_ID)).gains
    for k in ("kp", "ki", "kd", "tf"):
        assert np.array_equal(getattr(gains, k), rule[k]), k
    seeds = training_seeds(3, EPISODES)
    assert record["training_seeds"] == seeds and seeds[0] == TRAIN_SEED_BASE + 3000
    saved = json.loads((out / "tuned.json").read_text())
    assert saved == json.loads(json.dumps(record))
    assert saved["optuna_version"] and saved["sampler"]["seed"] == 3
    assert (out / "manifest.json").is_file()
    report = (out / "report.md").read_text()
    assert "objective: tracking" in report and f"{record['steps_used']} of " in report
    # scored again, independently, by the evaluation: the same number, exactly
    records, _ = evaluate([f"pid-tuned={out}", "pid"], [ENV_ID], seeds, progress=False)
    tuned = [r["itae_track"] for r in records if r["agent"] == "pid-tuned"]
    pid = [r["itae_track"] for r in records if r["agent"] == "pid"]
    assert float(np.mean(tuned)) == record["best_value"]
    assert float(np.mean(pid)) == record["rule_value"]


def test_the_pruner_stops_bad_trials_and_their_unrun_steps_stay_in_the_budget(pid_study):
    """MedianPruner after the first episode: a trial whose first episode is worse than the
    median of the completed trials' first episodes stops there, costs that episode (exactly the
    steps it ran), and the steps it did not run pay for more trials."""
    out, record = pid_study
    rows = _rows(out)
    assert record["pruner"] == {
        "name": "MedianPruner",
        "n_startup_trials": 1,
        "n_warmup_steps": 0,
        "interval_steps": 1,
        "rungs": [1],
    }
    steps = bauv_env.episode_steps(**bauv_env.ENV_IDS[ENV_ID])
    pruned = [r for r in rows if r["status"] == "pruned"]
    assert len(pruned) == record["trials_by_status"]["pruned"] >= 2
    for r in rows:  # what ran is what is counted: whole episodes here (none terminated)
        assert int(r["steps"]) == int(r["episodes"]) * steps, r
        ran = {"complete": EPISODES, "pruned": 1, "rejected": 0}[r["status"]]
        assert int(r["episodes"]) == ran, r
    # the pruner's rule, from the file: above the median of the earlier completed trials' first
    # episodes (here the rule's alone: no other trial completes)
    done = {}
    for r in rows:
        n = int(r["number"])
        first = float(r["intermediate"].split(";")[0].partition(":")[2] or "nan")
        if r["status"] == "pruned":
            earlier = [v for m, v in done.items() if m < n]
            assert earlier and first > float(np.median(earlier)), (r, earlier)
            assert "MedianPruner" in r["reason"]
        elif r["status"] == "complete":
            done[n] = first
    simulated = sum(r["status"] != "rejected" for r in rows)
    assert simulated > record["budget"] // COST  # the pruned trials' unrun episodes funded more
    assert record["steps_used"] == sum(int(r["steps"]) for r in rows) <= record["budget"]


def test_the_same_seed_gives_the_same_study(pid_study, tmp_path):
    out, record = pid_study
    again = tune("pid", ENV_ID, tmp_path / "again", **STUDY)
    assert _trials(tmp_path / "again") == _trials(out)
    assert again["best_params"] == record["best_params"]
    assert again["design"] == record["design"]
    assert training_seeds(4, EPISODES) != record["training_seeds"]  # another seed, other episodes


def test_ray_workers_do_not_change_the_study(pid_study, tmp_path):
    pytest.importorskip("ray")
    out, record = pid_study
    on_ray = tune("pid", ENV_ID, tmp_path / "ray", **{**STUDY, "workers": 2})
    assert _trials(tmp_path / "ray") == _trials(out)
    assert on_ray["best_value"] == record["best_value"]


def test_a_saved_agent_reloads_bit_for_bit(pid_study, tmp_path):
    out, record = pid_study
    env = bauv_env.make(ENV_ID)
    first = make_agent("pid-tuned", env, path=str(out))
    second = make_agent("pid-tuned", env, path=str(out / "tuned.json"))
    for k in ("kp", "ki", "kd", "tf"):
        assert np.asarray(record["design"][k]).tolist() == getattr(first.gains, k).tolist()
    obs = np.random.default_rng(0).normal(size=(16, env.observation_space.shape[0]))
    for _ in range(3):
        a1, _ = first.predict(obs, episode_start=np.zeros(16, bool))
        a2, _ = second.predict(obs, episode_start=np.zeros(16, bool))
        assert a1.tobytes() == a2.tobytes()
    # an H-infinity study: its saved design reloads as the synthesis the study scored
    hout = tmp_path / "hinf"
    hinf = tune("hinf", ENV_ID, hout, budget=2 * trial_cost(ENV_ID, 1), episodes=1, batch=2)
    assert hinf["best_value"] <= hinf["rule_value"]
    h1 = make_agent("hinf-tuned", env, path=str(hout))
    h2 = make_agent("hinf-tuned", env, path=str(hout))
    a1, _ = h1.predict(obs, episode_start=np.ones(16, bool))
    a2, _ = h2.predict(obs, episode_start=np.ones(16, bool))
    assert a1.tobytes() == a2.tobytes()
    records, _ = evaluate([f"hinf-tuned={hout}"], [ENV_ID], hinf["training_seeds"], progress=False)
    assert float(np.mean([r["itae_track"] for r in records])) == hinf["best_value"]
    # the wrong kind, a damaged file and a foreign one are refused, naming the file
    with pytest.raises(ValueError, match="holds a tuned hinf agent.*hinf-tuned=DIR"):
        make_agent("pid-tuned", env, path=str(hout))
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "tuned.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"tuned\.json.*not JSON"):
        make_agent("pid-tuned", env, path=str(bad))
    (bad / "tuned.json").write_text(json.dumps({"format": "bauv-run/1"}))
    with pytest.raises(ValueError, match=r"tuned\.json.*format 'bauv-run/1'"):
        read_tuned(bad, "pid")
    damaged = json.loads((out / "tuned.json").read_text())
    damaged["design"]["kp"] = [1.0, "x", 2.0, 3.0]
    (bad / "tuned.json").write_text(json.dumps(damaged))
    with pytest.raises(ValueError, match=r"tuned\.json.*design\.kp"):
        make_agent("pid-tuned", env, path=str(bad))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        make_agent("pid-tuned", env, path=str(tmp_path / "none"))


@pytest.fixture(scope="module")
def ff_study(tmp_path_factory):
    """An ff-inverse-dynamics study on the whole run's ITAE, without pruning: 2 trials."""
    out = tmp_path_factory.mktemp("ff-study")
    record = tune(
        "ff-inverse-dynamics",
        ENV_ID,
        out,
        budget=2 * COST,
        episodes=EPISODES,
        batch=2,
        objective="whole",
        pruner="none",
        progress=False,
    )
    return out, record


def test_the_feedforward_agents_tune_on_the_pid_gains_and_load(ff_study, tmp_path):
    out, record = ff_study
    assert record["agent"] == "ff-inverse-dynamics" and record["pruner"] is None
    assert record["objective"] == "whole" and record["objective_metric"] == "itae"
    assert record["best_value"] <= record["rule_value"]
    assert record["rule_params"] == rule_params("pid", 0.05)  # the PID's search and rule
    for r in _rows(out):  # no rungs: a simulated trial runs its episodes as one unit
        assert r["intermediate"] == "" and r["episodes"] in ("0", str(EPISODES)), r
    # trial 0 is the ff-inverse-dynamics agent itself, and the saved agent scores the value
    seeds = record["training_seeds"]
    records, _ = evaluate(
        [f"ff-inverse-dynamics-tuned={out}", "ff-inverse-dynamics"], [ENV_ID], seeds, progress=False
    )
    tuned = [r["itae"] for r in records if r["agent"] == "ff-inverse-dynamics-tuned"]
    rule = [r["itae"] for r in records if r["agent"] == "ff-inverse-dynamics"]
    assert float(np.mean(tuned)) == record["best_value"]
    assert float(np.mean(rule)) == record["rule_value"]
    assert [r["itae_track"] for r in records[:EPISODES]] == record["best_itae_track"]
    env = bauv_env.make(ENV_ID)
    a = make_agent("ff-inverse-dynamics-tuned", env, path=str(out))
    b = make_agent("ff-inverse-dynamics-tuned", env, path=str(out / "tuned.json"))
    assert type(a).__name__ == "InverseDynamicsFeedforwardAgent"
    obs = np.random.default_rng(1).normal(size=(8, env.observation_space.shape[0]))
    for _ in range(3):
        a1, _ = a.predict(obs, episode_start=np.zeros(8, bool))
        a2, _ = b.predict(obs, episode_start=np.zeros(8, bool))
        assert a1.tobytes() == a2.tobytes()
    with pytest.raises(ValueError, match="holds a tuned ff-inverse-dynamics agent.*ff-inverse"):
        make_agent("pid-tuned", env, path=str(out))
    # ff-disturbance: a one-trial study (the rule) is the ff-disturbance agent, bit for bit
    dout = tmp_path / "ffd"
    one = tune("ff-disturbance", ENV_ID, dout, budget=trial_cost(ENV_ID, 1), episodes=1)
    assert one["trials"] == 1 and one["best_trial"] == 0
    tuned = make_agent("ff-disturbance-tuned", env, path=str(dout))
    plain = make_agent("ff-disturbance", env)
    assert type(tuned) is type(plain)
    t1, _ = tuned.predict(obs, episode_start=np.ones(8, bool))
    t2, _ = plain.predict(obs, episode_start=np.ones(8, bool))
    assert t1.tobytes() == t2.tobytes()
    # compare --extra-agents takes it, by its absolute folder
    from agents.compare import _check_extra

    assert _check_extra([f"ff-disturbance-tuned={dout}"]) == [
        f"ff-disturbance-tuned={dout.resolve()}"
    ]
    # an env without the measured current is refused by name before any work
    with pytest.raises(ValueError, match="needs the measured current"):
        tune(
            "ff-disturbance",
            ENV_ID,
            tmp_path / "nocurrent",
            budget=COST,
            episodes=EPISODES,
            env_kwargs={"observe_current": False},
        )
    assert not (tmp_path / "nocurrent").exists()


def _config(params):
    return {
        "agent": "pid",
        "params": params,
        "env_id": ENV_ID,
        "env_kwargs": {},
        "seeds": training_seeds(0, 1),
        "scenario": None,
    }


def test_an_unstable_candidate_is_rejected_before_simulation(monkeypatch, tmp_path):
    import agents.evaluation

    def no_episodes(*args, **kwargs):
        raise AssertionError("a rejected candidate ran episodes")

    monkeypatch.setattr(agents.evaluation, "rollout_batch", no_episodes)
    params = {**rule_params("pid", 0.05), "omega_scale_y": 2.0, "tf_y": 1.5}
    got = trial_unit(_config(params))
    assert got["status"] == "rejected" and got["steps"] == 0
    assert got["reason"].startswith("channel y:"), got["reason"]
    assert "unstable" in got["reason"] or "margin" in got["reason"]
    monkeypatch.undo()
    # in a study: rejected candidates (pruned, with their reason) and candidates whose design
    # raises (failed) cost no steps and stop nothing; the rule (trial 0) runs and is the best
    rule = rule_params("pid", 0.05)
    design = tune_module.make_design

    def flaky(agent, params, dt):
        if params != rule and params["tf_x"] < 0.1:
            raise np.linalg.LinAlgError("a design that raises")
        return design(agent, params, dt)

    monkeypatch.setattr(tune_module, "make_design", flaky)
    monkeypatch.setattr(
        tune_module, "screen", lambda agent, d, dt: None if d["tf"][0] == 0.05 else "no margin"
    )
    record = tune(
        "pid", ENV_ID, tmp_path / "s", budget=2 * COST, episodes=EPISODES, batch=4, progress=False
    )
    assert record["best_trial"] == 0 and record["best_value"] == record["rule_value"]
    by = record["trials_by_status"]
    assert by["complete"] == 1 and by["rejected"] >= 1 and by["failed"] >= 1
    assert record["trials"] == 4 * 2 + 20  # max_trials: the study of rejections ends
    assert record["steps_used"] == COST
    rows = _trials(tmp_path / "s")
    assert ",PRUNED,rejected,,0,0,,no margin," in rows
    assert ",FAIL,failed,,0,0,,LinAlgError: a design that raises," in rows


def test_bad_inputs_are_refused_by_name_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"

    def cli(*flags):
        try:
            rc = main(["tune", "--out", str(out), "--workers", "1", "--quiet", *flags])
        except SystemExit as exit:  # argparse's own errors
            rc = exit.code
        return rc, capsys.readouterr().err

    for flags, said in (
        (["--agent", "pid", "--budget", "0"], "argument --budget: value must be >= 1, got 0"),
        (["--agent", "ppo", "--budget", "9"], "argument --agent: invalid choice: 'ppo'"),
        (["--agent", "pid", "--budget", "9", "--randomise", "nope"], "argument --randomise"),
        (["--agent", "pid", "--budget", "9", "--episodes", "0"], "argument --episodes"),
        (["--agent", "pid", "--budget", "9", "--seed", "-1"], "argument --seed"),
        (["--agent", "pid", "--budget", "9"], "error: budget 9 env steps is less than one"),
        (["--agent", "pid", "--budget", "9", "--objective", "rmse"], "argument --objective"),
        (["--agent", "pid", "--budget", "9", "--pruner", "hyperband"], "argument --pruner"),
        (["--agent", "pid", "--budget", "9", "--rungs", "0"], "argument --rungs"),
        (["--agent", "pid", "--budget", "9", "--prune-startup", "-1"], "--prune-startup"),
        (["--agent", "pid", "--budget", "9", "--episodes", "2", "--rungs", "2"], "error: rungs"),
        (["--agent", "pid", "--budget", "9", "--rungs", "3,2"], "error: rungs must be incr"),
    ):
        rc, err = cli(*flags)
        assert rc == 2 and said in err, (flags, err)
        assert not out.exists()
    with pytest.raises(ValueError, match="randomise protocol"):
        tune("pid", ENV_ID, out, budget=COST, randomise="robustness-v9", episodes=EPISODES)
    with pytest.raises(ValueError, match="agent"):
        tune("ppo", ENV_ID, out, budget=COST)
    with pytest.raises(ValueError, match="env id"):
        tune("pid", "BAUV-Nope-v0", out, budget=COST)
    assert not out.exists()
    out.mkdir()
    (out / "tuned.json").write_text("{}")
    rc, err = cli("--agent", "pid", "--env", ENV_ID, "--episodes", "2", "--budget", str(COST))
    assert rc == 2 and "holds a study (tuned.json)" in err and "--overwrite" in err
    assert sorted(p.name for p in out.iterdir()) == ["tuned.json"]
    # an evaluation checks a tuned agent's file before any episode
    with pytest.raises(ValueError, match=r"tuned\.json.*not a tuned agent's file"):
        evaluate_check(out)


def evaluate_check(folder):
    from agents.experiment import check_evaluation

    check_evaluation([ENV_ID], [f"pid-tuned={folder}"], [0], str(folder / "eval"))


def test_the_randomised_study_runs_the_protocols_training_distribution(monkeypatch, tmp_path):
    seen = {}
    real = tune_module.trial_unit

    def spy(config, unit_dir=None):
        seen.setdefault("scenario", config["scenario"])
        return real(config, unit_dir)

    monkeypatch.setattr(tune_module, "trial_unit", spy)  # the engine imports it by name
    record = tune(
        "pid",
        ENV_ID,
        tmp_path / "r",
        budget=trial_cost(ENV_ID, 1),
        episodes=1,
        randomise="robustness-v1",
        progress=False,
    )
    assert seen["scenario"] == "robustness-v1/train" == record["scenario"]
    assert record["trials"] == 1 and record["steps_used"] == trial_cost(ENV_ID, 1)
    assert record["rule_status"] != "complete" or math.isfinite(record["rule_value"])


def test_a_tuned_agent_is_scored_by_robustness(pid_study, ff_study, tmp_path):
    """robustness takes a tuned study like a trained policy, and keys its shards on the study's
    file (a new study in the same folder is a new unit)."""
    from agents.robustness import agent_files_sha256, robustness

    out, _ = pid_study
    ff, _ = ff_study
    spec = f"pid-tuned={out}"
    assert agent_files_sha256(spec) == hashlib.sha256((out / "tuned.json").read_bytes()).hexdigest()
    robustness(
        [spec, f"ff-inverse-dynamics-tuned={ff}"],
        "robustness-v1",
        ["BAUV-Lemniscate-v0"],
        tmp_path / "rob",
        sets=["sweep-sensing_delay"],
        workers=1,
        progress=False,
        plots=False,
    )
    records = json.loads((tmp_path / "rob" / "records.json").read_text())
    assert [r["agent"] for r in records] == ["pid-tuned"] * 15 + ["ff-inverse-dynamics-tuned"] * 15
    summary = json.loads((tmp_path / "rob" / "summary.json").read_text())
    assert summary["BAUV-Lemniscate-v0"]["sweep-sensing_delay"]["pid-tuned"]["factor"] == (
        "sensing_delay"
    )
