"""Offline imitation: label a dataset with any otil reward (`otil.offline.label`), then learn from it offline.

    otil label --dataset medium.hdf5 --demos data/demos/walker_walk.npz --preset otr --out medium_otr.hdf5
"""

from otil.offline.datasets import DatasetError, Episode
from otil.offline.label import label_dataset

__all__ = ["DatasetError", "Episode", "label_dataset"]
