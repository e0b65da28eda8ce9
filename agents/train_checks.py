"""The start-of-run checks of a training run: every input answered before anything allocates.

:func:`check_config` checks a :class:`agents.training.TrainConfig`'s own fields and
:func:`check_hyperparams` every value of the run's hyperparameters (env ids, counts bounded
where they drive an allocation, PPO's or SAC's coefficients, each env group's kwargs by building
the env once), so that a typo is found at the start and not at the first evaluation, 500 k
steps in.
:func:`resume_settings` checks a checkpoint's run state and the flags given with ``--resume``.
:func:`agents.training.train` runs them inside :func:`agents.usage.user_input`.
"""

from __future__ import annotations

import contextlib
import copy
import inspect
import json
import math

from stable_baselines3 import PPO, SAC
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.sac.policies import SACPolicy

import bauv_env
from bauv_env.validation import boolean, check_keywords, choice, integer, real

from .hyperparams import VEC_ENVS, eval_env_kwargs, load_hyperparams, parse_env_kwargs
from .report import check_output_folder
from .train_env import check_repeat
from .usage import UsageError

__all__ = [
    "check_config",
    "check_hyperparams",
    "resume_settings",
    "TRAINABLE_AGENTS",
    "RESUME_APPLIES",
    "MAX_N_ENVS",
    "MAX_ROLLOUT",
    "MAX_EVAL_SEEDS",
    "MAX_BUFFER",
    "algo_of",
]

# Bounds on what a run allocates, checked before it allocates. Each training env holds about
# 50 kB of state (measured: 1024 envs 0.3 GB, 4096 envs 0.45 GB); PPO's rollout buffer holds
# n_steps x n_envs transitions of about 200 bytes (observations, actions, values, ...); each
# evaluation seed is a whole episode at every evaluation. On a 2-core machine more envs than
# a few hundred bring no more speed.
MAX_N_ENVS = 4096
MAX_ROLLOUT = 2**22  # n_steps x n_envs: about 1 GB of rollout buffer
MAX_EVAL_SEEDS = 1000
# SAC's replay buffer: transitions of about 4 (2 n_obs + n_act + 3) bytes, 268 at the default
# 30 observation entries; 2^23 of them is about 2.2 GB.
MAX_BUFFER = 2**23
# Training seeds: numpy's global seed (SB3 sets it to seed + steps done on a resume) is 32-bit.
MAX_SEED = 2**31 - 1


def _optional(check, name, value, **kw):
    return None if value is None else check(name, value, **kw)


def _mapping(name, value) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a mapping, got {type(value).__name__} {value!r}")
    return value


def _id_list(name, value) -> list:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{name} must be a non-empty list of env ids, got {value!r}")
    return [choice(f"{name} entry", v, bauv_env.ENV_IDS) for v in value]


# What `train.py train --agent` trains: PPO, a PPO residual on a classical agent, or SAC.
TRAINABLE_AGENTS = ("ppo", "residual-ppo", "sac")


def algo_of(agent: str) -> str:
    """The algorithm (and hyperparameter file) of a trainable agent: ``"sac"`` or ``"ppo"``."""
    return "sac" if agent == "sac" else "ppo"


def check_config(cfg) -> None:
    """Check a :class:`TrainConfig`'s own fields (ValueError or TypeError naming the field)."""
    choice("env_id", cfg.env_id, bauv_env.ENV_IDS)
    choice("agent", cfg.agent, TRAINABLE_AGENTS)
    if cfg.base is not None or cfg.authority is not None:
        if cfg.agent != "residual-ppo":
            raise UsageError(
                f"--base and --authority configure a residual run: give --agent residual-ppo "
                f"with them (got --agent {cfg.agent})"
            )
        if cfg.resume:
            raise UsageError("a resumed run keeps its residual settings: no --base/--authority")
        from .residual import check_residual

        spec = {"base": cfg.base, "authority": cfg.authority}
        check_residual({k: v for k, v in spec.items() if v is not None})
    _optional(integer, "seed", cfg.seed, minimum=0, maximum=MAX_SEED)
    for name in ("total_timesteps", "n_envs", "eval_freq"):
        _optional(integer, name, getattr(cfg, name), minimum=1)
    for name in ("resume", "overwrite", "allow_pickle", "progress"):
        boolean(name, getattr(cfg, name))
    if cfg.resume and cfg.overwrite:
        raise UsageError(
            "--resume continues the run in the folder and --overwrite replaces it: give one"
        )
    integer("torch_threads", cfg.torch_threads, minimum=1)
    if cfg.randomise is not None:
        from bauv_env.protocol import list_protocols, load_protocol

        if cfg.resume:
            raise UsageError(
                "--randomise sets a new run's training distribution; a resumed run keeps its "
                "own: give one of --randomise and --resume"
            )
        choice("randomise protocol", cfg.randomise, list_protocols())
        load_protocol(cfg.randomise).distribution("train")  # it has a training distribution
    check_output_folder(cfg.out, "out")


# What a resume takes from the flags (the budget and the evaluation period); every other
# setting is the checkpoint's, and a flag that would change it is refused.
RESUME_APPLIES = ("total_timesteps", "eval_freq")


def _as_saved(value):
    """``value`` as the checkpoint's JSON holds it (tuples as lists, classes as strings)."""
    return json.loads(json.dumps(value, default=str))


def resume_settings(cfg, state: dict, where: str) -> tuple[dict, int]:
    """(hyperparameters, seed) of a resumed run: the checkpoint's, with ``total_timesteps`` and
    ``eval_freq`` from ``cfg`` where given (:data:`RESUME_APPLIES`).

    The run state must be complete (``where`` names its file), the env id the checkpoint's,
    and ``cfg.seed``, ``cfg.n_envs`` and ``cfg.hyperparams``, where given, must agree with the
    checkpoint's: a resumed run keeps its settings, so a flag that would change one is a
    :class:`UsageError` naming it, not silently ignored.
    """
    kinds = {"env_id": str, "seed": int, "hyperparams": dict}
    for key, kind in kinds.items():
        value = state.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise ValueError(
                f"{where} is incomplete: {key} must be a {kind.__name__} (the run's "
                f"{key.replace('_', ' ')}), got {value!r:.80}"
            )
    for key in ("wall_time_s", "n_updates", "sb3_num_timesteps"):
        if key in state:
            real(f"{where}: {key}", state[key], nonneg=True)
    for key in ("first_actions", "episodes", "replay_buffer_restarts"):
        if state.get(key) is not None and not isinstance(state[key], list):
            raise ValueError(f"{where}: {key} must be a list, got {state[key]!r:.80}")
    for step in state.get("replay_buffer_restarts") or []:
        integer(f"{where}: replay_buffer_restarts entry", step, minimum=0)
    if state["env_id"] != cfg.env_id:
        raise ValueError(
            f"the checkpoint {where} is for env id {state['env_id']!r}, got env_id={cfg.env_id!r} "
            f"(--env): a resumed run keeps its env"
        )
    saved = state.get("agent", "ppo")  # checkpoints before SAC are PPO's (residual or not)
    if saved not in TRAINABLE_AGENTS:
        raise ValueError(f"{where}: agent must be one of {TRAINABLE_AGENTS}, got {saved!r:.80}")
    if algo_of(saved) != algo_of(cfg.agent):
        raise UsageError(
            f"the checkpoint {where} is of a {algo_of(saved).upper()} run (--agent {saved}), got "
            f"--agent {cfg.agent}: a resumed run keeps its algorithm; resume it with --agent "
            f"{saved}"
        )
    hp, seed = copy.deepcopy(state["hyperparams"]), int(state["seed"])
    if cfg.agent == "residual-ppo" and not hp.get("residual"):
        raise UsageError(
            f"the checkpoint {where} is of a plain PPO run (no residual base agent), got --agent "
            "residual-ppo: a resumed run keeps its settings; resume it with --agent ppo"
        )
    conflicts = []
    if cfg.seed is not None and cfg.seed != seed:
        conflicts.append(f"--seed {cfg.seed} (the run's seed is {seed})")
    if cfg.n_envs is not None and cfg.n_envs != hp.get("n_envs"):
        conflicts.append(f"--n-envs {cfg.n_envs} (the run has {hp.get('n_envs')} envs)")
    if cfg.hyperparams is not None:
        given = _as_saved(load_hyperparams(cfg.env_id, cfg.hyperparams, algo=algo_of(cfg.agent)))
        skip = (*RESUME_APPLIES, "n_envs")  # the flags' own keys, checked apart
        differ = [
            k for k in sorted(set(given) | set(hp)) if k not in skip and given.get(k) != hp.get(k)
        ]
        if differ:
            shown = ", ".join(f"{k} {hp.get(k)!r} -> {given.get(k)!r}" for k in differ[:4])
            more = f" and {len(differ) - 4} more" if len(differ) > 4 else ""
            conflicts.append(f"--hyperparams (changes {shown}{more})")
    if conflicts:
        raise UsageError(
            f"--resume continues the run of {where} with its own settings, and "
            f"{'; '.join(conflicts)} would change them: a resume applies only "
            "--total-timesteps (the budget) and --eval-freq. Drop the other flags, or start a "
            "new run (--overwrite, or another --out)"
        )
    for name in RESUME_APPLIES:
        if getattr(cfg, name) is not None:
            hp[name] = int(getattr(cfg, name))
    return hp, seed


def check_hyperparams(env_id: str, hp: dict, algo: str = "ppo") -> None:
    """Check every value of a run's hyperparameters before the run allocates anything.

    Every env id (``eval_env_ids``), every count (positive ints, bounded where they drive an
    allocation: :data:`MAX_N_ENVS`, :data:`MAX_ROLLOUT`, :data:`MAX_BUFFER`,
    :data:`MAX_EVAL_SEEDS`), every PPO (``algo="sac"``: SAC) coefficient, and the env kwargs of
    each ``env_mix`` group and of the evaluation envs (each env is built once): a typo is
    answered at the start, not at the first evaluation.
    """
    for name in ("total_timesteps", "eval_freq"):
        integer(name, hp[name], minimum=1)
    n_envs = integer("n_envs", hp["n_envs"], minimum=1)
    if n_envs > MAX_N_ENVS:
        raise ValueError(
            f"n_envs must be <= {MAX_N_ENVS}, got {n_envs}: each training env holds about "
            f"50 kB of state and PPO's rollout buffer n_steps x n_envs transitions (so "
            f"{n_envs} envs would take {n_envs * 50e3 / 1e9:.1f} GB before the buffer), and "
            "more than a few hundred envs bring no more speed on a 2-core machine"
        )
    choice("vec_env", hp["vec_env"], VEC_ENVS)
    check_repeat(hp["action_repeat"])
    n_eval = integer("n_eval_seeds", hp["n_eval_seeds"], minimum=1)
    if n_eval > MAX_EVAL_SEEDS:
        raise ValueError(
            f"n_eval_seeds must be <= {MAX_EVAL_SEEDS}, got {n_eval}: each seed is a whole "
            "evaluation episode at every evaluation"
        )
    _id_list("eval_env_ids", hp["eval_env_ids"])
    algorithm, policy_base = (SAC, SACPolicy) if algo == "sac" else (PPO, ActorCriticPolicy)
    policy = hp["policy"]
    if isinstance(policy, str):
        choice("policy", policy, algorithm.policy_aliases)
    elif not (isinstance(policy, type) and issubclass(policy, policy_base)):
        raise TypeError(f"policy must be a policy name or class, got {policy!r}")
    normalize = _mapping("normalize", hp["normalize"])
    names = [n for n in inspect.signature(VecNormalize).parameters if n not in ("venv",)]
    check_keywords("normalize", normalize, names, error=ValueError)
    if algo == "sac":
        _check_sac(hp, n_envs)
    else:
        _check_ppo(hp, n_envs)
    _check_envs(env_id, hp, n_envs)


def _learning_rate(lr) -> None:
    """A number > 0, RL Zoo's ``'lin_<number>'`` (linear decay) or a schedule (a callable)."""
    if isinstance(lr, str):
        try:
            rate = float(lr[4:]) if lr.startswith("lin_") else None
        except ValueError:
            rate = None
        if rate is None or not (math.isfinite(rate) and rate > 0):
            raise ValueError(
                f"learning_rate must be a number > 0 or 'lin_<number>' (linear decay), got {lr!r}"
            )
    elif not callable(lr):
        real("learning_rate", lr, positive=True)


def _policy_kwargs(hp: dict, policy_class) -> None:
    policy_kwargs = _mapping("policy_kwargs", hp.get("policy_kwargs"))
    skip = ("self", "observation_space", "action_space", "lr_schedule")
    names = [n for n in inspect.signature(policy_class.__init__).parameters if n not in skip]
    check_keywords("policy_kwargs", policy_kwargs, names, error=ValueError)


def _check_ppo(hp: dict, n_envs: int) -> None:
    """PPO's own arguments (SB3 would answer some with an assertion deep in its constructor)."""
    n_steps = integer("n_steps", hp.get("n_steps", 2048), minimum=1)
    if n_steps * n_envs > MAX_ROLLOUT:
        raise ValueError(
            f"n_steps x n_envs must be <= {MAX_ROLLOUT}, got {n_steps} x {n_envs} = "
            f"{n_steps * n_envs}: PPO's rollout buffer holds that many transitions of about "
            "200 bytes each"
        )
    normalize_advantage = boolean("normalize_advantage", hp.get("normalize_advantage", True))
    lowest_batch = 2 if normalize_advantage else 1  # a one-sample advantage has no std
    integer("batch_size", hp.get("batch_size", 64), minimum=lowest_batch)
    if normalize_advantage and n_steps * n_envs < 2:
        raise ValueError(
            f"n_steps x n_envs must be >= 2 with normalize_advantage, got {n_steps} x {n_envs}"
        )
    integer("n_epochs", hp.get("n_epochs", 10), minimum=1)
    _learning_rate(hp.get("learning_rate", 3e-4))
    for name in ("gamma", "gae_lambda"):
        real(name, hp.get(name, 0.95), low=0.0, high=1.0)
    for name in ("clip_range", "max_grad_norm"):
        if not callable(hp.get(name)):
            real(name, hp.get(name, 0.5), positive=True)
    clip_vf = hp.get("clip_range_vf")
    if not callable(clip_vf):
        _optional(real, "clip_range_vf", clip_vf, positive=True)
    real("ent_coef", hp.get("ent_coef", 0.0))
    real("vf_coef", hp.get("vf_coef", 0.5), nonneg=True)
    boolean("use_sde", hp.get("use_sde", False))
    integer("sde_sample_freq", hp.get("sde_sample_freq", -1), minimum=-1)
    _optional(real, "target_kl", hp.get("target_kl"), positive=True)
    _policy_kwargs(hp, ActorCriticPolicy)
    from .training import ppo_kwargs  # training imports this module

    ppo_kwargs(hp)  # its own checks (schedules, activation names)


def _check_sac(hp: dict, n_envs: int) -> None:
    """SAC's own arguments, each with the value it must have (SB3 would answer some with an
    assertion or a shape error deep in its constructor, or at the first update)."""
    if hp.get("residual") is not None:
        raise ValueError(
            f"residual {hp['residual']!r}: a residual run trains a PPO (--agent residual-ppo); "
            "SAC runs have no residual"
        )
    buffer_size = integer("buffer_size", hp.get("buffer_size", 1_000_000), minimum=1)
    if buffer_size > MAX_BUFFER:
        raise ValueError(
            f"buffer_size must be <= {MAX_BUFFER}, got {buffer_size}: SAC's replay buffer "
            f"holds that many transitions of about 268 bytes each ({buffer_size * 268 / 1e9:.1f} "
            "GB at 30 observation entries)"
        )
    if buffer_size < n_envs:
        raise ValueError(
            f"buffer_size must be >= n_envs ({n_envs}), got {buffer_size}: SB3's replay buffer "
            "holds buffer_size // n_envs steps of every env"
        )
    starts = integer("learning_starts", hp.get("learning_starts", 100), minimum=0)
    if starts > buffer_size:
        raise ValueError(
            f"learning_starts must be <= buffer_size ({buffer_size}), got {starts}: the "
            "warm-up's decisions would not fit the buffer they fill"
        )
    integer("batch_size", hp.get("batch_size", 256), minimum=1)
    real("tau", hp.get("tau", 0.005), positive=True, high=1.0)
    real("gamma", hp.get("gamma", 0.99), low=0.0, high=1.0)
    freq = hp.get("train_freq", 1)
    if isinstance(freq, (list, tuple)):
        if len(freq) != 2 or freq[1] != "step":
            raise ValueError(
                f"train_freq must be an int >= 1 (vector steps between updates) or "
                f"[n, 'step'], got {freq!r}: updates every n episodes ('episode') are not "
                "supported with this project's vector envs"
            )
        freq = freq[0]
    integer("train_freq", freq, minimum=1)
    steps = integer("gradient_steps", hp.get("gradient_steps", 1), minimum=-1)
    if steps == 0:
        raise ValueError(
            "gradient_steps must be >= 1 (updates after each train_freq vector steps) or -1 (as "
            "many as the decisions collected), got 0: the policy would never be updated"
        )
    if boolean("optimize_memory_usage", hp.get("optimize_memory_usage", False)):
        raise ValueError(
            "optimize_memory_usage must be false: SB3's replay buffer refuses it together with "
            "the time-limit handling that this project's time-limited episodes need"
        )
    coef = hp.get("ent_coef", "auto")
    if isinstance(coef, str):
        try:
            ok = coef == "auto" or (coef.startswith("auto_") and float(coef[5:]) > 0)
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(
                f"ent_coef must be a number > 0, 'auto' or 'auto_<initial value>' (> 0), "
                f"got {coef!r}"
            )
    else:
        real("ent_coef", coef, positive=True)
    integer("target_update_interval", hp.get("target_update_interval", 1), minimum=1)
    target = hp.get("target_entropy", "auto")
    if not (isinstance(target, str) and target == "auto"):
        if isinstance(target, str):
            raise ValueError(f"target_entropy must be 'auto' or a number, got {target!r}")
        real("target_entropy", target)
    _learning_rate(hp.get("learning_rate", 3e-4))
    boolean("use_sde", hp.get("use_sde", False))
    integer("sde_sample_freq", hp.get("sde_sample_freq", -1), minimum=-1)
    boolean("use_sde_at_warmup", hp.get("use_sde_at_warmup", False))
    _policy_kwargs(hp, SACPolicy)
    from .training import sac_kwargs  # training imports this module

    sac_kwargs(hp)  # its own checks (schedules, activation names)


def _check_envs(env_id: str, hp: dict, n_envs: int) -> None:
    """The env kwargs: each training group's and the evaluation envs', by building each env
    once; and a residual run's base agent on each training group."""
    env_kwargs = _mapping("env_kwargs", hp["env_kwargs"])
    mix = hp["env_mix"]
    if isinstance(mix, (str, bytes, dict)) or not isinstance(mix, (list, tuple)):
        raise TypeError(f"env_mix must be a list of env kwargs mappings, got {mix!r}")
    if n_envs < len(mix):
        raise ValueError(f"n_envs must be >= the {len(mix)} env_mix groups, got {n_envs}")
    for j, extra in enumerate(mix):
        extra = _mapping(f"env_mix[{j}]", extra)
        with _context(f"env_kwargs with env_mix[{j}] {extra!r}"):
            bauv_env.make(env_id, **parse_env_kwargs({**env_kwargs, **extra})).close()
    for eval_id in hp["eval_env_ids"]:
        with _context(f"the evaluation env {eval_id}"):
            bauv_env.make(eval_id, **eval_env_kwargs(hp)).close()
    if hp.get("residual") is not None:
        from .residual import check_residual

        hp["residual"] = check_residual(hp["residual"])
        base = hp["residual"]["base"]
        for j, extra in enumerate(mix):  # the base agent can read each training env
            kw = parse_env_kwargs({**env_kwargs, **(extra or {})})
            with (
                _context(f"residual base {base!r} on env_mix[{j}]"),
                bauv_env.make(env_id, **kw) as env,
            ):
                from .registry import make_agent

                make_agent(base, env)


@contextlib.contextmanager
def _context(where: str):
    """Prefix a ValueError/TypeError raised in the block with where it was found."""
    try:
        yield
    except (ValueError, TypeError) as err:
        cls = TypeError if isinstance(err, TypeError) else ValueError
        raise cls(f"{where}: {err}") from err
