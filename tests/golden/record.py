"""Record the golden outputs that ``tests/test_golden.py`` compares against, bit for bit.

    python tests/golden/record.py            # rewrites tests/golden/golden.json

Run it only on purpose: the file pins the behaviour of the code at the commit that recorded it
(its ``recorded_on`` field), so that a refactor that claims to keep the behaviour can prove it.
It holds every classical agent's metrics on every registered env id for seeds 0 and 1, hashes
of single-env and vector-env trajectories under fixed random actions for each actuator mode,
and the hash of a PPO policy after a short, seeded training run.

``golden_36c74fd.json`` is the recording of the previous default fins (pure heave, Garrick
at any amplitude; figure-eight at omega = 0.15 rad/s), made on 36c74fd before the
reorganisation of issue #11. Those fins are kept as ``"fins-linear"`` and
``"fins-linear-resolved"``, and ``tests/test_golden.py`` checks that they, with omega = 0.15,
still reproduce it (:data:`PREVIOUS_MODES`).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("golden.json")
PREVIOUS = Path(__file__).with_name("golden_36c74fd.json")
# Today's actuator mode -> its name in PREVIOUS, and the env keywords that restore its tasks.
PREVIOUS_MODES = {"fins-linear": "fins", "fins-linear-resolved": "fins-resolved", "ideal": "ideal"}
PREVIOUS_KWARGS = {"omega": 0.15}
sys.path.insert(0, str(ROOT))

CLASSICAL = ("pid", "hinf", "ff-disturbance", "ff-inverse-dynamics", "zero")
SEEDS = (0, 1)
# The env ids the golden files were recorded on (the five of issue #11); ids registered since
# (the reference mix and the lawnmower, issue #15) have their own tests, not a recording.
GOLDEN_ENV_IDS = (
    "BAUV-Lemniscate-v0",
    "BAUV-LemniscateCurrent-v0",
    "BAUV-Helix-v0",
    "BAUV-HelixCurrent-v0",
    "BAUV-Step-v0",
)
ACTUATORS = ("fins", "ideal", "fins-resolved", "fins-linear", "fins-linear-resolved")
# (steps, vector envs) per actuator mode: the resolved fins are slower
ROLLOUT = {
    "fins": (400, 3),
    "ideal": (400, 3),
    "fins-resolved": (60, 2),
    "fins-linear": (400, 3),
    "fins-linear-resolved": (60, 2),
}
INFO_KEYS = (
    "t",
    "position",
    "reference",
    "error",
    "velocity",
    "tau",
    "current",
    "command",
    "heading",
)

PPO_YAML = """
BAUV-Lemniscate-v0:
  total_timesteps: 1024
  n_envs: 4
  vec_env: native
  action_repeat: 2
  n_steps: 64
  batch_size: 128
  n_epochs: 2
  policy_kwargs: {net_arch: [16, 16], log_std_init: -1.0}
  env_kwargs: {random_offset: 0.5}
  env_mix: [{}, {current: gauss-markov}]
  eval_freq: 1024
  n_eval_seeds: 1
  eval_env_ids: [BAUV-Lemniscate-v0]
"""


def _hash(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def classical_metrics() -> list[dict]:
    from agents.evaluation import evaluate

    records, _ = evaluate(list(CLASSICAL), list(GOLDEN_ENV_IDS), list(SEEDS), progress=False)
    # float() keeps every bit through JSON (repr of a double round-trips)
    return [{k: (float(v) if isinstance(v, float) else v) for k, v in r.items()} for r in records]


def _actions(steps: int, n: int | None) -> np.ndarray:
    rng = np.random.default_rng(12345)
    shape = (steps, 4) if n is None else (steps, n, 4)
    # beyond [-1, 1] on purpose: the clipping is part of the behaviour
    return rng.uniform(-1.3, 1.3, shape)


def single_env_hash(actuator: str, **env_kwargs) -> str:
    import bauv_env

    steps, _ = ROLLOUT[actuator]
    env = bauv_env.make("BAUV-LemniscateCurrent-v0", actuator=actuator, **env_kwargs)
    obs, info = env.reset(seed=7)
    parts = [obs, *(info[k] for k in INFO_KEYS)]
    for a in _actions(steps, None):
        obs, reward, terminated, truncated, info = env.step(a)
        parts += [obs, reward, float(terminated), float(truncated), *(info[k] for k in INFO_KEYS)]
    return _hash(*parts)


def vector_env_hash(actuator: str, **env_kwargs) -> str:
    import gymnasium as gym

    import bauv_env  # noqa: F401

    steps, n = ROLLOUT[actuator]
    venv = gym.make_vec(
        "BAUV-LemniscateCurrent-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        actuator=actuator,
        **env_kwargs,
    )
    obs, info = venv.reset(seed=7)
    parts = [obs, *(info[k] for k in INFO_KEYS)]
    for a in _actions(steps, n):
        obs, reward, terminated, truncated, info = venv.step(a)
        parts += [obs, reward, terminated, truncated, *(info[k] for k in INFO_KEYS)]
    return _hash(*parts)


def ppo_policy_hash() -> str:
    """Train 1024 steps (seed 0) through ``train.py train`` and hash the saved policy."""
    with tempfile.TemporaryDirectory() as tmp:
        hp = Path(tmp) / "hp.yml"
        hp.write_text(PPO_YAML)
        out = Path(tmp) / "run"
        env = {
            **os.environ,
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "PYTHONPATH": str(ROOT),
        }
        cmd = [
            sys.executable,
            str(ROOT / "train.py"),
            "train",
            "--env",
            "BAUV-Lemniscate-v0",
            "--out",
            str(out),
            "--hyperparams",
            str(hp),
            "--seed",
            "0",
            "--quiet",
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr[-3000:])
        from stable_baselines3 import PPO

        model = PPO.load(out / "model.zip", device="cpu")
        state = model.policy.state_dict()
        return _hash(*(state[k].detach().cpu().numpy() for k in sorted(state)))


def record() -> dict:
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    return {
        "recorded_on": commit,
        "classical_metrics": classical_metrics(),
        "single_env": {a: single_env_hash(a) for a in ACTUATORS},
        "vector_env": {a: vector_env_hash(a) for a in ACTUATORS},
        "ppo_policy": ppo_policy_hash(),
    }


if __name__ == "__main__":
    GOLDEN.write_text(json.dumps(record(), indent=1) + "\n")
    print(f"wrote {GOLDEN}")
