"""Loading is safe by default (issue 14, item 7): no file is unpickled unless asked for.

The statistics are JSON that reproduces VecNormalize's normalisation bit for bit; the policy is
rebuilt from its zip's JSON description and ``policy.pth`` (``weights_only``), never from the
cloudpickled ``data`` member; pickled files of the format before load only with
``--allow-pickle``. Each payload below opens a marker file when unpickled: the tests check
first that it does (so that a marker left absent means the payload never ran), then that the
project's loaders never run it.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import bauv_env  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "BAUV-Step-v0"  # a 60 s episode: the evaluations here are short


class Payload:
    """Unpickled, it opens (creates) ``marker``: what a malicious file would run instead."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _payload(marker) -> bytes:
    data = pickle.dumps(Payload(marker))
    assert not Path(marker).exists()
    pickle.loads(data).close()  # the payload is live: unpickling it does create the marker
    assert Path(marker).exists()
    Path(marker).unlink()
    return data


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A PPO model and its VecNormalize after a short training (statistics updated)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.train_env import BAUVBatchVecEnv

    torch.set_num_threads(1)
    vec = VecNormalize(BAUVBatchVecEnv(ENV_ID, 2, action_repeat=2), gamma=0.97)
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        seed=3,
        device="cpu",
        policy_kwargs={"net_arch": [16, 16], "activation_fn": torch.nn.ReLU},
    )
    model.action_repeat = 2
    model.learn(256)
    return model, vec


@pytest.fixture
def folder(trained, tmp_path):
    """The policy folder training writes (manifest, model.zip, vecnormalize.json)."""
    from agents.checkpoints import save_policy

    save_policy(tmp_path / "run", *trained, fixed_names=True)
    return tmp_path / "run"


def _legacy(trained, folder: Path, stats: bytes | None = None) -> Path:
    """The format before: SB3's own zip and a VecNormalize pickle, no manifest."""
    model, vec = trained
    folder.mkdir()
    model.save(folder / "model.zip")
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(vec) if stats is None else stats)
    return folder


def _rehash(folder: Path, name: str) -> None:
    manifest = json.loads((folder / "policy.json").read_text())
    key = "model_sha256" if name.endswith(".zip") else "vecnormalize_sha256"
    manifest[key] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    (folder / "policy.json").write_text(json.dumps(manifest))


def _replace_member(zip_path: Path, name: str, content: bytes) -> None:
    src = zipfile.ZipFile(io.BytesIO(zip_path.read_bytes()))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, content if info.filename == name else src.read(info.filename))
    zip_path.write_bytes(buf.getvalue())


def _evaluate(argv, cwd=ROOT):
    """``train.py evaluate`` in a subprocess: (exit status, stderr)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "evaluate", "--env", ENV_ID, "--seeds", "0"]
        + ["--no-plots", "--quiet", *argv],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=600,
    )
    return proc.returncode, proc.stderr


def _cli(argv, capsys):
    from agents.cli import main

    code = main(["evaluate", "--env", ENV_ID, "--seeds", "0", "--no-plots", "--quiet", *argv])
    return code, capsys.readouterr().err


# -- statistics as JSON, bit for bit ----------------------------------------------------------


def test_statistics_round_trip_through_json_bit_for_bit(trained):
    from agents.policy_files import read_stats, stats_json
    from agents.ppo import PPOAgent
    from agents.train_env import BAUVBatchVecEnv

    model, vec = trained
    text = stats_json(vec)
    assert "pickle" not in text and json.loads(text)["gamma"] == 0.97
    stats = read_stats(text.encode(), "test")
    for a, b in ((stats.obs_rms, vec.obs_rms), (stats.ret_rms, vec.ret_rms)):
        assert np.asarray(a.mean).tobytes() == np.asarray(b.mean).tobytes()
        assert np.asarray(a.var).tobytes() == np.asarray(b.var).tobytes()
        assert a.count == b.count
    for name in ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward"):
        assert getattr(stats, name) == getattr(vec, name), name
    rebuilt = stats.vecnormalize(BAUVBatchVecEnv(ENV_ID, 2, action_repeat=2))
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 3, (5, 30)).astype(np.float32)
    reward = rng.normal(0, 2, 5).astype(np.float32)
    assert rebuilt.normalize_obs(obs).tobytes() == vec.normalize_obs(obs).tobytes()
    assert rebuilt.normalize_reward(reward).tobytes() == vec.normalize_reward(reward).tobytes()
    live, loaded = PPOAgent.from_vecnormalize(model, vec), PPOAgent.from_vecnormalize(model, stats)
    assert loaded.normalize(obs).tobytes() == live.normalize(obs).tobytes()
    # JSON to JSON: the same text again
    assert stats_json(stats) == text


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d.pop("ret_rms"), "ret_rms"),
        (lambda d: d["obs_rms"].update(mean=d["obs_rms"]["mean"][:3]), "mean must be a list of 30"),
        (lambda d: d.update(format="other/1"), "format"),
        (lambda d: d.update(clip_obs="10"), "clip_obs"),
        (lambda d: d["obs_rms"].update(count=-1.0), "count"),
    ],
)
def test_bad_statistics_are_refused_by_name(trained, edit, match):
    from agents.policy_files import read_stats, stats_json

    d = json.loads(stats_json(trained[1]))
    edit(d)
    with pytest.raises(ValueError, match=match):
        read_stats(json.dumps(d).encode(), "stats.json")


# -- the policy without pickle ----------------------------------------------------------------


def test_the_policy_loads_without_the_pickled_data(trained, folder):
    from agents import make_agent
    from agents.policy_files import POLICY_MEMBER
    from agents.ppo import PPOAgent

    names = zipfile.ZipFile(folder / "model.zip").namelist()
    assert POLICY_MEMBER in names and "data" in names  # SB3's zip, one member more
    # the data member is not read at all: without it the policy still loads
    _replace_member(folder / "model.zip", "data", b"this is not read")
    _rehash(folder, "model.zip")
    agent = make_agent("ppo", bauv_env.make(ENV_ID), path=folder)
    assert agent.action_repeat == 2 and type(agent.model).__name__ == "SavedPolicy"
    live = PPOAgent.from_vecnormalize(*trained)
    obs = np.random.default_rng(0).normal(0, 2, (6, 30)).astype(np.float32)
    assert agent.predict(obs)[0].tobytes() == live.predict(obs)[0].tobytes()


def test_the_rebuilt_policy_gives_ppo_loads_actions_bit_for_bit(trained, folder):
    from stable_baselines3 import PPO

    from agents.checkpoints import load_policy

    model, stats, _ = load_policy(folder)
    reference = PPO.load(folder / "model.zip", device="cpu")  # SB3's (pickle) route, trusted here
    obs = np.random.default_rng(1).normal(0, 2, (8, 30)).astype(np.float32)
    for deterministic in (True, False):
        if not deterministic:
            import torch

            torch.manual_seed(0)
        a, _ = model.predict(obs, deterministic=deterministic)
        if not deterministic:
            torch.manual_seed(0)
        b, _ = reference.predict(obs, deterministic=deterministic)
        assert a.tobytes() == b.tobytes()


def test_a_policy_json_cannot_describe_is_saved_without_a_description(trained, tmp_path):
    """A policy argument JSON cannot hold (a class of the user's): no description, so the
    model loads only through pickle, and says so."""
    import torch
    from stable_baselines3 import PPO

    from agents.checkpoints import PickleRequired, load_policy, save_policy
    from agents.policy_files import policy_description

    class Custom(torch.nn.Tanh):
        pass

    model = PPO("MlpPolicy", trained[1], policy_kwargs={"activation_fn": Custom}, device="cpu")
    assert policy_description(model) is None
    save_policy(tmp_path, model, trained[1], fixed_names=True)
    with pytest.raises(PickleRequired, match="--allow-pickle"):
        load_policy(tmp_path)


# -- damaged files ----------------------------------------------------------------------------


def _copy_with(src, dst, name, content, rehash: bool):
    """A copy of the policy folder ``src`` with file ``name`` replaced by ``content`` (and its
    hash in the manifest updated to match when ``rehash``: the parse errors, not the hash's)."""
    import shutil

    shutil.copytree(src, dst)
    (dst / name).write_bytes(content)
    if rehash:
        manifest = json.loads((dst / "policy.json").read_text())
        key = "model_sha256" if name.endswith(".zip") else "vecnormalize_sha256"
        manifest[key] = hashlib.sha256(content).hexdigest()
        (dst / "policy.json").write_text(json.dumps(manifest))
    return dst


def test_corrupted_files_give_clear_errors(folder, tmp_path):
    from agents import make_agent

    env = bauv_env.make(ENV_ID)
    out = folder
    data = (out / "model.zip").read_bytes()
    for name, content in (("garbage", b"not a zip file"), ("truncated", data[: len(data) // 2])):
        # the manifest's hash finds the change first ...
        folder = _copy_with(out, tmp_path / name, "model.zip", content, rehash=False)
        with pytest.raises(ValueError, match="does not match the SHA-256") as err:
            make_agent("ppo", env, path=folder)
        assert str(folder / "model.zip") in str(err.value)
        # ... and a file that matches a rewritten manifest is still read with a clear error
        folder = _copy_with(out, tmp_path / f"{name}-rehashed", "model.zip", content, rehash=True)
        with pytest.raises(
            ValueError, match="the PPO model .*(not a zip file|not a stable-baselines3 model zip)"
        ) as err:
            make_agent("ppo", env, path=folder)
        assert str(folder / "model.zip") in str(err.value)
    folder = _copy_with(out, tmp_path / "stats", "vecnormalize.json", b'{"format": ', rehash=True)
    with pytest.raises(ValueError, match="observation statistics .*not JSON"):
        make_agent("ppo", env, path=folder)


# -- payloads ---------------------------------------------------------------------------------


@pytest.mark.slow  # two evaluation subprocesses: ~20 s
def test_a_pickled_statistics_payload_is_not_run_by_evaluate(trained, tmp_path):
    """The issue's case: `train.py evaluate --agents ppo=DIR` on a folder whose statistics
    pickle opens a file. Refused, naming the flag, and the file is not opened; with the flag
    the payload runs (so the refusal is what kept it from running)."""
    marker = tmp_path / "PWNED"
    legacy = _legacy(trained, tmp_path / "legacy", stats=_payload(marker))
    code, err = _evaluate(["--agents", f"ppo={legacy}", "--out", str(tmp_path / "ev")])
    assert code == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("error:") and "--allow-pickle" in last and "Traceback" not in err
    assert not marker.exists()
    code, err = _evaluate(
        ["--agents", f"ppo={legacy}", "--out", str(tmp_path / "ev"), "--allow-pickle"]
    )
    assert marker.exists()  # the payload ran, as asked (and is then refused: not a VecNormalize)
    assert code == 2 and "expected a VecNormalize" in err


@pytest.mark.slow
def test_a_payload_in_the_model_zips_data_is_never_run(folder, tmp_path, capsys):
    """SB3 unpickles the zip's ``data`` member on load; the project never reads it."""
    from stable_baselines3 import PPO

    marker = tmp_path / "PWNED"
    data = json.loads(zipfile.ZipFile(folder / "model.zip").read("data"))
    encoded = base64.b64encode(_payload(marker)).decode()
    data["observation_space"] = {":type:": "<class 'Payload'>", ":serialized:": encoded}
    _replace_member(folder / "model.zip", "data", json.dumps(data).encode())
    _rehash(folder, "model.zip")
    code, err = _cli(["--agents", "pid", f"ppo={folder}", "--out", str(tmp_path / "ev")], capsys)
    assert code == 0, err
    assert not marker.exists()
    with pytest.raises(Exception):  # noqa: B017 - SB3's own load runs the payload, then fails
        PPO.load(folder / "model.zip", device="cpu")
    assert marker.exists()


def test_a_payload_in_policy_pth_is_refused(folder, tmp_path, capsys):
    """``policy.pth`` is read with weights_only: a pickled object in it is refused, unrun."""
    import torch

    marker = tmp_path / "PWNED"
    _payload(marker)
    buf = io.BytesIO()
    torch.save({"weights": Payload(marker)}, buf)
    _replace_member(folder / "model.zip", "policy.pth", buf.getvalue())
    _rehash(folder, "model.zip")
    code, err = _cli(["--agents", f"ppo={folder}", "--out", str(tmp_path / "ev")], capsys)
    assert code == 2 and "policy.pth is unreadable" in err.strip().splitlines()[-1]
    assert not marker.exists()
    torch.load(io.BytesIO(buf.getvalue()), weights_only=False)["weights"].close()
    assert marker.exists()  # the payload was live


# -- the format before, with the flag ---------------------------------------------------------


def test_legacy_files_load_only_with_the_flag_and_act_the_same(trained, folder, tmp_path):
    from agents import make_agent
    from agents.checkpoints import PickleRequired

    legacy = _legacy(trained, tmp_path / "legacy")
    env = bauv_env.make(ENV_ID)
    with pytest.raises(PickleRequired, match=r"--allow-pickle \(allow_pickle=True\)"):
        make_agent("ppo", env, path=legacy)
    old = make_agent("ppo", env, path=legacy, allow_pickle=True)
    new = make_agent("ppo", env, path=folder)
    obs = np.random.default_rng(2).normal(0, 2, (6, 30)).astype(np.float32)
    assert old.predict(obs)[0].tobytes() == new.predict(obs)[0].tobytes()
    # a legacy checkpoint (state.json without hashes) is refused the same way
    ck = tmp_path / "ck"
    ck.mkdir()
    (ck / "model-0.zip").write_bytes((legacy / "model.zip").read_bytes())
    (ck / "vecnormalize-0.pkl").write_bytes((legacy / "vecnormalize.pkl").read_bytes())
    state = {"model": "model-0.zip", "vecnormalize": "vecnormalize-0.pkl", "num_timesteps": 0}
    (ck / "state.json").write_text(json.dumps(state))
    with pytest.raises(PickleRequired, match="--allow-pickle"):
        make_agent("ppo", env, path=ck)
    make_agent("ppo", env, path=ck, allow_pickle=True)


def test_a_manifest_naming_a_pickle_is_refused_too(trained, folder, tmp_path, capsys):
    """The gate is the loader's, not only the layout's: a current manifest that names a
    statistics pickle (with its right hash) is refused as well, and the payload not run."""
    marker = tmp_path / "PWNED"
    (folder / "vecnormalize.pkl").write_bytes(_payload(marker))
    manifest = json.loads((folder / "policy.json").read_text())
    manifest["vecnormalize"] = "vecnormalize.pkl"
    (folder / "policy.json").write_text(json.dumps(manifest))
    _rehash(folder, "vecnormalize.pkl")
    code, err = _cli(["--agents", f"ppo={folder}", "--out", str(tmp_path / "ev")], capsys)
    assert code == 2 and "--allow-pickle" in err.strip().splitlines()[-1]
    assert not marker.exists()
