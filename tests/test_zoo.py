"""agents/hyperparams/ppo.yml in RL Baselines3 Zoo's form: the zoo trains from it as it is, and
``load_hyperparams`` reads the same file into the same flat dict as before the zoo's form.

The zoo itself (``rl_zoo3``, in the ``dev`` extras) is needed only by the tests that run it;
the others check the file against the zoo's keys pinned below.
"""

from __future__ import annotations

import importlib
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import bauv_env
from agents.hyperparams import (
    HYPERPARAMS_FILE,
    PPO_KEYS,
    SECTION,
    load_hyperparams,
    section_keys,
)
from bauv_env.wrappers import ActionRepeat

ROOT = Path(__file__).resolve().parents[1]
TABLE = yaml.safe_load(HYPERPARAMS_FILE.read_text())

# The keys RL Zoo takes out of an env id's entry itself; it passes every other key to the
# algorithm's constructor (rl_zoo3 2.9.2: exp_manager.ExperimentManager._preprocess_hyperparams,
# _preprocess_normalization and _preprocess_action_noise, utils.get_wrapper_class and
# get_callback_list). The zoo exposes no list of them; test_the_pinned_zoo_keys_are_the_zoos
# checks them against the installed zoo's source.
ZOO_META_KEYS = {
    "n_timesteps",
    "n_envs",
    "policy",
    "normalize",
    "policy_kwargs",
    "env_kwargs",
    "env_wrapper",
    "vec_env_wrapper",
    "frame_stack",
    "callback",
    "monitor_kwargs",
    "noise_type",
    "noise_std",
}
# The constructor arguments the zoo gives PPO itself (from its command line).
ZOO_GIVES = {"self", "env", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model"}

# load_hyperparams(env_id) for each env id as it was before the file took the zoo's form
# (computed from the flat ppo.yml of commit ac3656e): training reads the same settings.
_MIX = [
    {"start": "on_reference"},
    {"start": "on_reference", "current": "gauss-markov"},
    {},
    {"current": "gauss-markov"},
]
_LEMNISCATE = {
    "action_repeat": 4,
    "batch_size": 512,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "env_kwargs": {"max_error": 3.0, "random_offset": 0.5},
    "env_mix": _MIX,
    "eval_env_ids": ["BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0"],
    "eval_freq": 500000,
    "gae_lambda": 0.95,
    "gamma": 0.98,
    "learning_rate": "lin_5e-4",
    "max_grad_norm": 0.5,
    "n_envs": 32,
    "n_epochs": 5,
    "n_eval_seeds": 2,
    "n_steps": 128,
    "normalize": {"clip_obs": 10.0, "norm_obs": True, "norm_reward": True},
    "policy": "MlpPolicy",
    "policy_kwargs": {"log_std_init": -1.0, "net_arch": [128, 128]},
    "total_timesteps": 5000000,
    "vec_env": "native",
}
_HELIX = {**_LEMNISCATE, "eval_env_ids": ["BAUV-Helix-v0", "BAUV-HelixCurrent-v0"]}
BEFORE = {
    "BAUV-Lemniscate-v0": _LEMNISCATE,
    "BAUV-LemniscateCurrent-v0": _LEMNISCATE,
    "BAUV-Helix-v0": _HELIX,
    "BAUV-HelixCurrent-v0": _HELIX,
    "BAUV-Step-v0": {
        **_LEMNISCATE,
        "env_mix": [{"start": "on_reference"}, {}],
        "eval_env_ids": ["BAUV-Step-v0"],
    },
}


def _zoo_keys() -> set:
    from stable_baselines3 import PPO

    return ZOO_META_KEYS | (set(inspect.signature(PPO.__init__).parameters) - ZOO_GIVES)


def _canonical(hp: dict) -> str:
    return json.dumps(hp, sort_keys=True)  # int and float told apart, unlike ==


def test_load_hyperparams_reads_the_same_settings_as_before_for_every_env_id():
    assert set(BEFORE) <= set(bauv_env.ENV_IDS)  # the ids of then (ids added since: their own)
    for env_id, before in BEFORE.items():
        assert _canonical(load_hyperparams(env_id)) == _canonical(before), env_id


def test_the_entries_hold_only_zoo_keys_and_the_project_keys_sit_apart():
    env_ids = set(TABLE) - {SECTION}
    assert env_ids <= set(bauv_env.ENV_IDS) and set(TABLE[SECTION]) <= env_ids
    assert SECTION not in gym.registry  # the zoo looks up only the id it trains
    zoo = _zoo_keys()
    for env_id in env_ids:
        entry = TABLE[env_id]
        assert set(entry) <= zoo, (env_id, sorted(set(entry) - zoo))
        assert not set(entry) & section_keys()
        assert set(entry) - ZOO_META_KEYS <= PPO_KEYS  # the rest is PPO's, as train.py reads it
        assert isinstance(entry["normalize"], dict) and isinstance(entry["policy_kwargs"], dict)
        assert isinstance(entry["n_timesteps"], int)
        assert set(TABLE[SECTION].get(env_id) or {}) <= section_keys()


def test_the_pinned_zoo_keys_are_the_zoos():
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is not installed (pip install -e '.[dev]')")
    import rl_zoo3.exp_manager
    import rl_zoo3.utils

    source = inspect.getsource(rl_zoo3.exp_manager) + inspect.getsource(rl_zoo3.utils)
    for key in ZOO_META_KEYS:
        assert f'"{key}"' in source, key


def test_the_env_wrapper_is_the_action_repeat_and_holds_the_action_k_steps():
    import agents.train_env

    assert agents.train_env.ActionRepeat is ActionRepeat  # the old import path
    for env_id in set(TABLE) - {SECTION}:
        [wrapper] = TABLE[env_id]["env_wrapper"]
        [(path, kwargs)] = wrapper.items()
        module, name = path.rsplit(".", 1)
        cls = getattr(importlib.import_module(module), name)
        assert cls is ActionRepeat and kwargs == {"k": load_hyperparams(env_id)["action_repeat"]}

    class Recorder(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Box(-1, 1, (1,))

        def __init__(self, end_at=None):
            self.actions, self.end_at = [], end_at

        def reset(self, *, seed=None, options=None):
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.actions.append(float(action[0]))
            n = len(self.actions)
            return np.full(1, n, np.float32), float(n), n == self.end_at, False, {"n": n}

    env = ActionRepeat(Recorder(), k=4)
    env.reset()
    obs, reward, terminated, _, info = env.step(np.array([0.5]))
    env.step(np.array([-0.25]))
    assert env.unwrapped.actions == [0.5] * 4 + [-0.25] * 4
    assert reward == 1 + 2 + 3 + 4 and obs[0] == 4 and info["n"] == 4 and not terminated
    short = ActionRepeat(Recorder(end_at=2), k=4)  # the episode ends at the sub-step that ends it
    short.reset()
    assert short.step(np.array([0.1]))[1:3] == (3.0, True) and len(short.unwrapped.actions) == 2
    with pytest.raises(ValueError, match="action_repeat"):
        ActionRepeat(Recorder(), k=0)

    # on the vehicle: one wrapped step is k control steps with the same action
    a = np.array([0.3, -0.2, 0.1, 0.0], np.float32)
    plain, held = bauv_env.make("BAUV-Step-v0"), ActionRepeat(bauv_env.make("BAUV-Step-v0"), k=4)
    plain.reset(seed=3)
    held.reset(seed=3)
    steps = [plain.step(a) for _ in range(4)]
    obs, reward, *_ = held.step(a)
    np.testing.assert_array_equal(obs, steps[-1][0])
    assert reward == pytest.approx(sum(s[1] for s in steps))


def test_the_zoos_wrapper_builder_makes_the_action_repeat():
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is not installed (pip install -e '.[dev]')")
    from rl_zoo3.utils import get_wrapper_class

    wrap = get_wrapper_class(dict(TABLE["BAUV-Lemniscate-v0"]))
    env = wrap(bauv_env.make("BAUV-Lemniscate-v0"))
    assert isinstance(env, ActionRepeat) and env.k == 4


@pytest.mark.slow
def test_rl_zoo_trains_from_ppo_yml(tmp_path):
    """The issue's command, on a tiny budget (-n decisions; fewer, smaller envs than the file's
    32, through the zoo's own -params, to stay within a few seconds of training)."""
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is not installed (pip install -e '.[dev]')")
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "MPLBACKEND": "Agg",
        "HF_HUB_OFFLINE": "1",
        "PYTHONPATH": str(ROOT),
    }
    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        "BAUV-Lemniscate-v0",
        "--gym-packages",
        "bauv_env",
        "-conf",
        "agents/hyperparams/ppo.yml",
        "-n",
        "256",
        "--eval-freq",
        "-1",
        "--seed",
        "0",
        "--device",
        "cpu",
        "--log-folder",
        str(tmp_path),
        "-params",
        "n_envs:4",
        "n_steps:64",
        "batch_size:64",
        "n_epochs:1",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "total_timesteps | 256" in proc.stdout  # decisions: 4 envs x 64
    [run] = (tmp_path / "ppo").glob("BAUV-Lemniscate-v0_*")
    assert (run / "BAUV-Lemniscate-v0.zip").is_file()
    assert (run / "BAUV-Lemniscate-v0" / "vecnormalize.pkl").is_file()
    config = dict(yaml.unsafe_load((run / "BAUV-Lemniscate-v0" / "config.yml").read_text()))
    assert config["env_wrapper"] == [{"bauv_env.wrappers.ActionRepeat": {"k": 4}}]


# -- a user's file of the zoo's form through load_hyperparams ------------------------------


USER_YAML = """
BAUV-Helix-v0: &helix
  n_timesteps: !!float 1e4
  n_envs: 4
  normalize: true
  env_wrapper:
    - agents.train_env.ActionRepeat: {k: 2}
  n_steps: 64
  policy_kwargs: {net_arch: [32]}
BAUV-HelixCurrent-v0:
  <<: *helix
  normalize: false
  env_wrapper: null
bauv:
  BAUV-Helix-v0: &run
    eval_freq: 5000
    n_eval_seeds: 1
  BAUV-HelixCurrent-v0:
    <<: *run
    env_mix: [{}, {start: on_reference}]
"""


def _user(tmp_path, text=USER_YAML):
    path = tmp_path / "user.yml"
    path.write_text(text)
    return str(path)


def test_a_user_file_of_the_zoo_form_reads_with_its_aliases(tmp_path):
    path = _user(tmp_path)
    hp = load_hyperparams("BAUV-Helix-v0", path)
    assert hp["total_timesteps"] == 20000 and isinstance(hp["total_timesteps"], int)
    assert hp["action_repeat"] == 2 and hp["normalize"] == {} and hp["eval_freq"] == 5000
    assert hp["env_mix"] == [{}] and hp["vec_env"] == "native"  # the defaults, as before
    other = load_hyperparams("BAUV-HelixCurrent-v0", path)
    assert other["action_repeat"] == 1 and other["total_timesteps"] == 10000
    assert other["normalize"] == {"norm_obs": False, "norm_reward": False}
    assert other["env_mix"] == [{}, {"start": "on_reference"}] and other["n_eval_seeds"] == 1


@pytest.mark.parametrize(
    "old, new, names",
    [
        ("n_steps: 64", "n_step: 64", ["'n_step'", "user.yml", "did you mean 'n_steps'"]),
        ("n_eval_seeds: 1", "n_eval_seed: 1", ["'n_eval_seed'", "user.yml", "bauv: section"]),
        ("n_eval_seeds: 1", "n_steps: 1", ["'n_steps'", "user.yml", "env id's entry"]),
        ("n_envs: 4", "n_envs: 4\n  frame_stack: 2", ["'frame_stack'", "user.yml"]),
        ("n_envs: 4", "n_envs: 4\n  total_timesteps: 9", ["'n_timesteps'", "'total_timesteps'"]),
        ("agents.train_env.ActionRepeat", "my.Wrapper", ["env_wrapper", "ActionRepeat"]),
        ("{k: 2}", "{k: 2.5}", ["k", "2.5"]),
        ("n_envs: 4\n", "n_envs: 4\n  eval_freq: 7\n", ["'eval_freq'", "given twice"]),
        ("policy_kwargs: {net_arch: [32]}", "policy_kwargs: 'dict(net_arch=[32])'", ["mapping"]),
        ("eval_freq: 5000\n", "\n", ["'eval_freq'", "bauv: section"]),
    ],
)
def test_a_wrong_key_in_a_zoo_form_file_is_named_with_the_file(tmp_path, old, new, names):
    assert old in USER_YAML
    path = _user(tmp_path, USER_YAML.replace(old, new, 1))
    with pytest.raises((ValueError, TypeError)) as err:
        load_hyperparams("BAUV-Helix-v0", path)
    for name in names:
        assert name in str(err.value), (name, str(err.value))
