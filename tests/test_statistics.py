"""agents.statistics: interval estimates over training seeds (Agarwal et al. 2021, rliable).

Each test checks a number against an independent reference (scipy, numpy, normal theory, a
hand count) or a property that a wrong implementation would break: the direction of "better",
the resampling of tasks, the pairing of episodes, the errors before any work. The module's
vectorised bootstrap is checked against the rliable route it reproduces (kept here as the
reference: rliable's get_interval_estimates and arch's conf_int, resample by resample) and
against numbers pinned from that route.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import warnings

import matplotlib
import numpy as np
import pytest
import scipy.stats

from agents import statistics as st

matplotlib.use("Agg")

REPS = 500  # enough for the checks below, a fraction of a second per agent


def _rng(seed=0):
    return np.random.default_rng(seed)


def test_importing_the_module_does_not_import_rliable():
    code = (
        "import sys, agents.statistics; "
        "bad = [m for m in ('rliable', 'arch', 'statsmodels', 'seaborn', 'matplotlib') "
        "if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@pytest.mark.parametrize("shape", [(4, 25), (3, 8), (1, 40), (8, 1)])
def test_point_estimates_match_independent_references(shape):
    x = _rng(1).lognormal(size=shape)  # skewed: the mean, IQM and median differ
    e = st.interval_estimates({"a": x}, reps=REPS)["a"]
    assert x.size % 4 == 0
    assert e["iqm"] == pytest.approx(scipy.stats.trim_mean(x.ravel(), 0.25), rel=1e-12)
    flat = np.sort(x.ravel())  # the middle half by hand
    assert e["iqm"] == pytest.approx(flat[x.size // 4 : x.size - x.size // 4].mean(), rel=1e-12)
    assert e["mean"] == pytest.approx(np.mean(x), rel=1e-12)
    assert e["median"] == pytest.approx(np.median(x.mean(axis=0)), rel=1e-12)  # of task means
    assert (e["runs"], e["tasks"]) == shape
    assert e["iqm"] != pytest.approx(e["mean"], rel=1e-3)  # they are different statistics


def test_the_same_seed_gives_the_same_intervals_and_another_seed_close_ones():
    rng = _rng(2)
    scores = {"ppo": rng.normal(size=(5, 30)), "pid": rng.normal(1.0, 0.5, size=(1, 30))}
    # the legacy global generator on purpose: rliable draws from it, the module must not disturb it
    np.random.seed(123)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    a = st.interval_estimates(scores, reps=REPS, seed=7)
    after = np.random.get_state()[1]  # noqa: NPY002
    np.testing.assert_array_equal(before, after)  # the caller's global stream is left alone
    np.random.seed(999)  # noqa: NPY002 - a different global state changes nothing
    b = st.interval_estimates(scores, reps=REPS, seed=7)
    assert a == b
    # an agent's interval does not depend on the others in the dict or their order
    alone = st.interval_estimates({"pid": scores["pid"]}, reps=REPS, seed=7)
    assert alone["pid"] == a["pid"]
    c = st.interval_estimates(scores, reps=REPS, seed=8)
    for agent in scores:
        for key in ("mean", "iqm", "median"):
            lo_a, hi_a = a[agent][f"{key}_interval"]
            lo_c, hi_c = c[agent][f"{key}_interval"]
            assert (lo_a, hi_a) != (lo_c, hi_c)
            width = hi_a - lo_a
            assert abs(lo_a - lo_c) < 0.2 * width and abs(hi_a - hi_c) < 0.2 * width
            assert a[agent][key] == c[agent][key]  # the point does not depend on the seed


def test_intervals_contain_the_point_estimates():
    rng = _rng(3)
    scores = {"a": rng.normal(size=(5, 40)), "b": rng.gamma(2.0, size=(3, 40))}
    for row in st.interval_estimates(scores, reps=REPS).values():
        for key in ("mean", "iqm", "median"):
            low, high = row[f"{key}_interval"]
            assert low < row[key] < high


def test_the_mean_interval_of_a_large_normal_sample_is_the_normal_theory_interval():
    x = _rng(4).normal(10.0, 3.0, size=2000)
    mean, (low, high) = st.mean_interval(x, reps=4000)
    half = 1.96 * x.std() / np.sqrt(x.size)  # the bootstrap's variance is the plug-in one
    assert mean == pytest.approx(x.mean(), rel=1e-12)
    width = 2 * half
    assert abs(low - (x.mean() - half)) < 0.05 * width
    assert abs(high - (x.mean() + half)) < 0.05 * width
    # and a 50 % interval is narrower, in proportion to the normal quantiles
    _, (lo50, hi50) = st.mean_interval(x, reps=4000, confidence=0.5)
    assert (hi50 - lo50) / (high - low) == pytest.approx(0.6745 / 1.96, rel=0.1)


def test_with_one_run_the_tasks_are_resampled_and_the_width_shrinks_as_one_over_root_n():
    rng = _rng(5)
    few = rng.normal(size=(1, 200))
    many = rng.normal(size=(1, 800))
    e = st.interval_estimates({"few": few, "many": many}, reps=1000)
    for key in ("mean", "iqm", "median"):
        w_few = np.diff(e["few"][f"{key}_interval"])[0]
        w_many = np.diff(e["many"][f"{key}_interval"])[0]
        assert w_few > 0  # one run: only the resampling of tasks gives it a width
        assert 0.4 <= w_many / w_few <= 0.6  # 4× the tasks, half the width


def test_mean_interval_agrees_bit_for_bit_with_interval_estimates_on_one_run():
    x = _rng(6).normal(size=60)
    e = st.interval_estimates({"a": x[None, :]}, reps=REPS, seed=3)["a"]
    assert st.mean_interval(x, reps=REPS, seed=3) == (e["mean"], e["mean_interval"])


# ------------------------------------------------------------------ probability of improvement


def _hand_poi(x, y, lower_is_better=True):
    """Mann–Whitney by hand: per task the share of run pairs where x is better, ties 1/2."""
    per_task = []
    for t in range(x.shape[1]):
        wins = 0.0
        for a in x[:, t]:
            for b in y[:, t]:
                better = a < b if lower_is_better else a > b
                wins += 1.0 if better else 0.5 if a == b else 0.0
        per_task.append(wins / (x.shape[0] * y.shape[0]))
    return float(np.mean(per_task))


def test_poi_of_separated_samples_is_one_or_zero_with_lower_better():
    rng = _rng(7)
    x = rng.uniform(0, 1, size=(4, 10))  # all smaller: better, lower being better
    y = rng.uniform(2, 3, size=(3, 10))
    p, (low, high) = st.probability_of_improvement(x, y, reps=REPS)
    assert (p, low, high) == (1.0, 1.0, 1.0)
    p, (low, high) = st.probability_of_improvement(y, x, reps=REPS)
    assert (p, low, high) == (0.0, 0.0, 0.0)
    p, _ = st.probability_of_improvement(x, y, lower_is_better=False, reps=REPS)
    assert p == 0.0


def test_poi_of_identical_distributions_is_about_one_half():
    rng = _rng(8)
    x, y = rng.normal(size=(10, 20)), rng.normal(size=(10, 20))
    p, (low, high) = st.probability_of_improvement(x, y, reps=REPS)
    assert abs(p - 0.5) < 0.12  # the sd of p here is about 0.03
    assert low < 0.5 < high
    # the same agent against itself: exactly one half, every task a tie; the interval still
    # has a width, from resampling each one's runs independently
    p, (low, high) = st.probability_of_improvement(x, x, reps=REPS)
    assert p == 0.5 and low < 0.5 < high


def test_poi_is_the_hand_count_and_the_flag_flips_it():
    rng = _rng(9)
    x = rng.integers(0, 4, size=(3, 6)).astype(float)  # small integers: many ties
    y = rng.integers(0, 4, size=(4, 6)).astype(float)
    p_lower, _ = st.probability_of_improvement(x, y, reps=REPS)
    p_higher, _ = st.probability_of_improvement(x, y, lower_is_better=False, reps=REPS)
    assert p_lower == pytest.approx(_hand_poi(x, y, True), abs=1e-12)
    assert p_higher == pytest.approx(_hand_poi(x, y, False), abs=1e-12)
    assert p_lower != pytest.approx(p_higher)
    assert p_lower + p_higher == pytest.approx(1.0)  # P(<) + P(>) + P(=) = 1
    p_yx, _ = st.probability_of_improvement(y, x, reps=REPS)
    assert p_lower + p_yx == pytest.approx(1.0)
    assert p_higher == pytest.approx(p_yx)


def test_poi_ties_count_one_half():
    x = np.array([[1.0], [2.0]])
    y = np.array([[2.0], [3.0]])
    # pairs (1, 2) win, (1, 3) win, (2, 2) tie, (2, 3) win: 3.5 of 4
    assert st.probability_of_improvement(x, y, reps=REPS)[0] == pytest.approx(0.875)
    assert st.probability_of_improvement(np.ones((2, 3)), np.ones((5, 3)), reps=REPS)[0] == 0.5


def test_the_vectorised_poi_is_rliables():
    from rliable import metrics

    rng = _rng(10)
    x = rng.integers(0, 5, size=(5, 30)).astype(float)
    y = rng.integers(0, 5, size=(3, 30)).astype(float)
    y[:, 0] = x[:3, 0]  # a task with the same values (not run for run: shapes differ)
    assert st._poi(x, y)[0] == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    # the point estimate, by counting, is rliable's float exactly (ties, and rliable's special
    # case of two agents that agree run for run on a task)
    z = x.copy()
    z[:, 1] = z[::-1, 1]  # the same values, not run for run
    for a, b in [(x, y), (y, x), (x, z), (x, x), (-x, -y), (x[:1], y[:1]), (x[:, :1], y[:, :1])]:
        assert st._poi_point(a, b) == metrics.probability_of_improvement(a, b)


def test_poi_interval_resamples_tasks_by_default_and_runs_only_as_rliable_does():
    rng = _rng(11)
    x = rng.normal(0.0, 1.0, size=(1, 40))  # two deterministic agents: one run each
    y = rng.normal(0.5, 1.0, size=(1, 40))
    p, (low, high) = st.probability_of_improvement(x, y, reps=REPS)
    assert low < p < high
    p0, (low0, high0) = st.probability_of_improvement(x, y, task_bootstrap=False, reps=REPS)
    assert p0 == p and low0 == high0 == p  # over runs alone one run has nothing to resample
    xs = rng.normal(size=(5, 40))
    _, (low5, high5) = st.probability_of_improvement(xs, y, task_bootstrap=False, reps=REPS)
    assert high5 > low5  # but several runs do
    # reproducible
    assert st.probability_of_improvement(x, y, reps=REPS, seed=4) == (
        st.probability_of_improvement(x, y, reps=REPS, seed=4)
    )


# ------------------------------------------- the vectorised bootstrap reproduces rliable's


@contextlib.contextmanager
def _legacy_seed(seed):
    """The global generator seeded for the block, as rliable 1.2.0 needs (it draws from it),
    and a RandomState to hand to it; the caller's state put back."""
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            yield np.random.RandomState(seed)  # noqa: NPY002
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def _rliable_interval_estimates(a, reps, confidence, seed):
    """The reference: rliable's stratified bootstrap (task_bootstrap=True) of its mean, IQM and
    median with arch's percentile interval, resample by resample: (point, low, high)."""
    from rliable import library, metrics

    def func(s):
        return np.array(
            [metrics.aggregate_mean(s), metrics.aggregate_iqm(s), metrics.aggregate_median(s)]
        )

    with _legacy_seed(seed) as rng:
        point, interval = library.get_interval_estimates(
            {"a": a},
            func,
            method="percentile",
            task_bootstrap=True,
            reps=reps,
            confidence_interval_size=confidence,
            random_state=rng,
        )
    ci = np.asarray(interval["a"], dtype=float).reshape(2, -1)
    return np.asarray(point["a"], dtype=float), ci[0], ci[1]


def _paired_task_bootstrap():
    """The reference for task_bootstrap=True: rliable's StratifiedIndependentBootstrap with
    the tasks resampled by one draw shared by X and Y, before the runs of each."""
    from rliable import library

    class PairedTaskBootstrap(library.StratifiedIndependentBootstrap):
        def update_indices(self):
            tasks = self._args_shapes[0][1]
            task_idx = np.random.choice(tasks, (1, tasks), replace=True)  # noqa: NPY002
            pos = [
                (np.random.choice(n, shape, replace=True), task_idx)  # noqa: NPY002
                for n, shape in zip(self._num_arg_items, self._args_shapes, strict=True)
            ]
            return pos, {}

    return PairedTaskBootstrap


def _rliable_poi(x, y, lower_is_better, task_bootstrap, reps, confidence, seed):
    """The reference probability of improvement: rliable's metric, and arch's percentile
    interval of the module's _poi over the resamples, one by one: (p, low, high)."""
    from rliable import library, metrics

    if lower_is_better:
        x, y = -x, -y
    p = metrics.probability_of_improvement(x, y)
    with _legacy_seed(seed) as rng:
        if task_bootstrap:
            bs = _paired_task_bootstrap()(x, y, random_state=rng)
            ci = bs.conf_int(st._poi, reps=reps, size=confidence, method="percentile")
        else:
            _, interval = library.get_interval_estimates(
                {"poi": [x, y]},
                st._poi,
                method="percentile",
                reps=reps,
                confidence_interval_size=confidence,
                random_state=rng,
            )
            ci = interval["poi"]
    ci = np.asarray(ci, dtype=float).reshape(2, -1)
    return p, ci[0, 0], ci[1, 0]


def _same(a, b):
    """Equal to within the rounding of the aggregates (in practice, bit for bit)."""
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("shape", [(3, 10), (1, 10), (5, 7), (2, 1), (1, 1), (200, 2)])
def test_the_draws_are_rliables_update_indices_in_order(shape):
    from rliable import library

    runs, tasks = shape
    reps = 40
    bs = library.StratifiedBootstrap(np.zeros(shape), task_bootstrap=True)
    with _legacy_seed(5):
        ref = []
        for _ in range(reps):
            i, t = bs.update_indices()
            assert i.shape == shape and t.shape == (1, tasks)
            ref.append(np.concatenate([i.ravel(), t.ravel()]))
    bounds = np.array([runs] * (runs * tasks) + [tasks] * tasks)
    with _legacy_seed(5):  # in two blocks, as the module may split them
        got = np.concatenate([st._draw(bounds, 15), st._draw(bounds, reps - 15)])
    np.testing.assert_array_equal(got, np.array(ref))
    # the probability of improvement's: tasks, then X's runs, then Y's (runs_y = 2)
    bs = _paired_task_bootstrap()(np.zeros(shape), np.zeros((2, tasks)))
    with _legacy_seed(6):
        ref = []
        for _ in range(reps):
            ((ix, t), (iy, t2)), _ = bs.update_indices()
            assert t is t2
            ref.append(np.concatenate([t.ravel(), ix.ravel(), iy.ravel()]))
    bounds = np.array([tasks] * tasks + [runs] * (runs * tasks) + [2] * (2 * tasks))
    with _legacy_seed(6):
        got = st._draw(bounds, reps)
    np.testing.assert_array_equal(got, np.array(ref))


# (runs, tasks) arrays with ties and skew, the confidence and seed to use
_ROUTE_CASES = [
    ((3, 10), 0.95, 0),
    ((1, 12), 0.9, 7),
    ((5, 7), 0.5, 2**32 - 1),
    ((2, 1), 0.95, 3),
    ((1, 1), 0.95, 4),
]


@pytest.mark.parametrize("shape, confidence, seed", _ROUTE_CASES)
def test_interval_estimates_are_rliables_route(shape, confidence, seed):
    rng = _rng(sum(shape))
    a = np.round(rng.gamma(2.0, 3.0, size=shape), 1)  # rounded: ties
    reps = st.REPS_MIN + 17  # the percentiles fall between resamples
    point, low, high = _rliable_interval_estimates(a, reps, confidence, seed)
    e = st.interval_estimates({"a": a}, reps=reps, confidence=confidence, seed=seed)["a"]
    for i, key in enumerate(("mean", "iqm", "median")):
        _same([e[key], *e[f"{key}_interval"]], [point[i], low[i], high[i]])
    if shape[0] == 1:  # one run: mean_interval, on the same route
        m, (lo, hi) = st.mean_interval(a[0], reps=reps, confidence=confidence, seed=seed)
        _same([m, lo, hi], [point[0], low[0], high[0]])


@pytest.mark.parametrize("task_bootstrap", [True, False])
@pytest.mark.parametrize("runs_x, runs_y, tasks", [(3, 1, 10), (1, 1, 8), (3, 3, 6), (4, 2, 1)])
def test_probability_of_improvement_is_rliables_route(task_bootstrap, runs_x, runs_y, tasks):
    rng = _rng(runs_x * 100 + runs_y * 10 + tasks)
    x = rng.integers(0, 5, size=(runs_x, tasks)).astype(float)  # small integers: many ties
    y = rng.integers(0, 5, size=(runs_y, tasks)).astype(float)
    for lower, confidence, seed in [(True, 0.95, 1), (False, 0.8, 9)]:
        ref = _rliable_poi(x, y, lower, task_bootstrap, 200, confidence, seed)
        p, (low, high) = st.probability_of_improvement(
            x,
            y,
            lower_is_better=lower,
            task_bootstrap=task_bootstrap,
            reps=200,
            confidence=confidence,
            seed=seed,
        )
        _same([p, low, high], ref)


def test_the_numbers_pinned_from_the_rliable_route():
    """Outputs of the rliable route (the module before it was vectorised) at reps=2000."""
    x = np.array(
        [
            [10.137, 10.886, 1.313, 9.133, 15.799, 7.91, 1.82, 5.192, 1.339, 1.481],
            [9.376, 3.204, 2.956, 2.832, 4.189, 3.509, 5.223, 5.923, 2.845, 3.597],
            [11.311, 3.644, 1.709, 16.117, 1.783, 8.568, 5.068, 11.677, 2.339, 7.717],
        ]
    )
    y = np.array([[3.488, 3.418, 4.023, 2.912, 7.931, 2.837, 20.067, 8.619, 12.021, 3.488]])
    e = st.interval_estimates({"x": x, "y": y}, reps=2000, seed=5)
    pinned = {
        "x": [
            (5.953233333333334, 4.049615833333334, 8.04082083333333),
            (5.094374999999999, 2.9794453124999998, 7.943057812499997),
            (6.286833333333334, 2.9259250000000003, 8.709833333333332),
        ],
        "y": [
            (6.8804, 4.087775000000002, 10.559534999999995),
            (5.1611666666666665, 3.2774791666666667, 9.9392),
            (3.7554999999999996, 3.2, 9.976),
        ],
    }
    for agent, rows in pinned.items():
        for key, row in zip(("mean", "iqm", "median"), rows, strict=True):
            _same([e[agent][key], *e[agent][f"{key}_interval"]], row)
    p, ci = st.probability_of_improvement(x, y, reps=2000, seed=5)
    _same([p, *ci], [0.5333333333333333, 0.26666666666666666, 0.7666666666666667])
    p, ci = st.probability_of_improvement(x, x[:2] + 0.5, task_bootstrap=False, reps=2000, seed=5)
    _same([p, *ci], [0.6333333333333334, 0.4666666666666666, 0.7833333333333333])
    m, ci = st.mean_interval(y[0], reps=2000, seed=5)
    _same([m, *ci], [6.8804, 4.087775000000002, 10.559534999999995])


def test_splitting_the_resamples_into_blocks_changes_no_number(monkeypatch):
    rng = _rng(15)
    scores = {"a": rng.normal(size=(3, 9)), "b": rng.normal(size=(1, 9))}
    whole = st.interval_estimates(scores, reps=REPS)
    poi = st.probability_of_improvement(scores["a"], scores["b"], reps=REPS)
    poi_runs = st.probability_of_improvement(
        scores["a"], scores["a"][:2], task_bootstrap=False, reps=REPS
    )
    monkeypatch.setattr(st, "_BLOCK", 100)  # a few resamples a block, the last one shorter
    assert st.interval_estimates(scores, reps=REPS) == whole
    assert st.probability_of_improvement(scores["a"], scores["b"], reps=REPS) == poi
    assert (
        st.probability_of_improvement(scores["a"], scores["a"][:2], task_bootstrap=False, reps=REPS)
        == poi_runs
    )


# ------------------------------------------------------------------------- paired difference


def _unpaired_interval(x, y, reps, rng):
    i = rng.integers(0, x.size, size=(reps, x.size))
    j = rng.integers(0, y.size, size=(reps, y.size))
    d = x[i].mean(axis=1) - y[j].mean(axis=1)
    return np.percentile(d, [2.5, 97.5])


def test_paired_difference_has_the_known_mean_and_is_narrower_than_unpaired():
    rng = _rng(12)
    n = 80
    y = rng.gamma(2.0, 10.0, size=n)  # the PID's ITAE: large episode-to-episode spread
    e = rng.normal(size=n)
    d = -0.3 + 0.2 * (e - e.mean())  # mean exactly -0.3
    x = y + d  # the agent: 0.3 better on average, on the same episodes
    r = st.paired_difference(x, y, reps=1000)
    assert r["mean"] == pytest.approx(-0.3, abs=1e-12)
    low, high = r["mean_interval"]
    assert low < -0.3 < high
    assert r["fraction_x_lower"] == np.mean(d < 0)
    assert r["fraction_equal"] == 0.0 and r["n"] == n
    u_low, u_high = _unpaired_interval(x, y, 1000, _rng(0))
    assert (high - low) < 0.1 * (u_high - u_low)  # common random numbers at work
    assert u_low < -0.3 < u_high
    # half the episodes equal, the other half x smaller by 1
    z = np.arange(10.0)
    w = z.copy()
    w[::2] += 1.0
    r = st.paired_difference(z, w, reps=REPS)
    assert (r["mean"], r["fraction_x_lower"], r["fraction_equal"]) == (-0.5, 0.5, 0.5)


# -------------------------------------------------------------------------------- bad inputs


def _no_bootstrap(*args, **kwargs):
    raise AssertionError("the bootstrap ran before the inputs were checked")


GOOD = np.ones((2, 5))
BAD_CALLS = [
    (lambda: st.interval_estimates({"ppo": np.ones(5)}), ValueError, r"scores\['ppo'\].*2-D"),
    (lambda: st.interval_estimates({"ppo": np.ones((0, 5))}), ValueError, "at least one"),
    (lambda: st.interval_estimates({}), ValueError, "at least one agent"),
    (lambda: st.interval_estimates(GOOD), TypeError, "dict of agent name"),
    (
        lambda: st.interval_estimates({"ppo": [[1.0, np.nan, 2.0], [np.nan, 1.0, 1.0]]}),
        ValueError,
        r"scores\['ppo'\] holds 2 missing value\(s\).*of 6, at \(run, task\) \(0, 1\), \(1, 0\)",
    ),
    (
        lambda: st.interval_estimates({"pid": [[1.0, None, 2.0]]}),
        ValueError,
        r"scores\['pid'\] holds 1 missing",
    ),
    (
        lambda: st.interval_estimates({"pid": [[1.0, np.inf, 2.0]]}),
        ValueError,
        r"scores\['pid'\] holds 1 infinite",
    ),
    (lambda: st.interval_estimates({"a": GOOD}, reps=50), ValueError, r"reps must be in \[100"),
    (lambda: st.interval_estimates({"a": GOOD}, reps=10**6), ValueError, "100000.*1000000"),
    (lambda: st.interval_estimates({"a": GOOD}, reps=2000.0), TypeError, "reps must be an int"),
    (lambda: st.interval_estimates({"a": GOOD}, reps=True), TypeError, "reps must be an int"),
    (lambda: st.interval_estimates({"a": GOOD}, confidence=95), ValueError, r"\(0, 1\).*95"),
    (lambda: st.interval_estimates({"a": GOOD}, confidence=1.0), ValueError, "confidence"),
    (lambda: st.interval_estimates({"a": GOOD}, confidence="0.9"), TypeError, "confidence"),
    (lambda: st.interval_estimates({"a": GOOD}, seed=-1), ValueError, "seed.*-1"),
    (lambda: st.interval_estimates({"a": GOOD}, seed=2**40), ValueError, "seed"),
    (
        lambda: st.interval_estimates({"a": np.ones((100, 10_000))}, reps=1000),
        ValueError,
        r"reps=1000 × scores\['a'\] runs × tasks 100 × 10000 = 1e\+09.*reps <= 500",
    ),
    (
        lambda: st.probability_of_improvement(np.ones((3, 5)), np.ones((3, 6))),
        ValueError,
        r"same tasks.*\(3, 5\).*\(3, 6\)",
    ),
    (lambda: st.probability_of_improvement(np.ones(5), GOOD), ValueError, "x must be a 2-D"),
    (
        lambda: st.probability_of_improvement(GOOD, GOOD, lower_is_better=1),
        TypeError,
        "lower_is_better must be a bool",
    ),
    (
        lambda: st.probability_of_improvement(np.ones((100, 500)), np.ones((100, 500))),
        ValueError,
        "comparisons runs_x × runs_y × tasks 100 × 100 × 500",
    ),
    (
        lambda: st.paired_difference(np.ones(5), np.ones(6)),
        ValueError,
        "same episodes.*5 and 6",
    ),
    (lambda: st.paired_difference(GOOD, GOOD), ValueError, "x must be a 1-D"),
    (
        lambda: st.paired_difference(np.ones(3), [1.0, np.nan, 1.0]),
        ValueError,
        "y holds 1 missing.*episode 1",
    ),
    (lambda: st.mean_interval(["a", "b"]), TypeError, "values must be real numbers"),
    (lambda: st.mean_interval(np.ones(5), confidence=0), ValueError, "confidence"),
]


@pytest.mark.parametrize("call, error, match", BAD_CALLS)
def test_bad_inputs_get_a_clear_error_before_any_bootstrap(monkeypatch, call, error, match):
    monkeypatch.setattr(st, "_rliable", _no_bootstrap)
    monkeypatch.setattr(st, "_global_seed", _no_bootstrap)
    with pytest.raises(error, match=match):
        call()


# ------------------------------------------------------------------------------------- plots


def test_plot_intervals_draws_one_row_per_agent():
    import matplotlib.pyplot as plt

    rng = _rng(13)
    scores = {"ppo": rng.normal(size=(5, 20)), "pid": rng.normal(size=(1, 20)), "hinf": GOOD}
    e = st.interval_estimates(scores, reps=REPS)
    fig, ax = plt.subplots()
    try:
        assert st.plot_intervals(ax, e, metric="mean", label="ITAE (m·s)") is ax
        assert len(ax.lines) == 3 and len(ax.collections) == 3
        assert [t.get_text() for t in ax.get_yticklabels()] == ["ppo", "pid", "hinf"]
        assert [float(line.get_xdata()[0]) for line in ax.lines] == [e[a]["mean"] for a in scores]
        segments = [c.get_segments()[0] for c in ax.collections]
        assert [tuple(s[:, 0]) for s in segments] == [e[a]["mean_interval"] for a in scores]
        assert ax.get_ylim()[0] > ax.get_ylim()[1]  # the first agent at the top
        assert ax.get_xlabel() == "ITAE (m·s): mean and 95 % interval"
        fig.canvas.draw()
        with pytest.raises(ValueError, match="metric must be one of"):
            st.plot_intervals(ax, e, metric="iq")
    finally:
        plt.close(fig)


def test_plot_seed_curves_draws_a_line_per_seed_and_a_band():
    import matplotlib.pyplot as plt

    rng = _rng(14)
    steps = np.arange(0, 10_000, 1000)
    curves = {s: (steps, 100.0 - steps / 200 + rng.normal(0, 5, steps.size)) for s in range(5)}
    curves[5] = (np.arange(0, 12_000, 1000), rng.normal(50, 5, 12))  # two more steps
    fig, ax = plt.subplots()
    try:
        r = st.plot_seed_curves(ax, curves, reps=REPS, label="PPO")
        assert r["band"] == "bootstrap" and r["seeds"] == 6
        np.testing.assert_array_equal(r["steps"], steps)  # the steps every seed has
        assert len(ax.lines) == 1 + 6 and len(ax.collections) == 1
        assert ax.lines[0].get_label() == "PPO"
        assert all(len(line.get_xdata()) in (10, 12) for line in ax.lines[1:])
        m = np.array([v[: steps.size] for _, v in curves.values()])
        np.testing.assert_allclose(r["center"], scipy.stats.trim_mean(m, 0.25, axis=0))
        assert np.all(r["low"] <= r["center"]) and np.all(r["center"] <= r["high"])
        assert np.all(r["high"] - r["low"] > 0)
        fig.canvas.draw()
    finally:
        plt.close(fig)
    fig, ax = plt.subplots()
    try:  # two seeds: the min-max range
        two = {0: curves[0], 1: curves[1]}
        r = st.plot_seed_curves(ax, two, statistic="median")
        assert r["band"] == "min-max" and len(ax.lines) == 3
        np.testing.assert_array_equal(r["low"], np.minimum(curves[0][1], curves[1][1]))
        np.testing.assert_array_equal(r["high"], np.maximum(curves[0][1], curves[1][1]))
        with pytest.raises(ValueError, match="share no step"):
            st.plot_seed_curves(ax, {0: ([1, 2], [0.0, 1.0]), 1: ([3, 4], [0.0, 1.0])})
        with pytest.raises(TypeError, match="ax must be a matplotlib Axes"):
            st.plot_seed_curves(None, two)
    finally:
        plt.close(fig)
