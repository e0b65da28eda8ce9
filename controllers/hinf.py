"""H-infinity mixed-sensitivity design per channel (paper §3.2), and a discrete LTI runner.

The paper minimises gamma = || [W_S S; W_KS K S; W_T T] ||_inf (eqs. 40-44) with second-order
weights. :func:`design_hinf` solves that problem with ``control.mixsyn`` (slycot's
Riccati-based sb10ad), then

1. removes the spurious very fast controller pole that the small W_KS produces (the
   near-singular D12 puts a pole near -1e8 rad/s, MODEL B §4) and any other mode faster than
   ``reduce_above``, by residualisation: each fast pole factor 1/(1 - s/p) and fast zero factor
   (1 - s/z) is replaced by its DC value 1, which keeps the controller exact at DC and changes it
   by about |s/p| below the removed modes. The reduced controller is checked against the full
   one over the band that matters (three decades below to three times the loop's crossover),
2. checks the closed loop of the reduced controller on the nominal plant (eigenvalues of the
   state-space interconnection, not polynomials), and certifies the full controller's loop from
   it by the Nyquist criterion (|L_full - L_red| < |1 + L_red| on the jw axis): the full
   controller's own closed-loop matrix is too ill-conditioned for eig() with the -1e8 mode in
   it, and even the closed loop ``mixsyn`` returns can show spurious unstable eigenvalues,
3. discretises the reduced controller at dt with Tustin (bilinear: maps the stable half-plane
   onto the unit disc, so a stable controller stays stable, and the frequency response is exact
   at DC and close to it below ~1/(2 dt)), and checks the sampled loop with the exactly
   discretised (ZOH) plant.

Any failure raises :class:`HinfDesignError` naming the channel and the reason.

Paper weights (:func:`paper_weights`, MODEL B §1.7 #16 and §4): the paper's W_T is improper
(a polynomial); it is made proper by 1/(s/1000 + 1)^2. W_KS = 1e-3. Two W_S are printed for
the no-disturbance case; ``reading=1`` is 58/(s^2 + 15 s + 21), ``reading=2`` is
58/(s^2 + 8 s + 13). On the paper's plants G_p1 and G_p2 these give gamma = 1.168 / 0.684
(reading 1), 1.686 / 0.935 (reading 2) and 2.800 / 1.524 (disturbance weights).

Tracking channels (:func:`design_tracking_hinf`). The position plants 1/(s (M s + d)) have a
pole on the imaginary axis, which violates the jw-axis rank conditions of the Riccati solution
(MODEL B §4). An epsilon-shift of that pole makes the solver run but lets the optimal S/KS
controller cancel the (shifted) integrator and the slow hull pole with its zeros (the standard
mixed-sensitivity cancellation of stable plant poles), so on the true plant the response creeps
(MODEL B §4) and input disturbances such as the current are rejected only at the hull's
0.03-0.06 rad/s. Here instead the whole problem is shifted: plant and weights are synthesised
at s~ = s + alpha (A -> A + alpha I) and the controller shifted back, K(s) = K~(s + alpha).
Then the integrator becomes an unstable pole at s~ = alpha, which the controller cannot cancel
but must stabilise, the rank condition holds, and every closed-loop pole on the true plant has
Re < -alpha (a guaranteed decay rate). The bound |W_S S| <= gamma carries over to the true jw
axis for the weights W(s) = W~(s + alpha), which therefore need their poles left of -alpha.
An integrator is added to the controller (synthesised as part of the plant, so the loop is
type 2 and tracks the helix's ramp in z and a constant current without steady error); the
integrator is the controller's last state, so the runner's anti-windup clamps it.
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass, field

import control
import numpy as np

from bauv_env.params import CAPACITIES, HullParams

from .models import (
    NOMINAL_HULL,
    channel_limits,
    channel_models,
    check_hull,
    check_positive,
    feedback_poles,
    position_plant,
)

__all__ = [
    "HinfDesignError",
    "HinfWeights",
    "HinfDesign",
    "TrackingHinf",
    "DiscreteLTIController",
    "paper_weights",
    "design_hinf",
    "tracking_weights",
    "design_tracking_hinf",
    "weighted_norm",
    "freqresp",
]


class HinfDesignError(ValueError):
    """An H-infinity design failed; the message names the channel and the reason."""


def _s():
    return control.tf("s")


@dataclass(frozen=True)
class HinfWeights:
    """Mixed-sensitivity weights of one design.

    Attributes
    ----------
    W_S : control.TransferFunction
        Sensitivity weight (low-pass: performance).
    W_T : control.TransferFunction
        Complementary-sensitivity weight (high-pass: robustness, noise).
    W_KS : control.TransferFunction
        Control-effort weight (1/physical force unit per unit error).
    label : str
    source : str
        Provenance.
    """

    W_S: object
    W_T: object
    W_KS: object
    label: str = ""
    source: str = ""


def paper_weights(
    disturbance: bool, *, reading: int = 1, w_ks: float = 1e-3, proper_pole: float = 1000.0
) -> HinfWeights:
    """The paper's weights (§3.2), W_T made proper (MODEL B §4).

    Parameters
    ----------
    disturbance : bool
        False: W_S = 58/(s^2+15s+21) (``reading=1``) or 58/(s^2+8s+13) (``reading=2``),
        W_T = (s^2+15s+21)/268. True: W_S = 207/(s^2+11s+23), W_T = (s^2+24s+15)/391.
    reading : {1, 2}
        Which of the two no-disturbance W_S printed in the paper (MODEL B §1.7 #16).
    w_ks : float
        W_KS, "small in all the cases" (paper); 1e-3 as MODEL B §4. gamma depends strongly on it
        (0.56 to 2.68 on sway velocity for 1e-4 to 1e-1).
    proper_pole : float
        rad/s; W_T is multiplied by 1/(s/proper_pole + 1)^2 (gamma changes < 5 % between 100
        and 1000 rad/s, MODEL B §1.7 #16).
    """
    if not isinstance(disturbance, bool | np.bool_):
        raise TypeError(f"disturbance must be a bool, got {disturbance!r}")
    if reading not in (1, 2):
        raise ValueError(f"reading must be 1 or 2, got {reading!r}")
    if disturbance and reading == 2:
        raise ValueError(
            "reading=2 exists only for disturbance=False (the paper prints one W_S "
            "for the disturbance case)"
        )
    w_ks = check_positive("w_ks", w_ks)
    proper_pole = check_positive("proper_pole", proper_pole)
    roll = control.tf([1.0], [1.0 / proper_pole, 1.0]) ** 2
    if disturbance:
        W_S = control.tf([207.0], [1.0, 11.0, 23.0])
        W_T = control.tf([1.0, 24.0, 15.0], [391.0]) * roll
        label = "paper, with disturbance"
    else:
        W_S = control.tf([58.0], [1.0, 15.0, 21.0] if reading == 1 else [1.0, 8.0, 13.0])
        W_T = control.tf([1.0, 15.0, 21.0], [268.0]) * roll
        label = f"paper, no disturbance (W_S reading {reading})"
    return HinfWeights(
        W_S,
        W_T,
        control.tf([w_ks], [1.0]),
        label,
        f"paper §3.2; W_T x 1/(s/{proper_pole:g}+1)^2 and W_KS = {w_ks:g} from MODEL B §4",
    )


class DiscreteLTIController:
    """Discrete state-space controllers for n SISO channels, batched over leading shapes.

    ``x_{k+1} = A x_k + B e_k + L (u_k - v_k)``, ``v_k = C x_k + D e_k``,
    ``u_k = clip(v_k, u_min, u_max)``, per channel.

    Parameters
    ----------
    A : array_like, shape (n, k, k) or (k, k)
    B : array_like, shape (n, k) or (k,) / (k, 1)
    C : array_like, shape (n, k) or (k,) / (1, k)
    D : array_like, shape (n,) or scalar
        Channels of lower order are padded with decoupled zero states (see :meth:`stack`).
    u_min, u_max : float or array_like of n, optional
        Output limits (physical units).
    aw : array_like, shape (n, k) or (k,), optional
        Anti-windup (back-calculation) vectors L; default 0. For a controller whose last state
        is an integrator producing the output (as :func:`design_hinf` builds with
        ``integral_action=True``), L = e_last clamps that integrator at the limit.
    """

    def __init__(self, A, B, C, D, *, u_min=None, u_max=None, aw=None):
        A = np.asarray(A, dtype=float)
        if A.ndim == 2:
            A = A[None]
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A must have shape (n, k, k) or (k, k), got {np.shape(A)}")
        n, k, _ = A.shape
        B = self._vec("B", B, n, k)
        C = self._vec("C", C, n, k)
        D = np.asarray(D, dtype=float).reshape(-1)
        if D.size == 1:
            D = np.full(n, D[0])
        if D.shape != (n,):
            raise ValueError(f"D must have {n} entries, got shape {np.shape(D)}")
        L = np.zeros((n, k)) if aw is None else self._vec("aw", aw, n, k)
        for name, arr in (("A", A), ("B", B), ("C", C), ("D", D), ("aw", L)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite")
        self.A, self.B, self.C, self.D, self.aw = A, B, C, D, L
        self.u_min = channel_limits("u_min", u_min, n, -np.inf)
        self.u_max = channel_limits("u_max", u_max, n, np.inf)
        if np.any(self.u_min >= self.u_max):
            raise ValueError(f"u_min must be < u_max, got {self.u_min!r} and {self.u_max!r}")
        self.reset()

    @staticmethod
    def _vec(name, value, n, k):
        arr = np.asarray(value, dtype=float)
        if arr.size == n * k:
            return arr.reshape(n, k)
        raise ValueError(f"{name} must have {n}x{k} entries, got shape {arr.shape}")

    @classmethod
    def stack(cls, systems, *, u_min=None, u_max=None, aw=None):
        """Stack SISO discrete systems ``(A, B, C, D)`` of any orders into one runner.

        Lower-order channels get extra states with A = B = C = 0 (never excited).
        """
        systems = [tuple(np.atleast_2d(np.asarray(a, dtype=float)) for a in s) for s in systems]
        if not systems:
            raise ValueError("systems must not be empty")
        n = len(systems)
        k = max(max(s[0].shape[0] if s[0].size else 0 for s in systems), 1)
        A = np.zeros((n, k, k))
        B = np.zeros((n, k))
        C = np.zeros((n, k))
        D = np.zeros(n)
        L = np.zeros((n, k))
        for i, (a, b, c, d) in enumerate(systems):
            m = b.size
            A[i, :m, :m] = a.reshape(m, m)
            B[i, :m] = b.reshape(m)
            C[i, :m] = c.reshape(m)
            D[i] = d.item()
            if aw is not None and aw[i] is not None:
                L[i, :m] = np.asarray(aw[i], dtype=float).reshape(m)
        return cls(A, B, C, D, u_min=u_min, u_max=u_max, aw=L)

    @property
    def n(self) -> int:
        """Number of channels."""
        return self.A.shape[0]

    def reset(self) -> None:
        """Zero the controller states (the shape is taken from the next error)."""
        self.state = None

    def update(self, error) -> np.ndarray:
        """Advance one step; ``error`` has shape (..., n); returns u of shape (..., n)."""
        e = np.asarray(error, dtype=float)
        if e.ndim == 0 or e.shape[-1] != self.n:
            raise ValueError(f"error must have shape (..., {self.n}), got shape {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ValueError(f"error must be finite, got {e!r}")
        if self.state is None:
            self.state = np.zeros(e.shape + (self.A.shape[1],))
        elif self.state.shape[:-1] != e.shape:
            raise ValueError(
                f"error has shape {e.shape} but the state was made for {self.state.shape[:-1]};"
                " call reset() to change the batch shape"
            )
        x = self.state
        v = np.einsum("nk,...nk->...n", self.C, x) + self.D * e
        u = np.clip(v, self.u_min, self.u_max)
        self.state = (
            np.einsum("nij,...nj->...ni", self.A, x)
            + self.B * e[..., None]
            + self.aw * (u - v)[..., None]
        )
        return u


@dataclass(frozen=True)
class HinfDesign:
    """Result of :func:`design_hinf` for one channel.

    Attributes
    ----------
    name : str
    gamma : float
        Achieved H-infinity norm of the weighted (and, if ``shift > 0``, shifted) problem.
    plant : control.StateSpace
        Nominal plant the loop is checked on.
    K_full : control.StateSpace
        Continuous controller as synthesised (with the integrator if any).
    K : control.StateSpace
        Reduced continuous controller.
    removed_poles, removed_zeros : ndarray
        Controller modes and zeros removed by the reduction.
    reduction_error : float
        max |K - K_full| / |K_full| over ``reduction_band``.
    reduction_band : tuple of float
        rad/s.
    full_loop_certificate : float
        max over w of |L_full - L| / |1 + L| (< 1 proves the full controller's loop stable
        from the reduced one's, by the Nyquist criterion).
    crossover : float
        Gain crossover of the loop with K, rad/s.
    closed_loop_poles : ndarray
        s-plane poles of the loop (plant, K).
    dt : float or None
    K_d : tuple of ndarray or None
        Discrete (A, B, C, D) of the reduced controller (Tustin, integrator by backward Euler).
    aw : ndarray or None
        Anti-windup vector for ``K_d`` (clamps the integrator), zeros without integral action.
    discrete_closed_loop_poles : ndarray or None
        z-plane poles with the ZOH plant.
    shift : float
    integral_action : bool
    weights : HinfWeights
    """

    name: str
    gamma: float
    plant: object
    K_full: object
    K: object
    removed_poles: np.ndarray
    removed_zeros: np.ndarray
    reduction_error: float
    reduction_band: tuple
    full_loop_certificate: float
    crossover: float
    closed_loop_poles: np.ndarray
    dt: float | None
    K_d: tuple | None
    aw: np.ndarray | None
    discrete_closed_loop_poles: np.ndarray | None
    shift: float
    integral_action: bool
    weights: HinfWeights = field(repr=False)

    def controller(self, u_min=None, u_max=None) -> DiscreteLTIController:
        """A 1-channel :class:`DiscreteLTIController` running ``K_d``."""
        if self.K_d is None:
            raise ValueError(f"channel {self.name!r}: designed without dt, no discrete controller")
        return DiscreteLTIController(*self.K_d, u_min=u_min, u_max=u_max, aw=self.aw)


def _siso(name, channel, value, *, what):
    """A SISO continuous control.StateSpace from a number, tf or ss; HinfDesignError if not."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = control.tf([float(value)], [1.0])
    if not isinstance(value, control.LTI):
        raise HinfDesignError(
            f"channel {channel!r}: {name} must be a number or a python-control LTI system "
            f"({what}), got {type(value).__name__}"
        )
    if value.ninputs != 1 or value.noutputs != 1:
        raise HinfDesignError(
            f"channel {channel!r}: {name} must be SISO, got {value.noutputs}x{value.ninputs}"
        )
    if value.dt not in (0, None):
        raise HinfDesignError(
            f"channel {channel!r}: {name} must be continuous-time, got dt={value.dt}"
        )
    try:
        return control.ss(value)
    except ValueError as exc:
        raise HinfDesignError(
            f"channel {channel!r}: {name} is improper ({exc}); a realisable weight needs "
            "numerator degree <= denominator degree, e.g. multiply by 1/(s/1000 + 1)^2"
        ) from exc


def freqresp(sys, w) -> np.ndarray:
    """SISO frequency response sys(jw) at the rad/s values ``w``, batched (one LU per w).

    python-control's ``sys(1j * w)`` loops in Python; the designs here sweep 4000 points.
    """
    ss = control.ss(sys)
    w = np.asarray(w, dtype=float)
    if ss.nstates == 0:
        return np.full(w.shape, complex(ss.D.item()))
    n = ss.nstates
    M = 1j * w[:, None, None] * np.eye(n) - ss.A
    x = np.linalg.solve(M, np.broadcast_to(ss.B.astype(complex), (w.size, n, 1)))
    return (ss.C @ x)[:, 0, 0] + ss.D.item()


def _shifted(sys, a):
    return control.ss(sys.A + a * np.eye(sys.nstates), sys.B, sys.C, sys.D)


def _crossover(L, w):
    mag = np.abs(freqresp(L, w))
    above = mag >= 1.0
    idx = np.nonzero(above[:-1] & ~above[1:])[0]
    if idx.size == 0:
        return float("nan")
    i = idx[-1]
    # log-linear interpolation of |L| = 1
    lw0, lw1 = np.log(w[i]), np.log(w[i + 1])
    lm0, lm1 = np.log(mag[i]), np.log(mag[i + 1])
    return float(np.exp(lw0 + (0 - lm0) * (lw1 - lw0) / (lm1 - lm0)))


def _reduce_fast(K, bound, band):
    """Residualise the SISO controller's poles and zeros faster than ``bound`` (rad/s).

    Returns (K_r, removed poles, removed zeros). Works on the pole-zero form, because a
    realisation holding a -1e8 rad/s mode is too ill-conditioned for a modal (Schur) split or
    a balanced reduction (its Hankel singular values come out NaN). The gain of K_r is the real
    least-squares fit of K(jw) (1 - jw/p_f)/(1 - jw/z_f) over the band, which is exactly the
    DC-matched residualisation when poles and zeros are exact, and robust to the small errors
    the fast mode puts into the computed zeros.
    """
    poles = np.linalg.eigvals(K.A)
    zeros = np.asarray(control.zeros(K) if K.nstates else [], dtype=complex)
    zeros = zeros[np.isfinite(zeros)]
    fp = np.abs(poles) > bound
    fz = np.abs(zeros) > bound
    # keep the slowest of the fast poles when removing them would leave more zeros than poles
    # (an improper controller); conjugate pairs have equal moduli and are kept together
    while (zeros.size - fz.sum()) > (poles.size - fp.sum()):
        cand = np.where(fp, np.abs(poles), np.inf)
        fp &= ~np.isclose(np.abs(poles), cand.min(), rtol=1e-9)
    if not fp.any() and not fz.any():
        return K, np.array([]), np.array([])
    sp, sz = poles[~fp], zeros[~fz]
    s = 1j * np.geomspace(band[0], band[1], 25)
    target = freqresp(K, s.imag) * np.prod(1.0 - s[:, None] / poles[fp], axis=1)
    target = target / np.prod(1.0 - s[:, None] / zeros[fz], axis=1)
    base = np.prod(s[:, None] - sz, axis=1) / np.prod(s[:, None] - sp, axis=1)
    k = float(np.real(np.vdot(base, target)) / np.real(np.vdot(base, base)))
    num, den = np.poly(sz) if sz.size else np.ones(1), np.poly(sp) if sp.size else np.ones(1)
    # the roots come in conjugate pairs up to rounding: keep the real polynomials
    Kr = control.ss(control.tf(k * np.real(num), np.real(den)))
    return Kr, poles[fp], zeros[fz]


def weighted_norm(plant, K, weights: HinfWeights, w=None) -> float:
    """sup over w of the largest singular value of [W_S S; W_KS K S; W_T T] (frequency grid)."""
    w = np.logspace(-4, 5, 4000) if w is None else w
    G = freqresp(plant, w)
    Kj = freqresp(K, w)
    S = 1.0 / (1.0 + G * Kj)
    T = 1.0 - S
    W_S, W_KS, W_T = (freqresp(W, w) for W in (weights.W_S, weights.W_KS, weights.W_T))
    col = np.stack([W_S * S, W_KS * Kj * S, W_T * T])
    return float(np.max(np.sqrt(np.sum(np.abs(col) ** 2, axis=0))))


def design_hinf(
    plant,
    W_S,
    W_T,
    W_KS,
    *,
    dt: float | None = None,
    name: str = "plant",
    shift: float = 0.0,
    integral_action: bool = False,
    reduce_above: float | None = None,
    reduction_tol: float = 0.05,
) -> HinfDesign:
    """Mixed-sensitivity H-infinity controller for one SISO channel.

    Parameters
    ----------
    plant : control.LTI
        Nominal continuous SISO plant (force -> output, physical units).
    W_S, W_T, W_KS : control.LTI or float
        Weights. W_S and W_T must be proper and stable (poles left of -shift); W_KS must have a
        non-zero high-frequency gain (W_KS = 0 makes D12 rank-deficient).
    dt : float, optional
        If given, also a discrete controller (Tustin) and a check of the sampled loop.
    name : str
        Channel name used in messages.
    shift : float
        alpha >= 0, rad/s: synthesise at s + alpha (see the module docstring); closed-loop poles
        then have Re < -alpha. Required > 0 for plants with poles on the imaginary axis.
    integral_action : bool
        Put an integrator in the controller (synthesised with the plant).
    reduce_above : float, optional
        Controller poles and zeros faster than this (rad/s) are residualised. Default 1e5
        without dt, 2/dt with dt (Tustin compresses anything faster towards z = -1).
    reduction_tol : float
        Largest relative change of the controller allowed in the band that matters.

    Returns
    -------
    HinfDesign

    Raises
    ------
    HinfDesignError
        Bad weights, synthesis failure (slycot), an unstable closed loop, or a reduction that
        changes the controller by more than ``reduction_tol``; the message names ``name``.
    """
    if not isinstance(name, str):
        raise TypeError(f"name must be a str, got {name!r}")
    G = _siso("plant", name, plant, what="the nominal plant")
    shift = check_positive("shift", shift, allow_zero=True)
    dt = check_positive("dt", dt, allow_none=True)
    reduction_tol = check_positive("reduction_tol", reduction_tol)
    if reduce_above is None:
        reduce_above = 1e5 if dt is None else 2.0 / dt
    reduce_above = check_positive("reduce_above", reduce_above)
    Ws = _siso("W_S", name, W_S, what="sensitivity weight")
    Wt = _siso("W_T", name, W_T, what="complementary-sensitivity weight")
    Wks = _siso("W_KS", name, W_KS, what="control weight")
    for wname, W in (("W_S", Ws), ("W_T", Wt), ("W_KS", Wks)):
        p = np.linalg.eigvals(W.A) if W.nstates else np.array([])
        if p.size and np.max(p.real) >= -shift:
            bad = p[np.argmax(p.real)]
            where = f"Re < -shift = {-shift:g}" if shift else "the open left half-plane"
            raise HinfDesignError(
                f"channel {name!r}: {wname} has a pole at {bad:.4g}, expected every pole in "
                f"{where} (an unstable weight cannot be stabilised by the controller)"
            )
    if abs(Wks.D.item()) == 0.0:
        raise HinfDesignError(
            f"channel {name!r}: W_KS has zero high-frequency gain (D = 0); mixsyn needs D12 of "
            "full rank, give a non-zero control weight such as 1e-3"
        )
    if abs(Ws(0.0)) == 0.0:
        raise HinfDesignError(f"channel {name!r}: W_S is zero at DC; it must weight performance")
    integ = control.ss(control.tf([1.0], [1.0, 0.0]))
    Gs = control.series(G, integ) if integral_action else G
    try:
        with warnings.catch_warnings():
            # python-control's augw still calls its own deprecated connect()
            warnings.simplefilter("ignore", FutureWarning)
            K0, _cl, info = control.mixsyn(
                _shifted(Gs, shift), _shifted(Ws, shift), _shifted(Wks, shift),
                _shifted(Wt, shift),
            )  # fmt: skip
    except Exception as exc:  # slycot raises its own exception types and ValueError
        hint = ""
        if shift == 0 and np.any(np.abs(np.linalg.eigvals(Gs.A).real) < 1e-9):
            hint = " (the plant has a pole on the imaginary axis: give shift > 0)"
        raise HinfDesignError(
            f"channel {name!r}: H-infinity synthesis failed{hint}: {type(exc).__name__}: {exc}"
        ) from exc
    gamma = float(info[0])
    K0 = control.ss(K0.A - shift * np.eye(K0.nstates), K0.B, K0.C, K0.D)
    K_full = control.series(K0, integ) if integral_action else K0
    # No eigenvalue check of the full loop: with the -1e8 rad/s mode in K_full its closed-loop
    # matrix is so ill-conditioned that eig() reports unstable slow poles for loops that are
    # stable (seen on the x channel: +0.02 +/- 0.25j from eig, while the Nyquist test below
    # and a simulation show a stable loop). The full loop is certified through the reduced one.
    w = np.logspace(-4, 4, 1601)
    wc = _crossover(control.series(K_full, G), w)
    if np.isfinite(wc):
        band = (wc / 1e3, min(3.0 * wc, reduce_above / 3.0))
    else:
        band = (1e-3, reduce_above / 10.0)
    K0r, rp, rz = _reduce_fast(K0, reduce_above, band)
    wb = np.logspace(np.log10(band[0]), np.log10(band[1]), 300)
    f, fr = freqresp(K0, wb), freqresp(K0r, wb)
    red_err = float(np.max(np.abs(fr - f) / np.abs(f)))
    if red_err > reduction_tol:
        raise HinfDesignError(
            f"channel {name!r}: residualising the controller modes faster than "
            f"{reduce_above:g} rad/s changes it by {red_err:.1%} in the band "
            f"[{band[0]:.3g}, {band[1]:.3g}] rad/s (tolerance {reduction_tol:.0%}); raise "
            "reduce_above (and lower dt)"
        )
    K = control.series(K0r, integ) if integral_action else K0r
    poles = feedback_poles(G, K)
    if np.max(poles.real) >= 0:
        raise HinfDesignError(
            f"channel {name!r}: the closed loop is unstable on the nominal plant "
            f"(pole {poles[np.argmax(poles.real)]:.4g}, gamma = {gamma:.4g})"
        )
    # Nyquist certificate for the full controller: L and L_r have the same unstable open-loop
    # poles (the removed modes are stable), so if |L - L_r| < |1 + L_r| on the whole jw axis
    # the encirclements of -1 agree and the full loop is stable as well.
    wn = np.logspace(-5, np.log10(max(1e6, 10 * reduce_above)), 4000)
    Lf, Lr = (freqresp(control.series(k, G), wn) for k in (K_full, K))
    certificate = float(np.max(np.abs(Lf - Lr) / np.abs(1.0 + Lr)))
    if certificate >= 1.0:
        raise HinfDesignError(
            f"channel {name!r}: cannot certify the full controller's loop from the reduced one "
            f"(max |L - L_r|/|1 + L_r| = {certificate:.3g} >= 1)"
        )
    wc_r = _crossover(control.series(K, G), w)
    K_d = aw = dpoles = None
    if dt is not None:
        Kd0 = control.c2d(K0r, dt, "tustin")
        Ad, Bd, Cd, Dd = Kd0.A, Kd0.B, Kd0.C, Kd0.D
        m = Ad.shape[0]
        if integral_action:
            # backward-Euler integrator after K0: xI+ = xI + dt y0, u = xI+ (its last state)
            A = np.block([[Ad, np.zeros((m, 1))], [dt * Cd, np.ones((1, 1))]])
            B = np.vstack([Bd, dt * Dd])
            C = np.hstack([dt * Cd, np.ones((1, 1))])
            D = dt * Dd
            aw = np.zeros(m + 1)
            aw[-1] = 1.0
        else:
            A, B, C, D = Ad, Bd, Cd, Dd
            aw = np.zeros(m)
        K_d = (A, B, C, D)
        Gd = control.c2d(G, dt, "zoh")
        dpoles = feedback_poles(Gd, K_d)
        if np.max(np.abs(dpoles)) >= 1.0:
            raise HinfDesignError(
                f"channel {name!r}: the sampled loop at dt = {dt} s is unstable "
                f"(|z| = {np.max(np.abs(dpoles)):.4f}); lower dt or the design bandwidth"
            )
    return HinfDesign(
        name=name,
        gamma=gamma,
        plant=G,
        K_full=K_full,
        K=K,
        removed_poles=rp,
        removed_zeros=rz,
        reduction_error=red_err,
        reduction_band=band,
        full_loop_certificate=certificate,
        crossover=wc_r,
        closed_loop_poles=poles,
        dt=dt,
        K_d=K_d,
        aw=aw,
        discrete_closed_loop_poles=dpoles,
        shift=shift,
        integral_action=bool(integral_action),
        weights=HinfWeights(control.tf(Ws), control.tf(Wt), control.tf(Wks), name),
    )


# --------------------------------------------------------------------------------------------
# The four tracking channels


def tracking_weights(
    capacity: float,
    *,
    shift: float = 0.1,
    bandwidth: float = 0.7,
    peak_sensitivity: float = 2.0,
    actuator_lag: float | None = 0.2,
    w_ks: float = 0.02,
) -> HinfWeights:
    """Weights of :func:`design_tracking_hinf` for one channel (true-frequency form).

    * ``W_S = ((s/sqrt(M_s) + w_b) / (s + 1.2 alpha))^2``: second order for a 40 dB/decade
      demand on S below w_b (the sinusoids sit at 0.075-0.15 rad/s), |S| <= gamma M_s at high
      frequency, poles at -1.2 alpha (left of -alpha, as the shift requires).
    * ``W_T = 0.5 (s/w_t + 1) / (s/(100 w_t) + 1)`` with w_t = 1/T_a: T must roll off before
      the fin's force bandwidth; proper, with its pole two decades up.
    * ``W_KS = w_ks / capacity``: w_ks is the weight on the normalised command tau/capacity,
      so the four channels are weighted alike whatever their units.
    """
    capacity = check_positive("capacity", capacity)
    a = check_positive("shift", shift)
    wb = check_positive("bandwidth", bandwidth)
    ms = check_positive("peak_sensitivity", peak_sensitivity)
    lag = check_positive("actuator_lag", actuator_lag, allow_zero=True, allow_none=True)
    w_ks = check_positive("w_ks", w_ks)
    wt = 1.0 / lag if lag else 5.0
    W_S = control.tf([1.0 / np.sqrt(ms), wb], [1.0, 1.2 * a]) ** 2
    W_T = 0.5 * control.tf([1.0 / wt, 1.0], [1.0 / (100.0 * wt), 1.0])
    W_KS = control.tf([w_ks / capacity], [1.0])
    return HinfWeights(
        W_S, W_T, W_KS, "tracking", f"tracking_weights(shift={a}, bandwidth={wb}, w_ks={w_ks})"
    )


@dataclass(frozen=True)
class TrackingHinf:
    """Four channel designs [x, y, z, psi] and their discrete runner.

    Attributes
    ----------
    designs : tuple of HinfDesign
    dt : float
    """

    designs: tuple
    dt: float

    def controller(self, u_min=-CAPACITIES, u_max=CAPACITIES) -> DiscreteLTIController:
        """The 4-channel runner, limited at the capacities by default."""
        return DiscreteLTIController.stack(
            [d.K_d for d in self.designs], u_min=u_min, u_max=u_max, aw=[d.aw for d in self.designs]
        )

    @property
    def gammas(self) -> np.ndarray:
        return np.array([d.gamma for d in self.designs])


def design_tracking_hinf(
    hull: HullParams = NOMINAL_HULL,
    dt: float = 0.05,
    actuator_lag: float | None = 0.2,
    *,
    shift: float = 0.1,
    bandwidth=0.7,
    w_ks: float = 0.02,
    u0: float = 0.0,
) -> TrackingHinf:
    """H-infinity tracking controllers for [x, y, z, psi] on the position plants.

    Synthesis plant per channel: 1/(s (M s + d)) with the fin lag (from
    :func:`controllers.models.position_plant`), shifted by ``shift`` and with integral action
    (module docstring); weights :func:`tracking_weights`; controller reduced (modes above 2/dt
    residualised) and discretised with Tustin at dt.

    Parameters
    ----------
    hull, dt, actuator_lag, u0
        Nominal model and control step, as :func:`controllers.tuning.tune_tracking_pid`.
    shift : float
        alpha, rad/s: guaranteed closed-loop decay rate.
    bandwidth : float or array_like of 4
        w_b of W_S, rad/s.
    w_ks : float
        Weight on the normalised command.

    Notes
    -----
    Defaults (dt = 0.05 s, T_a = 0.2 s, shift 0.1 rad/s, w_b = 0.7 rad/s, w_ks = 0.02). Margins
    of the continuous loop with the reduced controller; tracking measured with
    :func:`controllers.tuning.simulate_tracking`, the same check as the PID (linear channels
    from rest, sway-yaw coupled, clipped at the capacities; RMS whole run / second half)::

        ch   gamma  GM    PM    w_c    max Re   |z|max   RMS (m, rad)      max     sat
        x    1.80   2.36  34.8  1.20   -0.175   0.9913   0.311 / 0.104     1.35    1.5 %
        y    2.30   2.31  32.1  1.00   -0.142   0.9929   0.246 / 0.022     0.945   5.9 %
        z    2.30   2.31  32.1  1.00   -0.142   0.9929   0.048 / 8e-5      0.206   1.0 %
        psi  5.27   2.46  29.2  0.63   -0.194   0.9903   0.0175 / 0.0018   0.066   17.9 %

    Controller order 6: mixsyn's 7 states (plant 2, lag 1, integrator 1, W_S 2, W_T 1) less
    the spurious -1e5..-1e9 rad/s mode and the W_T pole-zero pair at -500 rad/s (removed with a
    change below 1e-4 in the band), plus the integrator. No saturation and no command reversals
    beyond the reference's in the second half. The position error is comparable with the tuned
    PID's (x 0.270 / 0.105 m) with less time at the limits in the start-up transient. A larger
    w_b trades phase margin for tracking (w_b = 1: x 0.286 / 0.069 m at PM 31 deg).
    """
    check_hull(hull)
    dt = check_positive("dt", dt)
    wb = np.atleast_1d(np.asarray(bandwidth, dtype=float))
    if wb.size == 1:
        wb = np.full(4, wb[0])
    if wb.shape != (4,):
        raise ValueError(f"bandwidth must be a number or 4 numbers, got {bandwidth!r}")
    designs = []
    cache = {}
    for i, m in enumerate(channel_models(hull, u0=u0)):
        key = (m.mass, m.damping, m.capacity, wb[i])
        if key not in cache:
            W = tracking_weights(
                m.capacity, shift=shift, bandwidth=float(wb[i]), actuator_lag=actuator_lag,
                w_ks=w_ks,
            )  # fmt: skip
            cache[key] = design_hinf(
                position_plant(m, actuator_lag=actuator_lag),
                W.W_S,
                W.W_T,
                W.W_KS,
                dt=dt,
                name=m.name,
                shift=shift,
                integral_action=True,
            )
        d = cache[key]
        if d.name != m.name:
            d = HinfDesign(**{**d.__dict__, "name": m.name})
        designs.append(d)
    return TrackingHinf(tuple(designs), dt)
