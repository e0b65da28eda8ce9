"""Pickle-free formats of a trained policy and its observation statistics.

SB3 saves a model as a zip whose ``data`` member holds cloudpickled objects, and VecNormalize
statistics as a pickle: loading either runs whatever code the file carries. This module writes
and reads the project's files without unpickling anything:

* **statistics**: a VecNormalize's state as JSON (:func:`stats_json`, :func:`read_stats`):
  every float written with ``repr`` (which round-trips a double), the arrays with their
  shape and dtype, so that a loaded copy normalises observations and rewards bit for bit as
  the saved one did (tested);
* **policy**: SB3's own zip (``PPO.load`` / ``SAC.load`` still read it) with one more member,
  ``bauv-policy.json`` (:func:`model_zip_bytes`): the policy class, the spaces, the policy
  keyword arguments and the action repeat, as JSON. :func:`read_policy` rebuilds the policy
  from that description and loads the ``policy.pth`` member with
  ``torch.load(..., weights_only=True)``: the ``data`` member is never read.
  :func:`read_state_dicts` gives every ``.pth`` state dict the same way (for a resume), and
  :func:`read_variables` the ``pytorch_variables.pth`` tensors (SAC's entropy coefficient).

Only what can be described in JSON is rebuilt: the policy classes of :data:`POLICY_CLASSES`
(PPO's ``ActorCriticPolicy`` and SAC's ``SACPolicy``, SB3's ``MlpPolicy`` of each; the
description's ``policy_class`` names the algorithm, :data:`ALGORITHMS`; for SAC the whole
policy, actor, critics and target critics, is loaded, strictly), Box spaces, and policy keyword
arguments whose values are JSON or one of the classes in :data:`CLASSES`. A model trained with
anything else is saved without the description and can be loaded only through SB3's pickle
path (``allow_pickle``).
Every reader raises ValueError naming the file and what is wrong with it.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.sac.policies import SACPolicy

__all__ = [
    "POLICY_MEMBER",
    "POLICY_FORMAT",
    "STATS_FORMAT",
    "CLASSES",
    "NormStats",
    "stats_json",
    "read_stats",
    "policy_description",
    "model_zip_bytes",
    "has_description",
    "read_policy",
    "read_state_dicts",
    "read_variables",
    "SavedPolicy",
    "POLICY_CLASSES",
    "ALGORITHMS",
]

POLICY_MEMBER = "bauv-policy.json"  # the description, one more member of SB3's zip
POLICY_FORMAT = "bauv-policy/1"
STATS_FORMAT = "bauv-vecnormalize/1"
_POLICY_CLASS = "stable_baselines3.common.policies.ActorCriticPolicy"
_SAC_POLICY_CLASS = "stable_baselines3.sac.policies.SACPolicy"
# The policy classes a description may name, and the algorithm each one is the policy of.
POLICY_CLASSES = {_POLICY_CLASS: ActorCriticPolicy, _SAC_POLICY_CLASS: SACPolicy}
ALGORITHMS = {_POLICY_CLASS: "ppo", _SAC_POLICY_CLASS: "sac"}
# The classes a policy's keyword arguments may name (by these names in the description).
CLASSES = {
    "activation_fn": {
        n: getattr(torch.nn, n)
        for n in ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid", "Softplus")
    },
    "optimizer_class": {n: getattr(torch.optim, n) for n in ("Adam", "AdamW", "SGD", "RMSprop")},
    "features_extractor_class": {"FlattenExtractor": FlattenExtractor},
}
_STATS_FLAGS = ("norm_obs", "norm_reward", "training")
_STATS_NUMBERS = ("clip_obs", "clip_reward", "gamma", "epsilon")


def _bad(where: str, what: str) -> ValueError:
    return ValueError(f"{where}: {what}")


def _json_same(value) -> bool:
    """True if ``value`` survives a JSON round trip unchanged (so JSON can describe it)."""
    try:
        return json.loads(json.dumps(value)) == value
    except (TypeError, ValueError):
        return False


# -- observation statistics ------------------------------------------------------------------


@dataclass
class NormStats:
    """VecNormalize's state without its env: what normalises observations and rewards."""

    norm_obs: bool
    norm_reward: bool
    training: bool
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float
    obs_rms: Any  # RunningMeanStd, {key: RunningMeanStd} or None (norm_obs off)
    ret_rms: RunningMeanStd
    norm_obs_keys: list | None = None

    def vecnormalize(self, venv) -> VecNormalize:
        """A VecNormalize over ``venv`` in this state (for a resumed training run)."""
        vecnorm = VecNormalize(
            venv,
            training=self.training,
            norm_obs=self.norm_obs,
            norm_reward=self.norm_reward,
            clip_obs=self.clip_obs,
            clip_reward=self.clip_reward,
            gamma=self.gamma,
            epsilon=self.epsilon,
            norm_obs_keys=self.norm_obs_keys,
        )
        if self.obs_rms is not None:
            vecnorm.obs_rms = self.obs_rms
        vecnorm.ret_rms = self.ret_rms
        return vecnorm


def _rms_dict(rms: RunningMeanStd) -> dict:
    mean, var = np.asarray(rms.mean), np.asarray(rms.var)
    return {
        "shape": list(mean.shape),
        "dtype": str(mean.dtype),
        "mean": mean.ravel().tolist(),
        "var": var.ravel().tolist(),
        "count": float(rms.count),
    }


def _rms_from(d, where: str) -> RunningMeanStd:
    if not isinstance(d, dict):
        raise _bad(where, f"expected an object with shape, dtype, mean, var, count, got {d!r}")
    shape, dtype = d.get("shape"), d.get("dtype")
    if not (isinstance(shape, list) and all(isinstance(n, int) and n >= 0 for n in shape)):
        raise _bad(where, f"shape must be a list of sizes, got {shape!r}")
    if dtype not in ("float64", "float32"):
        raise _bad(where, f"dtype must be 'float64' or 'float32', got {dtype!r}")
    size = math.prod(shape)
    arrays = []
    for key in ("mean", "var"):
        v = d.get(key)
        if not (isinstance(v, list) and len(v) == size):
            raise _bad(where, f"{key} must be a list of {size} numbers, got {v!r:.80}")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise _bad(where, f"{key} must hold numbers only")
        arrays.append(np.asarray(v, dtype=dtype).reshape(shape))
    count = d.get("count")
    if isinstance(count, bool) or not isinstance(count, (int, float)) or not count > 0:
        raise _bad(where, f"count must be a number > 0, got {count!r}")
    rms = RunningMeanStd(shape=tuple(shape))
    rms.mean, rms.var, rms.count = arrays[0], arrays[1], float(count)
    return rms


def stats_json(vecnorm) -> str:
    """The JSON of a VecNormalize's (or :class:`NormStats`') state (statistics, clips, flags)."""
    obs_rms = getattr(vecnorm, "obs_rms", None) if vecnorm.norm_obs else None
    if isinstance(obs_rms, dict):
        obs = {k: _rms_dict(v) for k, v in obs_rms.items()}
    else:
        obs = None if obs_rms is None else _rms_dict(obs_rms)
    keys = getattr(vecnorm, "norm_obs_keys", None)
    state = {
        "format": STATS_FORMAT,
        **{k: bool(getattr(vecnorm, k)) for k in _STATS_FLAGS},
        **{k: float(getattr(vecnorm, k)) for k in _STATS_NUMBERS},
        "norm_obs_keys": None if keys is None else list(keys),
        "obs_rms": obs,
        "obs_rms_per_key": isinstance(obs_rms, dict),
        "ret_rms": _rms_dict(vecnorm.ret_rms),
    }
    return json.dumps(state, indent=1)


def read_stats(data: bytes, where: str) -> NormStats:
    """The :class:`NormStats` of a :func:`stats_json` text; ValueError naming ``where``."""
    try:
        state = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as err:
        raise _bad(where, f"not JSON ({err}); the file may be truncated") from err
    if not isinstance(state, dict) or state.get("format") != STATS_FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise _bad(
            where, f"expected observation statistics of format {STATS_FORMAT!r}, got {got!r}"
        )
    for k in _STATS_FLAGS:
        if not isinstance(state.get(k), bool):
            raise _bad(where, f"{k} must be true or false, got {state.get(k)!r}")
    for k in _STATS_NUMBERS:
        v = state.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < math.inf:
            raise _bad(where, f"{k} must be a finite number >= 0, got {v!r}")
    keys = state.get("norm_obs_keys")
    if keys is not None and not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
        raise _bad(where, f"norm_obs_keys must be null or a list of names, got {keys!r}")
    obs = state.get("obs_rms")
    if state["norm_obs"] and obs is None:
        raise _bad(where, "norm_obs is true but obs_rms is missing")
    if obs is not None and state.get("obs_rms_per_key"):
        if not isinstance(obs, dict):
            raise _bad(where, f"obs_rms must map keys to statistics, got {obs!r:.80}")
        obs_rms = {k: _rms_from(v, f"{where}: obs_rms[{k!r}]") for k, v in obs.items()}
    else:
        obs_rms = None if obs is None else _rms_from(obs, f"{where}: obs_rms")
    return NormStats(
        **{k: state[k] for k in _STATS_FLAGS},
        **{k: float(state[k]) for k in _STATS_NUMBERS},
        obs_rms=obs_rms,
        ret_rms=_rms_from(state.get("ret_rms"), f"{where}: ret_rms"),
        norm_obs_keys=keys,
    )


# -- the policy ------------------------------------------------------------------------------


def _box(space) -> dict | None:
    if type(space) is not spaces.Box:
        return None
    return {
        "type": "Box",
        "shape": list(space.shape),
        "dtype": str(space.dtype),
        "low": np.asarray(space.low, dtype=np.float64).ravel().tolist(),
        "high": np.asarray(space.high, dtype=np.float64).ravel().tolist(),
    }


def _box_from(d, where: str) -> spaces.Box:
    if not isinstance(d, dict) or d.get("type") != "Box":
        raise _bad(where, f"expected a Box space, got {d!r:.80}")
    shape, dtype = d.get("shape"), d.get("dtype")
    if not (isinstance(shape, list) and all(isinstance(n, int) and n > 0 for n in shape)):
        raise _bad(where, f"shape must be a list of sizes > 0, got {shape!r}")
    if dtype not in ("float32", "float64"):
        raise _bad(where, f"dtype must be 'float32' or 'float64', got {dtype!r}")
    bounds = []
    for key in ("low", "high"):
        v = d.get(key)
        if not (isinstance(v, list) and len(v) == math.prod(shape)):
            raise _bad(where, f"{key} must be a list of {math.prod(shape)} numbers")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise _bad(where, f"{key} must hold numbers only")
        bounds.append(np.asarray(v, dtype=np.float64).reshape(shape).astype(dtype))
    return spaces.Box(low=bounds[0], high=bounds[1], shape=tuple(shape), dtype=dtype)


def policy_description(model) -> dict | None:
    """The JSON description of ``model``'s policy, or None where JSON cannot describe it."""
    cls = model.policy_class
    name = f"{cls.__module__}.{cls.__qualname__}"
    if name not in POLICY_CLASSES:
        return None
    obs, act = _box(model.observation_space), _box(model.action_space)
    kwargs = {}
    for key, value in dict(model.policy_kwargs or {}).items():
        if key in ("device", "use_sde"):  # use_sde: its own key (SAC keeps it in policy_kwargs)
            continue
        if key in CLASSES:
            names = [n for n, c in CLASSES[key].items() if c is value]
            if not names:
                return None
            value = names[0]
        elif not _json_same(value):
            return None
        kwargs[key] = value
    if obs is None or act is None:
        return None
    return {
        "format": POLICY_FORMAT,
        "policy_class": name,
        "observation_space": obs,
        "action_space": act,
        "policy_kwargs": kwargs,
        "use_sde": bool(model.use_sde),
        "action_repeat": int(getattr(model, "action_repeat", 1) or 1),
        "num_timesteps": int(model.num_timesteps),
        # a residual policy's base agent and authority (agents.residual); absent for PPO
        **({"residual": dict(model.residual)} if getattr(model, "residual", None) else {}),
    }


def model_zip_bytes(model) -> bytes:
    """SB3's zip of ``model`` with the policy's description added (when JSON can hold it)."""
    buf = io.BytesIO()
    model.save(buf)
    description = policy_description(model)
    if description is not None:
        with zipfile.ZipFile(buf, "a") as archive:
            archive.writestr(POLICY_MEMBER, json.dumps(description, indent=1))
    return buf.getvalue()


def _archive(data: bytes, where: str) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError, OSError) as err:
        raise _bad(where, f"not a zip file ({err}); the file may be truncated") from err


def has_description(data: bytes, where: str) -> bool:
    """True if the model zip carries the policy description (so it loads without pickle),
    False for an SB3 zip without it; ValueError naming ``where`` for anything else."""
    with _archive(data, where) as archive:
        names = set(archive.namelist())
    if POLICY_MEMBER in names:
        return True
    if not {"data", "policy.pth"} <= names:
        raise _bad(
            where,
            f"not a stable-baselines3 model zip (members {sorted(names)[:4]}...); the file may "
            "be truncated, or another file",
        )
    return False


def read_state_dicts(data: bytes, where: str) -> dict:
    """Every state dict of a model zip (``policy``, ``policy.optimizer``), weights only."""
    params = {}
    with _archive(data, where) as archive:
        for name in archive.namelist():
            if not name.endswith(".pth") or name in ("pytorch_variables.pth", "tensors.pth"):
                continue
            try:
                with archive.open(name) as f:
                    params[name[: -len(".pth")]] = torch.load(
                        io.BytesIO(f.read()), map_location="cpu", weights_only=True
                    )
            except Exception as err:  # zlib, a truncated member, a refused (unsafe) object
                raise _bad(
                    where, f"member {name} is unreadable ({type(err).__name__}: {err})"
                ) from err
    if "policy" not in params:
        raise _bad(where, "no policy.pth member: not a stable-baselines3 model zip")
    return params


def read_variables(data: bytes, where: str) -> dict:
    """The ``pytorch_variables.pth`` tensors of a model zip (SAC's ``log_ent_coef`` or
    ``ent_coef_tensor``; PPO's is empty), read with ``weights_only``; {} without the member."""
    with _archive(data, where) as archive:
        if "pytorch_variables.pth" not in archive.namelist():
            return {}
        try:
            with archive.open("pytorch_variables.pth") as f:
                variables = torch.load(io.BytesIO(f.read()), map_location="cpu", weights_only=True)
        except Exception as err:  # zlib, a truncated member, a refused (unsafe) object
            raise _bad(
                where, f"member pytorch_variables.pth is unreadable ({type(err).__name__}: {err})"
            ) from err
    if not isinstance(variables, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in variables.items()
    ):
        raise _bad(where, "member pytorch_variables.pth must map names to tensors")
    return variables


def _layers(net_arch, where: str) -> None:
    """A net_arch of at most 16 layers of 1..65536 units (the policy is built before its
    weights are loaded: a described size must not allocate without bound)."""
    parts = list(net_arch.values()) if isinstance(net_arch, dict) else [net_arch]
    for layers in parts:
        ok = isinstance(layers, list) and len(layers) <= 16
        if not ok or not all(type(n) is int and 1 <= n <= 65536 for n in layers):
            raise _bad(
                where, f"net_arch must list at most 16 layer sizes 1..65536, got {net_arch!r}"
            )


def _kwargs_from(d, where: str) -> dict:
    if not isinstance(d, dict):
        raise _bad(where, f"policy_kwargs must be an object, got {d!r:.80}")
    kwargs = dict(d)
    if kwargs.get("net_arch") is not None:
        _layers(kwargs["net_arch"], where)
    critics = kwargs.get("n_critics")
    if critics is not None and not (type(critics) is int and 1 <= critics <= 16):
        raise _bad(where, f"n_critics must be an int 1..16, got {critics!r}")
    for key, table in CLASSES.items():
        if key in kwargs:
            if kwargs[key] not in table:
                raise _bad(where, f"{key} must be one of {sorted(table)}, got {kwargs[key]!r}")
            kwargs[key] = table[kwargs[key]]
    return kwargs


class SavedPolicy:
    """A policy loaded without pickle: what :class:`agents.learned.LearnedAgent` needs of a
    model.

    ``predict`` is SB3's ``BaseAlgorithm.predict``, which is the policy's (the same actions,
    bit for bit, as the model ``PPO.load`` or ``SAC.load`` gives). ``algorithm``: ``"ppo"`` or
    ``"sac"``, from the described policy class.
    """

    def __init__(self, policy, description: dict):
        self.policy = policy
        self.algorithm = ALGORITHMS[description["policy_class"]]
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        self.action_repeat = int(description["action_repeat"])
        self.num_timesteps = int(description.get("num_timesteps", 0))
        self.residual = description.get("residual")  # agents.residual's spec, or None

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return self.policy.predict(observation, state, episode_start, deterministic)


def read_policy(data: bytes, where: str) -> SavedPolicy:
    """The policy of a model zip, rebuilt from its description and ``policy.pth`` (no pickle).

    Raises ValueError naming ``where`` for a zip without the description (see
    :func:`has_description`), a description this module cannot rebuild, or weights that do
    not fit it.
    """
    with _archive(data, where) as archive:
        if POLICY_MEMBER not in archive.namelist():
            raise _bad(where, f"no {POLICY_MEMBER} member (a model saved without it)")
        try:
            d = json.loads(archive.read(POLICY_MEMBER).decode("utf-8"))
        except (UnicodeDecodeError, ValueError, zipfile.BadZipFile, OSError) as err:
            raise _bad(where, f"{POLICY_MEMBER} is unreadable ({err})") from err
    if not isinstance(d, dict) or d.get("format") != POLICY_FORMAT:
        got = d.get("format") if isinstance(d, dict) else d
        raise _bad(where, f"{POLICY_MEMBER} must have format {POLICY_FORMAT!r}, got {got!r:.80}")
    if d.get("policy_class") not in POLICY_CLASSES:
        raise _bad(
            where,
            f"policy class {d.get('policy_class')!r} is not one of {sorted(POLICY_CLASSES)}",
        )
    cls = POLICY_CLASSES[d["policy_class"]]
    repeat = d.get("action_repeat")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise _bad(where, f"action_repeat must be an int >= 1, got {repeat!r}")
    if "residual" in d:
        from .residual import check_residual

        try:
            d["residual"] = check_residual(d["residual"])
        except (TypeError, ValueError) as err:
            raise _bad(where, f"residual: {err}") from err
    if not isinstance(d.get("use_sde"), bool):
        raise _bad(where, f"use_sde must be true or false, got {d.get('use_sde')!r}")
    obs = _box_from(d.get("observation_space"), f"{where}: observation_space")
    act = _box_from(d.get("action_space"), f"{where}: action_space")
    kwargs = _kwargs_from(d.get("policy_kwargs"), where)
    kwargs.pop("use_sde", None)  # the description's own use_sde is the one
    weights = read_state_dicts(data, where)["policy"]
    try:
        # its initialisation draws from torch's global RNG: leave the caller's stream alone
        with torch.random.fork_rng(devices=[]):
            policy = cls(obs, act, lambda _: 0.0, use_sde=d["use_sde"], **kwargs)
        policy.load_state_dict(weights, strict=True)
    except Exception as err:  # whatever the described arguments make the constructor raise
        raise _bad(
            where, f"the weights do not fit the policy it describes ({type(err).__name__}: {err})"
        ) from err
    policy.set_training_mode(False)
    return SavedPolicy(policy, d)
