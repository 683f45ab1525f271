"""Offline datasets in and out: D4RL-style HDF5 files and local Minari datasets, as lists of episodes.

An `Episode` holds T transitions: ``observations`` (T + 1, d) (the last is the final next observation),
``actions`` (T, ...), ``rewards`` (T,), ``terminated`` (whether the last transition ended the episode
rather than a time limit), and ``infos`` (per-step arrays to keep, such as the true rewards beside a
relabelled ``rewards``).

- HDF5 in the D4RL layout (``observations``, ``actions``, ``rewards``, ``terminals``, ``timeouts``, and
  ``next_observations`` where the file has them): an episode ends at a terminal or a timeout; without
  ``next_observations`` the next observation of a step is the following row, and the last step of a
  file that ends mid-episode is dropped. Files are read with h5py, which never unpickles.
- Minari (a dataset id under ``MINARI_DATASETS_PATH``; nothing is downloaded): its episodes as they are.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class DatasetError(ValueError):
    """A dataset file or id that cannot be read as asked (missing fields, another environment, not local)."""


@dataclass
class Episode:
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: bool = False
    infos: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.rewards)


def is_hdf5(source: str) -> bool:
    return str(source).endswith((".hdf5", ".h5"))


def read_hdf5(path: str) -> tuple[list[Episode], dict[str, Any]]:
    """The episodes of a D4RL-style HDF5 file, and its attributes (``otil_label`` and the like)."""
    import h5py

    if not os.path.isfile(path):
        raise DatasetError(f"no dataset file at {path}")
    with h5py.File(path, "r") as f:
        missing = [k for k in ("observations", "actions", "rewards") if k not in f]
        if missing:
            raise DatasetError(f"{path} is not a D4RL-style dataset: no {', '.join(missing)} (it has "
                               f"{', '.join(sorted(f.keys())) or 'nothing'})")
        obs, act, rew = (np.asarray(f[k]) for k in ("observations", "actions", "rewards"))
        n = len(rew)
        term = np.asarray(f["terminals"], bool) if "terminals" in f else np.zeros(n, bool)
        tout = np.asarray(f["timeouts"], bool) if "timeouts" in f else np.zeros(n, bool)
        nxt = np.asarray(f["next_observations"]) if "next_observations" in f else None
        extra = {k: np.asarray(v) for k, v in f["infos"].items()} if "infos" in f else {}
        attrs = _plain_attrs(f)
    if not (len(obs) == len(act) == n == len(term) == len(tout)) or (nxt is not None and len(nxt) != n):
        raise DatasetError(f"{path}: observations, actions, rewards, terminals and timeouts differ in length")
    ends = np.flatnonzero(term | tout)
    episodes, start = [], 0
    for end in list(ends) + ([n - 1] if nxt is not None and (not len(ends) or ends[-1] != n - 1) else []):
        sl = slice(start, end + 1)
        if nxt is not None:
            o = np.concatenate([obs[sl], nxt[end:end + 1]])
            a, r = act[sl], rew[sl]
        else:  # the next observation is the following row: the episode's last step has none, unless one follows
            if end + 1 < n:
                o, a, r = obs[start:end + 2], act[sl], rew[sl]
            else:
                o, a, r = obs[sl], act[start:end], rew[start:end]
        infos = {k: v[start:start + len(r)] for k, v in extra.items() if len(v) == n}
        if len(r):
            episodes.append(Episode(observations=o, actions=a, rewards=r.astype(np.float32),
                                    terminated=bool(term[end]), infos=infos))
        start = end + 1
    if not episodes:
        raise DatasetError(f"{path} holds no complete episode")
    return episodes, attrs


def _plain_attrs(f: Any) -> dict[str, Any]:
    """An open HDF5 file's attributes as plain Python values (they go into JSON records)."""
    return {k: (v.decode() if isinstance(v, bytes) else v.item() if isinstance(v, np.generic) else v)
            for k, v in f.attrs.items()}


def read_hdf5_attrs(path: str) -> dict[str, Any]:
    """The attributes of an HDF5 dataset alone (``otil_label``, ``env_id``, ...), without reading its arrays."""
    import h5py

    if not os.path.isfile(path):
        raise DatasetError(f"no dataset file at {path}")
    with h5py.File(path, "r") as f:
        return _plain_attrs(f)


def write_hdf5(path: str, episodes: list[Episode], *, attrs: dict[str, Any]) -> None:
    """A D4RL-style file (with ``next_observations``; per-step infos as ``infos/NAME``)."""
    import h5py

    obs = np.concatenate([e.observations[:-1] for e in episodes])
    nxt = np.concatenate([e.observations[1:] for e in episodes])
    last = [np.arange(len(e)) == len(e) - 1 for e in episodes]  # each episode's final transition
    term = np.concatenate([m & e.terminated for m, e in zip(last, episodes)])
    tout = np.concatenate([m & (not e.terminated) for m, e in zip(last, episodes)])
    tmp = path + ".tmp"
    with h5py.File(tmp, "w") as f:
        f["observations"], f["next_observations"] = obs, nxt
        f["actions"] = np.concatenate([e.actions for e in episodes])
        f["rewards"] = np.concatenate([e.rewards for e in episodes]).astype(np.float32)
        f["terminals"], f["timeouts"] = term, tout
        for k in episodes[0].infos:
            f[f"infos/{k}"] = np.concatenate([e.infos[k] for e in episodes])
        for k, v in attrs.items():
            f.attrs[k] = v if isinstance(v, (int, float, str)) else json.dumps(v)
    os.replace(tmp, path)


def read_minari(dataset_id: str) -> tuple[list[Episode], Any]:
    """The episodes of the local Minari dataset ``dataset_id``, and the dataset (for its spaces and spec)."""
    try:
        import minari
    except ImportError as exc:
        raise DatasetError("Minari is not installed: pip install 'otil[minari]' (minari and h5py)") from exc
    try:
        ds = minari.load_dataset(dataset_id)
    except Exception as exc:  # noqa: BLE001 - minari raises several kinds for a missing dataset
        local = ", ".join(sorted(minari.list_local_datasets())) or "none"
        raise DatasetError(f"no local Minari dataset {dataset_id!r} ({exc}); local datasets: {local}") from exc
    episodes = []
    for ep in ds.iterate_episodes():
        if isinstance(ep.observations, dict):
            raise DatasetError(f"{dataset_id}: dict observations; otil labels flat state observations")
        infos = {k: np.asarray(v) for k, v in (ep.infos or {}).items()
                 if isinstance(v, np.ndarray) and len(v) == len(ep.rewards)}
        episodes.append(Episode(observations=np.asarray(ep.observations), actions=np.asarray(ep.actions),
                                rewards=np.asarray(ep.rewards, np.float32), terminated=bool(ep.terminations[-1]),
                                infos=infos))
    if not episodes:
        raise DatasetError(f"{dataset_id} has no episodes")
    return episodes, ds


def write_minari(dataset_id: str, episodes: list[Episode], *, like: Any, description: str) -> None:
    """A local Minari dataset with ``like``'s spaces and environment spec."""
    import warnings

    import minari
    from minari.data_collector import EpisodeBuffer

    buffers = [EpisodeBuffer(id=i, observations=e.observations, actions=e.actions, rewards=list(map(float, e.rewards)),
                             terminations=[False] * (len(e) - 1) + [e.terminated],
                             truncations=[False] * (len(e) - 1) + [not e.terminated],
                             infos={k: v for k, v in e.infos.items()} or None)
               for i, e in enumerate(episodes)]
    with warnings.catch_warnings():  # author, code permalink, eval env: asked for, not needed
        warnings.simplefilter("ignore", UserWarning)
        minari.create_dataset_from_buffers(dataset_id, buffers, env=getattr(like, "env_spec", None),
                                           observation_space=like.observation_space, action_space=like.action_space,
                                           algorithm_name="otil label", description=description, data_format="hdf5")


#: how the descriptions of the Minari datasets otil writes begin (then a JSON record)
DATASET_TAG, LABEL_TAG = "otil dataset: ", "otil label: "


def read_dataset(source: str) -> tuple[list[Episode], dict[str, Any]]:
    """Episodes of an .hdf5 file or a local Minari dataset, and what it says of itself: ``env_id`` and
    ``action_repeat`` where it records them (otil's datasets, and the copies `otil label` makes of them)."""
    if is_hdf5(source):
        episodes, attrs = read_hdf5(source)
        return episodes, hdf5_meta(attrs)
    episodes, ds = read_minari(source)
    return episodes, minari_meta(ds)


def hdf5_meta(attrs: dict[str, Any]) -> dict[str, Any]:
    return {k: attrs[k] for k in ("env_id", "action_repeat") if k in attrs}


def minari_meta(ds: Any) -> dict[str, Any]:
    """``env_id`` and ``action_repeat`` from the description otil wrote, or an otil id as the env spec's."""
    desc = str(ds.storage.metadata.get("description") or "")
    meta: dict[str, Any] = {}
    for tag in (DATASET_TAG, LABEL_TAG):
        if desc.startswith(tag):
            try:
                rec = json.loads(desc[len(tag):])
            except ValueError:
                break
            meta = rec if tag == DATASET_TAG else rec.get("dataset_meta") or {}
    spec_id = getattr(getattr(ds, "env_spec", None), "id", None) or ""
    if ":" in spec_id:  # an otil id (dmc:..., gym:...)
        meta.setdefault("env_id", spec_id)
    return {k: meta[k] for k in ("env_id", "action_repeat") if meta.get(k) is not None}
