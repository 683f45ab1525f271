"""Demonstration sets: a lossless, self-describing file format, validated on load.

A demo set is one ``.npz`` file (NumPy's zip of arrays, zlib-compressed,
lossless: pixels stay uint8, never JPEG). For demo i it holds:

- ``states_i``  (T_i + 1, d) float32: o_0 .. o_T, first and last kept
- ``pixels_i``  (T_i + 1, 3, H, W) uint8: single frames, when recorded
- ``actions_i`` (T_i, k): a_0 .. a_{T-1}
- ``rewards_i`` (T_i,) float32: the true rewards

and ``meta``, a JSON document: format version, environment id, observation
kinds and their shapes, the action space, per-demo length and return, and
how the set was made (command, source run, seed, otil version, date).

``load_demos(path, obs="states" | "pixels")`` checks all of it and names what
is wrong. For pixels it returns frame stacks shaped as the environment
serves them ((T + 1, 3 * stack, H, W), the first frame repeated at the start).
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

import numpy as np

from otil import __version__

FORMAT_VERSION = 1
KINDS = ("states", "pixels")


class DemoError(ValueError):
    """A demonstration file or set that cannot be used; the message says what is wrong."""


@dataclass(frozen=True)
class DemoSet:
    """Loaded demonstrations of one observation kind (what :func:`otil.rewards.make_rewarder` takes)."""

    observations: list[np.ndarray]
    """per demo, (T_i + 1, d) states or (T_i + 1, 3 * stack, H, W) pixel stacks"""
    actions: list[np.ndarray]
    rewards: list[np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    obs: str = "states"

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def returns(self) -> np.ndarray:
        return np.array([float(r.sum()) for r in self.rewards])


def save_demos(
    path: str,
    *,
    env_id: str,
    states: list[np.ndarray],
    actions: list[np.ndarray],
    rewards: list[np.ndarray],
    pixels: list[np.ndarray] | None = None,
    action_space: dict[str, Any] | None = None,
    made_by: dict[str, Any] | None = None,
) -> None:
    """Write a demo set (see the module doc); validates before writing."""
    n = len(states)
    if n == 0:
        raise DemoError("no demonstrations to save")
    if not (len(actions) == len(rewards) == n) or (pixels is not None and len(pixels) != n):
        raise DemoError("states, actions, rewards (and pixels) must hold the same number of demos")
    arrays: dict[str, np.ndarray] = {}
    for i in range(n):
        s = np.asarray(states[i], np.float32)
        a, r = np.asarray(actions[i]), np.asarray(rewards[i], np.float32)
        _check_demo(i, s, a, r, None if pixels is None else np.asarray(pixels[i]))
        arrays[f"states_{i}"], arrays[f"actions_{i}"], arrays[f"rewards_{i}"] = s, a, r
        if pixels is not None:
            arrays[f"pixels_{i}"] = np.asarray(pixels[i], np.uint8)
    kinds = ["states"] + (["pixels"] if pixels is not None else [])
    meta = {
        "format": "otil-demos",
        "format_version": FORMAT_VERSION,
        "env_id": env_id,
        "kinds": kinds,
        "shapes": {"states": list(arrays["states_0"].shape[1:]),
                   **({"pixels": list(arrays["pixels_0"].shape[1:])} if pixels is not None else {})},
        "action_space": action_space or {"shape": list(np.asarray(actions[0]).shape[1:]), "dtype": str(np.asarray(actions[0]).dtype)},
        "num_demos": n,
        "lengths": [int(len(r)) for r in rewards],
        "returns": [float(np.sum(r)) for r in rewards],
        "made_by": {"otil_version": __version__, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    **(made_by or {})},
    }
    arrays["meta"] = np.array(json.dumps(meta))
    tmp = f"{path}.tmp-{os.getpid()}.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _check_demo(i: int, s: np.ndarray, a: np.ndarray, r: np.ndarray, p: np.ndarray | None) -> None:
    T = len(r)
    if T == 0:
        raise DemoError(f"demo {i} is empty (0 steps)")
    if s.ndim != 2 or len(s) != T + 1:
        raise DemoError(f"demo {i}: states must have shape (T + 1, d) = ({T + 1}, d) for {T} rewards, got {s.shape}")
    if len(a) != T:
        raise DemoError(f"demo {i}: {len(a)} actions for {T} rewards")
    for name, x in (("states", s), ("actions", a), ("rewards", r)):
        if np.issubdtype(x.dtype, np.floating) and not np.isfinite(x).all():
            raise DemoError(f"demo {i}: {name} contain NaN or inf")
    if p is not None:
        if p.dtype != np.uint8 or p.ndim != 4 or len(p) != T + 1 or p.shape[1] != 3:
            raise DemoError(f"demo {i}: pixels must be uint8 (T + 1, 3, H, W) = ({T + 1}, 3, H, W), got {p.dtype} {p.shape}")


def _stack(frames: np.ndarray, stack: int) -> np.ndarray:
    """(T, 3, H, W) frames -> (T, 3 * stack, H, W), the first frame repeated (as DMCEnv serves them)."""
    padded = np.concatenate([np.repeat(frames[:1], stack - 1, axis=0), frames], axis=0)
    return np.concatenate([padded[k : k + len(frames)] for k in range(stack)], axis=1)


def load_demos(path: str, obs: str = "states", *, env_id: str | None = None, frame_stack: int = 3) -> DemoSet:
    """Load and validate a demo set; ``env_id``, when given, must match the file's."""
    if obs not in KINDS:
        raise DemoError(f"obs must be one of {', '.join(KINDS)}, got {obs!r}")
    if not os.path.exists(path):
        raise DemoError(f"demonstration file not found: {path} (make one with 'otil demos')")
    try:
        data = np.load(path, allow_pickle=False)
        files = set(data.files)
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise DemoError(f"{path} is not a demonstration set (.npz): {exc}") from exc
    if "meta" not in files:
        raise DemoError(f"{path} has no 'meta' entry: not an otil demonstration set")
    meta = json.loads(str(data["meta"]))
    if meta.get("format") != "otil-demos" or meta.get("format_version", 0) > FORMAT_VERSION:
        raise DemoError(f"{path}: unsupported format {meta.get('format')!r} version {meta.get('format_version')!r} "
                        f"(this otil reads otil-demos up to version {FORMAT_VERSION})")
    if env_id is not None and meta["env_id"] != env_id:
        raise DemoError(f"{path} holds demos of {meta['env_id']}, but the run is on {env_id}")
    if obs not in meta["kinds"]:
        raise DemoError(f"{path} has no {obs} (it recorded {', '.join(meta['kinds'])}); "
                        f"remake it with 'otil demos{' --pixels' if obs == 'pixels' else ''}'")
    n = int(meta["num_demos"])
    observations, actions, rewards = [], [], []
    for i in range(n):
        missing = [k for k in (f"states_{i}", f"actions_{i}", f"rewards_{i}") + ((f"pixels_{i}",) if obs == "pixels" else ())
                   if k not in files]
        if missing:
            raise DemoError(f"{path}: demo {i} is missing {', '.join(missing)}")
        s, a, r = data[f"states_{i}"], data[f"actions_{i}"], data[f"rewards_{i}"]
        p = data[f"pixels_{i}"] if obs == "pixels" else None
        _check_demo(i, s, a, r, p)
        if list(s.shape[1:]) != meta["shapes"]["states"]:
            raise DemoError(f"demo {i}: states have per-step shape {list(s.shape[1:])}, meta says {meta['shapes']['states']}")
        if len(r) != meta["lengths"][i]:
            raise DemoError(f"demo {i}: {len(r)} steps, meta says {meta['lengths'][i]}")
        observations.append(s if p is None else _stack(p, frame_stack))
        actions.append(a)
        rewards.append(r)
    return DemoSet(observations=observations, actions=actions, rewards=rewards, meta=meta, obs=obs)
