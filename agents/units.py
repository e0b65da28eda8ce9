"""The experiment engine's unit kinds "train" and "evaluate": one training run, one evaluation.

A kind is ``fn(config, unit_dir) -> dict``: ``config`` is the unit's plain JSON configuration
(what its key is computed from, :mod:`agents.engine`) and ``unit_dir`` the unit's folder in the
store (``STORE/<key>``), where it may keep files; it returns a JSON-able result, which the
engine stores in ``STORE/<key>/result.json``. A kind is run again when it did not finish (a
worker died, the driver was stopped), so it resumes from what it kept in ``unit_dir``.

* :func:`train_unit`: one PPO run (:func:`agents.training.train`) in ``unit_dir/ppo``;
  re-run, it resumes from the run's last checkpoint, and a run that has its budget is not
  trained again.
* :func:`evaluate_unit`: :func:`agents.evaluation.evaluate` of some agents on some env ids and
  seeds; its records, JSON-safe (NaN and inf as None).

Each kind has a ``check_config`` attribute, which the engine calls on every unit before any
unit runs: a misspelled key or a wrong type is answered at once, not in a worker hours later.

Importing this module loads no torch, stable-baselines3 or env (the engine imports it in the
driver, to check configurations); the kinds import what they run when they run.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

from bauv_env.validation import check_keywords, describe, integer

from .engine import json_safe
from .usage import user_input

__all__ = [
    "train_unit",
    "evaluate_unit",
    "TRAIN_KEYS",
    "EVALUATE_KEYS",
    "weights_sha256",
]

# What a "train" unit's config may hold, with the default of a key left out.
TRAIN_KEYS = {
    "env_id": "BAUV-Lemniscate-v0",
    "seed": 0,
    "total_timesteps": None,  # None: the hyperparameters' value
    "n_envs": None,
    "hyperparams": None,  # None: agents/hyperparams/ppo.yml; a dict: overrides of its entry
    "eval_freq": None,
}
# What an "evaluate" unit's config may hold; no default for the first three.
EVALUATE_KEYS = ("agents", "env_ids", "seeds", "env_kwargs", "batch_size", "agent_files_sha256")

POLICY_DIR = "ppo"  # the training run's folder inside the unit's folder


def _mapping(name: str, value) -> dict:
    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a JSON object (dict), got {describe(value)}")
    return value


def _optional_int(name: str, value, minimum: int):
    return None if value is None else integer(name, value, minimum=minimum)


# -- train -----------------------------------------------------------------------------------


def weights_sha256(model_zip: bytes) -> str:
    """The SHA-256 of a model zip's tensors: its ``.pth`` members (the policy's weights, the
    optimizer's state, the policy's variables), by name and content.

    The fingerprint of what a training computed. The zip's own hash is not: SB3's ``data``
    member holds the policy class's functions by their repr, with their memory addresses,
    and every member the time it was written (measured: the same training in two processes
    gives equal ``.pth`` members and statistics, and different zips).
    """
    import zipfile

    digest = hashlib.sha256()
    with zipfile.ZipFile(io.BytesIO(model_zip)) as archive:
        for name in sorted(n for n in archive.namelist() if n.endswith(".pth")):
            data = archive.read(name)
            digest.update(f"{name}\0{len(data)}\0".encode())
            digest.update(data)
    return digest.hexdigest()


def _check_train(config: dict) -> dict:
    """The train config with its defaults (the values' own checks are train()'s)."""
    with user_input():
        _mapping("train unit config", config)
        check_keywords("train unit config", config, TRAIN_KEYS, error=ValueError)
        cfg = {**TRAIN_KEYS, **config}
        if not isinstance(cfg["env_id"], str):
            raise TypeError(f"train unit env_id must be an env id, got {describe(cfg['env_id'])}")
        integer("train unit seed", cfg["seed"], minimum=0)
        for name in ("total_timesteps", "n_envs", "eval_freq"):
            _optional_int(f"train unit {name}", cfg[name], 1)
        if cfg["hyperparams"] is not None:
            _mapping("train unit hyperparams", cfg["hyperparams"])
        return cfg


def train_unit(config: dict, unit_dir: Path) -> dict:
    """One PPO training run in ``unit_dir/ppo``; resumes from its checkpoint when re-run.

    Config keys (:data:`TRAIN_KEYS`): ``env_id``, ``seed``, ``total_timesteps``, ``n_envs``,
    ``eval_freq`` (None: the hyperparameters' value) and ``hyperparams``: None for
    ``agents/hyperparams/ppo.yml``'s entry of ``env_id``, or a dict of overrides of that entry,
    keyed as the YAML's entries are (:func:`agents.hyperparams.load_hyperparams`). Both depend
    on the file's content, which the unit's key does not hold: the result records the
    hyperparameters the run used.

    A folder with a checkpoint is resumed (:func:`agents.training.train` with ``resume``: a
    run that has its budget trains nothing and only rewrites its final policy where that is
    missing); a folder with a run that never reached its first checkpoint is started anew.

    Returns ``policy`` (the final policy's folder relative to the store: evaluate it as
    ``"ppo=<policy>"`` in an evaluate unit of the same store), ``num_timesteps``,
    ``weights_sha256`` (:func:`weights_sha256` of the final model) and
    ``vecnormalize_sha256`` (its statistics'), ``first_action`` (a determinism fingerprint),
    ``hyperparams`` (those used), ``curve`` (the learning-curve rows without their wall times)
    and ``history``: what depends on how and when the run went rather than on its config
    (``model_sha256``: the final model.zip's, which changes with every save, see
    :func:`weights_sha256`; ``resumed_from``: the checkpoint's steps it started from, 0 for a
    fresh run; ``timesteps_this_run``, ``wall_time_s``, ``total_wall_time_s``, the curve
    rows' ``curve_wall_time_s`` and train()'s ``note``). A run resumed from a checkpoint draws new
    random numbers from there (:func:`agents.training.train`), so its model is not the one an
    uninterrupted run gives: ``history.resumed_from`` says so.
    """
    cfg = _check_train(config)
    from .checkpoints import CHECKPOINT_DIR, CHECKPOINT_STATE, read_checkpoint_state
    from .training import TrainConfig, train

    unit_dir = Path(unit_dir)
    out = unit_dir / POLICY_DIR
    ckpt = out / CHECKPOINT_DIR
    resume = (ckpt / CHECKPOINT_STATE).is_file()
    resumed_from = int(read_checkpoint_state(ckpt)["num_timesteps"]) if resume else 0
    # A folder without a checkpoint holds at most the start of a run that never reached its
    # first one (config.json, tb/): nothing to keep, and train() refuses it without overwrite.
    overwrite = not resume and out.exists()
    res = train(
        TrainConfig(
            env_id=cfg["env_id"],
            total_timesteps=cfg["total_timesteps"],
            seed=cfg["seed"],
            n_envs=cfg["n_envs"],
            out=out,
            hyperparams=cfg["hyperparams"],
            resume=resume,
            overwrite=overwrite,
            progress=False,
            eval_freq=cfg["eval_freq"],
        )
    )
    if res["interrupted"]:  # SIGTERM: only the checkpoint is there; not a result
        raise RuntimeError(
            f"training in {str(out)!r} was interrupted at {res['num_timesteps']} steps (SIGTERM "
            "or Ctrl-C); running the unit again resumes it from its checkpoint"
        )
    manifest = json.loads((out / "policy.json").read_text())
    model_bytes = (out / manifest["model"]).read_bytes()
    model_sha = hashlib.sha256(model_bytes).hexdigest()
    if model_sha != manifest["model_sha256"]:  # publish_policy checked the bytes it copied
        raise RuntimeError(f"{str(out / manifest['model'])!r} does not match its manifest")
    run_config = json.loads((out / "config.json").read_text())["config"]
    curve = [{k: v for k, v in row.items() if k != "wall_time_s"} for row in res["curve"]]
    return json_safe(
        {
            "policy": f"{unit_dir.name}/{POLICY_DIR}",
            "num_timesteps": res["num_timesteps"],
            "weights_sha256": weights_sha256(model_bytes),
            "vecnormalize_sha256": manifest["vecnormalize_sha256"],
            "first_action": res["first_action"],
            "hyperparams": run_config["hyperparams"],
            "curve": curve,
            "history": {
                "model_sha256": model_sha,
                "resumed_from": resumed_from,
                "timesteps_this_run": res["timesteps_this_run"],
                "wall_time_s": res["wall_time_s"],
                "total_wall_time_s": res["total_wall_time_s"],
                "curve_wall_time_s": [row.get("wall_time_s") for row in res["curve"]],
                "note": res["note"],
            },
        }
    )


train_unit.check_config = _check_train


# -- evaluate --------------------------------------------------------------------------------


def _check_evaluate(config: dict) -> dict:
    """The evaluate config, its types checked (the values' own checks run with the unit)."""
    with user_input():
        _mapping("evaluate unit config", config)
        check_keywords("evaluate unit config", config, EVALUATE_KEYS, error=ValueError)
        missing = [k for k in ("agents", "env_ids", "seeds") if k not in config]
        if missing:
            raise ValueError(
                f"evaluate unit config lacks {', '.join(map(repr, missing))}; it takes "
                f"{', '.join(EVALUATE_KEYS)} (agents, env_ids and seeds are required)"
            )
        for name in ("agents", "env_ids", "seeds"):
            value = config[name]
            if not isinstance(value, list) or not value:
                raise TypeError(
                    f"evaluate unit {name} must be a non-empty list, got {describe(value)}"
                )
        for spec in config["agents"]:
            if not isinstance(spec, str):
                raise TypeError(
                    f"evaluate unit agents must be agent specs such as 'pid' or 'ppo=PATH', "
                    f"got {describe(spec)}"
                )
        for seed in config["seeds"]:
            integer("evaluate unit seed", seed, minimum=0)
        if config.get("env_kwargs") is not None:
            _mapping("evaluate unit env_kwargs", config["env_kwargs"])
        return config


def _resolve_spec(spec: str, store: Path) -> str:
    """``NAME=PATH`` with a relative PATH taken in the store (what train_unit's ``policy``
    gives), so that the key does not depend on where the store is; an absolute PATH as it is
    (the key then depends on it)."""
    name, sep, path = spec.partition("=")
    if not sep or not path or Path(path).is_absolute():
        return spec
    return f"{name}={store / path}"


def evaluate_unit(config: dict, unit_dir: Path) -> dict:
    """Score agents on env ids and seeds (:func:`agents.evaluation.evaluate`).

    Config keys: ``agents`` (specs: ``"pid"``, ``"ppo=PATH"``; a relative PATH is in the
    store, as train_unit's ``policy`` names it; an absolute one makes the key depend on the
    path), ``env_ids``, ``seeds`` (lists), ``env_kwargs`` (a dict of env keyword arguments;
    the parameter mappings ``hull``, ``caudal``, ``dorsal``, ``current_params`` and ``reward``
    are built as in the hyperparameter file, :func:`agents.hyperparams.parse_env_kwargs`) and
    ``batch_size`` (episodes at once; None: one at a time on the single env; left out: the
    evaluation's default; the records are the same either way), and ``agent_files_sha256``,
    which the unit does not read: the caller's fingerprint of agent files outside the store
    (a tuned study, a policy trained elsewhere), so that new files in the same folder make a
    new key rather than reuse an old result.

    Returns ``{"records": [...]}``: one record per episode (env id, then agent, then seed),
    JSON-safe (NaN, a metric not defined in an episode, as None). No trajectories are kept.
    """
    from .evaluation import DEFAULT_BATCH_SIZE, evaluate
    from .experiment import check_evaluation
    from .hyperparams import parse_env_kwargs

    _check_evaluate(config)
    unit_dir = Path(unit_dir)
    store = unit_dir.parent
    agents = [_resolve_spec(s, store) for s in config["agents"]]
    with user_input():
        env_kwargs = parse_env_kwargs(config.get("env_kwargs") or {})
    batch_size = config.get("batch_size", DEFAULT_BATCH_SIZE)
    check_evaluation(
        config["env_ids"], agents, config["seeds"], unit_dir, env_kwargs, False, batch_size
    )
    records, _ = evaluate(
        agents,
        config["env_ids"],
        config["seeds"],
        env_kwargs=env_kwargs,
        progress=False,
        keep_trajectories=False,
        batch_size=batch_size,
    )
    return {"records": json_safe(records)}


evaluate_unit.check_config = _check_evaluate
