"""One evaluation for every agent, classical or learned, over two rollout loops.

:func:`rollout` runs one episode on a single env; :func:`rollout_batch` runs many at once on
the native vector env (sub-env i seeded s is the single env seeded s, bit for bit), with the
agent acting on the batch of observations. Both give the same :class:`Trajectory`, bit for
bit, for every agent (tests/test_batched_evaluation.py), and :func:`evaluate` uses the
batched loop unless told otherwise (``batch_size=None``).

Common random numbers: for a given seed every agent meets the same current realisation and the
same start, because the env draws both from ``reset(seed=seed)`` before the agent acts, and
agents draw nothing from the env's RNG.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np

import bauv_env
from bauv_env import metric_table
from bauv_env.step_response import SetPoint, set_point_of
from bauv_env.validation import integer

from .base import unwrap
from .progress import Progress
from .registry import make_agent

__all__ = [
    "DEFAULT_BATCH_SIZE",
    "MAX_BATCH_SIZE",
    "Trajectory",
    "rollout",
    "rollout_batch",
    "make_vector_env",
    "score",
    "evaluate",
    "parse_agent_spec",
]

#: Episodes :func:`evaluate` runs at once by default. The vector env's cost per env-step still
#: falls between 256 and 1024 sub-envs (the PID agent on BAUV-Lemniscate-v0, measured back to
#: back: 37 episodes/s at 256, 65 at 1024); a batch's trajectories take 0.37 MB per episode of
#: 2 011 steps until they are scored (``make bench``: 0.93 GB peak at 1000 episodes).
DEFAULT_BATCH_SIZE = 1024
#: The most episodes run at once (as ``--n-envs`` for training).
MAX_BATCH_SIZE = 4096

# what a trajectory samples at t_0..t_N (from the info of reset and of every step)
_SAMPLED = ("t", "reference", "position", "error", "current", "heading")


@dataclass
class Trajectory:
    """What one episode recorded: N steps, N + 1 samples of the state.

    ``t``, ``reference``, ``position``, ``error``, ``current``, ``heading``: samples at
    t_0..t_N; ``command`` (normalised, clipped) and ``tau`` (delivered, N and N m) are held over
    each step, so they have N rows. ``set_point`` is the task's set point, read from the env's
    reference when the episode ran (``config.reference.set_point``), or None for a tracking task.
    """

    agent: str
    env_id: str
    seed: int
    t: np.ndarray
    reference: np.ndarray
    position: np.ndarray
    error: np.ndarray
    current: np.ndarray
    heading: np.ndarray
    command: np.ndarray
    tau: np.ndarray
    reward: np.ndarray
    terminated: bool
    capacities: np.ndarray = field(repr=False)
    set_point: SetPoint | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: v for k, v in asdict(self).items() if isinstance(v, np.ndarray)}


def rollout(
    env,
    agent,
    seed: int,
    *,
    agent_name: str = "agent",
    env_id: str | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
) -> Trajectory:
    """Run one deterministic episode of ``agent`` on ``env`` from ``reset(seed=seed)``."""
    base = unwrap(env)
    obs, info = env.reset(seed=int(seed), options=options)
    agent.reset()
    rows = {k: [info[k]] for k in _SAMPLED}
    commands, taus, rewards = [], [], []
    terminated = truncated = False
    state, episode_start = None, np.ones((1,), dtype=bool)
    steps = 0
    while not (terminated or truncated):
        action, state = agent.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        episode_start = np.zeros((1,), dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        for k in rows:
            rows[k].append(info[k])
        commands.append(info["command"])
        taus.append(info["tau"])
        rewards.append(reward)
        steps += 1
        if max_steps is not None and steps >= max_steps:
            break
    return Trajectory(
        agent=agent_name,
        env_id=env_id or (env.spec.id if env.spec else "BAUV"),
        seed=int(seed),
        **{k: np.asarray(v, dtype=float) for k, v in rows.items()},
        command=np.asarray(commands, dtype=float),
        tau=np.asarray(taus, dtype=float),
        reward=np.asarray(rewards, dtype=float),
        terminated=bool(terminated),
        capacities=np.asarray(base.capacities, dtype=float),
        set_point=set_point_of(base.config.reference),
    )


def make_vector_env(env_id: str, num_envs: int, env_kwargs: dict | None = None):
    """The native vector env of ``env_id`` with ``num_envs`` sub-envs, truncating each episode
    where :func:`bauv_env.make` truncates the single env (one period of the reference the
    ``env_kwargs`` define)."""
    kwargs = dict(env_kwargs or {})
    steps = bauv_env.episode_steps(**{**bauv_env.ENV_IDS[env_id], **kwargs})
    return gym.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        max_episode_steps=steps,
        **kwargs,
    )


def rollout_batch(
    venv,
    agent,
    seeds,
    *,
    agent_name: str = "agent",
    env_id: str | None = None,
    max_steps: int | None = None,
) -> list[Trajectory]:
    """Run one deterministic episode per sub-env of the native vector env ``venv`` at once.

    Sub-env i starts from ``seeds[i]`` (the single env's ``reset(seed=seeds[i])``, bit for bit)
    and ``agent`` acts on the batch of observations, one controller state per row. Returns
    one :class:`Trajectory` per seed, in the order of ``seeds``, each equal to what
    :func:`rollout` records for that seed.

    The vector env autoresets in gymnasium's NEXT_STEP mode: the step that ends a sub-env's
    episode returns its final observation and info, and its next step starts a new episode.
    Each sub-env is recorded up to and including the step that ended its episode, and nothing
    after. Until every episode has ended, a finished sub-env is stepped on (the vector env
    steps all together): the agent is given a zero observation for it, marked as an episode
    start, and what that sub-env returns is not recorded.
    """
    base = venv.unwrapped
    n = base.num_envs
    seeds = [int(s) for s in seeds]
    if len(seeds) != n:
        raise ValueError(f"need one seed per sub-env: {n} sub-envs, got {len(seeds)} seeds")
    horizon = base.max_episode_steps  # the vector env truncates every episode there
    if max_steps is not None:
        horizon = min(horizon, integer("max_steps", max_steps, minimum=1))
    obs, info = venv.reset(seed=seeds)
    agent.reset()
    # arrays (step, sub-env, ...) with room for the longest episode
    sampled = {k: np.empty((horizon + 1,) + np.shape(info[k])) for k in _SAMPLED}  # t_0..t_N
    held = {k: np.empty((horizon, n, 4)) for k in ("command", "tau")}  # over each step
    held["reward"] = np.empty((horizon, n))
    for k in _SAMPLED:
        sampled[k][0] = info[k]
    length = np.zeros(n, dtype=np.int64)  # steps of each sub-env's episode, once it ended
    ended_terminated = np.zeros(n, dtype=bool)
    running = np.ones(n, dtype=bool)
    episode_start = np.ones(n, dtype=bool)
    steps = 0
    while running.any():
        action, _ = agent.predict(obs, episode_start=episode_start, deterministic=True)
        obs, reward, terminated, truncated, info = venv.step(action)
        for k in _SAMPLED:
            sampled[k][steps + 1] = info[k]
        held["command"][steps] = info["command"]
        held["tau"][steps] = info["tau"]
        held["reward"][steps] = reward
        steps += 1
        ends = running & (terminated | truncated)
        if steps >= horizon:  # max_steps (the vector env truncates at its own horizon)
            ends = running.copy()
        length[ends] = steps
        ended_terminated[ends] = terminated[ends]
        running &= ~ends
        obs[~running] = 0.0  # finished: a final or a next episode's observation, not acted on
        episode_start = ~running
    # copies (sub-env, step, ...) of what was recorded: row i is sub-env i's trajectory, laid
    # out in memory as rollout's arrays; one key at a time, each time-major buffer freed in turn
    for k in sampled:
        sampled[k] = np.ascontiguousarray(sampled[k][: steps + 1].swapaxes(0, 1))
    for k in held:
        held[k] = np.ascontiguousarray(held[k][:steps].swapaxes(0, 1))
    capacities = np.asarray(base.capacities, dtype=float)
    set_point = set_point_of(base.config.reference)
    env_id = env_id or (venv.spec.id if venv.spec else "BAUV")
    trajectories = []
    for i, seed in enumerate(seeds):
        end = length[i]
        trajectories.append(
            Trajectory(
                agent=agent_name,
                env_id=env_id,
                seed=seed,
                **{k: v[i, : end + 1] for k, v in sampled.items()},  # contiguous views
                **{k: v[i, :end] for k, v in held.items()},
                terminated=bool(ended_terminated[i]),
                capacities=capacities.copy(),
                set_point=set_point,
            )
        )
    return trajectories


def score(traj: Trajectory) -> dict:
    """The evaluation record of one episode: who, then every metric of the table, then whether
    the episode failed.

    The metrics, their order, units and definitions are :data:`bauv_env.metric_table.METRICS`
    (:func:`bauv_env.metric_table.compute`): the tracking metrics of every episode, and the
    step response (``step_*``) of a set-point task. Among them ``saturation`` is the delivered
    force at capacity and ``command_saturation`` the agent's command at its limit (with the fins
    the delivered force saturates below the nominal capacity at low inflow speed, so the
    command is the quantity an agent controls).
    """
    record = {"agent": traj.agent, "env_id": traj.env_id, "seed": traj.seed}
    record.update(metric_table.compute(traj))
    record["terminated"] = traj.terminated
    return record


def parse_agent_spec(spec: str) -> tuple[str, dict]:
    """``"pid"`` -> ("pid", {}); ``"ppo=runs/ppo"`` -> ("ppo", {"path": "runs/ppo"})."""
    name, _, path = spec.partition("=")
    return name, ({"path": path} if path else {})


def evaluate(
    agents,
    env_ids,
    seeds,
    *,
    env_kwargs: dict | None = None,
    progress: bool = True,
    keep_trajectories: bool = False,
    batch_size: int | None = DEFAULT_BATCH_SIZE,
):
    """Score every agent on every env id and seed; returns (records, trajectories).

    ``agents`` is a list of specs (``"pid"``, ``"ppo=PATH"``) or (name, options) pairs. Each
    agent is built once per env id (on the single env) and reset before each episode or
    batch. ``batch_size`` episodes run at once on the native vector env
    (:func:`rollout_batch`, seeds in groups of that many, in their order) for every agent that
    acts on batches (``agent.batched``: the built-in ones); ``None``, and any other agent, runs
    them one at a time on the single env (:func:`rollout`). Both give the same records, in the
    same order (env id, then agent, then seed), bit for bit.
    """
    specs = [parse_agent_spec(a) if isinstance(a, str) else tuple(a) for a in agents]
    seeds = [int(s) for s in seeds]
    if batch_size is not None:
        batch_size = integer("batch_size", batch_size, minimum=1, maximum=MAX_BATCH_SIZE)
    records, trajectories = [], []
    total = len(specs) * len(env_ids) * len(seeds)
    with Progress(total, "evaluate", "episodes", enabled=progress) as bar:
        for env_id in env_ids:
            episodes = _Episodes(env_id, env_kwargs, batched=batch_size is not None)
            try:
                for name, options in specs:
                    agent = make_agent(name, episodes.env, **options)
                    for group in _groups(seeds, batch_size):
                        seeds_text = (
                            f"seed {group[0]}" if len(group) == 1 else f"seeds {group[0]}.."
                        )
                        bar.note(f"{env_id} {name} {seeds_text}")
                        for traj in episodes.run(agent, name, group):
                            records.append(score(traj))
                            if keep_trajectories:
                                trajectories.append(traj)
                        bar.update(len(group))
            finally:
                episodes.close()
    return records, trajectories


def _groups(seeds: list[int], batch_size: int | None) -> list[list[int]]:
    """The seeds in the groups that run together, in their order: one each without a batch."""
    size = 1 if batch_size is None else batch_size
    return [seeds[i : i + size] for i in range(0, len(seeds), size)]


class _Episodes:
    """The episodes of one env id: batched on vector envs (one per group size, made once) for
    an agent that acts on batches (``agent.batched``, :mod:`agents.base`), else one at a time
    on its single env, on which every agent is built."""

    def __init__(self, env_id: str, env_kwargs: dict | None, *, batched: bool):
        self.env_id, self.env_kwargs, self.batched = env_id, env_kwargs, batched
        self.env = bauv_env.make(env_id, **(env_kwargs or {}))
        self.venvs = {}

    def run(self, agent, name: str, seeds: list[int]) -> list[Trajectory]:
        if not (self.batched and getattr(agent, "batched", False)):
            return [
                rollout(self.env, agent, seed, agent_name=name, env_id=self.env_id)
                for seed in seeds
            ]
        n = len(seeds)
        if n not in self.venvs:
            self.venvs[n] = make_vector_env(self.env_id, n, self.env_kwargs)
        return rollout_batch(self.venvs[n], agent, seeds, agent_name=name, env_id=self.env_id)

    def close(self) -> None:
        self.env.close()
        for venv in self.venvs.values():
            venv.close()
