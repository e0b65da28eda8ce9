"""Running a protocol's evaluation cases: one agent, one env id, a slice of the cases at once.

The unit of work of ``train.py robustness`` (:mod:`agents.robustness`) is a *shard*: one agent
on one env id over a contiguous slice of the protocol's evaluation cases (the sets chosen, in
the protocol's order). A shard runs its cases together on the native vector env, one sub-env
per case, each sub-env given its case's scenario (a fixed one, or a distribution it draws from
the case's seed) and reset with the case's seed (:func:`agents.evaluation.rollout_batch`).

Common random numbers: a case is (scenario, seed), and everything random in its episode (the
drawn scenario, the current's realisation, the sensor noise, the start) comes from the case's
seed through the env's streams, none of it from the agent. So every agent meets, on a case,
the same vehicle, sea and sensors, whatever shard or worker runs it; a paired comparison of two
agents is a comparison on the same conditions (tests/test_robustness.py checks it).

:func:`robustness_unit` is the shard as a unit of :mod:`agents.engine` (plain JSON in, plain JSON
out).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

import bauv_env
from bauv_env.protocol import PROTOCOL_DIR, Case, load_protocol
from bauv_env.validation import choice, integer

from .evaluation import make_vector_env, parse_agent_spec, rollout_batch, score
from .registry import agent_spec, make_agent

__all__ = [
    "DIVERGED_RMSE",
    "protocol_cases",
    "protocol_sha256",
    "shard_bounds",
    "run_shard",
    "robustness_unit",
    "failure",
]

#: An episode that ran to its end with a tracking-phase RMSE above this (m) has *diverged*: it
#: lost the path rather than tracked it badly. Four times the acquisition threshold (0.25 m,
#: :mod:`bauv_env.tracking_phase`); on the nominal figure-eight every classical agent's tracking
#: RMSE is below 0.25 m, so 1 m is far outside tracking.
DIVERGED_RMSE = 1.0


def protocol_sha256(name: str) -> str:
    """SHA-256 of the protocol's file: a record names the exact sets it was scored on."""
    load_protocol(name)  # checks the name
    return hashlib.sha256((PROTOCOL_DIR / f"{name}.json").read_bytes()).hexdigest()


def protocol_cases(name: str, sets=None) -> list[Case]:
    """The evaluation cases of ``sets`` (default: every evaluation set) of protocol ``name``,
    set by set in the order given (the protocol's order by default), each set's in its order."""
    protocol = load_protocol(name)
    if sets is None:
        sets = protocol.evaluation_sets
    if isinstance(sets, str) or not list(sets):
        raise ValueError(f"sets must be a non-empty list of set names, got {sets!r}")
    cases = []
    for set_name in sets:
        cases.extend(
            protocol.cases(choice(f"protocol {name!r} set", set_name, protocol.evaluation_sets))
        )
    return cases


def shard_bounds(n_cases: int, batch_size: int) -> list[tuple[int, int]]:
    """[start, stop) slices covering ``n_cases`` in as few shards of at most ``batch_size`` as
    possible, of near-equal size (1105 cases at 1024: two of 552 and 553, not 1024 and 81: a
    vector env's cost per episode falls with its batch)."""
    n_cases = integer("n_cases", n_cases, minimum=1)
    batch_size = integer("batch_size", batch_size, minimum=1)
    shards = math.ceil(n_cases / batch_size)
    edges = [round(i * n_cases / shards) for i in range(shards + 1)]
    return list(zip(edges[:-1], edges[1:], strict=True))


def failure(record: dict) -> str | None:
    """``"terminated"`` (the env ended the episode: position error above its ``max_error``, 20 m,
    or a state not finite), ``"diverged"`` (ran to the end with a tracking-phase RMSE above
    :data:`DIVERGED_RMSE`, or none), or None: the episode tracked."""
    if record.get("terminated"):
        return "terminated"
    rmse = record.get("rmse_track")
    if rmse is None or not math.isfinite(rmse) or rmse > DIVERGED_RMSE:
        return "diverged"
    return None


def _json_safe(value):
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def run_shard(
    agent: str,
    env_id: str,
    protocol: str,
    sets,
    start: int,
    stop: int,
    *,
    env_kwargs: dict | None = None,
    allow_pickle: bool = False,
) -> list[dict]:
    """Score ``agent`` (a spec: ``"pid"``, ``"ppo=DIR"``) on cases ``[start, stop)`` of
    :func:`protocol_cases`; one record per case, in order.

    A record is the evaluation's (:func:`agents.evaluation.score`: every metric of the table)
    with the case (protocol, set, index in its set, seed, a sweep's factor and value), the
    scenario the episode ran (its non-nominal fields; a distribution case's draw), and its
    ``failure`` (:func:`failure`). The agent is built on the nominal env: it never sees the
    scenario.
    """
    cases = protocol_cases(protocol, sets)
    start = integer("start", start, minimum=0, maximum=len(cases) - 1)
    stop = integer("stop", stop, minimum=start + 1, maximum=len(cases))
    cases = cases[start:stop]
    name, options = parse_agent_spec(agent)
    if allow_pickle and agent_spec(name).needs_path:
        options = {**options, "allow_pickle": True}
    kwargs = dict(env_kwargs or {})
    loaded = load_protocol(protocol)
    single = bauv_env.make(env_id, **kwargs)
    venv = make_vector_env(env_id, len(cases), {**kwargs, "scenario": [c.scenario for c in cases]})
    try:
        policy = make_agent(name, single, **options)
        if not getattr(policy, "batched", False):
            raise ValueError(
                f"agent {agent!r} does not act on a batch of observations; a protocol is scored "
                "on the vector env (agents.base: batched)"
            )
        trajectories = rollout_batch(
            venv, policy, [c.seed for c in cases], agent_name=name, env_id=env_id
        )
    finally:
        venv.close()
        single.close()
    records = []
    for case, traj in zip(cases, trajectories, strict=True):
        record = {k: _json_safe(v) for k, v in score(traj).items()}
        record.update({"factor": None, "value": None, **case.record()})  # the same keys always
        record["scenario"] = {k: _json_safe(v) for k, v in loaded.draw(case).to_dict().items()}
        record["failure"] = failure(record)
        records.append(record)
    return records


def robustness_unit(config: dict, unit_dir: Path) -> dict:
    """The shard ``config`` as a unit of :mod:`agents.engine`: ``{"records": [...]}``.

    ``config``: ``agent``, ``env_id``, ``protocol``, ``protocol_sha256`` (checked against the
    installed file: a shard is never scored on a changed protocol under an old key), ``sets``,
    ``start``, ``stop``, ``env_kwargs``, ``allow_pickle``.
    """
    expected = protocol_sha256(config["protocol"])
    if config.get("protocol_sha256") != expected:
        raise ValueError(
            f"protocol {config['protocol']!r}: the unit was made for file SHA-256 "
            f"{config.get('protocol_sha256')}, the installed file is {expected}"
        )
    records = run_shard(
        config["agent"],
        config["env_id"],
        config["protocol"],
        config["sets"],
        config["start"],
        config["stop"],
        env_kwargs=config.get("env_kwargs"),
        allow_pickle=bool(config.get("allow_pickle", False)),
    )
    return {"records": records}
