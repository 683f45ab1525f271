"""Any installed gymnasium environment: ``gym:<id>`` (classic control at least).

``obs="states"`` flattens the observation to float32. ``obs="pixels"`` renders
(rgb_array) and resizes to 84 x 84 RGB, channels first, uint8; an environment
that cannot render is rejected.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from otil.envs.errors import EnvError
from otil.suggest import did_you_mean


class _Flatten(gym.ObservationWrapper):
    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        dim = int(np.prod(env.observation_space.shape))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        return np.asarray(observation, dtype=np.float32).ravel()


class _Pixels(gym.Wrapper):
    def __init__(self, env: gym.Env, size: int = 84) -> None:
        super().__init__(env)
        self.size = size
        self.observation_space = gym.spaces.Box(0, 255, shape=(3, size, size), dtype=np.uint8)

    def _frame(self) -> np.ndarray:
        img = torch.as_tensor(np.ascontiguousarray(self.env.render())).permute(2, 0, 1)[None].float()
        return F.interpolate(img, size=(self.size, self.size), mode="area")[0].round().clamp(0, 255).byte().numpy()

    def reset(self, **kw: Any):
        state, info = self.env.reset(**kw)
        frame = self._frame()
        return frame, {**info, "state": np.asarray(state, np.float32).ravel(), "pixels": frame}

    def step(self, action):
        state, r, term, trunc, info = self.env.step(action)
        frame = self._frame()
        return frame, r, term, trunc, {**info, "state": np.asarray(state, np.float32).ravel(), "pixels": frame}


def import_env_module(name: str) -> str:
    """``module:Env-v0`` -> ``Env-v0`` after importing ``module`` (which registers it), as ``gymnasium.make``
    does with such ids; a plain id is returned as it is. A module that cannot be imported is an
    `EnvError` that names it."""
    import importlib

    if ":" not in name:
        return name
    module, env_name = name.split(":", 1)
    if not module or not env_name:
        raise EnvError(f"gym:{name}: a custom environment id reads gym:MODULE:ENV-ID (e.g. gym:mypackage.envs:MyEnv-v0)")
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise EnvError(f"gym:{name}: cannot import {module!r} ({exc}); it must be importable from this Python "
                       "(installed, or on PYTHONPATH) and register ENV-ID with gymnasium.register") from exc
    return env_name


def make_gym(*, name: str, obs: str = "states", seed: int = 0, **kw: Any) -> gym.Env:
    """A gymnasium environment by id: ``Pendulum-v1``, or ``module:Env-v0`` for one that ``module``
    registers (imported first, as ``gymnasium.make("module:Env-v0")`` does)."""
    full, name = name, import_env_module(name)
    if name not in gym.registry:
        hint = did_you_mean(name, gym.registry) or ""
        if not hint:
            close = sorted(k for k in gym.registry if name.split("-")[0].lower() in k.lower())[:10]
            hint = f" (close: {', '.join(close)})" if close else ""
        raise EnvError(f"unknown gymnasium environment {name!r}{hint}")
    if obs == "pixels":
        env = gym.make(name, render_mode="rgb_array", **kw)
        if env.render_mode != "rgb_array" or "rgb_array" not in env.metadata.get("render_modes", []):
            raise EnvError(f"gym:{name} cannot render rgb_array frames, so obs='pixels' is not available; use obs='states'")
        try:  # probe: rendering may need an extra package (pygame for classic control)
            env.reset(seed=seed)
            env.render()
        except Exception as exc:  # noqa: BLE001 - any failure means: no pixels here
            raise EnvError(f"gym:{name} cannot render pixels here ({exc}); use obs='states', "
                           "or install the environment's rendering dependencies") from exc
        env = _Pixels(env)
    else:
        env = _Flatten(gym.make(name, **kw))
    env.action_space.seed(seed)
    env.action_repeat = 1  # type: ignore[attr-defined]
    env.obs_kind = obs  # type: ignore[attr-defined]
    env.env_id = f"gym:{full}"  # type: ignore[attr-defined]  # with its module: a resumed run imports it again
    env._otil_seed = seed  # type: ignore[attr-defined]
    return env
