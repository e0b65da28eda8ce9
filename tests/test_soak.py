"""Soak: more than 10^6 random-action steps across every env id and actuator mode, through the
vector env, with finite observations and rewards and no memory growth (issue 17)."""

import ctypes
import ctypes.util
import resource

import numpy as np
import pytest

import bauv_env
from bauv_env.vector_env import BAUVVectorEnv

# (mode, num_envs, steps): 9 ids x 2 modes x 1024 x 56 = 1.03 M steps, plus the
# time-resolved fins (~40x slower a step) on fewer. A reset with a current costs ~2 ms a
# sub-env (its Gauss-Markov series), so the batches stay at 1024.
RUNS = [("fins", 1024, 56), ("ideal", 1024, 56), ("fins-resolved", 32, 20)]
# Growth of the peak resident memory allowed after the first batch, MB: one batch's tables
# are ~45 MB and are replaced by the next; a leak of a few bytes a step would show here.
MAX_GROWTH_MB = 64


def _soak(env_id, mode, n, steps, rng):
    kwargs = dict(bauv_env.ENV_IDS[env_id], actuator=mode)
    if kwargs["current"] == "none":
        kwargs["max_episode_steps"] = 60  # exercise the autoreset (cheap without a current)
    venv = BAUVVectorEnv(num_envs=n, **kwargs)
    obs, _ = venv.reset(seed=int(rng.integers(2**31)))
    assert np.isfinite(obs).all()
    for _ in range(steps):
        actions = rng.uniform(-1.5, 1.5, (n, 4)).astype(np.float32)  # clipped past +-1
        obs, reward, terminated, truncated, info = venv.step(actions)
        assert np.isfinite(obs).all() and np.isfinite(reward).all(), (env_id, mode)
        assert not terminated.any(), (env_id, mode)  # random actions stay within max_error
    return n * steps


def _trim() -> None:
    """Hand the allocator's freed pages back to the system (glibc's malloc_trim), so that the
    peak measures what is held, not the C heap's fragmentation after a batch's tables are
    freed (measured: 68-78 MB of growth without it, 50 MB with it, over 9 env ids)."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KB on Linux


@pytest.mark.slow
def test_a_million_random_steps_stay_finite_in_bounded_memory():
    rng = np.random.default_rng(17)
    total, baseline = 0, None
    for mode, n, steps in RUNS:
        for env_id in bauv_env.ENV_IDS:
            total += _soak(env_id, mode, n, steps, rng)
            _trim()
            if baseline is None:
                baseline = _peak_mb()
    assert total >= 10**6
    assert _peak_mb() - baseline <= MAX_GROWTH_MB
