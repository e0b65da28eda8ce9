"""The experiment engine's costs: Ray's start, the engine's overhead per unit, the speed-up.

    python benchmarks/bench_engine.py [--workers 2] [--trivial 20] [--units 8] [--seeds 5]

Three figures, each on a fresh store (:func:`agents.engine.run_units`):

* Ray's start-up: ``ray.init`` of the engine's local instance (:func:`agents.engine.
  ray_instance`), then the first result of a task that does nothing; and the first units'
  time on fresh workers (each worker imports the package and designs the PID once).
* The overhead per unit: ``--trivial`` evaluate units of one short episode of the zero agent
  (126 steps, ~25 ms) in this process and on ``--workers`` Ray workers, both warm;
  ``(workers x Ray time - in-process time) / units`` is what a unit costs on Ray beyond its
  work (submission, scheduling, the store's files, the result's return), and the time the
  worker slots spent outside the units' own ``wall_s`` says the same from the envelopes.
* The speed-up on a CPU-bound sweep: ``--units`` evaluate units of ``--seeds`` whole PID
  episodes each (one env at a time, ~0.45 s an episode), in this process (``workers=1``)
  and on the Ray workers, both warm. The target (issue #14) is 1.7x on 2 workers. Beside
  it, the machine's own ceiling: as many plain processes, without Ray, each running its
  share of the units in-process at the same time (two processes on this VM's two cores do
  not run at twice the speed of one).

The in-process and Ray results are checked equal, bit for bit. One BLAS thread. This machine
is shared: a figure varies from run to run with what else runs.

:func:`bench_engine` returns the figures for ``benchmarks/bench.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy/torch load: see agents.cli.single_thread_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

__all__ = ["bench_engine", "main", "print_rows"]

ENV_ID = "BAUV-Lemniscate-v0"
SHORT = {"omega": 2.0}  # one period of the lemniscate: 126 control steps
TARGET_SPEEDUP = 1.7


def _units(agent: str, seed_groups, env_kwargs):
    from agents.engine import Unit

    return [
        Unit(
            "evaluate",
            {
                "agents": [agent],
                "env_ids": [ENV_ID],
                "seeds": list(seeds),
                "env_kwargs": env_kwargs,
                "batch_size": None,
            },
        )
        for seeds in seed_groups
    ]


def _timed(units, store, workers) -> tuple[float, list[dict]]:
    from agents.engine import read_envelopes, run_units

    t0 = time.perf_counter()
    results = run_units(units, store, workers=workers, progress=False)
    seconds = time.perf_counter() - t0
    envelopes = read_envelopes(units, store)
    assert [e["result"] for e in envelopes] == results
    return seconds, envelopes


def _same(a: list[dict], b: list[dict]) -> bool:
    return [json.dumps(e["result"], sort_keys=True) for e in a] == [
        json.dumps(e["result"], sort_keys=True) for e in b
    ]


def bench_engine(workers: int = 2, trivial: int = 20, units: int = 8, seeds: int = 5) -> dict:
    """The figures (seconds, and the derived overheads and speed-up) as a dict."""
    from agents.engine import ray_instance

    trivial_units = _units("zero", [[i] for i in range(trivial)], SHORT)
    cpu_units = _units("pid", [range(i * seeds, (i + 1) * seeds) for i in range(units)], None)
    # one unit per worker: the imports and the PID design, once per process
    warm_units = _units("pid", [[1000 + i] for i in range(workers)], SHORT)
    out = {"workers": workers, "trivial": trivial, "units": units, "seeds": seeds}
    out["load_before"] = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-engine-") as tmp:
        store = Path(tmp)
        _timed(warm_units[:1], store / "warm-here", 1)
        out["trivial_here_s"], trivial_here = _timed(trivial_units, store / "trivial-here", 1)
        out["cpu_here_s"], cpu_here = _timed(cpu_units, store / "cpu-here", 1)
        out["cpu_plain_s"] = _plain_processes(cpu_units, store, workers)

        t0 = time.perf_counter()
        with ray_instance(workers) as session:
            ray = session.ray
            out["ray_init_s"] = time.perf_counter() - t0
            t1 = time.perf_counter()
            ray.get(ray.remote(num_cpus=1)(_nothing).remote())
            out["first_task_s"] = time.perf_counter() - t1
            out["warm_ray_s"], _ = _timed(warm_units, store / "warm-ray", workers)
            out["trivial_ray_s"], trivial_ray = _timed(
                trivial_units, store / "trivial-ray", workers
            )
            out["cpu_ray_s"], cpu_ray = _timed(cpu_units, store / "cpu-ray", workers)
            t2 = time.perf_counter()
        out["shutdown_s"] = time.perf_counter() - t2
    out["load_after"] = os.getloadavg()[0]
    out["same_results"] = _same(trivial_here, trivial_ray) and _same(cpu_here, cpu_ray)
    out["trivial_unit_s"] = sum(e["wall_s"] for e in trivial_here) / trivial
    out["overhead_per_unit_s"] = (workers * out["trivial_ray_s"] - out["trivial_here_s"]) / trivial
    out["outside_units_ray_s"] = (
        workers * out["trivial_ray_s"] - sum(e["wall_s"] for e in trivial_ray)
    ) / trivial
    out["outside_units_here_s"] = (
        out["trivial_here_s"] - sum(e["wall_s"] for e in trivial_here)
    ) / trivial
    out["cpu_unit_here_s"] = sum(e["wall_s"] for e in cpu_here) / units
    out["cpu_unit_ray_s"] = sum(e["wall_s"] for e in cpu_ray) / units
    out["speedup"] = out["cpu_here_s"] / out["cpu_ray_s"]
    out["plain_speedup"] = out["cpu_here_s"] / out["cpu_plain_s"]
    return out


def _nothing():
    return None


# A process of the ceiling figure: warm up, say so, wait for the word, run its share of the
# units in-process, print the seconds.
_SHARE = """
import json, sys, time
sys.path.insert(0, {bench!r})
from bench_engine import _units, SHORT
from agents.engine import Unit, run_units
run_units(_units("pid", [[2000 + {i}]], SHORT), {store!r} + "/warm", workers=1, progress=False)
units = [Unit(u["kind"], u["config"]) for u in json.loads({units!r})]
print("ready", flush=True)
sys.stdin.readline()
t0 = time.perf_counter()
run_units(units, {store!r} + "/share", workers=1, progress=False)
print(time.perf_counter() - t0, flush=True)
"""


def _plain_processes(units, store: Path, n: int) -> float:
    """Seconds for ``n`` plain processes (no Ray) to run the units in-process, dealt round
    robin, all warm and started together: what the machine gives ``n`` processes at once."""
    import subprocess

    bench = str(Path(__file__).resolve().parent)
    procs = []
    for i in range(n):
        share = json.dumps([{"kind": u.kind, "config": u.config} for u in units[i::n]])
        code = _SHARE.format(bench=bench, i=i, store=str(store / f"plain-{i}"), units=share)
        procs.append(
            subprocess.Popen(
                [sys.executable, "-c", code],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
        )
    for proc in procs:
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("a process of the ceiling figure failed to start")
    for proc in procs:
        proc.stdin.write("go\n")
        proc.stdin.flush()
    seconds = [float(proc.stdout.readline()) for proc in procs]
    for proc in procs:
        proc.wait(timeout=60)
    return max(seconds)


def print_rows(r: dict) -> None:
    w = r["workers"]
    print(
        f"experiment engine ({os.cpu_count()} CPUs, {w} Ray workers, one BLAS thread each; "
        f"load average {r['load_before']:.2f} before, {r['load_after']:.2f} after)"
    )
    print(
        f"Ray start-up: ray.init {r['ray_init_s']:.2f} s + first task {r['first_task_s']:.2f} s "
        f"= {r['ray_init_s'] + r['first_task_s']:.2f} s; first units on fresh workers (imports, "
        f"PID design) {r['warm_ray_s']:.2f} s; shutdown {r['shutdown_s']:.2f} s"
    )
    print(
        f"overhead per unit: {r['trivial']} units of {r['trivial_unit_s'] * 1e3:.0f} ms, here "
        f"{r['trivial_here_s']:.2f} s, on Ray {r['trivial_ray_s']:.2f} s: "
        f"({w} x Ray - here) / units = {r['overhead_per_unit_s'] * 1e3:.0f} ms; worker time "
        f"outside the units {r['outside_units_ray_s'] * 1e3:.0f} ms a unit on Ray, "
        f"{r['outside_units_here_s'] * 1e3:.1f} ms here"
    )
    print(
        f"CPU-bound sweep: {r['units']} units x {r['seeds']} PID episodes, here "
        f"{r['cpu_here_s']:.2f} s ({r['cpu_unit_here_s']:.2f} s a unit), on {w} Ray workers "
        f"{r['cpu_ray_s']:.2f} s ({r['cpu_unit_ray_s']:.2f} s a unit): {r['speedup']:.2f}x"
    )
    print(
        f"the machine's own ceiling: {w} plain processes (no Ray) running the sweep's units at "
        f"once take {r['cpu_plain_s']:.2f} s: {r['plain_speedup']:.2f}x; Ray reaches "
        f"{r['speedup'] / r['plain_speedup']:.0%} of it"
    )
    met = "met" if r["speedup"] >= TARGET_SPEEDUP else "NOT met"
    same = "equal" if r["same_results"] else "DIFFERENT"
    print(
        f"target: speed-up from 1 to {w} workers >= {TARGET_SPEEDUP}x: {r['speedup']:.2f}x "
        f"({met}); results in this process and on Ray: {same}"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2, help="Ray workers")
    p.add_argument("--trivial", type=int, default=20, help="units of the overhead figure")
    p.add_argument("--units", type=int, default=8, help="units of the CPU-bound sweep")
    p.add_argument("--seeds", type=int, default=5, help="PID episodes per CPU-bound unit")
    args = p.parse_args(argv)
    print_rows(bench_engine(args.workers, args.trivial, args.units, args.seeds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
