"""A policy network's output with the same bits for one observation and for any batch.

Why. stable-baselines3 evaluates a policy with torch's matrix products, and these give a row
of a batch other last bits than the same row alone: MKL's sgemm (a batch) and sgemv (one
row) sum in different orders, and sgemm's order changes with the batch size too (measured with
torch 2.13: every row of batches of 2 to 1024 differed from its lone evaluation). One float32
action that differs in its last bit sends an episode along another trajectory, so a batched
evaluation of SB3's ``predict`` cannot reproduce the one-env evaluation.

What. :class:`ExactMLP` evaluates a stack of dense layers so that each layer's output is
``float32(float64(exact W x + b))``: the exact value of the float32 layer, rounded to float64
and then to float32. That depends on the row alone, never on the order in which a matrix
product sums, so a row gets the same output alone or in any batch, and it is at least as
accurate as torch's float32 product (within one float32 rounding of the exact value).

How. ``W x + b`` is computed in float64 by numpy's matrix product (BLAS: fast, any order of
summation). The products of two float32 numbers are exact in float64, so whatever order the
sum of the n = d + 1 terms took, it is within ``(n - 1) u / (1 - (n - 1) u) * sum_j |w_j x_j|``
of the exact value, u = 2^-53 (Higham 2002, Accuracy and Stability of Numerical Algorithms,
§3.1), and ``sum_j |w_j x_j| <= ||w|| ||x|| + |b|`` (Cauchy-Schwarz). Where every value within
that bound (widened to cover the rounding to float64 and of the bound itself) rounds to one
float32, that float32 is the layer's output; float32 rounding is monotone, so the exact value
rounds to it too. The rare element whose interval holds a float32 rounding boundary (about
one in 10^4 for a 128-wide layer) is summed exactly (:func:`math.fsum`) and rounded.

Activations are applied elementwise in float32 by numpy, whose tanh gives the same bits for
an element wherever it sits in an array (tested). Only ``tanh`` and ``relu`` are known
(:data:`ACTIVATIONS`); a caller with another activation keeps its own path.

numpy only: the weights are handed over as arrays (:class:`agents.learned.LearnedAgent` reads
them from the SB3 policy). :class:`SquashedMLP` is SAC's deterministic action on top: the tanh
of the actor's mean and SB3's rescaling to the action space, both elementwise in float32.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ACTIVATIONS", "ExactDense", "ExactMLP", "SquashedMLP"]

#: Elementwise activations by name, on float32 arrays.
ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, np.float32(0.0)),
}

_U = 2.0**-53  # unit roundoff of float64


class ExactDense:
    """One dense layer ``x W^T + b`` whose output is ``float32(float64(exact value))``.

    Parameters
    ----------
    weight : array_like, shape (h, d), float32 (torch's ``Linear.weight`` layout)
    bias : array_like, shape (h,), float32
    """

    def __init__(self, weight, bias):
        self.weight = np.array(weight, dtype=np.float32)
        self.bias = np.array(bias, dtype=np.float32)
        if self.weight.ndim != 2 or self.bias.shape != self.weight.shape[:1]:
            raise ValueError(
                f"weight must be (h, d) and bias (h,), got {self.weight.shape} and "
                f"{self.bias.shape}"
            )
        self._w = self.weight.astype(np.float64)  # (h, d)
        self._wt = np.ascontiguousarray(self._w.T)  # (d, h), for the product
        self._b = self.bias.astype(np.float64)
        self._w_norm = np.sqrt(np.sum(self._w * self._w, axis=1))  # ||w|| per output
        # |b| and a floor that keeps the interval open where everything is 0
        self._b_abs = np.abs(self._b) + 2.0**-900
        # the radius per unit of (||w|| ||x|| + |b| + |s|): twice what the sum of d + 1
        # exact terms in any order, the rounding to float64, the rounding of this bound and
        # of s -/+ radius need, with n = d + 1 terms: (n + 1) u each
        self._scale = 2.0 * (self.weight.shape[1] + 3) * _U

    @property
    def shape(self) -> tuple[int, int]:
        return self.weight.shape

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(N, d) float32 in, (N, h) float32 out, each row as it would be alone."""
        x64 = x.astype(np.float64)
        s = x64 @ self._wt  # any order of summation; each product w_j x_j is exact
        s += self._b
        # sum_j |w_j x_j| + |b| <= ||x|| ||w|| + |b| (Cauchy-Schwarz)
        radius = np.multiply.outer(np.sqrt(np.einsum("ij,ij->i", x64, x64)), self._w_norm)
        radius += self._b_abs
        radius += np.abs(s)
        radius *= self._scale
        out = s.astype(np.float32)
        unsure = (s - radius).astype(np.float32) != (s + radius).astype(np.float32)
        if unsure.any():  # a float32 rounding boundary within reach: sum exactly
            h = out.shape[1]
            for row, col in (divmod(int(i), h) for i in np.flatnonzero(unsure)):
                terms = (x64[row] * self._w[col]).tolist()  # exact products
                out[row, col] = np.float32(math.fsum([*terms, self._b[col]]))
        return out


class ExactMLP:
    """Dense layers (:class:`ExactDense`) with one activation after each but the last.

    Parameters
    ----------
    layers : sequence of (weight, bias)
        Each weight (h, d) and bias (h,), float32; the last layer has no activation.
    activation : str
        A key of :data:`ACTIVATIONS`, applied after every layer but the last.
    """

    def __init__(self, layers, activation: str = "tanh"):
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.layers = [ExactDense(weight, bias) for weight, bias in layers]
        if not self.layers:
            raise ValueError("an ExactMLP needs at least one layer")
        for before, after in zip(self.layers[:-1], self.layers[1:], strict=True):
            if after.shape[1] != before.shape[0]:
                raise ValueError(
                    f"layer shapes do not chain: {before.shape[0]} outputs into {after.shape[1]} "
                    "inputs"
                )

    @property
    def in_features(self) -> int:
        return self.layers[0].shape[1]

    def __call__(self, x) -> np.ndarray:
        """The output (N, out) float32 of a batch (N, in) of float32 inputs."""
        y = np.asarray(x, dtype=np.float32)
        if y.ndim != 2 or y.shape[1] != self.in_features:
            raise ValueError(f"input must have shape (N, {self.in_features}), got {y.shape}")
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            y = layer(y)
            if i < last:
                y = self._act(y)
        return y


class SquashedMLP:
    """SAC's deterministic action: ``unscale(tanh(mu(x)))``, each row as it would be alone.

    ``mu`` is an :class:`ExactMLP` (the actor's hidden layers and its ``mu`` layer); the tanh
    and the rescaling from [-1, 1] to [low, high] are elementwise float32 operations, written
    as SB3's ``BasePolicy.unscale_action`` writes them (``low + 0.5 (a + 1) (high - low)``), so
    a row's action depends on that row alone.

    Parameters
    ----------
    mlp : ExactMLP
        The actor's mean (before the tanh).
    low, high : array_like, float32
        The action space's bounds.
    """

    def __init__(self, mlp: ExactMLP, low, high):
        self.mlp = mlp
        self.low = np.asarray(low, dtype=np.float32)
        self.high = np.asarray(high, dtype=np.float32)
        if self.low.shape != (mlp.layers[-1].shape[0],) or self.high.shape != self.low.shape:
            raise ValueError(
                f"the action bounds must have shape ({mlp.layers[-1].shape[0]},), got "
                f"{self.low.shape} and {self.high.shape}"
            )

    @property
    def in_features(self) -> int:
        return self.mlp.in_features

    def __call__(self, x) -> np.ndarray:
        """The actions (N, out) float32 of a batch (N, in) of float32 inputs."""
        squashed = np.tanh(self.mlp(x))
        return self.low + (np.float32(0.5) * (squashed + np.float32(1.0)) * (self.high - self.low))
