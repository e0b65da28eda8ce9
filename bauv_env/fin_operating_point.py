"""What each fin does at a command and an inflow speed: ``FinActuator.operating_point``.

The actuator's step works on tables (capacity against speed); this module reconstructs the
kinematics behind a table value, for inspection and for the tests that check them against the
limits and against an independent thrust evaluation:

* the channel demands and the joint sway-yaw allocation are the step's own
  (:func:`bauv_env.fin_actuators.channel_targets`) at settled amplitudes;
* each fin's stroke is the shape of the envelope node nearest the speed (frequency, pitch to
  heave ratio and phase in the Garrick regime; frequency and path angle alpha_m in the
  quasi-steady one), refitted at the speed itself to its largest heave inside the limits and
  then scaled down to the force the fin delivers: in the Garrick regime the whole stroke by
  sqrt(force / capacity) (every load is linear and the thrust quadratic in the stroke), in the
  quasi-steady regime its frequency, by bisection on the thrust (self-similar in still water).
"""

from __future__ import annotations

import math

import numpy as np

from .elementwise import SCALAR, interp_scalar
from .fin_kinematics import _qs_best, _qs_solve, pivot_angle, shape_capability, shape_loads
from .fin_quasi_steady import stroke_record
from .validation import real, real_array

__all__ = ["operating_point", "fin_stroke", "FIN_NAMES"]

FIN_NAMES = ("caudal", "dorsal_port", "dorsal_starboard", "heave_port", "heave_starboard")
# The scale's bracket grid and bisections: 2^-16 / 64 of the frequency, thrust to ~1e-6.
_GRID = 65
_BISECTIONS = 16


def _zero_stroke(env, i):
    return dict.fromkeys(("heave", "pitch", "phase", "aoa", "drive_force", "drive_moment"), 0.0) | {
        "frequency": float(env.frequency[i]),
        "power": 0.0,
        "thrust": 0.0,
    }


def fin_stroke(fin, rho: float, env, force: float, speed: float) -> dict:
    """The stroke of one fin (params ``fin``, envelope ``env``) making mean ``force`` N at
    inflow ``speed`` >= 0 m/s (see the module docstring); a dict of floats."""
    # The regime is the speed's (a table node of the other regime may be nearer just below
    # the hand-over); the shape is the better, at this speed, of the regime's two nodes that
    # bracket it (the table interpolates between them).
    quasi_steady = speed < env.handover
    nodes = np.flatnonzero(env.quasi_steady == quasi_steady)
    j = int(np.clip(np.searchsorted(env.speed[nodes], speed), 1, nodes.size - 1))
    pair = nodes[[j - 1, j]]
    i = int(pair[np.argmin(np.abs(env.speed[pair] - speed))])
    out = {"regime": "quasi-steady" if quasi_steady else "garrick"}
    if force <= 0.0:
        return out | _zero_stroke(env, i)
    if not quasi_steady:
        ratios = env.pitch[pair] / env.heave[pair]
        caps = shape_capability(fin, rho, speed, env.frequency[pair], ratios, env.phase[pair])
        k = int(np.argmax(caps[1]))
        f, phi, ratio = float(env.frequency[pair[k]]), float(env.phase[pair[k]]), float(ratios[k])
        h_full, t_full = float(caps[0][k]), float(caps[1][k])
        h0 = h_full * math.sqrt(min(force / t_full, 1.0))
        g = shape_loads(fin, rho, speed, f, h0, h0 * ratio, phi)
        return out | {
            "frequency": f,
            "heave": h0,
            "pitch": h0 * ratio,
            "phase": phi,
            "aoa": float(pivot_angle(speed, f, h0, h0 * ratio, phi)),
            "drive_force": float(abs(g["drive_force"])),
            "drive_moment": float(abs(g["drive_torque"])),
            "power": float(g["power"]),
            "thrust": float(g["thrust"]),
        }
    best = _qs_best(fin, rho, [speed], env.kappa, shapes=(env.frequency[pair], env.alpha_m[pair]))
    f, am, h_full = (float(best[key][0]) for key in ("f", "alpha_m", "h0_cmd"))

    def solve(scale):
        return _qs_solve(fin, rho, speed, scale * f, h_full, am, env.kappa)

    # The frequency is scaled (heave and path angle kept, as fish modulate their tail-beat
    # frequency at near-constant amplitude): in still water the stroke is then self-similar
    # (flow angle h'/v, pitch and angle of attack unchanged, loads ~ f^2). The thrust grows
    # with the frequency: bracket the force on a grid (one vectorised solve), then bisect.
    grid = np.linspace(0.0, 1.0, _GRID)[1:]
    thrust = solve(grid)["thrust"]
    if thrust[-1] <= force:
        lo, hi = 1.0, 1.0
    else:
        k = int(np.argmax(thrust > force))
        lo, hi = (0.0 if k == 0 else float(grid[k - 1])), float(grid[k])
    for _ in range(_BISECTIONS if lo < hi else 0):
        mid = 0.5 * (lo + hi)
        if float(solve(mid)["thrust"]) < force:
            lo = mid
        else:
            hi = mid
    r = solve(hi)
    h0, pitch, phase = stroke_record(r["kin"])
    return out | {
        "frequency": hi * f,
        "heave": float(h0),
        "pitch": float(pitch),
        "phase": float(phase),
        "aoa": float(r["aoa"]),
        "drive_force": float(r["force"]),
        "drive_moment": float(r["moment"]),
        "power": float(r["power"]),
        "thrust": float(r["thrust"]),
        "induced": float(r["v"]),
        "alpha_m": am,
    }


def _side(fraction: float) -> float:
    """Direction of a channel's force: 0 along the positive axis, pi reversed."""
    return 0.0 if fraction >= 0 else math.pi


def operating_point(act, command, inflow_speed) -> dict:
    """:meth:`bauv_env.fin_actuators.FinActuator.operating_point` (its docstring)."""
    from .fin_actuators import channel_targets

    c = real_array("command", command, shape=(4,))
    if c.shape != (4,):
        raise ValueError(
            f"command must have shape (4,) for [tau_X, tau_Y, tau_Z, tau_N], got {c.shape}"
        )
    if not np.all(np.isfinite(c)):
        raise ValueError(f"command must be finite, got {command!r}")
    c = np.clip(c.astype(float), -1.0, 1.0).tolist()
    speed = abs(real("inflow_speed", inflow_speed))
    cap_x = interp_scalar(speed, *act._tables[0][2])
    cap_d = interp_scalar(speed, *act._tables[1][2])
    caps, targets = channel_targets(c, cap_x, cap_d, act._cap, act._fins, act._inv_reverse, SCALAR)
    # Settled force fractions of each channel's capacity (signed).
    fx, fy, fz, fn = (a * abs(a) for a in targets)
    reverse = 1.0 if act._reverse is None else act._reverse
    tau = [caps[0] * fx * (reverse if fx < 0 else 1.0), caps[1] * fy, caps[2] * fz, caps[3] * fn]
    # One dorsal fin's force vector, in its capacity: (lateral fy, fore-aft +-fn) (port: +fn,
    # the yaw moment l (F_x,port - F_x,starboard) of fins at -+l to port/starboard).
    pair = math.hypot(fy, fn) * cap_d
    heave = abs(fz) * cap_d
    # name: (fin, envelope, the stroke's own thrust, the force delivered, direction). A
    # reversed caudal stroke delivers reverse_thrust_ratio times its forward thrust.
    per_fin = {
        "caudal": (act.caudal, act.caudal_envelope, abs(fx) * cap_x, abs(tau[0]), _side(fx)),
        "dorsal_port": (act.dorsal, act.dorsal_envelope, pair, pair, math.atan2(fn, fy)),
        "dorsal_starboard": (act.dorsal, act.dorsal_envelope, pair, pair, math.atan2(-fn, fy)),
        "heave_port": (act.dorsal, act.dorsal_envelope, heave, heave, _side(fz)),
        "heave_starboard": (act.dorsal, act.dorsal_envelope, heave, heave, _side(fz)),
    }
    out, strokes = {}, {}  # the two fins of a pair fly the same stroke: solved once
    for name, (fin, env, stroke_force, delivered, direction) in per_fin.items():
        key = (id(env), stroke_force)
        if key not in strokes:
            strokes[key] = fin_stroke(fin, act.rho, env, stroke_force, speed)
        rec = dict(strokes[key])
        rec.update(
            pivot=float(fin.pivot),
            semichord=float(fin.semichord),
            span=float(fin.span),
            force=float(delivered),
            direction=float(direction),
        )
        out[name] = rec
    out["tau"] = [float(t) for t in tau]
    return out
