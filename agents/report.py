"""Writing an evaluation to disk: records, summary tables, plots and the manifest.

Every file is written atomically (to a temporary file in the same folder, then renamed), so an
interrupted run never leaves a half-written result where a complete one was, and with the mode
any tool gives a new file, 0o666 less the user's umask (``tempfile.mkstemp`` alone makes it
0o600). :func:`check_output_folder` checks an output folder before a run does its work.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from bauv_env import metric_table
from bauv_env.metric_table import Metric
from bauv_env.tracking_phase import ACQUISITION_THRESHOLD, TRACK_START

from .usage import user_input

__all__ = [
    "check_output_folder",
    "file_mode",
    "atomic_write_text",
    "atomic_write_bytes",
    "summary_markdown",
    "write_evaluation",
    "manifest",
    "summary_metrics",
    "plot_metrics",
]


def summary_metrics(records: list[dict]) -> list[Metric]:
    """The summary's columns: the table's ``summary`` entries that some record holds."""
    return [m for m in metric_table.METRICS if m.summary and any(m.key in r for r in records)]


def plot_metrics(records: list[dict]) -> list[Metric]:
    """The bar charts' panels: the table's ``plot`` entries that some record holds."""
    return [m for m in metric_table.METRICS if m.plot and any(m.key in r for r in records)]


def check_output_folder(path, argument: str = "out") -> Path:
    """``path`` as a Path if a run can write its files there, else ValueError (before any work).

    The folder need not exist: its nearest existing parent must then be a folder that the
    user may create entries in. An empty path is refused (it would mean the current folder).
    """
    with user_input():
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"{argument} must be a folder path, got {type(path).__name__} {path!r}")
        text = os.fsdecode(os.fspath(path))
        if text == "":
            raise ValueError(
                f"{argument} must name a folder, got {text!r} (an empty path; for the current "
                "folder give '.')"
            )
        folder = Path(text)
        probe = folder
        while not probe.exists() and not probe.is_symlink() and probe != probe.parent:
            probe = probe.parent
        if probe == folder:
            if not folder.is_dir():
                raise ValueError(f"{argument} {text!r} is a file, not a folder")
            if not os.access(folder, os.W_OK | os.X_OK):
                raise ValueError(f"{argument} {text!r}: the folder is not writable")
        else:
            if not probe.is_dir():
                raise ValueError(
                    f"{argument} {text!r} cannot be created: {str(probe)!r} is a file, not a folder"
                )
            if not os.access(probe, os.W_OK | os.X_OK):
                raise ValueError(
                    f"{argument} {text!r} cannot be created: {str(probe)!r} is not writable"
                )
    return folder


def _umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    # os.umask sets as it reads: set any value and restore the old one at once
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def file_mode() -> int:
    """The mode of a new file: 0o666 less the process's umask (read at each call)."""
    return 0o666 & ~_umask()


def atomic_write_bytes(path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), file_mode())  # mkstemp's 0o600 -> what other tools give
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.bool_):
        return bool(x)
    return str(x)


def _finite_or_none(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# The summary's note under a table where some cell averages over fewer episodes than the agent
# ran: a metric not defined for every episode (the acquisition time of one that never acquired,
# a settling time of a record that ends outside the band, a window longer than the record).
PARTIAL_NOTE = (
    "(k/n): the mean over the k of n episodes in which the metric is defined (NaN or absent "
    "in the others: e.g. the acquisition time of an episode that never acquired, see "
    "'acquired'); — where it is defined in none."
)


def summary_markdown(records: list[dict], *, agents_order=None) -> str:
    """One Markdown table per env id: mean ± std over seeds for each agent.

    A cell averages the finite values only; where some of the agent's episodes have none (NaN,
    or the key absent) the cell says over how many, ``(k/n)``, and the table is followed by
    :data:`PARTIAL_NOTE`, so that a metric undefined in some episodes (the acquisition time of
    one that never acquired) neither breaks the mean nor leaves it silently over fewer
    episodes. A cell with no finite value is "—".
    """
    by_env: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        by_env[r["env_id"]][r["agent"]].append(r)
    out = []
    for env_id, by_agent in by_env.items():
        n_seeds = max(len(v) for v in by_agent.values())
        columns = summary_metrics([r for v in by_agent.values() for r in v])
        same = n_seeds > 1 and all(_same_on_every_seed(v, columns) for v in by_agent.values())
        if n_seeds == 1:
            condition = "one episode"
        elif same:
            # an env without randomness (no current, fixed start): a std of 0 says nothing
            condition = f"one episode: the {n_seeds} seeds give the same one, no randomness"
        else:
            condition = f"mean ± std over {n_seeds} seeds"
        out.append(f"### {env_id} ({condition})\n")
        out.append("| agent | " + " | ".join(m.label for m in columns) + " |")
        out.append("|---" * (len(columns) + 1) + "|")
        names = agents_order or list(by_agent)
        partial = False
        for agent in [a for a in names if a in by_agent]:
            cells = []
            n = len(by_agent[agent])
            for m in columns:
                fmt = m.fmt
                vals = np.array([r.get(m.key, np.nan) for r in by_agent[agent]], dtype=float)
                vals = vals[np.isfinite(vals)]
                if len(vals) == 0:
                    cells.append("—")
                    continue
                if len(vals) == 1 or same:
                    cell = format(vals.mean(), fmt)
                else:
                    cell = f"{format(vals.mean(), fmt)} ± {format(vals.std(ddof=1), fmt)}"
                if len(vals) < n:
                    cell += f" ({len(vals)}/{n})"
                    partial = True
                cells.append(cell)
            terminated = sum(bool(r.get("terminated")) for r in by_agent[agent])
            label = agent + (f" ({terminated} failed)" if terminated else "")
            out.append(f"| {label} | " + " | ".join(cells) + " |")
        if partial:
            out += ["", PARTIAL_NOTE]
        out.append("")
    return "\n".join(out)


def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        commit = out.stdout.strip() or None
        dirty = subprocess.run(
            ["git", "status", "--porcelain"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        ).stdout.strip()
        return f"{commit}{'-dirty' if dirty and commit else ''}" if commit else None
    except (OSError, subprocess.SubprocessError):
        return None


def manifest(config: dict) -> dict:
    """Config, seeds, package versions, git commit and time of a run."""
    from importlib import metadata

    versions = {}
    for pkg in (
        "bauv",
        "numpy",
        "scipy",
        "gymnasium",
        "control",
        "slycot",
        "stable-baselines3",
        "torch",
        "matplotlib",
    ):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "config": config,
        "versions": versions,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "git_commit": _git_commit(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": sys.argv,
    }


def _same_on_every_seed(records: list[dict], columns) -> bool:
    """Every metric of these records (one agent, several seeds) is the same number."""
    for m in columns:
        vals = [r.get(m.key) for r in records]
        if any(repr(v) != repr(vals[0]) for v in vals):
            return False
    return True


def _plot_env(out_dir: Path, env_id: str, trajs) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    first = {}
    for tr in trajs:  # the first seed of each agent
        first.setdefault(tr.agent, tr)
    if not first:
        return paths
    agents = list(first)
    three_d = np.ptp(next(iter(first.values())).reference[:, 2]) > 1e-9
    # paths against the reference (the paper's Figs. 11-15)
    fig = plt.figure(figsize=(4 * len(agents), 4))
    for i, name in enumerate(agents, 1):
        tr = first[name]
        if three_d:
            ax = fig.add_subplot(1, len(agents), i, projection="3d")
            ax.plot(
                tr.reference[:, 1],
                tr.reference[:, 0],
                -tr.reference[:, 2],
                "b-",
                lw=1,
                label="reference",
            )
            ax.plot(
                tr.position[:, 1], tr.position[:, 0], -tr.position[:, 2], "r-", lw=1, label=name
            )
            ax.set_zlabel("-z up (m)")
        else:
            ax = fig.add_subplot(1, len(agents), i)
            ax.plot(tr.reference[:, 1], tr.reference[:, 0], "b-", lw=1, label="reference")
            ax.plot(tr.position[:, 1], tr.position[:, 0], "r-", lw=1, label=name)
            ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        ax.set_title(f"{name}, seed {tr.seed}")
        ax.legend(fontsize=7)
    fig.suptitle(env_id)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / f"path_{env_id}.png"))
    plt.close(fig)
    seeds = sorted({tr.seed for tr in first.values()})
    seed_label = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds}"
    # error against time (Figs. 19-21), its norm and each axis, and the heading error
    rows = [
        ("|p_ref - p| (m)", lambda tr: np.linalg.norm(tr.error, axis=1)),
        ("x error, north (m)", lambda tr: tr.error[:, 0]),
        ("y error, east (m)", lambda tr: tr.error[:, 1]),
        ("z error, down (m)", lambda tr: tr.error[:, 2]),
        ("heading error (deg)", lambda tr: np.degrees(-tr.heading)),
    ]
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 9), sharex=True)
    t0 = min(tr.t[0] for tr in first.values())
    window = t0 + TRACK_START < max(tr.t[-1] for tr in first.values())
    for i, (ax, (label, signal)) in enumerate(zip(axes, rows, strict=True)):
        for name, tr in first.items():
            ax.plot(tr.t, signal(tr), lw=1, label=name)
        ax.set_ylabel(label, fontsize=8)
        if window:  # where the tracking-phase metrics start
            ax.axvline(
                t0 + TRACK_START,
                color="0.6",
                ls=":",
                lw=0.8,
                label=f"tracking window from {TRACK_START:g} s" if i == 0 else None,
            )
    axes[0].axhline(
        ACQUISITION_THRESHOLD,
        color="0.4",
        ls="--",
        lw=0.8,
        label=f"acquisition threshold {ACQUISITION_THRESHOLD:g} m",
    )
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"{env_id}, {seed_label}")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / f"error_{env_id}.png"))
    plt.close(fig)
    paths.append(_plot_forces(out_dir, env_id, first, seed_label))
    return paths


#: Panels per row of the metrics' bar charts: the table's four whole-run plot entries (ISE, IAE,
#: ITAE, RMSE) on the first row, the tracking phase's four under them.
PANELS_PER_ROW = 4

CHANNELS = ("surge X (N)", "sway Y (N)", "heave Z (N)", "yaw N (N m)")


def _plot_forces(out_dir: Path, env_id: str, first: dict, seed_label: str) -> Path:
    """Per agent and channel: the command (times the nominal capacity) and the force the
    actuators delivered, against time, with the nominal capacity: where the command sits on
    the capacity the channel saturates, and where the delivered force falls short of the
    command the fins could not make it at that speed."""
    import matplotlib.pyplot as plt

    agents = list(first)
    fig, axes = plt.subplots(
        4, len(agents), figsize=(3.6 * len(agents), 8), sharex=True, squeeze=False
    )
    for j, name in enumerate(agents):
        tr = first[name]
        t = tr.t[1:]  # command and force are held over each step
        saturated = np.mean(np.any(np.abs(tr.command) >= 1.0, axis=1))
        for i, channel in enumerate(CHANNELS):
            ax = axes[i, j]
            cap = tr.capacities[i]
            ax.plot(t, tr.command[:, i] * cap, "C1-", lw=0.8, label="command")
            ax.plot(t, tr.tau[:, i], "C0-", lw=1, label="delivered")
            ax.axhline(cap, color="0.5", ls="--", lw=0.8, label="capacity")
            ax.axhline(-cap, color="0.5", ls="--", lw=0.8)
            if j == 0:
                ax.set_ylabel(channel, fontsize=8)
        axes[0, j].set_title(f"{name}: {100 * saturated:.0f}% of steps at a limit", fontsize=9)
        axes[-1, j].set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=6, loc="upper right")
    fig.suptitle(f"{env_id}, {seed_label}: command and delivered force")
    fig.tight_layout()
    path = _save(fig, out_dir / f"forces_{env_id}.png")
    plt.close(fig)
    return path


def _plot_metrics(out_dir: Path, env_id: str, records) -> Path | None:
    import matplotlib.pyplot as plt

    agents = list(dict.fromkeys(r["agent"] for r in records))
    panels = plot_metrics(records)
    if not panels:
        return None
    # rows of PANELS_PER_ROW: the whole-run figures, then the tracking phase's, then the rest
    ncols = min(len(panels), PANELS_PER_ROW)
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 3 * nrows), squeeze=False)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax, m in zip(axes.flat, panels, strict=False):
        # the finite values only (an episode that never acquired has no acquisition time):
        # a bar over fewer than the agent's episodes says over how many, k/n
        n = [sum(r["agent"] == a for r in records) for a in agents]
        vals = [
            [r[m.key] for r in records if r["agent"] == a and np.isfinite(r.get(m.key, np.nan))]
            for a in agents
        ]
        bars = ax.bar(
            agents,
            [np.mean(v) if v else 0.0 for v in vals],
            yerr=[np.std(v, ddof=1) if len(v) > 1 else 0 for v in vals],
            capsize=3,
        )
        for bar, v, k in zip(bars, vals, n, strict=True):
            if len(v) < k:
                ax.annotate(
                    f"{len(v)}/{k}",
                    (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                    ha="center",
                    va="bottom",
                    fontsize=7,
                )
        ax.set_title(
            m.title + (f" ({m.better} is better)" if m.better in ("lower", "higher") else ""),
            fontsize=9,
        )
        ax.set_ylabel(m.label)
        ax.tick_params(axis="x", rotation=30)
    fig.suptitle(f"{env_id}: mean ± std over seeds (k/n: over the k of n episodes where defined)")
    fig.tight_layout()
    path = _save(fig, out_dir / f"metrics_{env_id}.png")
    plt.close(fig)
    return path


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return atomic_write_bytes(path, buf.getvalue())


def write_evaluation(out_dir, records, trajectories, config: dict, *, plots: bool = True):
    """Write metrics.json, metrics.csv, summary.md, PNG plots and manifest.json to ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clean = [{k: _finite_or_none(v) for k, v in r.items()} for r in records]
    atomic_write_text(out_dir / "metrics.json", json.dumps(clean, indent=1, default=_json_default))
    keys = list(dict.fromkeys(k for r in records for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    for r in records:
        writer.writerow(r)
    atomic_write_text(out_dir / "metrics.csv", buf.getvalue())
    summary = summary_markdown(records)
    atomic_write_text(out_dir / "summary.md", "# Evaluation summary\n\n" + summary)
    written = [out_dir / n for n in ("metrics.json", "metrics.csv", "summary.md")]
    if plots:
        env_ids = list(dict.fromkeys(r["env_id"] for r in records))
        for env_id in env_ids:
            trs = [t for t in trajectories if t.env_id == env_id]
            written += _plot_env(out_dir, env_id, trs)
            path = _plot_metrics(out_dir, env_id, [r for r in records if r["env_id"] == env_id])
            if path is not None:
                written.append(path)
    atomic_write_text(
        out_dir / "manifest.json", json.dumps(manifest(config), indent=1, default=_json_default)
    )
    written.append(out_dir / "manifest.json")
    return summary, written
