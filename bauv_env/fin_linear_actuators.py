"""The linear (pure-heave) fin actuators, kept for comparison: modes ``"fins-linear"`` and
``"fins-linear-resolved"``.

These were the default fins before the constrained envelope (docs/model.md §7.7 says what they
allow that the theory and the paper's actuators do not): :class:`LinearFinActuator` is the
cycle-averaged fin of docs/model.md §7.6 and :class:`LinearResolvedFinActuator` integrates the
pure-heave foils through the flapping cycle; :mod:`bauv_env.actuators` describes both modes.
One channel's amplitude dynamics and force (:func:`speed_limits`, :func:`amplitude_target`,
:func:`fin_channel`) are written once for Python floats (one vehicle) and numpy arrays (any
batch), so the single env and the vector env produce the same bits (see
:mod:`bauv_env.elementwise`).

Every function returns new arrays and never mutates its inputs.
"""

from __future__ import annotations

import math

import numpy as np

from .actuator_base import Actuator, as_float_array, check_fin_params
from .elementwise import ARRAY, SCALAR, interp_scalar, interp_slopes
from .fins import pure_heave_gain
from .params import CAPACITIES, CaudalFinParams, DorsalFinParams
from .theodorsen import FIT_DENOMINATOR, filter_output, integrate_filter, theodorsen
from .validation import real

__all__ = [
    "NOMINAL_INFLOW",
    "MAX_INFLOW",
    "LinearFinActuator",
    "LinearResolvedFinActuator",
    "speed_limits",
    "amplitude_target",
    "fin_channel",
]

# m/s, the paper's cruise speed at tau_X = 100 N (§2.4.1): the condition at which the fins make
# exactly their nominal capacities (docs/model.md §6.5: "100 N needs h0 = 0.0720 m").
NOMINAL_INFLOW = 2.57
# m/s, upper end of the fin tables; faster inflow is treated as this speed (bauv_env.actuators).
MAX_INFLOW = 25.0

_DEFAULT_CAUDAL = CaudalFinParams()
_DEFAULT_DORSAL = DorsalFinParams()
# Fit poles in s_bar: the fastest sets the RK4 step bound of "fins-linear-resolved".
_FIT_FASTEST_POLE = float(np.max(np.abs(np.roots(FIT_DENOMINATOR))))


# ----------------------------------------------------------------------------- fin kernels

# One channel's amplitude dynamics and force, written once for Python floats (ops=SCALAR, one
# vehicle) and numpy arrays (ops=ARRAY: any batch, per-channel constants broadcast), so that
# the single env and the vector env produce the same bits (see bauv_env.elementwise).


def speed_limits(ratio, ops):
    """(limit, capped ratio) of a fin at speed factor r = ``ratio``.

    ``limit`` is the drive's cap on |A|: above the nominal speed (r > 1) the force would exceed
    nominal, so A <= 1/sqrt(r); below it the cap is the full stroke, 1. The capacity there is
    min(1, r) times the nominal one: ``capped ratio`` = min(1, r).
    """
    return ops.sqrt(ops.minimum(1.0, 1.0 / ratio)), ops.minimum(ratio, 1.0)


def amplitude_target(amp, command, ratio, limit, inv_reverse, ops):
    """(a0, target) of the signed amplitude fraction A of a fin channel.

    ``amp`` is the present A, ``command`` the normalised force command in [-1, 1], ``ratio``
    the speed factor r(U), ``limit`` from :func:`speed_limits`, and ``inv_reverse``
    1 / reverse_thrust_ratio (0: no reverse stroke; None: a symmetric fin). ``a0`` is the
    present A within the limit, ``target`` the A that makes the commanded force:
    A|A| r cap_nom (g for reverse) = c cap_nom, so |A| = sqrt(|c| / (g r)), signed as c.
    """
    a0 = ops.clip(amp, -limit, limit)
    magnitude = abs(command) / ratio  # abs() is np.absolute on arrays
    if inv_reverse is not None:
        magnitude = magnitude * ops.where(command < 0, inv_reverse, 1.0)
    return a0, ops.copysign(ops.minimum(ops.sqrt(magnitude), limit), command)


def fin_channel(
    amp, command, ratio, limits, capacity, reverse, inv_reverse, decay_end, decay_mids, ops
):
    """One control step of a fin channel: (new amplitude fraction, [force on each sub-step]).

    ``limits`` is :func:`speed_limits` of ``ratio``. The amplitude fraction A follows its
    target with the exact first-order lag: ``decay_end`` = exp(-dt / T_a) and ``decay_mids``
    exp(-t_j / T_a) at each hull sub-step's midpoint t_j. The force on a sub-step is the
    cycle-mean force at the midpoint amplitude, tau = capacity r A|A|, times ``reverse`` (the
    reverse-stroke ratio; None: a symmetric fin) for A < 0. A <= limit already bounds it by
    the capacity min(1, r) capacity; the clip removes rounding excess. ``capacity`` is the
    nominal capacity (N, or N m for yaw).
    """
    limit, capped = limits
    a0, target = amplitude_target(amp, command, ratio, limit, inv_reverse, ops)
    gap = a0 - target
    gain = capacity * ratio
    cap = capacity * capped
    low = -cap if reverse is None else -cap * reverse
    forces = []
    for decay in decay_mids:
        a = target + gap * decay
        force = gain * (a * abs(a))
        if reverse is not None:
            force = force * ops.where(a < 0, reverse, 1.0)
        forces.append(ops.clip(force, low, cap))
    return target + gap * decay_end, forces


class LinearFinActuator(Actuator):
    """Cycle-averaged pure-heave fins (mode ``"fins-linear"``; :mod:`bauv_env.actuators`).

    State (4,): the signed amplitude fractions A = h0 / h0_max of the caudal stroke, the
    dorsal sway stroke, the heave-pair stroke and the dorsal yaw stroke (dimensionless).

    Attributes
    ----------
    amplitude_limits : numpy.ndarray, shape (4,)
        h0_max per channel, m (the amplitude of one fin of the pair).
    frequencies : numpy.ndarray, shape (4,)
        Flapping frequency per channel (the fin's f_max), Hz.
    time_constants : numpy.ndarray, shape (4,)
        Amplitude lag T_a per channel, s.
    """

    mode = "fins-linear"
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
        self.caudal, self.dorsal = caudal, dorsal
        self.rho = real("rho", rho, positive=True)  # kg/m^3
        fins = (caudal, dorsal, dorsal, dorsal)
        n = dorsal.n_fins
        # Force per fin-foil force: 1 caudal fin; n fins for sway and heave; n fins at the
        # lever arm for yaw (fins.pair_mean_force / pair_mean_moment).
        self._multiplier = np.array([1.0, n, n, n * dorsal.yaw_lever_arm])
        self.frequencies = np.array([f.f_max for f in fins])
        self.time_constants = np.array([f.amplitude_time_constant for f in fins])
        self._semichord = np.array([f.semichord for f in fins])
        self._span = np.array([f.span for f in fins])
        # Reverse-stroke efficiency: only the caudal fin is asymmetric (its params doc).
        self._reverse = np.array([caudal.reverse_thrust_ratio, 1.0, 1.0, 1.0])
        self._symmetric = caudal.reverse_thrust_ratio == 1.0
        with np.errstate(divide="ignore"):
            # A ratio of 0 makes the reverse target 0 (no reverse stroke) instead of inf.
            self._inv_reverse = np.where(self._reverse > 0, 1.0 / self._reverse, 0.0)

        omega = 2.0 * math.pi * self.frequencies
        c2_nom = np.abs(theodorsen(omega * self._semichord / NOMINAL_INFLOW)) ** 2
        # Garrick's pure-heave gain of each channel's fin at the nominal speed, N/m^2 (N m/m^2
        # for yaw, through the multiplier), and the amplitude that makes the nominal capacity.
        gain_nom = self._multiplier * np.array(
            [pure_heave_gain(f, self.rho, NOMINAL_INFLOW, f.f_max) for f in fins]
        )
        self.amplitude_limits = np.sqrt(self.capacities / gain_nom)
        # Speed tables r(U) = |C(k)|^2 / |C(k_nom)|^2 for the two fin types (channels 1-3 share
        # the dorsal fin), each on its own log-spaced grid from its min_inflow to MAX_INFLOW,
        # so np.interp's end clamping is the inflow clamp. The nominal speed is an exact node
        # (capacity exactly nominal there); 400 nodes keep the interpolation error < 1e-5.
        self._grid_c, self._tab_c = self._table(caudal, self.frequencies[0], c2_nom[0])
        self._grid_d, self._tab_d = self._table(dorsal, self.frequencies[1], c2_nom[1])
        # The same tables as Python lists, with np.interp's slopes, for one vehicle.
        self._interp_c = (self._grid_c.tolist(), self._tab_c.tolist())
        self._interp_c += (interp_slopes(*self._interp_c),)
        self._interp_d = (self._grid_d.tolist(), self._tab_d.tolist())
        self._interp_d += (interp_slopes(*self._interp_d),)
        # Exact lag over the sub-step midpoints and the whole step.
        h = self.dt / self.substeps
        t_mid = (np.arange(self.substeps) + 0.5) * h
        self._decay_mid = np.exp(-np.outer(t_mid, 1.0 / self.time_constants))  # (S, 4)
        self._decay_end = np.exp(-self.dt / self.time_constants)
        # Per channel, as Python floats: (capacity, reverse, 1/reverse, decay_end, decay_mid's),
        # the arguments of fin_channel; the reverse factors are None where the channel is
        # symmetric.
        self._channels = tuple(
            (cap, None if rev == 1.0 else rev, None if rev == 1.0 else inv, end, tuple(mid))
            for cap, rev, inv, end, mid in zip(
                self._cap,
                self._reverse.tolist(),
                self._inv_reverse.tolist(),
                self._decay_end.tolist(),
                self._decay_mid.T.tolist(),
                strict=True,
            )
        )
        for arr in (self.frequencies, self.time_constants, self.amplitude_limits):
            arr.setflags(write=False)

    @staticmethod
    def _table(fin, frequency, c2_nom):
        lo = min(fin.min_inflow, MAX_INFLOW)
        grid = np.geomspace(lo, MAX_INFLOW, 400)
        if lo < NOMINAL_INFLOW < MAX_INFLOW:
            grid = np.unique(np.append(grid, NOMINAL_INFLOW))
        k = 2.0 * math.pi * frequency * fin.semichord / grid
        return grid, np.abs(theodorsen(k)) ** 2 / c2_nom

    # -- speed dependence

    def speed_ratio(self, inflow_speed) -> np.ndarray:
        """r(U) = |C(k)|^2 / |C(k_nom)|^2 per channel, shape (..., 4) (dimensionless)."""
        u = as_float_array(inflow_speed, "inflow_speed")
        return self._ratio_of(np.abs(u))

    def _ratio_of(self, speed):
        """r for |u_r| (already validated); two interpolations (one per fin type)."""
        rc = np.interp(speed, self._grid_c, self._tab_c)
        rd = np.interp(speed, self._grid_d, self._tab_d)
        r = np.empty(np.shape(rc) + (4,))
        r[..., 0] = rc
        r[..., 1] = rd
        r[..., 2] = rd
        r[..., 3] = rd
        return r

    def capacity(self, inflow_speed) -> np.ndarray:
        """min(nominal, nominal r(U)) per channel, (..., 4); reverse tau_X is this times
        ``reverse_thrust_ratio``."""
        return self.capacities * np.minimum(self.speed_ratio(inflow_speed), 1.0)

    # -- the amplitude dynamics shared with "fins-linear-resolved"

    def _targets(self, s, c, u, batch):
        """Return (r, limit, a0, target), each of shape batch + (4,)."""
        r = self._ratio_of(np.abs(u))
        limit, _ = speed_limits(r, ARRAY)
        inv_reverse = None if self._symmetric else self._inv_reverse
        a0, target = amplitude_target(s[..., :4], c, r, limit, inv_reverse, ARRAY)
        return r, limit, a0, target

    def _advance(self, s, c, u, batch):
        r = self._ratio_of(np.abs(u))
        new, forces = fin_channel(
            s[..., :4],
            c,
            r,
            speed_limits(r, ARRAY),
            self.capacities,
            None if self._symmetric else self._reverse,
            None if self._symmetric else self._inv_reverse,
            self._decay_end,
            self._decay_mid,  # its rows: one per sub-step
            ARRAY,
        )
        tau_sub = np.stack(forces, axis=-2)
        if new.shape != batch + (4,):
            new = np.broadcast_to(new, batch + (4,)).copy()
        if tau_sub.shape != batch + (self.substeps, 4):
            tau_sub = np.broadcast_to(tau_sub, batch + (self.substeps, 4)).copy()
        return new, tau_sub

    def step_components(self, state, command, inflow_speed):
        # fin_channel on floats, channel by channel (measured ~4x cheaper than step()). A
        # channel whose reverse ratio is 1 skips the reverse factor, which the array path
        # multiplies by exactly 1.0: the same bits.
        speed = abs(inflow_speed)
        r_c = interp_scalar(speed, *self._interp_c)
        r_d = interp_scalar(speed, *self._interp_d)
        lim_c, lim_d = speed_limits(r_c, SCALAR), speed_limits(r_d, SCALAR)
        cx, cy, cz, cn = self._channels
        new_x, tau_x = fin_channel(state[0], command[0], r_c, lim_c, *cx, SCALAR)
        new_y, tau_y = fin_channel(state[1], command[1], r_d, lim_d, *cy, SCALAR)
        new_z, tau_z = fin_channel(state[2], command[2], r_d, lim_d, *cz, SCALAR)
        new_n, tau_n = fin_channel(state[3], command[3], r_d, lim_d, *cn, SCALAR)
        return [new_x, new_y, new_z, new_n], list(zip(tau_x, tau_y, tau_z, tau_n, strict=True))


class LinearResolvedFinActuator(LinearFinActuator):
    """Time-resolved pure-heave fins (mode ``"fins-linear-resolved"``; :mod:`bauv_env.actuators`).

    State (20,): the 4 amplitude fractions (as ``"fins-linear"``), the 4 flapping phases (rad, in
    [0, 2 pi)), and the 3 Theodorsen filter states of each of the 4 channels' foils
    (channel-major: x_f1..3 of tau_X, then of tau_Y, ...; m/s).
    """

    mode = "fins-linear-resolved"
    state_size = 20

    # One vehicle goes through the array code (the foil integration dominates its cost).
    step_components = Actuator.step_components

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        h = self.dt / self.substeps
        # Inner RK4 steps per hull sub-step: even (Simpson), >= 32 per flapping period, and
        # |lambda h_in| <= 1.5 for the filter's fastest pole at MAX_INFLOW (RK4 is stable
        # to 2.78).
        lam = MAX_INFLOW / self._semichord.min() * _FIT_FASTEST_POLE
        n_in = max(2, math.ceil(h * self.frequencies.max() * 32), math.ceil(h * lam / 1.5))
        self.inner_steps = n_in + (n_in % 2)
        self._h_in = h / self.inner_steps
        n_nodes = 2 * self.substeps * self.inner_steps + 1  # steps, midpoints and ends
        tau = np.arange(n_nodes) * (0.5 * self._h_in)
        self._decay_nodes = np.exp(-np.outer(tau, 1.0 / self.time_constants))  # (J, 4)
        self._omega = 2.0 * math.pi * self.frequencies
        self._phase_nodes = np.outer(tau, self._omega)  # (J, 4)
        # T = s_p pi rho b sigma^2 with sigma = sqrt(2) y_f in pure heave, times the pair factor.
        self._k_force = 2.0 * self._multiplier * math.pi * self.rho * self._semichord * self._span
        w = np.ones(self.inner_steps + 1)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        self._simpson = w / (3.0 * self.inner_steps)

    def _advance(self, s, c, u, batch):
        r, limit, a0, target = self._targets(s, c, u, batch)
        phase0 = np.broadcast_to(s[..., 4:8], batch + (4,))
        x = np.broadcast_to(s[..., 8:20], batch + (12,)).reshape(batch + (4, 3))
        # Filter poles scale with U/b (LPV in the inflow speed), per channel.
        au = np.abs(u)
        speed = np.empty(au.shape + (4,))
        speed[..., 0] = np.clip(au, self._grid_c[0], MAX_INFLOW)
        speed[..., 1:] = np.clip(au, self._grid_d[0], MAX_INFLOW)[..., None]
        scale = np.broadcast_to(speed / self._semichord, batch + (4,))

        # Prescribed pure-heave kinematics at every RK4 node: h = h0_max |A(t)| sin(phi(t)).
        gap = (a0 - target)[..., None, :]
        amp = target[..., None, :] + gap * self._decay_nodes  # (..., J, 4)
        amp_rate = -gap * self._decay_nodes / self.time_constants
        sgn = np.sign(amp)
        mag, mag_rate = np.abs(amp), sgn * amp_rate
        phi = phase0[..., None, :] + self._phase_nodes
        q = self.amplitude_limits * (mag_rate * np.sin(phi) + mag * self._omega * np.cos(phi))

        # The filter states at every inner step, (..., n_steps + 1, 4) each, and its output.
        states = integrate_filter((x[..., 0], x[..., 1], x[..., 2]), q, scale, self._h_in)
        y_nodes = filter_output(*states, q[..., ::2, :])

        # Instantaneous force at the nodes, in the direction the stroke is vectored.
        sgn_nodes = sgn[..., ::2, :]
        g = np.where(sgn_nodes < 0, self._reverse, 1.0)
        force = sgn_nodes * g * self._k_force * y_nodes**2  # (..., n_steps + 1, 4)
        # Simpson mean over each hull sub-step (inner_steps intervals, shared end nodes).
        m = self.inner_steps
        idx = np.arange(self.substeps)[:, None] * m + np.arange(m + 1)[None, :]
        tau_sub = np.einsum("...sjc,j->...sc", force[..., idx, :], self._simpson)

        new = np.empty(batch + (self.state_size,))
        new[..., :4] = amp[..., -1, :]
        new[..., 4:8] = np.mod(phase0 + self._omega * self.dt, 2.0 * math.pi)
        x_end = [x_j[..., -1, :] for x_j in states]
        new[..., 8:20] = np.stack(x_end, axis=-1).reshape(batch + (12,))
        return new, tau_sub
