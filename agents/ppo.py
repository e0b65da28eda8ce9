"""The PPO agent: a trained stable-baselines3 model behind the agent protocol.

A training run (:func:`agents.training.train`) writes a folder (its layout and file format are
:mod:`agents.checkpoints`'s)::

    OUT/policy.json        the manifest: the two files below with their SHA-256
    OUT/model.zip          the SB3 PPO model (policy weights, spaces, hyperparameters) with
                           the policy's JSON description
    OUT/vecnormalize.json  the VecNormalize observation statistics it was trained with
    OUT/config.json        the training configuration and manifest

``make_agent("ppo", env, path=OUT)`` loads the model and the statistics together, checked
against the manifest, and freezes the statistics: the policy only ever sees observations
normalised the way it was trained (CleanRL's issues #425 and #532 are what happens when an
evaluation uses fresh statistics). ``path`` may also be the model ``.zip`` itself (its folder's
manifest must name it), ``OUT/best`` (the best model on the held-out evaluation seeds) or
``OUT/checkpoint``. Nothing is unpickled: the policy is rebuilt from the description and its
weights (:mod:`agents.policy_files`). A folder of the format before (``vecnormalize.pkl``)
loads only with ``allow_pickle=True`` (``--allow-pickle``): unpickling runs any code a file
holds.

The agent is :class:`agents.learned.LearnedAgent` (frozen statistics, action repeat, the
batch-invariant deterministic action), which SAC's agent (:mod:`agents.sac`) shares. This module
loads torch and stable-baselines3 (through :mod:`agents.checkpoints`); the registry imports it
only when a "ppo" agent is built, so that ``import agents`` stays light.
"""

from __future__ import annotations

from .learned import LearnedAgent, load_learned

__all__ = ["PPOAgent", "build_ppo"]


class PPOAgent(LearnedAgent):
    """A PPO policy with frozen observation normalisation (:class:`agents.learned.LearnedAgent`).

    Its deterministic action is the mean of the policy's Gaussian, evaluated with the same bits
    for a row alone and in any batch (:class:`agents.policy_forward.ExactMLP`; see the base
    class's notes), and it holds each action for the model's ``action_repeat`` control steps.
    """

    algorithm = "PPO"


def build_ppo(
    env, path=None, allow_pickle: bool = False, _residual_ok: bool = False, **options
) -> PPOAgent:
    """Load the PPO agent trained into ``path`` for ``env``.

    Parameters
    ----------
    env : gymnasium.Env
        A BAUV env (wrapped or not); only its observation layout size is read, to check that
        the model was trained on the same observation layout.
    path : str or pathlib.Path
        The folder ``train.py train --out`` wrote (``policy.json`` naming ``model.zip`` and
        ``vecnormalize.json``), its ``best`` or ``checkpoint`` subfolder, or a model ``.zip``
        its folder's manifest names.
    allow_pickle : bool
        Also load the files of the format before (pickled statistics, a zip without the
        policy's description) through pickle, which runs any code they hold: only for files
        you trust. Without it they are refused (``agents.checkpoints.PickleRequired``).
    **options
        None are accepted; an unknown one raises ``TypeError`` rather than being ignored.

    Raises
    ------
    FileNotFoundError
        A missing folder, model or statistics file.
    ValueError
        A corrupted file, a pair that does not match its manifest, a pickled file without
        ``allow_pickle``, a SAC or residual policy (naming ``sac=`` or ``residual-ppo=``), or
        a model whose observation size differs from the env's layout.
    """
    return load_learned(
        PPOAgent, "ppo", env, path, allow_pickle, residual_ok=_residual_ok, options=options
    )
