"""``otil train --init-from RUN``: ORCA as its authors train it, from a TemporalOT run's agent."""

import json
import os
import shutil

import pytest
import torch

from otil.agents import DQNConfig, SACConfig
from otil.cli import main
from otil.train import checkpoint as ckpt
from otil.train import warmstart
from otil.train.run import build

DEMOS = "data/demos/cartpole_swingup.npz"
TINY = ["--env", "dmc:cartpole_swingup", "--demos", DEMOS, "--hidden-dim", "32", "--batch-size", "64", "--action-repeat", "8",
        "--eval-every", "1000", "--eval-episodes", "1", "--no-progress"]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A finished TemporalOT run, lr 1e-3 (the warm-started runs below use 3e-4)."""
    out = str(tmp_path_factory.mktemp("tot") / "run")
    assert main(["train", *TINY, "--method", "temporal_ot", "--frames", "2000", "--seed-frames", "1000",
                 "--lr", "1e-3", "--out", out]) == 0
    return out


def _agent(hidden=32, seed=5):
    return build(env_id="dmc:cartpole_swingup", obs="states", frames=1000, seed=seed, hidden_dim=hidden,
                 agent_overrides={"lr": 3e-4}, env_kwargs={"action_repeat": 8})[2]


def test_a_warm_start_loads_the_runs_agent_and_keeps_its_own_rng_and_learning_rate(source):
    agent = _agent()
    rng = agent.rng.bit_generator.state
    saved = ckpt.load(os.path.join(source, "agent.pt"))
    info = warmstart.warm_start(agent, source, env_id="dmc:cartpole_swingup", obs="states", backbone="sac")
    for part in ("actor", "critic", "critic_target"):
        for k, v in saved[part].items():
            assert torch.equal(getattr(agent, part).state_dict()[k], v), (part, k)
    assert torch.equal(agent.log_alpha.detach(), saved["log_alpha"])
    assert agent.critic_opt.state_dict()["state"], "the optimiser's moments did not come along"
    assert agent.rng.bit_generator.state == rng
    assert {g["lr"] for opt in (agent.actor_opt, agent.critic_opt, agent.alpha_opt) for g in opt.param_groups} == {3e-4}
    assert info["method"] == "temporal_ot" and info["frames"] == 2000 and len(info["sha256"]) == 64


def test_the_authors_seed_phase_and_actor_delay_are_defaults_a_run_can_replace():
    assert warmstart.defaults(None, SACConfig()) == {"seed_frames": 0, "actor_delay_frames": 12000}
    assert warmstart.defaults({"seed_frames": 500}, SACConfig()) == {"seed_frames": 500, "actor_delay_frames": 12000}
    assert warmstart.defaults({}, DQNConfig()) == {"seed_frames": 0}  # DQN has no actor to delay


def test_orca_from_temporal_ot_records_its_start_and_resumes_without_it(source, tmp_path):
    run = str(tmp_path / "orca")
    assert main(["train", *TINY, "--method", "orca", "--frames", "2000", "--init-from", source, "--out", run]) == 0
    with open(os.path.join(run, "config.json")) as f:
        cfg = json.load(f)
    assert cfg["args"]["init_from"] == source
    assert cfg["args"]["agent_overrides"] == {"seed_frames": 0, "actor_delay_frames": 12000, "hidden_dim": 32,
                                              "batch_size": 64}
    assert cfg["effective"]["init_from"]["run"] == os.path.abspath(source)
    before, after = ckpt.load(os.path.join(source, "agent.pt")), ckpt.load(os.path.join(run, "agent.pt"))
    for k, v in before["actor"].items():  # 2000 frames (the replay fills at the first episode's end), inside the
        # 12000-frame actor delay: the actor is the source's, the critic has learnt
        assert torch.equal(after["actor"][k], v), k
    assert any(not torch.equal(after["critic"][k], v) for k, v in before["critic"].items()), "the critic did not learn"
    moved = str(tmp_path / "moved")
    shutil.copytree(source, moved)
    again = str(tmp_path / "again")  # --config of a warm-started run starts the same warm start
    assert main(["train", "--config", os.path.join(run, "config.json"), "--init-from", moved, "--out", again,
                 "--no-progress"]) == 0
    with open(os.path.join(again, "config.json")) as f:
        assert json.load(f)["args"]["agent_overrides"] == cfg["args"]["agent_overrides"]
    shutil.rmtree(moved)
    assert main(["train", "--resume", again, "--frames", "3000", "--no-progress"]) == 0  # the start is not read again


def test_bad_warm_starts_are_refused_by_name_and_leave_the_directory_alone(source, tmp_path, capsys):
    def refused(match, *args, init=source, out=None):
        capsys.readouterr()
        assert main(["train", *TINY, "--method", "orca", "--frames", "1000", "--init-from", init,
                     "--out", out or str(tmp_path / "new"), *args]) == 2
        assert match in capsys.readouterr().err

    refused("does not fit this run's (size mismatch for net.0.weight", "--hidden-dim", "64")
    refused("is --out itself", out=source)
    refused("give --seed, not --seeds", "--seeds", "0-1")
    refused("no config.json", init=str(tmp_path / "nothing"))
    other = str(tmp_path / "walker")
    shutil.copytree(source, other)
    with open(os.path.join(other, "config.json")) as f:
        cfg = json.load(f)
    cfg["args"]["env_id"] = "dmc:walker_walk"
    with open(os.path.join(other, "config.json"), "w") as f:
        json.dump(cfg, f)
    refused("its env is dmc:walker_walk; this run's env is dmc:cartpole_swingup", init=other)
    policy = str(tmp_path / "policy")
    assert main(["export", "policy", "--run", source, "--out", policy]) == 0
    refused("keeps the policy only", init=policy)
    kept = str(tmp_path / "kept")
    shutil.copytree(source, kept)
    before = sorted(os.listdir(kept))
    refused("keeps the policy only", "--overwrite", init=policy, out=kept)
    assert sorted(os.listdir(kept)) == before
