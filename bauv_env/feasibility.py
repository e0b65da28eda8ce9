"""Can the fins fly a reference? Its force demand against the actuator's capacity along the path.

:func:`bauv_env.references.feasibility` compares a reference's peak demand with the nominal
capacities [100 N, 50 N, 50 N, 1 N m] (docs/model.md §5.3). The fins' capacity depends on the
inflow speed, so this module compares the two at every instant instead: the demand tau(t) of
the inverse dynamics (heading held at 0, docs/model.md §5.2) against ``actuator.capacity`` at
the relative surge speed of that instant, u_r(t) = v_x(t) - V_c,x. Sway and yaw share the
dorsal strokes, so for the fins they are judged together, (tau_Y / cap_Y)^2 +
(tau_N / cap_N)^2 <= 1 (docs/model.md §7.2). The ratios are the largest over one period.
"""

from __future__ import annotations

import math

import numpy as np

from .references import Reference, force_demand

__all__ = ["path_feasibility", "largest_omega"]


def path_feasibility(
    reference: Reference,
    actuator,
    *,
    hull=None,
    current_ned=(0.0, 0.0, 0.0),
    n_samples: int = 8001,
) -> dict:
    """Largest demand/capacity ratio per channel along one period of ``reference``.

    Returns {"ratio": (4,) [tau_X, tau_Y, tau_Z, tau_N], "sway_yaw": the joint ratio
    sqrt((tau_Y/cap_Y)^2 + (tau_N/cap_N)^2), "worst": the largest of tau_X, tau_Z and the
    joint one, "at_speed": the surge inflow (m/s) where tau_X's ratio peaks, "feasible":
    worst <= 1}. The reverse surge capacity is ``reverse_thrust_ratio`` times the forward one.
    """
    period = reference.period if math.isfinite(reference.period) else 60.0
    t = np.linspace(0.0, period, n_samples)
    tau = force_demand(reference, t, hull=hull, current_ned=current_ned)
    _, vel, _ = reference(t)
    u_r = vel[:, 0] - float(np.asarray(current_ned, float)[0])
    cap = np.array(actuator.capacity(u_r), float)
    reverse = getattr(getattr(actuator, "caudal", None), "reverse_thrust_ratio", 1.0)
    cap[:, 0] = np.where(tau[:, 0] < 0, reverse * cap[:, 0], cap[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(np.abs(tau) > 0, np.abs(tau) / cap, 0.0)
    joint = np.hypot(r[:, 1], r[:, 3])
    ratio = r.max(axis=0)
    worst = float(max(ratio[0], ratio[2], joint.max()))
    return {
        "ratio": ratio,
        "sway_yaw": float(joint.max()),
        "worst": worst,
        "at_speed": float(u_r[np.argmax(r[:, 0])]),
        "feasible": worst <= 1.0,
    }


def largest_omega(make_ref, actuator, *, margin: float = 0.8, low=0.01, high=1.0, **kwargs):
    """Largest omega (rad/s) with :func:`path_feasibility` worst <= ``margin`` (bisection;
    ``make_ref(omega)`` builds the reference; the demand grows with omega)."""
    if path_feasibility(make_ref(low), actuator, **kwargs)["worst"] > margin:
        return low
    for _ in range(40):
        mid = 0.5 * (low + high)
        if path_feasibility(make_ref(mid), actuator, **kwargs)["worst"] <= margin:
            low = mid
        else:
            high = mid
    return low
