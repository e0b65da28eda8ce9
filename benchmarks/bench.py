"""`make bench`: the cost of the plant, the actuators, the envs and PPO training.

Every figure is printed as steps per second and as a ratio to gymnasium's Pendulum-v1 stepped
in the same process just before, since this shared machine's speed varies by 2x from minute to
minute. Actions are pre-sampled (Box.sample() costs ~18 us, more than a step). Each figure is
the best of ``--repeats`` runs. One BLAS thread (set by the Makefile; see README).
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from bauv_env.actuators import ACTUATOR_MODES, make_actuator  # noqa: E402
from bauv_env.hull import HullModel  # noqa: E402
from bauv_env.task import make_config  # noqa: E402


def best_rate(fn, n, repeats):
    """Best items/s of ``repeats`` timed calls of fn() that each process n items."""
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = max(best, n / (time.perf_counter() - t0))
    return best


def env_rate(make, n_steps, repeats, seed=0):
    env = make()
    actions = np.random.default_rng(seed).uniform(-1, 1, (n_steps,) + env.action_space.shape)
    actions = actions.astype(np.float32)

    def run():
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return best_rate(run, n_steps, repeats)


def pendulum_rate(n_steps, repeats):
    return env_rate(lambda: gym.make("Pendulum-v1"), n_steps, repeats)


def plant_rate(n_steps, repeats):
    """The hull alone: one RK4 step of the 4-DOF model per control step, floats."""
    model = HullModel()
    tau = [[40.0, 10.0, 2.0, 0.3]]
    current = [0.0, 0.3, 0.0]

    def run():
        s = [0.0] * 8
        for _ in range(n_steps):
            s = model.step(s, tau, current, 0.05)

    return best_rate(run, n_steps, repeats)


def actuator_rate(mode, n_steps, repeats):
    act = make_actuator(mode, dt=0.05, substeps=make_config(actuator=mode).substeps)
    cmd = np.random.default_rng(0).uniform(-1, 1, (n_steps, 4))

    def run():
        s = act.initial_state()
        for c in cmd:
            s, _ = act.step(s, c, 0.5)

    return best_rate(run, n_steps, repeats)


def vector_rate(num_envs, n_steps, repeats):
    venv = gym.make_vec(
        "BAUV-Lemniscate-v0", num_envs=num_envs, vectorization_mode="vector_entry_point"
    )
    actions = np.random.default_rng(0).uniform(-1, 1, (n_steps, num_envs, 4)).astype(np.float32)

    venv.reset(seed=0)  # outside the timing: N resets cost more than a few batched steps

    def run():
        for a in actions:
            venv.step(a)

    return best_rate(run, n_steps * num_envs, repeats)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steps", type=int, default=2000, help="single-env steps per timing")
    p.add_argument("--no-ppo", action="store_true", help="skip the PPO training throughput")
    p.add_argument("--vector-sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    args = p.parse_args(argv)
    n, reps = args.steps, args.repeats

    rows = []

    def report(label, rate, ref, unit="steps/s"):
        rows.append((label, rate, rate / ref))
        print(f"{label:<44} {rate:>12,.0f} {unit:<14} {rate / ref:>7.3f} x Pendulum-v1")

    pend = pendulum_rate(n, reps)
    print(
        f"{'gymnasium Pendulum-v1 (gym.make)':<44} {pend:>12,.0f} steps/s        1.000 (reference)"
    )
    report("plant: hull RK4 step (floats)", plant_rate(n, reps), pend)
    for mode in ACTUATOR_MODES:
        steps = n if mode != "fins-resolved" else max(200, n // 10)
        report(f"actuator {mode!r} step (one vehicle)", actuator_rate(mode, steps, reps), pend)
    pend = pendulum_rate(n, reps)
    for mode in ACTUATOR_MODES:
        steps = n if mode != "fins-resolved" else max(200, n // 10)
        rate = env_rate(
            lambda mode=mode: gym.make("BAUV-Lemniscate-v0", actuator=mode), steps, reps
        )
        report(f"gym.make BAUV-Lemniscate-v0, {mode}", rate, pend)
    for size in args.vector_sizes:
        steps = max(5, min(2000, 200_000 // size))
        pend = pendulum_rate(n, reps)
        report(
            f"vector env N={size} (fins)", vector_rate(size, steps, reps), pend, unit="env-steps/s"
        )
    if not args.no_ppo:
        try:
            from bench_ppo import bench_ppo, print_rows  # benchmarks/bench_ppo.py
        except ImportError as err:  # pragma: no cover - only while PPO is not installed
            print(f"PPO throughput skipped: {err}")
        else:
            print()
            print_rows(bench_ppo())
    return rows


if __name__ == "__main__":
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    main()
