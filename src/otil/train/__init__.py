"""Training: Algorithm 1's loop, and the runs the ``otil`` commands make, from Python.

    from otil.train import imitate, rl
    summary = imitate(env_id="dmc:cartpole_swingup", demos="data/demos/cartpole_swingup.npz", out="runs/otil")
    summary = rl(env_id="dmc:walker_walk", out="runs/walker", frames=300_000)      # the true reward
    group = imitate(..., seeds=[0, 1, 2], out="runs/otil3")                         # seeds in one process

Each returns the run's summary (``summary.json``: final evaluation return, frames, wall time and its
split, the normalised score when imitating); a group returns each seed's. ``resume_imitate`` /
``resume_rl`` continue a run from its directory. (`[`otil.train.imitate`][otil.train.imitate]` is the function; the module of
the same name is imported by its path: ``from otil.train.imitate import LoopRewarder``.)
"""

from otil.train.imitate import imitate, resume_imitate
from otil.train.loop import LoopConfig, evaluate, train
from otil.train.run import resume_rl, rl

__all__ = ["LoopConfig", "evaluate", "imitate", "resume_imitate", "resume_rl", "rl", "train"]
