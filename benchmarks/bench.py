"""`make bench`: the cost of the plant, the actuators, the envs, evaluation and PPO training.

Every figure is printed as steps per second and as a ratio to gymnasium's Pendulum-v1 stepped
in the same process just before (the single envs: alternately with it), since this shared
machine's speed varies by 2x from minute to minute. Actions are pre-sampled (Box.sample()
costs ~18 us, more than a step). Each figure is the best of ``--repeats`` runs (the single
envs: of twice as many). One BLAS thread (set by the Makefile; see README). The last lines
compare the envs with the targets of the envs issue, and bound what a numpy vector env can
reach here: its equations' ufunc calls times their measured cost. Then the evaluation's
episodes per second, batched and one env at a time (``bench_eval.py``), and PPO training
(``bench_ppo.py``).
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


def env_runner(make, n_steps, seed=0):
    """A function that steps a fresh episode of ``make()`` n_steps times (resetting as needed)."""
    env = make()
    actions = np.random.default_rng(seed).uniform(-1, 1, (n_steps,) + env.action_space.shape)
    actions = actions.astype(np.float32)

    def run():
        env.reset(seed=seed)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return run


def env_rate(make, n_steps, repeats, seed=0):
    return best_rate(env_runner(make, n_steps, seed), n_steps, repeats)


def render_rate(env_id, n_frames, repeats):
    """Frames/s of rgb_array rendering, a step and a frame each (what RecordVideo does)."""
    env = gym.make(env_id, render_mode="rgb_array")
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (n_frames, 4))

    def run():
        env.reset(seed=0)
        for a in actions:
            env.step(a)
            env.render()

    rate = best_rate(run, n_frames, repeats)
    env.close()
    return rate


def pendulum_rate(n_steps, repeats):
    return env_rate(lambda: gym.make("Pendulum-v1"), n_steps, repeats)


def paired_rates(make, n_steps, repeats):
    """(Pendulum-v1 rate, rate of ``make()``), timed alternately, best of ``repeats`` each:
    both see the same moments of this shared machine, so their ratio is steadier."""
    runs = [env_runner(lambda: gym.make("Pendulum-v1"), n_steps), env_runner(make, n_steps)]
    best = [0.0, 0.0]
    for _ in range(repeats):
        for i, run in enumerate(runs):
            best[i] = max(best[i], best_rate(run, n_steps, 1))
    return best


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


def actuator_rate(mode, n_steps, repeats, floats=True):
    """One vehicle's actuator: on Python floats (``step_components``, the single env's path)
    or on arrays through the validating public ``step``."""
    act = make_actuator(mode, dt=0.05, substeps=make_config(actuator=mode).substeps)
    cmd = np.random.default_rng(0).uniform(-1, 1, (n_steps, 4))
    cmd_lists = cmd.tolist()

    def run_floats():
        s = act.initial_state().tolist()
        for c in cmd_lists:
            s, _ = act.step_components(s, c, 0.5)

    def run_arrays():
        s = act.initial_state()
        for c in cmd:
            s, _ = act.step(s, c, 0.5)

    return best_rate(run_floats if floats else run_arrays, n_steps, repeats)


def vector_rate(num_envs, n_steps, repeats, actuator="fins"):
    venv = gym.make_vec(
        "BAUV-Lemniscate-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        actuator=actuator,
    )
    actions = np.random.default_rng(0).uniform(-1, 1, (n_steps, num_envs, 4)).astype(np.float32)

    venv.reset(seed=0)  # outside the timing: N resets cost more than a few batched steps

    def run():
        for a in actions:
            venv.step(a)

    return best_rate(run, n_steps * num_envs, repeats)


class _CountingArray(np.ndarray):
    """An ndarray that counts the ufunc calls made on it (and on what it produces)."""

    calls: dict = {}

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        name = ufunc.__name__
        _CountingArray.calls[name] = _CountingArray.calls.get(name, 0) + 1
        plain = [x.view(np.ndarray) if isinstance(x, _CountingArray) else x for x in inputs]
        out = getattr(ufunc, method)(*plain, **kwargs)
        if isinstance(out, tuple):
            return tuple(o.view(_CountingArray) for o in out)
        return out.view(_CountingArray) if isinstance(out, np.ndarray) else out


def numpy_floor(num_envs, repeats):
    """The least a numpy step of the vector env can cost: its equations' ufunc calls (the task
    step: fins, hull RK4, observation, reward; counted on arrays of shape (N,)) times the cost
    of one call at this N, with cos and sin at their own cost. Gathers, stacking and the
    float32 observation come on top. Returns (calls, trig calls, seconds per step, seconds per
    call, seconds per cos)."""
    from bauv_env.step import Signals

    venv = gym.make_vec(
        "BAUV-Lemniscate-v0", num_envs=num_envs, vectorization_mode="vector_entry_point"
    ).unwrapped
    venv.reset(seed=0)
    rng = np.random.default_rng(0)

    def counted(shape=(num_envs,)):
        return rng.uniform(-1, 1, shape).view(_CountingArray)

    def triple():
        return [counted() for _ in range(3)]

    _CountingArray.calls = {}
    # the task step the vector env runs, on counting arrays
    preview = [triple() for _ in range(venv.config.n_preview)]
    signals = Signals(triple(), triple(), triple(), preview, triple())
    venv.model.step(
        counted((8, num_envs)),
        counted((num_envs, 4)),
        counted((num_envs, 4)),
        counted((num_envs, 4)),
        triple(),
        signals,
    )
    calls = dict(_CountingArray.calls)
    n_trig = calls.get("cos", 0) + calls.get("sin", 0)
    n_all = sum(calls.values())
    a, b = rng.uniform(-1, 1, num_envs), rng.uniform(-1, 1, num_envs)

    def products():
        for _ in range(200):
            a * b  # each result is freed at once, as in the env's expressions

    def cosines():
        for _ in range(50):
            np.cos(a)

    per_call = 1.0 / best_rate(products, 200, repeats)
    per_trig = 1.0 / best_rate(cosines, 50, repeats)
    floor = (n_all - n_trig) * per_call + n_trig * per_trig
    return n_all, n_trig, floor, per_call, per_trig


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steps", type=int, default=2000, help="single-env steps per timing")
    p.add_argument("--no-ppo", action="store_true", help="skip the PPO training throughput")
    p.add_argument(
        "--no-eval", action="store_true", help="skip the evaluation throughput (bench_eval.py)"
    )
    p.add_argument("--vector-sizes", type=int, nargs="+", default=[1, 64, 1024, 4096])
    args = p.parse_args(argv)
    n, reps = args.steps, args.repeats

    rows = []

    def report(label, rate, ref, unit="steps/s"):
        rows.append((label, rate, rate / ref))
        print(f"{label:<46} {rate:>12,.0f} {unit:<14} {rate / ref:>7.3f} x Pendulum-v1")

    pend = pendulum_rate(n, reps)
    print(
        f"{'gymnasium Pendulum-v1 (gym.make)':<46} {pend:>12,.0f} steps/s        1.000 (reference)"
    )
    report("plant: hull RK4 step (floats)", plant_rate(n, reps), pend)
    for mode in ACTUATOR_MODES:
        steps = n if not mode.endswith("resolved") else max(200, n // 10)
        report(f"actuator {mode!r} (one vehicle, floats)", actuator_rate(mode, steps, reps), pend)
    rate = actuator_rate("fins", n, reps, floats=False)
    report("actuator 'fins' step() (arrays, validated)", rate, pend)
    single = {}
    for mode in ACTUATOR_MODES:
        steps = n if not mode.endswith("resolved") else max(200, n // 10)
        pend, rate = paired_rates(
            lambda mode=mode: gym.make("BAUV-Lemniscate-v0", actuator=mode), steps, 2 * reps
        )
        single[mode] = rate / pend
        report(f"gym.make BAUV-Lemniscate-v0, {mode}", rate, pend)
    frames = {}
    for env_id in ("BAUV-LemniscateCurrent-v0", "BAUV-HelixCurrent-v0"):
        frames[env_id] = render_rate(env_id, 300, reps)
        label = f"rgb_array frames (step + render), {env_id[5:-3]}"
        print(f"{label:<46} {frames[env_id]:>12,.1f} frames/s")
    vector = {}
    for size in args.vector_sizes:
        steps = max(5, min(2000, 200_000 // size))
        pend = pendulum_rate(n, reps)
        vector[size] = vector_rate(size, steps, reps)
        report(f"vector env N={size} (fins)", vector[size], pend, unit="env-steps/s")
    size = max(args.vector_sizes)
    # The constrained fins against the previous default (issue #12: within 20 %), timed
    # alternately at the largest size.
    pair = {m: [] for m in ("fins", "fins-linear")}
    for _ in range(reps):
        for m in pair:
            pair[m].append(vector_rate(size, max(5, min(2000, 200_000 // size)), 1, actuator=m))
    linear_ratio = max(pair["fins"]) / max(pair["fins-linear"])
    print(
        f"{f'vector env N={size} fins / fins-linear':<46} {linear_ratio:>12.3f} (best of {reps} "
        "each, alternating)"
    )
    n_all, n_trig, floor, per_call, per_trig = numpy_floor(size, reps)
    print(
        f"numpy floor at N={size}: {n_all} ufunc calls per step ({n_trig} cos/sin) x their "
        f"measured cost ({per_call * 1e6:.1f} us a product, {per_trig * 1e6:.1f} us a cos) = "
        f"{floor * 1e3:.2f} ms/step, at most {size / floor / 1e6:.2f} M env-steps/s"
    )
    # The targets of the envs issue (#4).
    met = {True: "met", False: "NOT met"}
    print(
        f"target: default single env >= 0.5 x Pendulum-v1: {single['fins']:.2f} "
        f"({met[single['fins'] >= 0.5]})"
    )
    single_ratio = single["fins"] / single["fins-linear"]
    print(
        f"target: default single env within 10 % of fins-linear: {single_ratio:.2f} "
        f"({met[single_ratio >= 0.9]}); vector N={size} within 20 %: {linear_ratio:.2f} "
        f"({met[linear_ratio >= 0.8]})"
    )
    slowest = min(frames.values())
    print(f"target: rgb_array rendering >= 50 frames/s: {slowest:.0f} ({met[slowest >= 50]})")
    if 4096 in vector:
        print(
            f"target: vector env >= 5 M env-steps/s at N=4096: {vector[4096] / 1e6:.2f} M "
            f"({met[vector[4096] >= 5e6]}; the numpy floor above bounds it)"
        )
    if not args.no_eval:
        from bench_eval import bench_eval  # benchmarks/bench_eval.py
        from bench_eval import print_rows as print_eval_rows

        print()
        print_eval_rows(bench_eval())
    if not args.no_ppo:
        try:
            from bench_ppo import bench_ppo, print_rows  # benchmarks/bench_ppo.py
        except ImportError as err:  # pragma: no cover - only while PPO is not installed
            print(f"PPO throughput skipped: {err}")
        else:
            print()
            print_rows(bench_ppo())
    from bench_engine import main as bench_engine  # benchmarks/bench_engine.py

    print()
    bench_engine([])
    return rows


if __name__ == "__main__":
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    main()
