"""The scores that separate catching up from tracking (issue #13, item 4): the acquisition time
and the tracking window's ISE, IAE, ITAE and RMSE (bauv_env.tracking_phase), against closed
forms, against the whole-run integrals, and through the summary, the plots and the compare
report.

Tolerances come from the trapezoidal error bound ``(b - a) h^2 / 12 max|f''|`` (as in
tests/test_metrics.py); identities that hold exactly for the trapezoid on the same nodes are
checked to round-off.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from bauv_env import metric_table as MT
from bauv_env import metrics as M
from bauv_env import tracking_phase as TP
from bauv_env.params import CAPACITIES


def grid(T, h, t0=0.0):
    """t_k = t0 + k h as the env records it, ending at or just below t0 + T."""
    n = int(math.floor(T / h + 1e-9))
    return t0 + h * np.arange(n + 1)


def along_x(e):
    """Reference and position (N, 3) whose distance is ``e``: the vehicle e metres behind on x."""
    ref = np.zeros((len(e), 3))
    pos = np.column_stack([-np.asarray(e), np.zeros(len(e)), np.zeros(len(e))])
    return ref, pos


def episode(t, e):
    """A recorded episode (what metric_table reads) with tracking error ``e``."""
    ref, pos = along_x(e)
    command = np.zeros((t.size - 1, 4))
    return SimpleNamespace(
        t=t,
        reference=ref,
        position=pos,
        tau=command,
        command=command,
        capacities=np.asarray(CAPACITIES, dtype=float),
        set_point=None,
    )


def test_the_constants_are_the_documented_ones():
    assert (TP.ACQUISITION_THRESHOLD, TP.ACQUISITION_HOLD, TP.TRACK_START) == (0.25, 5.0, 30.0)
    assert MT.metric("ise_track").label == "ISE from 30 s (m² s)"
    assert MT.metric("acquisition_time").label == "acq. <0.25 m (s)"
    assert MT.metric("acquired").better == "higher"
    for key in (*TP.TRACK_KEYS, *TP.ACQUISITION_KEYS):
        assert MT.metric(key).summary
    # the plots: the four whole-run panels, then the four tracking-phase ones, then acquisition
    plotted = [m.key for m in MT.METRICS if m.plot]
    assert plotted == ["ise", "iae", "itae", "rmse", *TP.TRACK_KEYS, "acquisition_time"]


# --------------------------------------------------------------------------------------------
# the tracking window: closed forms


@pytest.mark.parametrize("start", [30.0, 12.3456])  # on the grid, and between samples
def test_exponential_error_over_the_window_closed_forms(start):
    """e = e0 exp(-t/tau) on [ts, te]: ISE = e0^2 tau/2 (x_s^2 - x_e^2), IAE = e0 tau (x_s - x_e)
    with x = exp(-t/tau), ITAE (weighted by t - ts) = e0 x_s (tau^2 - tau (L + tau) e^{-L/tau}),
    L = te - ts."""
    e0, tau, te, h = 2.0, 15.0, 60.0, 1e-3
    t = grid(te, h)
    assert t[-1] == pytest.approx(te)
    e = e0 * np.exp(-t / tau)
    ise, iae, itae, length = TP.window_integrals(t, e, start)
    L = t[-1] - start
    assert length == pytest.approx(L, rel=1e-12)
    xs, xe = math.exp(-start / tau), math.exp(-t[-1] / tau)
    exact = {
        "ise": e0**2 * tau / 2 * (xs**2 - xe**2),
        "iae": e0 * tau * (xs - xe),
        "itae": e0 * xs * (tau**2 - tau * (L + tau) * math.exp(-L / tau)),
    }
    # |f''| on the window: (2/tau)^2 e0^2 xs^2, e0 xs / tau^2, and for (t - ts) e0 e^{-t/tau}
    # at most e0 xs (2/tau + L/tau^2); plus, off the grid, the interpolated sample at ts
    # (error <= h^2/8 max|e''|) over the first interval (<= h)
    f2 = {
        "ise": 4 / tau**2 * e0**2 * xs**2,
        "iae": e0 * xs / tau**2,
        "itae": e0 * xs * (2 / tau + L / tau**2),
    }
    node = h * h**2 / 8 * e0 * xs / tau**2 * 2 * e0 * xs
    got = {"ise": ise, "iae": iae, "itae": itae}
    for k in exact:
        bound = L * h**2 / 12 * f2[k] + node
        assert abs(got[k] - exact[k]) <= bound, (k, got[k], exact[k], bound)
        # a window one sample late, or ITAE weighted from t0, would be far outside the bound
        wrong = {
            "ise": exact["ise"] - h * e0**2 * xs**2,
            "iae": exact["iae"] - h * e0 * xs,
            "itae": exact["itae"] + start * exact["iae"],
        }
        assert abs(got[k] - wrong[k]) > 1e3 * bound, k
    # through the table: rmse_track = sqrt(ISE / L) on the same window (start 30 s)
    if start == TP.TRACK_START:
        rec = MT.compute(episode(t, e))
        assert rec["ise_track"] == ise and rec["itae_track"] == itae
        assert rec["rmse_track"] == pytest.approx(math.sqrt(exact["ise"] / L), rel=1e-6)


def test_window_from_zero_is_the_whole_record():
    t = grid(40.0, 0.05)
    e = 0.3 + 0.2 * np.sin(0.7 * t)
    ise, iae, itae, length = TP.window_integrals(t, e, 0.0)
    assert (ise, iae, itae) == (M.ise(t, e), M.iae(t, e), M.itae(t, e))
    assert length == t[-1]


# --------------------------------------------------------------------------------------------
# the tracking window against the whole-run integrals, computed independently


def _rollout_like_error(t):
    """A catch-up and then a small tracking error, in 3-D, with a bump at 20 s."""
    ref = np.column_stack([5 * np.sin(0.15 * t), 5 * np.sin(0.075 * t), np.zeros_like(t)])
    lag = 1.5 * np.exp(-t / 4) + 0.5 * np.exp(-((t - 20) ** 2) / 4) + 0.05
    pos = ref - np.column_stack([lag * np.cos(t), lag * np.sin(t), 0.02 * np.sin(0.3 * t)])
    return ref, pos


def test_tracking_window_is_the_whole_run_minus_the_start():
    """ISE_track = ISE - ISE[0, ts] and IAE_track = IAE - IAE[0, ts], with the whole-run figures
    from tracking_metrics and the part before ts summed here by hand on the grid; ITAE_track =
    ITAE - ITAE[0, ts] - ts IAE_track (the window's weight is t - ts = (t - t0) - ts)."""
    t = grid(83.8, 0.05)
    ref, pos = _rollout_like_error(t)
    tau = np.zeros((t.size - 1, 4))
    whole = M.tracking_metrics(t, ref, pos, tau, CAPACITIES, window=None)
    rec = TP.tracking_phase_metrics(t, ref, pos)
    ts = TP.TRACK_START
    k = int(round(ts / 0.05))
    assert t[k] == ts  # the window opens on a sample: the same nodes on both sides
    e = np.linalg.norm(ref - pos, axis=1)
    a, tt = e[: k + 1], t[: k + 1]
    dt = np.diff(tt)
    before = {
        "ise": float(np.sum(dt * (a[1:] ** 2 + a[:-1] ** 2) / 2)),
        "iae": float(np.sum(dt * (a[1:] + a[:-1]) / 2)),
        "itae": float(np.sum(dt * (tt[1:] * a[1:] + tt[:-1] * a[:-1]) / 2)),
    }
    assert rec["ise_track"] == pytest.approx(whole["ise"] - before["ise"], rel=1e-12)
    assert rec["iae_track"] == pytest.approx(whole["iae"] - before["iae"], rel=1e-12)
    want_itae = whole["itae"] - before["itae"] - ts * rec["iae_track"]
    assert rec["itae_track"] == pytest.approx(want_itae, rel=1e-11)
    assert rec["rmse_track"] == pytest.approx(math.sqrt(rec["ise_track"] / (t[-1] - ts)), rel=1e-15)
    # and the same with metrics.ise's own cut at ts
    assert rec["ise_track"] == pytest.approx(whole["ise"] - M.ise(t, e, ts), rel=1e-12)
    # the catch-up is what the whole run mostly measures
    assert rec["ise_track"] < 0.1 * whole["ise"] and rec["rmse_track"] < whole["rmse"]


def test_window_between_samples_splits_the_whole_run_as_the_trapezoid_does():
    """Off the grid the window opens at the sample of e interpolated at ts: IAE[0, ts]
    (metrics.iae's cut) plus the window's IAE is the whole-run IAE (the trapezoid is exact on
    the piecewise-linear interpolant). For ISE the node's value is e(ts)^2, not the interpolated
    e^2, so the split exceeds the whole by exactly -(h/2) theta (1 - theta) (e_b - e_a)^2 on the
    interval [a, b] that holds ts, theta = (ts - a) / h."""
    h = 0.05
    t = grid(83.8, h)
    ref, pos = _rollout_like_error(t)
    e = np.linalg.norm(ref - pos, axis=1)
    ts = 18.6123  # on the bump, where e changes fast enough for the ISE term to show
    ise, iae, _, length = TP.window_integrals(t, e, ts)
    assert length == pytest.approx(t[-1] - ts, rel=1e-12)
    assert iae + M.iae(t, e, ts) == pytest.approx(M.iae(t, e), rel=1e-13)
    b = int(np.searchsorted(t, ts))
    theta = (ts - t[b - 1]) / (t[b] - t[b - 1])
    node = -(t[b] - t[b - 1]) / 2 * theta * (1 - theta) * (e[b] - e[b - 1]) ** 2
    assert abs(node) > 1e-8
    assert ise + M.ise(t, e, ts) - M.ise(t, e) == pytest.approx(node, rel=1e-6)


# --------------------------------------------------------------------------------------------
# the acquisition time


def test_acquisition_is_the_last_entry_not_the_first():
    """The error falls below 0.25 m at 4.17 s, leaves at 9 s and enters again at 11.714 s for
    good: the acquisition is the last entry, on the interpolant (not snapped to 11.70 or
    11.75)."""
    t = grid(40.0, 0.05)
    knots = ([0, 5, 8, 10, 14, 40], [1.0, 0.1, 0.1, 0.4, 0.05, 0.05])
    e = np.interp(t, *knots)
    got = TP.acquisition_time(t, e)
    assert got == pytest.approx(10 + 0.15 / 0.0875, abs=1e-9)
    first = 0.75 / 0.18  # where it first went below
    assert abs(got - first) > 7
    rec = MT.compute(episode(t, e))
    assert rec["acquisition_time"] == got and rec["acquired"] == 1.0
    # on a clock that starts at 100 s the time is counted from t0
    assert TP.acquisition_time(t + 100.0, e) == pytest.approx(got, abs=1e-9)


def test_never_acquired_always_acquired_and_the_boundary():
    t = grid(40.0, 0.05)
    # ends above: NaN, acquired 0
    e = np.interp(t, [0, 20, 40], [1.0, 0.1, 0.3])
    assert math.isnan(TP.acquisition_time(t, e))
    rec = MT.compute(episode(t, e))
    assert math.isnan(rec["acquisition_time"]) and rec["acquired"] == 0.0
    # below at every sample: 0
    assert TP.acquisition_time(t, np.full(t.size, 0.2)) == 0.0
    # at the threshold is not below: an error held at exactly 0.25 m never acquires
    assert math.isnan(TP.acquisition_time(t, np.full(t.size, 0.25)))
    e = np.interp(t, [0, 10, 40], [1.0, 0.25, 0.25])
    assert math.isnan(TP.acquisition_time(t, e))


def test_a_pass_at_the_end_is_not_an_acquisition():
    """Below the threshold only for the last 3 s: shorter than the 5 s hold, so not acquired;
    with no hold it is an entry at 37 s. A record shorter than the hold cannot show one."""
    t = grid(40.0, 0.05)
    e = np.interp(t, [0, 36, 38, 40], [1.0, 0.5, 0.0, 0.1])
    entry = 36 + 2 * 0.25 / 0.5  # 37 s
    assert math.isnan(TP.acquisition_time(t, e))
    assert TP.acquisition_time(t, e, hold=0.0) == pytest.approx(entry, abs=1e-9)
    assert TP.acquisition_time(t, e, hold=2.99) == pytest.approx(entry, abs=1e-9)
    assert math.isnan(TP.acquisition_time(t, e, hold=3.01))
    short = grid(4.0, 0.05)
    assert math.isnan(TP.acquisition_time(short, np.zeros(short.size)))
    assert TP.acquisition_time(short, np.zeros(short.size), hold=3.9) == 0.0


def test_the_zero_agent_does_not_acquire_the_figure_eight():
    """The figure-eight returns through its start at the end of the period: an agent parked
    there is within 0.25 m for the last 0.3 s (a pass), which the hold does not count."""
    import bauv_env
    from agents import make_agent
    from agents.evaluation import rollout, score

    env = bauv_env.make("BAUV-Lemniscate-v0")
    traj = rollout(env, make_agent("zero", env), seed=0, env_id="BAUV-Lemniscate-v0")
    env.close()
    record = score(traj)
    assert math.isnan(record["acquisition_time"]) and record["acquired"] == 0.0
    e = M.tracking_error(traj.reference, traj.position)
    late = TP.acquisition_time(traj.t, e, hold=0.0)
    assert traj.t[-1] - 1.0 < late < traj.t[-1]
    assert record["rmse_track"] > 4.0  # the figure-eight's 5 m, not tracked


# --------------------------------------------------------------------------------------------
# a record shorter than the window


@pytest.mark.parametrize("T", [15.0, 30.0])
def test_a_record_that_ends_before_the_window_opens_has_no_tracking_keys(T):
    t = grid(T, 0.05)
    e = np.exp(-t / 3)
    rec = MT.compute(episode(t, e))
    assert not set(TP.TRACK_KEYS) & set(rec)
    assert set(TP.ACQUISITION_KEYS) <= set(rec)  # the acquisition is reported on every record
    assert TP.window_integrals(t, e) is None
    assert "ise" in rec and "rmse" in rec  # the whole-run figures are there


def test_a_record_one_step_into_the_window_has_it():
    t = grid(30.05, 0.05)
    e = np.full(t.size, 0.1)
    rec = TP.tracking_phase_metrics(t, *along_x(e))
    assert rec["ise_track"] == pytest.approx(0.01 * 0.05, rel=1e-9)
    assert rec["rmse_track"] == pytest.approx(0.1, rel=1e-9)


# --------------------------------------------------------------------------------------------
# units, with the constants scaled too


def test_units_with_the_threshold_and_the_times_scaled():
    """Lengths by lam (and the threshold with them): the acquisition time is unchanged, the
    integrals scale as m^2 s, m s, m s^2, m. Times by c (and the start and the hold with them):
    the acquisition time scales by c, the integrals by c, c, c^2 and RMSE by 1."""
    t = grid(60.0, 0.01)
    ref, pos = _rollout_like_error(t)
    base = TP.tracking_phase_metrics(t, ref, pos)
    assert base["acquired"] == 1.0 and 20 < base["acquisition_time"] < 30
    lam, c = 3.0, 2.5
    powers = {"ise_track": (2, 1), "iae_track": (1, 1), "itae_track": (1, 2), "rmse_track": (1, 0)}
    powers |= {"acquisition_time": (0, 1), "acquired": (0, 0)}
    for cc in (1.0, c):
        scaled = TP.tracking_phase_metrics(
            cc * t,
            lam * ref,
            lam * pos,
            start=cc * TP.TRACK_START,
            threshold=lam * TP.ACQUISITION_THRESHOLD,
            hold=cc * TP.ACQUISITION_HOLD,
        )
        for key, (a, b) in powers.items():
            assert scaled[key] == pytest.approx(base[key] * lam**a * cc**b, rel=1e-9), key
    # and without scaling the threshold the acquisition does change (so the above can fail)
    assert TP.tracking_phase_metrics(t, lam * ref, lam * pos)["acquisition_time"] != (
        pytest.approx(base["acquisition_time"], rel=1e-6)
    )


# --------------------------------------------------------------------------------------------
# bad arguments


@pytest.mark.parametrize(
    "kw, pattern",
    [
        ({"threshold": 0.0}, "threshold: expected a finite value > 0, got 0.0"),
        ({"threshold": math.nan}, "threshold"),
        ({"threshold": "a"}, "threshold: expected a real number"),
        ({"hold": -1.0}, "hold: expected a finite value >= 0"),
        ({"start": -1.0}, "start: expected a finite value >= 0"),
        ({"start": math.inf}, "start"),
    ],
)
def test_bad_arguments_are_named(kw, pattern):
    t = grid(40.0, 0.05)
    with pytest.raises(ValueError, match=pattern):
        TP.tracking_phase_metrics(t, *along_x(np.zeros(t.size)), **kw)


def test_bad_arrays_are_named():
    t = grid(40.0, 0.05)
    ref, pos = along_x(np.zeros(t.size))
    with pytest.raises(ValueError, match="reference: expected 801 samples"):
        TP.tracking_phase_metrics(t, ref[:-1], pos[:-1])
    with pytest.raises(ValueError, match="strictly increasing"):
        TP.acquisition_time(t[::-1], np.zeros(t.size))
    bad = np.zeros(t.size)
    bad[3] = math.nan
    with pytest.raises(ValueError, match=r"e: expected finite values, got e\[3\]"):
        TP.window_integrals(t, bad)


# --------------------------------------------------------------------------------------------
# where they are reported: the summary, the bar charts, the compare report


def _records():
    """Three pid episodes of which one never acquired, and two zero episodes, neither."""
    base = {"env_id": "BAUV-Test-v0", "ise": 1.0, "ise_track": 0.1}
    pid = [
        base | {"agent": "pid", "seed": s, "acquisition_time": v, "acquired": float(v == v)}
        for s, v in enumerate([10.0, 14.0, math.nan])
    ]
    zero = [
        base | {"agent": "zero", "seed": s, "acquisition_time": math.nan, "acquired": 0.0}
        for s in range(2)
    ]
    return pid + zero


def test_summary_says_over_how_many_episodes_a_mean_is():
    from agents.report import PARTIAL_NOTE, summary_markdown

    text = summary_markdown(_records())
    lines = text.splitlines()
    header = lines[2].split(" | ")
    col = [i for i, h in enumerate(header) if h.startswith("acq.")][0]
    acq = [i for i, h in enumerate(header) if h.startswith("acquired")][0]
    pid = lines[4].split(" | ")
    zero = lines[5].split(" | ")
    # the mean over the 2 acquired episodes (12 ± 2.83), marked 2/3; none: "—"
    assert pid[col] == f"12 ± {np.std([10.0, 14.0], ddof=1):.3g} (2/3)"
    assert zero[col] == "—"
    # the fraction acquired, with no mark (defined in every episode)
    assert pid[acq].startswith("0.67 ± 0.58") and "(" not in pid[acq]
    assert zero[acq].startswith("0.00")
    assert PARTIAL_NOTE in text
    # a summary where every metric is defined everywhere has no note
    full = [r for r in _records() if r["acquired"] == 1.0]
    assert PARTIAL_NOTE not in summary_markdown(full)
    assert "(2/2)" not in summary_markdown(full)


def test_the_bar_charts_take_never_acquired_episodes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from agents.report import _plot_metrics

    path = _plot_metrics(tmp_path, "BAUV-Test-v0", _records())
    assert path.stat().st_size > 1000


def test_the_compare_tables_say_over_how_many():
    from agents.compare_report import _itae_table

    records = _records()
    table, means = _itae_table(records, ["pid", "zero"], ["BAUV-Test-v0"], key="acquisition_time")
    assert "| pid | 12 (2/3) |" in table and "| zero | — |" in table
    assert means == {("pid", "BAUV-Test-v0"): 12.0}
    table, _ = _itae_table(records, ["pid"], ["BAUV-Test-v0"], key="ise_track")
    assert "| pid | 0.1 |" in table


def test_an_evaluation_reports_them_beside_the_whole_run_figures(tmp_path):
    """train.py evaluate's path (agents.evaluation.score, report.write_evaluation) on a short
    real run: the record, the summary's columns in order, the plots."""
    import matplotlib

    matplotlib.use("Agg")
    import json

    import bauv_env
    from agents import make_agent
    from agents.evaluation import rollout, score
    from agents.report import write_evaluation

    env = bauv_env.make("BAUV-Helix-v0")
    traj = rollout(env, make_agent("pid", env), seed=0, env_id="BAUV-Helix-v0")
    env.close()
    record = score(traj)
    assert 0 < record["acquisition_time"] < TP.TRACK_START and record["acquired"] == 1.0
    assert record["rmse_track"] < 0.1 * record["rmse"]
    summary, written = write_evaluation(tmp_path, [record], [traj], {"seeds": [0]})
    header = summary.splitlines()[2]
    labels = [m.label for m in MT.METRICS if m.summary and m.key in record]
    assert header == "| agent | " + " | ".join(labels) + " |"
    assert header.index("| RMSE (m) | ISE from 30 s (m² s) |") > header.index("ITAE 10 s")
    assert "| acq. <0.25 m (s) | acquired |" in header
    saved = json.loads((tmp_path / "metrics.json").read_text())[0]
    assert saved["acquisition_time"] == record["acquisition_time"]
    assert (tmp_path / "metrics_BAUV-Helix-v0.png").stat().st_size > 1000
