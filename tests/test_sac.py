"""SAC (issue 15, item 4): trained by the same pipeline as PPO, saved and loaded without pickle,
evaluated batched with each row's action as alone, its hyperparameters checked before any work.

The runs are tiny (a few hundred decisions on 168-step episodes): they check the plumbing, not
that SAC learns.
"""

from __future__ import annotations

import base64
import inspect
import io
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

import bauv_env
from agents import make_agent
from agents.evaluation import rollout, rollout_batch

pytest.importorskip("stable_baselines3")

ENV_ID = "BAUV-Lemniscate-v0"
SHORT = {"omega": 1.5}  # 168-step episodes: short evaluations
# 4 envs x action repeat 2: 8 control steps per vector step, an update after each one (once
# the 64-decision warm-up is done); an evaluation at 256 and the final one at 512.
HP = {
    "total_timesteps": 512,
    "n_envs": 4,
    "vec_env": "native",
    "action_repeat": 2,
    "buffer_size": 2000,
    "learning_starts": 64,
    "batch_size": 32,
    "train_freq": 1,
    "gradient_steps": 1,
    "policy_kwargs": {"net_arch": [16, 16]},
    "normalize": {"norm_obs": True, "norm_reward": False},
    "env_kwargs": {"random_offset": 0.5, **SHORT},
    "env_mix": [{}, {"current": "gauss-markov"}],
    "eval_freq": 256,
    "n_eval_seeds": 1,
    "eval_env_ids": [ENV_ID],
}


def _train(out, *, resume=False, **changes):
    from agents.training import TrainConfig, train

    hp = out.parent / f"{out.name}.yml"
    if not resume:
        hp.write_text(yaml.safe_dump({ENV_ID: {**HP, **changes}}))
    return train(
        TrainConfig(
            env_id=ENV_ID,
            agent="sac",
            out=out,
            hyperparams=None if resume else str(hp),
            total_timesteps=changes.get("total_timesteps"),
            resume=resume,
            progress=False,
        )
    )


def _weights(folder: Path) -> dict:
    from agents.checkpoints import read_manifest
    from agents.policy_files import read_state_dicts

    name = read_manifest(folder)["model"]
    return read_state_dicts((folder / name).read_bytes(), name)["policy"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run A and run B of the same seed; run C stopped at 256 steps, then resumed to 512."""
    tmp = tmp_path_factory.mktemp("sac")
    a = _train(tmp / "a")
    b = _train(tmp / "b")
    c1 = _train(tmp / "c", total_timesteps=256)
    c2 = _train(tmp / "c", resume=True, total_timesteps=512)
    return {"tmp": tmp, "a": a, "b": b, "c1": c1, "c2": c2}


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A SAC trained in this process (its weights moved off their initial values), with its
    statistics, saved in OUT's layout."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.checkpoints import save_policy
    from agents.hyperparams import load_hyperparams
    from agents.train_env import make_train_env
    from agents.training import _new_model

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("sac-model")
    hp = load_hyperparams(ENV_ID, dict(HP), algo="sac")
    venv = VecNormalize(make_train_env(ENV_ID, 4, hp), norm_reward=False)
    sac = _new_model(hp, venv, 3, out, algo="sac")
    sac.learn(256)
    save_policy(out, sac, venv, fixed_names=True)
    return sac, venv, out


# -- the run --------------------------------------------------------------------------------


def test_a_tiny_sac_run_writes_the_run_folder(runs):
    out = runs["tmp"] / "a"
    for name in ("policy.json", "model.zip", "vecnormalize.json", "config.json", "curve.csv"):
        assert (out / name).is_file(), name
    assert (out / "checkpoint" / "state.json").is_file()
    assert runs["a"]["num_timesteps"] == 512 and not runs["a"]["interrupted"]
    config = json.loads((out / "config.json").read_text())["config"]
    assert config["train_config"]["agent"] == "sac" and config["hyperparams"]["buffer_size"] == 2000
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["agent"] == "sac" and state["replay_buffer"] == "not saved"
    assert state["n_updates"] > 0  # SAC updated (512 / 8 vector steps, less the warm-up)
    curve = runs["a"]["curve"]
    assert [r["timesteps"] for r in curve] == [256, 512]
    best = [r for r in curve if not r["eval_failed"]]
    assert (out / "best" / "policy.json").is_file() == bool(best)
    stats = json.loads((out / "vecnormalize.json").read_text())
    assert stats["norm_obs"] and not stats["norm_reward"]  # sac.yml's choice, as given here
    agent = make_agent("sac", bauv_env.make(ENV_ID), path=out)
    assert type(agent).__name__ == "SACAgent" and agent.action_repeat == 2
    for path in (out / "model.zip", out / "checkpoint"):
        make_agent("sac", bauv_env.make(ENV_ID), path=path)


def test_same_seed_gives_the_same_run(runs):
    a, b = runs["a"], runs["b"]
    np.testing.assert_array_equal(a["first_action"], b["first_action"])
    wa, wb = _weights(runs["tmp"] / "a"), _weights(runs["tmp"] / "b")
    assert wa.keys() == wb.keys() and any("critic_target" in k for k in wa)
    for key in wa:
        assert np.array_equal(wa[key].numpy(), wb[key].numpy()), key
    for ra, rb in zip(a["curve"], b["curve"], strict=True):
        assert {k: v for k, v in ra.items() if k != "wall_time_s"} == {
            k: v for k, v in rb.items() if k != "wall_time_s"
        }


def test_a_resumed_run_restarts_its_buffer_and_says_so(runs):
    """The checkpoint holds no replay buffer: the resume refills it (64 decisions, without
    updates), records the restart and reports it; it trains on to the budget."""
    c1, c2 = runs["c1"], runs["c2"]
    assert c1["num_timesteps"] == 256 and c2["num_timesteps"] == 512
    assert "empty replay buffer" in c2["note"] and "not the uninterrupted one" in c2["note"]
    out = runs["tmp"] / "c"
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["replay_buffer_restarts"] == [256]
    config = json.loads((out / "config.json").read_text())["config"]
    assert config["replay_buffer_restarts"] == [256]
    # updates: one per vector step of 4 decisions once past the 64-decision warm-up: 16 in
    # the first half of run A, 32 in the second; the resumed second half of run C waits 15
    # vector steps (its refill of 64 decisions) before its first update
    a_state = json.loads((runs["tmp"] / "a" / "checkpoint" / "state.json").read_text())
    assert a_state["n_updates"] == 16 + 32 and state["n_updates"] == 16 + 32 - 15
    assert [r["timesteps"] for r in c2["curve"]] == [256, 512]


def test_resume_restores_the_weights_optimizers_and_entropy_coefficient(runs, tmp_path):
    import torch
    from stable_baselines3 import SAC

    from agents.checkpoints import load_checkpoint, read_checkpoint_state
    from agents.resume import restore_model
    from agents.train_env import make_train_env
    from agents.training import _new_model

    ck = runs["tmp"] / "a" / "checkpoint"
    state = read_checkpoint_state(ck)
    stats, params = load_checkpoint(ck, state)
    assert set(params["pytorch_variables"]) == {"log_ent_coef"}
    hp = state["hyperparams"]
    new = _new_model(hp, stats.vecnormalize(make_train_env(ENV_ID, 4, hp)), 0, tmp_path, algo="sac")
    restore_model(new, params, state, "ck")
    saved = SAC.load(ck / state["model"], device="cpu")  # our own file: SB3's pickle path
    assert new.num_timesteps == saved.num_timesteps and new._n_updates == state["n_updates"]
    assert torch.equal(new.log_ent_coef, saved.log_ent_coef)
    assert new.log_ent_coef.item() != 0.0  # it moved from its initial log(1)
    for key, value in saved.policy.state_dict().items():
        assert torch.equal(new.policy.state_dict()[key], value), key
    for opt in ("actor.optimizer", "critic.optimizer", "ent_coef_optimizer"):
        a = new.get_parameters()[opt]["state"]
        b = saved.get_parameters()[opt]["state"]
        assert all(torch.equal(a[i]["exp_avg"], b[i]["exp_avg"]) for i in b), opt
    # the optimizer still updates the coefficient it restored (SB3's load keeps that link)
    assert new.ent_coef_optimizer.param_groups[0]["params"][0] is new.log_ent_coef


# -- loading --------------------------------------------------------------------------------


def test_the_loaded_agent_acts_like_the_in_memory_model(model):
    """Bit for bit: the weights and the statistics come back the same, so the loaded agent's
    actions are the in-memory model's agent's; and they are SB3's own deterministic action
    (tanh of the actor's mean) to within one float32 rounding."""
    from agents.sac import SACAgent

    sac, venv, out = model
    env = bauv_env.make(ENV_ID, **SHORT)
    loaded = make_agent("sac", env, path=out)
    live = SACAgent.from_vecnormalize(sac, venv)
    for key, value in sac.policy.state_dict().items():
        assert np.array_equal(loaded.model.policy.state_dict()[key].numpy(), value.numpy()), key
    obs, _ = env.reset(seed=4)
    for step in range(40):
        got, _ = loaded.predict(obs)
        want, _ = live.predict(obs)
        np.testing.assert_array_equal(got, want)
        if step % 2 == 0:  # a decision step (action repeat 2): SB3's own action
            sb3, _ = sac.predict(live.normalize(obs), deterministic=True)
            np.testing.assert_allclose(got, sb3, rtol=0, atol=2.0**-22)
        assert env.action_space.contains(got)
        obs, *_ = env.step(got)


@pytest.mark.parametrize("fallback", [False, True])
def test_batched_evaluation_matches_one_env_at_a_time(model, fallback):
    """Each row of a batch gets the action it gets alone: through the exact forward
    (SquashedMLP), and through SB3's predict row by row where that is not available."""
    from bauv_env.vector_env import BAUVVectorEnv

    _, _, out = model
    env = bauv_env.make(ENV_ID, **SHORT)
    agent = make_agent("sac", env, path=out)
    assert type(agent._mlp).__name__ == "SquashedMLP"
    if fallback:
        agent._mlp = None
    venv = BAUVVectorEnv(num_envs=3, **{**bauv_env.ENV_IDS[ENV_ID], **SHORT})
    batch = rollout_batch(venv, agent, [0, 1, 2])
    for i, seed in enumerate([0, 1, 2]):
        alone = rollout(env, agent, seed)
        np.testing.assert_array_equal(batch[i].command, alone.command)
        np.testing.assert_array_equal(batch[i].position, alone.position)


def test_the_squashed_forward_rows_do_not_depend_on_the_batch(model):
    sac, venv, _ = model
    from agents.sac import SACAgent

    forward = SACAgent.from_vecnormalize(sac, venv)._mlp
    rng = np.random.default_rng(0)
    x = rng.normal(size=(257, 30)).astype(np.float32)
    whole = forward(x)
    assert whole.dtype == np.float32 and np.all(np.abs(whole) <= 1)
    for n in (1, 2, 7, 64):
        np.testing.assert_array_equal(forward(x[:n]), whole[:n])
    np.testing.assert_array_equal(np.stack([forward(r[None])[0] for r in x[:20]]), whole[:20])


def test_a_folder_of_the_other_algorithm_names_the_right_spec(model, tmp_path):
    from conftest import train_small_ppo

    _, _, sac_out = model
    env = bauv_env.make(ENV_ID)
    with pytest.raises(ValueError, match=r"is a SAC policy .* load it as sac=PATH"):
        make_agent("ppo", env, path=sac_out)
    with pytest.raises(ValueError, match=r"is a SAC policy .* load it as sac=PATH"):
        make_agent("residual-ppo", env, path=sac_out)
    train_small_ppo(tmp_path, seed=0, net_arch=(8,))
    with pytest.raises(ValueError, match=r"is a PPO policy .* load it as ppo=PATH"):
        make_agent("sac", env, path=tmp_path)
    with pytest.raises(ValueError, match="the sac agent needs path=FOLDER"):
        make_agent("sac", env)


def test_evaluate_answers_a_wrong_spec_in_one_line(model, tmp_path, capsys):
    from agents.cli import main

    _, _, out = model
    argv = ["evaluate", "--env", ENV_ID, "--env-kwargs", json.dumps(SHORT), "--seeds", "0"]
    code = main([*argv, "--no-plots", "--quiet", "--out", str(tmp_path), "--agents", f"ppo={out}"])
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and last.startswith("error:") and "load it as sac=PATH" in last


def test_loading_never_unpickles(model, tmp_path, capsys):
    """A payload in the zip's pickled ``data`` member never runs (the policy is rebuilt from
    its description); one in ``policy.pth`` is refused by weights_only, unrun."""
    import hashlib

    import torch

    from agents.cli import main

    class Payload:
        def __init__(self, marker):
            self.marker = str(marker)

        def __reduce__(self):
            return (open, (self.marker, "w"))

    _, _, out = model

    def copy_with(member, content, name):
        folder = tmp_path / name
        folder.mkdir()
        for f in out.iterdir():
            if f.is_file():
                (folder / f.name).write_bytes(f.read_bytes())
        src = zipfile.ZipFile(io.BytesIO((folder / "model.zip").read_bytes()))
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as dst:
            for info in src.infolist():
                data = content if info.filename == member else src.read(info.filename)
                dst.writestr(info, data)
        (folder / "model.zip").write_bytes(buf.getvalue())
        manifest = json.loads((folder / "policy.json").read_text())
        manifest["model_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
        (folder / "policy.json").write_text(json.dumps(manifest))
        return folder

    marker = tmp_path / "PWNED"
    data = json.loads(zipfile.ZipFile(out / "model.zip").read("data"))
    encoded = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data["observation_space"] = {":type:": "<class 'Payload'>", ":serialized:": encoded}
    folder = copy_with("data", json.dumps(data).encode(), "data-payload")
    argv = ["evaluate", "--env", ENV_ID, "--env-kwargs", json.dumps(SHORT), "--seeds", "0"]
    argv += ["--no-plots", "--quiet", "--out", str(tmp_path / "ev")]
    code = main([*argv, "--agents", f"sac={folder}"])
    assert code == 0, capsys.readouterr().err
    assert not marker.exists()
    records = (tmp_path / "ev").rglob("*.csv")
    assert any("sac" in p.read_text() for p in records)  # evaluate scored the SAC agent

    buf = io.BytesIO()
    torch.save({"weights": Payload(marker)}, buf)
    folder = copy_with("policy.pth", buf.getvalue(), "pth-payload")
    code = main([*argv[:-1], str(tmp_path / "ev2"), "--agents", f"sac={folder}"])
    err = capsys.readouterr().err
    assert code == 2 and "policy.pth is unreadable" in err.strip().splitlines()[-1]
    assert not marker.exists()


# -- hyperparameters --------------------------------------------------------------------------


def test_every_env_id_has_sac_hyperparameters_in_the_zoo_form():
    from stable_baselines3 import SAC

    from agents.hyperparams import HYPERPARAMS_FILES, SAC_KEYS, SECTION, load_hyperparams

    table = yaml.safe_load(HYPERPARAMS_FILES["sac"].read_text())
    zoo_meta = {"n_timesteps", "n_envs", "policy", "normalize", "env_kwargs", "env_wrapper"}
    constructor = set(inspect.signature(SAC.__init__).parameters)
    for env_id in bauv_env.ENV_IDS:
        entry = table[env_id]
        assert set(entry) - zoo_meta <= SAC_KEYS <= constructor, env_id
        hp = load_hyperparams(env_id, algo="sac")
        assert hp["normalize"] == {"norm_obs": True, "norm_reward": False, "clip_obs": 10.0}
        assert hp["action_repeat"] == 4 and hp["gamma"] == 0.98
        assert hp["eval_freq"] > 0 and env_id in table[SECTION]
    assert load_hyperparams(ENV_ID)["n_steps"] == 128  # PPO's file, unchanged, by default
    with pytest.raises(ValueError, match="'n_steps' is a PPO hyperparameter"):
        load_hyperparams(ENV_ID, {"n_steps": 64}, algo="sac")
    with pytest.raises(ValueError, match="did you mean 'buffer_size'"):
        load_hyperparams(ENV_ID, {"buffer_sise": 64}, algo="sac")


def test_the_default_sac_hyperparameters_pass_the_checks():
    from agents.hyperparams import load_hyperparams
    from agents.train_checks import check_hyperparams

    check_hyperparams(ENV_ID, load_hyperparams(ENV_ID, algo="sac"), "sac")


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"buffer_size": 0}, "buffer_size must be >= 1"),
        ({"buffer_size": 2**30}, "buffer_size must be <= 8388608"),
        ({"learning_starts": 5000}, "learning_starts must be <= buffer_size"),
        ({"tau": 1.5}, r"tau must be in"),
        ({"gamma": -0.1}, "gamma must be in"),
        ({"train_freq": [1, "episode"]}, "train_freq must be an int >= 1"),
        ({"train_freq": 0}, "train_freq must be >= 1"),
        ({"gradient_steps": 0}, "gradient_steps must be >= 1"),
        ({"ent_coef": "autoo"}, "ent_coef must be a number > 0, 'auto'"),
        ({"ent_coef": -0.1}, "ent_coef must be > 0"),
        ({"target_entropy": "high"}, "target_entropy must be 'auto' or a number"),
        ({"learning_rate": "lin_x"}, "learning_rate must be a number > 0 or 'lin_"),
        ({"optimize_memory_usage": True}, "optimize_memory_usage must be false"),
        ({"policy": "CnnPolicyy"}, "policy"),
        ({"policy_kwargs": {"net_arch": [16], "n_critic": 2}}, "n_critic"),
        ({"n_steps": 128}, "'n_steps' is a PPO hyperparameter"),
    ],
)
def test_bad_sac_hyperparameters_are_named_before_any_work(tmp_path, changes, match):
    from agents.training import TrainConfig, train

    hp = tmp_path / "hp.yml"
    hp.write_text(yaml.safe_dump({ENV_ID: {**HP, **changes}}))
    out = tmp_path / "run"
    with pytest.raises((ValueError, TypeError), match=match):
        train(TrainConfig(env_id=ENV_ID, agent="sac", out=out, hyperparams=str(hp)))
    assert not out.exists()


def test_a_checkpoint_resumes_only_as_its_own_algorithm(runs, capsys):
    from agents.cli import main

    out = runs["tmp"] / "a"
    code = main(["train", "--env", ENV_ID, "--out", str(out), "--resume", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "is of a SAC run (--agent sac)" in err and "--agent sac" in err
    code = main(["train", "--env", ENV_ID, "--out", str(out), "--agent", "sac", "--base", "pid"])
    assert code == 2 and "--agent residual-ppo" in capsys.readouterr().err
