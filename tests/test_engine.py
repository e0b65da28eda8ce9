"""The experiment engine (agents/engine.py) and its unit kinds (agents/units.py).

The same units give the same stored results bit for bit in this process and on Ray workers;
a sweep resumes where it stopped, and refuses a store folder that holds another unit; a Ray
worker killed in the middle of a training unit is replaced and the unit resumes from its
checkpoint; the local Ray instance listens on 127.0.0.1 and its workers run one BLAS thread;
wrong inputs are answered before any unit runs.

One local Ray instance of two CPUs serves every test that needs one (``ray_session``), and the
units are tiny: short episodes (``omega=2``: one period of the lemniscate is 126 steps) and a
training run of 512 steps.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from agents import engine
from agents.engine import Unit, UnitError, read_envelopes, run_units

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "BAUV-Lemniscate-v0"
SHORT = {"omega": 2.0}  # one period: 6.3 s, 126 control steps

# A PPO run of a few seconds: two envs, small updates, one evaluation seed on short episodes.
TINY_HP = {
    "n_envs": 2,
    "n_steps": 64,
    "batch_size": 64,
    "n_epochs": 1,
    "action_repeat": 2,
    "env_mix": [{}],
    "n_eval_seeds": 1,
    "eval_env_ids": [ENV_ID],
    "env_kwargs": SHORT,
    "policy_kwargs": {"net_arch": [16, 16]},
}


def evaluate_units(agents=("pid", "hinf"), seed_groups=((0, 1), (2, 3))):
    return [
        Unit(
            "evaluate",
            {"agents": [a], "env_ids": [ENV_ID], "seeds": list(g), "env_kwargs": SHORT},
        )
        for a in agents
        for g in seed_groups
    ]


def train_unit(total=512, eval_freq=256, seed=0):
    config = {"env_id": ENV_ID, "seed": seed, "total_timesteps": total, "eval_freq": eval_freq}
    return Unit("train", {**config, "hyperparams": TINY_HP})


def stored_results(units, store) -> list[str]:
    """The results part of each unit's result.json, as canonical JSON text."""
    return [json.dumps(e["result"], sort_keys=True) for e in read_envelopes(units, store)]


def deterministic(result: dict) -> dict:
    """A train unit's result without ``history`` (wall times, resumes, the zip's own hash)."""
    return {k: v for k, v in result.items() if k != "history"}


def here_and_on_ray(units, here, there, **kwargs):
    """run_units in this process and on the Ray workers at the same time (the Ray driver in a
    thread): the same work in about half the time on two cores, and neither result may
    depend on the other. Returns (results here, results on Ray)."""
    on_ray = {}

    def ray_driver():
        try:
            on_ray["results"] = run_units(units, there, workers=2, progress=False, **kwargs)
        except BaseException as err:  # re-raised in the test's thread
            on_ray["error"] = err

    thread = threading.Thread(target=ray_driver)
    thread.start()
    try:
        results = run_units(units, here, workers=1, progress=False, **kwargs)
    finally:
        thread.join()
    if "error" in on_ray:
        raise on_ray["error"]
    return results, on_ray["results"]


@pytest.fixture(scope="module")
def ray_session():
    """One local Ray instance of two CPUs for the module, started by the engine as run_units
    starts its own. This process's OMP_NUM_THREADS is 3 while it starts: the workers must get
    1 from the engine, not from here."""
    pytest.importorskip("ray")
    saved = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "3"  # numpy has loaded: no effect on this process
    try:
        with engine.ray_instance(workers=2) as session:
            os.environ["OMP_NUM_THREADS"] = saved or "1"
            yield session
    finally:
        if saved is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = saved


@pytest.fixture(scope="module")
def sweep(tmp_path_factory, ray_session):
    """The evaluate sweep run in this process and on two Ray workers: (units, store, store)."""
    units = evaluate_units()
    here, there = tmp_path_factory.mktemp("here"), tmp_path_factory.mktemp("ray")
    here_and_on_ray(units, here, there)
    return units, here, there


# -- 1. the engine does not change the results ------------------------------------------------


def test_in_process_and_ray_store_the_same_results_bit_for_bit(sweep):
    units, here, there = sweep
    assert stored_results(units, here) == stored_results(units, there)
    records = [r for e in read_envelopes(units, there) for r in e["result"]["records"]]
    assert [(r["agent"], r["seed"]) for r in records] == [
        (a, s) for a in ("pid", "hinf") for s in range(4)
    ]
    assert all(
        r["acquisition_time"] is None or math.isfinite(r["acquisition_time"]) for r in records
    )
    # both Ray workers took part, and the envelope says who ran what, for how long
    envelopes = read_envelopes(units, there)
    assert len({e["worker"]["pid"] for e in envelopes}) == 2
    assert all(e["wall_s"] > 0 and e["worker"]["host"] for e in envelopes)
    assert {e["worker"]["pid"] for e in read_envelopes(units, here)} == {os.getpid()}


def test_the_results_returned_are_the_stored_ones_in_the_order_of_the_units(sweep):
    units, here, _ = sweep
    order = [units[2], units[0], units[2]]  # a duplicate is run once and returned twice
    results = run_units(order, here, workers=1, progress=False)
    stored = {e["key"]: e["result"] for e in read_envelopes(units, here)}
    assert results == [stored[u.key] for u in order]


def test_the_in_process_path_does_not_import_ray(tmp_path):
    code = (
        "import sys\n"
        "from agents.engine import Unit, run_units\n"
        f"units = [Unit('evaluate', {{'agents': ['zero'], 'env_ids': ['{ENV_ID}'], "
        f"'seeds': [0], 'env_kwargs': {SHORT!r}}})]\n"
        f"run_units(units, {str(tmp_path)!r}, workers=1, progress=False)\n"
        "print('ray' in sys.modules)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split()[-1] == "False"


# -- 2. a training unit: the same model in this process and on Ray ----------------------------


def test_a_training_unit_gives_the_same_model_in_process_and_on_ray(tmp_path, ray_session):
    unit = train_unit()
    (here,), (there,) = here_and_on_ray([unit], tmp_path / "here", tmp_path / "ray")
    assert json.dumps(deterministic(here), sort_keys=True) == json.dumps(
        deterministic(there), sort_keys=True
    )
    assert [r["timesteps"] for r in here["curve"]] == [256, 512]
    assert here["num_timesteps"] == 512 and here["history"]["resumed_from"] == 0
    # the folder loads as a PPO agent, as the result names it (relative to the store)
    from agents.checkpoints import load_policy

    load_policy(tmp_path / "ray" / there["policy"])

    # A run whose result.json was lost after it finished is not trained again.
    (tmp_path / "here" / unit.key / "result.json").unlink()
    (again,) = run_units([unit], tmp_path / "here", workers=1, progress=False)
    assert deterministic(again) == deterministic(here)
    assert again["history"]["timesteps_this_run"] == 0
    assert again["history"]["model_sha256"] == here["history"]["model_sha256"]


def test_an_evaluate_unit_scores_a_policy_of_a_train_unit_by_its_store_path(tmp_path):
    store = tmp_path / "store"
    (trained,) = run_units([train_unit(total=256, eval_freq=256)], store, workers=1, progress=False)
    unit = Unit(
        "evaluate",
        {
            "agents": [f"ppo={trained['policy']}"],
            "env_ids": [ENV_ID],
            "seeds": [0],
            "env_kwargs": SHORT,
        },
    )
    (result,) = run_units([unit], store, workers=1, progress=False)
    (record,) = result["records"]
    assert record["agent"] == "ppo" and record["seed"] == 0


# -- 3. resuming a sweep ---------------------------------------------------------------------


def test_a_sweep_resumes_only_the_unit_that_did_not_finish(tmp_path):
    units = evaluate_units(agents=("hinf",), seed_groups=((0,), (1,), (2,)))
    first = run_units(units, tmp_path, workers=1, progress=False)
    before = read_envelopes(units, tmp_path)
    (tmp_path / units[1].key / "result.json").unlink()
    assert read_envelopes(units, tmp_path)[1] is None
    again = run_units(units, tmp_path, workers=1, progress=False)
    after = read_envelopes(units, tmp_path)
    assert again == first
    assert [a["started"] == b["started"] for a, b in zip(after, before, strict=True)] == [
        True,
        False,
        True,
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(u.key for u in units)


def test_a_store_folder_of_another_unit_is_refused_before_any_unit_runs(tmp_path):
    units = evaluate_units(agents=("hinf",), seed_groups=((0,), (1,)))
    run_units(units, tmp_path, workers=1, progress=False)
    (tmp_path / units[0].key / "result.json").unlink()  # this one would run again
    unit_file = tmp_path / units[1].key / "unit.json"
    record = json.loads(unit_file.read_text())
    record["config"]["seeds"] = [7]
    unit_file.write_text(json.dumps(record))
    with pytest.raises(UnitError, match=f"{units[1].key}.*differs in config"):
        run_units(units, tmp_path, workers=1, progress=False)
    assert not (tmp_path / units[0].key / "result.json").exists()  # nothing ran
    unit_file.write_text('{"kind": "evaluate", "con')  # truncated
    with pytest.raises(UnitError, match=f"{units[1].key}/unit.json.* is unreadable"):
        run_units(units, tmp_path, workers=1, progress=False)


# -- 4. a worker killed in the middle of a training unit -------------------------------------


def test_a_killed_worker_is_replaced_and_the_training_resumes_from_its_checkpoint(
    tmp_path, ray_session
):
    budget = 2048
    train = train_unit(total=budget, eval_freq=256, seed=1)
    units = [train, *evaluate_units(agents=("zero",), seed_groups=((0,),))]
    folder = tmp_path / train.key
    killed = []

    def kill_after_the_first_checkpoint():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if (folder / "ppo" / "checkpoint" / "state.json").is_file():
                pid = int((folder / "worker.pid").read_text())
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_after_the_first_checkpoint, daemon=True)
    killer.start()
    results = run_units(units, tmp_path, workers=2, progress=False, max_retries=2)
    killer.join()
    assert killed, "the training unit finished before its worker could be killed"
    trained = results[0]
    assert 0 < trained["history"]["resumed_from"] < budget
    assert trained["num_timesteps"] == budget
    # one curve row per evaluation, none lost or repeated by the resume
    assert [r["timesteps"] for r in trained["curve"]] == list(range(256, budget + 1, 256))
    envelopes = read_envelopes(units, tmp_path)
    assert all(e is not None for e in envelopes)
    assert envelopes[0]["worker"]["pid"] != killed[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(u.key for u in units)


def test_a_unit_that_raises_stops_the_sweep_with_its_kind_and_key(tmp_path, ray_session):
    bad = Unit("evaluate", {"agents": ["hinf"], "env_ids": ["BAUV-Nowhere-v0"], "seeds": [0]})
    for workers in (1, 2):
        with pytest.raises(UnitError, match=f"'evaluate' of key {bad.key}.*BAUV-Nowhere-v0"):
            run_units([bad], tmp_path / str(workers), workers=workers, progress=False)
        assert not (tmp_path / str(workers) / bad.key / "result.json").exists()


# -- 5. the local instance: loopback, one thread per worker ----------------------------------


def test_the_local_instance_listens_on_loopback_and_its_workers_run_one_thread(ray_session, sweep):
    ray = ray_session.ray
    assert ray.get_runtime_context().gcs_address.startswith("127.0.0.1:")
    assert {n["NodeManagerAddress"] for n in ray.nodes()} == {"127.0.0.1"}

    @ray.remote(num_cpus=1)
    def threads():
        import torch

        return {v: os.environ.get(v) for v in engine.WORKER_ENV}, torch.get_num_threads()

    env, torch_threads = ray.get(threads.remote())
    assert env == engine.WORKER_ENV and torch_threads == 1
    # and the processes that ran the sweep's units were started with them
    for envelope in read_envelopes(sweep[0], sweep[2]):
        environ = Path(f"/proc/{envelope['worker']['pid']}/environ")
        if environ.exists():
            assert b"OMP_NUM_THREADS=1\0" in environ.read_bytes()


def test_another_process_joins_the_instance_and_leaves_it_running(tmp_path, ray_session):
    ray = ray_session.ray
    address = ray.get_runtime_context().gcs_address
    code = (
        "import json, os\n"
        "from agents.engine import Unit, read_envelopes, run_units\n"
        f"units = [Unit('evaluate', {{'agents': ['zero'], 'env_ids': ['{ENV_ID}'], "
        f"'seeds': [0], 'env_kwargs': {SHORT!r}}})]\n"
        f"run_units(units, {str(tmp_path)!r}, address={address!r}, workers=2, progress=False)\n"
        f"worker = read_envelopes(units, {str(tmp_path)!r})[0]['worker']\n"
        "print(json.dumps([os.getpid(), worker]))\n"
    )
    # A plain environment: not the loopback flag (the engine sees the address is 127.0.0.1),
    # nor one thread (the joined job's runtime_env sets it for its workers). Ray starts a
    # local instance with token authentication, whose token a joining process finds in
    # ~/.ray/auth_token when it is told to use one.
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env |= {"OMP_NUM_THREADS": "2", "RAY_AUTH_MODE": "token"}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=90
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    driver, worker = json.loads(proc.stdout.splitlines()[-1])
    assert worker["pid"] not in (driver, os.getpid())  # a worker of the instance ran it
    environ = Path(f"/proc/{worker['pid']}/environ")
    if environ.exists():
        assert b"OMP_NUM_THREADS=1\0" in environ.read_bytes()
    # the driver disconnected; the instance goes on
    assert ray.get(ray.remote(lambda: 42).remote()) == 42


# -- 6. wrong inputs, answered before anything runs ------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"workers": 0}, ValueError, "workers must be >= 1, got 0"),
        ({"workers": "2"}, TypeError, "workers must be an int, got str '2'"),
        ({"workers": 2.0}, TypeError, "workers must be an int"),
        ({"address": ""}, ValueError, "address must be None .* got str ''"),
        ({"workers": 1, "address": "auto"}, ValueError, "workers=1 runs the units in this"),
        ({"max_retries": -1}, ValueError, "max_retries must be >= 0"),
    ],
)
def test_wrong_options_are_refused_before_anything_runs(
    tmp_path, monkeypatch, kwargs, error, match
):
    monkeypatch.setattr(engine, "ray_instance", _no_ray)
    with pytest.raises(error, match=match):
        run_units(evaluate_units(), tmp_path / "store", **kwargs)
    assert not (tmp_path / "store").exists()


@pytest.mark.parametrize(
    "unit, error, match",
    [
        (
            Unit("evaluat", {}),
            ValueError,
            r"units\[1\].kind must be one of .*did you mean 'evaluate'",
        ),
        (
            Unit("evaluate", {"agents": ["pid"], "env_ids": [ENV_ID], "seeds": [np.int64(0)]}),
            TypeError,
            r"units\[1\].config\['seeds'\]\[0\] must be plain JSON data .* got int64 .*int\(\)",
        ),
        (
            Unit("evaluate", {"agents": ["pid"], "env_ids": [ENV_ID], "seeds": (0, 1)}),
            TypeError,
            r"units\[1\].config\['seeds'\] must be plain JSON .* tuple .*give a list",
        ),
        (
            Unit("evaluate", {"agents": ["pid"], "env_ids": [ENV_ID], "seeds": [0], "x": math.nan}),
            ValueError,
            r"units\[1\].config\['x'\] must be a finite number .* nan",
        ),
        (
            Unit("evaluate", {"agents": ["pid"], "env_ids": [ENV_ID], "sedes": [0]}),
            ValueError,
            r"units\[1\] \(evaluate, key [0-9a-f]{16}\): .*'sedes'; did you mean 'seeds'",
        ),
        (
            Unit("train", {"env_id": ENV_ID, "total_timesteps": "1e6"}),
            TypeError,
            r"units\[1\] \(train, key [0-9a-f]{16}\): train unit total_timesteps must be an int",
        ),
        ("evaluate", TypeError, r"units\[1\] must be a Unit\(kind, config\), got str"),
    ],
)
def test_wrong_units_are_refused_before_any_unit_runs(tmp_path, monkeypatch, unit, error, match):
    monkeypatch.setattr(engine, "ray_instance", _no_ray)
    units = [evaluate_units()[0], unit]
    with pytest.raises(error, match=match):
        run_units(units, tmp_path / "store", workers=2)
    assert not (tmp_path / "store").exists()


def test_a_kind_that_cannot_be_imported_fails_when_used_and_only_then(tmp_path, monkeypatch):
    monkeypatch.setitem(engine.UNIT_KINDS, "missing", "agents.no_such_module:run")
    monkeypatch.setattr(engine, "ray_instance", _no_ray)
    run_units(evaluate_units(("hinf",), ((0,),)), tmp_path, workers=1, progress=False)
    with pytest.raises(UnitError, match="'missing' is 'agents.no_such_module:run', which cannot"):
        run_units([Unit("missing", {})], tmp_path, workers=2)


def test_the_key_is_the_canonical_json_of_kind_config_and_engine_version():
    a = Unit("evaluate", {"seeds": [0, 1], "agents": ["pid"]})
    b = Unit("evaluate", {"agents": ["pid"], "seeds": [0, 1]})
    assert a.key == b.key and len(a.key) == 16
    assert a.key != Unit("evaluate", {"agents": ["pid"], "seeds": [1, 0]}).key
    assert a.key != Unit("train", a.config).key
    assert set(engine.UNIT_KINDS) == {"train", "evaluate", "robustness", "tune-trial"}


def _no_ray(*args, **kwargs):
    raise AssertionError("Ray was started before the inputs were checked")


def test_overwrite_removes_a_store_and_nothing_else(tmp_path):
    """--overwrite's removal (remove_store) takes a folder of unit folders only: a user's
    folder that happens to have the store's name is refused and kept."""
    from agents.engine import remove_store

    run_units(evaluate_units(("pid",), ((0,),)), tmp_path / "store", workers=1, progress=False)
    remove_store(tmp_path / "store")
    assert not (tmp_path / "store").exists()
    mine = tmp_path / "units"
    (mine / "notes").mkdir(parents=True)
    with pytest.raises(ValueError, match="not an experiment store"):
        remove_store(mine)
    assert (mine / "notes").is_dir()
    remove_store(tmp_path / "absent")  # nothing there: nothing to do
