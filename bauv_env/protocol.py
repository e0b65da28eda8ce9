"""The robustness protocol: named, versioned sets of scenarios, kept in the package as data.

A protocol is one JSON file, ``bauv_env/data/protocols/<name>-v<version>.json`` (plain data,
no code; docs/scenarios.md describes it), with

* a training distribution (``train``, for domain randomisation);
* evaluation sets, each a list of episodes (scenario, seed) with seeds of their own, disjoint
  from every other set's: ``in-distribution`` (draws of the training distribution),
  ``out-of-distribution`` (draws from wider ranges, outside the training box), and one-factor
  sweeps ``sweep-<factor>`` (the factor alone over a grid, the rest nominal), for degradation
  curves.

A distribution's episode draws its scenario itself, from the scenario stream of its seed
(:func:`bauv_env.scenario.scenario_stream`), so that every agent scored on a seed meets the same
scenario, current and sensor noise; :meth:`Protocol.draw` gives that scenario without an env.
A changed set is a new version (a new file); records name the version (``Case.protocol``).
"""

from __future__ import annotations

import json
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

from .scenario import FIELD_NAMES, Scenario, ScenarioDistribution, scenario_stream
from .validation import check_keywords, choice, describe, integer

__all__ = [
    "PROTOCOL_DIR",
    "DEFAULT_PROTOCOL",
    "Case",
    "Protocol",
    "list_protocols",
    "load_protocol",
    "scenario_named",
]

PROTOCOL_DIR = Path(__file__).with_name("data") / "protocols"
DEFAULT_PROTOCOL = "robustness-v1"
SET_KINDS = ("distribution", "sweep")
_TOP_KEYS = ("protocol", "version", "description", "notes", "sets")
_SET_KEYS = {
    "distribution": ("kind", "description", "distribution", "seeds"),
    "sweep": ("kind", "description", "base", "factor", "fields", "values", "seeds"),
}


class Case(NamedTuple):
    """One evaluation episode of a protocol set: run ``scenario`` (a Scenario, or a
    distribution the env draws from) on an env reset with ``seed``."""

    protocol: str  # e.g. "robustness-v1": records name the version
    set: str
    index: int
    scenario: Scenario | ScenarioDistribution
    seed: int
    factor: str | None  # a sweep's factor, else None
    value: float | None  # a sweep's value of it

    def record(self) -> dict:
        """The case as plain data for a per-episode record."""
        out = {"protocol": self.protocol, "set": self.set, "index": self.index, "seed": self.seed}
        if self.factor is not None:
            out.update(factor=self.factor, value=self.value)
        if isinstance(self.scenario, Scenario):
            out["scenario"] = self.scenario.to_dict()
        return out


class Protocol:
    """A loaded protocol: its sets by name (:meth:`distribution`, :meth:`cases`)."""

    def __init__(self, name: str, spec: dict):
        self.name = name
        check_keywords(f"protocol {name!r}", spec, _TOP_KEYS, error=ValueError)
        self.version = integer(f"protocol {name!r} version", spec.get("version"), minimum=1)
        if f"{spec.get('protocol')}-v{self.version}" != name:
            raise ValueError(
                f"protocol file {name!r} holds protocol {spec.get('protocol')!r} version "
                f"{self.version}: a changed set is a new version, in a file of its own name"
            )
        self.description = str(spec.get("description", ""))
        self.notes = dict(spec.get("notes", {}))  # why each factor's ranges are what they are
        sets = spec.get("sets")
        if not isinstance(sets, dict) or "train" not in sets:
            raise ValueError(f"protocol {name!r} must have sets, among them 'train'")
        self._specs = sets
        self._distributions: dict[str, ScenarioDistribution] = {}
        self._cases: dict[str, list[Case]] = {}
        for set_name in sets:
            self._parse(set_name)
        self._check_seeds()

    @property
    def set_names(self) -> tuple[str, ...]:
        return tuple(self._specs)

    @property
    def evaluation_sets(self) -> tuple[str, ...]:
        """The sets with seeds (all but the training distribution)."""
        return tuple(n for n in self._specs if n in self._cases)

    def distribution(self, set_name: str) -> ScenarioDistribution:
        """The distribution of a distribution set (``train``, ``in-distribution``, ...)."""
        choice(f"protocol {self.name!r} set", set_name, self._specs)
        if set_name not in self._distributions:
            raise ValueError(
                f"{self.name}/{set_name} is a sweep of {len(self._cases[set_name])} scenarios, not "
                f"a distribution: use load_protocol({self.name!r}).cases({set_name!r})"
            )
        return self._distributions[set_name]

    def cases(self, set_name: str) -> list[Case]:
        """The episodes of an evaluation set, in order."""
        choice(f"protocol {self.name!r} set", set_name, self.evaluation_sets)
        return list(self._cases[set_name])

    def draw(self, case: Case) -> Scenario:
        """The scenario ``case``'s episode runs: its own, or the first draw of its seed's
        scenario stream (what the env draws at ``reset(seed=case.seed)``)."""
        if isinstance(case.scenario, Scenario):
            return case.scenario
        return case.scenario.sample(scenario_stream(case.seed))

    # -- parsing --------------------------------------------------------------------------------

    def _parse(self, set_name: str) -> None:
        owner = f"{self.name}/{set_name}"
        spec = self._specs[set_name]
        if not isinstance(spec, dict):
            raise TypeError(f"{owner} must be a dict, got {describe(spec)}")
        kind = choice(f"{owner} kind", spec.get("kind"), SET_KINDS)
        check_keywords(owner, spec, _SET_KEYS[kind], error=ValueError)
        if kind == "distribution":
            dist = spec.get("distribution")
            if isinstance(dist, str):  # another set's distribution, with seeds of its own
                dist = self.distribution(choice(f"{owner} distribution", dist, self._distributions))
                dist = ScenarioDistribution(dist.base, dist.ranges, dist.exclude, name=owner)
            else:
                dist = ScenarioDistribution.from_dict(dist, name=owner)
            self._distributions[set_name] = dist
            if "seeds" in spec:
                seeds = self._seeds(owner, spec["seeds"])
                self._cases[set_name] = [
                    Case(self.name, set_name, j, dist, s, None, None) for j, s in enumerate(seeds)
                ]
            elif set_name != "train":
                raise ValueError(f"{owner}: an evaluation set needs seeds")
            return
        base = Scenario.from_dict(spec.get("base", {}), owner=f"{owner} base")
        fields = spec.get("fields", [spec.get("factor")])
        for f in fields:
            choice(f"{owner} field", f, FIELD_NAMES)
        values = spec.get("values")
        if not isinstance(values, list) or not values:
            raise TypeError(f"{owner} values must be a non-empty list, got {describe(values)}")
        seeds = self._seeds(owner, spec.get("seeds"))
        cases, j = [], 0
        for value in values:
            try:
                scenario = replace(base, **dict.fromkeys(fields, value))
            except (TypeError, ValueError) as err:
                raise type(err)(f"{owner}: {err}") from None
            for s in seeds:
                cases.append(Case(self.name, set_name, j, scenario, s, spec["factor"], value))
                j += 1
        self._cases[set_name] = cases

    @staticmethod
    def _seeds(owner: str, spec) -> list[int]:
        if not isinstance(spec, dict) or set(spec) != {"start", "count"}:
            raise TypeError(f"{owner} seeds must be {{'start': int, 'count': int}}, got {spec!r}")
        start = integer(f"{owner} seeds start", spec["start"], minimum=0)
        count = integer(f"{owner} seeds count", spec["count"], minimum=1)
        return list(range(start, start + count))

    def _check_seeds(self) -> None:
        """Evaluation sets draw on seeds of their own (a sweep's values share its seeds)."""
        owner = {}
        for set_name, cases in self._cases.items():
            for s in {c.seed for c in cases}:
                if s in owner:
                    raise ValueError(
                        f"protocol {self.name!r}: seed {s} is in both {owner[s]!r} and "
                        f"{set_name!r}; evaluation sets must have disjoint seeds"
                    )
                owner[s] = set_name


def list_protocols() -> list[str]:
    """The protocols shipped with the package, by name ("robustness-v1", ...)."""
    return sorted(p.stem for p in PROTOCOL_DIR.glob("*.json"))


@lru_cache(maxsize=8)
def load_protocol(name: str = DEFAULT_PROTOCOL) -> Protocol:
    """The protocol ``name`` (one of :func:`list_protocols`), parsed and checked."""
    if not isinstance(name, str):
        raise TypeError(f"protocol name must be a str, got {describe(name)}")
    choice("protocol", name, list_protocols())
    with open(PROTOCOL_DIR / f"{name}.json", encoding="utf-8") as fh:
        spec = json.load(fh)
    return Protocol(name, spec)


def scenario_named(name: str) -> Scenario | ScenarioDistribution:
    """``"<protocol>/<set>"`` (e.g. "robustness-v1/train") as an env's ``scenario``: a
    distribution set's distribution."""
    protocol, sep, set_name = name.partition("/")
    if not sep:
        raise ValueError(
            f"scenario {name!r}: a protocol set is named '<protocol>/<set>', e.g. "
            f"'{DEFAULT_PROTOCOL}/train' (protocols: {', '.join(list_protocols())})"
        )
    return load_protocol(protocol).distribution(set_name)
