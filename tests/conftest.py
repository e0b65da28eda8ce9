"""Test-wide rules: tests marked ``expensive`` run only with ``BAUV_EXPENSIVE=1``.

The marker is declared in ``pyproject.toml``; a test carries ``@pytest.mark.expensive`` and no
hand-written skip of its own. Also the one small PPO training the PPO and evaluation tests
share (:func:`train_small_ppo`).
"""

from __future__ import annotations

import os

import pytest


def pytest_collection_modifyitems(config, items):
    if os.environ.get("BAUV_EXPENSIVE") == "1":
        return
    skip = pytest.mark.skip(reason="expensive (minutes long): set BAUV_EXPENSIVE=1 to run it")
    for item in items:
        if item.get_closest_marker("expensive") is not None:
            item.add_marker(skip)


def train_small_ppo(out, *, seed: int, net_arch, env_id: str = "BAUV-Lemniscate-v0"):
    """A PPO trained in this process for 512 steps (2 envs, one with a Gauss-Markov current,
    observation statistics, an action repeat of 2) and saved in ``out`` the way ``train()``
    saves its final policy. Returns (model, venv)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import save_policy
    from agents.hyperparams import load_hyperparams
    from agents.train_env import make_train_env

    torch.set_num_threads(1)
    hp = load_hyperparams(
        env_id, {"n_envs": 2, "action_repeat": 2, "env_mix": [{}, {"current": "gauss-markov"}]}
    )
    venv = VecNormalize(make_train_env(env_id, 2, hp))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=256,
        batch_size=128,
        n_epochs=1,
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": list(net_arch)},
    )
    model.action_repeat = 2
    model.learn(512)
    save_policy(out, model, venv, fixed_names=True)  # OUT's layout
    return model, venv
