"""The agent protocol and registry, the classical agents on every env, and the one evaluation.

The agents under test are read from the registry (``agents.registry``): a newly registered
agent is tested here without editing this file.
"""

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import bauv_env
from agents import agent_names, agent_spec, make_agent, register_agent
from agents.evaluation import evaluate, rollout, score
from agents.registry import scored_agents

IDS = list(bauv_env.ENV_IDS)
# Whole episodes of every classical agent: every id without a current, and the current variants
# of the figure-eight and the helix (those of the mix and the lawnmower add the same current to
# shapes already run here, at 5 episodes of up to 2 011 steps each).
STABILITY_IDS = [
    i
    for i in IDS
    if bauv_env.ENV_IDS[i]["current"] == "none"
    or bauv_env.ENV_IDS[i]["trajectory"] in ("lemniscate", "helix")
]
# every agent built from the env alone (no trained files): the classical ones and the
# references, each once (an alias such as "feedforward" is the agent it names: not run twice)
WITHOUT_PATH = [
    n
    for n in agent_names()
    if not agent_spec(n).needs_path and n in scored_agents(agent_spec(n).kind)
]
CLASSICAL = list(scored_agents("classical"))
ROOT = Path(__file__).resolve().parents[1]


def test_unknown_agent_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"did you mean 'pid'") as err:
        make_agent("pdi", gym.make("BAUV-Lemniscate-v0"))
    for name in agent_names():
        assert name in str(err.value)
    # the README's agents, and the old name "feedforward" (an alias)
    names = {"pid", "hinf", "ff-disturbance", "ff-inverse-dynamics", "feedforward", "zero", "ppo"}
    assert names <= set(agent_names())
    assert set(CLASSICAL) == {"pid", "hinf", "ff-disturbance", "ff-inverse-dynamics"}


def test_compare_scores_each_classical_agent_once():
    """Both feedforwards are scored; the alias "feedforward" (the same builder as
    ff-inverse-dynamics) is not scored a second time."""
    assert "feedforward" in agent_names(kind="classical")
    assert scored_agents("classical") == ("pid", "hinf", "ff-disturbance", "ff-inverse-dynamics")
    builders = [agent_spec(n).builder for n in scored_agents("classical")]
    assert len(set(builders)) == len(builders)


@pytest.mark.parametrize("name", WITHOUT_PATH)
def test_protocol_and_actions_in_the_action_space(name):
    env = gym.make("BAUV-LemniscateCurrent-v0")
    agent = make_agent(name, env)
    obs, _ = env.reset(seed=0)
    agent.reset()
    for _ in range(300):
        action, state = agent.predict(obs, state=None, episode_start=None, deterministic=True)
        assert state is None
        assert env.action_space.contains(action), action
        obs, _, term, trunc, _ = env.step(action)
        assert not term
    # a batch of one, as a VecEnv hands it
    action, _ = agent.predict(obs[None], episode_start=np.array([True]))
    assert action.shape == (1, 4)


def test_agent_rejects_a_foreign_observation():
    agent = make_agent("pid", gym.make("BAUV-Lemniscate-v0"))
    with pytest.raises(ValueError, match="layout"):
        agent.predict(np.zeros(7))


@pytest.mark.slow
@pytest.mark.parametrize("env_id", STABILITY_IDS)
@pytest.mark.parametrize("name", CLASSICAL)
def test_classical_agents_are_stable_on_every_env(env_id, name):
    env = bauv_env.make(env_id)
    traj = rollout(env, make_agent(name, env), seed=0, env_id=env_id)
    assert not traj.terminated
    assert len(traj.t) == env.spec.max_episode_steps + 1
    error = np.linalg.norm(traj.error, axis=1)
    n = len(error)
    # bounded, and converged: the second half tracks to well under the start-up lag
    assert error.max() < 2.5
    assert np.sqrt(np.mean(error[n // 2 :] ** 2)) < 0.4


@pytest.mark.slow
def test_pid_tracks_the_lemniscate():
    env = bauv_env.make("BAUV-Lemniscate-v0")
    record = score(rollout(env, make_agent("pid", env), seed=0, env_id="BAUV-Lemniscate-v0"))
    # From rest the catch-up dominates the whole run (measured RMSE 0.544 m); once caught up
    # it tracks to centimetres (measured 0.044 m from 30 s on).
    assert record["rmse"] < 0.6
    assert record["rmse_track"] < 0.1


@pytest.mark.slow
def test_inverse_dynamics_feedforward_beats_pid_in_a_current():
    """With the current measured, the project's inverse-dynamics feedforward plus PID has a
    lower ISE than PID alone on every one of 5 seeds (docs/model.md §8.5). The gain is the
    reference's computed force (it beats the PID without a current too); the paper's
    disturbance feedforward alone (ff-disturbance) is within 1 % of the PID here, where the
    PID's integral already follows the slowly varying current: its benefit is the rejection of
    a current the vehicle meets at rest (tests/test_feedforward_agents.py)."""
    records, _ = evaluate(
        ["pid", "ff-inverse-dynamics"], ["BAUV-LemniscateCurrent-v0"], range(5), progress=False
    )
    ise = {(r["agent"], r["seed"]): r["ise"] for r in records}
    for seed in range(5):
        assert ise["ff-inverse-dynamics", seed] < ise["pid", seed]


def test_same_seeds_same_metrics():
    kwargs = {"env_kwargs": None, "progress": False}
    a, _ = evaluate(["pid", "zero"], ["BAUV-HelixCurrent-v0"], [3, 4], **kwargs)
    b, _ = evaluate(["pid", "zero"], ["BAUV-HelixCurrent-v0"], [3, 4], **kwargs)
    assert a == b
    assert a[0]["ise"] != a[1]["ise"]  # the seeds draw different currents


def test_common_random_numbers_across_agents():
    """For a seed, every agent meets the same current and start."""
    env = bauv_env.make("BAUV-LemniscateCurrent-v0")
    t1 = rollout(env, make_agent("pid", env), seed=5, max_steps=200)
    t2 = rollout(env, make_agent("zero", env), seed=5, max_steps=200)
    np.testing.assert_array_equal(t1.current, t2.current)
    np.testing.assert_array_equal(t1.position[0], t2.position[0])


def test_record_has_the_documented_keys():
    env = bauv_env.make("BAUV-Step-v0")
    record = score(rollout(env, make_agent("pid", env), seed=0, env_id="BAUV-Step-v0"))
    keys = {
        "agent",
        "env_id",
        "seed",
        "ise",
        "iae",
        "itae",
        "ise_10s",
        "iae_10s",
        "itae_10s",
        "rmse",
        "max_error",
        "effort",
        "saturation",
    }
    assert keys <= set(record)
    for k in ("rise_time", "settling_time", "overshoot", "steady_state_error"):
        assert f"step_{k}" in record
    # a 1 m sway step from rest cannot rise faster than the minimum-time move (50 N on the
    # 555.62 kg sway channel, docs/model.md §8.1)
    assert record["step_rise_time"] > 2.0
    assert record["step_settling_time"] >= record["step_rise_time"]


def test_sb3_evaluate_policy_scores_a_classical_agent():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(bauv_env.make("BAUV-Step-v0"))
    agent = make_agent("pid", env)
    mean, std = evaluate_policy(agent, env, n_eval_episodes=1, deterministic=True)
    assert np.isfinite(mean) and mean > 0


def test_cli_evaluate_writes_the_report(tmp_path):
    out = tmp_path / "eval"
    cmd = [
        sys.executable,
        "train.py",
        "evaluate",
        "--env",
        "BAUV-Step-v0",
        "--agents",
        "pid",
        "zero",
        "--seeds",
        "0",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    records = json.loads((out / "metrics.json").read_text())
    assert len(records) == 4 and {r["agent"] for r in records} == {"pid", "zero"}
    assert "step_rise_time" in records[0]
    assert (out / "metrics.csv").read_text().startswith("agent,env_id,seed")
    summary = (out / "summary.md").read_text()
    assert "BAUV-Step-v0" in summary and "| pid |" in summary
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["seeds"] == [0, 1] and "numpy" in manifest["versions"]
    for png in ("path", "error", "forces", "metrics"):
        png = f"{png}_BAUV-Step-v0.png"
        assert (out / png).stat().st_size > 1000


def test_cli_rejects_an_unknown_agent(tmp_path):
    cmd = [
        sys.executable,
        "train.py",
        "evaluate",
        "--agents",
        "lqr",
        "--seeds",
        "0",
        "--out",
        str(tmp_path),
        "--quiet",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "agent must be one of" in proc.stderr and "Traceback" not in proc.stderr


def _imports(package):
    """Top-level module names that the files of ``package`` import."""
    names = set()
    for path in (ROOT / package).glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def test_dependency_direction():
    """bauv_env imports neither controllers nor agents; controllers imports no gymnasium and
    no agents; torch and stable-baselines3 only in the PPO side of agents (the agent, its
    files, its training envs, training and the comparison)."""
    assert not _imports("bauv_env") & {"controllers", "agents", "torch", "stable_baselines3"}
    assert not _imports("controllers") & {"gymnasium", "agents", "torch", "stable_baselines3"}
    heavy = {"torch", "stable_baselines3"}
    ppo_side = {
        "ppo",
        "checkpoints",
        "policy_files",
        "train_env",
        "training",
        "compare",
        "train_checks",
    }
    for path in (ROOT / "agents").rglob("*.py"):
        if path.stem not in ppo_side:
            tree = ast.parse(path.read_text())
            top = {
                a.name.split(".")[0]
                for n in tree.body
                if isinstance(n, ast.Import)
                for a in n.names
            }
            top |= {
                n.module.split(".")[0]
                for n in tree.body
                if isinstance(n, ast.ImportFrom) and n.module and n.level == 0
            }
            assert not top & heavy, path.name


def test_importing_agents_loads_no_numpy_and_classical_agents_no_torch():
    """`import agents` and the command line's module load no numpy (the CLI sets the BLAS
    thread variables before numpy loads); building and scoring a classical agent loads no
    torch or stable-baselines3 (the PPO agent's module is imported when it is built)."""
    code = (
        "import sys\n"
        "import agents, agents.cli\n"
        "assert 'numpy' not in sys.modules, 'numpy'\n"
        "import bauv_env\n"
        "from agents.experiment import run_evaluate\n"
        "env = bauv_env.make('BAUV-Step-v0')\n"
        "agents.make_agent('pid', env).predict(env.reset(seed=0)[0])\n"
        "heavy = {'torch', 'stable_baselines3'} & set(sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr


def test_registry_entries_and_a_registered_agent(monkeypatch):
    from agents import registry

    for name in agent_names():
        spec = agent_spec(name)
        assert spec.name == name and spec.kind in registry.KINDS and spec.description
    assert agent_spec("ppo").usage == "ppo=PATH" and agent_spec("pid").usage == "pid"
    with pytest.raises(ValueError, match="kind must be one of"):
        register_agent("mine", lambda env: None, kind="fancy")
    # a new agent is one register_agent call away from make_agent (and the tests above)
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))

    @register_agent("hold", kind="reference", description="holds the zero action")
    class Hold:
        def __init__(self, env):
            self.action_space = env.action_space

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(self.action_space.shape, np.float32), state

        def reset(self):
            pass

    assert agent_names(kind="reference")[-1] == "hold"
    assert isinstance(make_agent("hold", gym.make("BAUV-Step-v0")), Hold)
    assert "hold" not in agent_names(kind="classical")


def test_cli_help_lists_the_registered_agents():
    from agents.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices["evaluate"]
    # argparse wraps the help at spaces and hyphens: compare it with the line breaks undone
    text = re.sub(r"\s+", " ", sub.format_help()).replace("- ", "-")
    for name in agent_names():
        assert agent_spec(name).usage in text
