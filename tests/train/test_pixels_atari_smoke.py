"""Smoke runs of the pixel backbones on CPU: DrQ-v2 on DMC pixels, DQN on Atari."""

import csv
import os

import numpy as np
import pytest
import torch

from otil.agents.drqv2 import random_shift
from otil.data import PixelReplayBuffer
from otil.train.run import rl


def test_pixel_replay_rebuilds_the_served_stacks():
    rng = np.random.default_rng(0)
    T, k = 7, 3
    frames = rng.integers(0, 255, size=(T + 1, 3, 4, 4), dtype=np.uint8)
    pad = np.concatenate([frames[:1]] * (k - 1) + [frames])
    stacks = np.stack([np.concatenate(pad[t : t + k]) for t in range(T + 1)])  # what the env serves
    rb = PixelReplayBuffer(capacity=50, frame_shape=(3, 4, 4), action_shape=(1,), frame_stack=k, nstep=2, gamma=0.5)
    rb.add_episode(obs=stacks[:-1], action=np.zeros((T, 1), np.float32), reward=np.ones(T, np.float32),
                   next_obs=stacks[1:], terminated=True)
    b = rb.sample(64, np.random.default_rng(1))
    for i in range(64):
        t = int(np.flatnonzero((stacks[:-1] == b.obs[i].numpy()).all(axis=(1, 2, 3)))[0])
        h = min(2, T - t)
        assert np.array_equal(b.next_obs[i].numpy(), stacks[t + h])
        assert b.reward[i].item() == (1.5 if h == 2 else 1.0)
    assert rb.frames.nbytes < 2 * 50 * 3 * 4 * 4  # one frame per transition (plus headroom), not stacks


def test_random_shift_is_an_integer_crop_of_the_padded_image_at_every_offset():
    # DrQ-v2: replicate-pad by 4, crop 84 x 84 at a uniform offset in [0, 8]^2, independently per image
    torch.manual_seed(0)
    x = torch.rand(1, 3, 84, 84).repeat(300, 1, 1, 1)
    y = random_shift(x)
    assert y.shape == x.shape
    padded = torch.nn.functional.pad(x[:1], (4,) * 4, mode="replicate")[0]
    crops = {(dy, dx): padded[:, dy:dy + 84, dx:dx + 84] for dy in range(9) for dx in range(9)}
    seen = []
    for img in y:
        match = [k for k, c in crops.items() if torch.allclose(img, c, atol=1e-5)]
        assert len(match) == 1  # exactly one integer shift, no interpolation between pixels
        seen.append(match[0])
    assert {dy for dy, _ in seen} == set(range(9)) and {dx for _, dx in seen} == set(range(9))
    assert sum(s == (4, 4) for s in seen) < 30  # not the identity for most images (1/81 each)


def test_drqv2_pixels_smoke(tmp_path):
    # action repeat 8 (125-step episodes) and batch 32 keep this a smoke run on one CPU core
    s = rl(env_id="dmc:cartpole_swingup", obs="pixels", out=str(tmp_path), frames=2000, hidden_dim=32,
           seed_frames=1000, eval_every=2000, eval_episodes=1, progress=False, env_kwargs={"action_repeat": 8},
           agent_overrides={"batch_size": 32})
    assert np.isfinite(s["final_eval_return"]) and s["last_metrics"]["critic_loss"] >= 0
    assert [r["frame"] for r in csv.DictReader(open(tmp_path / "eval.csv"))] == ["0", "2000"]


def test_dqn_atari_smoke(tmp_path):
    # Breakout: random play ends a game in about 200 steps, so episodes reach replay quickly
    # games cut at 4000 emulator frames: an untrained player may never serve the ball
    s = rl(env_id="atari:Breakout", out=str(tmp_path), frames=4000, hidden_dim=32, seed_frames=1000,
           eval_every=100_000, eval_episodes=1, progress=False, env_kwargs={"max_episode_frames": 4000})
    assert s["frames"] == 4000 and "q_loss" in s["last_metrics"]


def test_otil_from_dmc_pixels_embeds_with_the_actor_trunk_and_syncs_by_agent_steps():
    from otil.agents import DrQv2, DrQv2Config
    from otil.train.imitate import LoopRewarder, make_method_rewarder

    rng = np.random.default_rng(0)
    from otil.data.demos import DemoSet

    frames = [rng.integers(0, 255, size=(20, 9, 84, 84), dtype=np.uint8) for _ in range(2)]
    demos = DemoSet(observations=frames, actions=[np.zeros((19, 1))] * 2, rewards=[np.zeros(19)] * 2, obs="pixels")
    agent = DrQv2(obs_shape=(9, 84, 84), action_dim=1, config=DrQv2Config(hidden_dim=8, feature_dim=50), seed=0)
    episode = rng.integers(0, 255, size=(6, 9, 84, 84), dtype=np.uint8)
    r = make_method_rewarder("otil", demos, agent=agent, setting="pixels", device="cpu", seed=0)
    assert r.config.embedding == "trunk" and r.config.sync_steps == 10_000  # ROT's choices
    assert r.preprocessor.transform(episode).shape == (6, 50)  # Table 2's feature dim, not 39,200 conv features
    conv = make_method_rewarder("otil", demos, agent=agent, setting="pixels", device="cpu", seed=0,
                                overrides={"embedding": "conv", "sync_steps": 0, "update_every": 2})
    assert conv.preprocessor.transform(episode).shape == (6, 39_200)
    loop = LoopRewarder(rewarder=make_method_rewarder("otil", demos, agent=agent, setting="pixels",
                                                      device="cpu", seed=0, overrides={"sync_steps": 10}),
                        agent=agent)
    versions = []
    for _ in range(4):  # 6 steps per episode: syncs after 12 and 24 steps, not after every episode
        loop(episode)
        versions.append(loop.rewarder.preprocessor.version)
    assert versions == [1, 2, 2, 3]
    episodic = LoopRewarder(rewarder=conv, agent=agent)
    for _ in range(4):
        episodic(episode)
    assert episodic.rewarder.preprocessor.version == 1 + 2  # every P = 2 episodes
    # embedding=contrast: the encoder then the agent's temporal-contrast compressor (ATC's 128-d latent)
    with pytest.raises(ValueError, match="temporal_contrast_weight"):
        make_method_rewarder("otil", demos, agent=agent, setting="pixels", device="cpu", seed=0,
                             overrides={"embedding": "contrast"})
    atc = DrQv2(obs_shape=(9, 84, 84), action_dim=1, seed=0,
                config=DrQv2Config(hidden_dim=8, temporal_contrast_weight=1.0))
    r = make_method_rewarder("otil", demos, agent=atc, setting="pixels", device="cpu", seed=0,
                             overrides={"embedding": "contrast"})
    with torch.no_grad():
        want = atc.contrast.compressor(atc.encoder(torch.as_tensor(episode)))
    assert torch.allclose(r.preprocessor.transform(episode), want, atol=1e-5)  # a copy, as of the sync


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_a_pixel_runs_target_encoder_is_the_agents_encoder_of_the_last_sync(tmp_path):
    """OTIL from pixels with P = 2 episodes: after 4 episodes the rewarder synced twice after its first copy
    (version 1 + 4 // 2), the last time at the end of the final episode, after every update: its target
    weights are the trained encoder's, not the initial copy's. About 2-3 minutes on one core."""
    from otil.train import checkpoint as ckpt
    from otil.train.imitate import imitate
    from otil.data.shipped import SHIPPED_DEMOS

    imitate(env_id="dmc:cartpole_swingup", demos=SHIPPED_DEMOS, out=str(tmp_path), obs="pixels", frames=4000,
            eval_every=100_000, eval_episodes=1, progress=False, action_repeat=8,
            agent_overrides={"hidden_dim": 16, "seed_frames": 1000, "batch_size": 16},
            reward_overrides={"embedding": "conv", "sync_steps": 0, "update_every": 2})
    state = ckpt.load(str(tmp_path / ckpt.CHECKPOINT))
    assert state["counters"]["episode"] == 4
    pre = state["rewarder"]["rewarder"]["preprocessor"]
    assert pre["version"] == 1 + 4 // 2
    encoder = state["agent"]["encoder"]
    assert set(pre["net"]) == set(encoder)
    for k in encoder:
        assert torch.equal(pre["net"][k], encoder[k]), k


def test_a_cpu_sized_pixel_run_at_a_smaller_frame_and_encoder_end_to_end(tmp_path, capsys):
    """--frame-size and encoder_channels: state expert -> 32-pixel demos -> OTIL from 32-pixel frames, by the CLI."""
    import json

    from otil.agents import DrQv2Config
    from otil.cli import main
    from otil.data import load_demos
    from otil.data.demos import DemoError
    from otil.envs import make
    from otil.train.imitate import check_demos
    from otil.train.saved import load_run

    expert, demos, run = (str(tmp_path / n) for n in ("expert", "d.npz", "run"))
    tiny = ["--eval-episodes", "1", "--no-progress", "--action-repeat", "8"]  # 125-step episodes: few frames to render
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--frames", "1000", "--seed-frames", "1000",
                 "--hidden-dim", "16", "--eval-every", "1000", "--out", expert, *tiny]) == 0
    assert main(["demos", "--expert", expert, "--pixels", "--frame-size", "32", "--num", "1", "--out", demos,
                 "--no-progress"]) == 0
    loaded = load_demos(demos, obs="pixels")
    assert loaded.observations[0].shape == (126, 9, 32, 32) and loaded.meta["action_repeat"] == 8
    assert main(["train", "--env", "dmc:cartpole_swingup", "--obs", "pixels", "--demos", demos, "--frame-size", "32",
                 "--hidden-dim", "16", "--batch-size", "16", "--agent", "encoder_channels=8", "--seed-frames", "500",
                 "--frames", "1000", "--eval-every", "1000", "--out", run, *tiny]) == 0
    with open(f"{run}/config.json") as f:
        cfg = json.load(f)
    assert cfg["args"]["env_kwargs"] == {"size": 32, "action_repeat": 8}
    assert cfg["agent_config"]["encoder_channels"] == 8
    agent = load_run(run)[0]  # the run's own agent: 8-channel convolutions on 32-pixel stacks
    assert [m.out_channels for m in agent.encoder.convnet if isinstance(m, torch.nn.Conv2d)] == [8] * 4
    assert agent.encoder.obs_shape == (9, 32, 32)
    # the demos' frames do not fit an 84-pixel run: the error says which command renders them at its size
    with pytest.raises(DemoError, match=r"--pixels --frame-size 84\) or train at theirs \(--frame-size 32\)"):
        check_demos(loaded, make("dmc:cartpole_swingup", obs="pixels"), "pixels")
    with pytest.raises(ValueError, match="encoder_channels"):
        DrQv2Config(encoder_channels=0)
    assert main(["rl", "--env", "atari:Pong", "--frame-size", "64", "--out", str(tmp_path / "pong")]) == 2  # 84 x 84
    assert "is not a DMC task" in capsys.readouterr().err and not os.path.exists(tmp_path / "pong")
    assert main(["demos", "--expert", expert, "--frame-size", "32", "--out", str(tmp_path / "e.npz")]) == 2
    assert "add --pixels" in capsys.readouterr().err and not os.path.exists(tmp_path / "e.npz")
