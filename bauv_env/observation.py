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

__all__ = ["Field", "ObservationLayout", "make_layout", "observation_components", "to_body"]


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
    trig=math,
    psi_ref: float = 0.0,
) -> list:
    """The observation as a list of components in layout order.

    Written component by component, like the hull, so that one vehicle is assembled from
    Python floats (``trig=math``) and a batch from arrays of shape (N,) (``trig=numpy``) by the
    same IEEE operations. ``state`` is the 8-component hull state [x, y, z, psi, u_r, v_r, w_r,
    r]; ``ref_*`` and ``current_ned`` 3 components each; ``preview_pos`` a sequence of
    ``n_preview`` such triples (absolute NED positions); ``previous_action`` 4 components.
    """
    x, y, z, psi = state[0], state[1], state[2], state[3]
    c, s = trig.cos(psi), trig.sin(psi)

    def body(vx, vy, vz):
        return [c * vx + s * vy, c * vy - s * vx, vz]

    names = layout.names
    out = body(ref_pos[0] - x, ref_pos[1] - y, ref_pos[2] - z)
    out.append((psi_ref - psi + math.pi) % (2 * math.pi) - math.pi)
    out.extend(state[4:8])
    out.extend(body(*ref_vel))
    out.extend(body(*ref_acc))
    if "preview_body" in names:
        for p in preview_pos:
            out.extend(body(p[0] - x, p[1] - y, p[2] - z))
    if "current_body" in names:
        out.extend(body(*current_ned))
    out.extend(previous_action)
    return out
