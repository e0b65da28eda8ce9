"""Actuators: normalised generalized-force command -> fin forces on the hull.

The one place where scaling, saturation and fin dynamics live (STYLE.md item 5); the env and
the classical agents share it. A command a in [-1, 1]^4 asks for the generalized force
tau = a * capacities on [tau_X (N), tau_Y (N), tau_Z (N), tau_N (N m)] (MODEL A). What the
vehicle receives depends on the mode:

``"ideal"``
    tau = clip(a) * capacities on every hull sub-step: the paper's idealisation, no state.
``"fins"`` (the default)
    The biomimetic fins of MODEL A, cycle-averaged. Each channel is a flapping foil in pure
    heave at its fin's maximum frequency f_max (caudal 5.27 Hz; dorsal and heave pairs 6 Hz):

    * tau_X: the caudal fin (:mod:`bauv_env.fins`);
    * tau_Y: the dorsal pair's common-mode (sway) stroke, n_fins fins;
    * tau_Z: the heave pair, a horizontal copy of the dorsal pair (MODEL B §1.4);
    * tau_N: the dorsal pair's differential (yaw) stroke times ``yaw_lever_arm``
      (the modelling choice [A] of :mod:`bauv_env.fins`).

    Garrick's mean thrust of a heaving foil is T = pi rho b s_p omega^2 h0^2 |C(k)|^2: it
    depends on the motion through f h0 and on the inflow through k = omega b / U only, so at
    the fixed f = f_max the heave amplitude h0 is the one control. Each channel has an
    amplitude limit h0_max, the amplitude that makes the nominal capacity at the nominal
    condition (U = 2.57 m/s, the paper's cruise): 0.0720 m for the caudal fin (100 N),
    0.0491 m for each dorsal fin (sway, 50 N), 0.0491 m for each heave fin (50 N) and
    0.0174 m for the yaw stroke (1 N m). The channel's force at amplitude fraction
    A = h0 / h0_max is then

        tau = capacity_nom * r(U) * A |A|,   r(U) = |C(k(U))|^2 / |C(k(U_nom))|^2,

    and its capacity at speed U is min(capacity_nom, capacity_nom * r(U)). Because C -> 1/2
    as k -> inf (Garrick's static thrust), r stays above 0.84 (caudal) and 0.70 (dorsal) at
    low speed instead of falling to zero: at |u_r| <= 0.3 m/s (min_inflow) the capacities are
    84.0 N, 35.4 N, 35.4 N and 0.707 N m; at 1 m/s 87.0 N, 38.7 N, 38.7 N and 0.774 N m.
    Above the nominal speed the drive limits the force to its nominal value, so the amplitude
    is limited to A <= 1/sqrt(r).

    The amplitude fraction A (the state) follows its command with the fin's own dynamics, a
    first-order lag of time constant T_a = amplitude_lag_cycles / f_max (one flapping
    period, 0.19 s caudal and 0.17 s dorsal; MODEL B §5 suggests 0.2 s), integrated exactly
    over every hull sub-step. A is signed: the sign is the direction the stroke is vectored
    (for tau_X, negative is reverse thrust, ``CaudalFinParams.reverse_thrust_ratio`` times the
    forward force at the same amplitude). A sign change therefore passes through A = 0: the
    force never jumps. The force during a hull sub-step is that of A at the sub-step's
    midpoint. The speed factor r(U) is tabulated at construction (np.interp in step).
``"fins-resolved"``
    The same amplitude dynamics, but the force on each hull sub-step is the time-resolved
    Garrick force of the foil(s), T(t) = s_p pi rho b sigma(t)^2 with sigma = sqrt(2) y_f, y_f
    the output of the 3rd-order Theodorsen filter driven by the downwash h'(t), integrated by
    RK4 at sub-steps of the flapping period and averaged (Simpson) over each hull sub-step.
    The flapping phases and the filter states are part of the actuator state. For pure heave the
    force ripples between 0 and twice its mean at twice the flapping frequency (each half-stroke
    pushes); its mean over whole cycles agrees with ``"fins"`` to the accuracy of the
    Theodorsen fit (|C_fit|^2 / |C|^2 - 1 is at most 1.1 %, at k ~ 0.45). Instantaneous
    forces exceed the (cycle-mean) capacity by the ripple, up to 2x.

The fins use |u_r|, the relative surge speed, clamped below at the fin's ``min_inflow`` (the
theory is invalid at very large k, MODEL B §2) and above at 25 m/s (the tables' end; the
vehicle cruises at 2.57 m/s, and the capacity is the nominal one long before). The fins'
oscillating lateral lift (zero mean) is not applied to the hull.

Every function returns new arrays and never mutates its inputs.
"""

from __future__ import annotations

import difflib
import math

import numpy as np

from bauv_env.elementwise import ARRAY, SCALAR, interp_scalar, interp_slopes
from bauv_env.params import CAPACITIES, CaudalFinParams, DorsalFinParams
from bauv_env.theodorsen import FIT_DENOMINATOR, FIT_NUMERATOR, theodorsen

__all__ = [
    "ACTUATOR_MODES",
    "NOMINAL_INFLOW",
    "MAX_INFLOW",
    "Actuator",
    "IdealActuator",
    "FinActuator",
    "ResolvedFinActuator",
    "make_actuator",
    "normalize",
    "denormalize",
]

ACTUATOR_MODES = ("fins", "ideal", "fins-resolved")

# m/s, the paper's cruise speed at tau_X = 100 N (§2.4.1): the condition at which the fins make
# exactly their nominal capacities (MODEL B §1.1, "100 N needs h0 = 0.072 m").
NOMINAL_INFLOW = 2.57
# m/s, upper end of the fin tables; faster inflow is treated as this speed (see module doc).
MAX_INFLOW = 25.0

_DEFAULT_CAUDAL = CaudalFinParams()
_DEFAULT_DORSAL = DorsalFinParams()
_CHANNELS = ("tau_X", "tau_Y", "tau_Z", "tau_N")
# Fit poles in s_bar: the fastest sets the RK4 step bound of "fins-resolved".
_FIT_FASTEST_POLE = float(np.max(np.abs(np.roots(FIT_DENOMINATOR))))


# ----------------------------------------------------------------------------- helpers


def _check_capacities(capacities) -> np.ndarray:
    try:
        cap = np.array(capacities, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"capacities must be 4 real numbers, got {capacities!r}") from exc
    if cap.shape != (4,):
        raise ValueError(
            f"capacities must have shape (4,) for [tau_X, tau_Y, tau_Z, tau_N], got {cap.shape}"
        )
    if not np.all(np.isfinite(cap)) or np.any(cap <= 0):
        raise ValueError(f"capacities must be finite and > 0 (N, N, N, N m), got {capacities!r}")
    cap.setflags(write=False)
    return cap


def _as_float_array(x, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real array, got {x!r}") from exc
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {x!r}")
    return arr


def normalize(tau, capacities=CAPACITIES, *, clip: bool = True) -> np.ndarray:
    """Physical generalized force (N, N, N, N m) -> normalised command tau / capacities.

    Parameters
    ----------
    tau : array_like, shape (..., 4)
        [tau_X, tau_Y, tau_Z, tau_N].
    capacities : array_like, shape (4,), optional
        Nominal capacities, default [100 N, 50 N, 50 N, 1 N m] (MODEL A).
    clip : bool, optional
        Clip the result to [-1, 1] (default).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        The normalised command (dimensionless), a new array.
    """
    cap = _check_capacities(capacities)
    t = _as_float_array(tau, "tau")
    if t.shape[-1:] != (4,):
        raise ValueError(f"tau must have shape (..., 4), got {t.shape}")
    a = t / cap
    return np.clip(a, -1.0, 1.0) if clip else a


def denormalize(action, capacities=CAPACITIES, *, clip: bool = True) -> np.ndarray:
    """Normalised command in [-1, 1] -> physical generalized force action * capacities.

    Parameters
    ----------
    action : array_like, shape (..., 4)
        Normalised command for [tau_X, tau_Y, tau_Z, tau_N].
    capacities : array_like, shape (4,), optional
        Nominal capacities, default [100 N, 50 N, 50 N, 1 N m].
    clip : bool, optional
        Clip ``action`` to [-1, 1] first (default).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        tau in N, N, N, N m, a new array.
    """
    cap = _check_capacities(capacities)
    a = _as_float_array(action, "action")
    if a.shape[-1:] != (4,):
        raise ValueError(f"action must have shape (..., 4), got {a.shape}")
    if clip:
        a = np.clip(a, -1.0, 1.0)
    return a * cap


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


# ----------------------------------------------------------------------------- base class


class Actuator:
    """Common interface of the actuator modes (one subclass per mode).

    Attributes
    ----------
    mode : str
        One of :data:`ACTUATOR_MODES`.
    capacities : numpy.ndarray, shape (4,)
        Nominal capacities [N, N, N, N m]; a command of 1 asks for these.
    state_size : int
        Length of the last axis of the actuator state.
    dt : float
        Control step, s.
    substeps : int
        Hull RK4 sub-steps per control step; ``step`` returns one force per sub-step.
    """

    mode: str = ""
    state_size: int = 0
    state_names: tuple[str, ...] = ()

    def __init__(self, *, capacities, dt: float, substeps: int):
        self.capacities = _check_capacities(capacities)
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
            raise TypeError(f"dt must be a real number of seconds, got {dt!r}")
        if not math.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
            raise TypeError(f"substeps must be an int, got {substeps!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._cap = tuple(self.capacities.tolist())  # Python floats for step_components

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(mode={self.mode!r}, capacities={self.capacities.tolist()}, "
            f"dt={self.dt!r}, substeps={self.substeps!r})"
        )

    def initial_state(self, batch_shape=()) -> np.ndarray:
        """State at rest (fins not flapping), shape ``batch_shape + (state_size,)``."""
        shape = (batch_shape,) if isinstance(batch_shape, (int, np.integer)) else batch_shape
        try:
            shape = tuple(shape)
        except TypeError as exc:
            raise TypeError(f"batch_shape must be a tuple of ints, got {batch_shape!r}") from exc
        if any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0 for n in shape):
            raise ValueError(f"batch_shape must be a tuple of ints >= 0, got {batch_shape!r}")
        return np.zeros(tuple(int(n) for n in shape) + (self.state_size,))

    def _inputs(self, state, command, inflow_speed):
        """Validate; returns (state, clipped command, speed, batch_shape). Never mutates."""
        # Written for speed: this runs at every training step (one ufunc is ~0.5 us here,
        # np.clip and np.broadcast_shapes several us).
        s = _as_float_array(state, "state")
        c = _as_float_array(command, "command")
        u = _as_float_array(inflow_speed, "inflow_speed")
        if s.shape[-1:] != (self.state_size,):
            raise ValueError(
                f"state must have shape (..., {self.state_size}) for mode {self.mode!r}, "
                f"got {s.shape}"
            )
        if c.shape[-1:] != (4,):
            raise ValueError(
                f"command must have shape (..., 4) for [tau_X, tau_Y, tau_Z, tau_N], got {c.shape}"
            )
        batch = s.shape[:-1]
        if not batch == c.shape[:-1] == u.shape:
            try:
                batch = np.broadcast_shapes(s.shape[:-1], c.shape[:-1], u.shape)
            except ValueError as exc:
                raise ValueError(
                    f"state {s.shape}, command {c.shape} and inflow_speed {u.shape} have "
                    "incompatible batch shapes"
                ) from exc
        return s, np.minimum(np.maximum(c, -1.0), 1.0), u, batch

    def step(self, state, command, inflow_speed):
        """Advance one control step.

        Parameters
        ----------
        state : array_like, shape (..., state_size)
            Actuator state (from :meth:`initial_state` or a previous ``step``).
        command : array_like, shape (..., 4)
            Normalised command in [-1, 1] for [tau_X, tau_Y, tau_Z, tau_N] (clipped again).
        inflow_speed : array_like, shape (...)
            Relative surge speed u_r, m/s (signed; the fins use |u_r|).

        Returns
        -------
        new_state : numpy.ndarray, shape (..., state_size)
        tau_sub : numpy.ndarray, shape (..., substeps, 4)
            Force (N, N, N, N m) held over each of the ``substeps`` hull sub-steps.
        """
        return self._advance(*self._inputs(state, command, inflow_speed))

    def step_trusted(self, state, command, inflow_speed):
        """:meth:`step` without input validation, for the envs, which have already checked
        and clipped the command (this runs at every training step; the checks cost more than
        the ideal actuator itself). ``state`` and ``command`` must be float64 arrays of
        matching batch shape, ``inflow_speed`` a float or an array of that batch shape.
        """
        return self._advance(state, command, inflow_speed, state.shape[:-1])

    def step_components(self, state: list, command: list, inflow_speed: float):
        """:meth:`step_trusted` for one vehicle on Python floats (the single env's path).

        ``state`` is a list of ``state_size`` floats, ``command`` 4 floats already checked and
        clipped, ``inflow_speed`` a float. Returns (new state list, forces: one 4-tuple of
        floats per hull sub-step). Same bits as :meth:`step` on arrays.
        """
        new, tau_sub = self.step_trusted(np.array(state), np.array(command), inflow_speed)
        return new.tolist(), [tuple(t) for t in tau_sub.tolist()]

    def _advance(self, s, c, u, batch):
        raise NotImplementedError

    def capacity(self, inflow_speed) -> np.ndarray:
        """Largest |force| each channel can make now, shape (..., 4) (N, N, N, N m)."""
        raise NotImplementedError


# ----------------------------------------------------------------------------- ideal


class IdealActuator(Actuator):
    """The paper's idealisation: tau = clip(command) * capacities, no dynamics, no state."""

    mode = "ideal"
    state_size = 0

    def _advance(self, s, c, u, batch):
        tau = c * self.capacities
        if tau.shape != batch + (4,):
            tau = np.broadcast_to(tau, batch + (4,))
        tau_sub = np.repeat(tau[..., None, :], self.substeps, axis=-2)
        return np.zeros(batch + (0,)), tau_sub

    def step_components(self, state, command, inflow_speed):
        c0, c1, c2, c3 = command
        tau = (c0 * self._cap[0], c1 * self._cap[1], c2 * self._cap[2], c3 * self._cap[3])
        return [], [tau] * self.substeps

    def capacity(self, inflow_speed) -> np.ndarray:
        u = _as_float_array(inflow_speed, "inflow_speed")
        return np.broadcast_to(self.capacities, u.shape + (4,)).copy()


# ----------------------------------------------------------------------------- fins


class FinActuator(Actuator):
    """Cycle-averaged biomimetic fins (mode ``"fins"``; see the module docstring).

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

    mode = "fins"
    state_size = 4
    state_names = ("amp_X", "amp_Y", "amp_Z", "amp_N")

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
        if not isinstance(caudal, CaudalFinParams):
            raise TypeError(f"caudal must be CaudalFinParams, got {type(caudal).__name__}")
        if not isinstance(dorsal, DorsalFinParams):
            raise TypeError(f"dorsal must be DorsalFinParams, got {type(dorsal).__name__}")
        if isinstance(rho, bool) or not isinstance(rho, (int, float, np.integer, np.floating)):
            raise TypeError(f"rho must be a real number (kg/m^3), got {rho!r}")
        if not math.isfinite(rho) or rho <= 0:
            raise ValueError(f"rho must be a finite density > 0 kg/m^3, got {rho!r}")
        self.caudal, self.dorsal, self.rho = caudal, dorsal, float(rho)
        fins = (caudal, dorsal, dorsal, dorsal)
        n = dorsal.n_fins
        # Force per fin-foil force: 1 caudal fin; n fins for sway and heave; n fins at the
        # lever arm for yaw (fins.pair_mean_force / pair_mean_moment).
        self._multiplier = np.array([1.0, n, n, n * dorsal.yaw_lever_arm])
        self.frequencies = np.array([f.f_max for f in fins])
        self.time_constants = np.array([f.amplitude_time_constant for f in fins])
        self._semichord = np.array([f.semichord for f in fins])
        self._span = np.array([f.span for f in fins])
        self._min_inflow = np.array([f.min_inflow for f in fins])
        # Reverse-stroke efficiency: only the caudal fin is asymmetric (its params doc).
        self._reverse = np.array([caudal.reverse_thrust_ratio, 1.0, 1.0, 1.0])
        self._symmetric = caudal.reverse_thrust_ratio == 1.0
        with np.errstate(divide="ignore"):
            # A ratio of 0 makes the reverse target 0 (no reverse stroke) instead of inf.
            self._inv_reverse = np.where(self._reverse > 0, 1.0 / self._reverse, 0.0)

        omega = 2.0 * math.pi * self.frequencies
        c2_nom = np.abs(theodorsen(omega * self._semichord / NOMINAL_INFLOW)) ** 2
        # Garrick pure-heave gain per m^2 of amplitude at the nominal speed, N/m^2 (N m/m^2
        # for yaw), and the amplitude that makes the nominal capacity there.
        gain_nom = self._multiplier * math.pi * self.rho * self._semichord * self._span
        gain_nom = gain_nom * omega**2 * c2_nom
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
        u = _as_float_array(inflow_speed, "inflow_speed")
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

    # -- the amplitude dynamics shared with "fins-resolved"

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


class ResolvedFinActuator(FinActuator):
    """Time-resolved fins (mode ``"fins-resolved"``; see the module docstring).

    State (20,): the 4 amplitude fractions (as ``"fins"``), the 4 flapping phases (rad, in
    [0, 2 pi)), and the 3 Theodorsen filter states of each of the 4 channels' foils
    (channel-major: x_f1..3 of tau_X, then of tau_Y, ...; m/s).
    """

    mode = "fins-resolved"
    state_size = 20
    state_names = (
        FinActuator.state_names
        + ("phase_X", "phase_Y", "phase_Z", "phase_N")
        + tuple(f"xf{j}_{ch[-1]}" for ch in _CHANNELS for j in (1, 2, 3))
    )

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
        self._tau = tau
        self._decay_nodes = np.exp(-np.outer(tau, 1.0 / self.time_constants))  # (J, 4)
        self._omega = 2.0 * math.pi * self.frequencies
        self._phase_nodes = np.outer(tau, self._omega)  # (J, 4)
        a3, a2, a1, a0 = FIT_NUMERATOR
        _, self._b2, self._b1, self._b0 = FIT_DENOMINATOR
        self._c = (a0 - a3 * self._b0, a1 - a3 * self._b1, a2 - a3 * self._b2)
        self._a3 = a3
        # T = s_p pi rho b sigma^2 with sigma = sqrt(2) y_f in pure heave, times the pair factor.
        self._k_force = 2.0 * self._multiplier * math.pi * self.rho * self._semichord * self._span
        w = np.ones(self.inner_steps + 1)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        self._simpson = w / (3.0 * self.inner_steps)

    def _advance(self, s, c, u, batch):
        r, limit, a0, target = self._targets(s, c, u, batch)
        phase0 = np.broadcast_to(s[..., 4:8], batch + (4,))
        x = np.broadcast_to(s[..., 8:20], batch + (12,)).reshape(batch + (4, 3))
        x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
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

        b0, b1, b2 = self._b0, self._b1, self._b2
        c0, c1, c2 = self._c
        hh = self._h_in

        def deriv(y1, y2, y3, qq):
            return scale * y2, scale * y3, scale * (qq - b0 * y1 - b1 * y2 - b2 * y3)

        n_steps = self.substeps * self.inner_steps
        y_nodes = np.empty(batch + (n_steps + 1, 4))
        y_nodes[..., 0, :] = c0 * x1 + c1 * x2 + c2 * x3 + self._a3 * q[..., 0, :]
        for i in range(n_steps):
            qa, qm, qb = q[..., 2 * i, :], q[..., 2 * i + 1, :], q[..., 2 * i + 2, :]
            k1 = deriv(x1, x2, x3, qa)
            k2 = deriv(x1 + 0.5 * hh * k1[0], x2 + 0.5 * hh * k1[1], x3 + 0.5 * hh * k1[2], qm)
            k3 = deriv(x1 + 0.5 * hh * k2[0], x2 + 0.5 * hh * k2[1], x3 + 0.5 * hh * k2[2], qm)
            k4 = deriv(x1 + hh * k3[0], x2 + hh * k3[1], x3 + hh * k3[2], qb)
            x1 = x1 + (hh / 6.0) * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            x2 = x2 + (hh / 6.0) * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            x3 = x3 + (hh / 6.0) * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
            y_nodes[..., i + 1, :] = c0 * x1 + c1 * x2 + c2 * x3 + self._a3 * qb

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
        new[..., 8:20] = np.stack((x1, x2, x3), axis=-1).reshape(batch + (12,))
        return new, tau_sub


# ----------------------------------------------------------------------------- factory

_CLASSES = {"fins": FinActuator, "ideal": IdealActuator, "fins-resolved": ResolvedFinActuator}


def make_actuator(
    mode: str,
    *,
    caudal: CaudalFinParams = _DEFAULT_CAUDAL,
    dorsal: DorsalFinParams = _DEFAULT_DORSAL,
    rho: float = 1025.0,
    capacities=CAPACITIES,
    dt: float,
    substeps: int,
) -> Actuator:
    """Build the actuator of ``mode`` (one of :data:`ACTUATOR_MODES`).

    Parameters
    ----------
    mode : {"fins", "ideal", "fins-resolved"}
        See the module docstring.
    caudal : CaudalFinParams, optional
        The caudal fin (tau_X).
    dorsal : DorsalFinParams, optional
        One dorsal fin; the pair gives tau_Y and tau_N, its horizontal copy tau_Z.
    rho : float, optional
        Water density, kg/m^3.
    capacities : array_like, shape (4,), optional
        Nominal capacities [N, N, N, N m] at the nominal inflow (2.57 m/s); a command of 1
        asks for these. Default [100, 50, 50, 1] (MODEL A).
    dt : float
        Control step, s.
    substeps : int
        Hull RK4 sub-steps per control step.

    Returns
    -------
    Actuator

    Raises
    ------
    ValueError
        For an unknown mode (the message lists the modes and the nearest one) or bad values.
    """
    if not isinstance(mode, str):
        raise TypeError(f"mode must be a str, one of {ACTUATOR_MODES}, got {mode!r}")
    if mode not in _CLASSES:
        nearest = difflib.get_close_matches(mode, ACTUATOR_MODES, n=1, cutoff=0.0)
        hint = f"; did you mean {nearest[0]!r}?" if nearest else ""
        raise ValueError(f"unknown actuator mode {mode!r}, expected one of {ACTUATOR_MODES}{hint}")
    if mode == "ideal":
        for name, value, cls in (
            ("caudal", caudal, CaudalFinParams),
            ("dorsal", dorsal, DorsalFinParams),
        ):
            if not isinstance(value, cls):
                raise TypeError(f"{name} must be {cls.__name__}, got {type(value).__name__}")
        return IdealActuator(capacities=capacities, dt=dt, substeps=substeps)
    return _CLASSES[mode](
        caudal=caudal, dorsal=dorsal, rho=rho, capacities=capacities, dt=dt, substeps=substeps
    )
