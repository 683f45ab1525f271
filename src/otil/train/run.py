"""Build and run a training job from ids and numbers (what the ``otil`` commands call)."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from typing import Any

import numpy as np
import torch

from otil import __version__
from otil.agents import SAC, SACConfig
from otil.data import ReplayBuffer
from otil.envs import make
from otil.train.loop import LoopConfig, train


def rl(
    *,
    env_id: str,
    out: str,
    frames: int = 100_000,
    seed: int = 0,
    hidden_dim: int | None = None,
    seed_frames: int | None = None,
    eval_every: int = 10_000,
    eval_episodes: int = 5,
    device: str = "cpu",
    progress: bool = True,
    checkpoint_every: int = 50_000,
    resume: bool = False,
) -> dict[str, Any]:
    """RL on the environment's true reward (how experts are made, Section 4.1). States with SAC.

    ``resume=True`` continues the run in ``out`` from its last checkpoint.
    """
    np.random.seed(seed)
    torch.manual_seed(seed)
    env = make(env_id, obs="states", seed=seed)
    eval_env = make(env_id, obs="states", seed=seed + 10_000)
    if not hasattr(env.action_space, "shape") or env.action_space.shape is None or len(env.action_space.shape) != 1:
        raise ValueError(f"{env_id}: SAC needs a continuous (Box) action space, got {env.action_space}")
    overrides = {k: v for k, v in (("hidden_dim", hidden_dim), ("seed_frames", seed_frames)) if v is not None}
    config = SACConfig(**overrides)
    repeat = int(getattr(env, "action_repeat", 1))
    agent = SAC(obs_dim=env.observation_space.shape[0], action_dim=env.action_space.shape[0], config=config,
                action_repeat=repeat, device=device, seed=seed)
    replay = ReplayBuffer(capacity=max(frames // repeat, 1), obs_shape=env.observation_space.shape,
                          action_shape=env.action_space.shape, nstep=1, gamma=config.discount)
    loop = LoopConfig(frames=frames, eval_every=eval_every, eval_episodes=eval_episodes, seed=seed,
                      checkpoint_every=checkpoint_every)
    os.makedirs(out, exist_ok=True)
    args = {"env_id": env_id, "frames": frames, "seed": seed, "hidden_dim": hidden_dim, "seed_frames": seed_frames,
            "eval_every": eval_every, "eval_episodes": eval_episodes, "device": device, "checkpoint_every": checkpoint_every}
    if not resume:
        with open(os.path.join(out, "config.json"), "w") as f:
            json.dump({"otil_version": __version__, "command": "rl", "args": args, "obs": "states", "agent": "sac",
                       "agent_config": asdict(config), "loop": asdict(loop)}, f, indent=2)
    summary = train(env=env, eval_env=eval_env, agent=agent, replay=replay, config=loop, out=out, progress=progress,
                    resume=resume)
    if not summary.get("interrupted"):
        torch.save(agent.state_dict(), os.path.join(out, "agent.pt"))
    return summary


def resume_rl(run_dir: str, *, progress: bool = True) -> dict[str, Any]:
    """Continue an ``otil rl`` run from its last checkpoint, with the configuration it was started with."""
    path = os.path.join(run_dir, "config.json")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{run_dir} has no config.json: not an otil run directory")
    with open(path) as f:
        cfg = json.load(f)
    if cfg.get("command") != "rl":
        raise ValueError(f"{run_dir} was made by 'otil {cfg.get('command')}', not 'otil rl'")
    return rl(out=run_dir, progress=progress, resume=True, **cfg["args"])
