"""The learning curve of a training run: its columns and ``OUT/curve.csv``, written and read.

One row per evaluation (:func:`agents.training.evaluate_and_checkpoint`): the steps, the wall
time, the training episodes' mean return and length, and the held-out evaluation's metrics
(the metric table's ``curve`` entries, the primary one first; the best policy is the one with
the lowest primary metric).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from bauv_env.metric_table import curve_metrics, primary_metric

from .report import atomic_write_text

__all__ = ["CURVE_FILE", "CURVE_FIELDS", "CURVE_METRICS", "PRIMARY", "write_curve", "read_curve"]

CURVE_FILE = "curve.csv"
CURVE_METRICS = curve_metrics()
PRIMARY = primary_metric()
CURVE_FIELDS = [
    "timesteps",
    "wall_time_s",
    "train_ep_reward",
    "train_ep_length",
    "eval_ep_reward",
    *(f"eval_{key}" for key in CURVE_METRICS),
    "eval_failed",
]


def write_curve(path, curve: list[dict]) -> None:
    """Write the learning-curve rows to ``path`` (CSV, atomically; None as an empty cell)."""
    fields = CURVE_FIELDS + sorted({k for r in curve for k in r} - set(CURVE_FIELDS))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields)
    writer.writeheader()
    for r in curve:
        writer.writerow({k: ("" if r.get(k) is None else r[k]) for k in fields})
    atomic_write_text(path, buf.getvalue())


def read_curve(path) -> list[dict]:
    """The rows of a ``curve.csv`` (numbers as floats, empty cells as None)."""
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {k: (float(v) if v not in ("", None) else None) for k, v in r.items()}
            for key in ("timesteps", "eval_failed"):  # counts, written back as they were
                if row.get(key) is not None:
                    row[key] = int(row[key])
            rows.append(row)
    return rows
