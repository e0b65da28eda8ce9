"""The reference mix and the held-out lawnmower (issue #15, item 3; docs/model.md §5.4).

Analytic derivatives; the random smooth reference's speed and acceleration bounds; every draw
within the 0.8 rule of docs/model.md §5.3; the mix's shape frequencies; a seed fixes the draw
and leaves the main stream alone; sub-env i of a vector env is the single env seeded s + i bit
for bit through autoresets; the lawnmower is never drawn; fixed references keep one table."""

from __future__ import annotations

import itertools
import math
import pickle
from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from scenario_helpers import INFO_KEYS, vector_parity

import bauv_env
from bauv_env.feasibility import path_feasibility
from bauv_env.inverse_dynamics import inverse_dynamics
from bauv_env.params import CAPACITIES, HullParams
from bauv_env.reference_mix import (
    ACCELERATION_BOUND,
    MIX_SHAPES,
    SHAPE_RANGES,
    SPEED_BOUND,
    Placed,
    ReferenceMix,
    describe_reference,
    draw_smooth,
    reference_stream,
)
from bauv_env.references import Helix, Lawnmower, SmoothRandom, feasibility, make_reference
from bauv_env.task import REFERENCE_WINDOW_STEPS, make_config
from bauv_env.vector_env import BAUVVectorEnv

MIX = ReferenceMix()
ACTUATOR = make_config().make_actuator()  # the default fins
MARGIN = 0.8  # docs/model.md §5.3


def _worst(reference, n_samples=2001):
    """(fins along the path, command range): the largest demand ratios of ``reference``."""
    fins = path_feasibility(reference, ACTUATOR, n_samples=n_samples)["worst"]
    command = float(np.max(feasibility(reference, n_samples=n_samples)["ratio"]))
    return fins, command


# -- the references ---------------------------------------------------------------------------


def _draws(n, start=0):
    return [MIX.sample(reference_stream(seed)) for seed in range(start, start + n)]


@pytest.mark.parametrize(
    "ref",
    [
        Lawnmower(),
        Lawnmower(amplitude=6.0, spacing=2.0, omega=0.05, sharpness=0.7, turn_order=1),
        *[draw_smooth(reference_stream(s)) for s in range(3)],
        *[r for r in _draws(30) if isinstance(r, Placed)][:6],
    ],
    ids=lambda r: r.name,
)
def test_derivatives_match_finite_differences(ref):
    t = np.linspace(0.5, 120.0, 97)
    h = 1e-4
    p0, v0, a0 = ref(t)
    pp, vp, _ = ref(t + h)
    pm, vm, _ = ref(t - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), v0, atol=1e-7)
    np.testing.assert_allclose((vp - vm) / (2 * h), a0, atol=1e-7)
    assert [a.shape for a in ref(1.0)] == [(3,), (3,), (3,)]
    assert p0.shape == (97, 3)


def test_lawnmower_is_a_survey_pattern():
    """Legs along x of 2A, each the next track over; the turns where x turns back; it never
    stops; it starts at the origin at mid-leg heading north."""
    ref = Lawnmower()
    assert ref.period == pytest.approx(4 * math.pi / 0.125)  # as the figure-eight's
    t = np.linspace(0.0, 3 * ref.period, 30001)
    p, v, _ = ref(t)
    np.testing.assert_allclose(ref(0.0)[0], 0.0, atol=1e-12)
    assert ref(0.0)[1][0] == pytest.approx(0.502, abs=1e-3) and abs(ref(0.0)[1][1]) < 1e-12
    assert np.abs(p[:, 0]).max() == pytest.approx(ref.amplitude, rel=1e-6)
    assert np.all(v[:, 1] >= -1e-12)  # always on to the next track, never back
    assert np.linalg.norm(v, axis=1).min() > 0.15  # the turns are flown, not stopped in
    # at each mid-leg (x = 0) the vehicle is on a track: y a multiple of the spacing
    for leg in range(6):
        y = ref(leg * math.pi / ref.omega)[0][1]
        assert y == pytest.approx(leg * ref.spacing, abs=1e-9)
    # most of the track change is made in the turns (within 30 degrees of where x turns back)
    theta = (ref.omega * t) % math.pi
    turning = np.abs(theta - math.pi / 2) < math.pi / 6
    share = np.sum(v[turning, 1]) * (t[1] - t[0]) / (6 * ref.spacing)
    assert share > 0.8
    assert np.all(p[:, 2] == 0.0)


def test_lawnmower_is_feasible_and_within_the_mix_bounds():
    """The held-out shape asks no more than the shapes the mix trains on: within 0.8 of the
    fins (0.71) and of the command range (0.44), and within the smooth reference's bounds."""
    fins, command = _worst(Lawnmower(), n_samples=8001)
    assert fins == pytest.approx(0.715, abs=0.005) and command == pytest.approx(0.445, abs=0.005)
    t = np.linspace(0.0, Lawnmower().period, 8001)
    _, v, a = Lawnmower()(t)
    assert np.all(np.abs(v).max(axis=0) <= SPEED_BOUND)
    assert np.all(np.abs(a).max(axis=0) <= ACCELERATION_BOUND)


def test_bad_lawnmowers_are_refused():
    with pytest.raises(ValueError, match=r"Lawnmower\.sharpness must be < 1"):
        Lawnmower(sharpness=1.0)
    with pytest.raises(ValueError, match=r"Lawnmower\.spacing must be > 0"):
        Lawnmower(spacing=0.0)
    with pytest.raises(TypeError, match=r"Lawnmower\.turn_order must be an int"):
        Lawnmower(turn_order=2.5)


def test_smooth_speed_and_acceleration_stay_within_the_bounds():
    """The analytic bounds (a sum over the components, for every t) are within the stated
    ones, and the sampled peaks within the analytic bounds, over 150 draws and 300 s."""
    t = np.arange(0.0, 300.0, 0.05)
    reached = []
    for seed in range(150):
        ref = draw_smooth(reference_stream(seed))
        speed, accel = ref.speed_bound(), ref.acceleration_bound()
        assert np.all(speed <= np.asarray(SPEED_BOUND) * (1 + 1e-12))
        assert np.all(accel <= np.asarray(ACCELERATION_BOUND) * (1 + 1e-12))
        p, v, a = ref(t)
        assert np.all(np.abs(v).max(axis=0) <= speed * (1 + 1e-12))
        assert np.all(np.abs(a).max(axis=0) <= accel * (1 + 1e-12))
        np.testing.assert_array_equal(ref(0.0)[0], 0.0)  # it starts at the origin
        reached.append(np.abs(a[:1200]).max(axis=0) / ACCELERATION_BOUND)
    assert np.max(reached) > 0.85  # the bounds are used, not only respected


def test_the_bounds_keep_every_corner_within_the_rule():
    """Both peaks of every axis at once, at any surge speed within the bound: the demand of
    docs/model.md §5.2 against the fins at that inflow (0.74 surge, 0.74 sway and yaw, 0.56
    heave) and against the command range (0.48, the yaw moment)."""
    vx, vy, vz = SPEED_BOUND
    u = np.linspace(-vx, vx, 121)
    cap = np.array(ACTUATOR.capacity(u), float)
    worst, command = 0.0, 0.0
    for sy, sz, *sa in itertools.product((-1.0, 1.0), repeat=5):
        vel = np.stack([u, np.full_like(u, sy * vy), np.full_like(u, sz * vz)], axis=1)
        acc = np.broadcast_to(np.array(sa) * ACCELERATION_BOUND, vel.shape)
        tau = np.abs(inverse_dynamics(HullParams(), vel, acc, np.zeros(3)))
        r = tau / cap
        worst = max(worst, r[:, 0].max(), r[:, 2].max(), np.hypot(r[:, 1], r[:, 3]).max())
        command = max(command, (tau / CAPACITIES).max())
    assert worst == pytest.approx(0.744, abs=0.005) and worst <= MARGIN
    assert command == pytest.approx(0.48, abs=0.005)


@pytest.mark.parametrize("shape", list(SHAPE_RANGES))
def test_the_periodic_shapes_are_feasible_over_their_ranges(shape):
    """Every corner of a shape's parameter ranges, over its whole period (so every phase),
    mirrored or not, within 0.8 of the fins and of the command range."""
    ranges = SHAPE_RANGES[shape]
    for values in itertools.product(*ranges.values()):
        base = make_reference(shape, **dict(zip(ranges, values, strict=True)))
        for mx, my in itertools.product((False, True), repeat=2):
            ref = Placed(base, 0.0, mx, my, duration=base.period)
            assert max(_worst(ref)) <= MARGIN, (shape, values, mx, my)


def test_every_draw_is_within_the_rule():
    for ref in _draws(150, start=1000):
        fins, command = _worst(ref, n_samples=1201)
        assert fins <= MARGIN and command <= MARGIN, describe_reference(ref)


def test_placed_at_its_nominal_values_is_the_shape():
    t = np.linspace(0.0, 60.0, 101)
    for got, want in zip(Placed(Helix())(t), Helix()(t), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-15)
    shifted = Placed(Helix(), phase=10.0, mirror_y=True)
    np.testing.assert_allclose(shifted(0.0)[0], Helix()(0.0)[0], atol=1e-15)  # same start
    np.testing.assert_allclose(shifted(5.0)[1], Helix()(15.0)[1] * [1, -1, 1], atol=1e-15)


# -- the mix ------------------------------------------------------------------------------------


def test_the_mix_draws_each_shape_and_never_the_lawnmower():
    counts = Counter()
    rng = reference_stream(0)
    for _ in range(2000):
        ref = MIX.sample(rng)
        counts[ref.name] += 1
        assert ref.period == MIX.duration == 60.0
        assert not isinstance(getattr(ref, "shape", ref), Lawnmower)
    assert set(counts) == set(MIX_SHAPES) and "lawnmower" not in counts
    for name in MIX_SHAPES:
        assert counts[name] / 2000 == pytest.approx(0.25, abs=0.04), counts
    only = ReferenceMix(weights=(0, 0, 0, 1))
    assert {only.sample(rng).name for _ in range(50)} == {"smooth"}
    assert {ReferenceMix(weights=(1, 0, 0, 0)).sample(rng).name for _ in range(50)} == {
        "lemniscate"
    }


def test_the_same_seed_draws_the_same_reference():
    for seed in (0, 5, 12345):
        a, b = MIX.sample(reference_stream(seed)), MIX.sample(reference_stream(seed))
        assert a == b
        t = np.linspace(0, 60, 7)
        for x, y in zip(a(t), b(t), strict=True):
            np.testing.assert_array_equal(x, y)
    assert len({repr(MIX.sample(reference_stream(s))) for s in range(40)}) == 40


def test_describe_reference_names_the_draw_and_its_parameters():
    d = describe_reference(Placed(Helix(amplitude=0.7), 3.0, True, False))
    assert d == {
        "name": "helix",
        "amplitude": 0.7,
        "omega": 0.15,
        "climb_rate": 0.15,
        "phase": 3.0,
        "mirror_x": True,
        "mirror_y": False,
        "duration": 60.0,
    }
    smooth = describe_reference(draw_smooth(reference_stream(1)))
    assert smooth["name"] == "smooth"
    assert {"amplitudes", "omegas", "phases", "drift", "duration"} <= set(smooth)
    assert describe_reference(Lawnmower())["spacing"] == 3.0


def test_bad_mixes_are_refused():
    with pytest.raises(ValueError, match=r"ReferenceMix\.weights must not all be 0"):
        ReferenceMix(weights=(0, 0, 0, 0))
    with pytest.raises(ValueError, match=r"ReferenceMix\.weights must be 4 finite numbers"):
        ReferenceMix(weights=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"ReferenceMix\.weights must be 4 finite numbers"):
        ReferenceMix(weights=(1.0, -1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match=r"ReferenceMix\.duration must be > 0"):
        ReferenceMix(duration=0.0)
    with pytest.raises(ValueError, match=r"reference 'mix' takes \['duration', 'weights'\]"):
        make_config("mix", omega=0.1)
    with pytest.raises(ValueError, match="cannot override a Reference instance"):
        make_config(ReferenceMix(), amplitude=2.0)
    with pytest.raises(ValueError, match=r"must be one of .*'lawnmower', 'mix'"):
        make_config("mixx")
    with pytest.raises(ValueError, match=r"SmoothRandom\.omegas must be > 0"):
        SmoothRandom(amplitudes=[[1]] * 3, omegas=[[0.0]] * 3, phases=[[0]] * 3)


# -- the envs -----------------------------------------------------------------------------------


def test_the_ids_and_their_episodes():
    for env_id, steps in (
        ("BAUV-ReferenceMix-v0", 1200),
        ("BAUV-ReferenceMixCurrent-v0", 1200),
        ("BAUV-Lawnmower-v0", 2011),
        ("BAUV-LawnmowerCurrent-v0", 2011),
    ):
        assert env_id in bauv_env.ENV_IDS and gym.spec(env_id).max_episode_steps == steps
    env = bauv_env.make("BAUV-ReferenceMix-v0", reference_kwargs={"duration": 30.0})
    assert env.spec.max_episode_steps == 600
    assert env.reset(seed=0)[1]["trajectory"].period == 30.0


def test_a_seed_fixes_the_draw_and_leaves_the_main_stream_alone():
    env = gym.make("BAUV-ReferenceMixCurrent-v0")
    _, a = env.reset(seed=3)
    assert a["trajectory"] == MIX.sample(reference_stream(3)) == env.unwrapped.reference
    _, b = env.reset(seed=3)
    assert b["trajectory"] == a["trajectory"]
    _, c = env.reset()  # unseeded: the stream continues, a new draw
    assert c["trajectory"] != a["trajectory"]
    rng = reference_stream(3)
    MIX.sample(rng)
    assert c["trajectory"] == MIX.sample(rng)
    # the current is drawn as an env with a fixed reference draws it (the main stream)
    env.reset(seed=3)
    fixed = gym.make("BAUV-LemniscateCurrent-v0")
    fixed.reset(seed=3)
    np.testing.assert_array_equal(env.unwrapped._current[:1000], fixed.unwrapped._current[:1000])


def _mix_parity(n, steps, seed, starts=None, **kwargs):
    starts = starts or ["rest"] * n
    venv = gym.make_vec(
        "BAUV-ReferenceMix-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=bauv_env.episode_steps(trajectory="mix", **kwargs),
        start=starts,
        **kwargs,
    )
    envs = [bauv_env.make("BAUV-ReferenceMix-v0", start=m, **kwargs) for m in starts]
    resets = vector_parity(venv, envs, steps, seed, keys=(*INFO_KEYS, "trajectory"))
    return venv.unwrapped, envs, resets


def test_vector_sub_env_i_is_the_single_env_over_a_whole_episode():
    """The default 60 s episodes, run past their end: the truncation, the autoreset and a new
    draw, bit for bit."""
    venv, envs, resets = _mix_parity(2, 1205, 21, current="gauss-markov", actuator="ideal")
    assert resets == 2
    assert venv.references == [e.unwrapped.reference for e in envs]


def test_vector_parity_through_many_autoresets():
    """Short episodes (a mix of 5 s), small max_error and per-sub-env starts: many draws."""
    venv, envs, resets = _mix_parity(
        4,
        420,
        7,
        starts=["rest", "on_reference", "rest", "on_reference"],
        reference_kwargs={"duration": 5.0},
        max_error=0.5,
        random_offset=0.3,
    )
    assert resets >= 12
    assert len({repr(r) for r in venv.references}) == 4


def test_a_fixed_reference_keeps_one_table_and_a_mix_a_window_each():
    venv = BAUVVectorEnv(3, "lemniscate")
    assert venv.table is not None and venv.references == [venv.config.reference] * 3
    assert venv._reference_t.shape == (18, venv.max_episode_steps + 1)
    mix = BAUVVectorEnv(2, "mix", actuator="ideal")
    assert mix.table is None and mix._reference_t.shape == (18, 2 * (REFERENCE_WINDOW_STEPS + 1))
    mix.reset(seed=0)
    for _ in range(REFERENCE_WINDOW_STEPS + 10):  # past the first window: slid on to start
        mix.step(np.zeros((2, 4), np.float32))  # at the first step beyond it
    assert list(mix._reference_k0) == [REFERENCE_WINDOW_STEPS + 1] * 2
    single = BAUVVectorEnv(1, "mix", max_episode_steps=100)  # an episode shorter than a window
    assert single._reference_t.shape == (18, 101)


def test_a_pickled_mix_env_continues_bit_for_bit():
    env = bauv_env.make("BAUV-ReferenceMix-v0", reference_kwargs={"duration": 2.0})
    env.reset(seed=4)
    actions = np.random.default_rng(0).uniform(-1, 1, (90, 4)).astype(np.float32)
    for a in actions[:10]:
        env.step(a)
    copy = pickle.loads(pickle.dumps(env))
    for a in actions[10:]:  # through resets: the reference stream continues in both
        out, out_copy = env.step(a), copy.step(a)
        assert np.array_equal(out[0], out_copy[0])
        if out[2] or out[3]:
            assert env.reset()[1]["trajectory"] == copy.reset()[1]["trajectory"]


def test_rendering_draws_each_episodes_reference():
    env = gym.make("BAUV-ReferenceMix-v0", render_mode="rgb_array")
    env.reset(seed=1)
    first = env.unwrapped._renderer
    assert first.config.reference == env.unwrapped.reference
    env.step(np.zeros(4, np.float32))
    assert env.render().std() > 0
    env.reset(seed=2)
    assert env.unwrapped._renderer is not first
    assert env.unwrapped._renderer.table is env.unwrapped.table
    assert env.render().std() > 0
    env.close()
