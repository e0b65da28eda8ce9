"""The SAC agent: a trained stable-baselines3 SAC policy behind the agent protocol.

``train.py train --agent sac --out OUT`` (:func:`agents.training.train`) writes the folder PPO's
runs write (:mod:`agents.checkpoints`): ``policy.json`` naming ``model.zip`` (SB3's zip with the
policy's JSON description, :mod:`agents.policy_files`) and ``vecnormalize.json``, with
``config.json``, ``curve.csv``, ``best/`` and ``checkpoint/``. ``make_agent("sac", env,
path=OUT)`` loads it without unpickling anything: the ``SACPolicy`` (actor, critics, target
critics) is rebuilt from the description and ``policy.pth`` is read with ``weights_only``.

The agent is :class:`agents.learned.LearnedAgent` (the statistics frozen when it is built, the
trained action repeat) with SAC's deterministic action: the tanh of the actor's mean, rescaled
to the action space, evaluated with the same bits for a row alone and in any batch
(:class:`agents.policy_forward.SquashedMLP`). A PPO folder loaded as ``sac=`` (or a SAC folder
as ``ppo=``) is refused, naming the spec that loads it.
"""

from __future__ import annotations

from .learned import LearnedAgent, load_learned

__all__ = ["SACAgent", "build_sac"]


class SACAgent(LearnedAgent):
    """A SAC policy with frozen observation normalisation (:class:`agents.learned.LearnedAgent`).

    ``predict(obs)`` gives the deterministic action ``unscale(tanh(mu(obs)))``;
    ``deterministic=False`` samples SAC's squashed Gaussian through SB3's ``predict``.
    """

    algorithm = "SAC"


def build_sac(env, path=None, allow_pickle: bool = False, **options) -> SACAgent:
    """Load the SAC agent trained into ``path`` for ``env`` (``train.py train --agent sac``).

    The parameters, the paths it takes and what it raises are :func:`agents.ppo.build_ppo`'s;
    a PPO (or residual PPO) folder is refused, naming ``ppo=`` (or ``residual-ppo=``).
    ``allow_pickle`` loads a SAC zip without the description through ``SAC.load`` (pickle).
    """
    return load_learned(SACAgent, "sac", env, path, allow_pickle, options=options)
