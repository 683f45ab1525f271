"""Environments behind one constructor, with the gymnasium API.

    env = otil.envs.make("dmc:cartpole_swingup", obs="states", seed=0)
    env = otil.envs.make("dmc:walker_walk", obs="pixels")     # (9, 84, 84) uint8
    env = otil.envs.make("atari:Pong")                         # (4, 84, 84) uint8
    env = otil.envs.make("gym:Pendulum-v1")
    env = gymnasium.make("otil/dmc-cartpole_swingup-v0")     # the same, by gymnasium id (registration)

Every environment has ``env.action_repeat`` (frames per agent step: 2 for DMC,
4 for Atari, 1 for gym), so a training loop counts frames = steps x
action_repeat. ``info`` carries what a demonstration records: for DMC
``info["state"]`` always and ``info["pixels"]`` (the current 3 x 84 x 84
frame) when pixels are observed or ``record_pixels=True``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from otil.envs.errors import EnvError

PREFIXES = ("dmc", "atari", "gym")
OBS_KINDS = ("states", "pixels")


def check_frame_size(env_id: str, size: int | None) -> None:
    """Refuse a frame side (``size``) for anything but a DMC task: Atari frames are 84 x 84 (the paper's preprocessing)."""
    if size is not None and not str(env_id).startswith("dmc:"):
        raise EnvError(f"--frame-size sets the side of DMC frames; {env_id} is not a DMC task (Atari frames are "
                       "84 x 84, the paper's preprocessing)")


def make(env_id: str, obs: str | None = None, seed: int = 0, **kw: Any) -> gym.Env:
    """Build ``env_id`` (``dmc:<domain>_<task>``, ``atari:<Game>``, ``gym:<id>``).

    ``obs`` is "states" or "pixels"; None takes the natural one (pixels for Atari, states otherwise).
    ``seed`` seeds the environment's own generator (episode initial states). The other keyword
    arguments are the environment's:

    - DMC ([`otil.envs.dmc.DMCEnv`][otil.envs.dmc.DMCEnv]): ``action_repeat`` (2), ``frame_stack`` (3, pixels),
      ``size`` (84, pixels), ``camera`` (the domain's usual one), ``record_pixels`` (False: put the
      3 x 84 x 84 frame into ``info`` on states).
    - Atari (`otil.envs.atari.make_atari`): ``frame_stack`` (4), ``noop_max`` (30),
      ``max_episode_frames`` (108000); grey 84 x 84 frames, 4 frames per agent step.
    - gym (`otil.envs.gym_env.make_gym`): passed on to ``gymnasium.make``.
    """
    if not isinstance(env_id, str) or ":" not in env_id:
        raise EnvError(f"environment id {env_id!r} must look like PREFIX:NAME with PREFIX in {', '.join(PREFIXES)} "
                       "(e.g. dmc:cartpole_swingup, atari:Pong, gym:Pendulum-v1)")
    prefix = env_id.split(":", 1)[0]
    obs = obs or ("pixels" if prefix == "atari" else "states")
    if obs not in OBS_KINDS:
        raise EnvError(f"obs must be one of {', '.join(OBS_KINDS)}, got {obs!r}")
    prefix, name = env_id.split(":", 1)
    check_frame_size(env_id, kw.get("size"))
    if prefix == "dmc":
        from otil.envs.dmc import DMCEnv
        return DMCEnv(name=name, obs=obs, seed=seed, **kw)
    if prefix == "atari":
        from otil.envs.atari import make_atari
        return make_atari(name=name, obs=obs, seed=seed, **kw)
    if prefix == "gym":
        from otil.envs.gym_env import make_gym
        return make_gym(name=name, obs=obs, seed=seed, **kw)
    raise EnvError(f"unknown environment prefix {prefix!r} in {env_id!r}; valid: {', '.join(PREFIXES)}")


from otil.envs.registration import gym_id, register_envs  # noqa: E402

register_envs()  # gym.make("otil/dmc-cartpole_swingup-v0") and the other ids (otil.envs.registration)

__all__ = ["EnvError", "OBS_KINDS", "PREFIXES", "gym_id", "make", "register_envs"]
