"""Atomic checkpoints of a whole run, and what is needed to continue it exactly.

A checkpoint is one file, ``<run>/checkpoint.pt``, written to a temporary
file in the same directory, flushed to disk and renamed over the old one
(``os.replace`` is atomic on POSIX): a run killed at any moment, SIGKILL
included, leaves either the previous or the new checkpoint, never a torn one.
It holds the agent (networks and optimisers), the replay buffer, the
rewarder's state, every RNG (python, numpy, torch, agent, environments), the
counters, and how many rows each CSV log had, so that a resumed run first cuts
the logs back to the checkpoint and then continues the same frame sequence
with no gap and no duplicate row.
"""

from __future__ import annotations

import os
import random
from typing import Any

import numpy as np
import torch

CHECKPOINT = "checkpoint.pt"


def save_atomic(obj: Any, path: str) -> None:
    """torch.save to ``path`` atomically (temp file, fsync, rename, fsync dir)."""
    d = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(d, f".{os.path.basename(path)}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def load(path: str) -> dict[str, Any]:
    return torch.load(path, map_location="cpu", weights_only=False)


def global_rng_state() -> dict[str, Any]:
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def set_global_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


def env_rng_state(env: Any) -> Any:
    """The random state that decides the next episode's initial state."""
    inner = getattr(env, "_env", None)
    if inner is not None and hasattr(inner, "task"):  # dm_control
        return {"dmc": inner.task.random.get_state()}
    u = getattr(env, "unwrapped", env)
    if getattr(u, "_np_random", None) is not None:
        return {"gym": u.np_random.bit_generator.state}
    return None


def set_env_rng_state(env: Any, state: Any) -> None:
    if not state:
        return
    if "dmc" in state:
        env._env.task.random.set_state(state["dmc"])
    elif "gym" in state:
        env.unwrapped.np_random.bit_generator.state = state["gym"]


def truncate_csv(path: str, rows: int) -> None:
    """Keep the header and the first ``rows`` data rows (drop what came after a checkpoint)."""
    if not os.path.exists(path):
        return
    with open(path) as f:
        lines = f.readlines()
    with open(path, "w") as f:
        f.writelines(lines[: rows + 1])
