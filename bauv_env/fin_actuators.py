"""The default fin actuators: the constrained fin envelope, cycle-averaged and time-resolved.

Modes ``"fins"`` (:class:`FinActuator`) and ``"fins-resolved"`` (:class:`ResolvedFinActuator`);
:mod:`bauv_env.actuators` describes their physics and docs/model.md §7.4-§7.5 derives it. Each
fin flaps at the stroke of its envelope (:mod:`bauv_env.fin_kinematics`): the heave-pitch
stroke of most mean thrust inside the stall limit, the paper's drive force and moment, the
stroke and Strouhal limits, at the present inflow speed. A channel's command scales that stroke.

One channel's target and lagged force (:func:`channel_targets`, :func:`lagged_forces`) are
written once for Python floats (one vehicle) and numpy arrays (any batch), so that the single
env and the vector env produce the same bits (see :mod:`bauv_env.elementwise`). Every function
returns new arrays and never mutates its inputs.
"""

from __future__ import annotations

import math

import numpy as np

from .actuator_base import Actuator, as_float_array, check_fin_params
from .elementwise import ARRAY, SCALAR, interp_scalar, interp_slopes
from .fin_kinematics import fin_envelope
from .params import CAPACITIES, CaudalFinParams, DorsalFinParams
from .validation import real

__all__ = ["FinActuator", "ResolvedFinActuator", "channel_targets", "lagged_forces"]

_DEFAULT_CAUDAL = CaudalFinParams()
_DEFAULT_DORSAL = DorsalFinParams()
# N: a capacity below this is treated as this, so that a fin that can make nothing gets a
# full-stroke target (and 0 N) instead of a division by zero.
_TINY_CAPACITY = 1e-12


def channel_targets(command, cap_x, cap_d, nominal, fins, inv_reverse, ops):
    """(channel capacities, amplitude targets) of the 4 channels at one inflow speed.

    ``command`` holds the 4 normalised commands, ``cap_x`` the caudal fin's capacity and
    ``cap_d`` one dorsal fin's (N, from the envelope at |u_r|), ``nominal`` the nominal
    capacities tau_nom (a command of 1 asks for these), ``fins`` = (n_fins, n_fins * lever)
    and ``inv_reverse`` 1 / reverse_thrust_ratio of the caudal fin (0: no reverse stroke;
    None: symmetric).

    Each channel's demand is the fraction d of its present capacity that the command asks for;
    the amplitude target is sqrt(|d|), signed as d, because the mean force is quadratic in the
    stroke (docs/model.md §7.4). tau_X and tau_Z are clipped to |d| <= 1. Sway and yaw come
    from the same two dorsal strokes (docs/model.md §7.2): each fin delivers the vector
    (d_Y, d_N) times its capacity, so the pair can deliver any (d_Y, d_N) in the unit disc; a
    demand outside it is scaled back onto the circle, the nearest achievable pair in these
    normalised units.
    """
    c0, c1, c2, c3 = command
    n, n_lever = fins
    cx = ops.maximum(cap_x, _TINY_CAPACITY)
    cd = ops.maximum(cap_d, _TINY_CAPACITY)
    caps = (cx, n * cd, n * cd, n_lever * cd)
    dx = c0 * nominal[0] / cx
    if inv_reverse is not None:
        dx = dx * ops.where(c0 < 0, inv_reverse, 1.0)
    dx = ops.clip(dx, -1.0, 1.0)
    dz = ops.clip(c2 * nominal[2] / caps[2], -1.0, 1.0)
    dy = c1 * nominal[1] / caps[1]
    dn = c3 * nominal[3] / caps[3]
    # 1 / max(|d|, 1): exactly 1 inside the disc (sqrt(1) = 1), so the pair is left as asked.
    shrink = 1.0 / ops.sqrt(ops.maximum(dy * dy + dn * dn, 1.0))
    dy, dn = dy * shrink, dn * shrink
    sqrt, copysign = ops.sqrt, ops.copysign
    targets = (
        copysign(sqrt(abs(dx)), dx),
        copysign(sqrt(abs(dy)), dy),
        copysign(sqrt(abs(dz)), dz),
        copysign(sqrt(abs(dn)), dn),
    )
    return caps, targets


def lagged_forces(a0, target, gain, reverse, decay_end, decay_mids, ops):
    """One channel over a control step: (new amplitude fraction, [force on each sub-step]).

    The signed amplitude fraction A follows its target with the exact first-order lag
    (``decay_end`` = exp(-dt / T_a), ``decay_mids`` exp(-t_j / T_a) at the hull sub-steps'
    midpoints); the force on a sub-step is ``gain`` A|A| at the midpoint, times ``reverse``
    (None: symmetric) where A < 0. |A| <= 1 throughout (a convex combination of values in
    [-1, 1]), so the force is within the capacity ``gain``.
    """
    gap = a0 - target
    forces = []
    for decay in decay_mids:
        a = target + gap * decay
        force = gain * (a * abs(a))
        if reverse is not None:
            force = force * ops.where(a < 0, reverse, 1.0)
        forces.append(force)
    return target + gap * decay_end, forces


class FinActuator(Actuator):
    """Fins inside their physics, cycle-averaged (mode ``"fins"``; :mod:`bauv_env.actuators`).

    State (4,): the signed amplitude fractions A of the caudal stroke, the dorsal pair's sway
    and yaw components and the heave pair's stroke (dimensionless, |A| <= 1; the pair's force
    fractions (A_Y|A_Y|, A_N|A_N|) stay in the unit disc).

    :meth:`operating_point` returns, for a command and an inflow speed, each fin's stroke
    (frequency Hz, heave amplitude m, pitch amplitude rad, heave-pitch phase rad, pivot a,
    semichord m, span m), its peak effective angle of attack (rad), peak drive force (N) and
    moment (N m), mean power (W) and the mean force it delivers (N), the mean thrust of those
    kinematics (Garrick's above the hand-over speed, the quasi-steady model's below).

    Attributes
    ----------
    caudal_envelope, dorsal_envelope : bauv_env.fin_kinematics.FinEnvelope
        The fins' best strokes against inflow speed (one dorsal fin; the heave fins are copies).
    time_constants : numpy.ndarray, shape (4,)
        Amplitude lag T_a per channel, s (amplitude_lag_cycles / f_max).
    """

    mode = "fins"
    state_size = 4

    def __init__(
        self,
        *,
        caudal: CaudalFinParams = _DEFAULT_CAUDAL,
        dorsal: DorsalFinParams = _DEFAULT_DORSAL,
        rho: float = 1025.0,
        capacities=CAPACITIES,
        dt: float,
        substeps: int,
    ):
        super().__init__(capacities=capacities, dt=dt, substeps=substeps)
        check_fin_params(caudal, dorsal)
        if dorsal.n_fins % 2:
            raise ValueError(
                f"DorsalFinParams.n_fins = {dorsal.n_fins}: the joint sway-yaw allocation of "
                "mode 'fins' needs as many fins to port as to starboard (an even number)"
            )
        self.caudal, self.dorsal = caudal, dorsal
        self.rho = real("rho", rho, positive=True)  # kg/m^3
        self.caudal_envelope = fin_envelope(caudal, self.rho)
        self.dorsal_envelope = fin_envelope(dorsal, self.rho)
        fins = (caudal, dorsal, dorsal, dorsal)
        self.time_constants = np.array([f.amplitude_time_constant for f in fins])
        n = float(dorsal.n_fins)
        self._fins = (n, n * dorsal.yaw_lever_arm)
        rev = caudal.reverse_thrust_ratio
        self._reverse = None if rev == 1.0 else rev
        self._inv_reverse = None if rev == 1.0 else (1.0 / rev if rev > 0 else 0.0)
        self._tables = []
        for env in (self.caudal_envelope, self.dorsal_envelope):
            xp, fp = env.speed.tolist(), env.thrust.tolist()
            self._tables.append((env.speed, env.thrust, (xp, fp, interp_slopes(xp, fp))))
        h = self.dt / self.substeps
        t_mid = (np.arange(self.substeps) + 0.5) * h
        self._decay_mid = np.exp(-np.outer(t_mid, 1.0 / self.time_constants))  # (S, 4)
        self._decay_end = np.exp(-self.dt / self.time_constants)
        # Per channel, as Python floats, for one vehicle: (decay_end, decay_mid's).
        self._decays = tuple(
            (end, tuple(mid))
            for end, mid in zip(self._decay_end.tolist(), self._decay_mid.T.tolist(), strict=True)
        )
        self.time_constants.setflags(write=False)

    # -- speed dependence

    def fin_capacities(self, inflow_speed):
        """(caudal, one dorsal fin) mean thrust capacity, N, at |inflow_speed| (arrays)."""
        u = np.abs(as_float_array(inflow_speed, "inflow_speed"))
        (gx, tx, _), (gd, td, _) = self._tables
        return np.interp(u, gx, tx), np.interp(u, gd, td)

    def capacity(self, inflow_speed) -> np.ndarray:
        """Each channel's capacity alone, (..., 4) (N, N, N, N m); reverse tau_X is this times
        ``reverse_thrust_ratio``, and sway and yaw share the dorsal strokes: the pair delivers
        (tau_Y / cap_Y)^2 + (tau_N / cap_N)^2 <= 1."""
        cx, cd = self.fin_capacities(inflow_speed)
        n, n_lever = self._fins
        return np.stack([cx, n * cd, n * cd, n_lever * cd], axis=-1)

    # -- the step

    def _channels_array(self, s, c, u):
        (gx, tx, _), (gd, td, _) = self._tables
        au = np.abs(u)
        cap_x, cap_d = np.interp(au, gx, tx), np.interp(au, gd, td)
        command = (c[..., 0], c[..., 1], c[..., 2], c[..., 3])
        caps, targets = channel_targets(
            command, cap_x, cap_d, self._cap, self._fins, self._inv_reverse, ARRAY
        )
        return caps, targets

    def _advance(self, s, c, u, batch):
        caps, targets = self._channels_array(s, c, u)
        new, forces = [], []
        for i in range(4):
            a, f = lagged_forces(
                s[..., i],
                targets[i],
                caps[i],
                self._reverse if i == 0 else None,
                self._decay_end[i],
                self._decay_mid[:, i],
                ARRAY,
            )
            new.append(a)
            forces.append(np.stack(np.broadcast_arrays(*f), axis=-1))  # (..., S)
        new = np.stack(np.broadcast_arrays(*new), axis=-1)
        tau_sub = np.stack(np.broadcast_arrays(*forces), axis=-1)  # (..., S, 4)
        if new.shape != batch + (4,):
            new = np.broadcast_to(new, batch + (4,)).copy()
        if tau_sub.shape != batch + (self.substeps, 4):
            tau_sub = np.broadcast_to(tau_sub, batch + (self.substeps, 4)).copy()
        return new, tau_sub

    def step_components(self, state, command, inflow_speed):
        # The same kernels on floats (measured several times cheaper than step() for one
        # vehicle); the array path goes through the same operations: the same bits.
        speed = abs(inflow_speed)
        cap_x = interp_scalar(speed, *self._tables[0][2])
        cap_d = interp_scalar(speed, *self._tables[1][2])
        (kx, ky, kz, kn), (tx, ty, tz, tn) = channel_targets(
            command, cap_x, cap_d, self._cap, self._fins, self._inv_reverse, SCALAR
        )
        (ex, mx), (ey, my), (ez, mz), (en, mn) = self._decays
        ax, fx = lagged_forces(state[0], tx, kx, self._reverse, ex, mx, SCALAR)
        ay, fy = lagged_forces(state[1], ty, ky, None, ey, my, SCALAR)
        az, fz = lagged_forces(state[2], tz, kz, None, ez, mz, SCALAR)
        an, fn = lagged_forces(state[3], tn, kn, None, en, mn, SCALAR)
        return [ax, ay, az, an], list(zip(fx, fy, fz, fn, strict=True))

    # -- inspection

    def operating_point(self, command, inflow_speed: float) -> dict:
        """Each fin's stroke and loads once the amplitudes have settled on ``command``.

        ``command`` is a normalised command (4,) and ``inflow_speed`` the relative surge speed
        u_r (m/s, |u_r| is used). Returns {"caudal", "dorsal_port", "dorsal_starboard",
        "heave_port", "heave_starboard"}: dicts of floats with ``frequency`` (Hz), ``heave``
        (m), ``pitch`` (rad), ``phase`` (rad, pitch's first harmonic relative to the heave),
        ``pivot`` (Theodorsen's a), ``semichord`` and ``span`` (m), ``aoa`` (peak effective
        angle of attack, rad), ``drive_force`` (N) and ``drive_moment`` (N m) peaks,
        ``power`` (mean W), ``thrust`` (the mean thrust of these kinematics, N), ``force``
        (the mean force the actuator delivers through this fin, N: ``thrust``, within the
        table's interpolation), ``direction`` (rad: 0 along its channel's positive axis,
        the dorsal fins turned towards surge by the yaw share) and ``regime`` ("garrick" or
        "quasi-steady"); plus "tau": the delivered [tau_X, tau_Y, tau_Z, tau_N].
        """
        from .fin_operating_point import operating_point

        return operating_point(self, command, inflow_speed)


class ResolvedFinActuator(FinActuator):
    """The envelope's strokes through the flapping cycle (mode ``"fins-resolved"``).

    The same amplitudes as ``"fins"``; the force on each hull sub-step is the mean over that
    sub-step of the stroke's instantaneous thrust T(t) = A|A| cap(U) [1 + Re sum_n w_n(U)
    exp(i n phi(t))], w_n = c_n / c_0 the envelope's waveform (FinEnvelope.harmonics: Garrick's
    mean and 2nd harmonic above the hand-over speed, the quasi-steady stroke's first harmonics
    below), phi advancing at the stroke's frequency: f(U) in the Garrick regime, f(U) |A| below
    the hand-over, where the command scales the frequency (exact in still water). Cycle means
    equal ``"fins"``; the waveform is the full steady stroke's (below the hand-over a partial
    stroke's shape differs somewhat; the wake's transients after a change of amplitude are not
    resolved; ``"fins-linear-resolved"`` resolves them for pure heave).

    State (7,): the 4 amplitude fractions (as ``"fins"``) and the flapping phases (rad, in
    [0, 2 pi)) of the caudal fin, the dorsal pair and the heave pair.
    """

    mode = "fins-resolved"
    state_size = 7
    # One vehicle goes through the array code.
    step_components = Actuator.step_components

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._waves = []
        for env in (self.caudal_envelope, self.dorsal_envelope):
            w = env.harmonics[:, 1:] / np.where(env.thrust > 0, env.thrust, np.inf)[:, None]
            self._waves.append((env.speed, env.frequency, w.real.T.copy(), w.imag.T.copy()))
        self._orders = np.arange(1, self.caudal_envelope.harmonics.shape[1])

    def _wave(self, which, speed):
        """(omega rad/s, w_n complex (..., K)) of fin type ``which`` at |u_r| = ``speed``."""
        grid, freq, wr, wi = self._waves[which]
        omega = 2.0 * math.pi * np.interp(speed, grid, freq)
        w = np.stack(
            [
                np.interp(speed, grid, r) + 1j * np.interp(speed, grid, i)
                for r, i in zip(wr, wi, strict=True)
            ],
            axis=-1,
        )
        return omega, w

    def _advance(self, s, c, u, batch):
        amps, tau_mean = FinActuator._advance(self, s[..., :4], c, u, batch)
        au = np.abs(np.broadcast_to(u, batch))
        h = self.dt / self.substeps
        new = np.empty(batch + (self.state_size,))
        new[..., :4] = amps
        tau = tau_mean.copy()
        # Each fin's amplitude fraction over the step (the mean of its start and end): caudal,
        # one dorsal fin ((A_Y^4 + A_N^4)^(1/4), the magnitude of its vectored stroke), heave.
        a0, a1 = np.abs(s[..., :4]), np.abs(amps)
        fins = [0.5 * (a0[..., 0] + a1[..., 0]), None, 0.5 * (a0[..., 2] + a1[..., 2])]
        # Products and sqrt only: correctly rounded on numpy scalars and arrays alike (pow is
        # not), so one vehicle and a batch give the same bits.
        y0, n0, y1, n1 = (a[..., k] * a[..., k] for a in (a0, a1) for k in (1, 3))
        fins[1] = 0.5 * (np.sqrt(np.sqrt(y0 * y0 + n0 * n0)) + np.sqrt(np.sqrt(y1 * y1 + n1 * n1)))
        # Channel -> fin group: caudal 0; sway and yaw the dorsal pair 1; heave the pair 2.
        for group, which, channels in ((0, 0, (0,)), (1, 1, (1, 3)), (2, 1, (2,))):
            omega, w = self._wave(which, au)
            # Below the hand-over the command scales the stroke's frequency (operating_point):
            # f = f(U) |A|, exact in still water, where the thrust goes as f^2.
            env = self.caudal_envelope if which == 0 else self.dorsal_envelope
            omega = np.where(au < env.handover, omega * fins[group], omega)
            phi0 = np.broadcast_to(s[..., 4 + group], batch)
            delta = omega * h  # phase swept per sub-step
            k = self._orders
            with np.errstate(invalid="ignore", divide="ignore"):
                # mean of exp(i k phi) over a sub-step: exp(i k phi_start) (e^{ik delta} - 1)
                # / (i k delta), -> exp(i k phi_start) as delta -> 0.
                kd = k * delta[..., None]
                avg = np.where(kd > 0, (np.exp(1j * kd) - 1.0) / (1j * kd), 1.0)
            for j in range(self.substeps):
                start = phi0 + j * delta
                ripple = np.real(np.sum(w * avg * np.exp(1j * k * start[..., None]), axis=-1))
                for ch in channels:
                    tau[..., j, ch] = tau_mean[..., j, ch] * (1.0 + ripple)
            new[..., 4 + group] = np.mod(phi0 + omega * self.dt, 2.0 * math.pi)
        return new, tau
