"""Discrete state-space controllers for n SISO channels, run on batches with output limits.

:class:`DiscreteLTIController` runs the discretised H-infinity designs
(:meth:`controllers.hinf_synthesis.HinfDesign.controller`,
:meth:`controllers.hinf.TrackingHinf.controller`), or any controller given as discrete
(A, B, C, D), with back-calculation anti-windup at the limits.
"""

from __future__ import annotations

import numpy as np

from .models import channel_limits

__all__ = ["DiscreteLTIController", "batch_mask"]


def batch_mask(mask, batch_shape, what: str) -> np.ndarray:
    """``mask`` as bools of ``batch_shape`` (the rows of a batch of controllers to restart),
    else ValueError naming ``what`` holds that batch shape."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != tuple(batch_shape):
        raise ValueError(
            f"mask must have the batch shape {tuple(batch_shape)} of {what}, got shape {mask.shape}"
        )
    return mask


class DiscreteLTIController:
    """Discrete state-space controllers for n SISO channels, batched over leading shapes.

    Each row of a batch is a controller of its own: its output has the same bits as that row
    run alone (measured for the H-infinity designs, tests/test_batched_evaluation.py: numpy's
    einsum sums each row's state products in the same order whatever the batch).

    ``x_{k+1} = A x_k + B e_k + L (u_k - v_k)``, ``v_k = C x_k + D e_k``,
    ``u_k = clip(v_k, u_min, u_max)``, per channel.

    Parameters
    ----------
    A : array_like, shape (n, k, k) or (k, k)
    B : array_like, shape (n, k) or (k,) / (k, 1)
    C : array_like, shape (n, k) or (k,) / (1, k)
    D : array_like, shape (n,) or scalar
        Channels of lower order are padded with decoupled zero states (see :meth:`stack`).
    u_min, u_max : float or array_like of n, optional
        Output limits (physical units).
    aw : array_like, shape (n, k) or (k,), optional
        Anti-windup (back-calculation) vectors L; default 0. For a controller whose last state
        is an integrator producing the output (as
        :func:`controllers.hinf_synthesis.design_hinf` builds with ``integral_action=True``),
        L = e_last clamps that integrator at the limit.
    """

    def __init__(self, A, B, C, D, *, u_min=None, u_max=None, aw=None):
        A = np.asarray(A, dtype=float)
        if A.ndim == 2:
            A = A[None]
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A must have shape (n, k, k) or (k, k), got {np.shape(A)}")
        n, k, _ = A.shape
        B = self._vec("B", B, n, k)
        C = self._vec("C", C, n, k)
        D = np.asarray(D, dtype=float).reshape(-1)
        if D.size == 1:
            D = np.full(n, D[0])
        if D.shape != (n,):
            raise ValueError(f"D must have {n} entries, got shape {np.shape(D)}")
        L = np.zeros((n, k)) if aw is None else self._vec("aw", aw, n, k)
        for name, arr in (("A", A), ("B", B), ("C", C), ("D", D), ("aw", L)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite")
        self.A, self.B, self.C, self.D, self.aw = A, B, C, D, L
        self.u_min = channel_limits("u_min", u_min, n, -np.inf)
        self.u_max = channel_limits("u_max", u_max, n, np.inf)
        if np.any(self.u_min >= self.u_max):
            raise ValueError(f"u_min must be < u_max, got {self.u_min!r} and {self.u_max!r}")
        self.reset()

    @staticmethod
    def _vec(name, value, n, k):
        arr = np.asarray(value, dtype=float)
        if arr.size == n * k:
            return arr.reshape(n, k)
        raise ValueError(f"{name} must have {n}x{k} entries, got shape {arr.shape}")

    @classmethod
    def stack(cls, systems, *, u_min=None, u_max=None, aw=None):
        """Stack SISO discrete systems ``(A, B, C, D)`` of any orders into one runner.

        Lower-order channels get extra states with A = B = C = 0 (never excited).
        """
        systems = [tuple(np.atleast_2d(np.asarray(a, dtype=float)) for a in s) for s in systems]
        if not systems:
            raise ValueError("systems must not be empty")
        n = len(systems)
        k = max(max(s[0].shape[0] if s[0].size else 0 for s in systems), 1)
        A = np.zeros((n, k, k))
        B = np.zeros((n, k))
        C = np.zeros((n, k))
        D = np.zeros(n)
        L = np.zeros((n, k))
        for i, (a, b, c, d) in enumerate(systems):
            m = b.size
            A[i, :m, :m] = a.reshape(m, m)
            B[i, :m] = b.reshape(m)
            C[i, :m] = c.reshape(m)
            D[i] = d.item()
            if aw is not None and aw[i] is not None:
                L[i, :m] = np.asarray(aw[i], dtype=float).reshape(m)
        return cls(A, B, C, D, u_min=u_min, u_max=u_max, aw=L)

    @property
    def n(self) -> int:
        """Number of channels."""
        return self.A.shape[0]

    def reset(self, mask=None) -> None:
        """Zero the controller states (the shape is taken from the next error).

        With ``mask`` (bools of the batch shape, the leading shape of the errors), only the
        rows where it is true are zeroed: a batch of independent controllers, each restarted
        when its episode ends.
        """
        if mask is not None and self.state is not None:
            mask = batch_mask(mask, self.state.shape[:-2], "this controller's state")
            self.state[mask] = 0.0
            return
        self.state = None

    def update(self, error) -> np.ndarray:
        """Advance one step; ``error`` has shape (..., n); returns u of shape (..., n)."""
        e = np.asarray(error, dtype=float)
        if e.ndim == 0 or e.shape[-1] != self.n:
            raise ValueError(f"error must have shape (..., {self.n}), got shape {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ValueError(f"error must be finite, got {e!r}")
        if self.state is None:
            self.state = np.zeros(e.shape + (self.A.shape[1],))
        elif self.state.shape[:-1] != e.shape:
            raise ValueError(
                f"error has shape {e.shape} but the state was made for {self.state.shape[:-1]};"
                " call reset() to change the batch shape"
            )
        x = self.state
        v = np.einsum("nk,...nk->...n", self.C, x) + self.D * e
        u = np.clip(v, self.u_min, self.u_max)
        self.state = (
            np.einsum("nij,...nj->...ni", self.A, x)
            + self.B * e[..., None]
            + self.aw * (u - v)[..., None]
        )
        return u
