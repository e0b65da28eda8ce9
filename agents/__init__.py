"""agents: every controller, classical or learned, behind one protocol.

    from agents import make_agent
    agent = make_agent("pid", env)            # "hinf", "feedforward", "zero", "ppo"
    action, _ = agent.predict(obs)

See :mod:`agents.base` for the protocol and :mod:`agents.evaluation` for the one evaluation.
"""

from .base import Agent, agent_names, make_agent, register_agent

__all__ = ["Agent", "agent_names", "make_agent", "register_agent"]
