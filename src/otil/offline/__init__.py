"""Offline imitation: label a dataset with any otil reward (`otil.offline.label`), then learn from it offline
(`otil.offline.run`: IQL or TD3+BC on TorchRL's losses), on datasets made from otil's own runs
(`otil.offline.make`).

    otil dataset suite --env dmc:walker_walk --expert data/experts/walker_walk --out datasets/walker
    otil label --dataset datasets/walker/medium_replay.hdf5 --demos data/demos/walker_walk.npz \\
        --out datasets/walker/medium_replay_otr.hdf5
    otil offline --dataset datasets/walker/medium_replay_otr.hdf5 --out runs/walker_otr_iql
"""

from otil.offline.datasets import DatasetError, Episode, read_dataset
from otil.offline.label import label_dataset
from otil.offline.make import make_suite, mix_datasets, policy_dataset, replay_dataset
from otil.offline.run import offline

__all__ = ["DatasetError", "Episode", "label_dataset", "make_suite", "mix_datasets", "offline", "policy_dataset",
           "read_dataset", "replay_dataset"]
