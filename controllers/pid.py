"""Discrete PID on physical signals, vectorised over channels, and the paper's gain sets.

Control law (paper eq. 37, with a filtered derivative)::

    C(s) = K_p + K_i / s + K_d s / (T_f s + 1)

Discretisation: backward Euler, s -> (1 - z^-1)/dt, for both the integral and the derivative
filter. It is the discretisation under which the paper's gain sets stay stable at dt = 0.05 s on
the velocity plants (docs/model.md §8.2, §8.6), and it never puts a filter pole outside the
unit circle (the filter pole is T_f/(T_f + dt) in (0, 1) for every T_f >= 0)::

    I_k = I_{k-1} + K_i dt e_k
    D_k = (T_f D_{k-1} + K_d (e_k - e_{k-1})) / (T_f + dt)
    v_k = K_p e_k + I_k + D_k + u_ff,k,        u_k = clip(v_k, u_min, u_max)

Derivative on the error, not on the measurement: the references here move (a figure-eight,
a helix), and the derivative of the error is the velocity error, the damping term a tracking
controller needs; on the measurement it would brake the vehicle against the reference's own
motion. The derivative kick on a reference step is bounded by the filter (at most K_d/T_f per
unit step). The first update after :meth:`PID.reset` takes e_{-1} = e_0 (no kick from the
initial error). A caller that measures the velocity error directly may pass it as
``error_rate`` instead of letting the controller difference the error.

Integral anti-windup: back-calculation (Astrom and Hagglund 2006, §6.5) by default,
``I_k += (dt / T_t)(u_k - v_k)`` with tracking time ``T_t = sqrt(T_i T_d)``. Chosen over
conditional integration because, on a sinusoidal reference, a frozen integrator keeps the stale
value it had when the actuator saturated and releases it half a period later, while
back-calculation makes the integral track the value that just saturates the actuator, so the
loop leaves saturation without an overshoot. Measured on the figure-eight channels from rest
with the fins' low-speed capacities (84 N, 35.4 N, 0.707 N m) and the default tuning: 2-D RMS
error 0.479 m with back-calculation, 0.490 m with conditional integration.
``anti_windup="conditional"`` (stop integrating while saturated and the error drives further
into the limit) and ``"none"`` are available.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from bauv_env.validation import choice, real

from .discrete import batch_mask
from .models import channel_limits

__all__ = ["PIDGains", "PID", "PAPER_GAINS", "PAPER_DERIVATIVE_FILTER", "ANTI_WINDUP"]

#: Anti-windup schemes accepted by :class:`PID`.
ANTI_WINDUP = ("back-calculation", "conditional", "none")

#: Derivative filter time constant used with the paper's gains, s: N = 1000 rad/s
#: (docs/model.md §8.6).
PAPER_DERIVATIVE_FILTER = 1.0e-3


def _gain_array(name, value, n=None, *, allow_zero=True):
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    if n is not None:
        if arr.size == 1:
            arr = np.full(n, arr[0])
        elif arr.size != n:
            raise ValueError(f"{name} must have {n} entries (one per channel), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        want = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {want} in every channel, got {arr!r}")
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PIDGains:
    """PID gains for n channels, in physical units.

    Attributes
    ----------
    kp, ki, kd : ndarray, shape (n,)
        Proportional, integral and derivative gains, >= 0. For a position channel: N/m,
        N/(m s), N s/m (N m/rad, N m/(rad s), N m s/rad for yaw); for a velocity plant
        (the paper's G_p1, G_p2): N/(m/s), N/m, N s^2/m.
    tf : ndarray, shape (n,)
        Derivative filter time constant T_f, s (filter pole at 1/T_f rad/s; N = 1/T_f in the
        paper's notation). 0 is an unfiltered derivative (legal only in discrete time).
    channels : tuple of str, optional
        Channel names, for messages and reports.
    source : str
        Provenance of the numbers.
    """

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    tf: np.ndarray = field(default_factory=lambda: np.array([PAPER_DERIVATIVE_FILTER]))
    channels: tuple = ()
    source: str = ""

    def __post_init__(self):
        kp = _gain_array("PIDGains.kp", self.kp)
        n = kp.size
        object.__setattr__(self, "kp", kp)
        for name in ("ki", "kd", "tf"):
            object.__setattr__(self, name, _gain_array(f"PIDGains.{name}", getattr(self, name), n))
        channels = tuple(self.channels)
        if channels and len(channels) != n:
            raise ValueError(f"PIDGains.channels must name {n} channels, got {channels!r}")
        object.__setattr__(self, "channels", channels)

    @property
    def n(self) -> int:
        """Number of channels."""
        return self.kp.size

    def __getitem__(self, i) -> PIDGains:
        """The gains of channel ``i`` (int or channel name) as a 1-channel PIDGains."""
        if isinstance(i, str):
            if i not in self.channels:
                raise KeyError(f"channel {i!r} not in {self.channels}")
            i = self.channels.index(i)
        sl = slice(i, i + 1) if i != -1 else slice(-1, None)
        return PIDGains(
            self.kp[sl],
            self.ki[sl],
            self.kd[sl],
            self.tf[sl],
            self.channels[sl] if self.channels else (),
            self.source,
        )

    def transfer_function(self, i: int = 0):
        """Continuous C(s) = K_p + K_i/s + K_d s/(T_f s + 1) of channel ``i``."""
        kp, ki, kd, tf = (float(a[i]) for a in (self.kp, self.ki, self.kd, self.tf))
        s = control.tf("s")
        C = control.tf([kp], [1.0])
        if ki:
            C = C + ki / s
        if kd:
            if tf <= 0:
                raise ValueError(
                    f"channel {i}: an unfiltered derivative (tf = 0) has no proper transfer "
                    "function; give tf > 0"
                )
            C = C + kd * s / (tf * s + 1)
        return C


def _paper(kp, ki, kd, plant, case):
    return PIDGains(
        [kp],
        [ki],
        [kd],
        [PAPER_DERIVATIVE_FILTER],
        (plant,),
        f"paper eq. {38 if case == 'A' else 39} ({'no' if case == 'A' else 'with'} disturbance),"
        f" {plant}; pairing and N = 1000 rad/s filter from docs/model.md §8.6",
    )


#: The paper's gain sets (eqs. 38-39 as paired in docs/model.md §8.6): set ``"A"`` without
#: disturbance, ``"B"`` with disturbance, each for the velocity plants ``"G_p1"`` (sway velocity,
#: N/(m/s)) and ``"G_p2"`` (yaw rate, N m/(rad/s)). The OCR prints two lines under each
#: equation; the second line is taken as G_p2's (docs/model.md §8.6).
PAPER_GAINS = {
    "A": {
        "G_p1": _paper(1031.4, 766.14, 11.75, "G_p1", "A"),
        "G_p2": _paper(1830.54, 781.04, 18.81, "G_p2", "A"),
    },
    "B": {
        "G_p1": _paper(2807.53, 264.84, 27.92, "G_p1", "B"),
        "G_p2": _paper(1937.0, 592.95, 16.95, "G_p2", "B"),
    },
}


class PID:
    """Stateful discrete PID for n channels, batched over any leading shape.

    Parameters
    ----------
    gains : PIDGains
        n-channel gains.
    dt : float
        Fixed sample time, s.
    u_min, u_max : float or array_like of shape (n,), optional
        Output limits in physical units (N, N m); ``None`` is unbounded. Typically
        ``-CAPACITIES`` and ``CAPACITIES``.
    anti_windup : {"back-calculation", "conditional", "none"}
        See the module docstring.
    tracking_time : float or array_like of shape (n,), optional
        Back-calculation tracking time T_t, s. Default sqrt(T_i T_d) = sqrt(K_d/K_i), or
        T_i = K_p/K_i for a PI, or dt for a pure I controller (Astrom and Hagglund 2006).

    Notes
    -----
    The state (integral, filtered derivative, previous error) takes the shape of the first error
    given after construction or :meth:`reset`, ``(..., n)``; later errors must have that shape.
    Each row of a batch is a loop of its own, with the same bits as that loop run alone (every
    operation is elementwise); :meth:`reset` with a mask restarts some rows only.
    """

    def __init__(
        self,
        gains: PIDGains,
        dt: float,
        *,
        u_min=None,
        u_max=None,
        anti_windup: str = "back-calculation",
        tracking_time=None,
    ):
        if not isinstance(gains, PIDGains):
            raise TypeError(f"gains must be a PIDGains, got {type(gains).__name__}")
        self.gains = gains
        self.dt = real("dt", dt, positive=True)  # s
        self.anti_windup = choice("anti_windup", anti_windup, ANTI_WINDUP)
        n = gains.n
        self.u_min = channel_limits("u_min", u_min, n, -np.inf)
        self.u_max = channel_limits("u_max", u_max, n, np.inf)
        if np.any(self.u_min >= self.u_max):
            raise ValueError(
                f"u_min must be < u_max in every channel, got {self.u_min!r} and {self.u_max!r}"
            )
        if tracking_time is None:
            kp, ki, kd = gains.kp, gains.ki, gains.kd
            tt = np.full(n, self.dt)  # a pure I controller: track within one step
            full = (ki > 0) & (kd > 0)
            pi = (ki > 0) & (kd == 0) & (kp > 0)
            tt[full] = np.sqrt(kd[full] / ki[full])  # sqrt(T_i T_d)
            tt[pi] = kp[pi] / ki[pi]  # T_i
            tt[ki == 0] = np.inf  # no integral, nothing to wind up
            self.tracking_time = tt
        else:
            self.tracking_time = _gain_array("tracking_time", tracking_time, n, allow_zero=False)
        # Back-calculation gain per step. Capped at 1: a tracking time below dt would
        # over-correct (the integral would jump past the value that saturates the actuator).
        self._aw = np.minimum(self.dt / self.tracking_time, 1.0)
        # backward-Euler derivative-filter coefficients
        self._a = gains.tf / (gains.tf + self.dt)
        self._b = gains.kd / (gains.tf + self.dt)
        self.reset()

    @property
    def n(self) -> int:
        """Number of channels."""
        return self.gains.n

    def reset(self, mask=None) -> None:
        """Forget the integral, the derivative filter and the previous error.

        With ``mask`` (bools of the batch shape, the leading shape of the errors), only the
        rows where it is true restart, and the next update treats them as the first after a
        reset (e_{-1} = e_0): a batch of independent loops, each restarted when its episode
        ends. Without it every row restarts, and the next error may have any batch shape.
        """
        if mask is not None and self.integral is not None:
            mask = batch_mask(mask, self.integral.shape[:-1], "this PID's state")
            self.integral[mask] = 0.0
            self.derivative[mask] = 0.0
            self._restart = mask.copy() if self._restart is None else self._restart | mask
            return
        self.integral = None
        self.derivative = None
        self._e_prev = None
        self._restart = None  # rows restarted by reset(mask), until the next update

    def _check(self, name, value):
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != self.n:
            raise ValueError(
                f"{name} must have shape (..., {self.n}) (one entry per channel), "
                f"got shape {arr.shape}"
            )
        if self.integral is not None and arr.shape != self.integral.shape:
            raise ValueError(
                f"{name} has shape {arr.shape}, but this PID's state has shape "
                f"{self.integral.shape}; call reset() to change the batch shape"
            )
        return arr

    def update(self, error, *, error_rate=None, feedforward=None) -> np.ndarray:
        """Advance one step of dt and return the saturated command.

        Parameters
        ----------
        error : array_like, shape (..., n)
            Reference minus measurement, physical units (m, rad, or m/s for velocity plants).
        error_rate : array_like, shape (..., n), optional
            Measured time derivative of the error (e.g. reference velocity minus measured
            velocity). If given, the derivative term filters it instead of differencing
            ``error``.
        feedforward : array_like, shape (..., n), optional
            Added to the PID output before saturation, so the anti-windup sees the total
            command (a feedforward that saturates the actuator stops the integral too).

        Returns
        -------
        ndarray, shape (..., n)
            Command in physical units, within [u_min, u_max].
        """
        e = self._check("error", error)
        if not np.all(np.isfinite(e)):
            raise ValueError(f"error must be finite, got {e!r}")
        if self.integral is None:
            self.integral = np.zeros_like(e)
            self.derivative = np.zeros_like(e)
            self._e_prev = e.copy()
        elif self._restart is not None:  # rows restarted by reset(mask): e_{-1} = e_0
            self._e_prev = np.where(self._restart[..., None], e, self._e_prev)
            self._restart = None
        g = self.gains
        if error_rate is None:
            de = e - self._e_prev
        else:
            de = self.dt * self._check("error_rate", error_rate)
        self.derivative = self._a * self.derivative + self._b * de
        integral = self.integral + g.ki * self.dt * e
        v = g.kp * e + integral + self.derivative
        if feedforward is not None:
            v = v + self._check("feedforward", feedforward)
        u = np.clip(v, self.u_min, self.u_max)
        if self.anti_windup == "back-calculation":
            integral = integral + self._aw * (u - v)
        elif self.anti_windup == "conditional":
            # undo this step's integration where saturated and the error pushes further out
            pushing = ((v > self.u_max) & (e > 0)) | ((v < self.u_min) & (e < 0))
            integral = np.where(pushing, self.integral, integral)
        self.integral = integral
        self._e_prev = e.copy()
        return u
