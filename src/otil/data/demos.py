"""Demonstration sets: a lossless, self-describing file format, validated on load.

A demo set is one ``.npz`` file (NumPy's zip of arrays, zlib-compressed,
lossless: pixels stay uint8, never JPEG). For demo i it holds:

- ``states_i``  (T_i + 1, d) float32: o_0 .. o_T, first and last kept
  (absent for pixel-only environments: Atari)
- ``pixels_i``  (T_i + 1, C, H, W) uint8: single frames, when recorded
  (C = 3 RGB for DMC, 1 grey for Atari)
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

import hashlib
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


def file_sha256(path: str) -> str:
    """sha256 of a file's bytes: what identifies a demo set in run configs and sweep cell ids."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class DemoSet:
    """Loaded demonstrations of one observation kind (what [`otil.rewards.make_rewarder`][otil.rewards.make_rewarder] takes)."""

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


def check_new_demo_file(path: str, overwrite: bool, *, flag: str = "--overwrite", out_flag: str = "--out") -> None:
    """Refuse to replace an existing demo set (a user's file) unless ``overwrite``; commands check before any work.

    ``flag`` / ``out_flag``: the command's own flags, named in the message.
    """
    if os.path.exists(path) and not overwrite:
        raise DemoError(f"{path} already exists; pass {flag} to replace it, or give another {out_flag}")


def save_demos(
    path: str,
    *,
    env_id: str,
    states: list[np.ndarray] | None,
    actions: list[np.ndarray],
    rewards: list[np.ndarray],
    pixels: list[np.ndarray] | None = None,
    action_space: dict[str, Any] | None = None,
    made_by: dict[str, Any] | None = None,
    action_repeat: int | None = None,
    random_return: float | None = None,
) -> None:
    """Write a demo set (see the module doc); validates before writing.

    ``states`` may be None for pixel-only environments (Atari), whose frames are grey (1, H, W).
    ``random_return``: a uniformly random policy's mean return, for normalised scores (meta ``random_return``).
    """
    if states is None and pixels is None:
        raise DemoError("a demo set needs states, pixels or both")
    n = len(rewards)
    if n == 0:
        raise DemoError("no demonstrations to save")
    if len(actions) != n or (states is not None and len(states) != n) or (pixels is not None and len(pixels) != n):
        raise DemoError("states, actions, rewards (and pixels) must hold the same number of demos")
    arrays: dict[str, np.ndarray] = {}
    for i in range(n):
        s = None if states is None else np.asarray(states[i], np.float32)
        a, r = np.asarray(actions[i]), np.asarray(rewards[i], np.float32)
        _check_demo(i, s, a, r, None if pixels is None else np.asarray(pixels[i]))
        arrays[f"actions_{i}"], arrays[f"rewards_{i}"] = a, r
        if s is not None:
            arrays[f"states_{i}"] = s
        if pixels is not None:
            arrays[f"pixels_{i}"] = np.asarray(pixels[i], np.uint8)
    kinds = (["states"] if states is not None else []) + (["pixels"] if pixels is not None else [])
    meta = {
        "format": "otil-demos",
        "format_version": FORMAT_VERSION,
        "env_id": env_id,
        "kinds": kinds,
        "shapes": {k: list(arrays[f"{k}_0"].shape[1:]) for k in kinds},
        "action_space": action_space or {"shape": list(np.asarray(actions[0]).shape[1:]), "dtype": str(np.asarray(actions[0]).dtype)},
        "action_repeat": action_repeat,
        "num_demos": n,
        "lengths": [int(len(r)) for r in rewards],
        "returns": [float(np.sum(r)) for r in rewards],
        **({} if random_return is None else {"random_return": float(random_return)}),
        "made_by": {"otil_version": __version__, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    **(made_by or {})},
    }
    arrays["meta"] = np.array(json.dumps(meta))
    tmp = f"{path}.tmp-{os.getpid()}.npz"
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _check_demo(i: int, s: np.ndarray | None, a: np.ndarray, r: np.ndarray, p: np.ndarray | None) -> None:
    T = len(r)
    if T == 0:
        raise DemoError(f"demo {i} is empty (0 steps)")
    if s is not None and (s.ndim != 2 or len(s) != T + 1):
        raise DemoError(f"demo {i}: states must have shape (T + 1, d) = ({T + 1}, d) for {T} rewards, got {s.shape}")
    if len(a) != T:
        raise DemoError(f"demo {i}: {len(a)} actions for {T} rewards")
    for name, x in (("states", s), ("actions", a), ("rewards", r)):
        if x is not None and np.issubdtype(x.dtype, np.complexfloating):
            raise DemoError(f"demo {i}: {name} must be real-valued, got dtype {x.dtype}")
        if x is not None and np.issubdtype(x.dtype, np.floating) and not np.isfinite(x).all():
            raise DemoError(f"demo {i}: {name} contain NaN or inf")
    if p is not None:
        if p.dtype != np.uint8 or p.ndim != 4 or len(p) != T + 1 or p.shape[1] not in (1, 3):
            raise DemoError(f"demo {i}: pixels must be uint8 (T + 1, C, H, W) = ({T + 1}, 3 or 1, H, W), got {p.dtype} {p.shape}")


def _stack(frames: np.ndarray, stack: int) -> np.ndarray:
    """(T, C, H, W) frames -> (T, C * stack, H, W), the first frame repeated (as the environments serve them)."""
    padded = np.concatenate([np.repeat(frames[:1], stack - 1, axis=0), frames], axis=0)
    return np.concatenate([padded[k : k + len(frames)] for k in range(stack)], axis=1)


#: meta entries every demo set has, with their type
_META_KEYS: dict[str, type | tuple[type, ...]] = {"format": str, "env_id": str, "kinds": list, "shapes": dict,
                                                   "num_demos": int, "lengths": list}


def _read_meta(data: Any, path: str) -> dict[str, Any]:
    """The demo set's JSON meta, checked for the entries the loader relies on."""
    try:
        meta = json.loads(str(data["meta"]))
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise DemoError(f"{path}: its meta entry is not JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise DemoError(f"{path}: meta must be a JSON object, got {type(meta).__name__}")
    if meta.get("format") != "otil-demos":
        return meta  # reported by the caller with the format it names
    bad = [k for k, t in _META_KEYS.items() if not isinstance(meta.get(k), t) or isinstance(meta.get(k), bool)]
    if bad:
        raise DemoError(f"{path}: meta is missing or has the wrong type for {', '.join(bad)}")
    n = meta["num_demos"]
    if n < 1 or len(meta["lengths"]) != n:
        raise DemoError(f"{path}: meta says num_demos={n} with {len(meta['lengths'])} lengths; a demo set holds "
                        "at least one demo, one length each")
    unknown = [k for k in meta["kinds"] if k not in KINDS]
    if not meta["kinds"] or unknown or any(k not in meta["shapes"] for k in meta["kinds"]):
        raise DemoError(f"{path}: meta kinds {meta['kinds']} must be among {', '.join(KINDS)}, each with a shape")
    version = meta.get("format_version", 0)
    if isinstance(version, bool) or not isinstance(version, int):
        raise DemoError(f"{path}: meta format_version must be an integer, got {version!r}")
    repeat = meta.get("action_repeat")
    if repeat is not None and (isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1):
        raise DemoError(f"{path}: meta action_repeat must be an integer >= 1 (the repeat the demos were recorded "
                        f"at), got {repeat!r}")
    return meta


def load_demos(path: str, obs: str = "states", *, env_id: str | None = None, frame_stack: int | None = None,
               stride: int = 1, action_repeat: int | None = None) -> DemoSet:
    """Load and validate a demo set; ``env_id``, when given, must match the file's.

    ``frame_stack``: frames per pixel observation (None: 4 for Atari, 3 for DMC, as the environments serve them).

    ``stride`` keeps every stride-th observation (o_0, o_s, o_2s, ...): the demo
    as an agent with ``stride`` times the recorded action repeat would observe
    it (pixel stacks are rebuilt from the kept frames). Rewards are summed over
    each stride; actions keep the first of each stride (observation-only
    imitation does not use them). ``action_repeat``: the run's; the stride is
    then action_repeat / the demos' recorded repeat, which must divide it.
    """
    if obs not in KINDS:
        raise DemoError(f"obs must be one of {', '.join(KINDS)}, got {obs!r}")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise DemoError(f"stride must be an integer >= 1, got {stride!r}")
    if not os.path.exists(path):
        raise DemoError(f"demonstration file not found: {path} (make one with 'otil demos')")
    try:
        data = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise DemoError(f"{path} is not a demonstration set (.npz): {exc or 'empty file'}") from exc
    if not hasattr(data, "files"):  # a plain .npy array under another name
        raise DemoError(f"{path} holds a single array, not a demonstration set (.npz with a meta entry); "
                        "make one with 'otil demos' or otil.data.save_demos")
    files = set(data.files)
    if "meta" not in files:
        raise DemoError(f"{path} has no 'meta' entry: not an otil demonstration set")
    meta = _read_meta(data, path)
    if meta.get("format") != "otil-demos" or meta.get("format_version", 0) > FORMAT_VERSION:
        raise DemoError(f"{path}: unsupported format {meta.get('format')!r} version {meta.get('format_version')!r} "
                        f"(this otil reads otil-demos up to version {FORMAT_VERSION})")
    if env_id is not None and meta["env_id"] != env_id:
        raise DemoError(f"{path} holds demos of {meta['env_id']}, but the run is on {env_id}; "
                        f"make demos for {env_id} with 'otil expert' and 'otil demos'")
    if obs not in meta["kinds"]:
        raise DemoError(f"{path} has no {obs} (it recorded {', '.join(meta['kinds'])}); "
                        f"remake it with 'otil demos{' --pixels' if obs == 'pixels' else ''}'")
    if action_repeat is not None:
        recorded = int(meta.get("action_repeat") or {"dmc": 2, "atari": 4}.get(str(meta["env_id"]).split(":")[0], 1))
        if action_repeat % recorded:
            raise DemoError(f"{path} was recorded at action repeat {recorded}; the run's action repeat "
                            f"({action_repeat}) must be a multiple of it")
        stride = action_repeat // recorded
    n = int(meta["num_demos"])
    if frame_stack is None:
        frame_stack = 4 if str(meta["env_id"]).startswith("atari:") else 3
    observations, actions, rewards = [], [], []
    for i in range(n):
        missing = [k for k in (f"actions_{i}", f"rewards_{i}", f"{obs}_{i}") if k not in files]
        if missing:
            raise DemoError(f"{path}: demo {i} is missing {', '.join(missing)}")
        try:
            s = data[f"states_{i}"] if "states" in meta["kinds"] else None
            a, r = data[f"actions_{i}"], data[f"rewards_{i}"]
            p = data[f"pixels_{i}"] if obs == "pixels" else None
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
            raise DemoError(f"{path}: demo {i} cannot be read ({exc}); the file is damaged") from exc
        _check_demo(i, s, a, r, p)
        if s is not None and list(s.shape[1:]) != meta["shapes"]["states"]:
            raise DemoError(f"demo {i}: states have per-step shape {list(s.shape[1:])}, meta says {meta['shapes']['states']}")
        if len(r) != meta["lengths"][i]:
            raise DemoError(f"demo {i}: {len(r)} steps, meta says {meta['lengths'][i]}")
        if p is not None and list(p.shape[1:]) != meta["shapes"]["pixels"]:
            raise DemoError(f"demo {i}: pixels have per-step shape {list(p.shape[1:])}, meta says {meta['shapes']['pixels']}")
        if stride > 1:
            keep = np.arange(0, len(r) + 1, stride)
            s, p, a = (None if s is None else s[keep]), (None if p is None else p[keep]), a[keep[:-1]]
            r = np.add.reduceat(r, keep[:-1]).astype(np.float32)
        observations.append(s if p is None else _stack(p, frame_stack))
        actions.append(a)
        rewards.append(r)
    return DemoSet(observations=observations, actions=actions, rewards=rewards, meta=meta, obs=obs)
