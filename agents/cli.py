"""The command line: ``python train.py {evaluate,train,compare,robustness,paper,fins} ...``.

``train.py`` at the repository root (and the ``bauv`` console script) is :func:`main`; each
sub-command is a tested function of this package: ``evaluate`` is
:func:`agents.experiment.run_evaluate`, ``train`` :func:`agents.training.train`, ``compare``
:func:`agents.compare.compare`, ``robustness`` :func:`agents.robustness.robustness`,
``paper`` :func:`agents.paper.paper_report` and ``fins`` :func:`agents.fin_report.fin_report`.

Importing this module loads no numpy (neither does ``import agents``): :func:`main` sets the
thread variables first, and the sub-commands import their heavy modules when they run.

**User errors and bugs.** A wrong input gets one line, ``error: ...`` naming it, and exit
status 2 (argparse's own usage errors, such as an unknown env id, also exit 2); anything else is
a bug and propagates with its traceback (exit 1). What makes an exception a user error is where
it was raised, not its type (:mod:`agents.usage`): the checks of what the user gave (the flags,
here; the start-of-run checks of :func:`agents.training.train`,
:func:`agents.experiment.run_evaluate` and :func:`agents.compare.compare`; the readers of
hyperparameter, model and checkpoint files) run inside ``user_input``, which marks what they
raise and re-raises it unchanged, so that a caller of the library gets the same types.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from .registry import agent_names, agent_spec, scored_agents
from .usage import UsageError, is_user_error, user_input

__all__ = [
    "main",
    "build_parser",
    "single_thread_env",
    "UsageError",
    "user_input",
    "is_user_error",
]  # the last three re-exported from agents.usage

DEFAULT_SEEDS = list(range(10))
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread_env() -> None:
    """One BLAS/OpenMP thread unless the caller's environment says otherwise.

    On this shared 2-core machine two threads stall whenever another process is busy (measured
    15x slower batched numpy, 100x slower small torch updates). OpenBLAS reads these variables
    once, when numpy loads: this must run before anything imports numpy.
    """
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


# -- flag types: argparse answers a bad value with usage and "argument --flag: <message>" ---


def _flag(check):
    """An argparse ``type`` from ``check(text) -> value`` (its ValueError/TypeError/OSError
    message becomes argparse's, which names the flag)."""

    def convert(text):
        try:
            return check(text)
        except (ValueError, TypeError, OSError) as err:
            raise argparse.ArgumentTypeError(str(err)) from err

    convert.__name__ = check.__name__
    return convert


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"expected an integer, got {text!r}") from None


def _seed(text: str) -> int:
    from bauv_env.validation import integer

    return integer("seed", _int(text), minimum=0)


def _train_seed(text: str) -> int:
    from bauv_env.validation import integer

    # numpy's global seed (SB3 seeds it with this, plus the steps done on a resume) is 32-bit
    return integer("seed", _int(text), minimum=0, maximum=2**31 - 1)


def _positive(text: str) -> int:
    from bauv_env.validation import integer

    return integer("value", _int(text), minimum=1)


def _batch_size(text: str) -> int:
    from bauv_env.validation import integer

    from .evaluation import MAX_BATCH_SIZE

    return integer("batch size", _int(text), minimum=1, maximum=MAX_BATCH_SIZE)


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except ValueError as err:
        raise ValueError(
            f'expected a JSON object such as \'{{"actuator": "ideal"}}\', got {text!r} ({err})'
        ) from None
    if not isinstance(value, dict):
        raise ValueError(
            f'expected a JSON object such as \'{{"actuator": "ideal"}}\', got a JSON '
            f"{type(value).__name__}: {text!r}"
        )
    return value


def _out_folder(text: str) -> str:
    from .report import check_output_folder

    check_output_folder(text, "path")
    return text


def _cmd_evaluate(args) -> int:
    from .experiment import run_evaluate

    batching = {}  # run_evaluate's default batch size unless told
    if args.one_env:
        batching["batch_size"] = None
    elif args.batch_size is not None:
        batching["batch_size"] = args.batch_size
    _, summary = run_evaluate(
        args.env,
        args.agents,
        args.seeds,
        args.out,
        env_kwargs=args.env_kwargs,
        progress=not args.quiet,
        plots=not args.no_plots,
        allow_pickle=args.allow_pickle,
        **batching,
    )
    print(summary)
    print(f"wrote {Path(args.out) / 'summary.md'}")
    return 0


def _cmd_train(args) -> int:
    from .training import TrainConfig, train

    cfg = TrainConfig(
        env_id=args.env,
        total_timesteps=args.total_timesteps,
        seed=args.seed,
        n_envs=args.n_envs,
        out=args.out or f"runs/{args.agent}",
        hyperparams=args.hyperparams,
        resume=args.resume,
        overwrite=args.overwrite,
        allow_pickle=args.allow_pickle,
        progress=not args.quiet,
        eval_freq=args.eval_freq,
        randomise=args.randomise,
        agent=args.agent,
        base=args.base,
        authority=args.authority,
    )
    result = train(cfg)
    print(json.dumps({k: v for k, v in result.items() if k != "curve"}, indent=1, default=str))
    return 0


def _cmd_compare(args) -> int:
    from .compare import compare

    summary = compare(
        out=args.out,
        total_timesteps=args.total_timesteps,
        seeds=args.seeds,
        n_envs=args.n_envs,
        train_seeds=args.train_seeds,
        extra_agents=args.extra_agents,
        residual=args.residual,
        residual_timesteps=args.residual_timesteps,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
        resume=args.resume,
        overwrite=args.overwrite,
    )
    print(summary)
    return 0


def _cmd_robustness(args) -> int:
    from .robustness import robustness

    summary = robustness(
        args.agents,
        args.protocol,
        args.env,
        args.out,
        sets=args.sets,
        metric=args.metric,
        reference=args.reference,
        batch_size=args.batch_size,
        workers=args.workers,
        address=args.address,
        overwrite=args.overwrite,
        allow_pickle=args.allow_pickle,
        progress=not args.quiet,
        plots=not args.no_plots,
    )
    print(summary)
    print(f"wrote {Path(args.out) / 'summary.md'}")
    return 0


def _cmd_tune(args) -> int:
    from .tune import tune

    record = tune(
        args.agent,
        args.env,
        args.out,
        budget=args.budget,
        randomise=args.randomise,
        seed=args.seed,
        episodes=args.episodes,
        batch=args.batch,
        workers=args.workers,
        address=args.address,
        overwrite=args.overwrite,
        objective=args.objective,
        pruner=args.pruner,
        prune_startup=args.prune_startup,
        rungs=args.rungs,
        progress=not args.quiet,
    )
    keys = ("agent", "env_id", "randomise", "objective", "best_value", "rule_value")
    print(json.dumps({k: record[k] for k in (*keys, "best_params")}, indent=1))
    print(
        f"{record['trials']} trials {record['trials_by_status']}, {record['steps_used']} of "
        f"{record['budget']} env steps; wrote {Path(args.out) / 'tuned.json'} and "
        f"{Path(args.out) / 'report.md'} (load it as {args.agent}-tuned={args.out})"
    )
    return 0


def _count(text: str) -> int:
    from bauv_env.validation import integer

    return integer("value", _int(text), minimum=0)


def _rungs(text: str) -> list[int]:
    from bauv_env.validation import integer

    return [integer("rung", _int(r), minimum=1) for r in text.split(",") if r.strip()]


def _cmd_paper(args) -> int:
    from .paper import paper_report

    paper_report(args.out)
    print((Path(args.out) / "report.md").read_text())
    return 0


def _cmd_fins(args) -> int:
    from .fin_report import fin_report

    fin_report(args.out)
    print((Path(args.out) / "fins.md").read_text())
    return 0


_ALLOW_PICKLE = (
    "also load pickled files (vecnormalize.pkl and model zips of the format before, or from "
    "elsewhere): unpickling runs any code a file holds, so only for files you trust"
)


def _workers(text: str) -> int:
    from bauv_env.validation import integer

    return integer("workers", _int(text), minimum=1)


def _engine_flags(parser) -> None:
    """--workers and --address: how the experiment engine (agents.engine) runs the units."""
    parser.add_argument(
        "--workers",
        type=_flag(_workers),
        default=None,
        metavar="N",
        help="units run at once: 1 runs them in-process without Ray; default one per CPU on a "
        "local Ray instance (loopback only)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="join an existing Ray cluster at this address (e.g. 'auto' or 'HOST:6379') "
        "instead of starting a local instance",
    )


def build_parser() -> argparse.ArgumentParser:
    import bauv_env

    from .evaluation import DEFAULT_BATCH_SIZE, MAX_BATCH_SIZE

    ids = list(bauv_env.ENV_IDS)
    p = argparse.ArgumentParser(prog="train.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    e = sub.add_parser("evaluate", help="score agents on env ids over seeds (ISE/IAE/ITAE, ...)")
    e.add_argument(
        "--env",
        nargs="+",
        default=ids[:1],
        choices=ids,
        metavar="ID",
        help=f"env ids, any of {ids}",
    )
    e.add_argument(
        "--agents",
        nargs="+",
        default=["pid"],
        metavar="AGENT",
        help="agents to score, any of: "
        + "; ".join(f"{agent_spec(n).usage} ({agent_spec(n).description})" for n in agent_names()),
    )
    e.add_argument("--seeds", nargs="+", type=_flag(_seed), default=DEFAULT_SEEDS)
    e.add_argument("--out", type=_flag(_out_folder), default="runs/evaluate")
    e.add_argument(
        "--env-kwargs",
        type=_flag(_json_object),
        default=None,
        help='a JSON object, e.g. \'{"actuator": "ideal"}\'',
    )
    e.add_argument("--no-plots", action="store_true")
    batching = e.add_mutually_exclusive_group()
    batching.add_argument(
        "--batch-size",
        type=_flag(_batch_size),
        default=None,
        metavar="N",
        help=f"episodes run at once on the native vector env (default {DEFAULT_BATCH_SIZE}, "
        f"at most {MAX_BATCH_SIZE}); the records are the same for any N",
    )
    batching.add_argument(
        "--one-env",
        action="store_true",
        help="run the episodes one at a time on the single env (the same records, slower)",
    )
    e.add_argument("--allow-pickle", action="store_true", help=_ALLOW_PICKLE)
    e.add_argument(
        "--quiet",
        action="store_true",
        help="no progress (a bar on a terminal, a line every 30 s in a log)",
    )
    e.set_defaults(func=_cmd_evaluate)

    t = sub.add_parser("train", help="train a PPO baseline, or a PPO residual on a classical agent")
    t.add_argument("--env", default=ids[0], choices=ids, metavar="ID")
    t.add_argument(
        "--agent",
        default="ppo",
        choices=["ppo", "residual-ppo", "sac"],
        help="ppo (default); residual-ppo: a PPO whose action is added to --base's "
        "(agents/residual.py), loaded as residual-ppo=OUT; sac: SAC with "
        "agents/hyperparams/sac.yml, loaded as sac=OUT",
    )
    t.add_argument(
        "--base",
        default=None,
        choices=list(scored_agents("classical")),
        metavar="NAME",
        help="the residual's classical base agent (default ff-inverse-dynamics)",
    )
    t.add_argument(
        "--authority",
        type=float,
        default=None,
        help="the residual's share of each channel's capacity, in (0, 1] (default 0.05)",
    )
    t.add_argument(
        "--total-timesteps",
        type=_flag(_positive),
        default=None,
        help="default: the hyperparameter file's value for the env",
    )
    t.add_argument(
        "--seed", type=_flag(_train_seed), default=None, help="default 0 (with --resume: the run's)"
    )
    t.add_argument("--n-envs", type=_flag(_positive), default=None)
    t.add_argument(
        "--out", type=_flag(_out_folder), default=None, help="default runs/<agent> (runs/ppo)"
    )
    t.add_argument("--hyperparams", default=None, help="YAML keyed by env id (RL Zoo style)")
    t.add_argument(
        "--eval-freq", type=_flag(_positive), default=None, help="env steps between evaluations"
    )
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue from OUT/checkpoint with the run's settings: only --total-timesteps and "
        "--eval-freq apply (--seed, --n-envs, --hyperparams that differ are refused); a "
        "finished run resumes to nothing unless --total-timesteps is larger",
    )
    t.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous run in OUT (without it, one there is refused)",
    )
    t.add_argument("--allow-pickle", action="store_true", help=_ALLOW_PICKLE)
    t.add_argument(
        "--randomise",
        default=None,
        metavar="PROTOCOL",
        help="domain randomisation: draw each training episode's scenario from the protocol's "
        "training distribution (e.g. robustness-v1; docs/scenarios.md)",
    )
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=_cmd_train)

    classical = ", ".join(scored_agents("classical"))
    c = sub.add_parser(
        "compare",
        help=f"train PPO on several seeds, then score {classical} and ppo with intervals",
    )
    c.add_argument("--out", type=_flag(_out_folder), default="runs/compare")
    c.add_argument(
        "--total-timesteps",
        type=_flag(_positive),
        default=None,
        help="each training run's budget (default: the hyperparameter file's)",
    )
    c.add_argument("--seeds", nargs="+", type=_flag(_seed), default=DEFAULT_SEEDS)
    c.add_argument("--n-envs", type=_flag(_positive), default=None)
    c.add_argument(
        "--train-seeds",
        nargs="+",
        type=_flag(_train_seed),
        default=[0, 1, 2],
        metavar="SEED",
        help="one PPO training run per seed, in parallel (default 0 1 2)",
    )
    c.add_argument(
        "--extra-agents",
        nargs="+",
        default=[],
        metavar="AGENT",
        help="more agents to score beside the classical ones, e.g. pid-tuned=DIR (train.py tune)",
    )
    c.add_argument(
        "--residual",
        default=None,
        choices=list(scored_agents("classical")),
        metavar="BASE",
        help="also train a residual PPO on this classical agent per training seed, scored as "
        "residual-ppo (e.g. ff-inverse-dynamics; agents/residual.py)",
    )
    c.add_argument(
        "--residual-timesteps",
        type=_flag(_positive),
        default=None,
        help="each residual run's budget (default: --total-timesteps)",
    )
    _engine_flags(c)
    resume = c.add_mutually_exclusive_group()
    resume.add_argument(
        "--resume",
        action="store_true",
        help="continue a previous comparison in OUT: finished units are kept, an unfinished "
        "training run resumes from its checkpoint",
    )
    resume.add_argument(
        "--overwrite", action="store_true", help="replace a previous comparison in OUT"
    )
    c.add_argument("--quiet", action="store_true")
    c.set_defaults(func=_cmd_compare)

    from bauv_env.protocol import DEFAULT_PROTOCOL, list_protocols

    b = sub.add_parser(
        "robustness",
        help="score agents on every scenario of a robustness protocol (docs/scenarios.md)",
    )
    b.add_argument(
        "--agents",
        nargs="+",
        default=list(scored_agents("classical")),
        metavar="AGENT",
        help=f"agents to score (default: {classical}); a trained one as ppo=DIR",
    )
    b.add_argument("--protocol", default=DEFAULT_PROTOCOL, choices=list_protocols(), metavar="NAME")
    b.add_argument("--env", nargs="+", default=ids[:1], choices=ids, metavar="ID")
    b.add_argument(
        "--sets", nargs="+", default=None, metavar="SET", help="evaluation sets (default: all)"
    )
    b.add_argument("--out", type=_flag(_out_folder), default="runs/robustness")
    b.add_argument(
        "--metric",
        default="rmse_track",
        help="the degradation curves' metric (a lower-is-better key of the metric table)",
    )
    b.add_argument(
        "--reference",
        default=None,
        help="the agent each other is compared with case by case (default: pid if scored)",
    )
    b.add_argument(
        "--batch-size",
        type=_flag(_batch_size),
        default=DEFAULT_BATCH_SIZE,
        metavar="N",
        help=f"cases per shard, run at once on the vector env (default {DEFAULT_BATCH_SIZE})",
    )
    _engine_flags(b)
    b.add_argument(
        "--overwrite", action="store_true", help="replace a finished run in OUT (and its shards)"
    )
    b.add_argument("--allow-pickle", action="store_true", help=_ALLOW_PICKLE)
    b.add_argument("--no-plots", action="store_true")
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=_cmd_robustness)

    from .tune import DEFAULT_BATCH, DEFAULT_EPISODES, DEFAULT_PRUNE_STARTUP, OBJECTIVES
    from .tuned import AGENTS as TUNED_AGENTS

    u = sub.add_parser(
        "tune",
        help="search a classical agent's design parameters on training episodes (docs/tuning.md)",
    )
    u.add_argument("--agent", required=True, choices=list(TUNED_AGENTS))
    u.add_argument("--env", default=ids[0], choices=ids, metavar="ID")
    u.add_argument(
        "--randomise",
        default=None,
        choices=list_protocols(),
        metavar="PROTOCOL",
        help="train on the protocol's training distribution (PROTOCOL/train); default nominal",
    )
    u.add_argument(
        "--budget",
        type=_flag(_positive),
        required=True,
        metavar="STEPS",
        help="env steps, counted as PPO's --total-timesteps (control steps summed over episodes)",
    )
    u.add_argument("--out", type=_flag(_out_folder), default="runs/tune")
    u.add_argument("--seed", type=_flag(_seed), default=0, help="sampler and training seeds")
    u.add_argument(
        "--episodes",
        type=_flag(_positive),
        default=DEFAULT_EPISODES,
        help=f"training episodes per trial (default {DEFAULT_EPISODES})",
    )
    u.add_argument(
        "--batch",
        type=_flag(_positive),
        default=DEFAULT_BATCH,
        metavar="N",
        help=f"trials asked of the sampler at once (default {DEFAULT_BATCH}); the study depends "
        "on it, not on --workers",
    )
    u.add_argument(
        "--objective",
        default="tracking",
        choices=list(OBJECTIVES),
        help="tracking: the tracking-phase ITAE from 30 s (default); whole: the whole run's ITAE",
    )
    u.add_argument(
        "--pruner",
        default="median",
        choices=["median", "none"],
        help="median (default): Optuna's MedianPruner stops a trial after a rung of episodes "
        "when its running mean is above the completed trials' median; none: no pruning",
    )
    u.add_argument(
        "--prune-startup",
        type=_flag(_count),
        default=DEFAULT_PRUNE_STARTUP,
        metavar="N",
        help=f"completed trials before any is pruned (default {DEFAULT_PRUNE_STARTUP})",
    )
    u.add_argument(
        "--rungs",
        type=_flag(_rungs),
        default=None,
        metavar="E1,E2",
        help="episode counts after which the pruner may stop a trial (default 1: after the "
        "first episode); each is one more rollout for the trials that go on",
    )
    _engine_flags(u)
    u.add_argument("--overwrite", action="store_true", help="replace a study in OUT")
    u.add_argument("--quiet", action="store_true")
    u.set_defaults(func=_cmd_tune)

    r = sub.add_parser("paper", help="the paper-reproduction report (Tables 7 and 8)")
    r.add_argument("--out", type=_flag(_out_folder), default="runs/paper")
    r.set_defaults(func=_cmd_paper)

    f = sub.add_parser("fins", help="the constrained fin envelope vs the default actuator")
    f.add_argument("--out", type=_flag(_out_folder), default="runs/fins")
    f.set_defaults(func=_cmd_fins)
    return p


def main(argv=None) -> int:
    single_thread_env()  # before build_parser, which imports bauv_env and so numpy
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Exception as err:
        if not is_user_error(err):
            raise  # a bug: its traceback
        print("error: " + " ".join(str(err).split()), file=sys.stderr)  # one line
        return 2
