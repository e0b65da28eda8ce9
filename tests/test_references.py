"""References: analytic derivatives, shapes, and the feasibility numbers of docs/model.md §5.3."""

import math

import numpy as np
import pytest

from bauv_env.hull import HullModel
from bauv_env.inverse_dynamics import inverse_dynamics
from bauv_env.params import HullParams
from bauv_env.references import (
    REFERENCES,
    CallableReference,
    Helix,
    Lemniscate,
    PaperLemniscate,
    feasibility,
    force_demand,
    make_reference,
    max_time_scale,
)


@pytest.mark.parametrize("name", list(REFERENCES))
def test_derivatives_match_finite_differences(name):
    ref = make_reference(name)
    t = np.linspace(0.5, 80.0, 50)
    h = 1e-4
    p0, v0, a0 = ref(t)
    pp, vp, _ = ref(t + h)
    pm, vm, _ = ref(t - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), v0, atol=1e-7)
    np.testing.assert_allclose((vp - vm) / (2 * h), a0, atol=1e-7)
    assert p0.shape == (50, 3)
    assert [a.shape for a in ref(1.0)] == [(3,), (3,), (3,)]


def test_paper_literal_is_a_parabola():
    # docs/model.md §5.1, §12
    ref = PaperLemniscate()
    p, _, _ = ref(np.linspace(0, 200, 2001))
    A = ref.amplitude
    assert np.max(np.abs(p[:, 0] - (A - 2 * p[:, 1] ** 2 / A))) <= 1e-12


def test_figure_eight_passes_through_the_origin():
    ref = Lemniscate()
    for k in range(4):
        p, _, _ = ref(k * 2 * math.pi / ref.omega)
        np.testing.assert_allclose(p, 0.0, atol=1e-12)
    assert ref.period == pytest.approx(100.531, abs=1e-3)  # 4 pi / 0.125
    assert Lemniscate(omega=0.15).period == pytest.approx(83.776, abs=1e-3)
    assert Helix().period == pytest.approx(41.888, abs=1e-3)


def test_feasibility_regression_numbers():
    # docs/model.md §5.3 (here with the linear surge drag, psi = 0)
    fast = feasibility(Lemniscate(omega=1.0), surge_quadratic=False)["peak"]
    np.testing.assert_allclose(fast[[0, 1, 3]], [2009.9, 699.1, 30.0], atol=0.05)
    slow = feasibility(Lemniscate(omega=0.15), surge_quadratic=False)
    np.testing.assert_allclose(slow["peak"][[0, 1, 3]], [46.1, 19.7, 0.675], atol=0.05)
    assert slow["feasible"]
    helix = feasibility(Helix(omega=1.0, climb_rate=1.0), surge_quadratic=False)["peak"]
    np.testing.assert_allclose(helix, [402.0, 556.5, 32.05, 24.0], atol=0.05)
    helix = feasibility(Helix(), surge_quadratic=False)["peak"]
    np.testing.assert_allclose(helix, [9.2, 13.4, 4.81, 0.54], atol=0.05)


def test_max_time_scale():
    # docs/model.md §5.3: binding channel tau_N, 0.163 (lemniscate) and 0.183 (helix)
    assert max_time_scale("lemniscate", surge_quadratic=False) == pytest.approx(0.163, abs=1e-3)
    assert max_time_scale("helix", surge_quadratic=False) == pytest.approx(0.183, abs=1e-3)


@pytest.mark.parametrize("name", ["lemniscate", "helix"])
def test_force_demand_is_the_plants_inverse_dynamics(name):
    """The demand is the one inverse dynamics, and the plant driven by it accelerates along
    the reference (psi = 0, r = 0: body axes are NED, the current is constant)."""
    ref, t, current = make_reference(name), np.linspace(0.0, 80.0, 401), (0.1, 0.3, 0.0)
    tau = force_demand(ref, t, current_ned=current)
    _, vel, acc = ref(t)
    np.testing.assert_array_equal(tau, inverse_dynamics(HullParams(), vel, acc, current))
    nu_r = np.concatenate([vel - np.array(current), np.zeros((t.size, 1))], axis=1)
    got = HullModel(HullParams()).acceleration(nu_r, tau)
    np.testing.assert_allclose(got[:, :3], acc, atol=1e-14)
    np.testing.assert_allclose(got[:, 3], 0.0, atol=1e-14)  # the heading is held


def test_cross_current_raises_the_sway_demand():
    still = feasibility(Lemniscate())["peak"][1]
    crossed = feasibility(Lemniscate(), current_ned=(0.0, 0.3, 0.0))["peak"][1]
    assert crossed == pytest.approx(still + 32.05 * 0.3, rel=0.05)


def test_bad_references():
    with pytest.raises(ValueError, match="lemniscate"):
        make_reference("lemniscat")
    with pytest.raises(ValueError, match="omega"):
        Lemniscate(omega=-1.0)
    with pytest.raises(ValueError, match="takes"):
        make_reference("helix", radius=3)
    with pytest.raises(TypeError):
        CallableReference(42)
    with pytest.raises(ValueError, match="shape"):
        CallableReference(lambda t: (np.zeros(2), np.zeros(3), np.zeros(3)))
