"""Data: demonstration sets (format, load, validate) and the replay buffer."""

from otil.data.demos import DemoError, DemoSet, load_demos, save_demos
from otil.data.pixel_replay import PixelReplayBuffer
from otil.data.replay import Batch, ReplayBuffer

__all__ = ["Batch", "DemoError", "DemoSet", "PixelReplayBuffer", "ReplayBuffer", "load_demos", "save_demos"]
