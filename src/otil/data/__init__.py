"""Data: the replay buffer (and, next, demonstration sets)."""

from otil.data.replay import Batch, ReplayBuffer

__all__ = ["Batch", "ReplayBuffer"]
