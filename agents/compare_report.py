"""The comparison's report: its Markdown tables, its plots and its text (:mod:`agents.compare`
runs the experiment and computes the statistics; this module writes what they say)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bauv_env.tracking_phase import ACQUISITION_THRESHOLD, TRACK_START

from .compare import (
    BOOTSTRAP_REPS,
    COMPARE_ENV_IDS,
    STAT_METRICS,
    TRAIN_ENV_ID,
)
from .report import _save as save_png

__all__ = ["_itae_table", "_plot_intervals", "_plot_curves", "_report"]


def _itae_table(records, agents, env_ids, key: str = "itae") -> tuple[str, dict]:
    """Markdown table of ``key``'s mean over the episodes, agent by env, and the means. The
    mean is over the episodes whose value is finite; a cell over fewer than all says (k/n)."""
    values, counts = {}, {}
    for r in records:
        k = (r["agent"], r["env_id"])
        counts[k] = counts.get(k, 0) + 1
        v = r.get(key)
        if v is not None and np.isfinite(v):
            values.setdefault(k, []).append(v)
    means = {k: float(np.mean(v)) for k, v in values.items()}
    lines = ["| agent | " + " | ".join(env_ids) + " |", "|---" * (len(env_ids) + 1) + "|"]
    for a in agents:
        cells = []
        for e in env_ids:
            if (a, e) not in means:
                cells.append("—")
                continue
            n, k = counts[(a, e)], len(values[(a, e)])
            cells.append(f"{means[(a, e)]:.4g}" + (f" ({k}/{n})" if k < n else ""))
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines), means


def _interval_cell(e: dict) -> str:
    if "iqm" not in e:
        return f"— ({e.get('missing', '?')} missing: terminated or without the value)"
    lo, hi = e["iqm_interval"]
    return f"{e['iqm']:.4g} [{lo:.4g}, {hi:.4g}]"


def _interval_table(stats_key: dict, agents, env_ids, runs_label) -> str:
    lines = [
        "| agent | runs | " + " | ".join(env_ids) + " |",
        "|---" * (len(env_ids) + 2) + "|",
    ]
    for a in agents:
        runs = {stats_key[e].get(a, {}).get("runs") for e in env_ids} - {None}
        cells = [_interval_cell(stats_key[e].get(a, {})) for e in env_ids]
        lines.append(f"| {a} | {runs_label(a, runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _mean_table(stats_key: dict, agents, env_ids) -> str:
    lines = ["| agent | " + " | ".join(env_ids) + " |", "|---" * (len(env_ids) + 1) + "|"]
    for a in agents:
        cells = []
        for e in env_ids:
            x = stats_key[e].get(a, {})
            if "mean" in x:
                lo, hi = x["mean_interval"]
                cells.append(f"{x['mean']:.4g} [{lo:.4g}, {hi:.4g}]")
            else:
                cells.append("—")
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _poi_table(stats_key: dict, others, env_ids, learned="ppo") -> str:
    lines = [
        f"| {learned} vs | " + " | ".join(env_ids) + " |",
        "|---" * (len(env_ids) + 1) + "|",
    ]
    for o in others:
        cells = []
        for e in env_ids:
            x = stats_key[e].get(f"{learned}_improves_on", {}).get(o)
            cells.append(
                f"{x['p']:.2f} [{x['interval'][0]:.2f}, {x['interval'][1]:.2f}]" if x else "—"
            )
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _plot_intervals(path: Path, stats: dict, agents, env_ids) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from .statistics import plot_intervals

    fig, axes = plt.subplots(
        len(STAT_METRICS), len(env_ids), figsize=(3.3 * len(env_ids), 2.2 * len(STAT_METRICS))
    )
    axes = np.atleast_2d(axes)
    for i, key in enumerate(STAT_METRICS):
        for j, env_id in enumerate(env_ids):
            ax = axes[i, j]
            est = {a: stats[key][env_id][a] for a in agents if "iqm" in stats[key][env_id][a]}
            if est:
                plot_intervals(ax, est, metric="iqm", label=f"{key} (m s²)")
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())  # minor labels overlap on a log axis
            ax.set_title(env_id.removeprefix("BAUV-"), fontsize=8)
            ax.tick_params(labelsize=7)
            ax.xaxis.label.set_size(7)
    fig.suptitle(
        "IQM and 95 % stratified bootstrap interval over training seeds x evaluation seeds",
        fontsize=9,
    )
    fig.tight_layout()
    _save(fig, path)


def _plot_curves(path: Path, curves: dict, baselines: dict) -> None:
    import matplotlib.pyplot as plt

    from .statistics import plot_seed_curves

    fig, ax = plt.subplots(figsize=(6.5, 4))
    plot_seed_curves(ax, curves, statistic="iqm", label="PPO, held-out seeds 1000+", color="C0")
    for k, ((agent, env_id), value) in enumerate(baselines.items()):
        ax.axhline(
            value, ls="--", lw=1, color=f"C{k + 1}", label=f"{agent} {env_id} (evaluation seeds)"
        )
    ax.set_yscale("log")
    ax.set_xlabel("env steps")
    ax.set_ylabel("ITAE (m s²)")
    ax.legend(fontsize=7)
    ax.set_title(f"PPO learning curves: {len(curves)} training seeds, their IQM and interval")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    save_png(fig, path)
    plt.close(fig)


def _minutes(trained_run) -> str:
    return f"{trained_run['history']['total_wall_time_s'] / 60:.1f}"


def _verdict(stats, env_id, key, learned, other, n_runs, n_seeds) -> str:
    """One line: did ``learned`` beat ``other`` on ``key`` in ``env_id`` (the whole interval of
    P(learned improves) above 0.5), not, or are they not separated."""
    a, b = stats[key][env_id].get(learned, {}), stats[key][env_id].get(other, {})
    poi = stats[key][env_id].get(f"{learned}_improves_on", {}).get(other)
    if "iqm" not in a or "iqm" not in b or poi is None:
        return f"{env_id}: no interval (episodes without the value)"
    lo, hi = poi["interval"]
    if lo > 0.5:
        word = f"{learned} beat {other}"
    elif hi < 0.5:
        word = f"{learned} did not beat {other} ({other} better)"
    else:
        word = f"{learned} and {other} not separated"
    return (
        f"{env_id}: {word}: IQM {a['iqm']:.4g} vs {b['iqm']:.4g} m s², P({learned} better) = "
        f"{poi['p']:.2f} [{lo:.2f}, {hi:.2f}] over {n_runs} training seeds x {n_seeds} "
        "evaluation seeds"
    )


def _report(
    stats,
    records,
    names,
    classical,
    seeds,
    train_seeds,
    trained,
    hp,
    t_train,
    t_eval,
    residual=None,
):
    env_ids = list(COMPARE_ENV_IDS)
    n_runs = len(train_seeds)
    learned = [n for n in names if n not in classical]

    def runs_label(agent, runs):
        if agent in learned:
            return f"{n_runs} seeds"
        n = max(runs) if runs else 1
        return f"{n} runs" if n > 1 else "1 (deterministic)"

    phases = (("itae", "whole run"), ("itae_track", f"from {TRACK_START:g} s"))
    verdicts = [
        f"{label}: " + _verdict(stats, e, key, "ppo", "pid", n_runs, len(seeds))
        for key, label in phases
        for e in env_ids
    ]
    residual_lines = []
    if residual is not None:
        spec, runs = residual
        base = spec["base"]
        residual_lines = [
            "",
            f"## The residual on {base} (residual-ppo)",
            "",
            f"A PPO trained on the same task whose action, times {spec['authority']:g} of each "
            f"channel's capacity, is added to {base}'s (agents/residual.py); "
            f"{runs[0]['num_timesteps']} env steps per training seed "
            f"({', '.join(_minutes(t) for t in runs)} min "
            "per run). Verdicts on its base agent (ITAE, lower is better):",
            "",
            *[
                f"- {label}: " + _verdict(stats, e, key, "residual-ppo", base, n_runs, len(seeds))
                for key, label in phases[::-1]
                for e in env_ids
            ],
            "",
            f"P(residual-ppo improves on each agent), from {TRACK_START:g} s:",
            "",
            _poi_table(stats["itae_track"], [*classical, "ppo"], env_ids, learned="residual-ppo"),
            "",
            "Whole run:",
            "",
            _poi_table(stats["itae"], [*classical, "ppo"], env_ids, learned="residual-ppo"),
        ]
    steps = [t["num_timesteps"] for t in trained]
    walls = [t["history"]["total_wall_time_s"] for t in trained]
    acq_table, _ = _itae_table(records, names, env_ids, key="acquisition_time")
    lines = [
        "# PPO against the classical agents",
        "",
        f"PPO trained on {TRAIN_ENV_ID} (a reference drawn per episode: figure-eights, "
        f"helices, circles, random smooth paths; the lawnmower is never drawn), {n_runs} "
        f"training seeds ({train_seeds}), "
        f"{steps[0]} env steps each ({', '.join(f'{w / 60:.1f}' for w in walls)} min per run); "
        f"training took {t_train / 60:.1f} min of wall time, the evaluation of "
        f"{len(classical)} classical or extra agents and {n_runs * len(learned)} learned "
        f"policies x {len(env_ids)} envs x "
        f"{len(seeds)} evaluation seeds {t_eval:.0f} s. Evaluation seeds {seeds}; training "
        "never saw them (its envs reset from seeds 10 000 000 + 1000 x seed + i, its learning "
        "curve evaluates seeds 1000+).",
        "",
        "Intervals: 95 % stratified bootstrap (rliable, "
        f"{BOOTSTRAP_REPS} resamples, seed 0) over training seeds within each evaluation seed "
        "and over the evaluation seeds (task bootstrap); IQM: the interquartile mean over "
        "training seeds x evaluation seeds (Agarwal et al., NeurIPS 2021). A classical agent "
        "is one deterministic run: its interval is over the evaluation seeds.",
        "",
        "## Verdict (ITAE, lower is better)",
        "",
        *[f"- {v}" for v in verdicts],
        "",
        "## ITAE (m s²): IQM [95 % interval]",
        "",
        _interval_table(stats["itae"], names, env_ids, runs_label),
        "",
        "Mean [95 % interval]:",
        "",
        _mean_table(stats["itae"], names, env_ids),
        "",
        f"## The tracking phase: ITAE from {TRACK_START:g} s (m s²), IQM [95 % interval]",
        "",
        f"Over the same window [{TRACK_START:g} s, end] for every agent (the time weight counted "
        "from the window's start); the whole-run ITAE above is dominated by the catch-up from "
        "rest (bauv_env.tracking_phase).",
        "",
        _interval_table(stats["itae_track"], names, env_ids, runs_label),
        "",
        "## Probability that PPO improves on each classical agent",
        "",
        "P(a PPO run's ITAE < the other's on the same evaluation seed), averaged over the "
        "evaluation seeds, with its 95 % interval; above 0.5 PPO is better.",
        "",
        "Whole run:",
        "",
        _poi_table(stats["itae"], classical, env_ids),
        "",
        f"From {TRACK_START:g} s:",
        "",
        _poi_table(stats["itae_track"], classical, env_ids),
        *residual_lines,
        "",
        f"## Acquisition time (s): the error below {ACQUISITION_THRESHOLD:g} m to the end",
        "",
        "Mean over the episodes that acquired (all training seeds pooled); (k/n) where k of n did.",
        "",
        acq_table,
        "",
        "## Files",
        "",
        "- `intervals.png`, `learning_curve.png` (every seed, their IQM and interval); "
        "`records.json`/`.csv` (every episode), `statistics.json`; the policies in "
        "`ppo-seed<k>/` (evaluate one with `train.py evaluate --agents ppo=DIR`, which also "
        "plots its trajectories); `manifest.json`; the units in `units/`.",
        f"- PPO hyperparameters: `agents/hyperparams/ppo.yml` (n_envs {hp['n_envs']}, "
        f"n_steps {hp['n_steps']}, action_repeat {hp['action_repeat']}).",
    ]
    return "\n".join(lines) + "\n"
