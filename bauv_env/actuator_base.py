"""The actuator interface: normalised command <-> force, the Actuator contract, the ideal mode.

A command a in [-1, 1]^4 asks for the generalized force tau = a * capacities on
[tau_X (N), tau_Y (N), tau_Z (N), tau_N (N m)] (docs/model.md §7.1): :func:`normalize` and
:func:`denormalize` convert, for the classical agents and for anyone scoring forces.
:class:`Actuator` is what every mode shares (input checks, the three step paths the envs call,
the rest state) and :class:`IdealActuator` the paper's idealisation. The fin modes are in
:mod:`bauv_env.fin_actuators`; :func:`bauv_env.actuators.make_actuator` builds any of them.

Every function returns new arrays and never mutates its inputs.
"""

from __future__ import annotations

import numpy as np

from .params import CAPACITIES, CaudalFinParams, DorsalFinParams
from .validation import integer, real

__all__ = [
    "Actuator",
    "IdealActuator",
    "normalize",
    "denormalize",
    "check_capacities",
    "check_fin_params",
]


def check_fin_params(caudal, dorsal) -> None:
    """TypeError unless ``caudal`` and ``dorsal`` are the fin parameter classes (every fin
    model's constructor takes them)."""
    for name, value, cls in (
        ("caudal", caudal, CaudalFinParams),
        ("dorsal", dorsal, DorsalFinParams),
    ):
        if not isinstance(value, cls):
            raise TypeError(f"{name} must be {cls.__name__}, got {type(value).__name__}")


def check_capacities(capacities) -> np.ndarray:
    """``capacities`` as a read-only float array of 4 finite values > 0 (N, N, N, N m)."""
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


def as_float_array(x, name: str) -> np.ndarray:
    """``x`` as a finite float array, else TypeError (not numbers) or ValueError (not finite)."""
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
        Nominal capacities, default [100 N, 50 N, 50 N, 1 N m] (docs/model.md §7.1).
    clip : bool, optional
        Clip the result to [-1, 1] (default).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        The normalised command (dimensionless), a new array.
    """
    cap = check_capacities(capacities)
    t = as_float_array(tau, "tau")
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
    cap = check_capacities(capacities)
    a = as_float_array(action, "action")
    if a.shape[-1:] != (4,):
        raise ValueError(f"action must have shape (..., 4), got {a.shape}")
    if clip:
        a = np.clip(a, -1.0, 1.0)
    return a * cap


class Actuator:
    """Common interface of the actuator modes (one subclass per mode).

    Attributes
    ----------
    mode : str
        One of :data:`bauv_env.actuators.ACTUATOR_MODES`.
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

    def __init__(self, *, capacities, dt: float, substeps: int):
        self.capacities = check_capacities(capacities)
        self.dt = real("dt", dt, positive=True)  # s
        self.substeps = integer("substeps", substeps, minimum=1)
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
        s = as_float_array(state, "state")
        c = as_float_array(command, "command")
        u = as_float_array(inflow_speed, "inflow_speed")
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
        u = as_float_array(inflow_speed, "inflow_speed")
        return np.broadcast_to(self.capacities, u.shape + (4,)).copy()
