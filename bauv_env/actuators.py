"""Actuators: normalised generalized-force command -> fin forces on the hull.

The one place where scaling, saturation and fin dynamics live (docs/model.md §7); the env and
the classical agents share it. A command a in [-1, 1]^4 asks for the generalized force
tau = a * capacities on [tau_X (N), tau_Y (N), tau_Z (N), tau_N (N m)] (docs/model.md §7.1).
What the vehicle receives depends on the mode:

``"ideal"``
    tau = clip(a) * capacities on every hull sub-step: the paper's idealisation, no state.
``"fins"`` (the default)
    Fins inside their physics (docs/model.md §7.4, §7.7), cycle-averaged:

    * tau_X: the caudal fin (forward, or vectored reverse thrust at ``reverse_thrust_ratio``);
    * tau_Y and tau_N: the dorsal pair. Each fin's stroke is vectored; the pair delivers
      (tau_Y / cap_Y, tau_N / cap_N) anywhere in the unit disc (the lateral components add,
      the fore-aft ones at -+ ``yaw_lever_arm`` make the moment); a demand outside it is
      scaled back onto the circle (docs/model.md §7.2);
    * tau_Z: the heave pair, a horizontal copy of the dorsal pair.

    Each fin flaps with the stroke of its envelope (:mod:`bauv_env.fin_kinematics`): at each
    inflow speed the heave-pitch stroke of most mean thrust with the peak effective angle of
    attack <= ``alpha_max`` (20 deg), the drive force and moment within the paper's
    F_a = 127 N and tau_a = 10.16 N m (caudal; dorsal scaled by area), heave <= 0.75 chord,
    pitch <= 45 deg and, where Garrick's linear theory gives the thrust (|u_r| >= 2 m/s),
    Strouhal <= 0.6; below 2 m/s a nonlinear quasi-steady blade-element model with the
    momentum-theory inflow gives it. The capacity is tabulated against |u_r| (shipped with the
    package, :mod:`bauv_env.fin_tables`): caudal 40.5 N at rest, 69.1 N at 1 m/s, 45.5 N at
    2 m/s, 47.2 N at the 2.57 m/s cruise (docs/model.md §7.4). A channel's demand d (the
    fraction of its present capacity the command asks for, |d| <= 1) is made by the stroke
    scaled so that its mean force is d times the capacity: the signed amplitude fraction
    A = sqrt(|d|) (the state) follows its target with the first-order lag T_a =
    amplitude_lag_cycles / f_max, and the force is capacity(|u_r|) A|A|.
    ``FinActuator.operating_point`` gives each fin's kinematics and loads.
``"fins-resolved"``
    The same strokes, with the force on each hull sub-step the sub-step mean of the stroke's
    instantaneous thrust (Garrick's mean and second harmonic, or the quasi-steady waveform),
    the flapping phases in the state (docs/model.md §7.5).
``"fins-linear"``, ``"fins-linear-resolved"``
    The previous default, kept so that results can be compared (docs/model.md §7.6): each
    channel a foil in pure heave at f_max, Garrick's thrust at any amplitude,

        tau = capacity_nom * r(U) * A |A|,   r(U) = |C(k(U))|^2 / |C(k(U_nom))|^2,

    with h0_max making the nominal capacity at the paper's cruise U_nom = 2.57 m/s
    (0.0720 m caudal, 0.0491 m per dorsal fin), capacity min(1, r) times nominal (84.0 N,
    35.4 N, 35.4 N, 0.707 N m at |u_r| <= 0.3 m/s, the clamp ``min_inflow``). Sway and yaw are
    independent strokes. Outside what the theory and the paper's actuators allow: at nominal
    capacity the caudal fin's angle of attack is about 53 deg and its drive force about 521 N.
    ``"fins-linear-resolved"`` integrates the 3rd-order Theodorsen filter driven by the
    downwash h'(t) (RK4) and averages Garrick's instantaneous pure-heave thrust over each hull
    sub-step.

The fins' oscillating lateral lift (zero mean) is not applied to the hull.

Where each piece lives: the interface, the normalisation and ``"ideal"`` in
:mod:`bauv_env.actuator_base`; ``"fins"`` and ``"fins-resolved"`` in
:mod:`bauv_env.fin_actuators` (their strokes in :mod:`bauv_env.fin_kinematics`, the tables in
:mod:`bauv_env.fin_tables`, the kinematics behind a table value in
:mod:`bauv_env.fin_operating_point`); the linear modes in :mod:`bauv_env.fin_linear_actuators`
(Garrick's gain from :mod:`bauv_env.fins`, the filter's RK4 from :mod:`bauv_env.theodorsen`);
this module builds them (:func:`make_actuator`) and re-exports them. Every function returns new
arrays and never mutates its inputs.
"""

from __future__ import annotations

from .actuator_base import Actuator, IdealActuator, check_fin_params, denormalize, normalize
from .fin_actuators import _DEFAULT_CAUDAL, _DEFAULT_DORSAL, FinActuator, ResolvedFinActuator
from .fin_linear_actuators import (
    MAX_INFLOW,
    NOMINAL_INFLOW,
    LinearFinActuator,
    LinearResolvedFinActuator,
)
from .params import CAPACITIES, CaudalFinParams, DorsalFinParams
from .validation import choice

__all__ = [
    "ACTUATOR_MODES",
    "NOMINAL_INFLOW",
    "MAX_INFLOW",
    "Actuator",
    "IdealActuator",
    "FinActuator",
    "ResolvedFinActuator",
    "LinearFinActuator",
    "LinearResolvedFinActuator",
    "make_actuator",
    "ACTUATOR_CLASSES",
    "normalize",
    "denormalize",
]

# The mode table: one entry per actuator model, ``actuator="name"`` for every env id. A fin
# model's class takes (caudal, dorsal, rho, capacities, dt, substeps) keywords.
ACTUATOR_CLASSES: dict[str, type[Actuator]] = {
    "fins": FinActuator,
    "ideal": IdealActuator,
    "fins-resolved": ResolvedFinActuator,
    "fins-linear": LinearFinActuator,
    "fins-linear-resolved": LinearResolvedFinActuator,
}
ACTUATOR_MODES = tuple(ACTUATOR_CLASSES)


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
    mode : {"fins", "ideal", "fins-resolved", "fins-linear", "fins-linear-resolved"}
        See the module docstring.
    caudal : CaudalFinParams, optional
        The caudal fin (tau_X).
    dorsal : DorsalFinParams, optional
        One dorsal fin; the pair gives tau_Y and tau_N, its horizontal copy tau_Z.
    rho : float, optional
        Water density, kg/m^3.
    capacities : array_like, shape (4,), optional
        Nominal capacities [N, N, N, N m] at the nominal inflow (2.57 m/s); a command of 1
        asks for these. Default [100, 50, 50, 1] (docs/model.md §7.1).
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
        For an unknown mode (the message lists the modes and, when one is close, the nearest)
        or bad values.
    """
    if not isinstance(mode, str):
        raise TypeError(f"mode must be a str, one of {ACTUATOR_MODES}, got {mode!r}")
    choice("mode", mode, ACTUATOR_MODES)
    if mode == "ideal":
        check_fin_params(caudal, dorsal)
        return IdealActuator(capacities=capacities, dt=dt, substeps=substeps)
    return ACTUATOR_CLASSES[mode](
        caudal=caudal, dorsal=dorsal, rho=rho, capacities=capacities, dt=dt, substeps=substeps
    )
