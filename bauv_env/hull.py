"""4-DOF hull dynamics of the BAUV in relative velocity, NED kinematics, and RK4.

State (all arrays batched over any leading shape):

* ``eta = [x, y, z, psi]``: NED position (m, z down) and heading (rad).
* ``nu_r = [u_r, v_r, w_r, r]``: body-frame velocity relative to the water (m/s) and yaw rate.

Equation of motion (docs/model.md §3.1; Fossen 2021, eq. 8.1 in relative velocity)::

    M nu_r' + C_RB(nu_r) nu_r [+ C_A(nu_r) nu_r] + D(nu_r) nu_r = tau
    eta' = R(psi) nu_r + [V_c cos(beta_c), V_c sin(beta_c), 0, 0]

Integrating nu_r rather than the ground velocity is exact for an irrotational current constant in
NED (Fossen 2021, Property 8.1, with C_RB in its velocity-independent form). For a slowly varying
current it is also what a neutrally buoyant body does: the Froude-Krylov and added-mass forces of
an accelerating stream accelerate the body with the water, so nu_r feels only tau
(docs/model.md §3.1).

``munk=True`` adds the added-mass Coriolis C_A (the Munk moment, destabilising: docs/model.md §3.3);
``linear=True`` is the paper's decoupled linear model about a cruise speed, stepped by exact ZOH.
The same equations solved for the force (inverse dynamics) are :mod:`bauv_env.inverse_dynamics`.
Every function returns new arrays and never mutates its inputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from .elementwise import ARRAY, SCALAR
from .params import HullParams, mass_matrix
from .validation import real

__all__ = ["HullModel", "LinearHull", "hull_coefficients", "make_rhs"]


def hull_coefficients(params: HullParams, munk: bool = False, surge_quadratic: bool = True):
    """The 16 constants of the equations of motion of one hull, as Python floats.

    M is block diagonal: surge, heave, and the sway-yaw 2x2 block (docs/model.md §3.2).
    Python floats: numpy scalars would turn the whole one-vehicle step into numpy scalar
    arithmetic, several times slower (with the same bits). :func:`make_rhs` takes them, or
    the same 16 as arrays of shape (N,), one entry per vehicle (:mod:`bauv_env.plant`).
    """
    p = params
    Mi = np.linalg.inv(mass_matrix(p))
    coefficients = (
        Mi[0, 0],
        Mi[1, 1],
        Mi[1, 3],
        Mi[3, 1],
        Mi[3, 3],
        Mi[2, 2],
        p.m,
        p.m * p.x_g,
        -p.X_u,
        -p.X_uu if surge_quadratic else 0.0,
        -p.Y_v,
        -p.Z_w,
        -p.N_r,
        p.Y_vdot if munk else 0.0,
        -p.X_udot if munk else 0.0,
        (p.X_udot - p.Y_vdot) if munk else 0.0,
    )
    return tuple(float(c) for c in coefficients)


def make_rhs(coefficients, munk: bool):
    """The equations of motion as one function with its constants bound in a closure.

    ``coefficients`` are :func:`hull_coefficients`' 16 values: floats (one hull) or arrays of
    shape (N,) (N hulls, one parameter set each; an array's entries may be updated in place).
    ``rhs(psi, u, v, w, r, X, Y, Z, N, cx, cy, cz, cos, sin)`` returns
    (x', y', z', psi', u', v', w', r'); positions do not enter. Arguments may be floats
    (with ``math.cos``/``math.sin``) or equally shaped arrays (with numpy's).
    """
    (mi_u, mi_vv, mi_vr, mi_rv, mi_rr, mi_w, m, mxg, du, duu, dv, dw, dr, ca_x, ca_y, ca_n) = (
        coefficients
    )

    def rhs(psi, u, v, w, r, X, Y, Z, N, cx, cy, cz, cos, sin):
        c, sn = cos(psi), sin(psi)
        mr, mxgr = m * r, mxg * r  # each used twice: (m r) v is m * r * v, the same bits
        # tau - C_RB(nu_r) nu_r - D(nu_r) nu_r [- C_A(nu_r) nu_r], docs/model.md §3.1
        fx = X + mr * v + mxgr * r - (du + duu * abs(u)) * u
        fy = Y - mr * u - dv * v
        fz = Z - dw * w
        fn = N - mxgr * u - dr * r
        if munk:  # a branch, not a zero coefficient: 9 fewer operations per call
            fx = fx - ca_x * v * r
            fy = fy - ca_y * u * r
            fn = fn - ca_n * u * v
        return (
            c * u - sn * v + cx,
            sn * u + c * v + cy,
            w + cz,
            r,
            mi_u * fx,
            mi_vv * fy + mi_vr * fn,
            mi_w * fz,
            mi_rv * fy + mi_rr * fn,
        )

    return rhs


@dataclass(frozen=True)
class HullModel:
    """The nonlinear hull: parameters, flags and the precomputed inverse mass matrix.

    The equations are written once, component by component (:meth:`derivative`), so that the
    same code steps one vehicle on Python floats (fast: no array overhead in ``env.step``) and
    N vehicles on numpy arrays (the vector env), through :mod:`bauv_env.elementwise`: both give
    the same IEEE operations, hence the same numbers.
    """

    params: HullParams = HullParams()
    munk: bool = False  # docs/model.md §3.3: off by default (unstabilisable with tau_N <= 1 N m)
    surge_quadratic: bool = True  # docs/model.md §3.4: the calibrated X_u|u|

    @cached_property
    def M_inv(self) -> np.ndarray:
        return np.linalg.inv(mass_matrix(self.params))

    @cached_property
    def _coefficients(self) -> tuple[float, ...]:
        return hull_coefficients(self.params, self.munk, self.surge_quadratic)

    def __getstate__(self):
        # The cached equations are a closure, which the standard pickle cannot store: drop
        # them, and they are rebuilt from the parameters at first use (the same constants, so
        # the same bits). The other cached values are plain arrays and floats.
        return {k: v for k, v in self.__dict__.items() if k != "rhs"}

    @cached_property
    def rhs(self):
        """The equations of motion as one function with its constants bound in a closure
        (:func:`make_rhs` of this hull's coefficients)."""
        return make_rhs(self._coefficients, self.munk)

    def derivative(self, s, tau, current, ops=SCALAR):
        """(eta', nu_r') for s = (x, y, z, psi, u, v, w, r), tau = (X, Y, Z, N), current = NED.

        Components may be floats (``ops=SCALAR``) or equally shaped arrays (``ops=ARRAY``);
        returns an 8-tuple.
        """
        return self.rhs(*s[3:8], *tau, *current, ops.cos, ops.sin)

    def acceleration(self, nu_r: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """nu_r' = M^-1 (tau - C(nu_r) nu_r - D(nu_r) nu_r), batched over leading axes."""
        nu_r = np.asarray(nu_r, float)
        tau = np.asarray(tau, float)
        zero = np.zeros(nu_r.shape[:-1])
        s = (zero, zero, zero, zero, *np.moveaxis(nu_r, -1, 0))
        d = self.derivative(s, tuple(np.moveaxis(tau, -1, 0)), (zero, zero, zero), ops=ARRAY)
        return np.stack(d[4:], axis=-1)

    def step(self, s, tau_sub, current, h, ops=SCALAR):
        """Advance the 8-component state s over ``len(tau_sub)`` RK4 sub-steps of length h.

        ``tau_sub`` is a sequence of 4-component forces, each held during one sub-step (the
        actuator's output); the current (3 components, NED, m/s) is held for the whole control
        step. Components are floats (``ops=SCALAR``) or equally shaped arrays (``ops=ARRAY``).
        Classical RK4, written out because this runs at every env step (a loop over the 8
        components costs more than the arithmetic): the positions do not enter the right-hand
        side, so only their final update is formed. Returns a list.
        """
        rhs, cos, sin = self.rhs, ops.cos, ops.sin
        cx, cy, cz = current
        x, y, z, psi, u, v, w, r = s
        hh, h6 = 0.5 * h, h / 6.0
        for X, Y, Z, N in tau_sub:
            x1, y1, z1, p1, u1, v1, w1, r1 = rhs(psi, u, v, w, r, X, Y, Z, N, cx, cy, cz, cos, sin)
            x2, y2, z2, p2, u2, v2, w2, r2 = rhs(
                psi + hh * p1,
                u + hh * u1,
                v + hh * v1,
                w + hh * w1,
                r + hh * r1,
                X,
                Y,
                Z,
                N,
                cx,
                cy,
                cz,
                cos,
                sin,
            )
            x3, y3, z3, p3, u3, v3, w3, r3 = rhs(
                psi + hh * p2,
                u + hh * u2,
                v + hh * v2,
                w + hh * w2,
                r + hh * r2,
                X,
                Y,
                Z,
                N,
                cx,
                cy,
                cz,
                cos,
                sin,
            )
            x4, y4, z4, p4, u4, v4, w4, r4 = rhs(
                psi + h * p3,
                u + h * u3,
                v + h * v3,
                w + h * w3,
                r + h * r3,
                X,
                Y,
                Z,
                N,
                cx,
                cy,
                cz,
                cos,
                sin,
            )
            x = x + h6 * (x1 + 2.0 * x2 + 2.0 * x3 + x4)
            y = y + h6 * (y1 + 2.0 * y2 + 2.0 * y3 + y4)
            z = z + h6 * (z1 + 2.0 * z2 + 2.0 * z3 + z4)
            psi = psi + h6 * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            u = u + h6 * (u1 + 2.0 * u2 + 2.0 * u3 + u4)
            v = v + h6 * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            w = w + h6 * (w1 + 2.0 * w2 + 2.0 * w3 + w4)
            r = r + h6 * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
        return [x, y, z, psi, u, v, w, r]


@dataclass(frozen=True)
class LinearHull:
    """The paper's decoupled linear model about cruise speed u0, stepped by exact ZOH.

    Surge (m - X_udot) u' - X_u u = tau_X (paper eq. 28, no quadratic drag); sway-yaw
    M_vr [v' r'] + N(u0) [v r] = [tau_Y tau_N] (paper eq. 32 with damping, docs/model.md §3.7);
    heave (m - Z_wdot) w' - Z_w w = tau_Z; kinematics linearised at psi = 0
    (x' = u + V_cx, y' = v + V_cy, z' = w, psi' = r). The 8-state LTI system
    s = [eta, nu_r] is discretised exactly for a force and current held over dt.
    """

    params: HullParams = HullParams()
    u0: float = 2.57  # m/s, cruise speed of the linearisation (paper §2.4.2)
    dt: float = 0.05  # s

    def __post_init__(self):
        object.__setattr__(self, "u0", real("LinearHull.u0", self.u0))
        object.__setattr__(self, "dt", real("LinearHull.dt", self.dt, positive=True))

    @cached_property
    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A 8x8, B_tau 8x4, B_current 8x3) of s' = A s + B_tau tau + B_c v_c."""
        p = self.params
        M = mass_matrix(p)
        N = np.zeros((4, 4))
        N[0, 0] = -p.X_u
        N[1, 1] = -p.Y_v
        N[1, 3] = p.m * self.u0  # linearised C_RB: m u0 r in sway
        N[2, 2] = -p.Z_w
        N[3, 3] = p.m * p.x_g * self.u0 - p.N_r  # m x_g u0 r - N_r r in yaw
        M_inv = np.linalg.inv(M)
        A = np.zeros((8, 8))
        A[:4, 4:] = np.eye(4)
        A[4:, 4:] = -M_inv @ N
        B_tau = np.zeros((8, 4))
        B_tau[4:, :] = M_inv
        B_c = np.zeros((8, 3))
        B_c[:3, :] = np.eye(3)
        return A, B_tau, B_c

    @cached_property
    def discrete(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ad 8x8, Bd 8x7) by the matrix exponential of the augmented system (exact ZOH)."""
        A, B_tau, B_c = self.continuous
        B = np.concatenate([B_tau, B_c], axis=1)
        n, m = B.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = A
        aug[:n, n:] = B
        E = scipy.linalg.expm(aug * self.dt)
        return E[:n, :n], E[:n, n:]

    def step(self, eta, nu_r, tau, current_ned):
        """One exact ZOH step of length dt with tau (..., 4) and current (..., 3) held."""
        Ad, Bd = self.discrete
        s = np.concatenate([eta, nu_r], axis=-1)
        w = np.concatenate([tau, current_ned], axis=-1)
        s_next = s @ Ad.T + w @ Bd.T
        return s_next[..., :4], s_next[..., 4:]
