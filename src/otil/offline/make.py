"""Offline datasets from otil's own runs, in D4RL's kinds (Fu et al. 2020), as ``otil dataset`` writes them.

- ``policy``: episodes of a saved agent (`otil rl` / `otil expert` run): its stochastic policy (SAC samples
  from its Gaussian, as D4RL's "medium" and "expert" sets did), or the deterministic one plus Gaussian noise.
- ``replay``: the replay buffer of an ``otil rl`` run's checkpoint, in the order it was collected (D4RL's
  "medium-replay": everything a policy saw on its way to medium). Only true-reward runs: an imitation
  run's buffer holds its pseudo-rewards.
- ``mix``: the episodes of several datasets of one environment, one after the other ("medium-expert").
- `make_suite` (``otil dataset suite``): the whole set for one task from one command: a SAC trained on the
  true reward for ``medium_frames`` frames (the "medium" policy, well short of the expert; `MEDIUM_SAC`), then
  ``medium.hdf5`` (its episodes), ``medium_replay.hdf5`` (its buffer), ``expert.hdf5`` (the expert's
  episodes) and ``medium_expert.hdf5`` (the two mixed), with a ``suite.json`` of returns and sizes.

Every file is D4RL-style HDF5 (`otil.offline.datasets.write_hdf5`), with its true rewards, and records
``env_id``, ``action_repeat``, its kind, its source and the otil version as attributes, so ``otil offline``
and ``otil label`` need no ``--env``. ``--minari ID`` writes a local Minari dataset beside it.
"""

from __future__ import annotations

import json
import os
from datetime import datetime, timezone
from typing import Any

import numpy as np

from otil import __version__
from otil.offline.datasets import DATASET_TAG, DatasetError, Episode, read_hdf5, write_hdf5

KINDS = ("policy", "replay", "mix")
#: the SAC that makes a suite's medium policy
MEDIUM_SAC = {"hidden_dim": 256, "lr": 3e-4, "seed_frames": 4000}


def _check_out(out: str, overwrite: bool, minari_id: str | None = None) -> None:
    """Refuse before any work: an ``out`` that is not .hdf5 or exists, a Minari id that exists."""
    if not out.endswith((".hdf5", ".h5")):
        raise DatasetError(f"--out {out}: otil writes datasets as .hdf5 files")
    if os.path.exists(out) and not overwrite:
        raise DatasetError(f"{out} already exists; pass --overwrite to replace it, or give another --out")
    if minari_id:
        import minari

        if minari_id in minari.list_local_datasets():
            raise DatasetError(f"the Minari dataset {minari_id} exists; delete it (minari delete {minari_id}) or "
                               "give another --minari id")


def _attrs(*, env_id: str, action_repeat: int, kind: str, source: Any, episodes: list[Episode]) -> dict[str, Any]:
    returns = [float(e.rewards.sum()) for e in episodes]
    return {"env_id": env_id, "action_repeat": int(action_repeat), "otil_dataset": json.dumps({
        "env_id": env_id, "action_repeat": int(action_repeat), "kind": kind, "source": source, "episodes": len(episodes), "transitions": int(sum(len(e) for e in episodes)),
        "mean_return": float(np.mean(returns)), "min_return": float(np.min(returns)),
        "max_return": float(np.max(returns)), "otil_version": __version__,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds")})}


def _write(out: str, episodes: list[Episode], attrs: dict[str, Any], minari_id: str | None) -> dict[str, Any]:
    write_hdf5(out, episodes, attrs=attrs)
    if minari_id:
        write_minari_from(minari_id, episodes, env_id=attrs["env_id"], action_repeat=attrs["action_repeat"],
                          description=DATASET_TAG + attrs["otil_dataset"])
    return {"out": out, **json.loads(attrs["otil_dataset"])}


def write_minari_from(dataset_id: str, episodes: list[Episode], *, env_id: str, action_repeat: int,
                      description: str) -> None:
    """A local Minari dataset with the spaces of ``env_id`` (otil's environments have no gymnasium spec)."""
    import minari

    from otil.envs import make
    from otil.offline.datasets import write_minari

    env = make(env_id, obs="states", **({"action_repeat": action_repeat} if env_id.startswith("dmc:") else {}))

    class Like:
        observation_space, action_space, env_spec = env.observation_space, env.action_space, None

    write_minari(dataset_id, episodes, like=Like, description=description)


def policy_dataset(*, run: str, out: str, episodes: int = 100, seed: int = 0, noise: float | None = None,
                   overwrite: bool = False, minari_id: str | None = None, progress: bool = True) -> dict[str, Any]:
    """``episodes`` episodes of ``run``'s agent: its stochastic policy, or (``noise``) its deterministic one
    plus N(0, noise^2) per action dimension, clipped to the bounds."""
    from tqdm import tqdm

    from otil.train.saved import load_run

    if episodes < 1:
        raise DatasetError(f"--episodes must be at least 1, got {episodes}")
    if noise is not None and noise < 0:
        raise DatasetError(f"--noise must be >= 0, got {noise}")
    _check_out(out, overwrite, minari_id)
    agent, env, cfg = load_run(run, seed=seed)
    if (cfg.get("obs") or cfg["args"].get("obs") or "states") != "states":
        raise DatasetError(f"{run} is a pixel agent; otil's offline datasets hold states")
    rng = np.random.default_rng(seed)
    eps: list[Episode] = []
    for i in tqdm(range(episodes), desc="episodes", disable=not progress):
        obs, _ = env.reset(seed=seed + i)
        o, a, r, done, term = [obs], [], [], False, False
        while not done:
            if noise is None:
                act = agent.act(obs, 10**9, eval_mode=False)  # past the seed frames: a sample from the policy
            else:
                act = np.clip(agent.act(obs, 10**9, eval_mode=True) + noise * rng.standard_normal(env.action_space.shape),
                              env.action_space.low, env.action_space.high).astype(np.float32)
            obs, rew, term, trunc, _ = env.step(act)
            o.append(obs)
            a.append(act)
            r.append(rew)
            done = term or trunc
        rewards = np.asarray(r, np.float32)
        eps.append(Episode(observations=np.asarray(o, np.float32), actions=np.asarray(a, np.float32), rewards=rewards,
                           terminated=bool(term), infos={"true_reward": rewards.copy()}))
    source = {"run": os.path.abspath(run), "policy": "stochastic" if noise is None else f"deterministic + N(0, {noise}^2)",
              "seed": seed, "run_frames": cfg["args"].get("frames")}
    return _write(out, eps, _attrs(env_id=cfg["args"]["env_id"], action_repeat=int(getattr(env, "action_repeat", 1)),
                                   kind="policy", source=source, episodes=eps), minari_id)


def replay_dataset(*, run: str, out: str, overwrite: bool = False, minari_id: str | None = None) -> dict[str, Any]:
    """The episodes in ``run``'s checkpointed replay buffer, oldest first (D4RL's medium-replay)."""
    from otil.train import checkpoint as ckpt

    _check_out(out, overwrite, minari_id)
    cfg_path, ckpt_path = os.path.join(run, "config.json"), os.path.join(run, ckpt.CHECKPOINT)
    for p in (cfg_path, ckpt_path):
        if not os.path.exists(p):
            raise DatasetError(f"{run} has no {os.path.basename(p)}: the replay comes from an otil rl run's checkpoint")
    with open(cfg_path) as f:
        cfg = json.load(f)
    if cfg.get("command") != "rl":
        raise DatasetError(f"{run} is an `otil {cfg.get('command')}` run: its replay holds pseudo-rewards; take the "
                           "replay of an `otil rl` run (true rewards)")
    if (cfg.get("obs") or "states") != "states":
        raise DatasetError(f"{run} is a pixel run; otil's offline datasets hold states")
    with ckpt.readable(ckpt_path):
        rep = ckpt.load(ckpt_path)["replay"]
    n, pos = int(rep["size"]), int(rep["pos"])
    order = np.arange(n) if n == 0 or pos == 0 or pos == n else np.concatenate([np.arange(pos, n), np.arange(pos)])
    arr = {k: np.asarray(rep[k])[order] for k in ("obs", "next_obs", "action", "reward", "terminated", "steps_left")}
    eps: list[Episode] = []
    start = 0
    for end in np.flatnonzero(arr["steps_left"] == 1):  # an episode ends where one transition is left
        sl = slice(start, end + 1)
        if arr["steps_left"][start] == end - start + 1:  # whole (a wrapped ring's oldest episode may be cut)
            rewards = arr["reward"][sl].astype(np.float32)
            eps.append(Episode(observations=np.concatenate([arr["obs"][sl], arr["next_obs"][end:end + 1]]),
                               actions=arr["action"][sl], rewards=rewards, terminated=bool(arr["terminated"][end]),
                               infos={"true_reward": rewards.copy()}))
        start = end + 1
    if not eps:
        raise DatasetError(f"{run}'s replay holds no complete episode")
    repeat = (cfg.get("effective") or {}).get("action_repeat") or 1
    source = {"run": os.path.abspath(run), "replay_transitions": n}
    return _write(out, eps, _attrs(env_id=cfg["args"]["env_id"], action_repeat=int(repeat), kind="replay",
                                   source=source, episodes=eps), minari_id)


def mix_datasets(*, sources: list[str], out: str, overwrite: bool = False, minari_id: str | None = None
                 ) -> dict[str, Any]:
    """The episodes of ``sources`` (otil datasets of one environment and repeat), one file after the other."""
    if len(sources) < 2:
        raise DatasetError("--mix takes at least two datasets")
    _check_out(out, overwrite, minari_id)
    eps: list[Episode] = []
    ids = set()
    for s in sources:
        e, attrs = read_hdf5(s)
        ids.add((attrs.get("env_id"), int(attrs.get("action_repeat", 0) or 0)))
        eps += e
    if len(ids) != 1 or None in next(iter(ids)):
        raise DatasetError(f"--mix needs datasets of one environment and action repeat (otil's own), got {sorted(map(str, ids))}")
    env_id, repeat = next(iter(ids))
    return _write(out, eps, _attrs(env_id=env_id, action_repeat=repeat, kind="mix",
                                   source=[os.path.abspath(s) for s in sources], episodes=eps), minari_id)


def make_suite(*, env_id: str, expert: str, out: str, medium_frames: int = 50_000, episodes: int = 100,
               seed: int = 0, eval_every: int | None = None, overwrite: bool = False, progress: bool | str = True
               ) -> dict[str, Any]:
    """medium, medium-replay, expert and medium-expert datasets of ``env_id`` under ``out`` (module doc).

    ``eval_every``: frames between the medium run's evaluations (default a fifth of its frames)."""
    from otil.train.run import rl

    with open(os.path.join(expert, "config.json")) as f:
        expert_env = json.load(f)["args"]["env_id"]
    if expert_env != env_id:
        raise DatasetError(f"--expert {expert} is an expert of {expert_env}, not of {env_id}")
    os.makedirs(out, exist_ok=True)
    files = {k: os.path.join(out, f"{k}.hdf5") for k in ("medium", "medium_replay", "expert", "medium_expert")}
    if not overwrite and (found := [p for p in files.values() if os.path.exists(p)]):
        raise DatasetError(f"{', '.join(found)} exist; pass --overwrite to make them again")
    medium_run = os.path.join(out, "medium_run")
    # the medium policy: SAC on the true reward, stopped early (CPU-sized: two 256-unit layers, lr 3e-4, 4000 seed
    # frames); a checkpoint at the end keeps its replay. A medium run stopped before (Ctrl-C) continues.
    resume = not overwrite and os.path.exists(os.path.join(medium_run, "checkpoint.pt"))
    summary = rl(env_id=env_id, out=medium_run, frames=medium_frames, seed=seed, eval_every=eval_every or max(medium_frames // 5, 1),
                 checkpoint_every=medium_frames, progress=progress, overwrite=overwrite, resume=resume,
                 hidden_dim=MEDIUM_SAC["hidden_dim"], seed_frames=MEDIUM_SAC["seed_frames"],
                 agent_overrides={"lr": MEDIUM_SAC["lr"]})
    if summary.get("interrupted"):
        return {"interrupted": True, "medium_run": medium_run}
    bar = progress is True
    res = {"medium": policy_dataset(run=medium_run, out=files["medium"], episodes=episodes, seed=seed + 1,
                                    overwrite=overwrite, progress=bar),
           "medium_replay": replay_dataset(run=medium_run, out=files["medium_replay"], overwrite=overwrite),
           "expert": policy_dataset(run=expert, out=files["expert"], episodes=episodes, seed=seed + 2,
                                    overwrite=overwrite, progress=bar)}
    res["medium_expert"] = mix_datasets(sources=[files["medium"], files["expert"]], out=files["medium_expert"],
                                        overwrite=overwrite)
    manifest = {"env_id": env_id, "expert": os.path.abspath(expert), "medium_frames": medium_frames, "medium_sac": MEDIUM_SAC,
                "episodes": episodes, "seed": seed, "datasets": res}
    with open(os.path.join(out, "suite.json"), "w") as f:
        json.dump(manifest, f, indent=2)
    return manifest
