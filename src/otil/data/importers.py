"""Demonstrations from other formats into otil's ([`otil.data.save_demos`][otil.data.save_demos]).

- `import_rot`: ROT's released ``expert_demos.pkl`` (Haldar et al. 2022),
  a pickled list ``[pixels (N, T, C, H, W), states (N, T, d), actions (N, T, a),
  rewards (N, T)]``. ROT does not store the final observation: an otil demo
  has T + 1 observations for T steps, so each imported demo keeps ROT's T
  observations as T - 1 steps, and the last action and reward are dropped
  (their return is in the meta as ``source_returns``). ROT's pixels are frame
  stacks (C = 3 x stack for DMC, newest frame last); otil stores single
  frames and restacks on load, so the newest frame of each stack is kept.

- `export_minari` / `import_minari`: the Farama Minari dataset
  format (``pip install 'otil[minari]'``). One otil demo is one Minari
  episode: observations o_0..o_T, actions, rewards, no termination, truncated
  at its last step. States are a ``Box`` observation; with pixels the
  observation is a ``Dict`` of ``state`` and ``pixels`` (uint8, C x H x W).
  Pixels are written lossless (Minari's ``jpeg_encoding=False``; its default
  JPEG-encodes image observations). The otil environment id and demo meta
  travel in the dataset's description and come back on import.

- `import_imitation`: ``imitation``'s ``Trajectory`` lists (in memory,
  pickled, or saved with ``imitation.data.serialize`` when that package is
  installed; it pins gymnasium 0.29, so usually in another environment).

Every importer validates what it reads and names what is wrong, then writes
through ``save_demos``, which validates again. Pickles are read with
`otil.data.safe_pickle`, which refuses anything but plain data.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from otil.data import safe_pickle
from otil.data.demos import DemoError, load_demos, save_demos


def _array(x: Any, name: str, ndim: int, path: str) -> np.ndarray:
    try:
        a = np.asarray(x)
    except Exception as exc:  # noqa: BLE001 - ragged lists and the like
        raise DemoError(f"{path}: {name} is not an array ({exc})") from exc
    if a.ndim != ndim:
        raise DemoError(f"{path}: {name} must have {ndim} dimensions, got shape {a.shape}")
    return a


def import_rot(path: str, *, env_id: str, out: str, frame_channels: int | None = None,
               action_repeat: int | None = None) -> dict[str, Any]:
    """Convert ROT's ``expert_demos.pkl`` at ``path`` for environment ``env_id`` into the otil demo set ``out``.

    ``frame_channels``: channels of one frame in ROT's pixel stacks (default 3 for DMC, 1 for Atari).
    The pickle is read with `otil.data.safe_pickle` (plain data only; anything else is refused).
    Returns what was written and what was dropped.
    """
    if ":" not in env_id:
        raise DemoError(f"env_id must look like dmc:cartpole_swingup or atari:Pong, got {env_id!r}")
    try:
        with open(path, "rb") as f:
            data = safe_pickle.load_restricted(f)
    except (FileNotFoundError, safe_pickle.UnsafePickleError):
        raise
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise DemoError(f"{path} is not a readable pickle: {exc}") from exc
    if not isinstance(data, (list, tuple)) or len(data) != 4:
        raise DemoError(f"{path}: ROT demos are a list [pixels, states, actions, rewards]; got "
                        f"{type(data).__name__}{f' of length {len(data)}' if isinstance(data, (list, tuple)) else ''}")
    pixels = None if data[0] is None else _array(data[0], "pixels", 5, path)
    states = None if data[1] is None else _array(data[1], "states", 3, path)
    actions = _array(data[2], "actions", 3, path)
    rewards = _array(data[3], "rewards", 2, path)
    if pixels is None and states is None:
        raise DemoError(f"{path}: neither pixels nor states")
    n, T = rewards.shape
    for name, a in (("pixels", pixels), ("states", states), ("actions", actions)):
        if a is not None and a.shape[:2] != (n, T):
            raise DemoError(f"{path}: {name} has {a.shape[:2]} (demos, steps), rewards {(n, T)}")
    if T < 2:
        raise DemoError(f"{path}: demos of {T} step(s); at least 2 are needed (the final observation is missing)")
    frames = None
    if pixels is not None:
        if pixels.dtype != np.uint8:
            raise DemoError(f"{path}: pixels must be uint8 images, got {pixels.dtype}")
        c = frame_channels or (1 if env_id.startswith("atari:") else 3)
        if pixels.shape[2] % c:
            raise DemoError(f"{path}: {pixels.shape[2]} pixel channels is not a stack of {c}-channel frames")
        frames = [pixels[i, :, -c:] for i in range(n)]  # newest frame of each stack
    save_demos(out, env_id=env_id, states=None if states is None else [s.astype(np.float32) for s in states],
               actions=[a[: T - 1] for a in actions], rewards=[r[: T - 1].astype(np.float32) for r in rewards],
               pixels=frames, action_repeat=action_repeat,
               made_by={"imported_from": "ROT expert_demos.pkl", "source": path,
                        "source_returns": [float(r.sum()) for r in rewards],
                        "dropped": "ROT stores no final observation: the last action and reward of each demo"})
    return {"path": out, "num_demos": n, "steps": T - 1, "kinds": [k for k, a in (("states", states),
                                                                                   ("pixels", frames)) if a is not None],
            "dropped": "the last action and reward of each demo (no final observation in ROT's format)"}


_MINARI_TAG = "otil-demos:"


def _minari() -> Any:
    try:
        import minari
    except ImportError as exc:
        raise DemoError("Minari is not installed: pip install 'otil[minari]' (minari and h5py)") from exc
    return minari


def export_minari(path: str, *, dataset_id: str, data_format: str = "hdf5") -> dict[str, Any]:
    """Write the otil demo set at ``path`` as the local Minari dataset ``dataset_id`` (e.g. "otil/cartpole/expert-v0").

    Stored under Minari's dataset root (``MINARI_DATASETS_PATH``, default ``~/.minari/datasets``).
    """
    minari = _minari()
    from gymnasium import spaces
    from minari.data_collector import EpisodeBuffer

    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["meta"]))
        # the stored single frames (T + 1, C, H, W), as written: load_demos would restack them
        frames = [f[f"pixels_{i}"] for i in range(meta["num_demos"])] if "pixels" in meta["kinds"] else None
    kinds = meta["kinds"]
    first = load_demos(path, obs=kinds[0])  # actions and rewards (and the states, when there are any)
    state_space = (spaces.Box(-np.inf, np.inf, tuple(meta["shapes"]["states"]), np.float32)
                   if "states" in kinds else None)
    pixel_space = spaces.Box(0, 255, tuple(meta["shapes"]["pixels"]), np.uint8) if "pixels" in kinds else None
    if state_space is not None and pixel_space is not None:
        obs_space: Any = spaces.Dict({"state": state_space, "pixels": pixel_space})
    else:
        obs_space = state_space or pixel_space
    a = meta.get("action_space") or {}
    act_space = (spaces.Discrete(int(a["n"])) if a.get("kind") == "discrete" else
                 spaces.Box(float(a.get("low", -np.inf)), float(a.get("high", np.inf)),
                            tuple(a.get("shape", first.actions[0].shape[1:])), np.float32))
    buffers = []
    for i in range(len(first)):
        T = len(first.rewards[i])
        states = first.observations[i].astype(np.float32) if "states" in kinds else None
        obs: Any = ({"state": states, "pixels": frames[i]} if isinstance(obs_space, spaces.Dict)
                    else states if states is not None else frames[i])
        actions = first.actions[i] if a.get("kind") == "discrete" else first.actions[i].astype(np.float32)
        buffers.append(EpisodeBuffer(id=i, observations=obs, actions=actions, rewards=list(first.rewards[i]),
                                     terminations=[False] * T, truncations=[False] * (T - 1) + [True]))
    import warnings

    with warnings.catch_warnings():  # Minari asks for author, code permalink, eval env: none of them apply here
        warnings.simplefilter("ignore", UserWarning)
        minari.create_dataset_from_buffers(
            dataset_id, buffers, observation_space=obs_space, action_space=act_space, algorithm_name="otil demos",
            description=_MINARI_TAG + json.dumps({"env_id": meta["env_id"], "action_repeat": meta.get("action_repeat"),
                                                  "made_by": meta.get("made_by")}),
            data_format=data_format, jpeg_encoding=False)
    return {"dataset_id": dataset_id, "num_demos": len(buffers), "kinds": kinds, "lossless": True}


def import_minari(dataset_id: str, *, out: str, env_id: str | None = None) -> dict[str, Any]:
    """Convert the local Minari dataset ``dataset_id`` into the otil demo set ``out``.

    ``env_id`` (otil's, e.g. dmc:cartpole_swingup) is taken, when not given, from a dataset otil
    exported, or from the dataset's gymnasium ``env_spec`` (``Pendulum-v1`` -> ``gym:Pendulum-v1``).
    Observations must be a ``Box`` (states, or uint8 images C x H x W) or a ``Dict`` with ``state``
    and/or ``pixels``. A dataset that is not local: the error gives the ``minari download`` command.
    """
    minari = _minari()
    from gymnasium import spaces

    try:
        ds = minari.load_dataset(dataset_id)
    except Exception as exc:  # noqa: BLE001 - minari raises several kinds for a missing dataset
        local = ", ".join(sorted(minari.list_local_datasets())) or "none"
        raise DemoError(f"no local Minari dataset {dataset_id!r} ({exc}); local datasets: {local}. A dataset of "
                        f"Minari's remote: minari download {dataset_id} (minari list remote lists them), then "
                        "import again") from exc
    desc = ds.storage.metadata.get("description") or ""
    extra = json.loads(desc[len(_MINARI_TAG):]) if desc.startswith(_MINARI_TAG) else {}
    spec = getattr(ds, "env_spec", None)
    env_id = env_id or extra.get("env_id") or (f"gym:{spec.id}" if getattr(spec, "id", None) else None)
    if not env_id:
        raise DemoError(f"{dataset_id} was not made by otil and names no gymnasium environment (env_spec): give "
                        "the otil environment id (env_id=..., --env)")
    space = ds.observation_space

    def split(o: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
        if isinstance(space, spaces.Dict):
            if not {"state", "pixels"} & set(space.spaces):
                raise DemoError(f"{dataset_id}: Dict observations need a 'state' or 'pixels' key, got {list(space.spaces)}")
            return (np.asarray(o["state"], np.float32) if "state" in o else None,
                    np.asarray(o["pixels"]) if "pixels" in o else None)
        if isinstance(space, spaces.Box):
            arr = np.asarray(o)
            return (None, arr) if space.dtype == np.uint8 and arr.ndim == 4 else (arr.astype(np.float32), None)
        raise DemoError(f"{dataset_id}: unsupported observation space {space}; otil takes Box or Dict(state, pixels)")

    states, frames, actions, rewards = [], [], [], []
    for ep in ds.iterate_episodes():
        s, p = split(ep.observations)
        states.append(s)
        frames.append(p)
        actions.append(np.asarray(ep.actions))
        rewards.append(np.asarray(ep.rewards, np.float32))
    if not rewards:
        raise DemoError(f"{dataset_id} has no episodes")
    save_demos(out, env_id=env_id, states=None if states[0] is None else states, actions=actions, rewards=rewards,
               pixels=None if frames[0] is None else frames, action_repeat=extra.get("action_repeat"),
               made_by={"imported_from": f"minari:{dataset_id}", **({"source": extra["made_by"]} if extra else {})})
    return {"path": out, "num_demos": len(rewards), "env_id": env_id}


def import_imitation(source: Any, *, env_id: str, out: str) -> dict[str, Any]:
    """Convert trajectories of the ``imitation`` library into the otil demo set ``out``.

    ``source``: a sequence of ``imitation.data.types.Trajectory`` (or ``TrajectoryWithRew``), or anything
    with the same fields (``obs`` (T + 1, ...), ``acts`` (T, ...), optionally ``rews`` (T,)); a path to a
    pickle of such a list (imitation's rollout ``.pkl`` files); or a directory saved by
    ``imitation.data.serialize.save``, which needs the imitation package. Trajectories without rewards get
    zero rewards (the returns in the meta are then 0; imitation from observations does not use them).
    Image observations (uint8, T + 1 x C x H x W) become pixels, vectors states.
    """
    import os

    if ":" not in env_id:
        raise DemoError(f"env_id must look like dmc:cartpole_swingup or gym:Pendulum-v1, got {env_id!r}")
    name = "trajectories"
    if isinstance(source, (str, os.PathLike)):
        name = str(source)
        if os.path.isdir(source):
            try:
                from imitation.data import serialize
            except ImportError as exc:
                raise DemoError(f"{source} is a saved imitation dataset; reading it needs the imitation package "
                                "(pip install imitation), or pickle the list of trajectories instead") from exc
            source = serialize.load(source)
        else:
            try:
                with open(source, "rb") as f:
                    source = safe_pickle.load_restricted(f)
            except (FileNotFoundError, safe_pickle.UnsafePickleError):
                raise
            except Exception as exc:  # noqa: BLE001
                raise DemoError(f"{name} is not a readable pickle of trajectories: {exc}") from exc
    trajs = list(source) if isinstance(source, (list, tuple)) or hasattr(source, "__iter__") else None
    if not trajs:
        raise DemoError(f"{name}: no trajectories")
    states, frames, actions, rewards = [], [], [], []
    for i, t in enumerate(trajs):
        if not (hasattr(t, "obs") and hasattr(t, "acts")):
            raise DemoError(f"{name}: item {i} is a {type(t).__name__}, not a trajectory with .obs and .acts")
        obs, acts = np.asarray(t.obs), np.asarray(t.acts)
        if len(obs) != len(acts) + 1:
            raise DemoError(f"{name}: trajectory {i} has {len(obs)} observations for {len(acts)} actions "
                            "(imitation's trajectories hold T + 1 observations)")
        rews = getattr(t, "rews", None)
        r = np.zeros(len(acts), np.float32) if rews is None else np.asarray(rews, np.float32)
        pixels = obs.dtype == np.uint8 and obs.ndim == 4
        (frames if pixels else states).append(obs if pixels else obs.reshape(len(obs), -1).astype(np.float32))
        actions.append(acts)
        rewards.append(r)
    if states and frames:
        raise DemoError(f"{name}: some trajectories have image observations and some vectors")
    save_demos(out, env_id=env_id, states=states or None, actions=actions, rewards=rewards, pixels=frames or None,
               made_by={"imported_from": "imitation trajectories", "source": name,
                        "rewards": "recorded" if getattr(trajs[0], "rews", None) is not None else "none (zeros)"})
    return {"path": out, "num_demos": len(trajs), "env_id": env_id}
