"""Replay buffer with episode-level insertion (Algorithm 1) and n-step sampling.

Algorithm 1 relabels a whole episode with the rewarder before it enters
replay, so episodes are added at once with ``add_episode``. Transitions are
stored flat in preallocated ring arrays. ``sample`` returns n-step targets
that stop at episode ends:

    R = sum_{k<h} gamma^k r_{t+k},  discount = gamma^h (1 - terminated),
    next_obs = o_{t+h},  h = min(n, steps left in the episode).

Memory per transition: 2 x obs + action + 3 floats (observations are kept as
o_t and o_{t+1}). The pixel buffer that stores each frame once arrives with
DrQ-v2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch


def check_growth(n: int, pos: int, capacity: int, what: str) -> None:
    """Raise unless a saved ring of ``n`` entries, next write at ``pos``, fits in order into ``capacity``."""
    if n > capacity:
        raise ValueError(f"the checkpoint's replay holds {n} {what}, more than this buffer's capacity {capacity}; "
                         "resume with a --frames budget of at least the frames already run")
    if n < capacity and 0 < pos < n:
        raise ValueError(f"the checkpoint's replay ring ({n} {what}) has wrapped and cannot grow to {capacity}; "
                         "resume with the run's own --frames")


@dataclass(frozen=True)
class Batch:
    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    discount: torch.Tensor
    next_obs: torch.Tensor
    shifted: bool = False
    """obs and next_obs are randomly shifted already (a `otil.data.PixelReplayBuffer` with ``shift``)"""


def nstep_targets(
    idx: np.ndarray, reward: np.ndarray, terminated: np.ndarray, steps_left: np.ndarray, nstep: int, gamma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """n-step return, bootstrap discount, ring index of the last transition used, and its horizon h.

    ``reward``, ``terminated`` and ``steps_left`` are ring arrays (one entry per
    transition); the window stops at the episode's end.
    """
    capacity = len(reward)
    h = np.minimum(nstep, steps_left[idx])
    ret = np.zeros(len(idx), np.float32)
    disc = np.ones(len(idx), np.float32)
    for k in range(nstep):
        live = k < h
        j = (idx + k) % capacity
        ret += np.where(live, disc * reward[j], 0.0).astype(np.float32)
        disc = np.where(live, disc * gamma, disc).astype(np.float32)
    last = (idx + h - 1) % capacity
    return ret, disc * (1.0 - terminated[last]), last, h


class ReplayBuffer:
    """Ring buffer of transitions; see the module doc."""

    def __init__(self, *, capacity: int, obs_shape: tuple[int, ...], action_shape: tuple[int, ...],
                 obs_dtype: Any = np.float32, action_dtype: Any = np.float32, nstep: int = 1, gamma: float = 0.99) -> None:
        if capacity < 1 or nstep < 1:
            raise ValueError("capacity and nstep must be >= 1")
        self.capacity, self.nstep, self.gamma = capacity, nstep, gamma
        self.obs = np.zeros((capacity, *obs_shape), obs_dtype)
        self.next_obs = np.zeros((capacity, *obs_shape), obs_dtype)
        self.action = np.zeros((capacity, *action_shape), action_dtype)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.steps_left = np.zeros(capacity, np.int64)  # transitions until the episode's end, this one included
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add_episode(self, *, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray, terminated: bool) -> None:
        """Add one episode of T transitions (o_t, a_t, r_t, o_{t+1}); ``terminated``: ended by the task, not a time limit."""
        T = len(action)
        if not (len(obs) == len(next_obs) == len(reward) == T) or T == 0:
            raise ValueError(f"episode arrays must share one non-zero length, got obs {len(obs)}, action {T}, "
                             f"reward {len(reward)}, next_obs {len(next_obs)}")
        if not np.isfinite(np.asarray(reward, np.float64)).all():
            raise ValueError("episode rewards contain NaN or inf")
        idx = (self.pos + np.arange(T)) % self.capacity
        self.obs[idx], self.next_obs[idx], self.action[idx], self.reward[idx] = obs, next_obs, action, reward
        self.terminated[idx] = 0.0
        self.terminated[idx[-1]] = float(terminated)
        self.steps_left[idx] = T - np.arange(T)
        self.pos = (self.pos + T) % self.capacity
        self.size = min(self.size + T, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator, device: torch.device | str = "cpu") -> Batch:
        # The window t..t+h-1 was inserted after t, and the ring overwrites in
        # insertion order, so while t is stored its whole window is too.
        idx = rng.integers(0, self.size, size=batch_size)
        ret, disc, last, _ = nstep_targets(idx, self.reward, self.terminated, self.steps_left, self.nstep, self.gamma)
        t = lambda x: torch.as_tensor(x, device=device)  # noqa: E731
        return Batch(obs=t(self.obs[idx]), action=t(self.action[idx]), reward=t(ret), discount=t(disc), next_obs=t(self.next_obs[last]))

    def state_dict(self) -> dict[str, Any]:
        n = self.size
        arrays = {k: getattr(self, k)[:n].copy() for k in ("obs", "next_obs", "action", "reward", "terminated", "steps_left")}
        return {**arrays, "pos": self.pos, "size": n}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a checkpointed buffer, into one of the same or a larger capacity.

        A larger one is a run extended with ``--resume --frames``; its saved
        ring must not have wrapped (state runs keep every transition, so it
        never has), and writing goes on after the newest transition.
        """
        n, pos = int(state["size"]), int(state["pos"])
        check_growth(n, pos, self.capacity, "transitions")
        for k in ("obs", "next_obs", "action", "reward", "terminated", "steps_left"):
            getattr(self, k)[:n] = state[k]
        self.size, self.pos = n, pos if n == self.capacity else n
