"""The files of a training run (PPO or SAC): their names, how they are written and how they
are found.

The one home of the saved-policy and checkpoint format, written by :mod:`agents.training` and
read by the learned agents (:mod:`agents.learned`: ``ppo``, ``residual-ppo``, ``sac``). Every
policy folder holds a pair, a model and its VecNormalize statistics, and a manifest that names
both with their SHA-256::

    OUT/policy.json, OUT/model.zip,      the final policy: the manifest, SB3's zip (with the
    OUT/vecnormalize.json                  policy's JSON description) and the statistics (JSON)
    OUT/best/policy.json                 the best policy so far: the manifest names the
    OUT/best/model-<steps>-<hash>.zip      content-tagged pair
    OUT/best/vecnormalize-<steps>-<hash>.json
    OUT/checkpoint/state.json            the checkpoint: the manifest with the run's state
    OUT/checkpoint/model-<steps>-<hash>.zip, vecnormalize-<steps>-<hash>.json

Every file is written atomically (:func:`agents.report.atomic_write_bytes`, with the mode the
user's umask gives) and the manifest last. In ``best`` and ``checkpoint`` the pair's names are
new at each save, so that an interruption at any point leaves the previous complete pair
readable; ``OUT``'s fixed names are written once, at the end of a run, from the checkpoint's
bytes (:func:`publish_policy`), and a reader that finds a file whose hash differs from the
manifest's (an interrupted write, a truncated or changed file) refuses the pair.

Nothing is unpickled by default (:mod:`agents.policy_files`): the statistics are JSON and the
policy is rebuilt from the zip's description and its weights. The files of the format before
(``vecnormalize.pkl``, a zip without the description, a manifest without hashes) and SB3 zips
from elsewhere load only with ``allow_pickle=True`` (``--allow-pickle``): unpickling runs
whatever code a file holds. The names a manifest gives are plain file names inside its folder.
What the readers raise names the path and is a user error (:func:`agents.usage.user_input`).
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from .policy_files import (
    has_description,
    model_zip_bytes,
    read_policy,
    read_state_dicts,
    read_stats,
    read_variables,
    stats_json,
)
from .report import atomic_write_bytes, atomic_write_text
from .usage import user_input

__all__ = [
    "MODEL_FILE",
    "CONFIG_FILE",
    "STATS_FILE",
    "LEGACY_STATS_FILE",
    "MANIFEST",
    "CHECKPOINT_STATE",
    "BEST_DIR",
    "CHECKPOINT_DIR",
    "RUN_FORMAT",
    "PickleRequired",
    "PolicyFiles",
    "env_steps",
    "save_policy",
    "save_checkpoint",
    "publish_policy",
    "read_manifest",
    "read_checkpoint_state",
    "resolve_paths",
    "read_pair",
    "load_policy",
    "load_checkpoint",
    "load_model",
    "load_stats",
    "previous_run",
    "clear_previous_run",
]

MODEL_FILE = "model.zip"
CONFIG_FILE = "config.json"  # the run's configuration and manifest (agents.report.manifest)
STATS_FILE = "vecnormalize.json"
LEGACY_STATS_FILE = "vecnormalize.pkl"  # the pickled statistics of the format before
MANIFEST = "policy.json"  # OUT's and OUT/best's manifest
CHECKPOINT_STATE = "state.json"  # the checkpoint's manifest, with the run's state
BEST_DIR = "best"
CHECKPOINT_DIR = "checkpoint"
RUN_FORMAT = "bauv-run/1"
_PAIR_KEYS = ("model", "model_sha256", "vecnormalize", "vecnormalize_sha256", "num_timesteps")
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_HEX = re.compile(r"[0-9a-f]{64}")
_TAGGED = ("model-*.zip", "vecnormalize-*.json", "vecnormalize-*.pkl")
PICKLE_FLAG = "--allow-pickle (allow_pickle=True)"


class PickleRequired(ValueError):
    """A file that only unpickling could load, refused because pickles were not allowed."""


def env_steps(model) -> int:
    """Control steps done: SB3 counts decisions, each held for ``model.action_repeat`` steps."""
    return int(model.num_timesteps) * int(getattr(model, "action_repeat", 1))


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _refuse_pickle(path, what: str) -> PickleRequired:
    return PickleRequired(
        f"{what} {str(path)!r} can be loaded only by unpickling it, which runs whatever code the "
        f"file holds (a file of the format before safe loading, or from elsewhere): pass "
        f"{PICKLE_FLAG} to load it if you trust where it came from, or retrain"
    )


# -- writing ---------------------------------------------------------------------------------


def _write_pair(folder, model, vecnorm, manifest: str, extra: dict, tagged: bool) -> Path:
    folder = Path(folder)
    model_bytes, stats_bytes = model_zip_bytes(model), stats_json(vecnorm).encode()
    hashes = {"model_sha256": _sha256(model_bytes), "vecnormalize_sha256": _sha256(stats_bytes)}
    steps = env_steps(model)
    if tagged:
        names = {
            "model": f"model-{steps}-{hashes['model_sha256'][:12]}.zip",
            "vecnormalize": f"vecnormalize-{steps}-{hashes['vecnormalize_sha256'][:12]}.json",
        }
    else:
        names = {"model": MODEL_FILE, "vecnormalize": STATS_FILE}
    atomic_write_bytes(folder / names["vecnormalize"], stats_bytes)
    atomic_write_bytes(folder / names["model"], model_bytes)
    state = {
        **extra,
        "format": RUN_FORMAT,
        **names,
        **hashes,
        "num_timesteps": steps,
        "sb3_num_timesteps": int(model.num_timesteps),
        "action_repeat": int(getattr(model, "action_repeat", 1)),
    }
    path = atomic_write_text(folder / manifest, json.dumps(state, indent=1, default=str))
    if tagged:  # the manifest names the new pair: the older ones can go
        for pattern in _TAGGED:
            for old in folder.glob(pattern):
                if old.name not in names.values():
                    old.unlink(missing_ok=True)
    return path


def save_policy(folder, model, vecnorm, extra: dict | None = None, *, fixed_names=False) -> Path:
    """A policy folder (``OUT/best``): the content-tagged pair, then ``policy.json`` naming it
    (with ``extra``). ``fixed_names``: ``model.zip`` and ``vecnormalize.json`` instead, OUT's
    layout (training writes OUT's pair with :func:`publish_policy`)."""
    extra = dict(extra or {})
    return _write_pair(folder, model, vecnorm, MANIFEST, extra, tagged=not fixed_names)


def save_checkpoint(folder, model, vecnorm, extra: dict) -> Path:
    """Write a consistent checkpoint into ``folder`` and return its state file.

    The pair goes to content-tagged files and ``state.json`` (written last) names them with
    their hashes, with ``extra`` (the run's state), the update count and the recent episodes
    of SB3's ``ep_info_buffer`` (what a resume restores; JSON, no pickle). ``num_timesteps``
    counts control steps (SB3's count times the action repeat). A SAC model's replay buffer
    is not saved (``extra`` records that; :mod:`agents.training` on resuming one).
    """
    episodes = [
        [float(ep["r"]), int(ep["l"]), float(ep["t"])] for ep in (model.ep_info_buffer or [])
    ]
    extra = {**extra, "n_updates": int(getattr(model, "_n_updates", 0)), "episodes": episodes}
    return _write_pair(folder, model, vecnorm, CHECKPOINT_STATE, extra, tagged=True)


def publish_policy(checkpoint, out) -> Path:
    """Copy the checkpoint's verified pair to ``out``'s fixed names (the final policy)."""
    state = read_checkpoint_state(checkpoint)
    files = PolicyFiles(
        Path(checkpoint) / state["model"], Path(checkpoint) / state["vecnormalize"], state
    )
    model_bytes, stats_bytes = read_pair(files)
    out = Path(out)
    atomic_write_bytes(out / STATS_FILE, stats_bytes)
    atomic_write_bytes(out / MODEL_FILE, model_bytes)
    keep = ("model_sha256", "vecnormalize_sha256", "num_timesteps", "sb3_num_timesteps")
    manifest = {k: state[k] for k in keep if k in state}
    manifest |= {"format": RUN_FORMAT, "model": MODEL_FILE, "vecnormalize": STATS_FILE}
    (out / LEGACY_STATS_FILE).unlink(missing_ok=True)  # never beside a pair it does not belong to
    return atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1))


# -- reading ---------------------------------------------------------------------------------


def _plain_name(folder: Path, state: dict, key: str, file: Path) -> Path:
    """``folder / state[key]``, for a plain file name only (no folder part, not absolute)."""
    name = state[key]
    if not (isinstance(name, str) and _NAME.fullmatch(name) and name not in (".", "..")):
        raise ValueError(
            f"{str(file)!r}: {key} must be a plain file name inside {str(folder)!r} (letters, "
            f"digits, '_', '.', '-'; no folder part, not absolute), got {name!r}"
        )
    path = folder / name
    if path.is_symlink() or path.resolve().parent != folder.resolve():
        raise ValueError(f"{str(file)!r}: {key} {name!r} leads outside {str(folder)!r}")
    return path


def _read_json(file: Path) -> dict:
    try:
        state = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ValueError(f"{str(file)!r} is unreadable ({err}); the file may be truncated") from err
    if not isinstance(state, dict):
        raise ValueError(f"{str(file)!r} must hold a JSON object, got {type(state).__name__}")
    return state


def read_manifest(folder, name: str = MANIFEST, *, legacy_ok: bool = False) -> dict:
    """A folder's manifest, checked: format, plain names, hashes, step count.

    A manifest of the format before (no ``format``: a checkpoint's ``state.json`` without
    hashes) is returned with ``"format": None`` when ``legacy_ok``; otherwise it is refused.
    """
    with user_input():
        folder = Path(folder)
        file = folder / name
        state = _read_json(file)
        legacy = "format" not in state
        keys = ("model", "vecnormalize", "num_timesteps") if legacy else _PAIR_KEYS
        missing = [k for k in keys if k not in state]
        if missing:
            raise ValueError(
                f"{str(file)!r} is incomplete: it lacks {', '.join(map(repr, missing))} (expected "
                f"the keys {', '.join(keys)} as `train.py train` writes them)"
            )
        if not legacy and state["format"] != RUN_FORMAT:
            raise ValueError(
                f"{str(file)!r} has format {state['format']!r}, expected {RUN_FORMAT!r}"
            )
        for key in ("model", "vecnormalize"):
            _plain_name(folder, state, key, file)
            if not legacy and not (
                isinstance(state[f"{key}_sha256"], str) and _HEX.fullmatch(state[f"{key}_sha256"])
            ):
                raise ValueError(f"{str(file)!r}: {key}_sha256 must be 64 hex digits")
        steps = state["num_timesteps"]
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"{str(file)!r}: num_timesteps must be an int >= 0, got {steps!r}")
        if legacy:
            if not legacy_ok:
                raise _refuse_pickle(file, "the checkpoint (no hashes; pickled statistics)")
            state["format"] = None
        return state


def read_checkpoint_state(folder, *, legacy_ok: bool = False) -> dict:
    """The checked ``state.json`` of a checkpoint folder (:func:`read_manifest`)."""
    with user_input():
        file = Path(folder) / CHECKPOINT_STATE
        if not file.is_file():
            raise FileNotFoundError(f"checkpoint state {str(file)!r} does not exist")
        return read_manifest(folder, CHECKPOINT_STATE, legacy_ok=legacy_ok)


@dataclass
class PolicyFiles:
    """Where a policy is: its model and statistics files and the manifest naming them (None:
    the format before, without hashes)."""

    model: Path
    stats: Path
    manifest: dict | None

    @property
    def legacy(self) -> bool:
        return self.manifest is None or self.manifest.get("format") is None


def _folder_files(p: Path, allow_pickle: bool, name: str = "ppo") -> PolicyFiles:
    for manifest in (CHECKPOINT_STATE, MANIFEST):
        if (p / manifest).is_file():
            state = read_manifest(p, manifest, legacy_ok=allow_pickle)
            return PolicyFiles(p / state["model"], p / state["vecnormalize"], state)
    if (p / MODEL_FILE).is_file():  # the format before: model.zip + vecnormalize.pkl
        if not (p / LEGACY_STATS_FILE).is_file():
            raise FileNotFoundError(
                f"no {MANIFEST} in folder {str(p)!r}: expected {MANIFEST} naming {MODEL_FILE} and "
                f"{STATS_FILE} as `train.py train --out FOLDER` writes them (a folder of the "
                f"format before holds {LEGACY_STATS_FILE} beside {MODEL_FILE}; a policy evaluated "
                "with other statistics than it was trained with acts on the wrong inputs)"
            )
        if not allow_pickle:
            raise _refuse_pickle(p, f"the policy folder (no {MANIFEST}; {LEGACY_STATS_FILE})")
        return PolicyFiles(p / MODEL_FILE, p / LEGACY_STATS_FILE, None)
    raise FileNotFoundError(
        f"no {name.upper()} model in folder {str(p)!r}: expected {MANIFEST}, {MODEL_FILE} and "
        f"{STATS_FILE} as written by `train.py train --out FOLDER`"
    )


def resolve_paths(path, *, allow_pickle: bool = False, algo: str = "ppo") -> PolicyFiles:
    """The :class:`PolicyFiles` of ``path``: a training folder, ``best``, ``checkpoint`` or a
    model ``.zip`` (its folder's manifest must name it). ``algo`` (``"ppo"``, ``"sac"``): the
    agent the messages name.

    Raises
    ------
    FileNotFoundError
        Naming the path and the files that were expected there.
    PickleRequired
        A folder of the format before, without ``allow_pickle``.
    """
    with user_input():
        label = algo.upper()
        if path is None:
            raise ValueError(
                f"the {algo} agent needs path=FOLDER (what `train.py train --out FOLDER` wrote) "
                f"or path=MODEL.zip; got path=None (agent spec '{algo}=PATH')"
            )
        p = Path(path)
        if p.is_dir():
            files = _folder_files(p, allow_pickle, algo)
        elif p.suffix == ".zip" or p.with_suffix(".zip").is_file():
            model = p if p.suffix == ".zip" else p.with_suffix(".zip")
            if not model.is_file():
                raise FileNotFoundError(f"{label} model file {str(model)!r} does not exist")
            files = _folder_files(model.parent, allow_pickle, algo)
            if files.model.name != model.name:
                raise ValueError(
                    f"the manifest of {str(model.parent)!r} names {files.model.name!r}, not "
                    f"{model.name!r}: give the folder, or a model its manifest names"
                )
        else:
            raise FileNotFoundError(
                f"{label} model path {str(p)!r} does not exist: expected a training folder "
                f"(with {MANIFEST}, {MODEL_FILE} and {STATS_FILE}) or a model .zip"
            )
        if not files.model.is_file():
            raise FileNotFoundError(f"{label} model file {str(files.model)!r} does not exist")
        if not files.stats.is_file():
            raise FileNotFoundError(
                f"observation statistics {str(files.stats)!r} not found beside the model "
                f"{str(files.model)!r}: expected the statistics that training saves with it (a "
                "policy evaluated with other statistics than it was trained with acts on the "
                "wrong inputs)"
            )
        return files


def read_pair(files: PolicyFiles) -> tuple[bytes, bytes]:
    """The bytes of the model and the statistics, each checked against the manifest's hash."""
    with user_input():
        out = []
        for key, path in (("model", files.model), ("vecnormalize", files.stats)):
            data = path.read_bytes()
            want = None if files.legacy else files.manifest[f"{key}_sha256"]
            if want is not None and _sha256(data) != want:
                raise ValueError(
                    f"{str(path)!r} does not match the SHA-256 its manifest records: the file "
                    "was truncated or changed, or a save of the pair was interrupted (the model "
                    "and the statistics may come from different saves). Use the checkpoint "
                    "(OUT/checkpoint), or `train.py train --resume`, which rewrites a finished "
                    "run's final policy from it"
                )
            out.append(data)
        return out[0], out[1]


def load_stats(path, data: bytes | None = None, *, allow_pickle: bool = False):
    """The statistics in ``path``: a :class:`~agents.policy_files.NormStats` from JSON, or,
    only with ``allow_pickle``, the VecNormalize a pickle holds."""
    with user_input():
        path = Path(path)
        data = path.read_bytes() if data is None else data
        if path.suffix == ".json":
            return read_stats(data, f"observation statistics {str(path)!r}")
        if not allow_pickle:
            raise _refuse_pickle(path, "the observation statistics")
        from stable_baselines3.common.vec_env import VecNormalize

        try:
            stats = pickle.loads(data)
        except Exception as err:  # truncated pickle, wrong file, missing class
            raise ValueError(
                f"could not read the observation statistics {str(path)!r}: "
                f"{type(err).__name__}: {err}. Expected the VecNormalize pickle of the format "
                f"before ({LEGACY_STATS_FILE})"
            ) from err
        if not isinstance(stats, VecNormalize):
            raise ValueError(
                f"{str(path)!r} holds a {type(stats).__name__}, expected a VecNormalize "
                "(observation statistics) as saved by training"
            )
        return stats


def load_model(path, data: bytes | None = None, *, allow_pickle: bool = False, algo: str = "ppo"):
    """The policy in a model zip: rebuilt without pickle (:func:`agents.policy_files.read_policy`;
    a PPO or a SAC policy, whichever the zip describes) when the zip describes it, or, only
    with ``allow_pickle``, SB3's ``PPO.load`` (``algo="sac"``: ``SAC.load``)."""
    with user_input():
        path = Path(path)
        data = path.read_bytes() if data is None else data
        label = algo.upper()
        where = f"the {label} model {str(path)!r}"
        if has_description(data, where):
            return read_policy(data, where)
        if not allow_pickle:
            raise _refuse_pickle(
                path, f"the {label} model (a zip without the policy's description)"
            )
        import io

        from stable_baselines3 import PPO, SAC

        try:
            return {"ppo": PPO, "sac": SAC}[algo].load(io.BytesIO(data), device="cpu")
        except Exception as err:  # zipfile, pickle, torch and KeyError all mean a bad file
            raise ValueError(
                f"could not load {where}: {type(err).__name__}: {err}. Expected a "
                f"stable-baselines3 {label} .zip; the file may be truncated or corrupted"
            ) from err


def load_policy(path, *, allow_pickle: bool = False, algo: str = "ppo"):
    """(model, statistics, files) of a policy folder or model zip, the pair checked. The model
    is the algorithm the zip describes (its ``algorithm``: ``"ppo"``, ``"sac"``); ``algo`` names
    the agent in messages and picks SB3's class on the pickle path."""
    files = resolve_paths(path, allow_pickle=allow_pickle, algo=algo)
    model_bytes, stats_bytes = read_pair(files)
    stats = load_stats(files.stats, stats_bytes, allow_pickle=allow_pickle)
    model = load_model(files.model, model_bytes, allow_pickle=allow_pickle, algo=algo)
    return model, stats, files


def load_checkpoint(folder, state: dict, *, allow_pickle: bool = False):
    """(statistics, state dicts) of a checkpoint, for a resume: the weights and the optimizer
    state read with ``weights_only`` (a zip of the format before too), the statistics as
    :func:`load_stats` reads them. A SAC checkpoint's entropy coefficient (the zip's
    ``pytorch_variables.pth``, weights only) comes as the state dicts' ``pytorch_variables``
    entry, which :func:`agents.resume.restore_model` takes out."""
    with user_input():
        folder = Path(folder)
        files = PolicyFiles(folder / state["model"], folder / state["vecnormalize"], state)
        for path in (files.model, files.stats):
            if not path.is_file():
                raise FileNotFoundError(
                    f"{str(path)!r}, which {str(folder / CHECKPOINT_STATE)!r} names, does not exist"
                )
        model_bytes, stats_bytes = read_pair(files)
        stats = load_stats(files.stats, stats_bytes, allow_pickle=allow_pickle)
        where = f"the checkpoint model {str(files.model)!r}"
        params = read_state_dicts(model_bytes, where)
        variables = read_variables(model_bytes, where)
        if variables:  # SAC's log_ent_coef (PPO has none)
            params["pytorch_variables"] = variables
        return stats, params


# -- a fresh run in a used folder ------------------------------------------------------------

_RUN_FILES = (MANIFEST, MODEL_FILE, STATS_FILE, LEGACY_STATS_FILE, "curve.csv")


def previous_run(out) -> str | None:
    """What of a previous training run ``out`` holds (a phrase), or None."""
    out = Path(out)
    steps = None
    for file in (out / MANIFEST, out / CHECKPOINT_DIR / CHECKPOINT_STATE):
        try:
            steps = json.loads(file.read_text())["num_timesteps"]
            break
        except (OSError, ValueError, KeyError, TypeError):
            continue
    at = "" if steps is None else f" ({steps} steps)"
    if (out / MANIFEST).is_file() or (out / MODEL_FILE).is_file():
        return f"a finished run{at}"
    if (out / CHECKPOINT_DIR / CHECKPOINT_STATE).is_file():
        return f"an unfinished run (checkpoint{at})"
    found = [n for n in _RUN_FILES if (out / n).exists()]
    found += [n + "/" for n in (BEST_DIR, CHECKPOINT_DIR) if (out / n).exists()]
    return f"the files of a previous run ({', '.join(found)})" if found else None


def clear_previous_run(out) -> None:
    """Remove a previous run's policies, statistics and curve from ``out`` (for --overwrite)."""
    out = Path(out)
    for name in _RUN_FILES:
        (out / name).unlink(missing_ok=True)
    for name in (BEST_DIR, CHECKPOINT_DIR):
        if (out / name).is_dir():
            shutil.rmtree(out / name)
