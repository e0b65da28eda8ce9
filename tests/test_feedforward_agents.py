"""The two feedforward agents: the paper's disturbance feedforward and the project's computed force.

* ``ff-disturbance`` (the paper's §3.3: PID + C_ff = -G_d/G_p of the measured current). The
  paper says its set-point response is the PID's ("the two designs have identical performance
  for set-point tracking"); here that is checked on BAUV-Step-v0 bit for bit, and in a current it
  must differ from the PID and compensate the current.
* ``ff-inverse-dynamics`` (PID + the hull's inverse dynamics at the reference) is the agent that
  was called ``feedforward``: same metrics as the golden file's ``feedforward`` records, and
  ``feedforward`` is now its alias.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import bauv_env
from agents import ALIASES, agent_spec, make_agent
from agents.classical import (
    DisturbanceFeedforwardAgent,
    FeedforwardAgent,
    InverseDynamicsFeedforwardAgent,
    PIDAgent,
)
from agents.evaluation import evaluate, rollout, score
from bauv_env.params import HullParams
from controllers.feedforward import disturbance_feedforward

sys.path.insert(0, str(Path(__file__).with_name("golden")))
import record  # noqa: E402

STEP = "BAUV-Step-v0"


def _hold(t):
    """Station keeping at the origin: the set point the vehicle starts on."""
    z = np.zeros(3)
    return z, z.copy(), z.copy()


def _run(name, env_id=STEP, **env_kwargs):
    env = bauv_env.make(env_id, **env_kwargs)
    return rollout(env, make_agent(name, env), seed=0, agent_name=name, env_id=env_id)


def test_set_point_response_is_the_pids_bit_for_bit():
    """The paper's claim (§4, Figs. 16-17), now a test: with no disturbance the paper's
    feedforward + feedback is the PID, on every recorded array and every metric."""
    pid, ff = _run("pid"), _run("ff-disturbance")
    for key, value in pid.arrays().items():
        np.testing.assert_array_equal(getattr(ff, key), value, err_msg=key)
    # repr: bit for bit, NaN equal to NaN
    want = {k: repr(v) for k, v in score(pid).items() if k != "agent"}
    assert {k: repr(v) for k, v in score(ff).items() if k != "agent"} == want
    assert np.isfinite(score(pid)["step_rise_time"])  # a real step response was compared


def test_in_a_current_it_is_the_pid_plus_c_ff():
    """At the first step of station keeping in a constant current the PID's error is 0, so
    the agent's whole force is C_ff: -|Y_v| v_c in sway (the paper's static -d; docs/model.md
    §8.5: tau_ff = Y_v v_c), nothing in yaw, and the PID alone commands nothing."""
    env = bauv_env.make(STEP, current="constant", trajectory=_hold)
    obs, _ = env.reset(seed=0)
    pid, ff = make_agent("pid", env), make_agent("ff-disturbance", env)
    get = env.unwrapped.layout.get
    current = get(obs, "current_body")
    assert abs(current[1]) > 0.1  # a cross-flow
    np.testing.assert_array_equal(pid.force(obs), np.zeros(4))
    tau = ff.force(obs)
    np.testing.assert_array_equal(
        tau, disturbance_feedforward(HullParams(), get(obs, "velocity_rel"), current)
    )
    assert tau[1] == pytest.approx(-32.05 * current[1], rel=1e-3)
    assert tau[3] == 0.0


def test_in_a_current_it_differs_from_the_pid_and_compensates():
    """The paper's benefit of C_ff is disturbance rejection. On the step in a constant
    current the response is no longer the PID's and its error integrals are smaller; holding
    station in the current, the PID drifts until its integral catches up, the feedforward
    cancels the current (exactly with ideal actuators, up to the fin lag with the fins)."""
    pid, ff = _run("pid", current="constant"), _run("ff-disturbance", current="constant")
    assert not np.array_equal(pid.position, ff.position)
    s_pid, s_ff = score(pid), score(ff)
    for key in ("ise", "iae", "itae"):
        assert s_ff[key] < s_pid[key], key

    def peak(name, actuator):
        traj = _run(name, current="constant", trajectory=_hold, actuator=actuator)
        return float(np.max(np.linalg.norm(traj.error, axis=1)))

    pid_fins = peak("pid", "fins")
    assert pid_fins > 5e-3  # the PID alone is pushed off station
    assert peak("ff-disturbance", "fins") < 0.25 * pid_fins  # measured 2.1 mm against 12.5 mm
    assert peak("ff-disturbance", "ideal") < 1e-6 < 5e-3 < peak("pid", "ideal")


@pytest.mark.parametrize("name", ["ff-disturbance", "ff-inverse-dynamics", "feedforward"])
def test_feedforward_agents_need_the_measured_current(name):
    with pytest.raises(ValueError, match="observe_current=True"):
        make_agent(name, bauv_env.make("BAUV-Lemniscate-v0", observe_current=False))


def test_the_names_say_what_the_agents_are():
    env = bauv_env.make("BAUV-LemniscateCurrent-v0")
    assert type(make_agent("ff-disturbance", env)) is DisturbanceFeedforwardAgent
    assert type(make_agent("ff-inverse-dynamics", env)) is InverseDynamicsFeedforwardAgent
    # the alias: the same builder, the same class, and it says so
    assert ALIASES == {"feedforward": "ff-inverse-dynamics"}
    assert agent_spec("feedforward").builder == agent_spec("ff-inverse-dynamics").builder
    assert "alias of ff-inverse-dynamics" in agent_spec("feedforward").description
    assert type(make_agent("feedforward", env)) is InverseDynamicsFeedforwardAgent
    assert FeedforwardAgent is InverseDynamicsFeedforwardAgent  # the old class name imports
    assert issubclass(DisturbanceFeedforwardAgent, PIDAgent)
    assert "paper" in agent_spec("ff-disturbance").description
    assert "project" in agent_spec("ff-inverse-dynamics").description


@pytest.mark.slow  # 10 episodes: ~12 s
def test_inverse_dynamics_agent_is_the_old_feedforward():
    """Every ``feedforward`` record of the recording before issue #12 (every env id, seeds 0
    and 1), bit for bit, from ``ff-inverse-dynamics`` on that recording's fins and tasks."""
    golden = json.loads(record.PREVIOUS.read_text())
    want = [r for r in golden["classical_metrics"] if r["agent"] == "feedforward"]
    assert len(want) == len(record.GOLDEN_ENV_IDS) * len(record.SEEDS)
    got, _ = evaluate(
        ["ff-inverse-dynamics"],
        list(record.GOLDEN_ENV_IDS),
        list(record.SEEDS),
        env_kwargs={"actuator": "fins-linear", **record.PREVIOUS_KWARGS},
        progress=False,
    )
    renamed = {"saturation": "command_saturation"}  # as tests/test_golden.py (issue #11)
    for g, w in zip(got, want, strict=True):
        assert g["agent"] == "ff-inverse-dynamics"
        expect = {renamed.get(k, k): repr(v) for k, v in w.items() if k != "agent"}
        # float() as the recorder does: repr of a double round-trips every bit
        actual = {
            k: repr(float(v) if isinstance(v, float) else v) for k, v in g.items() if k in expect
        }
        assert actual == expect, (w["env_id"], w["seed"])
