"""agents: every controller, classical or learned, behind one protocol.

    from agents import make_agent
    agent = make_agent("pid", env)  # "hinf", "ff-disturbance", "ff-inverse-dynamics", "zero",
                                    # "ppo" (path=...); "feedforward" = "ff-inverse-dynamics"
    action, _ = agent.predict(obs)

See :mod:`agents.base` for the protocol, :mod:`agents.registry` for the table of agents and
:mod:`agents.evaluation` for the one evaluation.

The built-in agents are registered below, each builder named by its import path and imported
when the agent is first built: ``import agents`` loads neither numpy nor torch (the command
line sets the thread variables before numpy loads), and no agent module imports this one.
"""

from .base import Agent
from .registry import AgentSpec, agent_names, agent_spec, make_agent, register_agent

__all__ = [
    "ALIASES",
    "Agent",
    "AgentSpec",
    "agent_names",
    "agent_spec",
    "make_agent",
    "register_agent",
]

# The order here is the order of agent_names(), of the command line's help and of the reports.
register_agent(
    "pid",
    "agents.classical:PIDAgent",
    description="four-channel PID tuned on the nominal hull",
)
register_agent(
    "hinf",
    "agents.classical:HinfAgent",
    description="per-channel H-infinity mixed sensitivity",
)
register_agent(
    "ff-disturbance",
    "agents.classical:DisturbanceFeedforwardAgent",
    description="the paper's feedforward + PID: C_ff = -G_d/G_p of the measured current "
    "(set-point response = PID's); needs observe_current=True",
)
register_agent(
    "ff-inverse-dynamics",
    "agents.classical:InverseDynamicsFeedforwardAgent",
    description="the project's feedforward + PID: the hull's inverse dynamics at the "
    "reference (computed force) and the current; needs observe_current=True",
)

# Old names still accepted, each to the name it stands for. An alias is registered with its
# target's builder (the same agent, the same numbers: saved commands and the golden outputs
# keep working) and is scored once: `compare` scores each builder under its first name
# (agents.registry.scored_agents), and so do the tests that sweep the registry.
ALIASES = {"feedforward": "ff-inverse-dynamics"}
for _alias, _target in ALIASES.items():
    register_agent(
        _alias,
        agent_spec(_target).builder,
        kind=agent_spec(_target).kind,
        description=f"alias of {_target}, its old name",
    )
del _alias, _target
register_agent(
    "zero",
    "agents.classical:ZeroAgent",
    kind="reference",
    description="commands nothing: the floor every controller must beat",
)
register_agent(
    "ppo",
    "agents.ppo:build_ppo",
    kind="learned",
    needs_path=True,
    description="a PPO policy, from the folder `train.py train --out PATH` wrote",
)
register_agent(
    "residual-ppo",
    "agents.residual:build_residual_ppo",
    kind="learned",
    needs_path=True,
    description="a PPO correction added to a classical agent's action, from the folder "
    "`train.py train --agent residual-ppo --out PATH` wrote",
)
register_agent(
    "sac",
    "agents.sac:build_sac",
    kind="learned",
    needs_path=True,
    description="a SAC policy, from the folder `train.py train --agent sac --out PATH` wrote",
)
register_agent(
    "pid-tuned",
    "agents.tuned:build_pid_tuned",
    kind="tuned",
    needs_path=True,
    description="a PID tuned by `train.py tune --agent pid --out PATH`",
)
register_agent(
    "hinf-tuned",
    "agents.tuned:build_hinf_tuned",
    kind="tuned",
    needs_path=True,
    description="an H-infinity tuned by `train.py tune --agent hinf --out PATH`",
)
register_agent(
    "ff-disturbance-tuned",
    "agents.tuned:build_ff_disturbance_tuned",
    kind="tuned",
    needs_path=True,
    description="the paper's feedforward + PID, its gains tuned by `train.py tune --agent "
    "ff-disturbance --out PATH`",
)
register_agent(
    "ff-inverse-dynamics-tuned",
    "agents.tuned:build_ff_inverse_dynamics_tuned",
    kind="tuned",
    needs_path=True,
    description="the inverse-dynamics feedforward + PID, its gains tuned by `train.py tune "
    "--agent ff-inverse-dynamics --out PATH`",
)
