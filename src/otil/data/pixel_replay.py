"""Pixel replay that stores each frame once and stacks on sampling.

An episode of T transitions has T + 1 frames f_0 .. f_T (single 3 x H x W
uint8 images, channels first). They are stored contiguously in a frame ring;
transition t keeps the ring index of f_t and of its episode's first frame.
Sampling rebuilds the stacks the environment served,

    obs_t = [f_{t-k+1}, ..., f_t],  the first frame repeated before the start,

so memory per transition is one frame (3 * 84 * 84 = 21 KiB) plus a few
numbers: 150000 transitions (Table 2's pixel buffer) take about 3.2 GB,
against 19 GB for stored 9-channel stacks of o_t and o_{t+1}. n-step targets
as in `otil.data.ReplayBuffer`.

``shift=s`` (DrQ-v2's random shift, done here rather than on the batch): the
frames are stored edge-padded by s on each side, and `sample` returns every
stack cropped at an offset drawn uniformly from {0, ..., 2s}^2, one offset per
stack (the k frames of a stack move together), obs and next_obs drawn
independently, as DrQ-v2's ``aug(obs)`` and ``aug(next_obs)``. The crop is a
strided view of the ring, so it costs no more than the unshifted gather
(measured, one thread, batch 128 at 64 px: 0.7 ms, against 18 ms for a
gather crop of the sampled batch). The padding adds (1 + 2s/H)^2 - 1 to the
frames' memory: 21% at 84 px with s = 4.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from otil.data.replay import Batch, check_growth, nstep_targets


class PixelReplayBuffer:
    """Frame-once ring buffer of pixel transitions; see the module doc."""

    def __init__(self, *, capacity: int, frame_shape: tuple[int, int, int], action_shape: tuple[int, ...],
                 frame_stack: int = 3, action_dtype: Any = np.float32, nstep: int = 3, gamma: float = 0.99,
                 shift: int = 0) -> None:
        if not 0 <= shift < min(frame_shape[1:]):
            raise ValueError(f"shift must be in [0, {min(frame_shape[1:])}) pixels for {frame_shape[1:]} frames, got {shift}")
        self.capacity, self.k, self.nstep, self.gamma, self.shift = capacity, frame_stack, nstep, gamma, shift
        self.frame_shape = tuple(frame_shape)
        self.channels = frame_shape[0]
        # room for `capacity` transitions plus the extra final frame of each stored episode
        self.frame_cap = capacity + capacity // 2 + 2
        c, h, w = frame_shape
        self.frames = np.zeros((self.frame_cap, c, h + 2 * shift, w + 2 * shift), np.uint8)
        # crops[i, dy, dx] is frame i cropped at offset (dy, dx): a view of the ring, no copy
        f = self.frames.strides
        self._crops = np.lib.stride_tricks.as_strided(
            self.frames, shape=(self.frame_cap, 2 * shift + 1, 2 * shift + 1, c, h, w),
            strides=(f[0], f[2], f[3], f[1], f[2], f[3]), writeable=False)
        self.action = np.zeros((capacity, *action_shape), action_dtype)
        self.reward = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.steps_left = np.zeros(capacity, np.int64)
        self.frame_idx = np.zeros(capacity, np.int64)  # ring index of f_t
        self.ep_start = np.zeros(capacity, np.int64)  # ring index of the episode's f_0
        self.offset = np.zeros(capacity, np.int64)  # t within its episode
        self.size = self.pos = self.fpos = 0
        self.frames_written = 0  # frames ever stored: the ring's used part is min(this, frame_cap)

    def __len__(self) -> int:
        return self.size

    def add_episode(self, *, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray, terminated: bool) -> None:
        """``obs`` / ``next_obs``: (T, 3k, H, W) stacks as served; only their newest frames are stored."""
        T = len(action)
        if not (len(obs) == len(next_obs) == len(reward) == T) or T == 0:
            raise ValueError("episode arrays must share one non-zero length")
        if not np.isfinite(np.asarray(reward, np.float64)).all():
            raise ValueError("episode rewards contain NaN or inf")
        c = self.channels
        frames = np.concatenate([obs[:1, -c:], next_obs[:, -c:]], axis=0)  # f_0 .. f_T
        fidx = (self.fpos + np.arange(T + 1)) % self.frame_cap
        self._store(fidx, frames)
        idx = (self.pos + np.arange(T)) % self.capacity
        self.action[idx], self.reward[idx] = action, reward
        self.terminated[idx] = 0.0
        self.terminated[idx[-1]] = float(terminated)
        self.steps_left[idx] = T - np.arange(T)
        self.frame_idx[idx] = fidx[:-1]
        self.ep_start[idx] = fidx[0]
        self.offset[idx] = np.arange(T)
        self.pos = (self.pos + T) % self.capacity
        self.fpos = (self.fpos + T + 1) % self.frame_cap
        self.frames_written += T + 1
        self.size = min(self.size + T, self.capacity)

    def _store(self, fidx: np.ndarray, frames: np.ndarray) -> None:
        """Write ``frames`` (n, c, h, w) at ring indices ``fidx``, edge-padded by ``shift`` (replicate padding)."""
        s = self.shift
        if not s:
            self.frames[fidx] = frames
            return
        self.frames[fidx] = np.pad(frames, ((0, 0), (0, 0), (s, s), (s, s)), mode="edge")

    def _stack(self, start: np.ndarray, offset: np.ndarray, dy: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """Stacks ending at frame ``offset`` of episodes starting at ring index ``start``, cropped at (dy, dx)."""
        parts = [self._crops[(start + np.maximum(offset - j, 0)) % self.frame_cap, dy, dx] for j in range(self.k - 1, -1, -1)]
        return np.concatenate(parts, axis=1)

    def sample(self, batch_size: int, rng: np.random.Generator, device: torch.device | str = "cpu") -> Batch:
        """A batch of stacks; randomly shifted ones (``Batch.shifted``) when the buffer has a ``shift``."""
        idx = rng.integers(0, self.size, size=batch_size)
        ret, disc, _, h = nstep_targets(idx, self.reward, self.terminated, self.steps_left, self.nstep, self.gamma)
        start, off = self.ep_start[idx], self.offset[idx]
        s = self.shift
        dy, dx, ndy, ndx = rng.integers(0, 2 * s + 1, size=(4, batch_size)) if s else np.zeros((4, batch_size), np.int64)
        obs = self._stack(start, off, dy, dx)
        next_obs = self._stack(start, off + h, ndy, ndx)
        t = lambda x: torch.as_tensor(x, device=device)  # noqa: E731
        return Batch(obs=t(obs), action=t(self.action[idx]), reward=t(ret), discount=t(disc), next_obs=t(next_obs),
                     shifted=bool(s))

    def _episode_starts(self) -> np.ndarray:
        """Positions of the stored transitions that begin a complete episode (its first one not overwritten)."""
        starts = np.flatnonzero(self.offset[: self.size] == 0)
        # an episode is complete if its last transition still follows its first (not overwritten by a wrap)
        last = (starts + self.steps_left[starts] - 1) % self.capacity
        ok = (self.offset[last] == self.steps_left[starts] - 1) & (self.ep_start[last] == self.ep_start[starts])
        return starts[ok]

    def recent_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Every stored transition's next observation as a stack of its two newest frames (N, 2c, H, W), unshifted,
        and the action that led to it (N, ...): (o_{t+1}, a_t) pairs, for a model of what an action moves."""
        n, s = self.size, self.shift
        start, off = self.ep_start[:n], self.offset[:n]
        frames = [self._crops[(start + off + j) % self.frame_cap, s, s] for j in (0, 1)]
        return np.concatenate(frames, axis=1), self.action[:n].copy()

    def relabel(self, reward_fn: Any) -> int:
        """Score each complete stored episode again: ``reward[episode] = reward_fn(next_obs stacks (T, kc, H, W))``.
        Returns the number of episodes relabelled."""
        s = self.shift
        starts = self._episode_starts()
        for i in starts:
            T = int(self.steps_left[i])
            idx = (i + np.arange(T)) % self.capacity
            off = np.arange(1, T + 1)
            next_obs = self._stack(np.full(T, self.ep_start[i]), off, np.full(T, s), np.full(T, s))
            r = np.asarray(reward_fn(next_obs), np.float32)
            if r.shape != (T,) or not np.isfinite(r).all():
                raise ValueError(f"relabel: the reward function returned {r.shape} rewards for an episode of {T} "
                                 "steps, or a non-finite one")
            self.reward[idx] = r
        return len(starts)

    def state_dict(self) -> dict[str, Any]:
        """The used part of the buffer only: a checkpoint early in a run is small.

        The frames go out as a tensor view (``torch.save`` writes its bytes,
        with no pickled copy): a full 150000-transition ring is 4.8 GB, and a
        copy plus a pickle of it ran a 24 GB machine out of memory.
        """
        n, used = self.size, min(self.frames_written, self.frame_cap)
        keys = ("action", "reward", "terminated", "steps_left", "frame_idx", "ep_start", "offset")
        return {**{k: getattr(self, k)[:n].copy() for k in keys}, "frames": torch.from_numpy(self.frames[:used]),
                "size": n, "pos": self.pos, "fpos": self.fpos, "frames_written": self.frames_written}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a checkpointed buffer, into one of the same or a larger capacity (see ``ReplayBuffer``)."""
        n, pos, fpos, used = int(state["size"]), int(state["pos"]), int(state["fpos"]), len(state["frames"])
        check_growth(n, pos, self.capacity, "transitions")
        check_growth(used, fpos, self.frame_cap, "frames")
        frames = np.asarray(state["frames"])
        c, h, w = self.frame_shape
        if frames.shape[1:] == (c, h, w) and self.shift:  # a checkpoint of a buffer without padding
            for i in range(0, used, 4096):  # in chunks: a padded copy of the whole ring may not fit in memory
                self._store(np.arange(i, min(i + 4096, used)), frames[i:i + 4096])
        elif frames.shape[1:] == self.frames.shape[1:]:
            self.frames[:used] = frames
        else:
            raise ValueError(f"checkpointed frames are shaped {frames.shape[1:]}; this buffer stores "
                             f"{self.frames.shape[1:]} (frames {self.frame_shape}, shift {self.shift})")
        for k in ("action", "reward", "terminated", "steps_left", "frame_idx", "ep_start", "offset"):
            v = np.asarray(state[k])
            getattr(self, k)[: len(v)] = v
        self.size, self.pos = n, pos if n == self.capacity else n
        self.fpos = fpos if used == self.frame_cap else used
        self.frames_written = int(state.get("frames_written", used))
