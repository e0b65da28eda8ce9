"""The README's extension routes, followed as a contributor would follow them.

A copy of the repository gets a toy trajectory (a class and one entry in the reference table,
one entry in the id table) and a toy agent (a module and one line in the agent table), exactly
as the README's *Architecture* section says, and ``train.py evaluate`` then scores the toy
agent on the toy trajectory beside a built-in agent. If a route needs more edits than the
README says, this test fails.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = (".venv", ".git", "runs", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis")

TOY_REFERENCE = '''

@dataclass(frozen=True)
class ToyLine(Reference):
    """A straight line north at constant speed: the extension test's toy."""

    speed: float = 0.3  # m/s
    duration: float = 20.0  # s
    amplitude: float = 1.0  # unused; every reference takes the same keywords
    omega: float = 0.15  # unused
    name = "toy-line"

    @property
    def period(self) -> float:
        return self.duration

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        zero = np.zeros_like(t)
        return (
            _stack(self.speed * t, zero, zero),
            _stack(self.speed + zero, zero, zero),
            _stack(zero, zero, zero),
        )
'''

TOY_AGENT = '''"""A toy agent: full surge, nothing else (the extension test's)."""

import numpy as np


class ToyAgent:
    def __init__(self, env, **options):
        self.env = env

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), state

    def reset(self):
        pass
'''


def _insert_after(path: Path, anchor: str, text: str) -> None:
    source = path.read_text()
    assert anchor in source, f"{path.name} no longer has {anchor!r}: update the README route"
    path.write_text(source.replace(anchor, anchor + text, 1))


@pytest.mark.slow  # a copy of the repository and one evaluation subprocess: ~10 s
def test_a_toy_trajectory_and_agent_through_the_documented_routes(tmp_path):
    repo = tmp_path / "repo"
    shutil.copytree(ROOT, repo, ignore=shutil.ignore_patterns(*SKIP))

    # a trajectory: its class and one entry in REFERENCES (bauv_env/references.py) ...
    references = repo / "bauv_env" / "references.py"
    source = references.read_text()
    anchor = "\n\nREFERENCES: dict[str, type[Reference]] = {"
    assert anchor in source
    references.write_text(source.replace(anchor, TOY_REFERENCE + anchor, 1))
    _insert_after(references, anchor, '\n    "toy-line": ToyLine,')
    # ... and, for an id of its own, one entry in ENV_IDS (bauv_env/__init__.py)
    _insert_after(
        repo / "bauv_env" / "__init__.py",
        "ENV_IDS: dict[str, dict] = {",
        '\n    "BAUV-ToyLine-v0": {"trajectory": "toy-line", "current": "none"},',
    )
    # an agent: its module and one register_agent line (agents/__init__.py)
    (repo / "agents" / "toy.py").write_text(TOY_AGENT)
    with open(repo / "agents" / "__init__.py", "a") as f:
        f.write('register_agent("toy", "agents.toy:ToyAgent", description="full surge")\n')

    out = tmp_path / "eval"
    cmd = [
        sys.executable,
        "train.py",
        "evaluate",
        "--env",
        "BAUV-ToyLine-v0",
        "--agents",
        "toy",
        "pid",
        "--seeds",
        "0",
        "--out",
        str(out),
        "--no-plots",
        "--quiet",
    ]
    env = {**os.environ, "PYTHONPATH": str(repo), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]

    records = json.loads((out / "metrics.json").read_text())
    records = records["records"] if isinstance(records, dict) else records
    assert [(r["agent"], r["env_id"]) for r in records] == [
        ("toy", "BAUV-ToyLine-v0"),
        ("pid", "BAUV-ToyLine-v0"),
    ]
    toy, pid = records
    # the toy reference's own period (20 s) set the episode: the copy's code ran
    assert pid["duration"] == pytest.approx(20.0) and not pid["terminated"]
    # full surge (the default fins reach about 1.5 m/s in 20 s from rest) runs away from a
    # 0.3 m/s line, about 12 m ahead of it at the end (measured); the PID stays on it
    assert toy["max_error"] > 10.0 and pid["max_error"] < 2.0
    assert pid["itae"] < toy["itae"]
