"""The observation: its layout, defined once with named slices, and how it is computed.

Agents decode observations by name (``layout.get(obs, "error_body")``), never by index, so the
layout can grow without breaking a controller. The env class docstring mirrors the default
layout in a table; ``tests/test_env_api.py`` checks that the two agree.

Everything here is what a real vehicle measures or is told, nothing privileged: the tracking
error and the reference's derivatives (the mission plan), heading (compass), velocity through
the water (DVL water track / flow sensor), the current (ADCP / DVL bottom minus water track;
the paper's feedforward controller measures the disturbance), and the agent's own last action.
The same function builds one observation or a batch (the vector env), so both agree exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .elementwise import SCALAR

_TWO_PI = 2 * math.pi

__all__ = [
    "Field",
    "ObservationLayout",
    "make_layout",
    "observation_components",
    "ground_velocity_body",
    "to_body",
]


@dataclass(frozen=True)
class Field:
    name: str
    size: int
    unit: str
    description: str


@dataclass(frozen=True)
class ObservationLayout:
    """Named, contiguous slices of the flat observation vector."""

    fields: tuple[Field, ...]

    @cached_property
    def size(self) -> int:
        return sum(f.size for f in self.fields)

    @cached_property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for f in self.fields:
            out[f.name] = slice(start, start + f.size)
            start += f.size
        return out

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    @cached_property
    def has_preview(self) -> bool:
        return "preview_body" in self.names

    @cached_property
    def has_current(self) -> bool:
        return "current_body" in self.names

    def get(self, observation: np.ndarray, name: str) -> np.ndarray:
        """The named part of ``observation`` (any leading batch shape)."""
        slices = self.slices
        if name not in slices:
            raise KeyError(f"observation has no field {name!r}; it has {self.names}")
        return np.asarray(observation)[..., slices[name]]

    def rows(self) -> list[tuple[str, str, str, str]]:
        """(index range, name and component, unit, description), one row per component."""
        rows, start = [], 0
        for f in self.fields:
            for i in range(f.size):
                rows.append((str(start + i), f"{f.name}[{i}]", f.unit, f.description))
            start += f.size
        return rows


def make_layout(n_preview: int = 3, observe_current: bool = True) -> ObservationLayout:
    """The layout for ``n_preview`` preview points, with or without the measured current."""
    fields = [
        Field("error_body", 3, "m", "p_ref - p in the body frame (x fwd, y stbd, z down)"),
        Field("heading_error", 1, "rad", "psi_ref - psi wrapped to [-pi, pi)"),
        Field("velocity_rel", 4, "m/s, rad/s", "[u_r, v_r, w_r, r] relative to the water"),
        Field("ref_velocity_body", 3, "m/s", "reference velocity in the body frame"),
        Field("ref_acceleration_body", 3, "m/s^2", "reference acceleration in the body frame"),
    ]
    if n_preview:
        fields.append(
            Field(
                "preview_body",
                3 * n_preview,
                "m",
                "p_ref(t + k T_p) - p for k = 1..n_preview, body frame",
            )
        )
    if observe_current:
        fields.append(Field("current_body", 3, "m/s", "measured current in the body frame"))
    fields.append(Field("previous_action", 4, "-", "the last normalised action, clipped"))
    return ObservationLayout(tuple(fields))


def to_body(vec_ned: np.ndarray, cos_psi, sin_psi) -> np.ndarray:
    """Rotate NED vectors (..., 3) into the body frame (yaw only); ``cos_psi`` and ``sin_psi``
    broadcast against ``vec_ned[..., 0]``."""
    out = np.empty(np.broadcast_shapes(np.shape(vec_ned), np.shape(cos_psi) + (1,)))
    x, y = vec_ned[..., 0], vec_ned[..., 1]
    out[..., 0] = cos_psi * x + sin_psi * y
    out[..., 1] = cos_psi * y - sin_psi * x
    out[..., 2] = vec_ned[..., 2]
    return out


def observation_components(
    layout: ObservationLayout,
    state,
    ref_pos,
    ref_vel,
    ref_acc,
    preview_pos,
    current_ned,
    previous_action,
    *,
    ops=SCALAR,
    psi_ref: float = 0.0,
) -> list:
    """The observation as a list of components in layout order.

    Written component by component, like the hull, so that one vehicle is assembled from
    Python floats (``ops=SCALAR``) and a batch from arrays of shape (N,) (``ops=ARRAY``) by the
    same IEEE operations (:mod:`bauv_env.elementwise`). ``state`` is the 8-component hull
    state [x, y, z, psi, u_r, v_r, w_r, r]; ``ref_*`` and ``current_ned`` 3 components each;
    ``preview_pos`` a sequence of ``n_preview`` such triples (absolute NED positions);
    ``previous_action`` 4 components.
    """
    x, y, z, psi = state[0], state[1], state[2], state[3]
    c, s = ops.cos(psi), ops.sin(psi)
    # Every NED vector (vx, vy, vz) enters in the body frame, R(psi)^T v =
    # [c vx + s vy, c vy - s vx, vz], written out (a helper's calls cost more than its sums).
    ex, ey = ref_pos[0] - x, ref_pos[1] - y
    vx, vy, vz = ref_vel
    ax, ay, az = ref_acc
    # one element a line (a flat list: unpacking groups costs more than the sums here)
    out = [
        c * ex + s * ey,  # error_body
        c * ey - s * ex,
        ref_pos[2] - z,
        (psi_ref - psi + math.pi) % _TWO_PI - math.pi,  # heading_error
        state[4],  # velocity_rel
        state[5],
        state[6],
        state[7],
        c * vx + s * vy,  # ref_velocity_body
        c * vy - s * vx,
        vz,
        c * ax + s * ay,  # ref_acceleration_body
        c * ay - s * ax,
        az,
    ]
    if layout.has_preview:
        for p in preview_pos:
            px, py = p[0] - x, p[1] - y
            out += (c * px + s * py, c * py - s * px, p[2] - z)
    if layout.has_current:
        cx, cy, cz = current_ned
        out += (c * cx + s * cy, c * cy - s * cx, cz)
    out += previous_action
    return out


def ground_velocity_body(layout: ObservationLayout, state, components, current_ned, *, ops=SCALAR):
    """The ground velocity in the body frame with yaw rate, nu = nu_r + R(psi)^T v_c (4 items).

    ``components`` is :func:`observation_components` of the same state: where the observation
    holds the current in the body frame, R^T v_c is read from it (the same operations, so the
    same bits, without a second cos and sin: on a batch each costs as much as eight products).
    ``components=None`` (an observation of measured values, :mod:`bauv_env.plant`) computes
    it from ``state`` and ``current_ned``.
    """
    u, v, w, r = state[4], state[5], state[6], state[7]
    if components is not None and layout.has_current:
        i = layout.slices["current_body"].start
        bx, by, bz = components[i], components[i + 1], components[i + 2]
    else:
        cx, cy, cz = current_ned
        c, s = ops.cos(state[3]), ops.sin(state[3])
        bx, by, bz = c * cx + s * cy, c * cy - s * cx, cz
    return [u + bx, v + by, w + bz, r]
