"""4-DOF hull dynamics of the BAUV in relative velocity, NED kinematics, and RK4.

State (all arrays batched over any leading shape):

* ``eta = [x, y, z, psi]``: NED position (m, z down) and heading (rad).
* ``nu_r = [u_r, v_r, w_r, r]``: body-frame velocity relative to the water (m/s) and yaw rate.

Equation of motion (MODEL A, B §5; Fossen 2021, eq. 8.1 in relative velocity)::

    M nu_r' + C_RB(nu_r) nu_r [+ C_A(nu_r) nu_r] + D(nu_r) nu_r = tau
    eta' = R(psi) nu_r + [V_c cos(beta_c), V_c sin(beta_c), 0, 0]

Integrating nu_r rather than the ground velocity is exact for an irrotational current constant in
NED (Fossen 2021, Property 8.1, with C_RB in its velocity-independent form). For a slowly varying
current it is also what a neutrally buoyant body does: the Froude-Krylov and added-mass forces of
an accelerating stream accelerate the body with the water, so nu_r feels only tau (MODEL B §1.6).

``munk=True`` adds the added-mass Coriolis C_A (the Munk moment, destabilising: MODEL B §1.3);
``linear=True`` is the paper's decoupled linear model about a cruise speed, stepped by exact ZOH.
Every function returns new arrays and never mutates its inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from .params import HullParams, mass_matrix

__all__ = [
    "HullModel",
    "LinearHull",
    "hull_acceleration",
    "rk4",
    "kinetic_energy",
]


def kinetic_energy(hull: HullParams, nu_r: np.ndarray) -> np.ndarray:
    """E = 1/2 nu_r^T M nu_r (J), the storage function of the passivity test."""
    M = mass_matrix(hull)
    return 0.5 * np.einsum("...i,ij,...j->...", nu_r, M, nu_r)


@dataclass(frozen=True)
class HullModel:
    """The nonlinear hull: parameters, flags and the precomputed inverse mass matrix.

    The equations are written once, component by component (:meth:`derivative`), so that the
    same code steps one vehicle on Python floats (fast: no array overhead in ``env.step``) and
    N vehicles on numpy arrays (the vector env); ``trig`` is :mod:`math` or :mod:`numpy`.
    Both give the same IEEE operations, hence the same numbers.
    """

    params: HullParams = HullParams()
    munk: bool = False  # MODEL B §1.3: off by default (unstabilisable with tau_N <= 1 N m)
    surge_quadratic: bool = True  # MODEL B §1.2: the calibrated X_u|u|

    @cached_property
    def M_inv(self) -> np.ndarray:
        return np.linalg.inv(mass_matrix(self.params))

    @cached_property
    def _coefficients(self) -> tuple[float, ...]:
        p = self.params
        Mi = self.M_inv
        # M is block diagonal: surge, heave, and the sway-yaw 2x2 block (MODEL B §1.3).
        return (
            Mi[0, 0],
            Mi[1, 1],
            Mi[1, 3],
            Mi[3, 1],
            Mi[3, 3],
            Mi[2, 2],
            p.m,
            p.m * p.x_g,
            -p.X_u,
            -p.X_uu if self.surge_quadratic else 0.0,
            -p.Y_v,
            -p.Z_w,
            -p.N_r,
            p.Y_vdot if self.munk else 0.0,
            -p.X_udot if self.munk else 0.0,
            (p.X_udot - p.Y_vdot) if self.munk else 0.0,
        )

    @cached_property
    def rhs(self):
        """The equations of motion as one function with its constants bound in a closure.

        ``rhs(psi, u, v, w, r, X, Y, Z, N, cx, cy, cz, cos, sin)`` returns
        (x', y', z', psi', u', v', w', r'); positions do not enter. Arguments may be floats
        (with ``math.cos``/``math.sin``) or equally shaped arrays (with numpy's).
        """
        (mi_u, mi_vv, mi_vr, mi_rv, mi_rr, mi_w, m, mxg, du, duu, dv, dw, dr, ca_x, ca_y, ca_n) = (
            self._coefficients
        )

        def rhs(psi, u, v, w, r, X, Y, Z, N, cx, cy, cz, cos, sin):
            c, sn = cos(psi), sin(psi)
            # tau - C_RB(nu_r) nu_r - D(nu_r) nu_r [- C_A(nu_r) nu_r], MODEL B §5
            fx = X + m * r * v + mxg * r * r - (du + duu * abs(u)) * u - ca_x * v * r
            fy = Y - m * r * u - dv * v - ca_y * u * r
            fz = Z - dw * w
            fn = N - mxg * r * u - dr * r - ca_n * u * v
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

    def derivative(self, s, tau, current, trig=math):
        """(eta', nu_r') for s = (x, y, z, psi, u, v, w, r), tau = (X, Y, Z, N), current = NED.

        Components may be floats or equally shaped arrays; returns an 8-tuple.
        """
        return self.rhs(*s[3:8], *tau, *current, trig.cos, trig.sin)

    def acceleration(self, nu_r: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """nu_r' = M^-1 (tau - C(nu_r) nu_r - D(nu_r) nu_r), batched over leading axes."""
        nu_r = np.asarray(nu_r, float)
        tau = np.asarray(tau, float)
        zero = np.zeros(nu_r.shape[:-1])
        s = (zero, zero, zero, zero, *np.moveaxis(nu_r, -1, 0))
        d = self.derivative(s, tuple(np.moveaxis(tau, -1, 0)), (zero, zero, zero), trig=np)
        return np.stack(d[4:], axis=-1)

    def step(self, s, tau_sub, current, h, trig=math):
        """Advance the 8-component state s over ``len(tau_sub)`` RK4 sub-steps of length h.

        ``tau_sub`` is a sequence of 4-component forces, each held during one sub-step (the
        actuator's output); the current (3 components, NED, m/s) is held for the whole control
        step. Classical RK4, written out because this runs at every env step: the positions do
        not enter the right-hand side, so only their final update is formed. Returns a list.
        """
        rhs, cos, sin = self.rhs, trig.cos, trig.sin
        cx, cy, cz = current
        x, y, z, psi, u, v, w, r = s
        hh, h6 = 0.5 * h, h / 6.0
        for X, Y, Z, N in tau_sub:
            k1 = rhs(psi, u, v, w, r, X, Y, Z, N, cx, cy, cz, cos, sin)
            k2 = rhs(
                psi + hh * k1[3],
                u + hh * k1[4],
                v + hh * k1[5],
                w + hh * k1[6],
                r + hh * k1[7],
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
            k3 = rhs(
                psi + hh * k2[3],
                u + hh * k2[4],
                v + hh * k2[5],
                w + hh * k2[6],
                r + hh * k2[7],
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
            k4 = rhs(
                psi + h * k3[3],
                u + h * k3[4],
                v + h * k3[5],
                w + h * k3[6],
                r + h * k3[7],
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
            x, y, z, psi, u, v, w, r = (
                xi + h6 * (a + 2.0 * b + 2.0 * c + d)
                for xi, a, b, c, d in zip((x, y, z, psi, u, v, w, r), k1, k2, k3, k4, strict=True)
            )
        return [x, y, z, psi, u, v, w, r]

    def step_arrays(self, eta, nu_r, tau_sub, current_ned, h):
        """Array form of :meth:`step`: eta, nu_r (..., 4), tau_sub (..., n_sub, 4), current
        (..., 3). Returns new (eta, nu_r)."""
        s = (
            *np.moveaxis(np.asarray(eta, float), -1, 0),
            *np.moveaxis(np.asarray(nu_r, float), -1, 0),
        )
        tau_sub = np.asarray(tau_sub, float)
        taus = [tuple(np.moveaxis(tau_sub[..., k, :], -1, 0)) for k in range(tau_sub.shape[-2])]
        current = tuple(np.moveaxis(np.asarray(current_ned, float), -1, 0))
        s = self.step(s, taus, current, h, trig=np)
        return np.stack(s[:4], axis=-1), np.stack(s[4:], axis=-1)


def hull_acceleration(hull: HullParams, nu_r, tau, *, munk=False, surge_quadratic=True):
    """Functional form of :meth:`HullModel.acceleration`."""
    return HullModel(hull, munk=munk, surge_quadratic=surge_quadratic).acceleration(nu_r, tau)


def rk4(f, x, h: float):
    """One classical fourth-order Runge-Kutta step of x' = f(x).

    ``x`` is a sequence of components (floats or arrays) and ``f`` returns a sequence of the
    same length; a new list is returned, nothing is mutated. (Lists of components rather than
    one array: for a single vehicle this is several times cheaper than numpy on 8 numbers.)
    """
    k1 = f(x)
    hh = 0.5 * h
    k2 = f([xi + hh * ki for xi, ki in zip(x, k1, strict=True)])
    k3 = f([xi + hh * ki for xi, ki in zip(x, k2, strict=True)])
    k4 = f([xi + h * ki for xi, ki in zip(x, k3, strict=True)])
    h6 = h / 6.0
    return [
        xi + h6 * (a + 2.0 * b + 2.0 * c + d)
        for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)
    ]


@dataclass(frozen=True)
class LinearHull:
    """The paper's decoupled linear model about cruise speed u0, stepped by exact ZOH.

    Surge (m - X_udot) u' - X_u u = tau_X (paper eq. 28, no quadratic drag); sway-yaw
    M_vr [v' r'] + N(u0) [v r] = [tau_Y tau_N] (paper eq. 32 with damping, MODEL B §1.3);
    heave (m - Z_wdot) w' - Z_w w = tau_Z; kinematics linearised at psi = 0
    (x' = u + V_cx, y' = v + V_cy, z' = w, psi' = r). The 8-state LTI system
    s = [eta, nu_r] is discretised exactly for a force and current held over dt.
    """

    params: HullParams = HullParams()
    u0: float = 2.57  # m/s, cruise speed of the linearisation (paper §2.4.2)
    dt: float = 0.05  # s

    def __post_init__(self):
        if not np.isfinite(self.u0):
            raise ValueError(f"LinearHull.u0 must be finite, got {self.u0!r}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"LinearHull.dt must be > 0, got {self.dt!r}")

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
