"""The agent registry: one table of every agent, and ``make_agent`` / ``agent_names`` over it.

Each entry (:class:`AgentSpec`) carries what the rest of the project needs to know about an
agent: its name, its builder, its kind, whether it is loaded from ``path=...`` and a one-line
description. The command line's help, the comparison's list of classical agents and the tests'
parametrisations read this table, so that adding an agent is its code plus one
:func:`register_agent` call.

Kinds:

* ``"classical"``: a control law of :mod:`controllers` (the comparison scores these);
* ``"reference"``: a floor that controls nothing (``zero``): evaluated like the others, left
  out of the comparison, whose question is how PPO fares against the paper's controllers;
* ``"learned"``: a trained policy, loaded from the folder its training wrote.
* ``"tuned"``: a classical agent whose design a study searched (``train.py tune``,
  :mod:`agents.tune`), loaded from the folder the study wrote; kept apart from ``"classical"``
  so that the comparison's list of classical agents does not change.

A builder may be given as ``"module:attribute"``, imported on first use. The built-in agents
are registered that way by the package (:mod:`agents`), so that ``import agents`` imports no
agent module (neither numpy nor torch: the command line sets the thread variables before
numpy loads) and this module imports none either: no import cycle.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "KINDS",
    "AgentSpec",
    "register_agent",
    "agent_spec",
    "agent_names",
    "scored_agents",
    "make_agent",
]

KINDS = ("classical", "reference", "learned", "tuned")


@dataclass(frozen=True)
class AgentSpec:
    """One registered agent."""

    name: str
    """The name ``make_agent`` and the command line take."""
    builder: Callable[..., Any] | str
    """``builder(env, **options) -> Agent``, or ``"module:attribute"`` naming it."""
    kind: str
    """One of :data:`KINDS`."""
    description: str = ""
    """One line, for the command line's help."""
    needs_path: bool = False
    """Built from ``path=...`` (the command line's ``NAME=PATH``)."""

    @property
    def usage(self) -> str:
        """How the command line names it: ``pid``, ``ppo=PATH``."""
        return f"{self.name}=PATH" if self.needs_path else self.name

    def build(self, env, **options):
        builder = self.builder
        if isinstance(builder, str):
            module, _, attribute = builder.partition(":")
            builder = getattr(importlib.import_module(module), attribute)
        return builder(env, **options)


_REGISTRY: dict[str, AgentSpec] = {}


def register_agent(
    name: str,
    builder: Callable[..., Any] | str | None = None,
    *,
    kind: str = "classical",
    description: str = "",
    needs_path: bool = False,
):
    """Register ``builder(env, **options) -> Agent`` under ``name``; returns the builder.

    Without ``builder``, a decorator: ``@register_agent("mine", kind="learned")``. A name
    registered again replaces the earlier entry.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")

    def wrap(builder):
        _REGISTRY[name] = AgentSpec(name, builder, kind, description, needs_path)
        return builder

    return wrap if builder is None else wrap(builder)


def agent_spec(name: str) -> AgentSpec:
    """The registry entry of ``name``; a ValueError lists the valid names and the nearest."""
    if name not in _REGISTRY:
        # here, not at the top: `import agents` loads no numpy (bauv_env does)
        from bauv_env.validation import choice

        choice("agent", name, _REGISTRY)
    return _REGISTRY[name]


def agent_names(kind: str | None = None) -> tuple[str, ...]:
    """The registered names in registration order, or those of one ``kind``."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return tuple(n for n, spec in _REGISTRY.items() if kind is None or spec.kind == kind)


def make_agent(name: str, env, **options):
    """Build the agent called ``name`` for ``env`` (a BAUV env, wrapped or not).

    Classical agents take their nominal model from ``options`` (``nominal=HullParams(...)``),
    never from the env's true plant parameters; they read only the env's interface (its
    observation layout, dt and capacities).
    """
    return agent_spec(name).build(env, **options)


def scored_agents(kind: str = "classical") -> tuple[str, ...]:
    """The registered agents of ``kind`` that a comparison scores, each agent once.

    An alias (a second name registered with the same builder, such as ``feedforward`` for
    ``ff-inverse-dynamics``, see :mod:`agents`) would score the same agent twice; only the
    first name of each builder is kept, in registration order.
    """
    seen, names = [], []
    for name in agent_names(kind=kind):
        builder = agent_spec(name).builder
        if builder not in seen:
            seen.append(builder)
            names.append(name)
    return tuple(names)
