"""What every learned agent shares: frozen observation statistics, the action repeat, a
batch-invariant deterministic action, and loading a training folder without pickle.

:class:`LearnedAgent` holds a trained stable-baselines3 policy (PPO's ``ActorCriticPolicy`` or
SAC's ``SACPolicy``) with the VecNormalize statistics it was trained with, frozen when the agent
is built; :func:`load_learned` loads one from a folder ``train.py train`` wrote (the files are
:mod:`agents.checkpoints`'), checks it against the env and against the algorithm the agent spec
names (a SAC folder loaded as ``ppo=`` is refused, naming ``sac=``). :class:`agents.ppo.PPOAgent`
and :class:`agents.sac.SACAgent` are this class under their algorithm's name.

torch and stable-baselines3 are imported inside the functions that need them (through
:mod:`agents.checkpoints` when a policy is loaded), so that importing this module stays light.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from .checkpoints import load_policy
from .policy_forward import ExactMLP, SquashedMLP
from .usage import user_input

__all__ = ["LearnedAgent", "exact_forward", "load_learned", "algorithm_of", "SPEC_OF"]

# The agent spec that loads each algorithm's folders, for messages (a residual PPO's folder
# loads as residual-ppo instead: agents.residual).
SPEC_OF = {"ppo": "ppo", "sac": "sac"}


class LearnedAgent:
    """A trained policy with frozen observation normalisation and its action repeat.

    Parameters
    ----------
    model : stable_baselines3 model, or :class:`agents.policy_files.SavedPolicy`
        The trained model; only its policy (and ``action_repeat``) is used.
    obs_rms : stable_baselines3.common.running_mean_std.RunningMeanStd or None
        Observation statistics (mean, var) the policy was trained with; ``None`` when training
        did not normalise observations. A deep copy is kept, so that a training run that keeps
        updating its own statistics cannot move them under a running evaluation.
    clip_obs : float
        Normalised observations are clipped to [-clip_obs, clip_obs], as VecNormalize does.
    epsilon : float
        Added to the variance before the square root, as VecNormalize does.
    path : str or None
        Where the model came from (for messages and ``repr``).

    Notes
    -----
    Deterministic actions have the same bits for an observation alone and in any batch (a
    vector env's rows), so a batched evaluation reproduces the one-env one: the policy's
    deterministic action is evaluated by :func:`exact_forward` (PPO: the mean of its Gaussian,
    an :class:`agents.policy_forward.ExactMLP`; SAC: the tanh of the actor's mean rescaled to
    the action space, a :class:`~agents.policy_forward.SquashedMLP`), each layer's output
    correctly rounded from its exact value (SB3's torch products give a row of a batch other
    last bits than the row alone). It is SB3's ``predict`` to within a float32 rounding per
    layer. The weights are read when the agent is built (as the statistics are frozen then).
    A policy that cannot be evaluated so (an activation other than tanh or ReLU, gSDE, another
    features extractor or distribution) is evaluated by SB3's ``predict`` one row at a time,
    which keeps that property at a row's cost each. ``deterministic=False`` samples through
    SB3's ``predict`` (no such property).

    A model trained with ``action_repeat`` = k (saved in its .zip) decided every k control
    steps; the agent does the same: it queries the policy on the first step of an episode
    (``reset()``, or ``episode_start`` true) and every k steps after, and holds the action in
    between. That is a slower controller than one that acts every step, never a faster one.
    """

    batched = True  # predict takes a batch, each row's action as alone (agents.base)
    algorithm = "learned"  # the algorithm's name in messages ("PPO", "SAC")

    def __init__(
        self,
        model,
        obs_rms=None,
        *,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        path: str | None = None,
    ):
        self.model = model
        self.action_space = model.action_space
        self.observation_space = model.observation_space
        self.path = path
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.action_repeat = int(getattr(model, "action_repeat", 1) or 1)
        self._held = None  # (n, action) held since the last decision, per observation row
        self._age = None  # (n,) control steps since that decision
        self._mlp = exact_forward(model.policy)  # None: SB3's predict, row by row
        if obs_rms is None:
            self._mean = self._std = None
        else:
            obs_rms = copy.deepcopy(obs_rms)
            self._mean = np.asarray(obs_rms.mean, dtype=np.float64)
            self._std = np.sqrt(np.asarray(obs_rms.var, dtype=np.float64) + self.epsilon)

    @classmethod
    def from_vecnormalize(cls, model, vecnormalize=None, *, path: str | None = None):
        """The agent of an in-memory model and its (VecNormalize) statistics, frozen now."""
        if vecnormalize is None or not getattr(vecnormalize, "norm_obs", False):
            return cls(model, None, path=path)
        return cls(
            model,
            vecnormalize.obs_rms,
            clip_obs=vecnormalize.clip_obs,
            epsilon=vecnormalize.epsilon,
            path=path,
        )

    def normalize(self, observation) -> np.ndarray:
        """The observation (one, or a batch along axis 0) as the policy saw it in training."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._mean is None:
            return obs.astype(np.float32)
        # the same formula and float path as VecNormalize.normalize_obs
        return np.clip((obs - self._mean) / self._std, -self.clip_obs, self.clip_obs).astype(
            np.float32
        )

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for a raw (unnormalised) observation, inside the action space.

        ``observation`` is one observation of shape (n,) or a batch (n_envs, n), as
        ``stable_baselines3.common.evaluation.evaluate_policy`` passes; the action has the
        matching shape. ``state`` is returned as given: the policy is an MLP, and the held
        action of an ``action_repeat`` model is kept by the agent (restarted by ``reset()`` or
        ``episode_start``), so callers that do not pass state back get the same actions.
        """
        obs = np.asarray(observation)
        n = self.observation_space.shape[0]
        if obs.shape[-1:] != (n,) or obs.ndim > 2:
            raise ValueError(
                f"observation must have shape ({n},) or (n_envs, {n}) for the "
                f"{self.algorithm} model {self.path or ''}, got {obs.shape}"
            )
        if self.action_repeat == 1:
            return self._act(obs, deterministic), state
        rows = obs.reshape(-1, n)
        if self._held is None or len(self._held) != len(rows):
            self._held = np.zeros((len(rows),) + self.action_space.shape, self.action_space.dtype)
            self._age = np.zeros(len(rows), dtype=np.int64)  # 0: decide now
        if episode_start is not None:
            self._age[np.asarray(episode_start, dtype=bool).reshape(-1)] = 0
        decide = self._age % self.action_repeat == 0
        if decide.any():
            self._held[decide] = self._act(rows[decide], deterministic)
        self._age += 1
        held = self._held.copy()
        return (held if obs.ndim == 2 else held[0]), state

    def _act(self, obs, deterministic):
        normalized = self.normalize(obs)
        if not deterministic:
            action, _ = self.model.predict(normalized, deterministic=False)
        elif self._mlp is not None:
            rows = normalized.reshape(-1, normalized.shape[-1])
            action = self._mlp(rows).reshape(normalized.shape[:-1] + self.action_space.shape)
        elif normalized.ndim == 1:
            action, _ = self.model.predict(normalized, deterministic=True)
        else:  # each row as it would be alone (see the class notes)
            action = np.stack(
                [self.model.predict(row, deterministic=True)[0] for row in normalized]
            )
        low, high = self.action_space.low, self.action_space.high
        return np.clip(action, low, high).astype(self.action_space.dtype)

    def reset(self) -> None:
        """Start a new episode: the next call decides (the policy itself is memoryless)."""
        self._held = self._age = None

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(path={self.path!r}, normalised={self._mean is not None}, "
            f"action_repeat={self.action_repeat})"
        )


# -- the batch-invariant deterministic action ------------------------------------------------


def _linear_stack(modules, last):
    """(weights, activation) of ``[Linear, act] * n`` then ``last`` (a Linear), or None where
    the modules are not that, with one activation of ExactMLP's."""
    import torch

    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    modules = list(modules)
    linears = modules[0::2] + [last]
    activations = {names.get(type(m)) for m in modules[1::2]}
    if (
        len(modules) % 2
        or not all(type(m) is torch.nn.Linear and m.bias is not None for m in linears)
        or None in activations
        or len(activations) > 1
    ):
        return None

    def weights(m):
        return m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()

    return [weights(m) for m in linears], (activations.pop() if activations else "tanh")


def _exact_ppo(policy) -> ExactMLP | None:
    """PPO's deterministic action (the mean of its Gaussian) as an :class:`ExactMLP`, or None
    where the policy is not a flattened Box observation through one stack of Linear layers
    with one activation, then ``action_net``."""
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.torch_layers import FlattenExtractor

    extractor = getattr(policy, "pi_features_extractor", None)
    if (
        not isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution)
        or getattr(policy, "squash_output", True)
        or not isinstance(extractor, FlattenExtractor)
        or not isinstance(getattr(policy, "action_net", None), torch.nn.Linear)
        or len(getattr(policy.observation_space, "shape", ())) != 1
    ):
        return None
    stack = _linear_stack(policy.mlp_extractor.policy_net, policy.action_net)
    return None if stack is None else ExactMLP(*stack)


def _exact_sac(policy) -> SquashedMLP | None:
    """SAC's deterministic action, ``unscale(tanh(mu(latent_pi(x))))``, as a
    :class:`SquashedMLP`, or None where the actor is not a flattened Box observation through
    Linear layers with one activation, then a Linear ``mu`` (gSDE's clipped mean is not)."""
    import torch
    from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
    from stable_baselines3.common.torch_layers import FlattenExtractor

    actor = policy.actor
    if (
        getattr(actor, "use_sde", True)
        or not isinstance(getattr(actor, "action_dist", None), SquashedDiagGaussianDistribution)
        or not isinstance(actor.features_extractor, FlattenExtractor)
        or type(getattr(actor, "mu", None)) is not torch.nn.Linear
        or len(getattr(policy.observation_space, "shape", ())) != 1
        or not policy.squash_output
    ):
        return None
    stack = _linear_stack(actor.latent_pi, actor.mu)
    if stack is None:
        return None
    space = policy.action_space
    return SquashedMLP(ExactMLP(*stack), space.low, space.high)


def exact_forward(policy):
    """The policy's deterministic action as a batch-invariant numpy forward (PPO's
    :class:`ExactMLP`, SAC's :class:`SquashedMLP`), or None where it is not one of those."""
    from stable_baselines3.sac.policies import SACPolicy

    if isinstance(policy, SACPolicy):
        return _exact_sac(policy)
    return _exact_ppo(policy)


# -- loading a training folder ---------------------------------------------------------------


def algorithm_of(model) -> str:
    """``"ppo"`` or ``"sac"``: the algorithm whose policy ``model`` holds (a SavedPolicy's
    described class, or a model SB3 unpickled)."""
    algorithm = getattr(model, "algorithm", None)
    if isinstance(algorithm, str):
        return algorithm
    from stable_baselines3.sac.policies import SACPolicy

    return "sac" if isinstance(getattr(model, "policy", None), SACPolicy) else "ppo"


def _env_obs_size(env) -> int:
    base = getattr(env, "unwrapped", env)
    layout = getattr(base, "layout", None)
    if layout is not None:
        return int(layout.size)
    return int(env.observation_space.shape[-1])


def load_learned(
    cls, algo: str, env, path=None, allow_pickle: bool = False, residual_ok: bool = False,
    options=None,
):  # fmt: skip
    """Load the ``algo`` (``"ppo"``, ``"sac"``) policy trained into ``path`` as a ``cls`` for
    ``env``: the files checked against their manifest, the algorithm against ``algo`` (a
    folder of the other algorithm, or a residual run, is refused naming the spec that loads
    it), the observation and action sizes against the env's.

    See :func:`agents.ppo.build_ppo` for the parameters and what is raised.
    """
    with user_input():  # a wrong folder is the user's error (one line, exit 2)
        name = SPEC_OF[algo]
        if options:
            raise TypeError(
                f"the {name} agent takes only path=... and allow_pickle=..., got unknown options "
                f"{sorted(options)}"
            )
        model, stats, files = load_policy(path, allow_pickle=bool(allow_pickle), algo=algo)
        model_path, stats_path = files.model, files.stats
        label = algo.upper()
        got_algo = algorithm_of(model)
        residual = getattr(model, "residual", None)
        if got_algo != algo:
            spec = "residual-ppo" if residual else SPEC_OF[got_algo]
            raise ValueError(
                f"the policy {str(model_path)!r} is a {got_algo.upper()} policy (`train.py train "
                f"--agent {spec}`), not a {label} one: load it as {spec}=PATH"
            )
        if residual and not residual_ok:  # its actions are corrections to a base agent's
            raise ValueError(
                f"the policy {str(model_path)!r} is a residual policy on the "
                f"{residual.get('base')!r} agent: load it as residual-ppo=PATH (agents.residual)"
            )
        expected = _env_obs_size(env)
        got = model.observation_space.shape
        if got != (expected,):
            raise ValueError(
                f"the {label} model {str(model_path)!r} takes observations of shape {got}, "
                f"but this env's observation layout has {expected} entries: it was trained "
                "with another observation layout (n_preview / observe_current); evaluate it on "
                "an env made with the env_kwargs in its config.json"
            )
        if stats.norm_obs and np.shape(stats.obs_rms.mean) != got:
            raise ValueError(
                f"observation statistics {str(stats_path)!r} have shape "
                f"{np.shape(stats.obs_rms.mean)}, but the model {str(model_path)!r} takes {got}: "
                "the two files come from different runs"
            )
        if model.action_space.shape != env.action_space.shape:
            raise ValueError(
                f"the {label} model {str(model_path)!r} outputs actions of shape "
                f"{model.action_space.shape}, the env expects {env.action_space.shape}"
            )
    return cls.from_vecnormalize(model, stats, path=str(model_path))
