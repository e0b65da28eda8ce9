"""Training the learned agents: :func:`train` is what ``python train.py train`` runs.

stable-baselines3 PPO (``agent="ppo"``, or ``"residual-ppo"``: :mod:`agents.residual`) or SAC
(``agent="sac"``) with an MLP policy on vectorised BAUV envs (:mod:`agents.train_env`),
observations normalised by ``VecNormalize`` (PPO's rewards too; SAC's not, see
``agents/hyperparams/sac.yml``), hyperparameters from ``agents/hyperparams/ppo.yml`` or
``sac.yml`` keyed by env id (:mod:`agents.hyperparams`). Both run through the same code below:
the same training envs, seeds, folder, learning curve, checkpoints and signals.

Every ``eval_freq`` steps the current policy, with the normalisation statistics frozen at that
moment, is scored by :func:`agents.evaluation.rollout` / :func:`~agents.evaluation.score` on
held-out seeds (1000, 1001, ...: the benchmark's own seeds 0-9 are never seen in training) of
envs without the training randomisation; the row goes to ``OUT/curve.csv`` (written and read
here) and the best policy by ITAE to ``OUT/best``. Evaluations and checkpoints happen at
update boundaries (the first after each ``eval_freq`` steps, before the next rollout), so that a
checkpoint holds every step it counts and a curve row scores the policy updated with them. A
checkpoint (model, statistics, ``state.json``; the format is :mod:`agents.checkpoints`') is
written atomically to ``OUT/checkpoint`` at each evaluation and when training is asked to stop
(SIGTERM or Ctrl-C: at the end of the update under way; a second Ctrl-C stops at once and keeps
the last checkpoint), and ``resume=True`` continues from it at the step it stopped. A resume
keeps the run's settings (only the budget and the evaluation period may change), and a run
that has its budget resumes to nothing. A new run never replaces a previous one in its folder
without ``overwrite=True``, and only once every input has been checked.

SAC's boundaries are SB3's off-policy ones: after the updates that follow each ``train_freq``
vector steps (every 64 control steps with ``sac.yml``). SAC's replay buffer is not in the
checkpoint (it would be ~80 MB per checkpoint at the default size, and the env RNG states are
not checkpointed either, so no resume is the uninterrupted run bit for bit): a resumed SAC run
restarts with an empty buffer, collects ``max(learning_starts, batch_size)`` decisions with its
current policy, without updates, and then updates as before. It says so on stderr and in the
result's ``note``, and every checkpoint's ``state.json`` records the steps at which the run
restarted its buffer (``replay_buffer_restarts``) and ``"replay_buffer": "not saved"``.

Output folder::

    OUT/policy.json, OUT/model.zip,       the final policy: the manifest, the model and its
    OUT/vecnormalize.json                 statistics (load them with
                                          make_agent("ppo", env, path=OUT); a SAC run's
                                          with make_agent("sac", ...))
    OUT/config.json                       hyperparameters, seeds, versions (agents.report.manifest)
    OUT/curve.csv                         the learning curve
    OUT/best/                             the best policy on the held-out seeds
    OUT/checkpoint/                       the latest checkpoint (resume from it)
    OUT/tb/                               TensorBoard logs
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

import bauv_env

from .checkpoints import (
    BEST_DIR,
    CHECKPOINT_DIR,
    CHECKPOINT_STATE,
    CONFIG_FILE,
    clear_previous_run,
    env_steps,
    load_checkpoint,
    previous_run,
    publish_policy,
    read_checkpoint_state,
    save_checkpoint,
    save_policy,
)
from .curve import CURVE_FIELDS, CURVE_FILE, CURVE_METRICS, PRIMARY, read_curve, write_curve
from .evaluation import rollout, score
from .hyperparams import PPO_KEYS, SAC_KEYS, eval_env_kwargs, load_hyperparams
from .ppo import PPOAgent
from .progress import Progress
from .registry import make_agent
from .report import atomic_write_text, manifest
from .residual import DEFAULT_AUTHORITY, DEFAULT_BASE, ResidualAgent, residual_overrides
from .resume import finished_run, restore_model, run_paths
from .sac import SACAgent
from .train_checks import algo_of, check_config, check_hyperparams, resume_settings
from .train_env import make_train_env
from .usage import UsageError, user_input

__all__ = [
    "TrainConfig",
    "train",
    "ppo_kwargs",
    "sac_kwargs",
    "evaluate_and_checkpoint",
    "read_curve",
    "write_curve",
    "train_env_seed",
    "EVAL_SEED_BASE",
    "TRAIN_SEED_BASE",
    "CURVE_FIELDS",
]

EVAL_SEED_BASE = 1000  # held-out evaluation seeds during training: 1000, 1001, ...
# Training env i starts from seed TRAIN_SEED_BASE + 1000 * seed + i (and continues its own RNG),
# so that no training episode replays the current or start of an evaluation seed (0-9, 1000+).
TRAIN_SEED_BASE = 10_000_000


@dataclass
class TrainConfig:
    """One training run (the fields are ``train.py train``'s options)."""

    env_id: str = "BAUV-Lemniscate-v0"
    """Registered BAUV env id; selects the entry of the hyperparameter file."""
    agent: str = "ppo"
    """``"ppo"``; ``"residual-ppo"``: a PPO whose action is added to the ``base`` agent's
    (:mod:`agents.residual`; loaded as ``residual-ppo=OUT``); or ``"sac"``: SAC with
    ``agents/hyperparams/sac.yml`` (loaded as ``sac=OUT``). A resume must name the run's
    algorithm (``sac`` for a SAC checkpoint, ``ppo`` or ``residual-ppo`` for a PPO one)."""
    base: str | None = None
    """The residual run's base agent, a classical agent (None: ``ff-inverse-dynamics``)."""
    authority: float | None = None
    """The residual's share of each channel's capacity, in (0, 1] (None: 0.05)."""
    total_timesteps: int | None = None
    """Control steps (dt = 0.05 s) to train for, summed over the envs, whatever the action
    repeat; None: the hyperparameter file's value (``n_timesteps * k`` in the zoo's form, see
    ``agents/hyperparams/ppo.yml``). SB3 learns ``ceil(total_timesteps / action_repeat)``
    decisions in whole rollouts of ``n_steps * n_envs`` decisions, so the run ends at the first
    multiple of ``action_repeat * n_steps * n_envs`` control steps at or above the budget
    (:func:`agents.hyperparams.steps_run`: 5,013,504 for the default 5,000,000); the progress
    bar counts control steps up to that step."""
    seed: int | None = None
    """Seeds PPO (torch, numpy, random) and the training envs (env i gets
    train_env_seed(seed) + i = 10,000,000 + 1000 seed + i, far from the evaluation seeds).
    None: 0 for a new run, the checkpoint's on a resume (another value is refused there)."""
    n_envs: int | None = None
    """Parallel training envs; None: the hyperparameter file's value (on a resume, the run's:
    another value is refused)."""
    out: str | os.PathLike = "runs/ppo"
    """Output folder (policy.json, model.zip, vecnormalize.json, config.json, curve.csv, best/,
    checkpoint/, tb/)."""
    hyperparams: str | os.PathLike | dict | None = None
    """A YAML file keyed by env id replacing ``agents/hyperparams/ppo.yml`` (``sac.yml`` for
    ``agent="sac"``), or a dict of overrides merged over that file's entry for ``env_id`` (on a
    resume, refused where it differs from the run's). A residual run (``agent="residual-ppo"``)
    without a file takes ``agents/hyperparams/residual-ppo.yml``'s changes under the dict's."""
    resume: bool = False
    """Continue from ``OUT/checkpoint`` at the step it stopped (its settings are kept; only
    ``total_timesteps`` and ``eval_freq`` apply). A run that has its budget resumes to
    nothing; a larger ``total_timesteps`` trains it on."""
    overwrite: bool = False
    """Replace a previous run in ``out`` (without it, a new run there is refused). The old
    files are removed only once every input is checked and the new model is built."""
    allow_pickle: bool = False
    """Resume from a checkpoint of the format before (pickled statistics): unpickling runs any
    code the file holds, so only for files you trust."""
    progress: bool = True
    """Show progress: a bar on a terminal, a line every 30 s in a log."""
    eval_freq: int | None = None
    """Env steps between evaluations and checkpoints; None: the hyperparameter file's value."""
    randomise: str | None = None
    """Domain randomisation: a protocol name (e.g. ``"robustness-v1"``); the training envs draw
    each episode's scenario from its training distribution (``scenario="<name>/train"`` in
    the hyperparameters' ``env_kwargs``; the learning curve's evaluation envs stay nominal).
    Not with ``resume`` (a resumed run keeps its settings)."""
    torch_threads: int = 1
    """torch intra-op threads. One: the MLP is small, and on a shared 2-core machine a second
    thread stalls (measured 100x slower updates while another process is busy)."""


def ppo_kwargs(hp: dict) -> dict:
    """The PPO constructor's keyword arguments from ``hp`` (schedules and activations parsed)."""
    return _parsed({k: copy.deepcopy(v) for k, v in hp.items() if k in PPO_KEYS})


def sac_kwargs(hp: dict) -> dict:
    """The SAC constructor's keyword arguments from ``hp`` (schedules, activations and
    ``train_freq`` parsed: ``[n, "step"]`` as SB3's tuple)."""
    kw = _parsed({k: copy.deepcopy(v) for k, v in hp.items() if k in SAC_KEYS})
    if isinstance(kw.get("train_freq"), list):
        kw["train_freq"] = tuple(kw["train_freq"])
    return kw


def _parsed(kw: dict) -> dict:
    """RL Zoo's schedule strings and activation names in ``kw`` as SB3 takes them."""
    lr = kw.get("learning_rate")
    if isinstance(lr, str):
        # RL Zoo's "lin_3e-4": linear decay to zero over the run; the policy refines its
        # precision at the end, which is what ITAE (time-weighted error) rewards.
        if not lr.startswith("lin_"):
            raise ValueError(f"learning_rate must be a number or 'lin_<number>', got {lr!r}")
        kw["learning_rate"] = LinearSchedule(float(lr[4:]), 0.0, 1.0)
    pk = kw.get("policy_kwargs")
    if pk and isinstance(pk.get("activation_fn"), str):
        names = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}
        name = pk["activation_fn"].lower()
        if name not in names:
            raise ValueError(
                f"policy_kwargs.activation_fn must be one of {tuple(names)}, "
                f"got {pk['activation_fn']!r}"
            )
        pk["activation_fn"] = names[name]
    return kw


def train_env_seed(seed: int) -> int:
    """The first training env's first seed (env i gets this + i), far from evaluation seeds."""
    return TRAIN_SEED_BASE + 1000 * int(seed)


# -- the training run ------------------------------------------------------------------------


class _Run:
    """State of one training run shared by the callback and :func:`train`."""

    def __init__(self, cfg, hp: dict, seed: int, out: Path, wall_before: float, curve: list):
        self.cfg, self.hp, self.seed, self.out = cfg, hp, seed, out
        self.algo = algo_of(cfg.agent)
        # the agent the checkpoint records (a resumed residual run is residual-ppo whatever
        # --agent said: its hyperparameters hold the residual)
        self.agent = self.algo if self.algo == "sac" or not hp.get("residual") else "residual-ppo"
        # SAC: the steps (control steps) at which a resume restarted the replay buffer, and
        # the SB3 step count until which the updates wait for it to refill (None: not now)
        self.buffer_restarts: list = []
        self.refill_until = None
        self.wall_before = wall_before  # s spent in earlier (resumed) parts of this run
        self.t0 = time.perf_counter()
        self.curve = curve
        # the rule that saved OUT/best, so that a resumed run keeps only a better one
        self.best_score = min(
            (
                r[f"eval_{PRIMARY}"]
                for r in curve
                if r.get(f"eval_{PRIMARY}") is not None and not r.get("eval_failed")
            ),
            default=math.inf,
        )
        self.stop_requested = False  # SIGTERM or Ctrl-C: stop at the next update boundary
        self.stopped = False  # stopped there, after a checkpoint
        self.checkpoint_steps = None  # the steps of the latest checkpoint on disk
        self.first_actions = None
        self.eval_seeds = [EVAL_SEED_BASE + i for i in range(int(hp["n_eval_seeds"]))]
        self.eval_env_ids = list(hp["eval_env_ids"])
        self._eval_envs = None

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self.t0

    def eval_envs(self):
        if self._eval_envs is None:
            kw = eval_env_kwargs(self.hp)
            self._eval_envs = {e: bauv_env.make(e, **kw) for e in self.eval_env_ids}
        return self._eval_envs

    def evaluate(self, model, vecnorm) -> dict:
        """Score the current policy (statistics frozen now) on the held-out seeds."""
        agent_class = SACAgent if self.algo == "sac" else PPOAgent
        policy = agent_class.from_vecnormalize(model, vecnorm)
        residual = self.hp.get("residual")
        name = self.algo if residual is None else "residual-ppo"
        records, returns = [], []
        for env_id, env in self.eval_envs().items():
            agent = policy
            if residual is not None:  # the policy's corrections on a base agent of this env
                base = make_agent(residual["base"], env)
                agent = ResidualAgent(
                    base, policy, residual["authority"], base_name=residual["base"]
                )
            for seed in self.eval_seeds:
                traj = rollout(env, agent, seed, agent_name=name, env_id=env_id)
                records.append(score(traj))
                returns.append(float(traj.reward.sum()))
        row = {"eval_ep_reward": float(np.mean(returns))}
        for key in CURVE_METRICS:
            row[f"eval_{key}"] = float(np.mean([r[key] for r in records]))
        row["eval_failed"] = int(sum(bool(r["terminated"]) for r in records))
        for env_id in self.eval_env_ids:
            row[f"{PRIMARY}:{env_id}"] = float(
                np.mean([r[PRIMARY] for r in records if r["env_id"] == env_id])
            )
        return row

    def state(self) -> dict:
        """What a checkpoint records of the run besides its files (see resume in train)."""
        state = {
            "env_id": self.cfg.env_id,
            "agent": self.agent,
            "seed": self.seed,
            "total_timesteps": self.hp["total_timesteps"],
            "hyperparams": self.hp,
            "wall_time_s": self.wall(),
            "first_actions": self.first_actions,
        }
        if self.algo == "sac":  # what a resume of this checkpoint cannot restore
            state["replay_buffer"] = "not saved"
            state["replay_buffer_restarts"] = list(self.buffer_restarts)
        return state

    def checkpoint(self, model) -> None:
        save_checkpoint(
            self.out / CHECKPOINT_DIR, model, model.get_vec_normalize_env(), self.state()
        )
        self.checkpoint_steps = env_steps(model)

    def close(self):
        for env in (self._eval_envs or {}).values():
            env.close()


class _TrainingCallback(BaseCallback):
    """Evaluates, logs the curve, keeps the best policy and checkpoints at update boundaries.

    SB3 calls ``_on_rollout_start`` after each update (and before the first rollout): there
    the model holds every step it counts, updated. The first boundary at or after each
    multiple of ``eval_freq`` evaluates and checkpoints; a stop request checkpoints there and
    ends the run at the next step (whose data are not kept).
    """

    def __init__(self, run: _Run, eval_freq: int, progress: bool):
        super().__init__()
        self.run = run
        # the action the envs were given: PPO's clipped to the space, SAC's squashed
        self.action_key = "actions" if run.algo == "sac" else "clipped_actions"
        self.gradient_steps = None  # SAC's, held back while a resumed run refills its buffer
        self.eval_freq = int(eval_freq)
        self.next_eval = None
        self.progress = progress
        self.bar = None

    def _on_training_start(self):
        from .hyperparams import steps_run

        done = env_steps(self.model)
        self.next_eval = (done // self.eval_freq + 1) * self.eval_freq
        # the bar counts control steps (env_steps), up to the step the run ends at: the budget
        # in control steps rounded up to whole rollouts, as SB3 runs it
        asked = int(self.run.hp["total_timesteps"])
        k = int(getattr(self.model, "action_repeat", 1))
        if isinstance(self.model, SAC):  # a "rollout": the train_freq vector steps of an update
            n_steps = int(self.model.train_freq.frequency)
        else:
            n_steps = int(self.model.n_steps)
        n_envs = int(self.model.n_envs)
        if self.run.refill_until is not None:  # no updates until the buffer is refilled
            self.gradient_steps, self.model.gradient_steps = self.model.gradient_steps, 0
        total = steps_run(asked, k, n_steps, n_envs, done)
        self.bar = Progress(total, "train", "steps", enabled=self.progress, initial=done)
        if total != asked:
            self.bar.message(
                f"train: {asked:,} steps asked, rounded up to whole rollouts of "
                f"{k * n_steps * n_envs:,} steps ({n_steps} decisions x {n_envs} envs x action "
                f"repeat {k}): {total:,} steps"
            )

    def _on_rollout_start(self):
        steps = env_steps(self.model)
        if steps >= self.next_eval:
            self.next_eval = (steps // self.eval_freq + 1) * self.eval_freq
            row = evaluate_and_checkpoint(self.run, self.model, self.logger)
            self.bar.note(f"eval {PRIMARY} {row[f'eval_{PRIMARY}']:.1f} at {steps:,} steps")
        if self.run.stop_requested and not self.run.stopped:
            if self.run.checkpoint_steps != steps:
                self.run.checkpoint(self.model)
            self.run.stopped = True

    def _on_step(self) -> bool:
        if self.run.first_actions is None and self.action_key in self.locals:
            self.run.first_actions = np.asarray(self.locals[self.action_key]).tolist()
        if self.run.refill_until is not None and self.model.num_timesteps >= self.run.refill_until:
            # this step's transition completes the refill: the updates after it run again
            self.model.gradient_steps = self.gradient_steps
            self.run.refill_until = None
        self.bar.set(env_steps(self.model))
        return not self.run.stopped

    def _on_training_end(self):
        self.bar.close()


def evaluate_and_checkpoint(run: _Run, model, logger=None) -> dict:
    """One learning-curve row: evaluate, keep the best, write the curve and a checkpoint."""
    vecnorm = model.get_vec_normalize_env()
    row = {"timesteps": env_steps(model)}
    if run.curve and run.curve[-1]["timesteps"] == row["timesteps"]:
        if run.checkpoint_steps != row["timesteps"]:
            run.checkpoint(model)
        return run.curve[-1]  # already evaluated at this step
    eps = [ep for ep in (model.ep_info_buffer or [])]
    row["train_ep_reward"] = float(np.mean([ep["r"] for ep in eps])) if eps else None
    row["train_ep_length"] = float(np.mean([ep["l"] for ep in eps])) if eps else None
    row.update(run.evaluate(model, vecnorm))
    row["wall_time_s"] = round(run.wall(), 2)
    run.curve.append(row)
    if logger is not None:
        for key in CURVE_METRICS:
            logger.record(f"eval/{key}", row[f"eval_{key}"])
    if row[f"eval_{PRIMARY}"] < run.best_score and not row["eval_failed"]:
        run.best_score = row[f"eval_{PRIMARY}"]
        save_policy(run.out / BEST_DIR, model, vecnorm, {"curve_row": row})
        atomic_write_text(run.out / BEST_DIR / "best.json", json.dumps(row, indent=1))
    write_curve(run.out / CURVE_FILE, run.curve)
    run.checkpoint(model)
    return row


class _StopOnSignal:
    """SIGTERM, or a first Ctrl-C, asks the run to stop at the next update boundary (it
    checkpoints there and returns); a second Ctrl-C raises KeyboardInterrupt at once.

    Installed only from the main thread (Python's rule for signal handlers); the previous
    handlers are restored on exit.
    """

    def __init__(self, run: _Run):
        self.run, self.previous = run, {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self.previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        if not self.run.stop_requested:
            print(
                "stopping at the end of the update under way (then a checkpoint); "
                "Ctrl-C again stops at once and keeps the last checkpoint",
                file=sys.stderr,
            )
        self.run.stop_requested = True
        if signum == signal.SIGINT:  # the next Ctrl-C raises KeyboardInterrupt
            # Python's own handler, not the one found on entry: a process started in the
            # background of a non-interactive shell inherits SIGINT ignored, and would then
            # ignore the second Ctrl-C that the message promises will stop it.
            signal.signal(signal.SIGINT, signal.default_int_handler)

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def _new_model(hp: dict, vecnorm, seed: int, out: Path, *, algo: str = "ppo"):
    """The PPO (``algo="sac"``: SAC) of a run's hyperparameters (a resume loads its weights
    into the same)."""
    algorithm, kwargs = (SAC, sac_kwargs(hp)) if algo == "sac" else (PPO, ppo_kwargs(hp))
    model = algorithm(
        hp["policy"],
        vecnorm,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=str(out / "tb"),
        **kwargs,
    )
    # saved in model.zip with the weights: the agent that loads it holds its actions
    model.action_repeat = int(hp["action_repeat"])
    model.residual = hp.get("residual")  # and adds them to its base agent's (agents.residual)
    if model.residual is not None:
        # the residual's mean action starts at exactly 0: the untrained agent is its base
        with torch.no_grad():
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.zero_()
    return model


def train(cfg: TrainConfig) -> dict:
    """Train PPO on ``cfg.env_id`` and write the run to ``cfg.out`` (see the module docstring).

    Returns
    -------
    dict
        ``out``, ``model``, ``vecnormalize``, ``manifest``, ``config``, ``curve_csv``,
        ``best``, ``checkpoint`` (paths), ``num_timesteps`` (steps done in total: those of the
        last checkpoint when interrupted), ``timesteps_this_run``, ``wall_time_s`` (this
        call), ``total_wall_time_s`` (all parts of a resumed run), ``steps_per_s`` (this call,
        evaluations included), ``interrupted`` (SIGTERM or Ctrl-C: only the checkpoint was
        written; continue with ``resume=True``), ``first_action`` (env 0's first training
        action, a determinism fingerprint; every env's is in ``checkpoint/state.json``),
        ``note`` (what a resume found, or None) and ``curve`` (the learning-curve rows).
    """
    t_start = time.perf_counter()
    with user_input():  # every input checked before the run allocates or removes anything
        check_config(cfg)
        algo = algo_of(cfg.agent)
        out = Path(cfg.out)
        ckpt = out / CHECKPOINT_DIR
        if cfg.resume:
            if not (ckpt / CHECKPOINT_STATE).is_file():
                raise FileNotFoundError(
                    f"resume=True but {str(ckpt / 'state.json')!r} does not exist: no "
                    f"checkpoint to resume in {str(out)!r} (train without --resume first)"
                )
            state = read_checkpoint_state(ckpt, legacy_ok=cfg.allow_pickle)
            hp, seed = resume_settings(cfg, state, repr(str(ckpt / CHECKPOINT_STATE)))
            done = int(state["num_timesteps"])
            wall_before = float(state.get("wall_time_s", 0.0))
            curve = [r for r in read_curve(out / CURVE_FILE) if r["timesteps"] <= done]
        else:
            # None, a YAML path or overrides
            hyperparams = cfg.hyperparams
            if cfg.agent == "residual-ppo" and not isinstance(hyperparams, (str, os.PathLike)):
                # ppo.yml's entry with residual-ppo.yml's changes, then the caller's
                hyperparams = residual_overrides(hyperparams)
            hp = load_hyperparams(cfg.env_id, hyperparams, algo=algo)
            if cfg.randomise is not None:
                hp["env_kwargs"] = {**hp["env_kwargs"], "scenario": f"{cfg.randomise}/train"}
            if cfg.agent == "residual-ppo":
                hp["residual"] = {
                    "base": cfg.base or DEFAULT_BASE,
                    "authority": DEFAULT_AUTHORITY if cfg.authority is None else cfg.authority,
                }
            for name in ("total_timesteps", "n_envs", "eval_freq"):
                if getattr(cfg, name) is not None:
                    hp[name] = getattr(cfg, name)
            seed = 0 if cfg.seed is None else int(cfg.seed)
            done, wall_before, curve = 0, 0.0, []
        check_hyperparams(cfg.env_id, hp, algo)
        if cfg.resume:
            if done >= int(hp["total_timesteps"]):
                return finished_run(out, state, hp, t_start)
            stats, params = load_checkpoint(ckpt, state, allow_pickle=cfg.allow_pickle)
        else:
            found = previous_run(out)
            if found is not None and not cfg.overwrite:
                raise UsageError(
                    f"--out {str(out)!r} holds {found}: continue it with --resume, replace it "
                    "with --overwrite, or train into another --out folder"
                )
        out.mkdir(parents=True, exist_ok=True)

    torch.set_num_threads(int(cfg.torch_threads))

    run = _Run(cfg, hp, seed, out, wall_before, curve)
    venv = make_train_env(cfg.env_id, hp["n_envs"], hp)
    note = None
    try:
        if cfg.resume:
            if isinstance(stats, VecNormalize):  # a pickle of the format before
                stats.set_venv(venv)
                vecnorm = stats
            else:
                vecnorm = stats.vecnormalize(venv)
            model = _new_model(hp, vecnorm, seed, out, algo=algo)
            restore_model(model, params, state, repr(str(ckpt / state["model"])))
            run.first_actions = state.get("first_actions")
            run.checkpoint_steps = done
            if algo == "sac":
                note = _restart_buffer(run, model, state, done)
            # new draws for the resumed part (the env RNG states are not checkpointed), still
            # a function of (seed, step) only
            model.set_random_seed(seed + done)
            model.env.seed(train_env_seed(seed) + done)
        else:
            # SAC's rewards are not normalised unless asked (agents/hyperparams/sac.yml: its
            # replay buffer would see them rescaled by statistics that move)
            norm = {"norm_obs": True, "norm_reward": algo != "sac", "clip_obs": 10.0}
            norm |= hp["normalize"]
            norm.setdefault("gamma", hp.get("gamma", 0.99))
            vecnorm = VecNormalize(venv, **norm)
            model = _new_model(hp, vecnorm, seed, out, algo=algo)
            model.env.seed(train_env_seed(seed))  # PPO seeded them seed + i: move off eval seeds
            clear_previous_run(out)  # --overwrite: every input checked, the new model built
        config = {
            "train_config": dataclasses.asdict(cfg) | {"out": str(cfg.out)},
            "hyperparams": hp,
            "seed": seed,
            "eval_seeds": run.eval_seeds,
            "eval_env_ids": run.eval_env_ids,
            "eval_env_kwargs": {k: repr(v) for k, v in eval_env_kwargs(hp).items()},
        }
        if algo == "sac":
            config["replay_buffer_restarts"] = list(run.buffer_restarts)
        atomic_write_text(out / CONFIG_FILE, json.dumps(manifest(config), indent=1, default=str))

        remaining = int(hp["total_timesteps"]) - env_steps(model)
        interrupted = False
        with _StopOnSignal(run):
            try:
                callback = _TrainingCallback(run, hp["eval_freq"], cfg.progress)
                model.learn(
                    -(-remaining // int(hp["action_repeat"])),  # decisions
                    callback=callback,
                    reset_num_timesteps=not cfg.resume,
                    progress_bar=False,  # the callback's Progress: a bar, or log lines
                    tb_log_name=algo.upper(),
                )
                interrupted = run.stopped
                if not interrupted:
                    evaluate_and_checkpoint(run, model)
                    publish_policy(ckpt, out)
            except KeyboardInterrupt:  # a second Ctrl-C: the last checkpoint stands
                interrupted = True
        if interrupted:
            steps = run.checkpoint_steps
            print(
                f"training interrupted; the checkpoint in {ckpt} holds {steps} steps: "
                "continue with --resume"
                if steps is not None
                else "training interrupted before its first checkpoint: nothing to resume",
                file=sys.stderr,
            )
    finally:
        run.close()
        venv.close()

    wall = time.perf_counter() - t_start
    total = env_steps(model) if not interrupted else (run.checkpoint_steps or done)
    return {
        **run_paths(out),
        "num_timesteps": total,
        "timesteps_this_run": total - done,
        "wall_time_s": round(wall, 2),
        "total_wall_time_s": round(run.wall(), 2),
        "steps_per_s": round((total - done) / wall, 1) if wall > 0 else None,
        "interrupted": interrupted,
        "first_action": None if run.first_actions is None else run.first_actions[0],
        "note": note,
        "curve": run.curve,
    }


def _restart_buffer(run: _Run, model, state: dict, done: int) -> str:
    """A resumed SAC run: its replay buffer is empty (the checkpoint holds none). The updates
    wait until ``max(learning_starts, batch_size)`` new decisions of the current policy are in
    it (the callback holds ``gradient_steps`` at 0 until then); the restart is recorded.
    Returns the note the run reports."""
    refill = max(int(model.learning_starts), int(model.batch_size))
    run.buffer_restarts = [*(state.get("replay_buffer_restarts") or []), done]
    run.refill_until = int(model.num_timesteps) + refill
    note = (
        f"resumed SAC at {done:,} steps with an empty replay buffer (checkpoints hold none): "
        f"the first {refill:,} decisions refill it with the current policy, without updates, so "
        "the resumed run is not the uninterrupted one"
    )
    print(note, file=sys.stderr)
    return note
