"""Interval estimates for comparisons over several training seeds, as reviewers of RL expect.

What: the aggregate scores of each agent with 95 % stratified bootstrap confidence intervals
(:func:`interval_estimates`: mean, interquartile mean, median), the probability that one agent
improves on another (:func:`probability_of_improvement`), the paired difference of two agents
scored on the same episodes (:func:`paired_difference`), the mean of one sample with its
interval (:func:`mean_interval`), and the two plots that show them (:func:`plot_intervals`,
:func:`plot_seed_curves`).

Why: a claim that one controller beats another rests on a few training seeds and a finite set
of evaluation episodes; a point estimate alone (or mean ± std over three seeds) overstates it.
Agarwal et al. give the estimators and intervals that hold up with few runs.

Reference: R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville, M. G. Bellemare, "Deep
reinforcement learning at the edge of the statistical precipice", NeurIPS 2021, and its
package ``rliable`` 1.2.0 (https://github.com/google-research/rliable). The estimators and the
procedure are rliable's: ``rliable.metrics`` (the aggregates, the probability of improvement)
and ``rliable.library.get_interval_estimates`` (its stratified bootstraps, run by arch's
``conf_int``). What runs here is, except in :func:`plot_seed_curves` (which calls rliable),
a vectorised reproduction of that procedure in numpy (see "The bootstrap" below), because
rliable's evaluates the statistic resample by resample in Python (milliseconds each, minutes
for a comparison); ``tests/test_statistics.py`` keeps rliable's route as the reference and
checks that the two give the same numbers (in practice bit for bit).

Definitions. Scores are an array of shape (runs, tasks): a run is a training seed (a
deterministic classical agent has one), a task an evaluation seed, one episode under common
random numbers (every agent meets the same current realisation and start on a given
evaluation seed). Our metrics (ITAE etc.) are errors: lower is better; rliable assumes higher.

- mean: the mean over tasks of the per-task mean over runs (rliable's ``aggregate_mean``): the
  mean of all runs × tasks scores.
- IQM, interquartile mean: the 25 % trimmed mean of all runs × tasks scores pooled
  (``aggregate_iqm`` = ``scipy.stats.trim_mean(scores, 0.25, axis=None)``): the mean of the
  middle half, robust to a few diverged episodes yet less noisy than the median.
- median: the median over tasks of the per-task mean over runs (``aggregate_median``; not the
  median of the pooled scores).
- probability of improvement P(X > Y): for each task, the Mann–Whitney probability over runs
  that a run of X does better than a run of Y, a tie counting one half, averaged over tasks
  (rliable's ``metrics.probability_of_improvement``, computed here by counting the pairs).
  "Better" is "smaller" by default here.
- intervals: percentile bootstrap intervals (the ``percentile`` method), stratified: runs are
  resampled within each task, and the tasks themselves are resampled (``task_bootstrap=True``,
  see :func:`interval_estimates` for why).

The bootstrap and reproducibility. rliable 1.2.0 draws its resampling indices from numpy's
legacy global generator (``np.random.choice`` in ``StratifiedBootstrap.update_indices``), not
from the ``random_state`` it is given, which only arch's own (overridden) draws would use; arch
then evaluates the statistic on each resample in turn and takes ``np.percentile`` of the
results. The reproduction here seeds the global generator with ``seed`` as rliable's route was
seeded, draws the same indices from it in the same order (one ``randint`` call for a block of
resamples gives the same numbers as update_indices' calls one resample after another; see
:func:`_draw`), evaluates the statistic on the whole block at once with the same numpy
operations as rliable's metrics along one more axis, and takes the percentiles with arch's
call; the caller's global state is put back afterwards. Same input and same seed give the
same output bit for bit, and rliable's route's numbers (the tests allow the rounding of the
aggregates, 1e-12 relative; on the inputs tried, bit for bit); the caller's ``np.random``
stream is left as it was.
Not thread-safe: two threads bootstrapping at once would share the global generator.

Missing values: an episode without a value (NaN, None) or an infinite one is refused with an
error naming the agent and how many; no value is dropped, since dropping would break the
(runs, tasks) rectangle and the pairing of tasks across agents.

rliable is imported only by :func:`plot_seed_curves`, when it bootstraps, not by the module
(it pulls in arch, statsmodels and seaborn and takes seconds): ``import agents.statistics``
stays cheap, and so do the other functions. The plots draw on an Axes the caller made, so
matplotlib is not imported here either.
"""

from __future__ import annotations

import contextlib
import functools
import math
import warnings
from collections.abc import Mapping

import numpy as np

from bauv_env.validation import boolean, choice, describe, integer, real, real_array

__all__ = [
    "REPS_MIN",
    "REPS_MAX",
    "WORK_MAX",
    "MIN_BOOTSTRAP_SEEDS",
    "interval_estimates",
    "probability_of_improvement",
    "paired_difference",
    "mean_interval",
    "plot_intervals",
    "plot_seed_curves",
]

# Bootstrap resamples: fewer than 100 leave the 2.5 % and 97.5 % percentiles resting on two or
# three resamples; beyond 100 000 the Monte Carlo error is far below the interval's own width.
REPS_MIN = 100
REPS_MAX = 100_000
# The most values one bootstrap may resample in all (reps × runs × tasks, or for the
# probability of improvement reps × runs_x × runs_y × tasks comparisons): about 5e8, minutes
# of work; a larger request is a slip (reps=10**7), refused before it starts.
WORK_MAX = 500_000_000
# Seeds from which plot_seed_curves bootstraps its band; with fewer, the band is the min-max.
MIN_BOOTSTRAP_SEEDS = 3
# The largest seed numpy's legacy generator takes.
_SEED_MAX = 2**32 - 1
# Missing entries a message lists before "..."
_SHOW = 5

_STATISTICS = ("mean", "iqm", "median")
_STATISTIC_NAMES = {"mean": "mean", "iqm": "IQM", "median": "median"}


# ---------------------------------------------------------------------------------- checks


def _check_bootstrap(reps, confidence, seed) -> tuple[int, float, int]:
    reps = integer(
        "reps",
        reps,
        minimum=REPS_MIN,
        maximum=REPS_MAX,
        why="bootstrap resamples; 2000 is the usual choice",
    )
    confidence = real("confidence", confidence)
    if not 0.0 < confidence < 1.0:
        raise ValueError(
            "confidence must be in (0, 1), the interval's coverage as a fraction (0.95 for a "
            f"95 % interval), got {confidence!r}"
        )
    seed = integer(
        "seed", seed, minimum=0, maximum=_SEED_MAX, why="the range numpy's legacy seed takes"
    )
    return reps, confidence, seed


def _check_work(reps: int, per_rep: int, what: str) -> None:
    total = reps * per_rep
    if total > WORK_MAX:
        most = WORK_MAX // per_rep
        advice = (
            f"give reps <= {most}"
            if most >= REPS_MIN
            else f"the data alone is too large for {REPS_MIN} resamples"
        )
        raise ValueError(
            f"reps={reps} × {what} = {total:.3g} values to resample, more than the "
            f"{WORK_MAX:.0e} one bootstrap may take (a machine-sized job); {advice}"
        )


def _is_missing(v) -> bool:
    return v is None or (isinstance(v, (float, np.floating)) and math.isnan(v))


_MISSING = np.frompyfunc(_is_missing, 1, 1)


def _where(mask: np.ndarray, ndim: int) -> str:
    """The first few positions of ``mask``: "(run, task) (0, 3), (1, 7)" or "episode 3, 7"."""
    idx = np.argwhere(mask)
    shown = [str(tuple(int(i) for i in row)) if ndim != 1 else str(int(row[0])) for row in idx]
    text = ", ".join(shown[:_SHOW]) + (", ..." if len(shown) > _SHOW else "")
    what = {1: "episode", 2: "(run, task)"}.get(ndim, "index")
    return f"at {what} {text}"


def _refuse_missing(argument: str, mask: np.ndarray, ndim: int, shape_text: str) -> None:
    k = int(mask.sum())
    raise ValueError(
        f"{argument} holds {k} missing value(s) (NaN or None: an episode without a value) of "
        f"{mask.size}, {_where(mask, ndim)}; every entry of {shape_text} needs a score: rerun "
        "those episodes, or drop that evaluation seed for every agent so that they still share "
        "their tasks"
    )


def _scores_array(argument: str, value, ndim: int) -> np.ndarray:
    """``value`` as a float64 array of ``ndim`` dimensions, none empty, every entry finite."""
    shape_text = "(runs, tasks)" if ndim == 2 else "(episodes,)"
    if not isinstance(value, np.ndarray) or value.dtype.kind == "O":
        # None in a list would otherwise be answered as "not a number": say it is missing
        try:
            obj = np.asarray(value, dtype=object)
        except (TypeError, ValueError):
            obj = None  # ragged: real_array says so
        if obj is not None and obj.size and obj.ndim >= 1:
            missing = _MISSING(obj).astype(bool)
            if missing.any() and any(v is None for v in obj.flat):
                _refuse_missing(argument, missing, obj.ndim, shape_text)
    a = real_array(argument, value, shape_text)
    if a.ndim != ndim:
        hint = ""
        if ndim == 2 and a.ndim == 1:
            hint = " (for a single run, the one run of a deterministic agent, give a[None, :])"
        raise ValueError(
            f"{argument} must be a {ndim}-D array of shape {shape_text}, got shape {a.shape}{hint}"
        )
    if a.size == 0:
        raise ValueError(f"{argument} must hold at least one score, got shape {a.shape}")
    a = np.array(a, dtype=np.float64)  # a copy: ints to floats, the caller's array untouched
    if np.isnan(a).any():
        _refuse_missing(argument, np.isnan(a), ndim, shape_text)
    if np.isinf(a).any():
        bad = np.isinf(a)
        raise ValueError(
            f"{argument} holds {int(bad.sum())} infinite value(s) of {a.size}, "
            f"{_where(bad, ndim)}; a score must be finite (a diverged episode needs a finite "
            "penalty value, chosen by the caller, or the evaluation seed dropped for every agent)"
        )
    return a


# ------------------------------------------------------------------------------- bootstrap


def _rliable():
    """rliable's library and metrics, imported on first use (seconds: arch, statsmodels)."""
    from rliable import library, metrics

    return library, metrics


@contextlib.contextmanager
def _global_seed(seed: int):
    """Seed numpy's global generator (which rliable 1.2.0 draws from) for the block, then put
    the caller's state back."""
    # the legacy global generator on purpose: it is the one rliable draws from
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(saved)  # noqa: NPY002


@contextlib.contextmanager
def _seeded(seed: int):
    """:func:`_global_seed` for a call into rliable: yields a RandomState of the same seed to
    hand to rliable, and silences arch's deprecation of it."""
    with _global_seed(seed), warnings.catch_warnings():
        # arch 7 deprecates random_state (for its ``generator``); rliable only takes that
        warnings.filterwarnings(
            "ignore", message="random_state is deprecated", category=FutureWarning
        )
        yield np.random.RandomState(seed)


def _estimates(library, scores: np.ndarray, func, reps, confidence, seed, task_bootstrap):
    """rliable's point and percentile interval estimates of ``func`` for one (runs, tasks)
    array: (point (k,), low (k,), high (k,)), freshly seeded, so one agent's interval does
    not depend on which other agents are estimated with it. Used by :func:`plot_seed_curves`;
    the other functions reproduce this route vectorised (:func:`_stratified_intervals`)."""
    with _seeded(seed) as rng:
        point, interval = library.get_interval_estimates(
            {"scores": scores},
            func,
            method="percentile",
            task_bootstrap=task_bootstrap,
            reps=reps,
            confidence_interval_size=confidence,
            random_state=rng,
        )
    ci = np.asarray(interval["scores"], dtype=float).reshape(2, -1)
    return np.atleast_1d(np.asarray(point["scores"], dtype=float)), ci[0], ci[1]


# The vectorised bootstrap. arch's conf_int (which rliable's get_interval_estimates calls)
# loops over the resamples in Python: per resample, update_indices draws the indices from the
# global generator and the statistic is evaluated on the resampled array. The functions below
# make the same draws in the same order, evaluate the statistic on a block of resamples at
# once, and take arch's percentile interval; tests/test_statistics.py checks the result against
# the rliable route.

# Values one block of resamples holds (its indices, its resampled scores or comparisons):
# about 2e6, tens of MB at most, whatever reps is.
_BLOCK = 1 << 21


def _blocks(reps: int, per_rep: int):
    """Consecutive (start, stop) blocks of the resamples 0..reps-1, each of at most _BLOCK
    values (at least one resample)."""
    step = max(1, _BLOCK // max(per_rep, 1))
    return [(i, min(i + step, reps)) for i in range(0, reps, step)]


def _draw(bounds: np.ndarray, n: int) -> np.ndarray:
    """``n`` resamples' indices from numpy's global generator: an (n, len(bounds)) int64 array
    whose row r, column j is uniform on range(bounds[j]), drawn row after row.

    The same numbers, from the same stream positions, as ``np.random.choice(b, shape)`` calls
    made one after the other, for each resample in turn, with the bounds in that order: legacy
    ``randint`` (which ``choice`` with replacement calls) draws each value by masked rejection
    from 32-bit words, one value after the other, with no state carried between values beyond
    the generator's, whether the bound is one scalar or an array; a bound of 1 draws nothing
    (the index is 0). So the columns of bound 1 are left out of the draw, and where the others
    share one bound, one scalar-bound call draws them all (several times faster than an array
    of bounds). (Checked in the tests against rliable's own update_indices.)"""
    bounds = np.asarray(bounds, dtype=np.int64)
    live = bounds > 1
    b = bounds[live]
    if b.size == 0:
        return np.zeros((n, bounds.size), dtype=np.int64)
    if np.all(b == b[0]):
        values = np.random.randint(0, int(b[0]), size=(n, b.size))  # noqa: NPY002
    else:
        values = np.random.randint(0, np.broadcast_to(b, (n, b.size)))  # noqa: NPY002
    if b.size == bounds.size:
        return values
    out = np.zeros((n, bounds.size), dtype=np.int64)
    out[:, live] = values
    return out


def _percentile_interval(results: np.ndarray, confidence: float):
    """arch's ``conf_int(method="percentile")`` on its (reps, k) array of bootstrap
    statistics: per statistic ``np.percentile`` of its column at 100 α and 100 (1 - α),
    α = (1 - confidence) / 2, the same call arch makes. Returns (low (k,), high (k,))."""
    alpha = (1.0 - confidence) / 2
    q = list(100 * np.array([alpha, 1.0 - alpha]))
    k = results.shape[1]
    low, high = np.zeros(k), np.zeros(k)
    for i in range(k):
        low[i], high[i] = np.percentile(results[:, i], q)
    return low, high


def _batch_task_means(s: np.ndarray) -> np.ndarray:
    """(n, runs, tasks) resamples -> (n, tasks): the per-task mean over runs of each."""
    return np.mean(s, axis=1)


def _batch_mean(s: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_mean`` of each of n resamples (n, runs, tasks): (n, 1)."""
    return np.mean(_batch_task_means(s), axis=1)[:, None]


def _batch_aggregates(s: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_mean``, ``aggregate_iqm``, ``aggregate_median`` of each of n
    resamples (n, runs, tasks): (n, 3), by the same numpy operations along one more axis (the
    IQM is ``scipy.stats.trim_mean(x, 0.25, axis=None)``'s partition and mean, row by row)."""
    n = s.shape[0]
    means = _batch_task_means(s)
    flat = s.reshape(n, -1)
    nobs = flat.shape[1]
    cut = int(0.25 * nobs)
    part = np.partition(flat, (cut, nobs - cut - 1), axis=1)
    out = np.empty((n, 3))
    out[:, 0] = np.mean(means, axis=1)
    out[:, 1] = np.mean(part[:, cut : nobs - cut], axis=1)
    out[:, 2] = np.median(means, axis=1)
    return out


def _stratified_intervals(a: np.ndarray, batch_func, k: int, reps, confidence, seed):
    """rliable's ``get_interval_estimates(..., method="percentile", task_bootstrap=True)``
    interval of ``batch_func`` (k statistics) for one (runs, tasks) array, vectorised: per
    resample, StratifiedBootstrap.update_indices draws ``np.random.choice(runs, (runs,
    tasks))`` (the run of each cell) and then ``np.random.choice(tasks, (1, tasks))`` (the
    tasks), and the resample is ``a[run_idx, task_idx]``. Returns (low (k,), high (k,))."""
    runs, tasks = a.shape
    cells = runs * tasks if runs > 1 else 0  # one run: choice(1, ...) draws nothing, all 0
    bounds = np.array([runs] * cells + [tasks] * tasks, dtype=np.int64)
    results = np.empty((reps, k))
    with _global_seed(seed):
        for start, stop in _blocks(reps, max(bounds.size, runs * tasks)):
            n = stop - start
            idx = _draw(bounds, n)
            run_idx = idx[:, :cells].reshape(n, runs, tasks) if cells else None
            task_idx = idx[:, cells:].reshape(n, 1, tasks)
            results[start:stop] = batch_func(_gather(a, run_idx, task_idx, n))
    return _percentile_interval(results, confidence)


def _gather(a: np.ndarray, run_idx, task_idx, n: int) -> np.ndarray:
    """n resamples of the (runs, tasks) array ``a``: ``a[run_idx, task_idx]``, (n, runs,
    tasks); ``run_idx`` None for a single run (every run index 0)."""
    if run_idx is None:
        return np.broadcast_to(a[0][task_idx], (n, 1, a.shape[1]))
    return np.broadcast_to(a[run_idx, task_idx], (n, *a.shape))


def _interval(low, high) -> tuple[float, float]:
    return (float(low), float(high))


def interval_estimates(
    scores: Mapping, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> dict[str, dict]:
    """Mean, IQM and median of each agent's scores with their stratified bootstrap intervals.

    ``scores`` maps an agent's name to its scores, an array of shape (runs, tasks): runs the
    training seeds (one for a deterministic agent), tasks the evaluation seeds. Returns per
    agent a dict: ``mean``, ``iqm``, ``median`` (floats, in the scores' unit) and
    ``mean_interval``, ``iqm_interval``, ``median_interval`` (``(low, high)``), with
    ``runs``, ``tasks``, ``reps``, ``confidence`` and ``seed``. Definitions in the module's
    docstring; the three come from the same resamples.

    The intervals are those of rliable's ``get_interval_estimates`` with the percentile method
    and ``task_bootstrap=True`` (reproduced vectorised, see the module's docstring): each
    resample draws tasks with replacement and, within each drawn task, runs with replacement.
    Why resample the tasks: the evaluation seeds are a sample of the conditions (current
    realisations, starts) the benchmark stands for, not the conditions themselves, so a claim
    about the agent must carry their sampling error as well as that of the training seeds; and
    a deterministic agent has a single run, whose interval over runs alone would have width
    zero. With one run only the tasks vary: the interval is the ordinary bootstrap over
    episodes. (rliable's default, runs only, answers a narrower question: another set of
    training seeds on these very episodes.)

    Every agent is resampled from ``seed`` afresh, so its interval does not depend on the other
    agents in the dict or their order, and the same input with the same seed gives the same
    output bit for bit. A percentile interval need not contain its point estimate when the
    bootstrap distribution is very skewed (the median of a few tasks); on ordinary data it
    does. NaN, None or an infinite score is refused (see the module's docstring).
    """
    if not isinstance(scores, Mapping):
        raise TypeError(
            "scores must be a dict of agent name to an array of shape (runs, tasks), got "
            f"{describe(scores)}"
        )
    if not scores:
        raise ValueError("scores must name at least one agent, got an empty dict")
    arrays = {name: _scores_array(f"scores[{name!r}]", v, 2) for name, v in scores.items()}
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    for name, a in arrays.items():
        _check_work(reps, a.size, f"scores[{name!r}] runs × tasks {a.shape[0]} × {a.shape[1]}")
    out = {}
    for name, a in arrays.items():
        point = _batch_aggregates(a[None])[0]
        low, high = _stratified_intervals(a, _batch_aggregates, 3, reps, confidence, seed)
        row: dict = {"runs": a.shape[0], "tasks": a.shape[1]}
        for i, key in enumerate(_STATISTICS):
            row[key] = float(point[i])
            row[f"{key}_interval"] = _interval(low[i], high[i])
        row.update(reps=reps, confidence=confidence, seed=seed)
        out[name] = row
    return out


def mean_interval(
    values, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, tuple[float, float]]:
    """The mean of a 1-D sample and its percentile bootstrap interval: ``(mean, (low, high))``.

    For a per-set robustness summary with one run per agent. Computed as
    :func:`interval_estimates` computes its mean, on the (1, n) array ``values[None, :]`` (one
    run, the episodes as tasks, the tasks resampled), so the two agree bit for bit with the
    same seed.
    """
    a = _scores_array("values", values, 1)
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    _check_work(reps, a.size, f"values {a.size}")
    return _mean_interval(a, reps, confidence, seed)


def _mean_interval(a: np.ndarray, reps, confidence, seed):
    point = _batch_mean(a[None, None, :])[0, 0]
    low, high = _stratified_intervals(a[None, :], _batch_mean, 1, reps, confidence, seed)
    return float(point), _interval(low[0], high[0])


def paired_difference(
    x, y, *, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> dict[str, object]:
    """The mean of ``x - y`` over paired episodes, its bootstrap interval and who wins how often.

    ``x`` and ``y`` are two agents' scores on the same episodes (1-D, episode i of one is
    episode i of the other: common random numbers), e.g. an agent and the PID on one set of
    scenarios. The interval is the percentile bootstrap of the mean difference resampling the
    episodes as pairs (:func:`mean_interval` of ``x - y``): what two agents have in common on an
    episode (a hard current, a far start) cancels, which makes it narrower than an interval
    from resampling the two independently when the scores are correlated. Returns a dict:
    ``mean`` (of x - y, in the scores' unit), ``mean_interval`` ``(low, high)``,
    ``fraction_x_lower`` (of the episodes where x < y: where x wins on an error metric),
    ``fraction_equal``, ``n`` (episodes), ``reps``, ``confidence``, ``seed``.
    """
    x = _scores_array("x", x, 1)
    y = _scores_array("y", y, 1)
    if x.shape != y.shape:
        raise ValueError(
            f"x and y must score the same episodes (paired, the same length), got {x.size} "
            f"and {y.size} episodes"
        )
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    _check_work(reps, x.size, f"episodes {x.size}")
    d = x - y
    if not np.isfinite(d).all():
        raise ValueError(
            "x - y overflows float64 (scores near 1.8e308); rescale the scores, got "
            f"{int((~np.isfinite(d)).sum())} infinite difference(s)"
        )
    mean, (low, high) = _mean_interval(d, reps, confidence, seed)
    return {
        "mean": mean,
        "mean_interval": (low, high),
        "fraction_x_lower": float(np.mean(x < y)),
        "fraction_equal": float(np.mean(x == y)),
        "n": int(x.size),
        "reps": reps,
        "confidence": confidence,
        "seed": seed,
    }


# ------------------------------------------------------------------ probability of improvement


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """rliable's probability of improvement of x over y (higher better), vectorised over tasks:
    per task the mean over run pairs of [x > y] + 0.5 [x = y], then the mean over tasks. The
    same number as ``metrics.probability_of_improvement`` (scipy's Mann–Whitney U / (m n), and
    0.5 for a task where the two agree run for run) to within rounding, at a fraction of its
    cost: the statistic the bootstrap of :func:`probability_of_improvement` resamples (as
    :func:`_batch_poi`, over many resamples at once)."""
    gt = np.mean(x[:, None, :] > y[None, :, :], axis=(0, 1))
    eq = np.mean(x[:, None, :] == y[None, :, :], axis=(0, 1))
    return np.array([np.mean(gt + 0.5 * eq)])


def _poi_point(x: np.ndarray, y: np.ndarray) -> float:
    """rliable's ``metrics.probability_of_improvement(x, y)`` (higher better), by counting: per
    task (#[x > y] + 0.5 #[x = y]) / (m n) over the m n run pairs, which is the Mann–Whitney
    U / (m n) that rliable takes from scipy, and exactly 0.5 where the two agree run for run
    (rliable's special case); then the mean over tasks. The same float as rliable's: the
    counts are exact, and so is U."""
    gt = np.sum(x[:, None, :] > y[None, :, :], axis=(0, 1))
    eq = np.sum(x[:, None, :] == y[None, :, :], axis=(0, 1))
    return float(np.mean((gt + 0.5 * eq) / (x.shape[0] * y.shape[0])))


def _batch_poi(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """:func:`_poi` of each of n resamples, xs (n, runs_x, tasks) against ys (n, runs_y,
    tasks): (n, 1), by the same numpy operations along one more axis."""
    gt = np.mean(xs[:, :, None, :] > ys[:, None, :, :], axis=(1, 2))
    eq = np.mean(xs[:, :, None, :] == ys[:, None, :, :], axis=(1, 2))
    return np.mean(gt + 0.5 * eq, axis=1)[:, None]


def _poi_interval(x: np.ndarray, y: np.ndarray, task_bootstrap: bool, reps, confidence, seed):
    """The percentile interval of :func:`_poi` under the stratified bootstrap of
    :func:`probability_of_improvement`, vectorised. The draws per resample, in this order:
    with ``task_bootstrap``, ``np.random.choice(tasks, (1, tasks))``, one draw of the tasks
    for both agents (under common random numbers task j of X and of Y is the same episode);
    then ``np.random.choice(runs_x, (runs_x, tasks))`` and
    ``np.random.choice(runs_y, (runs_y, tasks))``, each agent's run in each cell, as rliable's
    StratifiedIndependentBootstrap.update_indices draws them. The resample of X is
    ``x[run_x, task]`` (``task`` the identity without ``task_bootstrap``), Y's likewise.
    Returns (low, high)."""
    runs_x, runs_y, tasks = x.shape[0], y.shape[0], x.shape[1]
    head = tasks if task_bootstrap else 0
    # one run: choice(1, ...) draws nothing, every index 0
    cx = runs_x * tasks if runs_x > 1 else 0
    cy = runs_y * tasks if runs_y > 1 else 0
    bounds = np.array([tasks] * head + [runs_x] * cx + [runs_y] * cy, dtype=np.int64)
    results = np.empty((reps, 1))
    with _global_seed(seed):
        for start, stop in _blocks(reps, max(bounds.size, runs_x * runs_y * tasks)):
            n = stop - start
            idx = _draw(bounds, n)
            task = idx[:, :head].reshape(n, 1, tasks) if task_bootstrap else np.arange(tasks)
            run_x = idx[:, head : head + cx].reshape(n, runs_x, tasks) if cx else None
            run_y = idx[:, head + cx :].reshape(n, runs_y, tasks) if cy else None
            xs = _gather(x, run_x, task, n)
            ys = _gather(y, run_y, task, n)
            results[start:stop] = _batch_poi(xs, ys)
    low, high = _percentile_interval(results, confidence)
    return low[0], high[0]


def probability_of_improvement(
    x,
    y,
    *,
    lower_is_better: bool = True,
    task_bootstrap: bool = True,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, tuple[float, float]]:
    """The probability that agent X improves on agent Y, with its bootstrap interval:
    ``(p, (low, high))``.

    ``x`` (runs_x, tasks) and ``y`` (runs_y, tasks) score the same tasks (evaluation seeds);
    the numbers of runs may differ. p is rliable's: per task the Mann–Whitney probability over
    runs that X does better than Y plus half the probability of a tie, averaged over tasks
    (``rliable.metrics.probability_of_improvement``, which takes higher as better: with
    ``lower_is_better`` both are negated first; computed here by counting pairs, the same
    float as rliable's). p = 1: X better on every pair of runs of every task; 0.5: no
    difference; p(x, y) + p(y, x) = 1.

    The interval is a stratified percentile bootstrap. rliable's own (``task_bootstrap=False``,
    its StratifiedIndependentBootstrap) resamples each agent's runs within each task,
    independently; with one run each (two classical agents) it has width zero. By default the
    tasks are resampled too, one draw shared by X and Y since task j is the same episode for
    both, for the reason given in :func:`interval_estimates` (rliable's bootstrap with that one
    draw of the tasks added before the runs'). Both are reproduced vectorised, as described in
    the module's docstring (:func:`_poi_interval`).
    """
    x = _scores_array("x", x, 2)
    y = _scores_array("y", y, 2)
    if x.shape[1] != y.shape[1]:
        raise ValueError(
            f"x and y must score the same tasks, got x of shape {x.shape} ({x.shape[1]} tasks) "
            f"and y of shape {y.shape} ({y.shape[1]} tasks)"
        )
    lower_is_better = boolean("lower_is_better", lower_is_better)
    task_bootstrap = boolean("task_bootstrap", task_bootstrap)
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    runs_x, runs_y, tasks = x.shape[0], y.shape[0], x.shape[1]
    _check_work(
        reps,
        runs_x * runs_y * tasks,
        f"comparisons runs_x × runs_y × tasks {runs_x} × {runs_y} × {tasks}",
    )
    if lower_is_better:
        x, y = -x, -y
    p = _poi_point(x, y)
    low, high = _poi_interval(x, y, task_bootstrap, reps, confidence, seed)
    return p, _interval(low, high)


# ------------------------------------------------------------------------------------ plots


def _check_axes(ax) -> None:
    if not all(hasattr(ax, m) for m in ("plot", "hlines", "fill_between")):
        raise TypeError(f"ax must be a matplotlib Axes, got {describe(ax)}")


def plot_intervals(ax, estimates: Mapping, *, metric: str = "iqm", label: str | None = None):
    """Draw ``estimates`` (from :func:`interval_estimates`) on ``ax``: one row per agent, its
    ``metric`` ("mean", "iqm" or "median") as a point on its interval as a bar, the first agent
    at the top. ``label`` names the score and its unit on the x axis ("ITAE (m s²)"). Each row is
    one Line2D (the point, in ``ax.lines``) and one LineCollection (the bar). Returns ``ax``."""
    _check_axes(ax)
    metric = choice("metric", metric, _STATISTICS)
    if not isinstance(estimates, Mapping) or not estimates:
        raise ValueError(
            f"estimates must be interval_estimates' dict of agents, got {describe(estimates)}"
        )
    for name, row in estimates.items():
        if not isinstance(row, Mapping) or metric not in row or f"{metric}_interval" not in row:
            raise ValueError(
                f"estimates[{name!r}] must be an interval_estimates entry with {metric!r} and "
                f"'{metric}_interval', got {describe(row)}"
            )
    names = list(estimates)
    for i, name in enumerate(names):
        row = estimates[name]
        low, high = row[f"{metric}_interval"]
        color = f"C{i % 10}"
        ax.hlines(i, low, high, colors=color, linewidth=6, alpha=0.45)
        ax.plot([row[metric]], [i], "o", color=color, markersize=6, markeredgecolor="k")
    ax.set_yticks(range(len(names)), [str(n) for n in names])
    ax.set_ylim(len(names) - 0.5, -0.5)  # the first agent at the top
    first = estimates[names[0]]
    pct = f"{100 * first['confidence']:g} %" if "confidence" in first else "bootstrap"
    what = f"{_STATISTIC_NAMES[metric]} and {pct} interval"
    ax.set_xlabel(f"{label}: {what}" if label else what)
    ax.grid(axis="x", alpha=0.3)
    return ax


def _curve(seed, value) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"curves[{seed!r}] must be a pair (steps, values), got {describe(value)}")
    steps = _scores_array(f"curves[{seed!r}] steps", value[0], 1)
    values = _scores_array(f"curves[{seed!r}] values", value[1], 1)
    if steps.shape != values.shape:
        raise ValueError(
            f"curves[{seed!r}] must have as many values as steps, got {values.size} values at "
            f"{steps.size} steps"
        )
    if np.any(np.diff(steps) <= 0):
        raise ValueError(f"curves[{seed!r}] steps must be strictly increasing, got {steps!r:.80}")
    return steps, values


def plot_seed_curves(
    ax,
    curves: Mapping,
    *,
    statistic: str = "iqm",
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    label: str | None = None,
    color=None,
) -> dict[str, object]:
    """Draw every training seed's learning curve and their aggregate with a band on ``ax``.

    ``curves`` maps a training seed (int) to ``(steps, values)``. Each seed is a thin line over
    all its steps; at the steps every seed shares (their intersection), the ``statistic``
    across seeds ("iqm", the 25 % trimmed mean, which is the plain mean for 3 seeds or fewer;
    or "median") is a thick line, labelled ``label``, and its band is filled. With
    ``MIN_BOOTSTRAP_SEEDS`` = 3 seeds or more the band is the pointwise stratified bootstrap
    interval over seeds (rliable's ``get_interval_estimates`` with the steps as strata: seeds
    resampled at each step, ``confidence`` coverage); with 1 or 2 seeds a bootstrap over seeds
    means nothing and the band is the min–max range across them. ``ax.lines`` gets the
    aggregate first, then one line per seed, and ``ax.collections`` one band.

    Returns a dict: ``steps``, ``center``, ``low``, ``high`` (arrays at the shared steps),
    ``band`` ("bootstrap" or "min-max") and ``seeds``.
    """
    _check_axes(ax)
    statistic = choice("statistic", statistic, ("iqm", "median"))
    if not isinstance(curves, Mapping) or not curves:
        raise ValueError(
            "curves must be a dict of training seed to (steps, values), with at least one "
            f"seed, got {describe(curves)}"
        )
    for s in curves:
        integer("a key of curves (a training seed)", s)
    data = {s: _curve(s, v) for s, v in curves.items()}
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    shared = functools.reduce(np.intersect1d, [steps for steps, _ in data.values()])
    if shared.size == 0:
        spans = ", ".join(f"{s}: {st[0]:g}..{st[-1]:g}" for s, (st, _) in data.items())
        raise ValueError(
            f"curves share no step, so no aggregate can be drawn (seeds' steps {spans}); "
            "evaluate every seed at the same steps"
        )
    matrix = np.array([v[np.searchsorted(st, shared)] for st, v in data.values()])
    n = matrix.shape[0]

    import scipy.stats

    def across(m):
        return (
            scipy.stats.trim_mean(m, 0.25, axis=0) if statistic == "iqm" else np.median(m, axis=0)
        )

    if n >= MIN_BOOTSTRAP_SEEDS:
        _check_work(reps, matrix.size, f"seeds × steps {n} × {shared.size}")
        library, _ = _rliable()
        center, low, high = _estimates(library, matrix, across, reps, confidence, seed, False)
        band = "bootstrap"
    else:
        center, low, high = across(matrix), matrix.min(axis=0), matrix.max(axis=0)
        band = "min-max"
    (line,) = ax.plot(shared, center, linewidth=2, color=color, label=label, zorder=3)
    color = line.get_color()
    for steps, values in data.values():
        ax.plot(steps, values, linewidth=0.7, alpha=0.35, color=color, zorder=2)
    ax.fill_between(shared, low, high, color=color, alpha=0.2, linewidth=0, zorder=1)
    return {
        "steps": shared,
        "center": np.asarray(center, dtype=float),
        "low": np.asarray(low, dtype=float),
        "high": np.asarray(high, dtype=float),
        "band": band,
        "seeds": n,
    }
