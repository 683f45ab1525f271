"""How long a sweep's cells will take on this machine: a short calibration per distinct backbone setting.

``otil sweep --dry-run`` shows each cell's estimate. For every distinct (task, observations, backbone
settings) of the plan, `seconds_per_frame` builds the run's environment and backbone as ``otil train``
would, fills a replay with one batch of random steps, and times what a training step costs once the
seed phase is over: an environment step, an action, and an update (divided by ``update_every``). A
cell's estimate is its frames times that, divided by the action repeat. Evaluation episodes, the
rewarder (a few percent of a states run, [`otil.train.loop`][otil.train.loop]'s time split) and the seed phase are not
counted, so read it as the order of magnitude of the training itself, on this machine, with the threads
this process has.
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

#: cell parameters that decide a run's speed (the rest, e.g. method and seed, barely change it)
SPEED_KEYS = ("env_id", "obs", "backbone", "agent_overrides", "env_kwargs", "action_repeat", "device")


def speed_key(params: dict[str, Any]) -> str:
    """The cells that share this key run at about the same speed."""
    return json.dumps({k: params.get(k) for k in SPEED_KEYS}, sort_keys=True, default=str)


def seconds_per_frame(params: dict[str, Any], *, updates: int = 5) -> float:
    """Seconds of training per environment frame for a cell with these (normalised) parameters."""
    from otil.train.run import build

    env_kwargs = {**(params.get("env_kwargs") or {}),
                  **({} if params.get("action_repeat") is None else {"action_repeat": params["action_repeat"]})}
    env, _eval_env, agent, replay, _name, config = build(
        env_id=params["env_id"], obs=params.get("obs"), frames=int(params.get("frames") or 100_000), seed=0,
        device=params.get("device") or "cpu", agent_overrides=params.get("agent_overrides"), env_kwargs=env_kwargs,
        backbone=params.get("backbone"))
    repeat = int(getattr(env, "action_repeat", 1))
    batch = int(getattr(config, "batch_size", 256))
    obs, _ = env.reset(seed=0)
    rows: dict[str, list[Any]] = {"obs": [], "action": [], "reward": [], "next_obs": []}
    t_env = 0.0
    while len(rows["obs"]) <= batch:
        action = env.action_space.sample()
        t = time.perf_counter()
        nxt, r, term, trunc, _ = env.step(action)
        t_env += time.perf_counter() - t
        for k, v in zip(rows, (obs, action, r, nxt)):
            rows[k].append(v)
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
    n = len(rows["obs"])
    replay.add_episode(obs=np.stack(rows["obs"]), action=np.asarray(rows["action"]),
                       reward=np.asarray(rows["reward"], np.float32), next_obs=np.stack(rows["next_obs"]),
                       terminated=False)
    step = int(agent.seed_steps) + 1
    t = time.perf_counter()
    for _ in range(10):
        agent.act(obs, step, eval_mode=False)
    t_act = (time.perf_counter() - t) / 10
    every = int(getattr(config, "update_every", 1))
    step = -(-step // every) * every  # an updating step
    agent.update(replay, step)  # warm-up: allocations, thread pools
    t = time.perf_counter()
    for i in range(updates):
        agent.update(replay, step + (i + 1) * every)
    t_update = (time.perf_counter() - t) / updates
    env.close()
    return (t_env / n + t_act + t_update / every) / repeat


def estimate_cells(cells: list[dict[str, Any]], *, progress: bool = False) -> dict[str, float]:
    """Seconds per frame by `speed_key`, one calibration per distinct key."""
    from tqdm import tqdm

    keys: dict[str, dict[str, Any]] = {}
    for p in cells:
        keys.setdefault(speed_key(p), p)
    return {k: seconds_per_frame(p) for k, p in tqdm(keys.items(), desc="timing backbones", unit="setting",
                                                       disable=not progress)}


def format_duration(seconds: float) -> str:
    """3 h 20 min, 12 min, 40 s."""
    if seconds >= 3600:
        return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"
    if seconds >= 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds:.0f} s"
