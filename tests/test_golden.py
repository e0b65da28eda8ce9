"""Behaviour is kept: today's outputs against the golden ones, bit for bit.

``tests/golden/golden.json`` was written by ``tests/golden/record.py`` on the commit it names
(``recorded_on``): the constrained fins of issue #12 and the figure-eight at 0.125 rad/s. Each
part here recomputes one part of that file with the same recorder and must give the same bits:
every classical agent's metrics on every registered env id (seeds 0 and 1), the trajectory
hashes of the single and the vector env for each actuator mode, and the policy of a short
seeded PPO run. A deliberate change of behaviour re-records the file, in a commit that says why.

``tests/golden/golden_36c74fd.json`` is the recording before issue #12: its fins are kept as
``"fins-linear"`` and ``"fins-linear-resolved"``, which with omega = 0.15 must still reproduce
their trajectories (and ``tests/test_feedforward_agents.py`` the feedforward agent's metrics).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).with_name("golden")))
import record  # noqa: E402

GOLDEN = json.loads(record.GOLDEN.read_text())
PREVIOUS = json.loads(record.PREVIOUS.read_text())


@pytest.mark.slow  # 50 episodes: ~30 s
def test_classical_agents_score_as_recorded():
    got = record.classical_metrics()
    want = GOLDEN["classical_metrics"]
    assert [(r["agent"], r["env_id"], r["seed"]) for r in got] == [
        (r["agent"], r["env_id"], r["seed"]) for r in want
    ]
    for g, w in zip(got, want, strict=True):
        assert 0.0 <= g["saturation"] <= 1.0
        # repr compares floats bit for bit and NaN equal to NaN (a step metric the zero
        # agent never reaches is NaN)
        assert {k: repr(v) for k, v in g.items()} == {k: repr(v) for k, v in w.items()}, (
            w["agent"],
            w["env_id"],
            w["seed"],
        )


@pytest.mark.parametrize("actuator", record.ACTUATORS)
def test_single_env_trajectory_as_recorded(actuator):
    assert record.single_env_hash(actuator) == GOLDEN["single_env"][actuator]


@pytest.mark.parametrize("actuator", record.ACTUATORS)
def test_vector_env_trajectory_as_recorded(actuator):
    assert record.vector_env_hash(actuator) == GOLDEN["vector_env"][actuator]


@pytest.mark.slow  # one training subprocess: ~10 s
def test_ppo_policy_as_recorded():
    assert record.ppo_policy_hash() == GOLDEN["ppo_policy"]


@pytest.mark.parametrize(("actuator", "recorded_as"), list(record.PREVIOUS_MODES.items()))
def test_previous_fins_reproduce_their_recording(actuator, recorded_as):
    kwargs = record.PREVIOUS_KWARGS
    assert record.single_env_hash(actuator, **kwargs) == PREVIOUS["single_env"][recorded_as]
    assert record.vector_env_hash(actuator, **kwargs) == PREVIOUS["vector_env"][recorded_as]
