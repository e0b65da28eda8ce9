"""PPO hyperparameter files: the keys they may hold, and reading one env id's entry.

``ppo.yml`` beside this module is the default file, keyed by env id (RL Zoo style);
``train.py train --hyperparams FILE`` takes a file of the same form. :data:`PPO_KEYS` go to the
PPO constructor (:func:`agents.training.ppo_kwargs` parses them); :data:`RUN_KEYS` configure
the run around it (budget, envs, evaluation). The env kwargs of an entry are turned into the
env's arguments here too, for the training envs (:func:`parse_env_kwargs`) and for the
evaluation envs, which leave out the training-only randomisation (:func:`eval_env_kwargs`).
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
    "RUN_KEYS",
    "VEC_ENVS",
    "TRAINING_ONLY_ENV_KWARGS",
    "load_hyperparams",
    "parse_env_kwargs",
    "eval_env_kwargs",
]

HYPERPARAMS_FILE = Path(__file__).with_name("ppo.yml")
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
}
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


def load_hyperparams(env_id: str, hyperparams=None) -> dict:
    """The hyperparameters for ``env_id``: an entry of a YAML file keyed by env id.

    Parameters
    ----------
    env_id : str
        The env id to look up.
    hyperparams : str, path, dict or None
        None: ``agents/hyperparams/ppo.yml``; a path: that YAML file instead; a dict: overrides
        merged over the default file's entry (``policy_kwargs``, ``normalize`` and
        ``env_kwargs`` are merged key by key).

    Raises
    ------
    ValueError
        An env id without an entry, or an unknown key (with the nearest valid one).
    """
    with user_input():
        return _load_hyperparams(env_id, hyperparams)


def _load_hyperparams(env_id: str, hyperparams) -> dict:
    overrides = {}
    source = HYPERPARAMS_FILE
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
    if env_id not in table:
        hint = did_you_mean(env_id, list(table))
        raise ValueError(
            f"hyperparams file {str(source)!r} has no entry for env id {env_id!r}; it has "
            f"{sorted(k for k in table if k.startswith('BAUV'))}{hint}"
        )
    if not isinstance(table[env_id], dict):
        raise ValueError(
            f"the entry for {env_id} in hyperparams file {str(source)!r} must be a mapping of "
            f"hyperparameters, got {type(table[env_id]).__name__} {table[env_id]!r}"
        )
    hp = copy.deepcopy(table[env_id])
    for key, value in overrides.items():
        if key in ("policy_kwargs", "normalize", "env_kwargs") and isinstance(value, dict):
            hp[key] = {**(hp.get(key) or {}), **value}
        else:
            hp[key] = value
    unknown = set(hp) - PPO_KEYS - RUN_KEYS
    for key in sorted(unknown, key=str):
        hint = did_you_mean(key, sorted(PPO_KEYS | RUN_KEYS))
        raise ValueError(
            f"unknown hyperparameter {key!r} for {env_id} in {str(source)!r}{hint}; the keys "
            f"are {', '.join(sorted(PPO_KEYS | RUN_KEYS))}"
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
    for name in ("total_timesteps", "n_envs", "eval_freq"):
        if name not in hp:
            raise ValueError(f"hyperparams for {env_id} in {str(source)!r} lack {name!r}")
    return hp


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
