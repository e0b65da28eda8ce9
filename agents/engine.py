"""The experiment engine: independent units of work (training runs, evaluation and robustness
shards), run in this process or on Ray, stored so that a stopped sweep resumes.

A :class:`Unit` is a kind (a key of :data:`UNIT_KINDS`) and a plain JSON config; its key is the
SHA-256 of the canonical JSON of the kind, the config and :data:`ENGINE_VERSION`. A kind is a
function ``fn(config, unit_dir) -> dict`` named by ``"module:function"`` and imported when a
unit of that kind is run (a kind whose module is missing fails then, and only then). Its result
depends on the config alone (seeds included), never on the worker count or on where it ran:
:func:`run_units` returns the results in the order of the units, the same bit for bit whether
they ran in this process or on any number of Ray workers (tested).

The store, one folder per unit::

    STORE/<key>/unit.json      the kind, the config and the key (written before the unit runs)
    STORE/<key>/worker.pid     the process running it (written before the kind is called)
    STORE/<key>/...            whatever the kind keeps (a training run and its checkpoint)
    STORE/<key>/result.json    the envelope: key, kind, result (the kind's, through
                               json_safe: numpy numbers as Python's, NaN as null), wall_s,
                               worker {pid, host}, started, finished; written atomically and
                               last (its presence means done) by the process that ran the unit

A unit whose ``result.json`` exists is not run again: its stored result is returned. One that
did not finish is run again and its kind resumes from what it kept. Units with the same key
run once. Nothing locks the store: two sweeps must not run the same units at the same time.

Where they run (``workers``):

* ``1``: here, one after the other, without importing ray (debugging, small runs, tests).
* ``None`` or ``N > 1``: Ray tasks, at most one per CPU (``None``: ``os.cpu_count()`` on a
  local instance, the cluster's CPUs on a joined one) or N at once. ``address=None`` starts a
  local instance for the call, bound to 127.0.0.1 (checked) and shut down at the end, on an
  error or on Ctrl-C; ``address="host:port"`` or ``"auto"`` joins a running cluster (the
  store must then be a folder every node sees, and the package installed there), and only
  disconnects from it at the end. A process already connected to Ray (``ray.init`` called
  by the caller) is used as it is and left connected.

What Ray costs here (``benchmarks/bench_engine.py``, 2 shared cores): a local instance starts
in 5-9 s, and a unit takes 10-22 ms more than in this process; below a few minutes of work,
``workers=1`` is as fast.

A worker that dies (killed, out of memory) has its unit retried up to ``max_retries`` times by
Ray, and a training unit resumes from its last checkpoint; a unit that raises is a bug or a bad
input: it is not retried, and :class:`UnitError` names its kind, key and folder. Every
worker runs one BLAS/OpenMP thread (the variables of :data:`WORKER_ENV`).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import logging
import math
import numbers
import os
import shutil
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from bauv_env.validation import boolean, choice, describe, integer

from .progress import LOG_INTERVAL, Progress
from .report import atomic_write_text
from .usage import user_input

__all__ = [
    "ENGINE_VERSION",
    "UNIT_KINDS",
    "WORKER_ENV",
    "Unit",
    "UnitError",
    "unit_key",
    "run_units",
    "read_envelopes",
    "remove_store",
    "execute_unit",
    "kind_function",
    "check_units",
    "ray_instance",
    "json_safe",
]

#: Part of every unit's key: a change of the store's format or of what a key means makes new
#: keys (and leaves the old folders alone). The results also depend on the package's code,
#: which the key does not hold: a store belongs to one version of the code.
ENGINE_VERSION = 1

#: Every unit kind: name -> "module:function", imported when a unit of that kind runs.
UNIT_KINDS = {
    "train": "agents.units:train_unit",
    "evaluate": "agents.units:evaluate_unit",
    "robustness": "agents.robustness:robustness_unit",
    "tune-trial": "agents.tune:trial_unit",
}

#: What every worker process sees: one BLAS/OpenMP thread (on this shared 2-core machine two
#: stall whenever another process is busy), and a plotting backend that needs no display.
WORKER_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "MPLBACKEND": "Agg",
}

# The environment a local Ray instance starts in, besides WORKER_ENV: Ray binds it to the
# machine's network address unless RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 (measured, ray 2.60:
# then the GCS, the raylet and the workers listen on 127.0.0.1), sends usage statistics unless
# RAY_USAGE_STATS_ENABLED=0, and starts its workers at nice 15 unless RAY_worker_niceness=0:
# on a machine shared with other work at nice 0 (this one) they then get what that work
# leaves (measured while another process kept one of the two cores busy: a sweep on 2 workers
# at nice 15 ran at 0.6x the speed of the same units in this process; at nice 0 they share).
_LOCAL_RAY_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_worker_niceness": "0",
}

UNIT_FILE = "unit.json"
RESULT_FILE = "result.json"
PID_FILE = "worker.pid"
KEY_CHARS = 16  # hex digits of the SHA-256 kept: 64 bits, no collision in any real sweep


class UnitError(RuntimeError):
    """A unit failed: it raised, its worker died more often than retried, or its folder in
    the store holds another unit or a damaged file. The message names the kind, the key and
    the folder; the unit's own exception, where there is one, is the ``__cause__`` (on Ray,
    Ray's ``RayTaskError``, which is also an instance of the unit's exception class and shows
    the worker's traceback)."""


@dataclass(frozen=True)
class Unit:
    """One unit of work: a kind of :data:`UNIT_KINDS` and its plain JSON config."""

    kind: str
    config: dict = field(default_factory=dict)

    @property
    def key(self) -> str:
        return unit_key(self)


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def unit_key(unit: Unit) -> str:
    """The first 16 hex digits of the SHA-256 of the canonical JSON (sorted keys, no spaces)
    of ``{"kind", "config", "engine_version"}``."""
    text = _canonical({"kind": unit.kind, "config": unit.config, "engine_version": ENGINE_VERSION})
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:KEY_CHARS]


# -- checks ----------------------------------------------------------------------------------


def _check_json(where: str, value) -> None:
    """Plain JSON data only: str, int, finite float, bool, None, lists, dicts keyed by str.

    Not tuples (the stored config would hold a list, and the kind would get another value
    than the caller gave), numpy numbers or non-finite floats."""
    if value is None or type(value) in (str, bool, int):
        return
    if type(value) is float:
        if not math.isfinite(value):
            raise ValueError(
                f"{where} must be a finite number (JSON has no NaN or inf), got {value!r}"
            )
        return
    if type(value) is list:
        for i, item in enumerate(value):
            _check_json(f"{where}[{i}]", item)
        return
    if type(value) is dict:
        for k, item in value.items():
            if type(k) is not str:
                raise TypeError(
                    f"{where} must have str keys (JSON objects do), got the key {describe(k)}"
                )
            _check_json(f"{where}[{k!r}]", item)
        return
    hint = ""
    if hasattr(value, "dtype"):
        hint = " (convert numpy values with int(), float() or .tolist())"
    elif isinstance(value, tuple):
        hint = " (give a list)"
    raise TypeError(
        f"{where} must be plain JSON data (str, int, float, bool, None, list, or dict with str "
        f"keys), got {describe(value)}{hint}"
    )


def kind_function(kind: str):
    """The function of unit kind ``kind``, imported from its ``"module:function"``."""
    choice("unit kind", kind, UNIT_KINDS)
    target = UNIT_KINDS[kind]
    module, _, name = target.partition(":")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise UnitError(
            f"unit kind {kind!r} is {target!r}, which cannot be loaded "
            f"({type(err).__name__}: {err})"
        ) from err
    return fn


def check_units(units) -> list[Unit]:
    """The units as a list, each checked: a :class:`Unit` of a known kind (importable) with a
    plain JSON config, which the kind's ``check_config`` (where it has one) accepts."""
    with user_input():
        if isinstance(units, (str, bytes, Unit)) or not isinstance(units, Sequence):
            raise TypeError(f"units must be a list of Unit, got {describe(units)}")
        out = []
        for i, unit in enumerate(units):
            if not isinstance(unit, Unit):
                raise TypeError(f"units[{i}] must be a Unit(kind, config), got {describe(unit)}")
            choice(f"units[{i}].kind", unit.kind, UNIT_KINDS)
            if type(unit.config) is not dict:
                raise TypeError(f"units[{i}].config must be a dict, got {describe(unit.config)}")
            _check_json(f"units[{i}].config", unit.config)
            out.append(unit)
        for kind in dict.fromkeys(u.kind for u in out):
            fn = kind_function(kind)
            check = getattr(fn, "check_config", None)
            if check is not None:
                for i, unit in enumerate(out):
                    if unit.kind == kind:
                        try:
                            check(unit.config)
                        except (ValueError, TypeError) as err:
                            cls = TypeError if isinstance(err, TypeError) else ValueError
                            where = f"units[{i}] ({kind}, key {unit.key})"
                            raise cls(f"{where}: {err}") from err
        return out


def _check_options(store, workers, address, progress, max_retries, log_to_driver) -> Path:
    with user_input():
        if not isinstance(store, (str, os.PathLike)) or os.fspath(store) in ("", b""):
            raise TypeError(f"store must be a folder path, got {describe(store)}")
        if workers is not None:
            integer("workers", workers, minimum=1)
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise ValueError(
                "address must be None (start a local Ray instance) or a cluster's "
                f"'host:port' or 'auto', got {describe(address)}"
            )
        if workers == 1 and address is not None:
            raise ValueError(
                f"workers=1 runs the units in this process; address={address!r} asks for a Ray "
                "cluster: give workers=None or > 1 with it"
            )
        boolean("progress", progress)
        boolean("log_to_driver", log_to_driver)
        integer("max_retries", max_retries, minimum=0)
        store = Path(os.fsdecode(os.fspath(store))).resolve()
        if store.exists() and not store.is_dir():
            raise ValueError(f"store {str(store)!r} is a file, not a folder")
        return store


def _read_json(path: Path, what: str) -> dict:
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise UnitError(f"{what} {str(path)!r} is unreadable ({err})") from err
    if not isinstance(value, dict):
        raise UnitError(f"{what} {str(path)!r} must hold a JSON object")
    return value


def _stored_unit(unit: Unit, folder: Path) -> bool:
    """Whether ``folder`` holds this unit's unit.json (False: none yet); UnitError where it
    holds another unit's, a damaged one, or a result without one."""
    path = folder / UNIT_FILE
    if not path.exists():
        if (folder / RESULT_FILE).exists():
            raise UnitError(
                f"the store folder {str(folder)!r} holds a {RESULT_FILE} but no {UNIT_FILE}: "
                "it was not written by this engine, or was damaged; remove the folder to run "
                "the unit again"
            )
        return False
    stored = _read_json(path, "the unit file")
    want = {"kind": unit.kind, "config": unit.config, "key": unit.key}
    got = {k: stored.get(k) for k in want}
    if _canonical(got) != _canonical(want):
        differ = [k for k in want if _canonical(got[k]) != _canonical(want[k])]
        raise UnitError(
            f"the store folder {str(folder)!r} holds another unit than the one of key "
            f"{unit.key} ({UNIT_FILE} differs in {', '.join(differ)}): the file was changed, "
            f"or the key collides; remove the folder to run the unit again"
        )
    return True


def _stored_result(unit: Unit, folder: Path) -> dict | None:
    """The stored envelope of a finished unit, or None."""
    path = folder / RESULT_FILE
    if not path.exists():
        return None
    envelope = _read_json(path, "the result file")
    if envelope.get("key") != unit.key or envelope.get("kind") != unit.kind:
        raise UnitError(
            f"the result file {str(path)!r} is for key {envelope.get('key')!r} kind "
            f"{envelope.get('kind')!r}, not key {unit.key} kind {unit.kind!r}; remove it to run "
            "the unit again"
        )
    if "result" not in envelope:
        raise UnitError(f"the result file {str(path)!r} holds no 'result'; remove it")
    return envelope


# -- running one unit (in this process or in a Ray worker: the same code) --------------------


def json_safe(value):
    """``value`` with numpy scalars and arrays as Python numbers and lists, tuples as lists
    and non-finite floats (NaN: a metric not defined in an episode) as None; TypeError for
    anything JSON cannot hold."""
    if value is None or isinstance(value, (str, bool)):
        return value
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy scalar or array
        return json_safe(value.tolist())
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        value = float(value)
        return value if math.isfinite(value) else None
    raise TypeError(f"a unit's result must be JSON data, got {describe(value)}")


def execute_unit(kind: str, config_text: str, key: str, store: str) -> dict:
    """Run one unit and store its envelope in ``STORE/<key>/result.json``; returns it.

    ``config_text`` is the canonical JSON of the config: the kind gets the config the store
    holds, the same value in every process. Writes ``worker.pid`` first (which process runs
    the unit, for whoever watches it), then calls the kind, then writes the result, last.
    """
    folder = Path(store) / key
    folder.mkdir(parents=True, exist_ok=True)
    host = socket.gethostname()
    atomic_write_text(folder / PID_FILE, f"{os.getpid()}\n")
    fn = kind_function(kind)
    started = time.time()
    t0 = time.perf_counter()
    result = fn(json.loads(config_text), folder)
    wall = time.perf_counter() - t0
    envelope = {
        "key": key,
        "kind": kind,
        "result": json_safe(result),
        "wall_s": round(wall, 3),
        "worker": {"pid": os.getpid(), "host": host},
        "started": started,
        "finished": time.time(),
        "engine_version": ENGINE_VERSION,
    }
    text = json.dumps(envelope, indent=1, allow_nan=False)
    atomic_write_text(folder / RESULT_FILE, text)
    return json.loads(text)


def _failure(unit: Unit, folder: Path, err: BaseException, how: str) -> UnitError:
    return UnitError(
        f"unit {unit.kind!r} of key {unit.key} (folder {str(folder)!r}) {how}: "
        f"{type(err).__name__}: {err}"
    )


# -- the sweep -------------------------------------------------------------------------------


def run_units(
    units,
    store,
    *,
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    max_retries: int = 3,
    log_to_driver: bool = False,
) -> list[dict]:
    """Run the units not yet done in ``store`` and return every unit's result, in order.

    Parameters
    ----------
    units : list of Unit
        Checked first, every one, before anything runs or Ray starts: a known kind, a plain
        JSON config (the error names the unit and the value), the kind's own config check.
    store : folder
        ``STORE/<key>/`` per unit (module docstring); created where missing. A unit already
        done there is not run again; a folder holding another unit is an error naming it.
    workers : int >= 1 or None
        1: in this process, one unit after the other, without ray. None: Ray, one unit per
        CPU. N > 1: Ray, at most N units at once.
    address : str or None
        None: a local Ray instance for this call (127.0.0.1 only). ``"host:port"`` or
        ``"auto"``: join that cluster.
    progress : bool
        A progress line of the units done (:class:`agents.progress.Progress`).
    max_retries : int >= 0
        Ray's retries of a unit whose worker died; a unit that raises is never retried.
    log_to_driver : bool
        Show the Ray workers' output here.

    Returns
    -------
    list of dict
        The kinds' results (as stored: JSON data), one per unit, in the order of ``units``;
        the envelopes (wall time, worker) are :func:`read_envelopes`'.

    Raises
    ------
    ValueError, TypeError
        A wrong option or unit, before anything runs (the message names it and the value).
    UnitError
        A folder of the store holds another unit or a damaged file (before anything runs),
        or a unit failed: the first to fail stops the sweep (the units in flight on Ray are
        cancelled); every unit finished until then is stored, and the next call resumes.
    """
    store = _check_options(store, workers, address, progress, max_retries, log_to_driver)
    units = check_units(units)
    keys = [u.key for u in units]
    unique = dict(zip(keys, units, strict=True))  # duplicates run once
    envelopes, pending = {}, []
    for key, unit in unique.items():
        folder = store / key
        if _stored_unit(unit, folder):
            envelope = _stored_result(unit, folder)
            if envelope is not None:
                envelopes[key] = envelope
                continue
        pending.append(unit)
    for unit in pending:  # written before any unit runs: a folder always says what it holds
        record = {"kind": unit.kind, "config": unit.config, "key": unit.key}
        record["engine_version"] = ENGINE_VERSION
        atomic_write_text(store / unit.key / UNIT_FILE, json.dumps(record, indent=1))
    with Progress(len(unique), "units", "units", enabled=progress, initial=len(envelopes)) as bar:
        if pending and workers == 1:
            for unit in pending:
                bar.note(f"{unit.kind} {unit.key}")
                try:
                    envelopes[unit.key] = execute_unit(
                        unit.kind, _canonical(unit.config), unit.key, str(store)
                    )
                except Exception as err:
                    raise _failure(unit, store / unit.key, err, "raised") from err
                bar.update()
        elif pending:
            with ray_instance(workers, address, log_to_driver=log_to_driver) as session:
                envelopes.update(_run_on_ray(session, pending, store, bar, workers, max_retries))
    return [envelopes[key]["result"] for key in keys]


def remove_store(store) -> None:
    """Remove the store ``store`` (what ``--overwrite`` replaces), after checking that it is
    one: every entry a unit's folder holding its ``unit.json``. A folder that is not a store
    (a user's own, under the name) is refused with ValueError and left as it is."""
    store = Path(os.fsdecode(os.fspath(store)))
    if not store.exists():
        return
    strangers = [p.name for p in store.iterdir() if not (p / UNIT_FILE).is_file()]
    if not store.is_dir() or strangers:
        raise ValueError(
            f"{str(store)!r} is not an experiment store (entries without {UNIT_FILE}: "
            f"{strangers[:5]}): not removed; move it away or choose another --out"
        )
    shutil.rmtree(store)


def read_envelopes(units, store) -> list[dict | None]:
    """The stored envelope of each unit (key, kind, result, wall_s, worker {pid, host},
    started, finished), or None for one not done; in the order of ``units``."""
    units = check_units(units)
    store = Path(os.fsdecode(os.fspath(store))).resolve()
    out = []
    for unit in units:
        folder = store / unit.key
        out.append(_stored_result(unit, folder) if _stored_unit(unit, folder) else None)
    return out


# -- Ray -------------------------------------------------------------------------------------


@dataclass
class _Session:
    """A connection to Ray: whether this engine started the instance, and whether its
    workers are known to inherit :data:`WORKER_ENV` (else each task asks for it)."""

    ray: object
    local: bool
    worker_env_inherited: bool


_SESSION: _Session | None = None  # the connection ray_instance() made, while it is open


@contextlib.contextmanager
def _environ(values: dict):
    """``os.environ`` with ``values`` in the block, as it was after."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def ray_instance(workers: int | None = None, address: str | None = None, *, log_to_driver=False):
    """A Ray connection for the block: a local instance (``address=None``) or a joined cluster.

    The local instance has ``workers`` CPUs (None: ``os.cpu_count()``), no dashboard, no
    usage statistics, workers at the driver's priority (Ray's default is nice 15) and listens
    on 127.0.0.1 only: Ray binds it to the machine's network
    address unless ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` is in the environment when it
    starts (measured, ray 2.60), so it is set, and the GCS address is checked after the start
    (RuntimeError otherwise). It is started with ``address="local"``: ``ray.init()`` without
    an address would join a cluster named by ``RAY_ADDRESS`` or the last one ``ray start``
    began on this machine. Its processes inherit :data:`WORKER_ENV` (set in the environment
    while it starts): a job-level ``runtime_env`` would do the same but starts each worker
    anew, ~2 s more for the first task here. A joined cluster's workers get it by
    ``runtime_env``; a cluster on 127.0.0.1 (another process's local instance) is joined with
    this driver on 127.0.0.1 too. Ray 2.60 starts a local instance with token authentication
    (the token in ``~/.ray/auth_token``): a process that joins one needs
    ``RAY_AUTH_MODE=token`` in its environment. On exit, Ctrl-C and errors included, a local
    instance is shut down and a joined cluster disconnected from (the cluster goes on).
    Inside the block, :func:`run_units` uses this connection. A process already connected to
    Ray is used as it is, and left connected.
    """
    global _SESSION
    if workers is not None:
        integer("workers", workers, minimum=1)
    if address == "local":
        address = None
    try:
        import ray
    except ImportError as err:
        raise ImportError(
            f"workers={workers!r} runs the units on Ray, which is not installed ({err}): "
            "install it (pip install 'ray>=2.60'), or run them here with workers=1"
        ) from err

    if ray.is_initialized():  # the caller's connection (or ours, from an enclosing block)
        if _SESSION is not None:
            yield _SESSION
        else:
            yield _Session(ray, local=False, worker_env_inherited=False)
        return
    quiet = {"log_to_driver": bool(log_to_driver), "logging_level": logging.WARNING}
    try:
        if address is None:
            # The instance's processes inherit the environment of the start (and the workers
            # the raylet starts later, the raylet's): one thread, loopback, no usage reports.
            with _environ({**WORKER_ENV, **_LOCAL_RAY_ENV}), _loopback():
                ray.init(
                    address="local",  # None would join RAY_ADDRESS's or `ray start`'s cluster
                    num_cpus=int(workers or os.cpu_count() or 1),
                    include_dashboard=False,
                    **quiet,
                )
            gcs = str(ray.get_runtime_context().gcs_address)
            if not gcs.startswith("127.0.0.1"):
                raise RuntimeError(
                    f"the local Ray instance listens on {gcs}, not on 127.0.0.1: it would "
                    "accept connections from the network (RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 "
                    "was set before ray.init(), which binds ray 2.60 to 127.0.0.1)"
                )
            session = _Session(ray, local=True, worker_env_inherited=True)
        else:
            # A cluster on this machine's loopback (a local instance of another process):
            # this driver must take 127.0.0.1 as its node's address too, or it waits for a
            # raylet on the network address that never comes (measured: ray.init hung).
            loopback = _loopback_address(address)
            env = {"RAY_USAGE_STATS_ENABLED": "0"}
            if loopback:
                env["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
            with _environ(env), _loopback() if loopback else contextlib.nullcontext():
                ray.init(address=address, runtime_env={"env_vars": dict(WORKER_ENV)}, **quiet)
            session = _Session(ray, local=False, worker_env_inherited=True)
    except BaseException:
        ray.shutdown()  # whatever the start left running
        raise
    _SESSION = session
    try:
        yield session
    finally:
        _SESSION = None
        ray.shutdown()  # a local instance stops; a joined cluster is only disconnected from


@contextlib.contextmanager
def _loopback():
    """Ray's rule for the node's address set to 127.0.0.1 while a local instance starts.

    RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 in the environment (set by the caller of this block)
    is what the instance's processes read; the driver's ray read it once, when it was first
    imported, which may be before the block: its flag is put right for the start and put
    back after (a later join of a cluster in this process needs the network's address).
    """
    from ray._private import ray_constants

    before = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before


def _loopback_address(address: str) -> bool:
    """Whether the cluster ``address`` names (``"auto"``: the one Ray would find) is on
    127.0.0.1."""
    if address == "auto":
        try:
            from ray._private.services import canonicalize_bootstrap_address

            address = canonicalize_bootstrap_address("auto") or ""
        except Exception:  # no cluster to find: ray.init says so
            return False
    host = address.split("://")[-1].rsplit(":", 1)[0].strip("[]")
    return host in ("127.0.0.1", "localhost", "::1")


def _run_on_ray(session: _Session, pending, store: Path, bar, workers, max_retries) -> dict:
    """Run ``pending`` as Ray tasks, at most ``workers`` at once; {key: envelope}."""
    ray = session.ray
    if workers is None:  # one per CPU of the instance or cluster
        workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
    options = {"num_cpus": 1, "max_retries": int(max_retries), "retry_exceptions": False}
    if not session.worker_env_inherited:
        options["runtime_env"] = {"env_vars": dict(WORKER_ENV)}
    remote = ray.remote(execute_unit).options(**options)
    queue, running, done = list(pending), {}, {}
    try:
        while queue or running:
            # Bound the units in flight ourselves: a joined cluster may have more CPUs than
            # the caller asked for, and a unit submitted late sees the store as it is then.
            while queue and len(running) < workers:
                unit = queue.pop(0)
                ref = remote.remote(unit.kind, _canonical(unit.config), unit.key, str(store))
                running[ref] = unit
            # wake at the progress interval: a log says the units are running (a training
            # unit can take many minutes with nothing finishing)
            ready, _ = ray.wait(list(running), num_returns=1, timeout=LOG_INTERVAL)
            if not ready:
                kinds = ", ".join(sorted({u.kind for u in running.values()}))
                bar.note(f"{len(running)} running ({kinds})")
                bar.set(bar.done)
            for ref in ready:
                unit = running.pop(ref)
                try:
                    done[unit.key] = ray.get(ref)
                except ray.exceptions.RayTaskError as err:  # the unit raised: not retried
                    cause = err.cause if isinstance(err.cause, BaseException) else err
                    raise _failure(unit, store / unit.key, cause, "raised") from err
                except ray.exceptions.RayError as err:  # its worker died too often
                    how = f"was lost by Ray after {max_retries} retries (its worker died)"
                    raise _failure(unit, store / unit.key, err, how) from err
                bar.note(f"{unit.kind} {unit.key}")
                bar.update()
    except BaseException:
        for ref in running:  # a joined cluster would run them on; a unit resumes next time
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    return done
