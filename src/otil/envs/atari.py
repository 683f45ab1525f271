"""Atari 2600 games through ale-py with the standard DQN preprocessing.

``atari:<Game>`` (e.g. ``atari:Pong``, ``atari:Breakout``): no sticky actions,
up to 30 no-op starts, frame skip 4 (max over the last two frames), 84 x 84
greyscale, the last 4 frames stacked: observations (4, 84, 84) uint8.
Episodes end with the game (variable length, as the paper's Atari
trajectories); ``info["pixels"]`` is the observation itself.
"""

from __future__ import annotations

import re
from typing import Any

import gymnasium as gym
import numpy as np

from otil.envs.errors import EnvError
from otil.suggest import did_you_mean


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


class _RecordPixels(gym.Wrapper):
    """Put the (stacked) observation into ``info["pixels"]``, as demonstrations record it."""

    def reset(self, **kw: Any):
        obs, info = self.env.reset(**kw)
        return obs, {**info, "pixels": np.asarray(obs)}

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, r, term, trunc, {**info, "pixels": np.asarray(obs)}


def make_atari(*, name: str, obs: str = "pixels", seed: int = 0, frame_stack: int = 4, noop_max: int = 30,
               max_episode_frames: int = 108_000) -> gym.Env:
    """``max_episode_frames``: the game is cut after this many emulator frames (ALE's default 108000, 30 min)."""
    import ale_py
    from ale_py.roms import get_all_rom_ids

    if obs != "pixels":
        raise EnvError("Atari games are observed from pixels only: use obs='pixels'")
    if _snake(name) not in get_all_rom_ids():
        valid = ", ".join(sorted("".join(p.capitalize() for p in r.split("_")) for r in get_all_rom_ids()))
        hint = did_you_mean(name, valid.split(", "))
        raise EnvError(f"unknown Atari game {name!r}{hint}; valid: {valid}")
    gym.register_envs(ale_py)
    env = gym.make(f"ALE/{name}-v5", frameskip=1, repeat_action_probability=0.0, full_action_space=False,
                   max_num_frames_per_episode=max_episode_frames)
    env = gym.wrappers.AtariPreprocessing(env, noop_max=noop_max, frame_skip=4, screen_size=84, grayscale_obs=True, scale_obs=False)
    env = gym.wrappers.FrameStackObservation(env, stack_size=frame_stack)
    env = _RecordPixels(env)
    env.action_space.seed(seed)
    env.unwrapped.env_id = f"atari:{name}"  # type: ignore[attr-defined]
    env.action_repeat = 4  # type: ignore[attr-defined]
    env.obs_kind = "pixels"  # type: ignore[attr-defined]
    env._otil_seed = seed  # type: ignore[attr-defined]
    return env
