"""Shared by the scenario tests: a distribution of every factor, and rollouts."""

from __future__ import annotations

import numpy as np

from bauv_env.scenario import Scenario, ScenarioDistribution

# Every factor drawn at once (ranges wide enough to matter, narrow enough to keep a vehicle).
EVERYTHING = ScenarioDistribution(
    Scenario(current="gauss-markov"),
    ranges={
        "mass_scale": [0.8, 1.2],
        "added_mass_scale": [0.7, 1.3],
        "linear_damping_scale": [0.5, 1.5],
        "quadratic_damping_scale": [0.5, 1.5],
        "x_g_offset": [-0.02, 0.02],
        "caudal_efficiency": [0.5, 1.0],
        "dorsal_port_efficiency": [0.0, 1.0],
        "dorsal_starboard_efficiency": [0.5, 1.0],
        "heave_efficiency": [0.5, 1.0],
        "current_speed": [0.0, 0.5],
        "current_direction": [-3.1, 3.1],
        "current_std": [0.0, 0.1],
        "current_turn_rate": [-0.01, 0.01],
        "position_noise": [0.0, 0.5],
        "depth_noise": [0.0, 0.05],
        "heading_noise": [0.0, 0.02],
        "velocity_noise": [0.0, 0.02],
        "current_noise": [0.0, 0.02],
        "current_bias_north": [-0.05, 0.05],
        "current_bias_east": [-0.05, 0.05],
        "sensing_delay": [0, 3],
        "start_x": [-1.0, 1.0],
        "start_heading": [-0.2, 0.2],
        "start_u": [-0.2, 0.2],
    },
)
INFO_KEYS = ("position", "velocity", "tau", "current", "heading", "error")


def rollout(env, actions, seed):
    """(observations, rewards, infos) of one episode of ``env`` under ``actions`` (T, 4)."""
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


def stacked(infos, key):
    return np.array([np.asarray(i[key], dtype=float) for i in infos])


def vector_parity(venv, envs, steps, seed, *, keys=INFO_KEYS, action_seed=1, on_reset=None):
    """Sub-env i of the vector env ``venv`` against the single env ``envs[i]`` reset with
    ``seed + i``, under the same random actions, through NEXT_STEP autoresets: observations,
    rewards, ends and the info ``keys`` equal bit for bit. ``on_reset(vector_info, infos)``
    checks more at the first reset. Returns the number of autoresets."""
    n = len(envs)
    rng = np.random.default_rng(action_seed)
    actions = rng.uniform(-1.2, 1.2, (steps, n, 4)).astype(np.float32)
    vo, vi = venv.reset(seed=seed)
    infos = []
    for i, e in enumerate(envs):
        o, info = e.reset(seed=seed + i)
        infos.append(info)
        assert np.array_equal(vo[i], o), i
        for key in keys:
            assert np.array_equal(vi[key][i], info[key]), (key, i)
    if on_reset is not None:
        on_reset(vi, infos)
    resets, done = 0, [False] * n
    for t in range(steps):
        vo, vr, vt, vtr, vi = venv.step(actions[t])
        for i, e in enumerate(envs):
            if done[i]:  # NEXT_STEP autoreset: the reset's observation, reward 0
                o, info = e.reset()
                r, te, tr, resets = 0.0, False, False, resets + 1
            else:
                o, r, te, tr, info = e.step(actions[t, i])
            assert np.array_equal(vo[i], o), (t, i)
            assert vr[i] == r and vt[i] == te and vtr[i] == tr, (t, i)
            for key in keys:
                assert np.array_equal(vi[key][i], info[key]), (key, t, i)
            done[i] = te or tr
    return resets
