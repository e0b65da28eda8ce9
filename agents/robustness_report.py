"""The robustness run's report: the summary's Markdown, the failure table and the degradation
curves (:mod:`agents.robustness` runs the protocol and computes the summary; this module
writes what it says)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bauv_env import metric_table
from bauv_env.scenario import Scenario

from .report import _save as save_png
from .robustness import _BOOTSTRAP_REPS, DIVERGED_RMSE, _values

__all__ = ["summary_markdown", "failure_markdown", "plot_degradation"]


def _cell(entry: dict, key: str) -> str:
    v = entry[key]
    if v["mean"] is None:
        return "—"
    text = f"{v['mean']:.3g}"
    if v["low"] is not None:
        text += f" [{v['low']:.3g}, {v['high']:.3g}]"
    if v["n"] < entry["episodes"]:
        text += f" ({v['n']}/{entry['episodes']})"
    return text


def _sweep_value_text(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)


def summary_markdown(summary, records, names, env_ids, protocol, metric, wall) -> str:
    unit = metric_table.metric(metric).unit
    lines = [
        f"# Robustness: {protocol.name}",
        "",
        f"{len(names)} agents ({', '.join(names)}) x {len(env_ids)} env ids "
        f"({', '.join(env_ids)}), {len(records)} episodes in {wall:.0f} s. Every agent is "
        "scored on the same cases (scenario, seed): the same vehicle, current realisation, "
        "sensor noise and start (common random numbers). Intervals: 95 % percentile bootstrap "
        f"over the set's episodes that ran to the end ({_BOOTSTRAP_REPS} resamples, seed 0; a "
        "terminated episode's integrals stop early); (k/n): over the k of n episodes where the "
        "metric is defined and the episode ran to the end; the paired difference is over the "
        "cases both agents ran to the end. A failure is an episode the env terminated "
        f"(error above 20 m) or one whose tracking-phase RMSE exceeds {DIVERGED_RMSE:g} m "
        "(diverged).",
        "",
    ]
    for env_id in env_ids:
        lines += [f"## {env_id}", ""]
        for set_name, per_set in summary[env_id].items():
            if set_name.startswith("sweep-"):
                continue
            lines += [
                f"### {set_name} ({next(iter(per_set.values()))['episodes']} episodes)",
                "",
                "| agent | ITAE (m s²) | ITAE from 30 s (m s²) | RMSE from 30 s (m) | median "
                "RMSE (m) | acquired | failed | ITAE from 30 s − reference's, paired |",
                "|---|---|---|---|---|---|---|---|",
            ]
            for agent, e in per_set.items():
                vs = e.get("vs_reference_itae_track")
                vs_text = (
                    f"{vs['mean']:.3g} [{vs['mean_interval'][0]:.3g}, "
                    f"{vs['mean_interval'][1]:.3g}]; lower on "
                    f"{100 * vs['fraction_x_lower']:.0f} % of {vs['n']}"
                    if vs
                    else "—"
                )
                acq = e["acquired"]
                med = e["rmse_track_median"]
                lines.append(
                    f"| {agent} | {_cell(e, 'itae')} | {_cell(e, 'itae_track')} | "
                    f"{_cell(e, 'rmse_track')} | {'—' if med is None else f'{med:.3g}'} | "
                    f"{'—' if acq is None else f'{100 * acq:.0f} %'} | "
                    f"{e['terminated'] + e['diverged']}/{e['episodes']} | {vs_text} |"
                )
            lines.append("")
        lines += [
            f"### Sweeps: {metric} ({unit}), mean over each value's seeds; † where one failed",
            "",
        ]
        for set_name in summary[env_id]:
            if not set_name.startswith("sweep-"):
                continue
            rows = [r for r in records if r["env_id"] == env_id and r["set"] == set_name]
            values = list(dict.fromkeys(r["value"] for r in rows))
            factor = rows[0]["factor"]
            lines += [
                f"**{factor}**",
                "",
                "| agent | " + " | ".join(_sweep_value_text(v) for v in values) + " |",
                "|---" * (len(values) + 1) + "|",
            ]
            for agent in names:
                cells = []
                for v in values:
                    rs = [r for r in rows if r["agent"] == agent and r["value"] == v]
                    x = _values(rs, metric)
                    mark = "†" if any(r["failure"] for r in rs) else ""
                    cells.append((f"{np.nanmean(x):.3g}" if np.isfinite(x).any() else "—") + mark)
                lines.append(f"| {agent} | " + " | ".join(cells) + " |")
            lines.append("")
    lines += [
        "## Files",
        "",
        "records.json / records.csv (per episode), summary.json, failures.md, degradation/*.png, "
        "manifest.json (protocol version and SHA-256, seeds, versions, commit).",
    ]
    return "\n".join(lines) + "\n"


def failure_markdown(records, names, env_ids) -> str:
    """Episodes terminated (t) and diverged (d) of each agent, per set (a sweep by its factor)."""
    lines = [
        "# Failures: terminated (t) / diverged (d) of n episodes",
        "",
        f"Terminated: the env ended the episode (position error above 20 m, or a state not "
        f"finite). Diverged: ran to the end with a tracking-phase RMSE above {DIVERGED_RMSE:g} m.",
        "",
    ]
    for env_id in env_ids:
        rows = [r for r in records if r["env_id"] == env_id]
        sets = list(dict.fromkeys(r["set"] for r in rows))
        lines += [
            f"## {env_id}",
            "",
            "| set | " + " | ".join(names) + " |",
            "|---" * (len(names) + 1) + "|",
        ]
        for s in sets:
            cells = []
            for a in names:
                rs = [r for r in rows if r["set"] == s and r["agent"] == a]
                t = sum(r["failure"] == "terminated" for r in rs)
                d = sum(r["failure"] == "diverged" for r in rs)
                cells.append(f"{t} t / {d} d of {len(rs)}" if t or d else f"0 of {len(rs)}")
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _nominal_value(factor: str):
    return (
        Scenario.__dataclass_fields__[factor].default
        if factor in Scenario.__dataclass_fields__
        else None
    )


def _draw_sweep(ax, records, names, metric):
    factor = records[0]["factor"]
    values = sorted(set(r["value"] for r in records))
    for k, agent in enumerate(names):
        mean, low, high = [], [], []
        for v in values:
            x = _values([r for r in records if r["agent"] == agent and r["value"] == v], metric)
            x = x[np.isfinite(x)]
            mean.append(np.mean(x) if x.size else np.nan)
            low.append(np.min(x) if x.size else np.nan)
            high.append(np.max(x) if x.size else np.nan)
        ax.plot(values, mean, "o-", ms=3, lw=1.2, color=f"C{k}", label=agent)
        ax.fill_between(values, low, high, color=f"C{k}", alpha=0.15, lw=0)
        for v in values:  # a failed episode: a cross at its value
            if any(r["failure"] for r in records if r["agent"] == agent and r["value"] == v):
                ax.plot([v], [np.nanmax(high)], "x", color=f"C{k}", ms=4)
    nominal = _nominal_value(factor)
    if isinstance(nominal, (int, float)) and not isinstance(nominal, bool):
        ax.axvline(nominal, color="0.5", ls=":", lw=1)
    ax.set_yscale("log")
    ax.set_xlabel(factor)


def plot_degradation(out: Path, records, names, env_id, protocol, metric, suffix: bool) -> None:
    """One PNG per sweep (``degradation/<factor>.png``) and an overview of every sweep."""
    import matplotlib.pyplot as plt

    entry = metric_table.metric(metric)
    ylabel = f"{entry.title} ({entry.unit})"
    sweeps = [s for s in protocol.evaluation_sets if s.startswith("sweep-")]
    by_set = {s: [r for r in records if r["env_id"] == env_id and r["set"] == s] for s in sweeps}
    by_set = {s: rs for s, rs in by_set.items() if rs}
    if not by_set:
        return
    tag = f"-{env_id}" if suffix else ""
    folder = out / "degradation"
    folder.mkdir(parents=True, exist_ok=True)
    for rs in by_set.values():
        fig, ax = plt.subplots(figsize=(5, 3.5))
        _draw_sweep(ax, rs, names, metric)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{env_id}: {rs[0]['factor']} ({protocol.name})", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        _save(fig, folder / f"{rs[0]['factor']}{tag}.png")
    n = len(by_set)
    cols = min(5, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax, rs in zip(axes.flat, by_set.values(), strict=False):
        _draw_sweep(ax, rs, names, metric)
        ax.tick_params(labelsize=7)
        ax.xaxis.label.set_size(8)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=7)
    axes[0, 0].set_ylabel(ylabel, fontsize=8)
    fig.suptitle(
        f"{env_id}, {protocol.name}: {ylabel} against each factor (mean over seeds, band: "
        "their range; x: a failed episode; dotted: nominal)",
        fontsize=9,
    )
    fig.tight_layout()
    _save(fig, out / f"degradation{tag}.png")


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    save_png(fig, path)
    plt.close(fig)
