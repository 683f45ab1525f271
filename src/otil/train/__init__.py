"""Algorithm 1: the training loop, evaluation and logs."""

from otil.train.loop import LoopConfig, evaluate, train

__all__ = ["LoopConfig", "evaluate", "train"]
