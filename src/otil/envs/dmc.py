"""DeepMind Control Suite tasks as gymnasium environments (DrQ-v2's conventions).

- Ids ``dmc:<domain>_<task>``: ``cartpole_swingup``, ``walker_walk``,
  ``ball_in_cup_catch`` (alias ``cup_catch``), ``finger_turn_hard``, ...
- Action repeat 2 (the true reward is summed over the repeats): an episode of
  1000 frames is 500 agent steps. Episodes end by the time limit, reported as
  ``truncated``; ``terminated`` is set only where the task ends itself
  (discount 0).
- ``obs="states"``: the observation dict flattened in key order, float32.
- ``obs="pixels"``: 84 x 84 RGB rendered headless (MuJoCo's EGL backend: Mesa on
  CPU-only machines), camera 2 for quadruped and 0 otherwise, the last 3
  frames stacked along channels: (9, 84, 84) uint8.
"""

from __future__ import annotations

import os
from collections import deque
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
from gymnasium import spaces  # noqa: E402

from otil.envs.errors import EnvError  # noqa: E402
from otil.suggest import did_you_mean  # noqa: E402

ALIASES = {"cup_catch": ("ball_in_cup", "catch")}


def parse_name(name: str) -> tuple[str, str]:
    """``cartpole_swingup`` -> ("cartpole", "swingup"), checked against the suite."""
    from dm_control import suite

    if name in ALIASES:
        return ALIASES[name]
    for domain, task in suite.ALL_TASKS:
        if f"{domain}_{task}" == name:
            return domain, task
    valid = ", ".join(sorted(f"{d}_{t}" for d, t in suite.ALL_TASKS))
    hint = did_you_mean(name, (f"{d}_{t}" for d, t in suite.ALL_TASKS))
    raise EnvError(f"unknown DMC task {name!r}{hint}; valid: {valid}")


def _flatten(observation: dict[str, Any]) -> np.ndarray:
    return np.concatenate([np.asarray(v, dtype=np.float32).ravel() for v in observation.values()])


class DMCEnv(gym.Env):
    """A dm_control task with the gymnasium API; see the module doc."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        *,
        name: str,
        obs: str = "states",
        seed: int = 0,
        action_repeat: int = 2,
        frame_stack: int = 3,
        size: int = 84,
        camera: int | None = None,
        record_pixels: bool = False,
    ) -> None:
        from dm_control import suite

        if action_repeat < 1 or frame_stack < 1 or size < 8:
            raise EnvError("action_repeat and frame_stack must be >= 1 and size >= 8")
        self.domain, self.task = parse_name(name)
        self.env_id = f"dmc:{name}"
        self.obs_kind = obs
        self.action_repeat = action_repeat
        self.frame_stack = frame_stack
        self.size = size
        self.camera = camera if camera is not None else (2 if self.domain == "quadruped" else 0)
        self.record_pixels = record_pixels or obs == "pixels"
        self._env = suite.load(self.domain, self.task, task_kwargs={"random": seed})
        spec = self._env.action_spec()
        self._act_low, self._act_high = spec.minimum.astype(np.float32), spec.maximum.astype(np.float32)
        # agents act in [-1, 1]^k; rescaled to the task's bounds
        self.action_space = spaces.Box(-1.0, 1.0, shape=spec.shape, dtype=np.float32)
        state_dim = sum(int(np.prod(s.shape)) for s in self._env.observation_spec().values())
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(state_dim,), dtype=np.float32)
        if obs == "pixels":
            self.observation_space = spaces.Box(0, 255, shape=(3 * frame_stack, size, size), dtype=np.uint8)
        else:
            self.observation_space = self.state_space
        self._frames: deque[np.ndarray] = deque(maxlen=frame_stack)
        self.render_mode = "rgb_array"

    def render(self, size: int | None = None) -> np.ndarray:
        """The current frame, (size, size, 3) uint8 (default: the observation size)."""
        side = size or self.size
        return self._env.physics.render(side, side, camera_id=self.camera)

    def _frame(self) -> np.ndarray:
        return np.ascontiguousarray(self.render().transpose(2, 0, 1))

    def _observe(self, ts: Any) -> tuple[np.ndarray, dict[str, Any]]:
        state = _flatten(ts.observation)
        info: dict[str, Any] = {"state": state}
        if self.record_pixels:
            frame = self._frame()
            info["pixels"] = frame
            if self.obs_kind == "pixels":
                self._frames.append(frame)
                while len(self._frames) < self.frame_stack:
                    self._frames.append(frame)
                return np.concatenate(list(self._frames), axis=0), info
        return state, info

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            from dm_control import suite

            self._env = suite.load(self.domain, self.task, task_kwargs={"random": seed})
        self._frames.clear()
        return self._observe(self._env.reset())

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        if not np.isfinite(a).all():
            raise EnvError(f"action contains NaN or inf: {a}")
        a = np.clip(a, -1.0, 1.0)
        a = self._act_low + (a + 1.0) * 0.5 * (self._act_high - self._act_low)
        reward = 0.0
        ts = None
        for _ in range(self.action_repeat):
            ts = self._env.step(a)
            reward += float(ts.reward or 0.0)
            if ts.last():
                break
        assert ts is not None
        obs, info = self._observe(ts)
        done = ts.last()
        terminated = bool(done and ts.discount == 0.0)
        return obs, reward, terminated, bool(done and not terminated), info
