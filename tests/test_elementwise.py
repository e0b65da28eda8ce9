"""Floats and arrays through the same operations give the same bits (bauv_env.elementwise).

The single env steps one vehicle on Python floats and the vector env N vehicles on numpy
arrays; their bitwise agreement (tests/test_env_api.py) rests on the premises checked here.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bauv_env.elementwise import ARRAY, SCALAR, interp_scalar, interp_slopes

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def test_math_trig_matches_numpy_bit_for_bit():
    # The premise of SCALAR.cos/sin = math's: the same bits as numpy's on this platform.
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-10, 10, 20_000), rng.normal(0, 1e-3, 2_000), [0.0, math.pi]])
    for f, g in ((math.cos, np.cos), (math.sin, np.sin)):
        assert [f(v) for v in x.tolist()] == g(x).tolist(), f.__name__


def test_scalar_exp_is_numpys():
    x = np.random.default_rng(1).uniform(-30, 0, 5_000)
    assert [SCALAR.exp(v) for v in x.tolist()] == ARRAY.exp(x).tolist()


def bits(x) -> bytes:
    return np.float64(x).tobytes()


# Ties and signed zeros decide the sign of a zero result; NaN must propagate as numpy's does.
special = st.sampled_from([0.0, -0.0, 1.0, -1.0, math.inf, -math.inf, math.nan])


@settings(max_examples=300, deadline=None)
@given(st.one_of(finite, special), st.one_of(finite, special), st.one_of(finite, special))
def test_scalar_and_array_ops_agree_bit_for_bit(x, a, b):
    xs, arr = np.array([x]), np.array([a])
    pairs = [
        (SCALAR.minimum(x, a), ARRAY.minimum(xs, arr)),
        (SCALAR.maximum(x, a), ARRAY.maximum(xs, arr)),
        (SCALAR.where(x < a, x, a), ARRAY.where(xs < arr, xs, arr)),
        (SCALAR.copysign(a, x), ARRAY.copysign(arr, xs)),
        (SCALAR.abs(x), ARRAY.abs(xs)),
    ]
    if not (a > b):  # clip takes low <= high (or NaN bounds, which numpy propagates)
        pairs.append((SCALAR.clip(x, a, b), ARRAY.clip(xs, a, b)))
    if not x < 0:
        pairs.append((SCALAR.sqrt(x), ARRAY.sqrt(xs)))
    for scalar, array in pairs:
        assert type(scalar) is float
        assert bits(scalar) == bits(array[0])


def test_interp_scalar_is_np_interp_bit_for_bit():
    xp = np.unique(np.append(np.geomspace(0.3, 25.0, 400), 2.57))
    fp = np.sqrt(xp) + np.sin(3 * xp)  # any table
    lists = (xp.tolist(), fp.tolist(), interp_slopes(xp, fp))
    rng = np.random.default_rng(2)
    x = np.concatenate(
        [rng.uniform(0.0, 30.0, 20_000), xp, np.nextafter(xp, 0), np.nextafter(xp, 99), [-1, 99]]
    )
    assert [interp_scalar(v, *lists) for v in x.tolist()] == np.interp(x, xp, fp).tolist()
    assert math.isnan(interp_scalar(math.nan, *lists))


@pytest.mark.parametrize("x", [0.3, 25.0, 0.1, 30.0])
def test_interp_scalar_clamps_at_the_ends_like_numpy(x):
    xp, fp = [0.3, 1.0, 25.0], [2.0, 3.0, 5.0]
    assert interp_scalar(x, xp, fp, interp_slopes(xp, fp)) == np.interp(x, xp, fp)
