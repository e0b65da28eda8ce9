"""Evaluation throughput: episodes per second of ``evaluate``, batched and one env at a time.

    python benchmarks/bench_eval.py [--episodes 1000] [--one-env-episodes 4]

Each agent (the four classical agents and PPO) is scored on BAUV-Lemniscate-v0 by
:func:`agents.evaluation.evaluate`, everything included (envs, rollouts, scoring), over
``--episodes`` seeds with the default batch size (the native vector env) and over
``--one-env-episodes`` seeds one at a time on the single env (``batch_size=None``). The
agents are built once before the timing: the H-infinity synthesis and the PID tuning run once
per process (cached), and their time is printed apart. The PPO agent is an untrained policy
of the default hyperparameters' network and action repeat, with observation statistics: an
evaluation costs the same whatever the weights (its actions stay small, so no episode ends
early, like a trained policy's). The last line is the issue's target (#13 item 6): the four
classical agents and PPO, 1 000 episodes each, in under 3 minutes.

:func:`bench_eval` returns the rows for ``benchmarks/bench.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy/torch load: see agents.cli.single_thread_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

__all__ = ["bench_eval", "main", "print_rows"]

ENV_ID = "BAUV-Lemniscate-v0"
CLASSICAL = ("pid", "hinf", "ff-disturbance", "ff-inverse-dynamics")
PPO_NAME = "ppo (untrained)"
TARGET_S = 180.0
TARGET_EPISODES = 1000


def _register_untrained_ppo() -> str:
    """Register an untrained PPO agent of the default settings under :data:`PPO_NAME`."""
    import numpy as np
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    import bauv_env
    from agents import register_agent
    from agents.hyperparams import load_hyperparams
    from agents.ppo import PPOAgent
    from agents.training import ppo_kwargs

    torch.set_num_threads(1)
    hp = load_hyperparams(ENV_ID)
    policy_kwargs = ppo_kwargs(hp).get("policy_kwargs", {})
    model = PPO("MlpPolicy", bauv_env.make(ENV_ID), policy_kwargs=policy_kwargs, seed=0)
    model.action_repeat = int(hp.get("action_repeat", 1))
    stats = RunningMeanStd(shape=model.observation_space.shape)
    stats.var = np.full_like(stats.var, 4.0)  # some statistics, so that they are applied
    register_agent(PPO_NAME, lambda env: PPOAgent(model, stats), kind="learned")
    return PPO_NAME


def _rate(agent: str, episodes: int, batch_size: int | None) -> float:
    """Episodes/s of ``evaluate`` for one agent on :data:`ENV_ID`, everything included."""
    from agents.evaluation import evaluate

    t0 = time.perf_counter()
    evaluate([agent], [ENV_ID], range(episodes), progress=False, batch_size=batch_size)
    return episodes / (time.perf_counter() - t0)


def bench_eval(episodes: int = TARGET_EPISODES, one_env_episodes: int = 4) -> list[dict]:
    """One row per agent: ``agent``, ``build_s`` (its first construction in this process),
    ``batched`` and ``one_env`` (episodes/s) and ``batched_s`` (the batched run's seconds)."""
    import bauv_env
    from agents import make_agent
    from agents.evaluation import DEFAULT_BATCH_SIZE

    agents = [*CLASSICAL, _register_untrained_ppo()]
    rows = []
    for name in agents:
        t0 = time.perf_counter()
        make_agent(name, bauv_env.make(ENV_ID))
        build = time.perf_counter() - t0
        batched = _rate(name, episodes, batch_size=DEFAULT_BATCH_SIZE)
        one_env = _rate(name, one_env_episodes, batch_size=None)
        rows.append(
            {
                "agent": name,
                "build_s": build,
                "batched": batched,
                "one_env": one_env,
                "batched_s": episodes / batched,
            }
        )
    return rows


def print_rows(rows, episodes: int = TARGET_EPISODES) -> None:
    from agents.evaluation import DEFAULT_BATCH_SIZE as batch

    print(
        f"evaluation throughput on {ENV_ID} (episodes/s, scoring included), {os.cpu_count()} "
        f"CPUs; batched: {episodes} episodes, batch size {batch}"
    )
    print(f"{'agent':<22} {'batched':>9} {'one env':>9} {'speed-up':>9} {'first build':>12}")
    for r in rows:
        print(
            f"{r['agent']:<22} {r['batched']:>9.1f} {r['one_env']:>9.2f} "
            f"{r['batched'] / r['one_env']:>8.1f}x {r['build_s']:>11.1f}s"
        )
    total = sum(TARGET_EPISODES / r["batched"] for r in rows)
    build = sum(r["build_s"] for r in rows)
    met = "met" if total + build < TARGET_S else "NOT met"
    how = "" if episodes == TARGET_EPISODES else f", at the rates of {episodes} episodes"
    print(
        f"target: {len(rows)} agents x {TARGET_EPISODES} episodes < {TARGET_S:.0f} s: "
        f"{total:.0f} s batched + {build:.0f} s of first builds ({met}{how})"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=TARGET_EPISODES, help="batched, per agent")
    p.add_argument("--one-env-episodes", type=int, default=4, help="one env, per agent")
    args = p.parse_args(argv)
    print_rows(bench_eval(args.episodes, args.one_env_episodes), args.episodes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
