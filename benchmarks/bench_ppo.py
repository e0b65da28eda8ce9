"""PPO training throughput: env steps per second during ``learn`` (updates included).

    python benchmarks/bench_ppo.py [--seconds 10]

Each configuration trains PPO for about ``seconds`` of wall time in this process, with the
default hyperparameters of ``agents/hyperparams/ppo.yml`` (network, epochs, minibatch, rollout
size), and reports steps per second counted over whole rollout-plus-update cycles. The same
settings on gymnasium's ``Pendulum-v1`` (an env that costs almost nothing to step) give the
reference: the ratio says how much of PPO's time the BAUV env takes. The n_envs sweep keeps
the rollout size (n_steps x n_envs) of the defaults, so that every row does the same updates
per sample and only the env side changes.

:func:`bench_ppo` returns the rows for ``benchmarks/bench.py``.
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

__all__ = ["bench_ppo", "measure", "main", "print_rows"]

ENV_ID = "BAUV-Lemniscate-v0"


def _timing_callback(seconds: float):
    from stable_baselines3.common.callbacks import BaseCallback

    class _Timer(BaseCallback):
        """Times whole rollout+update cycles, from the first rollout start to the first after
        ``seconds``."""

        def __init__(self):
            super().__init__()
            self.t0 = self.n0 = self.t1 = self.n1 = None
            self.stop = False

        def _on_rollout_start(self):
            now = time.perf_counter()
            if self.t0 is None:
                self.t0, self.n0 = now, self.num_timesteps
            elif now - self.t0 >= seconds:
                self.t1, self.n1 = now, self.num_timesteps
                self.stop = True

        def _on_step(self) -> bool:
            return not self.stop

    return _Timer()


def measure(
    env_id: str, vec_env: str, n_envs: int, seconds: float, hp: dict, merge_groups: bool = True
) -> float:
    """Env steps/s of PPO training on ``env_id`` with ``vec_env`` ("native", "dummy", "subproc");
    ``merge_groups=False`` runs the env mix as one native vector env per group (as before
    issue #15), for comparison."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common import vec_env as sb3_vec

    from agents.train_env import ActionRepeat, make_train_env
    from agents.training import ppo_kwargs

    k = int(hp.get("action_repeat", 1))
    rollout = hp["n_steps"] * hp["n_envs"]
    kw = ppo_kwargs(
        {**hp, "n_steps": max(1, rollout // n_envs), "batch_size": min(hp["batch_size"], rollout)}
    )
    if env_id.startswith("BAUV"):
        venv = make_train_env(env_id, n_envs, {**hp, "vec_env": vec_env}, merge_groups=merge_groups)
    else:

        def fn():
            env = gym.make(env_id)
            return ActionRepeat(env, k) if k > 1 else env

        fns = [fn for _ in range(n_envs)]
        venv = sb3_vec.VecMonitor(
            sb3_vec.DummyVecEnv(fns) if vec_env == "dummy" else sb3_vec.SubprocVecEnv(fns)
        )
    venv = sb3_vec.VecNormalize(venv, gamma=hp.get("gamma", 0.99))
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **kw)
    timer = _timing_callback(seconds)
    try:
        model.learn(10**9, callback=timer)
    finally:
        venv.close()
    # SB3 counts decisions; each is k control (env) steps
    return k * (timer.n1 - timer.n0) / (timer.t1 - timer.t0)


def bench_ppo(seconds: float = 10.0, env_id: str = ENV_ID) -> list[dict]:
    """PPO training throughput rows: defaults (the env mix in one native vector env, and in
    one per group), Pendulum-v1 with the same settings, n_envs sweep.

    Parameters
    ----------
    seconds : float
        Wall time per configuration (whole rollout+update cycles are counted, so each takes a
        little longer).
    env_id : str
        The BAUV env id whose hyperparameters are used.

    Returns
    -------
    list of dict
        ``name``, ``env_id``, ``vec_env``, ``n_envs``, ``steps_per_s`` (control steps, i.e.
        env steps, per second: SB3's decisions times the action repeat) and ``ratio`` (to PPO
        on Pendulum-v1 with the default n_envs and settings, action repeat included, in a
        DummyVecEnv). The last row is a residual run's (the defaults with the
        ff-inverse-dynamics agent inside the envs). The defaults' row also holds
        ``to_one_group``: its steps/s over those of one group of as many envs (the goal of
        issue #15: within 10 %).
    """
    import torch

    from agents.hyperparams import load_hyperparams

    torch.set_num_threads(1)
    hp = load_hyperparams(env_id)
    n = int(hp["n_envs"])
    # the sweep runs one env group (no env_mix): n_envs = 1 cannot be split over the groups
    single = {**hp, "env_mix": [{}]}
    groups = len(hp["env_mix"])
    configs = [
        (f"defaults, {groups}-group mix", env_id, hp["vec_env"], n, hp, True),
        ("Pendulum-v1, same settings", "Pendulum-v1", "dummy", n, hp, True),
        (f"native x{n}, one group", env_id, "native", n, single, True),
    ]
    if groups > 1 and hp["vec_env"] == "native":
        configs.append((f"defaults, {groups} vec envs", env_id, "native", n, hp, False))
    for k in (1, 4, 8):
        configs.append((f"DummyVecEnv x{k}", env_id, "dummy", k, single, True))
    configs.append(("SubprocVecEnv x4", env_id, "subproc", 4, single, True))
    for k in (1, 8):
        configs.append((f"native x{k}", env_id, "native", k, single, True))
    # a residual run: the base agent acts inside the envs every control step (agents.residual)
    residual = {**hp, "residual": {"base": "ff-inverse-dynamics"}}
    configs.append(("defaults + residual on ff-ID", env_id, hp["vec_env"], n, residual, True))
    rows = []
    for name, eid, vec, k, settings, merge in configs:
        rate = measure(eid, vec, k, seconds, settings, merge_groups=merge)
        rows.append({"name": name, "env_id": eid, "vec_env": vec, "n_envs": k, "steps_per_s": rate})
    ref = rows[1]["steps_per_s"]
    for r in rows:
        r["ratio"] = r["steps_per_s"] / ref
    rows[0]["to_one_group"] = rows[0]["steps_per_s"] / rows[2]["steps_per_s"]
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="wall time per configuration")
    args = p.parse_args(argv)
    print_rows(bench_ppo(args.seconds))
    return 0


def print_rows(rows) -> None:
    print(f"PPO training throughput (env steps/s, updates included), {os.cpu_count()} CPUs")
    print(f"{'configuration':<28} {'vec_env':<8} {'n_envs':>6} {'steps/s':>9} {'/Pendulum':>9}")
    for r in rows:
        print(
            f"{r['name']:<28} {r['vec_env']:<8} {r['n_envs']:>6} {r['steps_per_s']:>9.0f} "
            f"{r['ratio']:>9.2f}"
        )
    for r in rows:
        if "to_one_group" in r:
            met = "met" if r["to_one_group"] >= 0.9 else "NOT met"
            print(
                f"target: {r['name']} within 10 % of one group of {r['n_envs']} envs: "
                f"{r['to_one_group']:.2f} ({met})"
            )


if __name__ == "__main__":
    raise SystemExit(main())
