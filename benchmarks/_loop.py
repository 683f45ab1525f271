"""The timed training loop shared by the throughput benchmarks (otil's loop body, minus logging)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def timed_loop(env: Any, agent: Any, replay: Any, seed_steps: int, steps: int, warmup: int = 0) -> tuple[float, float]:
    """Run ``seed_steps`` untimed then ``steps`` timed agent steps with updates.

    ``warmup``: untimed updates before the timed steps (a compiled agent compiles at its first update).
    Returns (frames per second at action repeat 2, share of wall time in env.step).
    """
    obs, _ = env.reset(seed=0)
    ep: dict[str, list] = {"obs": [], "action": [], "reward": [], "next_obs": []}
    t_env, t0 = 0.0, 0.0
    for step in range(1, seed_steps + steps + 1):
        if step == seed_steps + 1:
            for _ in range(warmup):
                agent.update(replay, step + step % 2)  # a step that updates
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


def timed_batched_loop(envs: list[Any], agent: Any, replays: list[Any], seed_steps: int, steps: int,
                       warmup: int = 0) -> float:
    """:func:`timed_loop` for K seeds in one process: K environments stepped in lockstep, one batched act and
    one batched update per step (``agent``: :class:`otil.agents.batched.BatchedSAC`).

    Returns the total frames per second of the K seeds (action repeat 2).
    """
    k = len(envs)
    obs = np.stack([env.reset(seed=i)[0] for i, env in enumerate(envs)])
    eps = [{"obs": [], "action": [], "reward": [], "next_obs": []} for _ in range(k)]
    t0 = 0.0
    for step in range(1, seed_steps + steps + 1):
        if step == seed_steps + 1:
            for _ in range(warmup):
                agent.update(replays, step + step % 2)  # a step that updates
            t0 = time.perf_counter()
        acts = agent.act(obs, step, eval_mode=False)
        step_envs(envs, obs, acts, eps, replays)
        agent.update(replays, step)
    return 2 * k * steps / (time.perf_counter() - t0)


def step_envs(envs: list[Any], obs: np.ndarray, acts: np.ndarray, eps: list[dict], replays: list[Any]) -> None:
    """One lockstep step of K environments: record each transition in its episode, add an ended episode to
    that seed's replay and reset its environment; ``obs`` is updated in place."""
    for i, env in enumerate(envs):
        nobs, r, term, trunc, _ = env.step(acts[i])
        ep = eps[i]
        for key, v in (("obs", obs[i]), ("action", acts[i]), ("reward", r), ("next_obs", nobs)):
            ep[key].append(v)
        if term or trunc:
            replays[i].add_episode(obs=np.asarray(ep["obs"]), action=np.asarray(ep["action"]),
                                   reward=np.asarray(ep["reward"], np.float32), next_obs=np.asarray(ep["next_obs"]),
                                   terminated=bool(term))
            eps[i] = {key: [] for key in ep}
            nobs, _ = env.reset()
        obs[i] = nobs
