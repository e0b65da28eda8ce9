"""Constrained fin kinematics: the largest mean thrust a fin can make inside its physics.

Offline (the default fins' tables ship with the package, :mod:`bauv_env.fin_tables`; any other
fin is computed once per process): for one fin and a table of inflow speeds, the stroke of
most mean thrust subject to

* f <= f_max; heave h0 <= stroke_ratio c; pitch amplitude <= pitch_amplitude_max;
* peak effective angle of attack <= alpha_max, in both regimes the angle between the chord and
  the pivot's local flow (:func:`pivot_angle`; the experiments' definition);
* peak heave drive force <= drive_force_max and pitch moment <= drive_moment_max (inverse
  dynamics of the foil: its mass, inertia and the aerodynamic loads);
* in the Garrick regime, Strouhal number 2 f h0 / U <= strouhal_max (where Garrick's thrust is
  backed by data).

**U >= U_h** (``handover_inflow``, 2 m/s): Garrick. h = h0 sin(wt), alpha = alpha0 sin(wt + phi)
(Theodorsen's signs, pivot ``params.pivot``), thrust from :func:`bauv_env.fins.garrick_phasors`,
effective angle |h'_hat + U alpha_hat| / U (linearised). For a stroke *shape* (f, alpha0 / h0,
phi) every limit is linear in h0 and the thrust is h0^2 times the shape's unit thrust, so the
best h0 of a shape is the smallest of the bounds (:func:`shape_capability`); the search is over
shapes, on a grid refined twice around its best.

**U < U_h**: the nonlinear quasi-steady (blade-element) model of :mod:`bauv_env.fin_quasi_steady`
(path-following pitch, the translational angle alpha_e <= alpha_max, the through-flow U + v from
the momentum balance T = 2 rho A_d (U + v) v, profile drag ``profile_drag_coefficient``),
searched over a grid of (f, alpha_m), refined twice around its best, with, for each, the
largest heave inside the limits (bisection). Its one calibrated factor, the lift-slope factor
kappa, makes the two regimes' capacities meet at U_h (FinEnvelope.kappa; the gap left:
handover_mismatch). The two models disagree away from U_h (docs/model.md §7.7: with kappa = 1
the QS capacity is 1.5-4x Garrick's below 1.8 m/s and under it above 2.2 m/s); the envelope
takes each on its side, so its dip near U_h marks the hand-over, not a physical optimum.

The search runs on coarse speed nodes; the strokes it finds are then evaluated on the table's
fine nodes (0.025 m/s below U_h, 0.01 m/s above), each node taking the best of them: the upper
envelope of the strokes found, so the capacity does not step with one node's search. Every node
is an operating point (FinEnvelope) whose thrust is the mean of its own kinematics' loads.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .fin_quasi_steady import solve_stroke, stroke_record
from .fins import garrick_phasors
from .theodorsen import theodorsen

__all__ = [
    "FinEnvelope",
    "fin_envelope",
    "pivot_angle",
    "compute_envelope",
    "envelope_key",
    "make_envelope",
    "garrick_harmonics",
    "series_harmonics",
    "shape_capability",
    "shape_loads",
    "garrick_records",
    "qs_records",
]

# Search grid over shapes: f / f_max, alpha0 / h0 (rad/m, scaled by 1/c), phi (rad).
# Feathering needs the pitch to lag the heave (phi in (-pi, 0)); thrust-optimal shapes lie
# near -pi/2 .. -3pi/4 (computed).
_F_FRAC = np.linspace(0.1, 1.0, 10)
_RATIO_C = np.linspace(0.0, 16.0, 33)  # alpha0 / (h0 / c), rad
_PHI = np.linspace(-math.pi, 0.0, 25)


def _phasors(fin, rho, u, f, ratio, phi):
    """Garrick's unit-heave phasors (h0 = 1 m) of shapes (f, ratio = alpha0/h0, phi) at u."""
    w = 2.0 * math.pi * f
    c = theodorsen(w * fin.semichord / u)
    al = ratio * np.exp(1j * phi)
    return garrick_phasors(fin, rho, u, w, 1.0 + 0j, al, c)


def pivot_angle(u, f, heave, pitch, phi):
    """Peak linearised angle of attack at the pivot, |i w h_hat + U alpha_hat| / U (rad).

    The angle between the chord and the pivot's local flow, alpha + h' / U to first order: the
    angle the experiments behind ``alpha_max`` report (Anderson et al. 1998; Read, Hover &
    Triantafyllou 2003: alpha(t) = theta(t) - atan(h'/U) at the pivot), and the one the
    quasi-steady regime bounds (its alpha_e). Harmonic, so its peak is its phasor's modulus.
    ``heave`` (m) and ``pitch`` (rad) are amplitudes, ``phi`` the pitch's phase (rad).
    """
    w = 2.0 * np.pi * np.asarray(f, float)
    return np.abs(1j * w * heave + u * pitch * np.exp(1j * np.asarray(phi, float))) / u


def shape_capability(fin, rho, u, f, ratio, phi, *, aoa_speed=None, strouhal=True):
    """Largest h0 (m) of each shape within every limit, its thrust (N) and the binding limit.

    ``aoa_speed`` is the speed the effective angle of attack and the loads are evaluated at
    (default ``u``). Shapes broadcast with ``u``. Returns (h0, thrust, unit phasors, which):
    ``which`` indexes ("aoa", "force", "moment", "strouhal", "stroke", "pitch").
    """
    ue = u if aoa_speed is None else aoa_speed
    g = _phasors(fin, rho, ue, f, ratio, phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        bounds = [
            fin.alpha_max / pivot_angle(ue, f, 1.0, ratio, phi),
            fin.drive_force_max / np.abs(g["drive_force"]),
            fin.drive_moment_max / np.abs(g["drive_torque"]),
            (fin.strouhal_max * u / (2.0 * f)) if strouhal else np.inf,
            fin.stroke_ratio * fin.chord,
            np.where(ratio > 0, fin.pitch_amplitude_max / np.maximum(ratio, 1e-300), np.inf),
        ]
    bounds = np.broadcast_arrays(*bounds)
    stack = np.stack(bounds)
    which = np.argmin(stack, axis=0)
    h0 = np.min(stack, axis=0)
    return h0, g["thrust"] * h0**2, g, which


def _best_shape(fin, rho, u):
    """(f, ratio, phi) maximising the thrust at speeds ``u`` (1-D), by a refined grid search."""
    u = np.asarray(u, float)[:, None, None, None]
    f = fin.f_max * _F_FRAC
    ratio = _RATIO_C / fin.chord
    phi = _PHI
    steps = [f[1] - f[0], ratio[1] - ratio[0], phi[1] - phi[0]]
    axes = [np.broadcast_to(f, (u.shape[0], f.size))]
    axes += [np.broadcast_to(ratio, (u.shape[0], ratio.size))]
    axes += [np.broadcast_to(phi, (u.shape[0], phi.size))]
    for _round in range(3):
        ff = axes[0][:, :, None, None]
        rr = axes[1][:, None, :, None]
        pp = axes[2][:, None, None, :]
        _, thrust, _, _ = shape_capability(fin, rho, u, ff, rr, pp)
        flat = np.argmax(np.where(np.isfinite(thrust), thrust, -np.inf).reshape(u.shape[0], -1), 1)
        i, j, k = np.unravel_index(flat, thrust.shape[1:])
        n = np.arange(u.shape[0])
        best = [axes[0][n, i], axes[1][n, j], axes[2][n, k]]
        # Zoom: 9 points over +-1 previous step around the best, kept inside the bounds.
        steps = [s / 4.0 for s in steps]
        lows = (fin.f_max * 0.02, 0.0, -math.pi)
        highs = (fin.f_max, np.inf, 0.0)
        axes = [
            np.clip(b[:, None] + s * np.arange(-4, 5)[None, :], lo, hi)
            for b, s, lo, hi in zip(best, steps, lows, highs, strict=True)
        ]
    return best


# Quasi-steady search grid: f / f_max and alpha_m / alpha_max (the QS stroke is path-following,
# so alpha_m <= alpha_max is its stall limit); for each, the heave is the largest inside the
# limits (bisection, _QS_BISECTIONS halvings of the stroke limit: 0.12 mm on the caudal fin).
_QS_F = np.linspace(0.1, 1.0, 13)
_QS_A = np.linspace(0.1, 1.0, 7)
_QS_BISECTIONS = 10
_QS_ZOOMS = 2
# QS table nodes below the hand-over (m/s); np.interp between them.
_QS_SPEEDS = np.arange(0.0, 4.0, 0.125)
# Harmonics kept of a stroke's thrust waveform (FinEnvelope.harmonics): Garrick's has the
# mean and the 2nd only; the QS stroke's 6th and above are < 1 % of its mean (computed).
N_HARMONICS = 5


def _qs_feasible(fin, r):
    """Where a QS solve (:func:`solve_stroke`'s dict) is inside every limit and self-sustained."""
    pitch = np.max(np.abs(r["kin"]["alpha"]), axis=-1)
    return (
        (r["aoa"] <= fin.alpha_max * (1 + 1e-9))
        & (r["force"] <= fin.drive_force_max)
        & (r["moment"] <= fin.drive_moment_max)
        & (pitch <= fin.pitch_amplitude_max * (1 + 1e-9))
        & (r["v"] > 0)
    )


def _qs_solve(fin, rho, u, f, h0, am, kappa):
    cd0 = fin.profile_drag_coefficient
    return solve_stroke(fin, rho, u, f, h0, am, kappa, cd0, scan=8, iterations=16)


def _qs_largest_heave(fin, rho, uu, f, am, kappa):
    """For shapes (f, alpha_m), arrays (n, S, 1) at speeds ``uu`` (n, 1, 1): the largest heave
    <= stroke_ratio c inside the limits (the drive loads grow with the heave: bisection) and
    its thrust (0 where none is feasible), arrays (n, S)."""
    h_max = fin.stroke_ratio * fin.chord
    full = _qs_feasible(fin, _qs_solve(fin, rho, uu, f, h_max, am, kappa))
    lo, hi = np.where(full, h_max, 0.0), np.full(f.shape, h_max)
    for _ in range(_QS_BISECTIONS):
        mid = 0.5 * (lo + hi)
        ok = _qs_feasible(fin, _qs_solve(fin, rho, uu, f, mid, am, kappa)) | full
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    h0 = np.where(full, h_max, lo)
    r = _qs_solve(fin, rho, uu, f, h0, am, kappa)
    thrust = np.where(_qs_feasible(fin, r), r["thrust"], 0.0)
    return h0.reshape(uu.shape[0], -1), thrust.reshape(uu.shape[0], -1)


def _qs_best(fin, rho, u, kappa, shapes=None):
    """Best QS stroke at each speed ``u`` (1-D) within the limits: a dict of arrays (n,).

    ``shapes`` (f, alpha_m): 1-D arrays of candidate shapes, the same at every speed (default:
    the search grid, then _QS_ZOOMS rounds of a 5 x 5 grid around each speed's best, each half the
    span of the one before, as the Garrick search refines). For each shape the largest heave
    inside the limits is its best; the best shape is the one of most thrust. Keys: ``f``,
    ``h0_cmd``, ``alpha_m``, ``thrust`` (0 where none is feasible).
    """
    uu = np.asarray(u, float)[:, None, None]
    n = uu.shape[0]
    if np.ndim(kappa):  # one kappa per speed (the calibration scans kappa at one speed)
        kappa = np.reshape(np.asarray(kappa, float), (-1, 1, 1, 1))
    zoom = shapes is None
    if zoom:
        grid = np.meshgrid(fin.f_max * _QS_F, fin.alpha_max * _QS_A, indexing="ij")
        shapes = [x.ravel() for x in grid]
    f, am = (np.broadcast_to(np.ravel(x)[None, :, None], (n, np.size(x), 1)) for x in shapes)
    best = None
    steps = (fin.f_max * (_QS_F[1] - _QS_F[0]), fin.alpha_max * (_QS_A[1] - _QS_A[0]))
    for round_ in range(1 + (_QS_ZOOMS if zoom else 0)):
        h0, thrust = _qs_largest_heave(fin, rho, uu, f, am, kappa)
        i = np.argmax(thrust, axis=1)
        k = np.arange(n)
        pick = {"f": f[k, i, 0], "h0_cmd": h0[k, i], "alpha_m": am[k, i, 0], "thrust": thrust[k, i]}
        if best is None:
            best = pick
        else:  # the zoom grid holds the previous best, so this never loses thrust
            better = pick["thrust"] > best["thrust"]
            best = {key: np.where(better, pick[key], best[key]) for key in best}
        if round_ == _QS_ZOOMS or not zoom:
            break
        span = [s_ / 2.0**round_ for s_ in steps]
        offsets = np.linspace(-1.0, 1.0, 5)
        ff = np.clip(best["f"][:, None] + span[0] * offsets, 0.02 * fin.f_max, fin.f_max)
        aa = np.clip(best["alpha_m"][:, None] + span[1] * offsets, 1e-3, fin.alpha_max)
        f = np.repeat(ff, 5, axis=1)[..., None]
        am = np.tile(aa, (1, 5))[..., None]
    return best


# Candidate lift-slope factors kappa for the calibration at U_h: from the lift deficiency of
# Theodorsen's wake at k ~ 1 (|C| ~ 0.55) to above thin-airfoil theory.
_KAPPAS = np.linspace(0.4, 1.3, 13)


def _calibrate(fin, rho, u_h, target):
    """kappa whose QS capacity at U_h is nearest ``target`` (Garrick's there).

    Near U_h the QS capacity is held by the drive force and is not monotone in kappa (more
    lift slope reaches F_a with a smaller stroke), so kappa is the best of a scan, refined
    once on a grid 8x finer around it; the gap left is reported
    (FinEnvelope.handover_mismatch).
    """

    def best(kappas):
        t = _qs_best(fin, rho, np.full(kappas.size, u_h), kappas)["thrust"]
        return float(kappas[np.argmin(np.abs(t - target))])

    coarse = best(_KAPPAS)
    step = _KAPPAS[1] - _KAPPAS[0]
    return best(coarse + step * np.linspace(-1.0, 1.0, 17))


@dataclass(frozen=True)
class FinEnvelope:
    """A fin's best stroke against inflow speed (:func:`fin_envelope`); arrays over ``speed``.

    One operating point per node: the stroke (``frequency`` Hz, pivot heave amplitude
    ``heave`` m, pitch amplitude ``pitch`` rad, ``phase`` of the pitch's first harmonic
    relative to the heave, rad; ``alpha_m`` the QS stroke's angle parameter, rad, nan in the
    Garrick regime), the fin (``pivot`` a, ``semichord`` b m, ``span`` m), and what it does:
    ``thrust`` (capacity, mean N), ``aoa`` (peak effective angle of attack, rad),
    ``drive_force`` N and ``drive_moment`` N m (peaks), ``power`` (mean W), ``efficiency``
    (T U / P, nan at U = 0), ``induced`` (the QS regime's v, m/s; 0 above U_h),
    ``quasi_steady`` (bool, the regime) and ``harmonics`` (n, N_HARMONICS) complex: the thrust
    waveform T(t) = Re sum_n c_n exp(i n w t), t = 0 where the heave h = h0 sin(wt) starts
    (c_0 = ``thrust``). ``handover`` U_h (m/s, a node), ``kappa`` the QS lift-slope factor
    calibrated there, ``handover_mismatch`` the relative gap left at U_h.
    """

    speed: np.ndarray
    thrust: np.ndarray
    frequency: np.ndarray
    heave: np.ndarray
    pitch: np.ndarray
    phase: np.ndarray
    alpha_m: np.ndarray
    aoa: np.ndarray
    drive_force: np.ndarray
    drive_moment: np.ndarray
    power: np.ndarray
    efficiency: np.ndarray
    induced: np.ndarray
    quasi_steady: np.ndarray
    harmonics: np.ndarray
    pivot: float
    semichord: float
    span: float
    handover: float
    kappa: float
    handover_mismatch: float

    def node(self, inflow_speed: float) -> int:
        """Index of the table node nearest |inflow_speed| (m/s)."""
        return int(np.argmin(np.abs(self.speed - abs(float(inflow_speed)))))

    def capacity(self, inflow_speed) -> np.ndarray:
        """Mean thrust capacity (N) at |inflow_speed|, linear between the nodes."""
        return np.interp(np.abs(np.asarray(inflow_speed, float)), self.speed, self.thrust)


ARRAYS = (
    *("speed", "thrust", "frequency", "heave", "pitch", "phase", "alpha_m", "aoa"),
    *("drive_force", "drive_moment", "power", "efficiency", "induced"),
)
#: The fields of a fin that the envelope depends on (its cache key and the shipped table's).
KEY_FIELDS = (
    *("chord", "span", "f_max", "mass", "pivot", "static_moment", "alpha_max"),
    *("drive_force_max", "drive_moment_max", "stroke_ratio", "pitch_amplitude_max"),
    *("strouhal_max", "handover_inflow", "profile_drag_coefficient"),
)
# Garrick table: 0.05 m/s steps above the hand-over up to 4 m/s (beyond, np.interp clamps).
_G_SPEEDS = np.unique(np.append(np.arange(0.0, 4.0 + 1e-9, 0.05), 2.57))  # + the cruise


def envelope_key(fin, rho: float) -> tuple:
    """What the envelope of ``fin`` in water of density ``rho`` depends on (hashable)."""
    return (type(fin).__name__, *(float(getattr(fin, n)) for n in KEY_FIELDS), float(rho))


def fin_envelope(fin, rho: float) -> FinEnvelope:
    """The fin's capacity and stroke on the speed table.

    The default fins' tables ship with the package (:mod:`bauv_env.fin_tables`, checked
    against this computation by the tests); any other fin is computed here (about 2 s) and
    cached per process on :func:`envelope_key`.
    """
    from .fin_tables import shipped_envelope

    key = envelope_key(fin, rho)
    return shipped_envelope(key) or _envelope(key, fin)


def compute_envelope(fin, rho: float) -> FinEnvelope:
    """The envelope computed from scratch (what :mod:`bauv_env.fin_tables` ships)."""
    return _envelope(envelope_key(fin, rho), fin)


def garrick_harmonics(fin, rho, u, f, h0, pitch, phi):
    """Thrust waveform coefficients (..., N_HARMONICS) of Garrick's harmonic stroke.

    Garrick's instantaneous thrust s_p [pi rho b sigma(t)^2 - alpha(t) L(t)] of a harmonic
    stroke has a mean (c_0, his T_bar) and a second harmonic c_2 only.
    """
    w = 2.0 * math.pi * f
    c = theodorsen(w * fin.semichord / u)
    al = pitch * np.exp(1j * phi)
    g = garrick_phasors(fin, rho, u, w, h0 + 0j, al, c)
    sigma = (math.sqrt(2.0) / 2.0) * (2.0 * c * g["downwash"] - fin.semichord * 1j * w * al)
    out = np.zeros(np.shape(g["thrust"]) + (N_HARMONICS,), complex)
    out[..., 0] = g["thrust"]
    c2 = fin.span * math.pi * rho * fin.semichord * sigma**2 / 2.0 - al * g["lift"] / 2.0
    # The phasors are of x(t) = Im(x_hat e^{iwt}) (bauv_env.fins: h = h0 sin(wt)), and
    # Im(X e) Im(Y e) = Re(X conj(Y)) / 2 - Re(X Y e^{2iwt}) / 2: the second harmonic's
    # coefficient in T(t) = Re sum_n c_n e^{inwt} is -c2.
    out[..., 2] = -c2
    return out


def series_harmonics(x):
    """Waveform coefficients (..., N_HARMONICS) of one period of samples (last axis)."""
    spec = np.fft.rfft(x, axis=-1)[..., :N_HARMONICS] * (2.0 / x.shape[-1])
    spec[..., 0] *= 0.5
    return spec


def garrick_records(fin, rho, speeds, shapes=None):
    """Garrick regime: the best stroke at each speed (> 0) and its loads, a dict of arrays.

    ``shapes`` (f, ratio, phi), arrays of candidate shapes: each speed takes the best of them
    (default: those a search at ``speeds`` finds, :func:`_best_shape`).
    """
    speeds = np.asarray(speeds, float)
    f, ratio, phi = _best_shape(fin, rho, speeds) if shapes is None else shapes
    # The search is local (a refined grid), so a node can miss an optimum its neighbours found:
    # every node takes the best of all the shapes found (their upper envelope), so the
    # capacity does not step with the luck of one node's search.
    _, t_all, _, _ = shape_capability(fin, rho, speeds[:, None], f[None], ratio[None], phi[None])
    j = np.argmax(np.where(np.isfinite(t_all), t_all, -np.inf), axis=1)
    f, ratio, phi = f[j], ratio[j], phi[j]
    h0, thrust, _, _ = shape_capability(fin, rho, speeds, f, ratio, phi)
    g = shape_loads(fin, rho, speeds, f, h0, h0 * ratio, phi)
    return {
        "speed": speeds,
        "thrust": thrust,
        "frequency": f,
        "heave": h0,
        "pitch": h0 * ratio,
        "phase": phi,
        "alpha_m": np.full_like(speeds, np.nan),
        "aoa": pivot_angle(speeds, f, h0, h0 * ratio, phi),
        "drive_force": np.abs(g["drive_force"]),
        "drive_moment": np.abs(g["drive_torque"]),
        "power": g["power"],
        "induced": np.zeros_like(speeds),
        "harmonics": garrick_harmonics(fin, rho, speeds, f, h0, h0 * ratio, phi),
    }


def qs_records(fin, rho, speeds, kappa, strokes=None):
    """Quasi-steady regime: the best stroke at each speed and its loads, a dict of arrays.

    ``strokes`` (f, alpha_m), arrays of candidate shapes: each speed takes the best of them,
    with its largest feasible heave (default: the search grid of :func:`_qs_best`).
    """
    speeds = np.asarray(speeds, float)
    # The upper envelope of the candidates' shapes, as in garrick_records: at each speed the
    # best of them, each with its largest feasible heave there.
    best = _qs_best(fin, rho, speeds, kappa, shapes=strokes)
    r = _qs_solve(fin, rho, speeds, best["f"], best["h0_cmd"], best["alpha_m"], kappa)
    h0, pitch, phase = stroke_record(r["kin"])
    return {
        "speed": speeds,
        "thrust": np.where(_qs_feasible(fin, r), r["thrust"], 0.0),
        "frequency": best["f"],
        "heave": h0,
        "pitch": pitch,
        "phase": phase,
        "alpha_m": best["alpha_m"],
        "aoa": r["aoa"],
        "drive_force": r["force"],
        "drive_moment": r["moment"],
        "power": r["power"],
        "induced": r["v"],
        "harmonics": series_harmonics(r["t_x"]),
    }


# Table steps, m/s: the search runs on the coarse nodes (_QS_SPEEDS, _G_SPEEDS), and the
# strokes it finds are evaluated on these finer ones, so that np.interp between two table
# nodes is within 1 % of the thrust of either node's stroke evaluated in between (tested).
_FINE_QS = 0.025
_FINE_G = 0.01


@functools.lru_cache(maxsize=32)
def _envelope(_key, fin):
    rho = _key[-1]
    u_h = fin.handover_inflow
    hi = np.unique(np.append(_G_SPEEDS[_G_SPEEDS > u_h], u_h))
    g = garrick_records(fin, rho, hi)
    kappa = _calibrate(fin, rho, u_h, float(g["thrust"][0]))
    lo = np.append(_QS_SPEEDS[_QS_SPEEDS < u_h - 1e-9], u_h)
    q = qs_records(fin, rho, lo, kappa)
    mismatch = float(q["thrust"][-1] / g["thrust"][0] - 1.0)
    # The fine tables: every speed takes the best of the strokes found on the coarse nodes.
    fine_lo = np.arange(0.0, u_h - 1e-9, _FINE_QS)
    fine_hi = np.unique(np.append(np.arange(u_h, _G_SPEEDS[-1] + 1e-9, _FINE_G), 2.57))
    q = qs_records(fin, rho, fine_lo, kappa, strokes=(q["frequency"], q["alpha_m"]))
    shapes = (g["frequency"], g["pitch"] / g["heave"], g["phase"])
    g = garrick_records(fin, rho, fine_hi, shapes=shapes)
    rec = {k: np.concatenate([q[k], g[k]]) for k in g}
    with np.errstate(invalid="ignore", divide="ignore"):
        rec["efficiency"] = np.where(
            rec["speed"] > 0, rec["thrust"] * rec["speed"] / rec["power"], np.nan
        )
    return make_envelope(
        rec,
        pivot=float(fin.pivot),
        semichord=float(fin.semichord),
        span=float(fin.span),
        handover=float(u_h),
        kappa=float(kappa),
        handover_mismatch=mismatch,
    )


def make_envelope(rec: dict, **scalars) -> FinEnvelope:
    """A read-only FinEnvelope from its arrays ``rec`` and its scalar fields."""
    env = FinEnvelope(**rec, quasi_steady=rec["speed"] < scalars["handover"], **scalars)
    for k in (*ARRAYS, "quasi_steady", "harmonics"):
        getattr(env, k).setflags(write=False)
    return env


def shape_loads(fin, rho, u, f, h0, pitch, phi):
    """Garrick phasors (dict, as garrick_phasors) of the stroke (f, h0, alpha0, phi) at u."""
    w = 2.0 * math.pi * f
    c = theodorsen(w * fin.semichord / u)
    return garrick_phasors(fin, rho, u, w, h0 + 0j, pitch * np.exp(1j * phi), c)
