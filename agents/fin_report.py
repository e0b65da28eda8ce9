"""``train.py fins``: the default fins' capacity against inflow speed, and what they can fly.

Writes ``fins.png`` (each channel's capacity 0-3 m/s for the default ``"fins"`` (the
constrained envelope, :mod:`bauv_env.fin_kinematics`) and for ``"fins-linear"``, the previous
default; beside it the full strokes' peak effective angle of attack, drive force and moment),
``fins.md`` and ``fins.json`` (the capacity table, each fin's full-stroke operating point and
the references' demand against the fins along the path, :mod:`bauv_env.feasibility`).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from .report import atomic_write_bytes, atomic_write_text

__all__ = ["fin_report", "channel_capacities", "TABLE_SPEEDS"]

TABLE_SPEEDS = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 2.57, 3.0)  # m/s
CHANNELS = ("tau_X N", "tau_Y N", "tau_Z N", "tau_N N m")
# A full stroke on every fin: the nominal capacities exceed the envelope's from 0 to 3 m/s.
FULL_STROKE = (1.0, 1.0, 1.0, 0.0)
REFERENCES = (("lemniscate", None), ("lemniscate", 0.15), ("helix", None), ("circle", None))


def _actuator(mode):
    from bauv_env.actuators import make_actuator

    return make_actuator(mode, dt=0.05, substeps=1)


def channel_capacities(speeds, mode="fins"):
    """Capacity per channel (n, 4) of actuator ``mode`` at ``speeds`` (m/s): each channel alone
    (with ``"fins"`` sway and yaw share the dorsal strokes, docs/model.md §7.2)."""
    return np.asarray(_actuator(mode).capacity(np.asarray(speeds, float)))


def _feasibility(act):
    from bauv_env.feasibility import path_feasibility
    from bauv_env.references import make_reference

    out = {}
    for name, omega in REFERENCES:
        ref = make_reference(name) if omega is None else make_reference(name, omega=omega)
        f = path_feasibility(ref, act)
        out[f"{name} w={ref.omega:g}"] = {
            "ratio": f["ratio"].tolist(),
            "sway_yaw": f["sway_yaw"],
            "worst": f["worst"],
            "feasible": f["feasible"],
        }
    return out


def fin_report(out) -> dict:
    """Write fins.png, fins.md and fins.json under ``out``; return the json's dict."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    u = np.linspace(0.0, 3.0, 121)
    act = _actuator("fins")
    env_cap, def_cap = channel_capacities(u), channel_capacities(u, "fins-linear")
    envs = {"caudal": act.caudal_envelope, "dorsal": act.dorsal_envelope}
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for j, name in enumerate(CHANNELS):
        line = ax[0].plot(u, env_cap[:, j] if j < 3 else 10 * env_cap[:, j], label=name)[0]
        ax[0].plot(u, def_cap[:, j] if j < 3 else 10 * def_cap[:, j], "--", color=line.get_color())
    ax[0].set(xlabel="inflow speed U (m/s)", ylabel="capacity (N; yaw x10 N m)")
    ax[0].set_title("capacity: 'fins' (solid), 'fins-linear' (dashed)")
    ax[0].legend(fontsize=8)
    for name, env in envs.items():
        m = env.speed <= 3.0
        ax[1].plot(env.speed[m], np.degrees(env.aoa[m]), label=name)
        ax[2].plot(env.speed[m], env.drive_force[m], label=f"{name} force (N)")
        ax[2].plot(env.speed[m], 10 * env.drive_moment[m], ":", label=f"{name} moment x10 (N m)")
        ax[1].axvline(env.handover, color="grey", lw=0.5)
    ax[1].set(xlabel="U (m/s)", ylabel="full stroke: peak effective angle of attack (deg)")
    ax[2].set(xlabel="U (m/s)", ylabel="full stroke: peak drive load")
    ax[1].legend(fontsize=8)
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(out / "fins.png", buf.getvalue())
    plt.close(fig)

    sp = np.array(TABLE_SPEEDS)
    table = {"speeds": list(TABLE_SPEEDS), "fins": channel_capacities(sp).tolist()}
    table["fins-linear"] = channel_capacities(sp, "fins-linear").tolist()
    table["envelopes"] = {
        name: {"handover": e.handover, "kappa": e.kappa, "handover_mismatch": e.handover_mismatch}
        for name, e in envs.items()
    }
    points = [act.operating_point(FULL_STROKE, x) for x in TABLE_SPEEDS]
    table["full_stroke"] = {"command": list(FULL_STROKE), "operating_points": points}
    table["feasibility"] = _feasibility(act)
    atomic_write_text(out / "fins.json", json.dumps(table, indent=1))
    lines = ["# Fin capacity: `fins` (the constrained envelope) / `fins-linear`", ""]
    lines += ["| U (m/s) | " + " | ".join(CHANNELS) + " |", "|---" * 5 + "|"]
    for i, x in enumerate(TABLE_SPEEDS):
        cells = [f"{table['fins'][i][j]:.3g} / {table['fins-linear'][i][j]:.3g}" for j in range(4)]
        lines.append(f"| {x:g} | " + " | ".join(cells) + " |")
    lines += ["", "## Full strokes (caudal / one dorsal fin)", ""]
    lines += [
        "| U (m/s) | f (Hz) | h0 (mm) | pitch (deg) | AoA (deg) | F (N) | M (N m) "
        "| P (W) | T (N) | efficiency |",
        "|---" * 10 + "|",
    ]
    for x, op in zip(TABLE_SPEEDS, points, strict=True):
        cells = []
        for key, fmt in (
            ("frequency", "{:.2f}"),
            ("heave", "{:.0f}"),
            ("pitch", "{:.0f}"),
            ("aoa", "{:.0f}"),
            ("drive_force", "{:.0f}"),
            ("drive_moment", "{:.2f}"),
            ("power", "{:.0f}"),
            ("thrust", "{:.1f}"),
        ):
            scale = 1e3 if key == "heave" else (180 / np.pi if key in ("pitch", "aoa") else 1.0)
            cells.append(
                " / ".join(fmt.format(op[f][key] * scale) for f in ("caudal", "dorsal_port"))
            )
        eff = [
            op[f]["thrust"] * x / op[f]["power"] if x > 0 else float("nan")
            for f in ("caudal", "dorsal_port")
        ]
        cells.append(" / ".join("—" if np.isnan(e) else f"{e:.2f}" for e in eff))
        lines.append(f"| {x:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## The references against the fins, along the path (worst demand / capacity)",
        "",
    ]
    for name, f in table["feasibility"].items():
        ratio = ", ".join(f"{r:.2f}" for r in f["ratio"])
        lines.append(
            f"- {name}: [tau_X, tau_Y, tau_Z, tau_N] [{ratio}], sway+yaw {f['sway_yaw']:.2f} "
            f"-> worst {f['worst']:.2f}, {'feasible' if f['feasible'] else 'infeasible'}"
        )
    atomic_write_text(out / "fins.md", "\n".join(lines) + "\n")
    return table
