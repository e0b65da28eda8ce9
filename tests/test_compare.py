"""``train.py compare`` over several training seeds (issue #14 item 3): the scores as (training
seeds x evaluation seeds), their interval estimates and the probability of improvement, and the
report; the end-to-end run with a toy budget is expensive (BAUV_EXPENSIVE=1)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import trim_mean

from agents.cli import main
from agents.compare import score_matrix, statistics

ENV = "BAUV-Lemniscate-v0"
SEEDS = [0, 1, 2, 3]


def _records():
    """PPO on 3 training seeds, better than the PID on every evaluation seed but the last;
    a missing tracking-phase value for the PID on seed 3 (an episode that ended before it)."""
    records = []
    for s in SEEDS:
        pid = 100.0 + 10 * s
        records.append(
            {
                "agent": "pid",
                "env_id": ENV,
                "seed": s,
                "train_seed": None,
                "itae": pid,
                "itae_track": None if s == 3 else pid / 4,
            }
        )
        for k in (0, 1, 2):
            ppo = pid - 20 + k if s < 3 else pid + 5 + k
            records.append(
                {
                    "agent": "ppo",
                    "env_id": ENV,
                    "seed": s,
                    "train_seed": k,
                    "itae": ppo,
                    "itae_track": ppo / 4,
                }
            )
    return records


def test_score_matrix_is_training_seeds_by_evaluation_seeds():
    records = _records()
    ppo = score_matrix(records, "ppo", ENV, "itae", SEEDS)
    assert ppo.shape == (3, 4)
    np.testing.assert_array_equal(ppo[:, 0], [80.0, 81.0, 82.0])  # training seeds in order
    np.testing.assert_array_equal(ppo[2], [82.0, 92.0, 102.0, 137.0])
    pid = score_matrix(records, "pid", ENV, "itae_track", SEEDS)
    assert pid.shape == (1, 4) and np.isnan(pid[0, 3])
    # evaluation seeds in the order asked, whatever the records' order
    np.testing.assert_array_equal(
        score_matrix(records[::-1], "ppo", ENV, "itae", SEEDS[::-1])[0], [135.0, 100.0, 90.0, 80.0]
    )


def test_statistics_iqm_probability_and_missing():
    records = _records()
    stats = statistics(records, ["pid", "ppo"], [ENV], SEEDS, reps=200)
    ppo = stats["itae"][ENV]["ppo"]
    want = trim_mean(score_matrix(records, "ppo", ENV, "itae", SEEDS).ravel(), 0.25)
    assert ppo["iqm"] == pytest.approx(want, rel=1e-12) and ppo["runs"] == 3
    lo, hi = ppo["iqm_interval"]
    assert lo <= ppo["iqm"] <= hi
    assert stats["itae"][ENV]["pid"]["runs"] == 1
    # PPO is better on 3 of 4 evaluation seeds for every run pair: P = 3/4
    poi = stats["itae"][ENV]["ppo_improves_on"]["pid"]
    assert poi["p"] == pytest.approx(0.75)
    assert poi["interval"][0] <= 0.75 <= poi["interval"][1]
    # the PID's missing tracking-phase value: no interval for it, none against it
    assert stats["itae_track"][ENV]["pid"] == {"missing": 1, "runs": 1}
    assert "pid" not in stats["itae_track"][ENV].get("ppo_improves_on", {})
    assert stats == statistics(
        records, ["pid", "ppo"], [ENV], SEEDS, reps=200
    )  # seeded: reproducible


def test_statistics_give_each_learned_agent_its_probability_of_improvement():
    """Two learned agents (PPO and a residual): each gets P(improves) on every other agent;
    the residual here is PPO's scores minus 10 (more than PPO's spread over runs, 2, and its
    lead over the PID on the last seed, 7), so it improves on PPO and the PID on every pair."""
    records = _records()
    records += [
        {**r, "agent": "residual-ppo", "itae": r["itae"] - 10, "itae_track": r["itae_track"] - 10}
        for r in _records()
        if r["agent"] == "ppo"
    ]
    agents = ["pid", "ppo", "residual-ppo"]
    stats = statistics(records, agents, [ENV], SEEDS, learned=agents[1:], reps=200)
    cell = stats["itae"][ENV]
    assert cell["residual-ppo_improves_on"]["ppo"]["p"] == pytest.approx(1.0)
    assert cell["ppo_improves_on"]["residual-ppo"]["p"] == pytest.approx(0.0)
    assert cell["residual-ppo_improves_on"]["pid"]["p"] == pytest.approx(1.0)
    assert (
        "residual-ppo_improves_on"
        not in statistics(records, agents, [ENV], SEEDS, reps=200)["itae"][ENV]
    )


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--train-seeds", "0", "0"], "distinct"),
        (["--train-seeds", "-1"], "--train-seeds"),
        (["--workers", "0"], "--workers"),
        (["--resume", "--overwrite"], "not allowed with"),
        (["--extra-agents", "pid"], "scored already"),
        (["--extra-agents", "feedforward=x"], "scored already"),  # an alias is the same agent
        (["--extra-agents", "pid-tuned=/nonexistent"], "/nonexistent"),
        (["--residual", "ppo"], "--residual"),
        (["--residual-timesteps", "0"], "--residual-timesteps"),
        (["--residual-timesteps", "1000"], "give residual (--residual BASE)"),
    ],
)
def test_bad_input_is_refused_before_any_work(tmp_path, capsys, argv, message):
    out = tmp_path / "c"
    try:
        status = main(["compare", "--out", str(out), "--quiet", *argv])
    except SystemExit as exit_:
        status = exit_.code
    assert status == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_previous_comparison_is_kept_without_resume_or_overwrite(tmp_path, capsys):
    out = tmp_path / "c"
    (out / "units").mkdir(parents=True)
    assert main(["compare", "--out", str(out), "--quiet", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "--overwrite" in err


@pytest.mark.expensive
def test_compare_end_to_end(tmp_path):
    """Two training seeds with a toy budget, in-process, then on 2 Ray workers: the same
    records (the engine does not change a result)."""
    from agents.compare import COMPARE_ENV_IDS, compare

    kw = {
        "total_timesteps": 4096,
        "seeds": [0],
        "train_seeds": [0, 1],
        "progress": False,
        "residual": "ff-inverse-dynamics",
        "residual_timesteps": 2048,
    }
    text = compare(tmp_path / "one", workers=1, **kw)
    out = tmp_path / "one"
    assert (out / "report.md").read_text() == text
    for f in ("intervals.png", "learning_curve.png", "statistics.json", "records.csv"):
        assert (out / f).stat().st_size > 0, f
    for s in (0, 1):
        assert (out / f"ppo-seed{s}" / "policy.json").is_file()
        assert (out / f"residual-seed{s}" / "policy.json").is_file()
    records = json.loads((out / "records.json").read_text())
    for learned in ("ppo", "residual-ppo"):
        assert {r["train_seed"] for r in records if r["agent"] == learned} == {0, 1}
    assert len(records) == (4 + 2 + 2) * len(COMPARE_ENV_IDS)
    assert "2 training seeds" in text and "P(ppo better)" in text
    assert "P(residual-ppo better)" in text and "## The residual on ff-inverse-dynamics" in text
    stats = json.loads((out / "statistics.json").read_text())
    assert "ff-inverse-dynamics" in stats["itae_track"][ENV]["residual-ppo_improves_on"]
    compare(tmp_path / "ray", workers=2, **kw)
    again = json.loads((tmp_path / "ray" / "records.json").read_text())
    assert again == records
