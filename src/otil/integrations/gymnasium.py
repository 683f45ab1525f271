"""A gymnasium wrapper that gives each episode's OT rewards at its end.

    env = OTRewardWrapper(env, rewarder=make_rewarder("otil", demos))
    obs, info = env.reset()
    ...
    obs, r, terminated, truncated, info = env.step(action)
    if terminated or truncated:
        info["otil_rewards"]       # (T,) float32: reward of step t scores o_{t+1} (otil's convention)

The wrapper keeps the episode's next observations o_1..o_T (the observation
each step leads to; at the last step the terminal one) and calls the rewarder
once, after the last step. ``reward="zero"`` (default) replaces the
environment's reward by 0, so an agent trained on what ``step`` returns never
sees the true reward (observation-only imitation); ``reward="env"`` passes it
through. The true per-step rewards are always in ``info["true_reward"]``, and
the episode's true return in ``info["true_return"]`` at its end.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

REWARD_MODES = ("zero", "env")


class OTRewardWrapper(gym.Wrapper):
    """Record an episode's observations; at its end put its OT rewards in ``info["otil_rewards"]``.

    Args:
        env: any gymnasium environment whose observations the rewarder takes.
        rewarder: a callable ``(T, ...) observations -> (T,) rewards``, e.g.
            [`otil.rewards.make_rewarder`][otil.rewards.make_rewarder]'s result.
        reward: "zero" (default: hide the true reward) or "env" (pass it through).
        on_episode: called as ``on_episode(rewards, next_obs)`` at each episode's end.
    """

    def __init__(self, env: gym.Env, *, rewarder: Callable[[np.ndarray], np.ndarray], reward: str = "zero",
                 on_episode: Callable[[np.ndarray, np.ndarray], None] | None = None) -> None:
        super().__init__(env)
        if reward not in REWARD_MODES:
            raise ValueError(f"reward must be one of {', '.join(REWARD_MODES)}, got {reward!r}")
        self.rewarder, self.reward_mode, self.on_episode = rewarder, reward, on_episode
        self._next_obs: list[np.ndarray] = []
        self._true = 0.0
        self.last_rewards: np.ndarray | None = None
        """the OT rewards of the last finished episode"""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._next_obs, self._true = [], 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, r, terminated, truncated, info = self.env.step(action)
        self._next_obs.append(np.asarray(obs))
        self._true += float(r)
        info = {**info, "true_reward": float(r)}
        if terminated or truncated:
            seq = np.stack(self._next_obs)
            rewards = np.asarray(self.rewarder(seq), np.float32)
            if rewards.shape != (len(seq),):
                raise ValueError(f"the rewarder returned shape {rewards.shape} for {len(seq)} observations")
            self.last_rewards = rewards
            info.update(otil_rewards=rewards, true_return=self._true)
            if self.on_episode is not None:
                self.on_episode(rewards, seq)
        return obs, (float(r) if self.reward_mode == "env" else 0.0), terminated, truncated, info
