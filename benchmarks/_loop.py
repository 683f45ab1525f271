"""The timed training loop shared by the throughput benchmarks (otil's loop body, minus logging)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def timed_loop(env: Any, agent: Any, replay: Any, seed_steps: int, steps: int) -> tuple[float, float]:
    """Run ``seed_steps`` untimed then ``steps`` timed agent steps with updates.

    Returns (frames per second at action repeat 2, share of wall time in env.step).
    """
    obs, _ = env.reset(seed=0)
    ep: dict[str, list] = {"obs": [], "action": [], "reward": [], "next_obs": []}
    t_env, t0 = 0.0, 0.0
    for step in range(1, seed_steps + steps + 1):
        if step == seed_steps + 1:
            t0, t_env = time.perf_counter(), 0.0
        a = agent.act(obs, step, eval_mode=False)
        te = time.perf_counter()
        nobs, r, term, trunc, _ = env.step(a)
        t_env += time.perf_counter() - te
        for k, v in (("obs", obs), ("action", a), ("reward", r), ("next_obs", nobs)):
            ep[k].append(v)
        obs = nobs
        agent.update(replay, step)
        if term or trunc:
            replay.add_episode(obs=np.asarray(ep["obs"]), action=np.asarray(ep["action"]),
                               reward=np.asarray(ep["reward"], np.float32), next_obs=np.asarray(ep["next_obs"]),
                               terminated=bool(term))
            ep = {k: [] for k in ep}
            obs, _ = env.reset()
    wall = time.perf_counter() - t0
    return 2 * steps / wall, t_env / wall
