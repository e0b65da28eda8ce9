"""The robustness protocol (issue #13, item 2): named, versioned sets kept as data; the
evaluation sets are disjoint from training, in-distribution inside the training ranges,
out-of-distribution outside them, sweeps one factor at a time."""

from __future__ import annotations

import copy
import json
import math

import pytest

import bauv_env
from bauv_env.params import CurrentParams
from bauv_env.protocol import (
    DEFAULT_PROTOCOL,
    PROTOCOL_DIR,
    Protocol,
    list_protocols,
    load_protocol,
    scenario_named,
)
from bauv_env.scenario import (
    FIELD_GROUPS,
    FIELD_NAMES,
    SCENARIO_GROUPS,
    Scenario,
    ScenarioDistribution,
)
from bauv_env.task import make_config

P = load_protocol(DEFAULT_PROTOCOL)
SPEC = json.loads((PROTOCOL_DIR / f"{DEFAULT_PROTOCOL}.json").read_text())


def _outside(train: ScenarioDistribution, scenario: Scenario) -> list[str]:
    """The fields of ``scenario`` beyond the training ranges."""
    ranges = dict(train.ranges)
    out = []
    for name, spans in ranges.items():
        value = getattr(scenario, name)
        if not any(lo <= value <= hi for lo, hi in spans):
            out.append(name)
    return out


def test_the_protocol_is_listed_versioned_and_plain_json():
    assert DEFAULT_PROTOCOL in list_protocols()
    assert P.name == "robustness-v1" and P.version == 1
    assert SPEC["protocol"] == "robustness" and SPEC["version"] == 1
    assert {"train", "in-distribution", "out-of-distribution"} <= set(P.set_names)
    assert any(n.startswith("sweep-") for n in P.set_names)
    assert "train" not in P.evaluation_sets
    # every case names the version it comes from
    for name in P.evaluation_sets:
        assert {c.protocol for c in P.cases(name)} == {"robustness-v1"}
        assert P.cases(name)[0].record()["protocol"] == "robustness-v1"


def test_in_distribution_draws_lie_inside_the_training_ranges():
    train = P.distribution("train")
    cases = P.cases("in-distribution")
    assert len(cases) >= 100
    for case in cases:
        assert train.contains(P.draw(case)), case.seed
    assert P.distribution("in-distribution").ranges == train.ranges


def test_out_of_distribution_draws_lie_outside_the_training_ranges():
    train, ood = P.distribution("train"), P.distribution("out-of-distribution")
    cases = P.cases("out-of-distribution")
    assert len(cases) >= 100
    counts = []
    for case in cases:
        drawn = P.draw(case)
        beyond = _outside(train, drawn)
        assert beyond, case.seed  # at least one factor beyond its training range
        assert ood.contains(drawn)  # and every one within the wider range
        counts.append(len(beyond))
    # the wider ranges contain the training ranges, the excluded box is the training box
    wide = dict(ood.ranges)
    for name, spans in train.ranges:
        ((lo, hi),) = spans
        ((wlo, whi),) = wide[name]
        assert wlo <= lo and hi <= whi, name
    assert {n: b for n, b in ood.exclude} == {
        n: s[0] for n, s in train.ranges if s != dict(ood.ranges)[n]
    }
    assert ood.base == train.base
    assert sum(counts) / len(counts) > 3  # typically many factors out at once


@pytest.mark.parametrize("group", list(SCENARIO_GROUPS))
def test_one_group_out_of_distribution(group):
    """out-of-distribution-<group>: that group's factors beyond the training ranges (at least
    one of them in every draw), every other factor inside them."""
    train = P.distribution("train")
    name = f"out-of-distribution-{group}"
    for case in P.cases(name):
        beyond = _outside(train, P.draw(case))
        assert beyond and {FIELD_GROUPS[f] for f in beyond} == {group}, (case.seed, beyond)


def test_sweeps_change_one_factor_the_rest_nominal():
    nominal_fields = set(FIELD_NAMES)
    for name in P.evaluation_sets:
        if not name.startswith("sweep-"):
            continue
        spec = SPEC["sets"][name]
        fields = spec.get("fields", [spec["factor"]])
        base = Scenario.from_dict(spec["base"])
        cases = P.cases(name)
        values = sorted({c.value for c in cases})
        assert len(values) >= 4, name
        # the grid holds the nominal value, for the curve's reference point
        nominal = getattr(Scenario(), fields[0])
        if nominal is None:  # a current field: None is the env's, CurrentParams' default
            nominal = getattr(CurrentParams(), fields[0].removeprefix("current_"))
        assert nominal in values, name
        for case in cases:
            assert case.factor == spec["factor"] and isinstance(case.scenario, Scenario)
            differs = {f for f in nominal_fields if getattr(case.scenario, f) != getattr(base, f)}
            assert differs <= set(fields), (name, differs)
            assert all(getattr(case.scenario, f) == case.value for f in fields)
        # the same seeds at every value (common random numbers along the curve)
        by_value = {}
        for c in cases:
            by_value.setdefault(c.value, []).append(c.seed)
        assert len({tuple(v) for v in by_value.values()}) == 1, name


def test_evaluation_sets_have_disjoint_seeds_and_a_thousand_episodes():
    seen = {}
    total = 0
    for name in P.evaluation_sets:
        seeds = {c.seed for c in P.cases(name)}
        for other, s in seen.items():
            assert not seeds & s, (name, other)
        seen[name] = seeds
        total += len(P.cases(name))
    assert total >= 1000


def test_an_env_draws_the_cases_scenario_from_its_seed():
    case = P.cases("out-of-distribution")[7]
    env = bauv_env.make("BAUV-LemniscateCurrent-v0", scenario="robustness-v1/out-of-distribution")
    _, info = env.reset(seed=case.seed)
    assert info["scenario"] == P.draw(case)
    assert scenario_named("robustness-v1/train") is P.distribution("train")


@pytest.mark.parametrize("env_id", ["BAUV-Lemniscate-v0", "BAUV-LemniscateCurrent-v0"])
def test_every_set_builds_an_env(env_id):
    """Every scenario of every set passes the env's checks (the true hull at every corner of a
    distribution, the current fields against the env's current)."""
    kwargs = dict(bauv_env.ENV_IDS[env_id])
    trajectory = kwargs.pop("trajectory")
    for name in P.set_names:
        if name in P.evaluation_sets and name.startswith("sweep-"):
            for s in {c.scenario for c in P.cases(name)}:
                make_config(trajectory, scenario=s, **kwargs)
        else:
            make_config(trajectory, scenario=P.distribution(name), **kwargs)


def _broken(mutate):
    spec = copy.deepcopy(SPEC)
    mutate(spec)
    return spec


@pytest.mark.parametrize(
    ("mutate", "error", "match"),
    [
        (lambda s: s.update(version=2), ValueError, r"a changed set is a new version"),
        (lambda s: s.update(extra=1), ValueError, r"unexpected keyword argument\(s\) 'extra'"),
        (lambda s: s["sets"].pop("train"), ValueError, r"among them 'train'"),
        (
            lambda s: s["sets"]["sweep-mass_scale"].update(values=[1.0, -2.0]),
            ValueError,
            r"sweep-mass_scale: Scenario\.mass_scale must be > 0, got -2\.0",
        ),
        (
            lambda s: s["sets"]["sweep-mass_scale"].update(factor="mass_scal"),
            ValueError,
            r"did you mean 'mass_scale'",
        ),
        (
            lambda s: s["sets"]["sweep-mass_scale"]["seeds"].update(start=1_000_010),
            ValueError,
            r"seed 1000010 is in both 'in-distribution' and 'sweep-mass_scale'",
        ),
        (
            lambda s: s["sets"]["train"]["distribution"]["ranges"].update(mass_scale=[1.2, 0.8]),
            ValueError,
            r"ranges\['mass_scale'\] must have low <= high",
        ),
        (
            lambda s: s["sets"]["in-distribution"].update(kind="sweeep"),
            ValueError,
            r"kind must be one of \('distribution', 'sweep'\).*did you mean 'sweep'",
        ),
        (
            lambda s: s["sets"]["in-distribution"].pop("seeds"),
            ValueError,
            r"an evaluation set needs seeds",
        ),
    ],
)
def test_a_malformed_protocol_is_refused_by_name(mutate, error, match):
    with pytest.raises(error, match=match):
        Protocol(DEFAULT_PROTOCOL, _broken(mutate))


def test_protocol_lookups_answer_with_the_names():
    with pytest.raises(ValueError, match=r"is a sweep of 21 scenarios, not a distribution"):
        P.distribution("sweep-mass_scale")
    with pytest.raises(ValueError, match=r"did you mean 'in-distribution'"):
        P.cases("in-distributon")
    with pytest.raises(ValueError, match=r"protocol must be one of"):
        load_protocol("robustness-v0")
    assert math.isclose(P.cases("sweep-heading_noise")[-1].value, math.radians(3.0))
