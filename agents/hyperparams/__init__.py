"""Hyperparameter files (PPO's and SAC's): the keys they may hold, and reading one env id's entry.

``ppo.yml`` beside this module is the default file, keyed by env id in RL Baselines3 Zoo's
form, which the zoo loads as it is (``python -m rl_zoo3.train --algo ppo --env
BAUV-Lemniscate-v0 --gym-packages bauv_env -conf agents/hyperparams/ppo.yml``);
``train.py train --hyperparams FILE`` takes a file of the same form. A file holds:

- per env id, an entry of the zoo's keys (:data:`ZOO_KEYS`: ``n_timesteps`` in decisions,
  ``policy``, ``n_envs``, ``normalize``, ``env_kwargs``, ``env_wrapper`` naming
  :class:`bauv_env.wrappers.ActionRepeat` with its ``k``) and PPO's constructor arguments
  (:data:`PPO_KEYS`, which :func:`agents.training.ppo_kwargs` parses);
- optionally a top-level section :data:`SECTION` (``bauv:``) mapping env ids to this project's
  own run settings (:func:`section_keys`: the vector env, the env mix, the evaluation), which
  the zoo never reads (it reads only the entry of the env id it trains).

:func:`load_hyperparams` turns them into one flat dict of :data:`PPO_KEYS` and :data:`RUN_KEYS`,
the form training reads (and checkpoints record): ``total_timesteps = n_timesteps * k`` control
steps and ``action_repeat = k``. The flat form itself (an entry of RUN_KEYS and PPO_KEYS,
``total_timesteps`` in control steps) is read too, as before. The env kwargs of an entry are
turned into the env's arguments here, for the training envs (:func:`parse_env_kwargs`) and for
the evaluation envs, which leave out the training-only randomisation (:func:`eval_env_kwargs`).

``sac.yml`` is SAC's file, of the same form (``load_hyperparams(env_id, algo="sac")``; the zoo
reads it with ``--algo sac``): its entries hold :data:`SAC_KEYS` where ppo.yml's hold
:data:`PPO_KEYS`, and the same zoo keys and ``bauv:`` section keys.
"""

from __future__ import annotations

import copy
import importlib
import os
from pathlib import Path

import yaml

from agents.usage import user_input
from bauv_env.validation import choice, did_you_mean

__all__ = [
    "HYPERPARAMS_FILE",
    "PPO_KEYS",
    "SAC_KEYS",
    "ALGO_KEYS",
    "HYPERPARAMS_FILES",
    "RUN_KEYS",
    "VEC_ENVS",
    "TRAINING_ONLY_ENV_KWARGS",
    "SECTION",
    "ZOO_KEYS",
    "ACTION_REPEAT_WRAPPERS",
    "section_keys",
    "steps_run",
    "load_hyperparams",
    "parse_env_kwargs",
    "eval_env_kwargs",
]

HYPERPARAMS_FILE = Path(__file__).with_name("ppo.yml")
# The default file of each algorithm (train.py train --agent: ppo and residual-ppo read ppo.yml).
HYPERPARAMS_FILES = {"ppo": HYPERPARAMS_FILE, "sac": Path(__file__).with_name("sac.yml")}
VEC_ENVS = ("native", "dummy", "subproc")

# Keys of one env id's entry in the hyperparameter file. PPO_KEYS go to the PPO constructor;
# the others configure the run around it.
PPO_KEYS = {
    "n_steps",
    "batch_size",
    "n_epochs",
    "learning_rate",
    "gamma",
    "gae_lambda",
    "clip_range",
    "clip_range_vf",
    "normalize_advantage",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "use_sde",
    "sde_sample_freq",
    "target_kl",
    "policy_kwargs",
}
# SAC's constructor arguments an entry of sac.yml may give (stable-baselines3 2.9's SAC, less
# what the run sets itself: the env, seed, device, logging; and less action_noise,
# replay_buffer_class/kwargs and n_steps (n-step returns), which this project does not apply).
SAC_KEYS = {
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "batch_size",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "optimize_memory_usage",
    "ent_coef",
    "target_update_interval",
    "target_entropy",
    "use_sde",
    "sde_sample_freq",
    "use_sde_at_warmup",
    "policy_kwargs",
}
ALGO_KEYS = {"ppo": PPO_KEYS, "sac": SAC_KEYS}
RUN_KEYS = {
    "total_timesteps",
    "n_envs",
    "vec_env",
    "policy",
    "normalize",
    "env_kwargs",
    "env_mix",
    "eval_freq",
    "n_eval_seeds",
    "eval_env_ids",
    "action_repeat",
    "residual",  # a residual run's base agent and authority (agents.residual)
}
# The zoo's keys this project reads from an env id's entry, besides PPO_KEYS (rl_zoo3 2.9.2,
# exp_manager.ExperimentManager._preprocess_hyperparams: the keys it takes out of the entry
# before passing the rest to the algorithm's constructor). n_timesteps counts decisions (steps of
# the env_wrapper-wrapped env), env_wrapper must be the action repeat.
ZOO_KEYS = {"n_timesteps", "policy", "n_envs", "normalize", "env_kwargs", "env_wrapper"}
# The zoo's other keys: the zoo applies them, this project's training does not.
_ZOO_UNSUPPORTED = {
    "frame_stack",
    "vec_env_wrapper",
    "callback",
    "monitor_kwargs",
    "noise_type",
    "noise_std",
}
# The import paths env_wrapper may name (the same class), with kwargs {k: int}.
ACTION_REPEAT_WRAPPERS = ("bauv_env.wrappers.ActionRepeat", "agents.train_env.ActionRepeat")
# The top-level section of this project's own keys, per env id; the zoo never reads it.
SECTION = "bauv"
# RUN_KEYS that an env id's zoo entry gives (as n_timesteps, env_wrapper or the key itself).
_FROM_ZOO_ENTRY = {
    "total_timesteps",
    "action_repeat",
    "n_envs",
    "policy",
    "normalize",
    "env_kwargs",
}


def section_keys() -> set:
    """The keys of an env id's entry in the ``bauv:`` section: the RUN_KEYS the zoo has none
    for (the vector env, the env mix, the evaluation, ...)."""
    return RUN_KEYS - _FROM_ZOO_ENTRY


def steps_run(total_timesteps: int, action_repeat: int, n_steps: int, n_envs: int, done=0):
    """The control steps a run with budget ``total_timesteps`` (control steps) ends at.

    SB3 learns ``ceil((total_timesteps - done) / action_repeat)`` decisions, in whole rollouts
    of ``n_steps * n_envs`` decisions (``n_steps``: PPO's n_steps, or SAC's train_freq, the
    vector steps it collects between two updates): the budget is rounded up to whole rollouts
    (``action_repeat * n_steps * n_envs`` control steps each). ``done``: the steps of a resumed
    run, at a rollout boundary. E.g. 5,000,000 with 4, 128, 32: 306 rollouts, 5,013,504.
    """
    decisions = max(0, -(-(int(total_timesteps) - int(done)) // int(action_repeat)))
    rollout = int(n_steps) * int(n_envs)
    return int(done) + int(action_repeat) * rollout * -(-decisions // rollout)


# Training-only env kwargs: the evaluation envs start at rest, without offsets, and fail at the
# env's own max_error (training may end episodes earlier, so that it learns near the path); a
# training scenario (domain randomisation, train --randomise) is not the learning curve's task.
TRAINING_ONLY_ENV_KWARGS = ("random_offset", "start", "max_error", "scenario")
_PARAM_KWARGS = {  # env kwargs that are frozen parameter dataclasses, given in YAML as mappings
    "reward": ("bauv_env.reward", "RewardWeights"),
    "hull": ("bauv_env.params", "HullParams"),
    "caudal": ("bauv_env.params", "CaudalFinParams"),
    "dorsal": ("bauv_env.params", "DorsalFinParams"),
    "current_params": ("bauv_env.params", "CurrentParams"),
}


def load_hyperparams(env_id: str, hyperparams=None, *, algo: str = "ppo") -> dict:
    """The hyperparameters for ``env_id``: an entry of a YAML file keyed by env id, with its
    entry in the file's ``bauv:`` section, as one flat dict of :data:`PPO_KEYS` (SAC's:
    :data:`SAC_KEYS`) and :data:`RUN_KEYS` (the zoo's ``n_timesteps`` and ``env_wrapper``
    become ``total_timesteps`` in control steps and ``action_repeat``; see the module
    docstring).

    Parameters
    ----------
    env_id : str
        The env id to look up.
    hyperparams : str, path, dict or None
        None: ``agents/hyperparams/ppo.yml`` (``sac.yml`` for SAC); a path: that YAML file
        instead; a dict: overrides merged over the default file's entry, in the flat keys
        (``total_timesteps``, ``action_repeat``, ...; ``policy_kwargs``, ``normalize`` and
        ``env_kwargs`` are merged key by key).
    algo : str
        ``"ppo"`` (the default, also for residual-ppo runs) or ``"sac"``: the file and the
        algorithm's keys.

    Raises
    ------
    ValueError
        An env id without an entry, or an unknown key (naming it and the file, with the
        nearest valid one), a zoo key this project does not apply, or a key given twice.
    """
    with user_input():
        choice("algo", algo, tuple(ALGO_KEYS))
        return _load_hyperparams(env_id, hyperparams, algo)


def _other_algo(key: str, algo: str) -> str:
    """`` (a PPO key: ...)`` where ``key`` is another algorithm's, else ''."""
    for other, keys in ALGO_KEYS.items():
        if other != algo and key in keys and key not in ALGO_KEYS[algo]:
            return (
                f" ({key!r} is a {other.upper()} hyperparameter; this file is read for "
                f"{algo.upper()}: check --agent and --hyperparams)"
            )
    return ""


def _load_hyperparams(env_id: str, hyperparams, algo: str = "ppo") -> dict:
    algo_keys = ALGO_KEYS[algo]
    overrides = {}
    source = HYPERPARAMS_FILES[algo]
    if isinstance(hyperparams, dict):
        overrides = dict(hyperparams)
    elif isinstance(hyperparams, (str, os.PathLike)):
        source = Path(hyperparams)
        if not source.is_file():
            raise FileNotFoundError(f"hyperparams file {str(source)!r} does not exist")
    elif hyperparams is not None:
        raise TypeError(
            "hyperparams must be a YAML file's path, a dict of overrides or None, got "
            f"{type(hyperparams).__name__} {hyperparams!r}"
        )
    try:
        table = yaml.safe_load(source.read_text()) or {}
    except yaml.YAMLError as err:
        msg = " ".join(str(err).split())
        raise ValueError(f"hyperparams file {str(source)!r} is not valid YAML: {msg}") from err
    except UnicodeDecodeError as err:
        raise ValueError(f"hyperparams file {str(source)!r} is not a text file: {err}") from err
    if not isinstance(table, dict):
        raise ValueError(
            f"hyperparams file {str(source)!r} must map env ids to their hyperparameters "
            f"(`BAUV-Lemniscate-v0: {{n_envs: 32, ...}}`), got a {type(table).__name__} at its "
            "top level"
        )
    bad = [k for k in table if not isinstance(k, str)]
    if bad:
        raise ValueError(
            f"hyperparams file {str(source)!r} must be keyed by env ids (strings), got the "
            f"key(s) {', '.join(repr(k) for k in bad)}"
        )
    where = str(source)
    if env_id not in table or env_id == SECTION:
        hint = did_you_mean(env_id, [k for k in table if k != SECTION])
        raise ValueError(
            f"hyperparams file {where!r} has no entry for env id {env_id!r}; it has "
            f"{sorted(k for k in table if k.startswith('BAUV'))}{hint}"
        )
    if not isinstance(table[env_id], dict):
        raise ValueError(
            f"the entry for {env_id} in hyperparams file {where!r} must be a mapping of "
            f"hyperparameters, got {type(table[env_id]).__name__} {table[env_id]!r}"
        )
    hp = _from_entry(env_id, copy.deepcopy(table[env_id]), where, algo)
    for key, value in _section_entry(env_id, table, where, algo).items():
        if key in hp:
            raise ValueError(
                f"hyperparameter {key!r} for {env_id} in {where!r} is given twice, in the env "
                f"id's entry and in its {SECTION}: section: keep one"
            )
        hp[key] = value
    for key, value in overrides.items():
        if key in ("policy_kwargs", "normalize", "env_kwargs") and isinstance(value, dict):
            hp[key] = {**(hp.get(key) or {}), **value}
        else:
            hp[key] = value
    unknown = set(hp) - algo_keys - RUN_KEYS
    for key in sorted(unknown, key=str):
        hint = did_you_mean(key, sorted(algo_keys | RUN_KEYS)) + _other_algo(key, algo)
        raise ValueError(
            f"unknown hyperparameter {key!r} for {env_id} in {where!r}{hint}; the keys "
            f"are {', '.join(sorted(algo_keys | RUN_KEYS))}"
        )
    hp.setdefault("policy", "MlpPolicy")
    hp.setdefault("vec_env", "native")
    hp.setdefault("normalize", {})
    hp.setdefault("env_kwargs", {})
    hp.setdefault("env_mix", [{}])
    hp.setdefault("eval_env_ids", [env_id])
    hp.setdefault("n_eval_seeds", 3)
    hp.setdefault("action_repeat", 1)
    choice("vec_env", hp["vec_env"], VEC_ENVS)
    if not hp["env_mix"]:
        hp["env_mix"] = [{}]
    for name, how in (
        ("total_timesteps", " (n_timesteps in the env id's entry)"),
        ("n_envs", ""),
        ("eval_freq", f" (in the {SECTION}: section's entry for {env_id})"),
    ):
        if name not in hp:
            raise ValueError(f"hyperparams for {env_id} in {where!r} lack {name!r}{how}")
    return hp


def _from_entry(env_id: str, entry: dict, where: str, algo: str = "ppo") -> dict:
    """An env id's entry as the flat keys training reads: the zoo's keys translated
    (n_timesteps * k -> total_timesteps, env_wrapper -> action_repeat k, normalize true/false
    -> a mapping), the algorithm's keys (PPO_KEYS, SAC_KEYS) and RUN_KEYS (the flat form)
    kept."""
    algo_keys = ALGO_KEYS[algo]
    at = f"for {env_id} in {where!r}"
    for new, old in (("n_timesteps", "total_timesteps"), ("env_wrapper", "action_repeat")):
        if new in entry and old in entry:
            raise ValueError(
                f"hyperparams {at} give both {new!r} (the zoo's form) and {old!r} (the flat "
                f"form): keep one ({_ZOO_FORM})"
            )
    accepted = ZOO_KEYS | algo_keys | RUN_KEYS
    for key in entry:
        if key in _ZOO_UNSUPPORTED:
            raise ValueError(
                f"hyperparameter {key!r} {at} is a key RL Zoo applies but this project's "
                f"training does not: remove it (the keys an entry takes: "
                f"{', '.join(sorted(ZOO_KEYS | algo_keys))})"
            )
        if key not in accepted:
            hint = did_you_mean(key, sorted(accepted)) + _other_algo(key, algo)
            raise ValueError(
                f"unknown hyperparameter {key!r} {at}{hint}; an env id's entry takes "
                f"{', '.join(sorted(ZOO_KEYS | algo_keys))}, and its entry in the {SECTION}: "
                f"section {', '.join(sorted(section_keys()))}"
            )
    hp = {}
    k = _action_repeat(entry["env_wrapper"], at) if "env_wrapper" in entry else None
    for key, value in entry.items():
        if key == "n_timesteps":
            hp["total_timesteps"] = _whole("n_timesteps", value, at) * (k or 1)
        elif key == "env_wrapper":
            hp["action_repeat"] = k
        elif key == "normalize" and isinstance(value, bool):
            # the zoo's true: VecNormalize with its defaults; false: none (nothing normalised)
            hp[key] = {} if value else {"norm_obs": False, "norm_reward": False}
        elif key in ("normalize", "policy_kwargs") and isinstance(value, str):
            raise ValueError(
                f"{key} {at} must be a mapping ({key}: {{...}}), got the string {value!r}: RL "
                "Zoo evaluates a string as Python code, this project does not"
            )
        else:
            hp[key] = value
    return hp


_ZOO_FORM = (
    "the zoo's form: n_timesteps in decisions and env_wrapper: "
    "[{bauv_env.wrappers.ActionRepeat: {k: 4}}]; total_timesteps = n_timesteps * k control steps"
)


def _whole(name: str, value, at: str) -> int:
    """``value`` as an int; RL Zoo files often write counts as floats (``!!float 1e6``)."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} {at} must be an int, got {type(value).__name__} {value!r}")
    return value


def _action_repeat(wrapper, at: str) -> int:
    """The ``k`` of an env_wrapper that names the action repeat (and nothing else)."""
    if wrapper is None:
        return 1
    items = wrapper if isinstance(wrapper, list) else [wrapper]
    if len(items) == 1 and isinstance(items[0], dict) and len(items[0]) == 1:
        (name, kwargs), *_ = items[0].items()
        if name in ACTION_REPEAT_WRAPPERS and isinstance(kwargs, dict) and set(kwargs) == {"k"}:
            return _whole(f"env_wrapper {name}'s k", kwargs["k"], at)
    raise ValueError(
        f"env_wrapper {at} must name the action repeat with its k, "
        f"[{{{ACTION_REPEAT_WRAPPERS[0]}: {{k: 4}}}}] (the only env wrapper this project's "
        f"training applies), got {wrapper!r}"
    )


def _section_entry(env_id: str, table: dict, where: str, algo: str = "ppo") -> dict:
    """The env id's entry in the file's ``bauv:`` section (``{}`` without one), checked."""
    section = table.get(SECTION)
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise ValueError(
            f"the {SECTION}: section of hyperparams file {where!r} must map env ids to this "
            f"project's run settings, got {type(section).__name__} {section!r:.80}"
        )
    entry = section.get(env_id)
    if entry is None:
        return {}
    if not isinstance(entry, dict):
        raise ValueError(
            f"the entry for {env_id} in the {SECTION}: section of hyperparams file {where!r} "
            f"must be a mapping, got {type(entry).__name__} {entry!r}"
        )
    keys = section_keys()
    for key in entry:
        if key not in keys:
            hint = did_you_mean(key, sorted(keys))
            moved = (
                f" ({key} belongs in the env id's entry, as the zoo reads it)"
                if key in _FROM_ZOO_ENTRY or key in ALGO_KEYS[algo]
                else ""
            )
            raise ValueError(
                f"unknown hyperparameter {key!r} for {env_id} in the {SECTION}: section of "
                f"{where!r}{hint}{moved}; the keys there are {', '.join(sorted(keys))}"
            )
    return copy.deepcopy(entry)


def parse_env_kwargs(kwargs: dict) -> dict:
    """YAML env kwargs -> env kwargs: mappings become the frozen parameter dataclasses."""
    out = {}
    for key, value in (kwargs or {}).items():
        if key in _PARAM_KWARGS and isinstance(value, dict):
            module, cls = _PARAM_KWARGS[key]
            value = getattr(importlib.import_module(module), cls)(**value)
        out[key] = value
    return out


def eval_env_kwargs(hp: dict) -> dict:
    """The evaluation envs' kwargs: the training kwargs without the training randomisation."""
    return parse_env_kwargs(
        {k: v for k, v in hp["env_kwargs"].items() if k not in TRAINING_ONLY_ENV_KWARGS}
    )
