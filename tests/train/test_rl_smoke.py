"""Smoke runs of the RL backbone and the loop on CPU (a few thousand frames)."""

import csv

import pytest
import json

import numpy as np
import torch

from otil.agents import SAC, SACConfig
from otil.data import ReplayBuffer
from otil.train.run import rl


def test_sac_learns_a_one_step_bandit():
    # reward = -(a - 0.5)^2 at every step of 1-step episodes: the mean action must approach 0.5
    torch.manual_seed(0)
    agent = SAC(obs_dim=1, action_dim=1, config=SACConfig(hidden_dim=64, lr=3e-3, batch_size=64, seed_frames=0, update_every=1),
                action_repeat=1, seed=0)
    rb = ReplayBuffer(capacity=5000, obs_shape=(1,), action_shape=(1,))
    obs = np.zeros(1, np.float32)
    for step in range(1, 1500):
        a = agent.act(obs, step, eval_mode=False)
        rb.add_episode(obs=obs[None], action=a[None], reward=np.array([-(a[0] - 0.5) ** 2]), next_obs=obs[None], terminated=True)
        agent.update(rb, step)
    assert abs(agent.act(obs, 0, eval_mode=True)[0] - 0.5) < 0.15


def test_rl_smoke_run_writes_logs_and_is_reproducible(tmp_path):
    kw = dict(env_id="dmc:cartpole_swingup", frames=2000, hidden_dim=32, seed_frames=1000, eval_every=1000,
              eval_episodes=1, progress=False)
    s1 = rl(out=str(tmp_path / "a"), seed=3, **kw)
    s2 = rl(out=str(tmp_path / "b"), seed=3, **kw)
    assert s1["final_eval_return"] == s2["final_eval_return"]
    rows = list(csv.DictReader(open(tmp_path / "a" / "eval.csv")))
    assert [int(r["frame"]) for r in rows] == [0, 1000, 2000]
    train_rows = list(csv.DictReader(open(tmp_path / "a" / "train.csv")))
    assert [int(r["frame"]) for r in train_rows] == [1000, 2000] and all(int(r["length"]) == 500 for r in train_rows)
    cfg = json.load(open(tmp_path / "a" / "config.json"))
    assert cfg["args"]["env_id"] == "dmc:cartpole_swingup" and cfg["agent_config"]["hidden_dim"] == 32
    assert (tmp_path / "a" / "agent.pt").exists()
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ev = EventAccumulator(str(tmp_path / "a" / "tb"))
    ev.Reload()
    assert [e.step for e in ev.Scalars("eval/return")] == [0, 1000, 2000]
    assert [e.step for e in ev.Scalars("train/true_return")] == [1000, 2000]


def test_expert_and_demos_commands(tmp_path):
    from otil.data import load_demos
    from otil.train.expert import expert, make_demos

    info = expert(env_id="dmc:cartpole_swingup", out=str(tmp_path / "ex"), seeds=[0, 1], frames=1000,
                  hidden_dim=16, seed_frames=500, eval_every=1000, eval_episodes=1, progress=False)
    assert set(info["returns"]) == {"0", "1"} and info["best_return"] == max(info["returns"].values())
    again = expert(env_id="dmc:cartpole_swingup", out=str(tmp_path / "ex"), seeds=[0, 1], frames=1000,
                   hidden_dim=16, seed_frames=500, eval_every=1000, eval_episodes=1, progress=False)
    assert again == info  # finished seeds are not rerun
    res = make_demos(expert=info["best_run"], out=str(tmp_path / "d.npz"), num_demos=2, pixels=True, progress=False)
    ds = load_demos(res["path"], obs="pixels", env_id="dmc:cartpole_swingup")
    assert len(ds) == 2 and ds.observations[0].shape == (501, 9, 84, 84) and ds.actions[0].shape == (500, 1)
    assert ds.meta["made_by"]["command"] == "otil demos" and ds.returns.tolist() == pytest.approx(res["returns"])
    st = load_demos(res["path"], obs="states")
    assert st.observations[0].shape == (501, 5)


def test_rl_cli_backbone_and_action_repeat_flags(tmp_path, capsys):
    from otil.cli import main

    out = tmp_path / "r"
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--frames", "1600", "--hidden-dim", "16", "--seed-frames", "800",
                 "--lr", "3e-4", "--batch-size", "64", "--agent", "update_every=1", "--action-repeat", "4",
                 "--eval-every", "1600", "--eval-episodes", "1", "--out", str(out), "--no-progress"]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["agent_config"]["lr"] == 3e-4 and cfg["agent_config"]["batch_size"] == 64
    assert cfg["agent_config"]["update_every"] == 1 and cfg["args"]["env_kwargs"] == {"action_repeat": 4}
    rows = list(csv.DictReader((out / "train.csv").read_text().splitlines()))
    assert [int(r["length"]) for r in rows] == [250]  # 1000 frames / repeat 4
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--agent", "update_every", "--out", str(tmp_path / "x")]) == 2


def test_a_finished_run_trains_further_with_a_larger_budget_as_if_planned(tmp_path):
    """``otil rl --resume RUN --frames N``: the run goes on from its final checkpoint; same curve as one N-frame run."""
    from otil.train.run import resume_rl

    kw = dict(env_id="dmc:cartpole_swingup", hidden_dim=32, seed_frames=1000, eval_every=1000, eval_episodes=1,
              checkpoint_every=1000, progress=False, seed=1)
    ref = rl(out=str(tmp_path / "ref"), frames=3000, **kw)
    rl(out=str(tmp_path / "run"), frames=2000, **kw)
    with pytest.raises(ValueError, match="--frames 1000 is below the 2000 frames .* already run; give --frames 2000 or more"):
        resume_rl(str(tmp_path / "run"), frames=1000, progress=False)
    assert json.load(open(tmp_path / "run" / "config.json"))["args"]["frames"] == 2000  # a refused budget is not recorded
    assert resume_rl(str(tmp_path / "run"), progress=False)["frames"] == 2000  # same budget: finished, nothing to do
    got = resume_rl(str(tmp_path / "run"), frames=3000, progress=False)
    assert got["frames"] == 3000 and not got["interrupted"]
    for name, cols in (("eval.csv", ("frame", "eval_return")), ("train.csv", ("frame", "true_return"))):
        a, b = (list(csv.DictReader(open(tmp_path / d / name))) for d in ("ref", "run"))
        assert [[r[c] for c in cols] for r in b] == [[r[c] for c in cols] for r in a]  # one row per frame, no repeats
    cfg = json.load(open(tmp_path / "run" / "config.json"))
    assert cfg["args"]["frames"] == cfg["loop"]["frames"] == 3000 and cfg["extended_from"] == [2000]
    assert got["final_eval_return"] == ref["final_eval_return"]


def test_a_ddpg_expert_rolls_out_demos(tmp_path):
    """The paper's experts are DDPG (Section 4.1): ``otil rl --backbone ddpg`` runs make demos too."""
    from otil.cli import main
    from otil.data import load_demos
    from otil.train.expert import make_demos

    out = tmp_path / "ddpg"
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--frames", "1000", "--hidden-dim", "16", "--seed-frames", "500",
                 "--batch-size", "64", "--backbone", "ddpg", "--eval-every", "1000", "--eval-episodes", "1",
                 "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["agent"] == "ddpg"
    res = make_demos(expert=str(out), out=str(tmp_path / "d.npz"), num_demos=1, progress=False)
    assert load_demos(res["path"], obs="states").observations[0].shape == (501, 5)
    with pytest.raises(SystemExit):  # argparse refuses a backbone it does not know
        main(["rl", "--env", "dmc:cartpole_swingup", "--backbone", "td3", "--out", str(tmp_path / "x")])


def test_off_a_terminal_a_run_prints_one_line_per_evaluation_instead_of_a_bar(tmp_path, capsys):
    from otil.train.loop import LINES

    kw = dict(env_id="dmc:cartpole_swingup", frames=1000, hidden_dim=16, seed_frames=500, eval_every=500,
              eval_episodes=1)
    rl(out=str(tmp_path / "a"), progress=True, **kw)  # pytest's stderr is not a terminal: lines, no bar
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("frame ")]
    assert [line.split()[1] for line in lines] == ["0/1000", "500/1000", "1000/1000"], err
    assert all("eval return" in line and "frames/s" in line and "ETA" in line for line in lines)
    assert "frame/s]" not in err and "it/s" not in err  # no tqdm bar
    rl(out=str(tmp_path / "b"), progress=LINES, **kw)  # --no-progress: the lines too
    assert sum(line.startswith("frame ") for line in capsys.readouterr().err.splitlines()) == 3
    rl(out=str(tmp_path / "c"), progress=False, **kw)  # a library call or a sweep cell: quiet
    assert "frame " not in capsys.readouterr().err
