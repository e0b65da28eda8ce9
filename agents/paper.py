"""The paper-reproduction report: Tables 7 and 8 and Figs. 16-17 on the paper's plants.

``paper_report(out_dir)`` (wired to ``python train.py paper --out DIR``) computes, on the
paper's velocity-level plants G_p1 = 1/(555.62 s + 32.05) (sway velocity) and
G_p2 = 1/(126.35 s + 83.23) (yaw rate), both derived from :class:`HullParams`
(:func:`controllers.models.paper_plants`, MODEL A "paper plants", B §4):

* unit set-point step responses: rise time (10-90 %), settling time (2 %), overshoot, steady-state
  error (:func:`bauv_env.metrics.step_metrics`) and ISE, IAE, ITAE of e = r - y over the paper's
  T = 10 s (:mod:`bauv_env.metrics`), beside the paper's Table 7 and Table 8;
* for three controllers: PID with the paper's gain sets (A without disturbance, B with),
  H-infinity with the paper's weights (W_T made proper, W_KS = 1e-3), and the feedforward-feedback
  combination (the PID of the case plus C_ff = -G_d/G_p);
* without and with a current disturbance, defined here as a step of the sway current
  v_c = 0.5 m/s at t = 5 s, entering through the damping (M v' + d (v - v_c) = tau: G_d =
  d/(M s + d), C_ff = -d, MODEL B §4). The yaw rate has no current term in the default model (no
  N_v, no Munk moment), so G_d = 0 and C_ff = 0 for G_p2 (MODEL B §4): its "with disturbance"
  rows differ from the others only by the gain set and weights;
* disturbance rejection alone (the paper's Figs. 16-17): r = 0, the same current stepped at t = 0;
* the stability of the paper's PID sets on the velocity plants and on the position plants.

The simulations are continuous-time and linear, without saturation (as the paper's): the peak
force each row needs is reported against the 50 N and 1 N m capacities. Every controller is the
continuous one: the PID with its derivative filter N = 1000 rad/s, the reduced H-infinity K.

Files written: ``report.md``, ``results.json``, ``fig16_sway.png``, ``fig17_yaw.png``,
``step_responses.png``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np

from bauv_env import metrics
from bauv_env.params import CAPACITIES, HullParams, damping_linear, mass_matrix
from controllers.hinf import design_hinf, paper_weights
from controllers.models import NOMINAL_HULL, paper_plants
from controllers.pid import PAPER_GAINS

__all__ = ["paper_report", "PAPER_TABLE7", "PAPER_TABLE8", "closed_loop", "pid_stability"]

# The paper's numbers as printed (OCR of `shared/paper/bauv-trajectory-tracking.txt`).
# Table 7: (rise s, settling s, overshoot %) per (case, controller, plant).
PAPER_TABLE7 = {
    ("no disturbance", "PID", "G_p1"): (1.12, 1.35, 24.30),
    ("no disturbance", "PID", "G_p2"): (1.38, 1.31, 12.18),
    ("no disturbance", "H-infinity", "G_p1"): (0.0844, 0.1503, 2.1099),
    ("no disturbance", "H-infinity", "G_p2"): (0.0532, 0.1859, 11.24),
    ("no disturbance", "feedforward-feedback", "G_p1"): (0.0064, 0.004, 1.24),
    ("no disturbance", "feedforward-feedback", "G_p2"): (0.01, 0.16, 1.59),
    ("disturbance", "PID", "G_p1"): (2.36, 1.81, 25.10),
    ("disturbance", "PID", "G_p2"): (1.81, 1.76, 18.36),
    ("disturbance", "H-infinity", "G_p1"): (1.81, 1.76, 18.36),
    ("disturbance", "H-infinity", "G_p2"): (0.13, 0.65, 11.24),
    ("disturbance", "feedforward-feedback", "G_p1"): (0.0065, 0.05, 1.32),
    ("disturbance", "feedforward-feedback", "G_p2"): (0.0084, 0.21, 1.82),
}
# Table 8: (ISE, IAE, ITAE) over T = 10 s. "25,0063" in the OCR is read as 25.0063.
PAPER_TABLE8 = {
    ("no disturbance", "PID", "G_p1"): (19.4819, 29.7815, 22.7735),
    ("no disturbance", "PID", "G_p2"): (13.9860, 27.8201, 23.7815),
    ("no disturbance", "H-infinity", "G_p1"): (11.9308, 10.0, 8.0115),
    ("no disturbance", "H-infinity", "G_p2"): (10.4638, 10.1219, 7.6890),
    ("no disturbance", "feedforward-feedback", "G_p1"): (4.5983, 3.6890, 1.9637),
    ("no disturbance", "feedforward-feedback", "G_p2"): (4.0198, 3.1517, 2.4844),
    ("disturbance", "PID", "G_p1"): (19.5813, 33.9661, 27.8054),
    ("disturbance", "PID", "G_p2"): (15.1166, 30.5564, 25.0063),
    ("disturbance", "H-infinity", "G_p1"): (11.9308, 10.4833, 9.8342),
    ("disturbance", "H-infinity", "G_p2"): (11.1166, 11.1200, 9.9843),
    ("disturbance", "feedforward-feedback", "G_p1"): (5.2286, 3.7875, 2.4261),
    ("disturbance", "feedforward-feedback", "G_p2"): (5.5234, 3.1426, 2.5761),
}
_PROVENANCE = (
    "paper Tables 7 and 8 as printed (OCR, shared/paper/bauv-trajectory-tracking.txt); "
    "the plant columns G_p1, G_p2 as read by MODEL B §4"
)
CASES = ("no disturbance", "disturbance")
PLANTS = ("G_p1", "G_p2")


def _plant_params(hull):
    """(M, d, current gain on the input) per paper plant: sway feels d v_c, yaw nothing."""
    M, d = mass_matrix(hull), damping_linear(hull)
    return {"G_p1": (M[1, 1], d[1], d[1]), "G_p2": (M[3, 3], d[3], 0.0)}


def closed_loop(M, d, gd, K, ff_gain=0.0):
    """Closed loop of ``M v' + d v = tau + gd v_c`` with ``tau = K (r - v) + ff_gain v_c``.

    Returns a continuous ``control.StateSpace`` with inputs [r, v_c] and outputs [v, tau, e].
    """
    K = control.ss(K)
    Ak, Bk, Ck, Dk = K.A, K.B, K.C, K.D.item()
    nk = Ak.shape[0]
    # plant x' = -d/M x + (tau + gd v_c)/M, y = x;  tau = Ck xk + Dk (r - x) + ff v_c
    A = np.zeros((1 + nk, 1 + nk))
    B = np.zeros((1 + nk, 2))
    A[0, 0] = (-d - Dk) / M
    A[0, 1:] = Ck.ravel() / M
    B[0] = [Dk / M, (gd + ff_gain) / M]
    A[1:, 0] = -Bk.ravel()
    A[1:, 1:] = Ak
    B[1:, 0] = Bk.ravel()
    C = np.zeros((3, 1 + nk))
    D = np.zeros((3, 2))
    C[0, 0] = 1.0
    C[1, 0] = -Dk
    C[1, 1:] = Ck.ravel()
    D[1] = [Dk, ff_gain]
    C[2, 0] = -1.0
    D[2, 0] = 1.0
    return control.ss(A, B, C, D)


def pid_stability(hull: HullParams = NOMINAL_HULL) -> list[dict]:
    """Max Re of the closed-loop poles of each paper gain set on velocity and position plants."""
    M, d = mass_matrix(hull), damping_linear(hull)
    plants = {
        "sway velocity G_p1": control.tf([1.0], [M[1, 1], d[1]]),
        "yaw rate G_p2": control.tf([1.0], [M[3, 3], d[3]]),
        "sway position": control.tf([1.0], [M[1, 1], d[1], 0.0]),
        "yaw angle": control.tf([1.0], [M[3, 3], d[3], 0.0]),
    }
    rows = []
    for case, sets in PAPER_GAINS.items():
        for pl, gains in sets.items():
            C = control.ss(gains.transfer_function())
            for name, G in plants.items():
                L = control.series(C, control.ss(G))
                poles = control.feedback(L, 1).poles()
                rows.append(
                    {
                        "gain_set": f"{case}-{pl}",
                        "plant": name,
                        "max_real_pole": float(np.max(poles.real)),
                        "stable": bool(np.max(poles.real) < 0),
                    }
                )
    return rows


def _powers(Phi, N):
    """Phi^k for k = 0..N-1 as an (N, n, n) array, with O(sqrt N) Python-level products."""
    n = Phi.shape[0]
    B = max(1, int(math.isqrt(N)))
    small = np.empty((B, n, n))
    small[0] = np.eye(n)
    for b in range(1, B):
        small[b] = small[b - 1] @ Phi
    PhiB = small[-1] @ Phi
    m = -(-N // B)
    big = np.empty((m, n, n))
    big[0] = np.eye(n)
    for j in range(1, m):
        big[j] = big[j - 1] @ PhiB
    return np.einsum("mij,bjk->mbik", big, small).reshape(m * B, n, n)[:N]


def _simulate(sys, t, r, vc):
    """Exact sampled response of a stable LTI system to piecewise-constant inputs.

    The inputs here are steps that switch on grid points, so between samples they are constant
    and the zero-order-hold solution is exact: after a switch by du at sample k_s,
    ``x_k += (I - Phi^(k - k_s)) x_ss`` with ``x_ss = -A^-1 B du`` and Phi = exp(A dt)
    (python-control's forced_response steps the same recursion one sample at a time in Python,
    25x slower here).
    """
    import scipy.linalg

    ss = control.ss(sys)
    U = np.vstack([r, vc])
    dt = t[1] - t[0]
    N = t.size
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    CPhi = np.einsum("oi,kij->koj", C, _powers(scipy.linalg.expm(A * dt), N))  # (N, out, n)
    y = (D @ U).T.copy()  # (N, out)
    dU = np.diff(U, axis=1, prepend=0.0)
    for ks in np.nonzero(np.any(dU != 0, axis=0))[0]:
        x_ss = -np.linalg.solve(A, B @ dU[:, ks])
        y[ks:] += C @ x_ss - CPhi[: N - ks] @ x_ss
    return y.T


def paper_report(
    out_dir,
    *,
    hull: HullParams = NOMINAL_HULL,
    current: float = 0.5,
    current_time: float = 5.0,
    T: float = 10.0,
    dt: float = 2e-3,
) -> dict:
    """Compute the paper-reproduction report and write it into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Created if missing.
    hull : HullParams
        Nominal hull (the paper plants are derived from it).
    current : float
        Sway current step, m/s (0.5 m/s, MODEL B §4's disturbance-rejection case).
    current_time : float
        When the current steps on in the "with disturbance" set-point runs, s.
    T : float
        Metric window, s (the paper's 10 s); also the simulation length.
    dt : float
        Output grid of the (exact, continuous) linear simulation, s.

    Returns
    -------
    dict
        ``rows`` (one per case, controller, plant: our metrics and the paper's), ``rejection``,
        ``stability``, ``notes``, ``files`` (paths written), ``settings``.
    """
    if not isinstance(hull, HullParams):
        raise TypeError(f"hull must be a HullParams, got {type(hull).__name__}")
    for name, value in (("current", current), ("T", T), ("dt", dt)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    if not (0 <= current_time < T):
        raise ValueError(f"current_time must lie in [0, T={T}), got {current_time!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plants = paper_plants(hull)
    params = _plant_params(hull)
    t = np.linspace(0.0, T, int(round(T / dt)) + 1)
    step = np.ones_like(t)
    zero = np.zeros_like(t)
    vc_late = np.where(t >= current_time, current, 0.0)
    vc_now = np.full_like(t, current)

    controllers = {}  # (case, controller label, plant) -> (K, ff_gain, description)
    hinf_info = {}
    for case in CASES:
        dist = case == "disturbance"
        gain_set = "B" if dist else "A"
        readings = (1,) if dist else (1, 2)
        for pl in PLANTS:
            M, d, gd = params[pl]
            g = PAPER_GAINS[gain_set][pl]
            C = g.transfer_function()
            desc = f"set {gain_set}: Kp={g.kp[0]:g}, Ki={g.ki[0]:g}, Kd={g.kd[0]:g}, N=1000"
            controllers[(case, "PID", pl)] = (C, 0.0, desc)
            for reading in readings:
                W = paper_weights(dist, reading=reading)
                des = design_hinf(plants[pl], W.W_S, W.W_T, W.W_KS, name=pl)
                label = "H-infinity" if reading == 1 else "H-infinity (W_S reading 2)"
                hinf_info[(case, label, pl)] = {
                    "gamma": des.gamma,
                    "order_full": des.K_full.nstates,
                    "order_reduced": des.K.nstates,
                    "removed_poles": [complex(p).real for p in des.removed_poles],
                    "reduction_error": des.reduction_error,
                    "weights": W.label,
                }
                controllers[(case, label, pl)] = (des.K, 0.0, f"{W.label}, gamma={des.gamma:.4g}")
            # C_ff = -G_d/G_p = -gd (static), on top of the case's PID
            controllers[(case, "feedforward-feedback", pl)] = (
                C,
                -gd,
                f"{desc} + C_ff = {-gd:g} N s/m" if gd else f"{desc} + C_ff = 0 (G_d = 0)",
            )

    rows, traces = [], {}
    for (case, label, pl), (K, ff, desc) in controllers.items():
        M, d, gd = params[pl]
        sys = closed_loop(M, d, gd, K, ff)
        vc = vc_late if case == "disturbance" else zero
        y, tau, e = _simulate(sys, t, step, vc)
        sm = metrics.step_metrics(t, y, y0=0.0, reference=1.0)
        ise, iae, itae = (f(t, e, T) for f in (metrics.ise, metrics.iae, metrics.itae))
        key = (case, label.split(" (")[0] if label.startswith("H-inf") else label, pl)
        paper7 = PAPER_TABLE7.get(key) if "reading 2" not in label else None
        paper8 = PAPER_TABLE8.get(key) if "reading 2" not in label else None
        cap = CAPACITIES[1] if pl == "G_p1" else CAPACITIES[3]
        rows.append(
            {
                "case": case,
                "controller": label,
                "plant": pl,
                "description": desc,
                "rise_time": sm["rise_time"],
                "settling_time": sm["settling_time"],
                "overshoot": sm["overshoot"],
                "steady_state_error": sm["steady_state_error"],
                "ISE": ise,
                "IAE": iae,
                "ITAE": itae,
                "cauchy_schwarz": bool(metrics.cauchy_schwarz_holds(ise, iae, T)),
                "peak_force": float(np.max(np.abs(tau))),
                "capacity": float(cap),
                "paper_table7": None if paper7 is None else dict(zip(
                    ("rise_time", "settling_time", "overshoot"), paper7, strict=True)),
                "paper_table8": None if paper8 is None else dict(zip(
                    ("ISE", "IAE", "ITAE"), paper8, strict=True)),
                **({"hinf": hinf_info[(case, label, pl)]} if label.startswith("H-inf") else {}),
            }
        )  # fmt: skip
        traces[(case, label, pl)] = (y, tau)

    # disturbance rejection alone (Figs. 16-17): r = 0, current stepped at t = 0
    rejection, rej_traces = [], {}
    for (case, label, pl), (K, ff, _desc) in controllers.items():
        if "reading 2" in label:
            continue
        M, d, gd = params[pl]
        y, tau, _e = _simulate(closed_loop(M, d, gd, K, ff), t, zero, vc_now)
        rejection.append(
            {
                "gains_or_weights": (
                    "set A / no-disturbance weights"
                    if case == "no disturbance"
                    else "set B / disturbance weights"
                ),
                "controller": label,
                "plant": pl,
                "peak_deviation": float(np.max(np.abs(y))),
                "IAE": metrics.iae(t, y, T),
                "final_deviation": float(y[-1]),
            }
        )
        rej_traces[(case, label, pl)] = y

    stability = pid_stability(hull)
    notes = _impossibility_notes(hull)
    files = _write_plots(out, t, traces, rej_traces, current, current_time)
    result = {
        "settings": {
            "plants": {"G_p1": str(plants["G_p1"]).strip(), "G_p2": str(plants["G_p2"]).strip()},
            "T": T,
            "dt": dt,
            "current": current,
            "current_time": current_time,
            "disturbance": (
                f"sway current step v_c = {current} m/s entering through the damping "
                "(M v' + d (v - v_c) = tau, G_d = d/(M s + d)); yaw has G_d = 0"
            ),
            "metric_definitions": (
                "rise 10-90 %, settling 2 % (last entry into the band), overshoot in % of the "
                "step relative to the final sample, steady-state error = 1 - y(T); ISE, IAE, "
                "ITAE of e = r - y over [0, T] (bauv_env.metrics)"
            ),
            "paper_provenance": _PROVENANCE,
        },
        "rows": rows,
        "rejection": rejection,
        "stability": stability,
        "notes": notes,
    }
    (out / "results.json").write_text(json.dumps(_jsonable(result), indent=2))
    (out / "report.md").write_text(_markdown(result))
    files = {**files, "results": str(out / "results.json"), "report": str(out / "report.md")}
    result["files"] = files
    return result


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def _impossibility_notes(hull) -> dict:
    """Where the paper's Tables 7 and 8 cannot be right, computed from the printed numbers."""
    M = mass_matrix(hull)
    mass = {"G_p1": M[1, 1], "G_p2": M[3, 3]}
    settle_before_rise = [
        f"{c} {k} {p}: rise {v[0]:g} s, settling {v[1]:g} s"
        for (c, k, p), v in PAPER_TABLE7.items()
        if v[1] < v[0]
    ]
    cs_violations = [
        f"{c} {k} {p}: ISE*T = {v[0] * 10:.4g} < IAE^2 = {v[1] ** 2:.4g}"
        for (c, k, p), v in PAPER_TABLE8.items()
        if v[0] * 10.0 < v[1] ** 2
    ]
    bounded = []
    for (c, k, p), v in PAPER_TABLE8.items():
        b = max(1.0, PAPER_TABLE7[(c, k, p)][2] / 100.0)  # bound on |e| for a unit step
        if v[0] > 10.0 * b**2 or v[1] > 10.0 * b:
            bounded.append(
                f"{c} {k} {p}: ISE {v[0]:g}, IAE {v[1]:g} (|e| <= {b:g} with "
                f"{PAPER_TABLE7[(c, k, p)][2]:g} % overshoot)"
            )
    force = [
        f"{c} {k} {p}: rise {v[0]:g} s needs >= {0.8 * mass[p] / v[0]:.3g} "
        f"{'N' if p == 'G_p1' else 'N m'} (capacity {CAPACITIES[1] if p == 'G_p1' else 1:g})"
        for (c, k, p), v in PAPER_TABLE7.items()
        if v[0] < 1.0
    ]
    return {
        "table7_settling_before_rise": settle_before_rise,
        "table7_force_for_rise_time": force,
        "table8_cauchy_schwarz": cs_violations,
        "table8_bounded_error": bounded,
    }


def _fmt(x, nd=3):
    if x is None:
        return "—"
    if isinstance(x, float) and not math.isfinite(x):
        return "nan"
    if abs(x) >= 1e4:
        return f"{x:.3g}"
    return f"{x:.{nd}f}" if abs(x) < 100 else f"{x:.1f}"


def _markdown(res) -> str:
    s = res["settings"]
    lines = [
        "# Paper reproduction: Tables 7 and 8, Figs. 16-17",
        "",
        f"Plants (velocity level, from `HullParams`): G_p1 = 1/(555.62 s + 32.05) (sway "
        "velocity), G_p2 = 1/(126.35 s + 83.23) (yaw rate), MODEL A and B §4. Unit set-point "
        f"step at t = 0, linear continuous simulation over T = {s['T']:g} s, no saturation "
        "(as the paper). Disturbance: " + s["disturbance"] + f", stepped at t = "
        f"{s['current_time']:g} s in the set-point runs.",
        "",
        "Controllers: PID with the paper's gain sets (A without disturbance, B with; eqs. 38-39 "
        "as paired by MODEL B §4, derivative filter N = 1000 rad/s); H-infinity mixed "
        "sensitivity with the paper's weights (§3.2; W_T x 1/(s/1000+1)^2, W_KS = 1e-3, "
        "controller reduced by residualising its ~1e8 rad/s pole); feedforward-feedback = the "
        "case's PID + C_ff = -G_d/G_p (= -32.05 N s/m on sway, 0 on yaw).",
        "",
        "Metrics: " + s["metric_definitions"] + ".",
        "",
        "Paper values: " + s["paper_provenance"] + ".",
        "",
        "## Table 7: step-response specifications (ours | paper)",
        "",
        "| case | controller | plant | rise s | paper | settle s | paper | OS % | paper "
        "| SSE | peak force | capacity |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        p7 = r["paper_table7"] or {}
        lines.append(
            f"| {r['case']} | {r['controller']} | {r['plant']} | {_fmt(r['rise_time'])} | "
            f"{_fmt(p7.get('rise_time'), 4)} | {_fmt(r['settling_time'])} | "
            f"{_fmt(p7.get('settling_time'), 4)} | {_fmt(r['overshoot'], 2)} | "
            f"{_fmt(p7.get('overshoot'), 2)} | {_fmt(r['steady_state_error'])} | "
            f"{_fmt(r['peak_force'])} | {r['capacity']:g} |"
        )
    n = res["notes"]
    lines += [
        "",
        "Where the paper's Table 7 is impossible (MODEL B §1.7 #17):",
        "",
        "- Settling before rise (settling >= t90 >= rise time for any response): "
        + "; ".join(n["table7_settling_before_rise"])
        + ".",
        "- Sub-second rise times need forces far above the capacities (lower bound "
        "0.8 M / t_rise for a unit velocity step, ignoring damping): "
        + "; ".join(n["table7_force_for_rise_time"])
        + ". Our linear rows need kilonewtons too (peak force column): the PID's derivative "
        "kick alone is K_p + K_d N.",
        "- With the disturbance, our H-infinity rows include the current's effect from t = 5 s: "
        "the paper's weights give no integral action (W_S has a finite DC gain) and the "
        "optimal controller cancels the hull's slow pole, so the offset builds up with the "
        "hull's 17 s time constant and the sway settling time counts it.",
        "- The paper's text says the feedforward-feedback and the PID designs have identical "
        "set-point performance (C_ff acts on the measured disturbance only), while its Table 7 "
        "gives the feedforward rise times 100-200 times shorter. Ours are identical without "
        "the disturbance, and with it the feedforward removes the current's effect exactly.",
        "",
        "## Table 8: performance indices over T = 10 s (ours | paper)",
        "",
        "| case | controller | plant | ISE | paper | IAE | paper | ITAE | paper | ISE·T >= IAE² |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        p8 = r["paper_table8"] or {}
        lines.append(
            f"| {r['case']} | {r['controller']} | {r['plant']} | {_fmt(r['ISE'], 4)} | "
            f"{_fmt(p8.get('ISE'), 4)} | {_fmt(r['IAE'], 4)} | {_fmt(p8.get('IAE'), 4)} | "
            f"{_fmt(r['ITAE'], 4)} | {_fmt(p8.get('ITAE'), 4)} | "
            f"{'yes' if r['cauchy_schwarz'] else 'NO'} |"
        )
    lines += [
        "",
        "Where the paper's Table 8 is impossible (MODEL B §1.7 #18):",
        "",
        "- Cauchy-Schwarz, (int |e|)^2 <= T int e^2, fails for: "
        + "; ".join(n["table8_cauchy_schwarz"])
        + ". Every row we compute satisfies it (last column).",
        "- For a unit step whose response starts at 0 and overshoots by less than 100 %, "
        "|e| <= 1, so ISE and IAE cannot exceed T = 10: "
        + ("; ".join(n["table8_bounded_error"]) or "none")
        + ".",
        "",
        "## Figs. 16-17: disturbance rejection (r = 0, current step at t = 0)",
        "",
        "| gains / weights of | controller | plant | peak deviation | IAE | final deviation |",
        "|---|---|---|---|---|---|",
    ]
    for r in res["rejection"]:
        lines.append(
            f"| {r['gains_or_weights']} | {r['controller']} | {r['plant']} | "
            f"{r['peak_deviation']:.4g} | {r['IAE']:.4g} | {r['final_deviation']:.3g} |"
        )
    lines += [
        "",
        "Units: m/s (sway), rad/s (yaw). MODEL B §4: PID set A alone peaks at 0.0103 m/s with "
        "IAE 0.0215 for a 0.5 m/s current; PID + feedforward gives exactly 0. Yaw: G_d = 0 in "
        "the default model, so every controller shows zero deviation; the paper's yaw "
        "disturbance rejection (Fig. 17) cannot be reproduced without the Munk moment, whose "
        "moments exceed the 1 N m capacity by two orders of magnitude (MODEL B §1.3, §4).",
        "",
        "## Stability of the paper's PID gain sets",
        "",
        "| gain set | plant | max Re(pole) 1/s | stable |",
        "|---|---|---|---|",
    ]
    for r in res["stability"]:
        lines.append(
            f"| {r['gain_set']} | {r['plant']} | {r['max_real_pole']:.4g} | "
            f"{'yes' if r['stable'] else 'NO'} |"
        )
    lines += [
        "",
        "Every set is stable on both velocity plants. On the sway position plant "
        "1/(s (555.62 s + 32.05)) three of the four sets are unstable (A-G_p1 with a pole at "
        "+0.274: the Routh condition (d + K_d) K_p > M K_i fails), and the yaw angle "
        "loops, though stable, overshoot by 72-99 % (MODEL B §4): the paper's plants can only "
        "be velocity plants.",
        "",
        "Figures: `fig16_sway.png`, `fig17_yaw.png` (set point with the current step, and "
        "disturbance rejection alone), `step_responses.png`.",
        "",
    ]
    return "\n".join(lines)


def _write_plots(out, t, traces, rej, current, current_time) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = {}
    k = max(1, t.size // 1500)  # enough points for a smooth line, far fewer to draw
    t = t[::k]
    for pl, fname, unit in (("G_p1", "fig16_sway.png", "m/s"), ("G_p2", "fig17_yaw.png", "rad/s")):
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        for label, style in (("PID", "-"), ("H-infinity", "--"), ("feedforward-feedback", ":")):
            y, _ = traces[("disturbance", label, pl)]
            axes[0].plot(t, y[::k], style, label=label)
            axes[1].plot(t, rej[("disturbance", label, pl)][::k], style, label=label)
        axes[0].axvline(current_time, color="0.6", lw=0.8)
        axes[0].set_title(f"{pl}: unit set point, {current} m/s current at t = {current_time:g} s")
        axes[1].set_title(f"{pl}: disturbance rejection (r = 0)")
        for ax in axes:
            ax.set_xlabel("t (s)")
            ax.set_ylabel(f"output ({unit})")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        if pl == "G_p2":
            axes[1].text(
                0.5,
                0.7,
                "G_d = 0: the current does not reach the yaw rate",
                transform=axes[1].transAxes,
                ha="center",
                fontsize=9,
            )
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.13, top=0.9, wspace=0.25)
        fig.savefig(out / fname, dpi=100)
        plt.close(fig)
        files[fname.split(".")[0]] = str(out / fname)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for i, case in enumerate(CASES):
        for j, pl in enumerate(PLANTS):
            ax = axes[i, j]
            for (c, label, p), (y, _tau) in traces.items():
                if c == case and p == pl:
                    # the feedforward curve lies on the PID's without the disturbance: dash it
                    style = (0, (4, 3)) if label == "feedforward-feedback" else "-"
                    ax.plot(t, y[::k], linestyle=style, lw=1.6, label=label)
            ax.set_title(f"{pl}, {case}")
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.95, wspace=0.2, hspace=0.35)
    fig.savefig(out / "step_responses.png", dpi=100)
    plt.close(fig)
    files["step_responses"] = str(out / "step_responses.png")
    return files
