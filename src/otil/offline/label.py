"""Label an offline dataset with an otil reward: each episode scored against the demos, as online.

`label_dataset` reads a D4RL-style HDF5 file or a local Minari dataset (`otil.offline.datasets`), builds
the rewarder of a preset (with overrides) on the demos, scores every episode (the reward of transition
(o_t, a_t, o_{t+1}) scores o_{t+1}, as in training), and writes a copy whose ``rewards`` are the new
ones and whose ``true_reward`` info keeps the originals. The copy records what labelled it: the
rewarder's resolved config, the demos (path, sha256, returns), the otil version and the date (HDF5
attribute ``otil_label``; Minari: the description, after ``otil label:``).

Episodes are scored in the dataset's order. A preprocessor that adapts to the agent
(``agent_standardize``: OTIL's) then treats the dataset as the agent and its statistics follow the
episodes seen so far; OTR's (``identity``) does not depend on the order.
"""

from __future__ import annotations

import json
import os
import time
from datetime import datetime, timezone
from typing import Any

import numpy as np

from otil import __version__
from otil.data import load_demos
from otil.data.demos import file_sha256
from otil.offline.datasets import (LABEL_TAG, DatasetError, hdf5_meta, is_hdf5, minari_meta, read_hdf5, read_hdf5_attrs,
                                   read_minari, write_hdf5, write_minari)


def label_dataset(source: str, *, demos: str, out: str, preset: str = "otr", overrides: dict[str, Any] | None = None,
                  env_id: str | None = None, overwrite: bool = False, progress: bool = True,
                  device: str = "cpu") -> dict[str, Any]:
    """Write ``out``, a copy of ``source`` with ``preset``'s rewards against ``demos`` (see the module doc).

    ``source`` / ``out``: an ``.hdf5`` path, or a Minari dataset id (then ``out`` is one too). ``demos``: an
    otil demo file of the same task (``env_id``, when given, must be its environment). Returns the number of
    episodes and steps, the seconds it took and the steps per second, and the label record.
    """
    from tqdm import tqdm

    from otil.rewards import make_rewarder

    if is_hdf5(source) != is_hdf5(out):
        raise DatasetError("--dataset and --out must be of one kind: two .hdf5 paths, or two Minari dataset ids")
    if is_hdf5(out):
        if os.path.exists(out) and not overwrite:
            raise DatasetError(f"{out} already exists; pass --overwrite to replace it, or give another --out")
        if os.path.abspath(out) == os.path.abspath(source):
            raise DatasetError("--out is the dataset itself: label into a copy")
        episodes, attrs = read_hdf5(source)
        like = None
    else:
        import minari

        if out in minari.list_local_datasets():
            if not overwrite:
                raise DatasetError(f"the Minari dataset {out} exists; pass --overwrite to replace it")
            minari.delete_dataset(out)
        episodes, like = read_minari(source)
        attrs = {}
    source_meta = hdf5_meta(attrs) if like is None else minari_meta(like)
    demo_set = load_demos(demos, env_id=env_id) if env_id else load_demos(demos)
    dim = episodes[0].observations.shape[1:]
    if tuple(demo_set.observations[0].shape[1:]) != tuple(dim):
        raise DatasetError(f"the dataset's observations are shaped {tuple(dim)}, the demos' "
                           f"{tuple(demo_set.observations[0].shape[1:])}: demos of another task "
                           f"({demo_set.meta.get('env_id')})")
    rewarder = make_rewarder(preset, demo_set, device=device, **(overrides or {}))
    t0 = time.perf_counter()
    steps = 0
    for ep in tqdm(episodes, desc="label", unit="episode", disable=not progress):
        if "true_reward" not in ep.infos:  # a dataset labelled before keeps its first, true rewards
            ep.infos["true_reward"] = ep.rewards.astype(np.float32)
        ep.rewards = np.asarray(rewarder(ep.observations[1:]), np.float32)
        steps += len(ep)
    seconds = time.perf_counter() - t0
    record = {"preset": preset, "overrides": dict(overrides or {}), "rewarder": rewarder.config.to_dict(),
              "demos": {"path": os.path.abspath(demos), "sha256": file_sha256(demos), "num_demos": len(demo_set),
                        "env_id": demo_set.meta.get("env_id"), "returns": [float(r) for r in demo_set.returns]},
              "source": source, "dataset_meta": source_meta, "otil_version": __version__,
              "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "non_converged": int(rewarder.last_info.get("non_converged", 0)),
              "agreement_with_true_rewards": label_agreement([ep.rewards for ep in episodes],
                                                             [ep.infos["true_reward"] for ep in episodes])}
    if like is None:
        write_hdf5(out, episodes, attrs={**{k: v for k, v in attrs.items() if k != "otil_label"},
                                         "otil_label": json.dumps(record)})
    else:
        write_minari(out, episodes, like=like, description=LABEL_TAG + json.dumps(record))
    return {"out": out, "episodes": len(episodes), "steps": steps, "seconds": seconds,
            "steps_per_s": steps / max(seconds, 1e-9), "label": record}


def label_agreement(labels: list[np.ndarray], true: list[np.ndarray]) -> dict[str, float | None]:
    """Spearman's rho of the labels with the true rewards: over all steps, and over the episodes' returns.

    ``labels[i]`` and ``true[i]`` are episode i's per-step rewards. A figure is None where either side is
    constant (e.g. a dataset of zeros: nothing to rank) or there are fewer than 3 episodes for the returns.
    A screen, not a guarantee (docs/benchmarks/offline.md): a negative per-episode figure came before a poor offline
    learner (below 0.9 of IQL on the true rewards) in 13 of the 14 such labellings measured on cartpole_swingup,
    walker_walk and cheetah_run (`min_distance` from 1 demo on cartpole reached 0.92 at -0.46), and on walker_walk's
    medium-expert set labels at +0.92 still gave IQL 0.43 of the true rewards.
    """
    from scipy.stats import spearmanr

    def rho(a: np.ndarray, b: np.ndarray) -> float | None:
        if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
            return None
        return float(spearmanr(a, b)[0])

    return {"per_step": rho(np.concatenate(labels), np.concatenate(true)) if labels else None,
            "per_episode_return": rho(np.array([x.sum() for x in labels]), np.array([x.sum() for x in true]))}


def label_record(out: str) -> dict[str, Any] | None:
    """What labelled the dataset ``out`` (None for a dataset otil did not label)."""
    if is_hdf5(out):  # the attributes alone: a run's start reads its dataset once, not twice
        attrs = read_hdf5_attrs(out)
        return json.loads(attrs["otil_label"]) if "otil_label" in attrs else None
    import minari

    try:
        desc = minari.load_dataset(out).storage.metadata.get("description") or ""
    except Exception as exc:  # noqa: BLE001 - minari raises several kinds for a missing dataset
        raise DatasetError(f"no local Minari dataset {out!r} ({exc})") from exc
    return json.loads(desc[len(LABEL_TAG):]) if desc.startswith(LABEL_TAG) else None
