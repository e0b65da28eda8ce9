"""The training envs: BAUV envs as a stable-baselines3 VecEnv, and the action repeat.

The wrapper stack, written out once (:func:`make_train_env`)::

    N BAUV envs (native batched env: BAUVBatchVecEnv, one BAUVVectorEnv for the whole env
                 mix; or DummyVecEnv / SubprocVecEnv of bauv_env.make, each in ActionRepeat)
      -> VecMonitor (episode returns in raw reward units, for the learning curve)
      -> VecNormalize and PPO (added by agents.training)
"""

from __future__ import annotations

import sys

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

import bauv_env
from bauv_env.currents import CURRENT_MODES
from bauv_env.scenario import Scenario
from bauv_env.task import check_task_keywords
from bauv_env.validation import choice, integer
from bauv_env.vector_env import BAUVVectorEnv
from bauv_env.wrappers import ActionRepeat  # moved there: the zoo's env_wrapper names it

from .hyperparams import parse_env_kwargs
from .residual import ResidualAction, ResidualBase

__all__ = ["BAUVBatchVecEnv", "ActionRepeat", "MakeEnv", "make_train_env", "check_repeat"]


def check_repeat(action_repeat) -> int:
    """``action_repeat`` as an int >= 1 (TypeError or ValueError otherwise)."""
    return integer("action_repeat", action_repeat, minimum=1)


# What the groups of one native vector env may differ in: each sub-env gets its group's start
# mode (the vector env's per-sub-env start list) and its current (a Scenario(current=...)).
MERGEABLE_KWARGS = ("start", "current")


def _merged(groups) -> dict | None:
    """The kwargs of ONE native vector env that runs every group's sub-envs, in order, as the
    groups' own vector envs would; None if the groups differ in more than :data:`MERGEABLE_KWARGS`.

    The first group's current is the env's; a sub-env of a group with another current gets
    ``Scenario(current=...)``, which draws the same current from the same (main) stream as an env
    made with that current (bauv_env.task.draw_current with the scenario's spec). A scenario
    the groups carry is kept only where every group has the same current (else: None).
    """
    first = groups[0][1]

    def others(kw):
        return {k: v for k, v in kw.items() if k not in MERGEABLE_KWARGS}

    rest = others(first)
    for _, kw in groups[1:]:
        other = others(kw)
        try:
            if other.keys() != rest.keys() or any(
                other[k] is not v and not bool(other[k] == v) for k, v in rest.items()
            ):
                return None
        except (TypeError, ValueError):  # values that do not compare (arrays): one env per group
            return None
    starts = [kw.get("start", "rest") for n, kw in groups for _ in range(n)]
    currents = [kw.get("current", "none") for n, kw in groups for _ in range(n)]
    if not all(isinstance(c, str) and c in CURRENT_MODES for c in currents) or not all(
        isinstance(s, str) for s in starts
    ):
        return None  # the per-group path names the bad value as it always has
    base = first.get("current", "none")
    merged = {**rest, "start": starts, "current": base}
    if any(c != base for c in currents):
        if rest.get("scenario") is not None:
            return None  # a scenario would have to carry each group's current too
        merged["scenario"] = [None if c == base else Scenario(current=c) for c in currents]
    return merged


def _groups(envs, env_kwargs) -> list[tuple[int, dict]]:
    """``envs`` as (number of envs, env kwargs) groups, checked (see BAUVBatchVecEnv)."""
    if isinstance(envs, (int, np.integer, bool, np.bool_)):
        return [(integer("envs", envs, minimum=1), env_kwargs)]
    if env_kwargs:
        raise TypeError("env kwargs go with a number of envs; with groups, give them per group")
    if isinstance(envs, (str, bytes)) or not hasattr(envs, "__iter__"):
        raise TypeError(f"envs must be an int or a list of (int, dict) groups, got {envs!r}")
    groups = []
    for j, group in enumerate(envs):
        if not (isinstance(group, (tuple, list)) and len(group) == 2):
            raise TypeError(f"envs[{j}] must be a (number of envs, env kwargs) pair, got {group!r}")
        n, kwargs = group
        if kwargs is not None and not isinstance(kwargs, dict):
            raise TypeError(f"envs[{j}]'s env kwargs must be a dict, got {kwargs!r}")
        groups.append((integer(f"envs[{j}]", n, minimum=1), dict(kwargs or {})))
    if not groups:
        raise ValueError("envs must hold at least one group, got an empty list")
    return groups


class BAUVBatchVecEnv(VecEnv):
    """SB3 ``VecEnv`` over one or more native batched BAUV envs (:mod:`bauv_env.vector_env`).

    The native env steps N vehicles in one array computation (measured 16 k env-steps/s at
    N = 8 against 3 k for N single envs in a DummyVecEnv on this 2-core machine), which makes
    PPO's rollouts several times cheaper. It autoresets in gymnasium's NEXT_STEP mode, while SB3
    expects the first observation of the next episode in the step that ends one (with the last
    one in ``info["terminal_observation"]``): this adapter resets a finished sub-env at once,
    through ``reset(options={"reset_mask": ...})`` (the same draws, from the same per-env RNG,
    as a single ``BAUVEnv.reset()``), so that sub-env i follows the episodes of a single env seeded
    ``seed + i`` (``tests/test_ppo.py`` checks this against DummyVecEnv) as long as episodes end
    on a repeat boundary (see ``action_repeat``: the mix's 1 200-step episodes do, the
    figure-eight's 2 011 and the helix's 838 do not).

    Use it as any SB3 VecEnv (``gym.make_vec(..., vectorization_mode="vector_entry_point")``
    gives a gymnasium ``VectorEnv``, which SB3 does not take)::

        from stable_baselines3 import PPO
        from agents.train_env import BAUVBatchVecEnv

        venv = BAUVBatchVecEnv("BAUV-Lemniscate-v0", 32, current="gauss-markov")
        model = PPO("MlpPolicy", venv).learn(100_000)

    Parameters
    ----------
    env_id : str
        A registered BAUV id (its registry kwargs are the defaults).
    envs : int or list of (int, dict)
        The number of envs (with ``env_kwargs``), or (number of envs, env kwargs) per group;
        e.g. half the envs with a current, half without.
    action_repeat : int
        Control steps each action is held for; the reward is the sum over them (see
        :class:`ActionRepeat`). An episode that ends inside a repeat is reset at once and the
        rest of the repeat runs on the new episode with the held action (fewer than
        ``action_repeat`` control steps from its start; the DummyVecEnv path instead starts
        the new episode with the next action). It happens after a failure, and at every time
        limit that is not a whole number of repeats: on ``BAUV-ReferenceMix-v0`` (1 200 steps,
        ``compare``'s training env) never at the time limit; on the figure-eight (2 011 steps,
        3 past a multiple of 4) and the helix (838, 2 past) the first 3 or 2 control steps of
        each new episode run on the previous episode's held action, and a new episode's
        decisions are 1-3 steps off the grid an evaluation decides on. Known, not fixed: the
        native vector env cannot hold one sub-env still while the others step.
    merge_groups : bool
        Run groups that differ only in ``start`` and ``current`` (the training mix of
        ``ppo.yml``) as ONE native vector env (default), with a start mode and a scenario
        ``Scenario(current=...)`` per sub-env: one batched call per control step instead of one
        per group, and the same numbers, sub-env for sub-env (``tests/test_train_mix.py``).
        False, or groups that differ in anything else: one native vector env per group.

    Attributes
    ----------
    groups : list of (int, dict)
        The groups as given, each with its env kwargs (the env id's defaults included).
    sub_env_kwargs : list of dict
        Each sub-env's env kwargs (its group's), in order: group 0's sub-envs first.
    vector_envs : list of BAUVVectorEnv
        The native vector envs stepped: one, or one per group. ``get_attr`` and
        ``env_method`` reach the one that holds a sub-env (a merged env's ``config`` is group
        0's; ``starts`` and ``scenarios`` hold each sub-env's start mode and scenario).
    """

    def __init__(
        self,
        env_id: str,
        envs=1,
        action_repeat: int = 1,
        merge_groups: bool = True,
        residual: dict | None = None,
        **env_kwargs,
    ):
        defaults = bauv_env.ENV_IDS[choice("env_id", env_id, bauv_env.ENV_IDS)]
        groups = _groups(envs, env_kwargs)
        self.action_repeat = check_repeat(action_repeat)
        resolved = []
        for n, kwargs in groups:
            check_task_keywords("BAUVBatchVecEnv", kwargs)
            resolved.append((n, {**defaults, **kwargs}))
        # The groups as given (defaults included), and each sub-env's kwargs, in order.
        self.groups = resolved
        self.sub_env_kwargs = [kw for n, kw in resolved for _ in range(n)]
        merged = _merged(resolved) if merge_groups and len(resolved) > 1 else None
        if merged is not None:
            # the groups differ only in start and current, which do not change the episode
            steps = bauv_env.episode_steps(**resolved[0][1])
            n = len(self.sub_env_kwargs)
            self.vector_envs = [BAUVVectorEnv(num_envs=n, max_episode_steps=steps, **merged)]
        else:
            self.vector_envs = []
            for n, kw in resolved:
                steps = bauv_env.episode_steps(**kw)
                self.vector_envs.append(BAUVVectorEnv(num_envs=n, max_episode_steps=steps, **kw))
        first = self.vector_envs[0]
        for g in self.vector_envs[1:]:
            if g.single_observation_space.shape != first.single_observation_space.shape:
                raise ValueError(
                    "the groups of envs must share one observation layout (n_preview, "
                    f"observe_current), got {[g.layout.size for g in self.vector_envs]} entries"
                )
        self.render_mode = None
        self._sizes = [g.num_envs for g in self.vector_envs]
        self._offsets = np.cumsum([0] + self._sizes)
        super().__init__(
            sum(self._sizes), first.single_observation_space, first.single_action_space
        )
        self.layout = first.layout
        self._actions = None
        # a residual run's base agent, one per native vector env (agents.residual): the
        # actions given to step are then residuals, added to its action every control step
        self.residual = residual
        self._bases = [
            None if residual is None else ResidualBase(g, residual) for g in self.vector_envs
        ]

    def reset(self):
        obs = []
        for g, base, start in zip(self.vector_envs, self._bases, self._offsets, strict=False):
            seeds = self._seeds[start : start + g.num_envs]
            seed = None if seeds[0] is None else [int(s) for s in seeds]
            o, _ = g.reset(seed=seed)
            obs.append(o)
            if base is not None:  # every row starts an episode
                base.observe(o)
                base.restart()
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs).astype(np.float32)

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def _step_group(self, g, base, a):
        """Step native vector env ``g`` ``action_repeat`` times with action (or, in a residual
        run, residual) ``a``; ``base`` is its base agent (agents.residual.ResidualBase) or None."""
        n = g.num_envs
        total = np.zeros(n)
        done = np.zeros(n, dtype=bool)
        infos = [{} for _ in range(n)]
        for _ in range(self.action_repeat):
            o, r, term, trunc, _ = g.step(a if base is None else base.action(a))
            live = ~done
            total[live] += r[live]
            ended = (term | trunc) & live
            if ended.any():
                for i in np.flatnonzero(ended):
                    infos[i]["terminal_observation"] = o[i].astype(np.float32)
                    infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                # SB3 semantics: reset now (BAUVVectorEnv would reset on its next step);
                # the observation returned is then that of the new episode.
                o, _ = g.reset(options={"reset_mask": ended})
            if base is not None:
                base.observe(o)
                if ended.any():
                    base.restart(ended)
            done |= ended
        return o, total, done, infos

    def step_wait(self):
        obs, rewards, dones, infos = [], [], [], []
        for g, base, start in zip(self.vector_envs, self._bases, self._offsets, strict=False):
            o, r, d, info = self._step_group(g, base, self._actions[start : start + g.num_envs])
            obs.append(o)
            rewards.append(r)
            dones.append(d)
            infos.extend(info)
        return (
            np.concatenate(obs).astype(np.float32),
            np.concatenate(rewards).astype(np.float32),
            np.concatenate(dones),
            infos,
        )

    def close(self):
        for g in self.vector_envs:
            g.close()

    def get_attr(self, attr_name, indices=None):
        idx = self._get_indices(indices)
        if attr_name == "render_mode":
            return [None for _ in idx]
        return [getattr(self._group_of(i), attr_name) for i in idx]

    def set_attr(self, attr_name, value, indices=None):
        for i in self._get_indices(indices):
            setattr(self._group_of(i), attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [
            getattr(self._group_of(i), method_name)(*args, **kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]

    def _group_of(self, i):
        """The native vector env that holds sub-env i."""
        return self.vector_envs[int(np.searchsorted(self._offsets, i, side="right")) - 1]


class MakeEnv:
    """A picklable env factory (SubprocVecEnv sends it to its workers)."""

    def __init__(
        self, env_id: str, kwargs: dict, action_repeat: int = 1, residual: dict | None = None
    ):
        self.env_id, self.kwargs, self.action_repeat = env_id, kwargs, action_repeat
        self.residual = residual

    def __call__(self):
        env = bauv_env.make(self.env_id, **self.kwargs)
        if self.residual is not None:  # the base agent acts every control step, inside
            env = ResidualAction(env, **self.residual)
        return ActionRepeat(env, self.action_repeat) if self.action_repeat > 1 else env


def _split(n_envs: int, n_groups: int) -> list[int]:
    if n_envs < n_groups:
        raise ValueError(f"n_envs must be >= the {n_groups} env_mix groups, got {n_envs}")
    base, extra = divmod(n_envs, n_groups)
    return [base + (g < extra) for g in range(n_groups)]


def make_train_env(env_id: str, n_envs: int, hp: dict, *, merge_groups: bool = True):
    """The training VecEnv (before VecNormalize): ``n_envs`` envs of ``env_id``.

    The envs are split evenly over ``hp["env_mix"]`` groups, each with ``hp["env_kwargs"]``
    updated by its group's kwargs, each action held for ``hp["action_repeat"]`` control steps;
    ``hp["vec_env"]`` picks the native batched env (default),
    ``dummy`` (DummyVecEnv) or ``subproc`` (SubprocVecEnv) of ``bauv_env.make``. Wrapped in
    VecMonitor, so that episode returns are logged in raw reward units. ``merge_groups``:
    the native env runs groups that differ only in start and current as one vector env
    (:class:`BAUVBatchVecEnv`; False: one per group, as before, for comparison).
    """
    if env_id not in bauv_env.ENV_IDS:
        bauv_env.make(env_id)  # raises with the "did you mean"
    mix = hp["env_mix"]
    sizes = _split(int(n_envs), len(mix))
    groups = [
        (n, parse_env_kwargs({**hp["env_kwargs"], **(extra or {})}))
        for n, extra in zip(sizes, mix, strict=True)
    ]
    k = check_repeat(hp.get("action_repeat", 1))
    residual = hp.get("residual")
    if hp["vec_env"] == "native":
        venv = BAUVBatchVecEnv(
            env_id, groups, action_repeat=k, merge_groups=merge_groups, residual=residual
        )
    else:
        fns = [MakeEnv(env_id, kw, k, residual) for n, kw in groups for _ in range(n)]
        if hp["vec_env"] == "dummy":
            venv = DummyVecEnv(fns)
        else:
            start_method = "forkserver" if sys.platform != "win32" else "spawn"
            venv = SubprocVecEnv(fns, start_method=start_method)
    return VecMonitor(venv)
