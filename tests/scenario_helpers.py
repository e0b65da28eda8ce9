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
