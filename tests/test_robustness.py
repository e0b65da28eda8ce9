"""``train.py robustness`` (issue #13 item 3): every agent on a protocol's cases, under common
random numbers, with its records, summary, curves, failure table and manifest.

A shard runs its cases at once on the vector env, one scenario per sub-env; its records must
be the single env's for each case (scenario and seed), bit for bit, or a protocol's score would
depend on how the cases were grouped. Two agents on one case must meet the same conditions.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import bauv_env
from agents import make_agent
from agents.cli import main
from agents.evaluation import rollout, score
from agents.robustness import RESULT_FILES, robustness
from agents.robustness_cases import (
    DIVERGED_RMSE,
    failure,
    protocol_cases,
    robustness_unit,
    run_shard,
    shard_bounds,
)
from bauv_env.protocol import load_protocol

PROTOCOL = "robustness-v1"
ENV_ID = "BAUV-Lemniscate-v0"
# A slice of cases whose sub-envs differ in every way a shard must keep apart: a sensing delay
# of 6 steps in the env's own current (none), beside draws of the out-of-distribution set (every
# group of factors, a Gauss-Markov current, a delay of their own).
MIXED_SETS = ["sweep-sensing_delay", "out-of-distribution", "sweep-current_speed"]
MIXED_SLICE = (12, 17)


def test_shards_cover_the_cases_evenly():
    assert shard_bounds(1105, 1024) == [(0, 552), (552, 1105)]
    assert shard_bounds(10, 4) == [(0, 3), (3, 7), (7, 10)]
    assert shard_bounds(5, 5) == [(0, 5)]
    for n, b in [(1, 1), (7, 2), (1105, 300)]:
        bounds = shard_bounds(n, b)
        assert bounds[0][0] == 0 and bounds[-1][1] == n
        assert all(stop - start <= b for start, stop in bounds)
        assert all(a[1] == c[0] for a, c in zip(bounds, bounds[1:], strict=False))


@pytest.mark.slow  # one shard of 5 cases and the 5 single-env episodes: ~8 s
def test_shard_records_equal_single_env_per_case():
    """The other agents act on batches bit for bit as on one env (test_batched_evaluation);
    what is new here is one scenario per sub-env in one vector env."""
    cases = protocol_cases(PROTOCOL, MIXED_SETS)
    start, stop = MIXED_SLICE
    assert [c.set for c in cases[start:stop]] == ["sweep-sensing_delay"] * 3 + [
        "out-of-distribution"
    ] * 2
    protocol = load_protocol(PROTOCOL)
    records = run_shard("pid", ENV_ID, PROTOCOL, MIXED_SETS, start, stop)
    assert len(records) == stop - start
    for case, record in zip(cases[start:stop], records, strict=True):
        env = bauv_env.make(ENV_ID, scenario=case.scenario)
        agent = make_agent("pid", bauv_env.make(ENV_ID))  # built on the nominal env
        want = score(rollout(env, agent, case.seed, agent_name="pid", env_id=ENV_ID))
        env.close()
        for key, value in want.items():
            got = record[key]
            if isinstance(value, float) and not np.isfinite(value):
                assert got is None, key  # JSON-safe: NaN and inf become None
            else:
                assert repr(got) == repr(value), (key, case.index)
        assert (record["set"], record["index"], record["seed"]) == (
            case.set,
            case.index,
            case.seed,
        )
        assert record["scenario"] == protocol.draw(case).to_dict()
        assert record["failure"] == failure(record)
    assert records[0]["scenario"] == {"sensing_delay": 6}
    assert records[3]["scenario"]["current"] == "gauss-markov"


def test_agents_meet_the_same_conditions_on_a_case():
    """Common random numbers: the drawn scenario, the current's realisation and the start are
    the case's, whoever drives; the agents' records differ only in what they did."""
    cases = protocol_cases(PROTOCOL, ["in-distribution"])
    env = bauv_env.make(ENV_ID, scenario=cases[3].scenario)
    trajs = {
        name: rollout(env, make_agent(name, env), cases[3].seed, agent_name=name, max_steps=200)
        for name in ("pid", "hinf")
    }
    env.close()
    a, b = trajs["pid"], trajs["hinf"]
    np.testing.assert_array_equal(a.current, b.current)
    np.testing.assert_array_equal(a.reference, b.reference)
    np.testing.assert_array_equal(a.position[0], b.position[0])
    assert not np.array_equal(a.position, b.position)  # they did drive differently
    draw = load_protocol(PROTOCOL).draw(cases[3])
    assert draw.current_speed > 0 and draw.position_noise > 0  # a case where it matters
    # the sensor noise: drawn at the reset from the case's seed, whatever the agent does after
    a_env, b_env = (bauv_env.make(ENV_ID, scenario=cases[3].scenario) for _ in range(2))
    a_env.reset(seed=cases[3].seed)
    b_env.reset(seed=cases[3].seed)
    rng = np.random.default_rng(0)
    for _ in range(100):
        a_env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        b_env.step(np.zeros(4, dtype=np.float32))
    noise_a, noise_b = a_env.unwrapped._noise, b_env.unwrapped._noise
    assert np.abs(noise_a).max() > 0
    np.testing.assert_array_equal(noise_a, noise_b)


def test_failure_classes():
    assert failure({"terminated": True, "rmse_track": 0.1}) == "terminated"
    assert failure({"terminated": False, "rmse_track": DIVERGED_RMSE * 1.01}) == "diverged"
    assert failure({"terminated": False, "rmse_track": None}) == "diverged"
    assert failure({"terminated": False, "rmse_track": 0.05}) is None


def test_unit_refuses_a_changed_protocol(tmp_path):
    config = {
        "agent": "pid",
        "env_id": ENV_ID,
        "protocol": PROTOCOL,
        "protocol_sha256": "0" * 64,
        "sets": ["sweep-sensing_delay"],
        "start": 0,
        "stop": 1,
    }
    with pytest.raises(ValueError, match="SHA-256"):
        robustness_unit(config, tmp_path)


@pytest.mark.slow  # 2 agents x 96 cases on vector envs, in-process: ~20 s
def test_robustness_writes_every_file(tmp_path):
    out = tmp_path / "rob"
    sets = ["sweep-sensing_delay", "out-of-distribution-start", "sweep-caudal_efficiency"]
    n = 15 + 60 + 21
    text = robustness(
        ["pid", "hinf"],
        PROTOCOL,
        [ENV_ID],
        out,
        sets=sets,
        workers=1,
        progress=False,
        batch_size=50,  # two shards per agent: a shard boundary inside a set
    )
    for f in (*RESULT_FILES, "failures.md", "degradation.png"):
        assert (out / f).is_file(), f
    assert (out / "degradation" / "sensing_delay.png").is_file()
    assert (out / "degradation" / "caudal_efficiency.png").is_file()
    records = json.loads((out / "records.json").read_text())
    assert len(records) == 2 * n
    assert [r["agent"] for r in records] == ["pid"] * n + ["hinf"] * n
    # the protocol's cases in order, with their case data
    cases = protocol_cases(PROTOCOL, sets)
    assert [(r["set"], r["index"], r["seed"]) for r in records[:n]] == [
        (c.set, c.index, c.seed) for c in cases
    ]
    # a dead caudal fin cannot track the figure-eight: it fails for both agents
    dead = [r for r in records if r["factor"] == "caudal_efficiency" and r["value"] == 0.0]
    assert len(dead) == 6 and all(r["failure"] for r in dead)
    nominal = [r for r in records if r["factor"] == "sensing_delay" and r["value"] == 0]
    assert not any(r["failure"] for r in nominal)
    # summary: a distribution set's intervals hold their mean, the paired comparison with the
    # reference is there; a sweep's points are its values' means, least and largest
    summary = json.loads((out / "summary.json").read_text())[ENV_ID]
    entry = summary["out-of-distribution-start"]["hinf"]
    hinf = [r for r in records[n:] if r["set"] == "out-of-distribution-start"]
    ran = [r for r in hinf if r["failure"] != "terminated"]  # a terminated one stops early
    itae = entry["itae"]
    assert itae["low"] <= itae["mean"] <= itae["high"] and itae["n"] == len(ran)
    assert entry["terminated"] == 60 - len(ran) and entry["episodes"] == 60
    assert np.isclose(itae["mean"], np.mean([r["itae"] for r in ran]), rtol=1e-12)
    paired = entry["vs_reference_itae_track"]
    assert paired["reference"] == "pid" and paired["n"] <= 60
    assert "vs_reference_itae_track" not in summary["out-of-distribution-start"]["pid"]
    points = summary["sweep-sensing_delay"]["hinf"]["points"]
    assert [p["value"] for p in points] == [0, 1, 2, 4, 6]
    at_4 = [
        r["rmse_track"] for r in records[n:] if r["factor"] == "sensing_delay" and r["value"] == 4
    ]
    assert points[3]["rmse_track"] == {"mean": np.mean(at_4), "min": min(at_4), "max": max(at_4)}
    failures = (out / "failures.md").read_text()
    rows = [r for r in records if r["agent"] == "pid" and r["set"] == "sweep-caudal_efficiency"]
    t = sum(r["failure"] == "terminated" for r in rows)
    d = sum(r["failure"] == "diverged" for r in rows)
    assert t + d >= 3  # the dead fin's three seeds at least
    assert f"| sweep-caudal_efficiency | {t} t / {d} d of 21 |" in failures
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["protocol"] == PROTOCOL
    assert manifest["config"]["protocol_version"] == 1
    assert len(manifest["config"]["protocol_sha256"]) == 64
    assert manifest["config"]["seeds"]["sweep-sensing_delay"] == [3017000, 3017001, 3017002]
    assert "numpy" in manifest["versions"] and manifest["episodes"] == 2 * n
    assert "sensing_delay" in text and "caudal_efficiency" in text
    # a finished run is not replaced without --overwrite
    with pytest.raises(ValueError, match="overwrite"):
        robustness(["pid"], PROTOCOL, [ENV_ID], out, sets=sets, workers=1, progress=False)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--protocol", "robustness-v9"], "--protocol"),
        (["--sets", "sweep-nothing"], "sweep-nothing"),
        (["--metric", "settling_time_x"], "metric"),
        (["--agents", "pid", "hinf", "--reference", "ppo"], "reference"),
        (["--agents", "pid", "pid"], "distinct"),
        (["--agents", "nobody"], "nobody"),
        (["--workers", "0"], "workers"),
        (["--batch-size", "0"], "batch"),
    ],
)
def test_bad_input_is_refused_by_name(tmp_path, capsys, argv, message):
    out = tmp_path / "r"
    try:
        status = main(["robustness", "--out", str(out), "--quiet", "--workers", "1", *argv])
    except SystemExit as exit_:  # argparse's own refusal of a flag's value
        status = exit_.code
    assert status == 2
    assert message in capsys.readouterr().err
    assert not out.exists()  # refused before any work
