"""The command line's answer to bad input: one ``error:`` line naming it, never a traceback.

Table-driven over the flags and the files (issue 17, items 4 and 6): each bad input exits with
status 2 and a last stderr line holding ``error:`` and the input's name, before any work; a
bug (an exception raised while working, even a TypeError) still shows its traceback. Output
files get the mode of the user's umask.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import agents.cli as cli
from agents.cli import main

ROOT = Path(__file__).resolve().parents[1]
ENV = "BAUV-Step-v0"
PPO_YML = (ROOT / "agents" / "hyperparams" / "ppo.yml").read_text()


def _yaml(tmp_path, text, name="hp.yml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _edited(old, new):
    assert old in PPO_YML
    return PPO_YML.replace(old, new)


def _no_work(monkeypatch):
    """Make any episode or training fail loudly: a bad input must be answered before them."""
    import agents.evaluation
    import agents.experiment

    def boom(*args, **kwargs):
        raise AssertionError("the work started before the input was checked")

    monkeypatch.setattr(agents.experiment, "evaluate", boom)
    monkeypatch.setattr(agents.evaluation, "rollout", boom)
    try:
        import agents.training

        monkeypatch.setattr(agents.training, "make_train_env", boom)
    except ImportError:  # no stable-baselines3: the train cases are skipped
        pass


def _file(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("not a folder")
    return str(path)


# (id, argv builder from tmp_path, what the error line must name)
CASES = [
    ("negative seed", lambda t: ["evaluate", "--seeds", "-1", "--out", str(t / "o")], "-1"),
    ("non-int seed", lambda t: ["evaluate", "--seeds", "x", "--out", str(t / "o")], "--seeds"),
    ("out is a file", lambda t: ["evaluate", "--seeds", "0", "--out", _file(t)], "a_file"),
    (
        "out below a file",
        lambda t: ["evaluate", "--seeds", "0", "--out", _file(t) + "/sub"],
        "a_file",
    ),
    ("out empty", lambda t: ["evaluate", "--seeds", "0", "--out", ""], "--out"),
    (
        "env kwargs not JSON",
        lambda t: ["evaluate", "--env-kwargs", "{x", "--out", str(t / "o")],
        "--env-kwargs",
    ),
    (
        "env kwargs a list",
        lambda t: ["evaluate", "--env-kwargs", "[1]", "--out", str(t / "o")],
        "JSON list",
    ),
    (
        "env kwargs misspelt",
        lambda t: ["evaluate", "--env-kwargs", '{"actuatr": 1}', "--out", str(t / "o")],
        "actuatr",
    ),
    (
        "env kwargs bad value",
        lambda t: ["evaluate", "--env-kwargs", '{"current": "gm"}', "--out", str(t / "o")],
        "current",
    ),
    ("unknown agent", lambda t: ["evaluate", "--agents", "lqr", "--out", str(t / "o")], "lqr"),
    (
        "path to a classical agent",
        lambda t: ["evaluate", "--agents", "pid=x", "--out", str(t / "o")],
        "pid",
    ),
    (
        "missing PPO model",
        lambda t: ["evaluate", "--agents", f"ppo={t / 'none'}", "--out", str(t / "o")],
        "none",
    ),
    ("unknown env", lambda t: ["evaluate", "--env", "BAUV-Nope-v0"], "BAUV-Nope-v0"),
    ("train n-envs huge", lambda t: ["train", "--n-envs", "200000", "--out", str(t)], "n_envs"),
    ("train n-envs zero", lambda t: ["train", "--n-envs", "0", "--out", str(t)], "--n-envs"),
    ("train seed negative", lambda t: ["train", "--seed", "-1", "--out", str(t)], "--seed"),
    (
        "train total zero",
        lambda t: ["train", "--total-timesteps", "0", "--out", str(t)],
        "--total-timesteps",
    ),
    ("train out a file", lambda t: ["train", "--out", _file(t)], "a_file"),
    ("compare out empty", lambda t: ["compare", "--out", ""], "--out"),
    ("compare seed negative", lambda t: ["compare", "--seeds", "-2"], "-2"),
    ("paper out a file", lambda t: ["paper", "--out", _file(t)], "a_file"),
    (
        "hyperparams missing",
        lambda t: ["train", "--hyperparams", str(t / "none.yml"), "--out", str(t / "o")],
        "none.yml",
    ),
    (
        "hyperparams a list",
        lambda t: ["train", "--hyperparams", _yaml(t, "- a\n- b\n"), "--out", str(t / "o")],
        "top level",
    ),
    (
        "hyperparams integer keys",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, "1: {n_envs: 2}\nBAUV-Lemniscate-v0: {n_envs: 2}\n"),
            "--out",
            str(t / "o"),
        ],
        "key(s) 1",
    ),
    (
        "hyperparams entry a list",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, "BAUV-Lemniscate-v0: [1, 2]\n"),
            "--out",
            str(t / "o"),
        ],
        "BAUV-Lemniscate-v0",
    ),
    (
        "hyperparams not YAML",
        lambda t: ["train", "--hyperparams", _yaml(t, "a: [\n"), "--out", str(t / "o")],
        "not valid YAML",
    ),
    (
        "eval env id misspelt",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("BAUV-LemniscateCurrent-v0]", "BAUV-LemniscatCurrent-v0]")),
            "--out",
            str(t / "o"),
        ],
        "BAUV-LemniscatCurrent-v0",
    ),
    (
        "no evaluation seeds",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("n_eval_seeds: 2", "n_eval_seeds: 0")),
            "--out",
            str(t / "o"),
        ],
        "n_eval_seeds",
    ),
    (
        "gamma out of range",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("gamma: 0.98", "gamma: 1.5")),
            "--out",
            str(t / "o"),
        ],
        "gamma",
    ),
    (
        "policy kwargs misspelt",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("net_arch:", "net_ark:")),
            "--out",
            str(t / "o"),
        ],
        "net_ark",
    ),
    (
        "env mix bad value",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("- {current: gauss-markov}", "- {current: gauss-markof}")),
            "--out",
            str(t / "o"),
        ],
        "env_mix[3]",
    ),
    (
        "learning rate not a schedule",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("lin_5e-4", "cos_5e-4")),
            "--out",
            str(t / "o"),
        ],
        "learning_rate",
    ),
    (
        "rollout buffer too large",
        lambda t: [
            "train",
            "--hyperparams",
            _yaml(t, _edited("n_steps: 128", "n_steps: 10000000")),
            "--out",
            str(t / "o"),
        ],
        "n_steps",
    ),
]


@pytest.mark.parametrize("argv, names", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_gets_one_error_line(tmp_path, monkeypatch, capsys, argv, names):
    argv = argv(tmp_path)
    if argv[0] in ("train", "compare"):
        pytest.importorskip("stable_baselines3")
    _no_work(monkeypatch)
    with pytest.raises(SystemExit) if _argparse_case(argv) else _nothing():
        code = main(argv)
        assert code == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert "error:" in last and names in last, err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing written: the folder was not even made


def _argparse_case(argv) -> bool:
    """The flags checked by argparse (which exits through SystemExit(2) with usage)."""
    try:
        cli.build_parser().parse_args(argv)
    except SystemExit as exit_:
        assert exit_.code == 2
        return True
    return False


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_bad_input_in_a_subprocess_has_no_traceback(tmp_path):
    """The real entry point (train.py), for one flag and one file case."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    for argv, names in [
        (["evaluate", "--seeds", "-1", "--out", str(tmp_path / "o")], "--seeds"),
        (["evaluate", "--env-kwargs", '{"actuatr": 1}', "--out", str(tmp_path / "o")], "actuatr"),
    ]:
        proc = subprocess.run(
            [sys.executable, "train.py", *argv],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        last = proc.stderr.strip().splitlines()[-1]
        assert "error:" in last and names in last


def test_a_read_only_out_folder_is_refused_before_the_work(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if os.access(folder, os.W_OK):  # root may write anywhere: pretend it may not
            real_access = os.access
            monkeypatch.setattr(
                os,
                "access",
                lambda p, mode, **kw: False if Path(p) == folder else real_access(p, mode, **kw),
            )
        _no_work(monkeypatch)
        for out in (folder, folder / "sub"):
            with pytest.raises(SystemExit):
                main(["evaluate", "--env", ENV, "--seeds", "0", "--out", str(out), "--quiet"])
            err = capsys.readouterr().err
            assert "not writable" in err and str(folder) in err and "Traceback" not in err
    finally:
        folder.chmod(0o700)


def test_evaluate_out_a_file_fails_before_any_episode(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)  # an episode would raise AssertionError, not exit 2
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--env", ENV, "--seeds", "0", "--out", _file(tmp_path), "--quiet"])
    assert exit_.value.code == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_run_evaluate_checks_before_any_episode(tmp_path, monkeypatch):
    """The library entry point checks too (what the comparison calls)."""
    from agents.experiment import run_evaluate

    _no_work(monkeypatch)
    for kwargs, match in [
        ({"out": _file(tmp_path)}, "is a file"),
        ({"out": ""}, "must name a folder"),
        ({"seeds": [-1]}, "seed must be >= 0"),
        ({"env_ids": ["BAUV-Nope-v0"]}, "did you mean"),
        ({"env_kwargs": ["actuator"]}, "env_kwargs must be a dict"),
    ]:
        args = {"env_ids": [ENV], "agents": ["pid"], "seeds": [0], "out": tmp_path / "o"}
        args |= kwargs
        with pytest.raises((ValueError, TypeError), match=match) as err:
            run_evaluate(**args)
        assert cli.is_user_error(err.value)


def test_an_internal_error_shows_its_traceback(tmp_path, monkeypatch):
    """A TypeError raised while working is a bug: it propagates (a traceback), not an error
    line, even though the same type raised by a check of the input is a user error."""
    import agents.evaluation

    def bug(*args, **kwargs):
        raise TypeError("unsupported operand type(s) for +: 'int' and 'str'")

    monkeypatch.setattr(agents.evaluation, "score", bug)
    with pytest.raises(TypeError, match="unsupported operand") as err:
        main(["evaluate", "--env", ENV, "--seeds", "0", "--out", str(tmp_path), "--quiet"])
    assert not cli.is_user_error(err.value)


def test_an_internal_error_in_a_subprocess_prints_the_traceback(tmp_path):
    code = (
        "import sys, agents.evaluation\n"
        "def bug(*a, **k):\n"
        "    raise TypeError('deep bug')\n"
        "agents.evaluation.score = bug\n"
        "from agents.cli import main\n"
        f"sys.exit(main(['evaluate', '--env', '{ENV}', '--seeds', '0', '--out', "
        f"{str(tmp_path)!r}, '--quiet', '--no-plots']))\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120, env=env
    )
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and "TypeError: deep bug" in proc.stderr


def test_user_input_marks_and_reraises_unchanged():
    with pytest.raises(FileNotFoundError) as err:
        with cli.user_input():
            raise FileNotFoundError("x")
    assert type(err.value) is FileNotFoundError and cli.is_user_error(err.value)
    assert not cli.is_user_error(ValueError("elsewhere"))
    assert cli.is_user_error(cli.UsageError("explicit"))


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_output_files_get_the_umask_mode(tmp_path, umask, mode):
    from agents.report import atomic_write_bytes, atomic_write_text

    old = os.umask(umask)
    try:
        a = atomic_write_bytes(tmp_path / "a.bin", b"x")
        b = atomic_write_text(tmp_path / "sub" / "b.md", "y")
    finally:
        os.umask(old)
    for path in (a, b):
        assert stat.S_IMODE(path.stat().st_mode) == mode, oct(path.stat().st_mode)


def test_checkpoint_files_get_the_umask_mode(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import bauv_env
    from agents.checkpoints import save_checkpoint, save_policy

    vec = VecNormalize(DummyVecEnv([lambda: bauv_env.make(ENV)]))
    model = PPO("MlpPolicy", vec, n_steps=8, batch_size=8, device="cpu")
    old = os.umask(0o022)
    try:
        save_policy(tmp_path, model, vec, fixed_names=True)
        save_checkpoint(tmp_path / "checkpoint", model, vec, {})
    finally:
        os.umask(old)
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(files) == 6  # each folder: the manifest, the model and its statistics
    for path in files:
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, (path, oct(path.stat().st_mode))
