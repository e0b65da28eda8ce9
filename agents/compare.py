"""The comparison experiment, ``python train.py compare`` (what ``make run`` does).

:func:`compare` trains PPO on BAUV-Lemniscate-v0 with the default budget, then scores the
registered classical agents (kind ``"classical"`` in :mod:`agents.registry`: pid, hinf,
ff-disturbance, ff-inverse-dynamics, each agent once: :func:`agents.registry.scored_agents`
leaves out an alias such as ``feedforward``; the ``zero`` reference is left out too) and the PPO
policy on the same seeds of four envs, and writes a report: the verdict against the PID on
ITAE, the ITAE table, the tracking phase's ITAE (from 30 s) and acquisition time tables, the
evaluation summary and the learning curve against the PID's ITAE.
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np

from bauv_env.tracking_phase import ACQUISITION_THRESHOLD, TRACK_START
from bauv_env.validation import integer

from .checkpoints import CHECKPOINT_DIR, MODEL_FILE
from .experiment import run_evaluate
from .registry import scored_agents
from .report import atomic_write_bytes, atomic_write_text, check_output_folder
from .training import EVAL_SEED_BASE, TrainConfig, train, train_env_seed
from .usage import user_input

__all__ = ["compare", "LEMNISCATE_IDS", "COMPARE_ENV_IDS", "TRAIN_ENV_ID"]

TRAIN_ENV_ID = "BAUV-Lemniscate-v0"
LEMNISCATE_IDS = ("BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0")
COMPARE_ENV_IDS = (*LEMNISCATE_IDS, "BAUV-Helix-v0", "BAUV-HelixCurrent-v0")


def _itae_table(records, agents, env_ids, key: str = "itae") -> tuple[str, dict]:
    """Markdown table of ``key``'s mean over seeds, agent by env, and the means. The mean is
    over the episodes whose value is finite; a cell over fewer than all says ``(k/n)``."""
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


def _plot_curve(path: Path, curve: list[dict], baselines: dict) -> None:
    import matplotlib.pyplot as plt

    steps = np.array([r["timesteps"] for r in curve], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    itae_keys = sorted(k for k in (curve[0] if curve else {}) if k.startswith("itae:"))
    colors = {}  # one colour per env: PPO's curve and the baseline's line on it
    for key in itae_keys or ["eval_itae"]:
        env_id = key[5:] or "all"
        colors[env_id] = f"C{len(colors)}"
        axes[0].plot(
            steps,
            [r[key] for r in curve],
            "o-",
            ms=3,
            color=colors[env_id],
            label=f"PPO {env_id} (seeds {EVAL_SEED_BASE}+)",
        )
    for (agent, env_id), value in baselines.items():
        colors.setdefault(env_id, f"C{len(colors)}")
        axes[0].axhline(
            value, ls="--", lw=1, color=colors[env_id], label=f"{agent} {env_id} (evaluation seeds)"
        )
    axes[0].set_yscale("log")
    axes[0].set_xlabel("env steps")
    axes[0].set_ylabel("ITAE (m s²)")
    axes[0].legend(fontsize=7)
    reward = [
        (s, r["train_ep_reward"])
        for s, r in zip(steps, curve, strict=True)
        if r.get("train_ep_reward") is not None
    ]
    if reward:
        axes[1].plot(*zip(*reward, strict=True), "o-", ms=3)
    axes[1].set_xlabel("env steps")
    axes[1].set_ylabel("training episode return")
    fig.suptitle("PPO learning curve")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def compare(
    out="runs/compare",
    total_timesteps: int | None = None,
    seeds=range(10),
    n_envs: int | None = None,
    train_seed: int = 0,
    progress: bool = True,
    resume: bool = False,
    overwrite: bool = False,
    allow_pickle: bool = False,
) -> str:
    """Train PPO on BAUV-Lemniscate-v0, then score it with the classical agents; a report.

    Parameters
    ----------
    out : path
        Output folder: ``ppo/`` (the training run), ``evaluate/`` (metrics, plots, summary),
        ``learning_curve.png`` and ``report.md``.
    total_timesteps, n_envs : int or None
        Training budget and envs; None: the hyperparameter file's values (the default budget,
        measured to fit, with the evaluation, in 20 minutes on a 2-core machine).
    seeds : iterable of int
        Evaluation seeds (the same for every agent: common random numbers).
    train_seed : int
        The training seed.
    progress : bool
        Progress bars.
    resume : bool
        Continue an interrupted training run in ``out/ppo`` (a finished one is reused).
    overwrite : bool
        Replace a previous training run in ``out/ppo`` (without it or ``resume``, one there is
        refused).
    allow_pickle : bool
        Resume from a checkpoint of the format before (pickled statistics; unpickling runs any
        code a file holds).

    Returns
    -------
    str
        The report (Markdown), also written to ``out/report.md``.
    """
    with user_input():  # the evaluation's arguments too, before the training
        check_output_folder(out)
        if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
            raise TypeError(f"seeds must be a list of ints, got {seeds!r}")
        seeds = [integer("seed", s, minimum=0) for s in seeds]
        if not seeds:
            raise ValueError("seeds must hold at least one seed, got none")
    out = Path(out)
    ppo_dir = out / "ppo"
    t0 = time.perf_counter()
    config = TrainConfig(
        env_id=TRAIN_ENV_ID,
        total_timesteps=total_timesteps,
        seed=train_seed,
        n_envs=n_envs,
        out=ppo_dir,
        resume=resume and (ppo_dir / CHECKPOINT_DIR).exists(),
        overwrite=overwrite,
        allow_pickle=allow_pickle,
        progress=progress,
    )
    result = train(config)
    if result["interrupted"] or not (ppo_dir / MODEL_FILE).is_file():
        return (
            f"training interrupted at {result['num_timesteps']} steps; rerun "
            f"`train.py compare --out {out} --resume` to continue"
        )
    t_train = time.perf_counter() - t0
    classical = list(scored_agents("classical"))
    agents = [*classical, f"ppo={ppo_dir}"]
    records, summary = run_evaluate(
        list(COMPARE_ENV_IDS), agents, seeds, out / "evaluate", progress=progress, plots=True
    )
    t_eval = time.perf_counter() - t0 - t_train
    names = [*classical, "ppo"]
    table, means = _itae_table(records, names, list(COMPARE_ENV_IDS))
    track_table, _ = _itae_table(records, names, list(COMPARE_ENV_IDS), key="itae_track")
    acq_table, _ = _itae_table(records, names, list(COMPARE_ENV_IDS), key="acquisition_time")
    baselines = {("pid", e): means[("pid", e)] for e in LEMNISCATE_IDS if ("pid", e) in means}
    _plot_curve(out / "learning_curve.png", result["curve"], baselines)

    verdicts = []
    for env_id in LEMNISCATE_IDS:
        p, q = means.get(("ppo", env_id)), means.get(("pid", env_id))
        if q is None:
            verdicts.append(f"{env_id}: no pid agent to compare with (PPO ITAE {p:.4g})")
        else:
            word = "beat" if p < q else "did not beat"
            verdicts.append(
                f"{env_id}: PPO {word} PID on ITAE ({p:.4g} vs {q:.4g} m s², "
                f"mean over {len(seeds)} seeds)"
            )
    lines = [
        "# PPO against the classical agents",
        "",
        f"PPO trained on {TRAIN_ENV_ID} for {result['num_timesteps']} env steps "
        f"(seed {train_seed}) in {result['total_wall_time_s']:.0f} s "
        f"({result['total_wall_time_s'] / 60:.1f} min, {result['steps_per_s'] or 0:.0f} "
        f"steps/s this call); evaluation of {len(agents)} agents x {len(COMPARE_ENV_IDS)} envs "
        f"x {len(seeds)} seeds took {t_eval:.0f} s. Evaluation seeds {seeds}; training never "
        f"saw them (its envs start from seeds {train_env_seed(train_seed)}+, its learning "
        f"curve uses {EVAL_SEED_BASE}+).",
        "",
        "## Verdict (ITAE, lower is better)",
        "",
        *[f"- {v}" for v in verdicts],
        "",
        "## ITAE (m s²), mean over seeds",
        "",
        table,
        "",
        f"## The tracking phase: ITAE from {TRACK_START:g} s (m s²)",
        "",
        f"Over the same window [{TRACK_START:g} s, end] for every agent (the time weight counted "
        "from the window's start); the whole-run ITAE above is dominated by the catch-up from "
        "rest (bauv_env.tracking_phase).",
        "",
        track_table,
        "",
        f"## Acquisition time (s): the error below {ACQUISITION_THRESHOLD:g} m to the end",
        "",
        "Mean over the episodes that acquired; (k/n) where k of n did.",
        "",
        acq_table,
        "",
        "## Evaluation summary",
        "",
        summary,
        "",
        "## Files",
        "",
        "- learning curve: `learning_curve.png`, `ppo/curve.csv`; model: `ppo/` "
        "(hyperparameters in `ppo/config.json`); metrics and plots: "
        "`evaluate/`",
    ]
    text = "\n".join(lines) + "\n"
    atomic_write_text(out / "report.md", text)
    return text
