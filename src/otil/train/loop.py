"""The training loop of Algorithm 1 (paper Appendix C), with the true reward or an imitation reward.

    for each agent step:
        if the episode is done:
            r_1..T = reward_fn(next observations)   # imitation; true rewards when None
            add the relabelled episode to replay
        a_t ~ pi(.|o_t); o_{t+1} = env.step(a_t)
        agent.update(replay, step)

Frames are counted as steps x action repeat (DrQ-v2's convention); budgets and
log rows are in frames. Every ``eval_every`` frames the deterministic policy
is scored on the true return over ``eval_episodes`` episodes of a separate
environment (the agent never sees the true reward when imitating). Each
evaluation appends a row to ``<out>/eval.csv``; each episode a row to
``<out>/train.csv``.
"""

from __future__ import annotations

import csv
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from otil.data.replay import ReplayBuffer

RewardFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LoopConfig:
    """Budgets and intervals of a run (in frames)."""

    frames: int = 100_000
    """total environment frames (steps x action repeat)"""
    eval_every: int = 10_000
    """frames between evaluations"""
    eval_episodes: int = 5
    """episodes per evaluation (deterministic policy, true return)"""
    seed: int = 0
    """seeds the environments and numpy"""


class CSVLog:
    """Append-only CSV with a fixed header."""

    def __init__(self, path: str, fields: list[str]) -> None:
        self.path, self.fields = path, fields
        new = not os.path.exists(path)
        self._f = open(path, "a", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=fields)
        if new:
            self._w.writeheader()

    def write(self, row: dict[str, Any]) -> None:
        self._w.writerow({k: row.get(k, "") for k in self.fields})
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def evaluate(env: Any, agent: Any, episodes: int, step: int) -> float:
    """Mean true return of the deterministic policy over ``episodes`` episodes."""
    returns = []
    for _ in range(episodes):
        obs, _ = env.reset()
        done, total = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(agent.act(obs, step, eval_mode=True))
            total += float(r)
            done = term or trunc
        returns.append(total)
    return float(np.mean(returns))


def train(
    *,
    env: Any,
    eval_env: Any,
    agent: Any,
    replay: ReplayBuffer,
    config: LoopConfig,
    out: str,
    reward_fn: RewardFn | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run Algorithm 1; returns a summary (final and best evaluation returns, frames, wall time)."""
    os.makedirs(out, exist_ok=True)
    repeat = int(getattr(env, "action_repeat", 1))
    eval_log = CSVLog(os.path.join(out, "eval.csv"), ["frame", "step", "episode", "eval_return", "wall_time", "fps"])
    train_log = CSVLog(os.path.join(out, "train.csv"),
                       ["frame", "step", "episode", "true_return", "imitation_return", "length", "wall_time", "fps"])
    total_steps = config.frames // repeat
    obs, _ = env.reset(seed=config.seed)
    eval_env.reset(seed=config.seed + 10_000)
    ep = {"obs": [], "action": [], "reward": [], "next_obs": []}
    episode, step, t0, last_eval = 0, 0, time.time(), None
    next_eval = 0
    bar = tqdm(total=config.frames, unit="frame", disable=not progress, dynamic_ncols=True)
    metrics: dict[str, float] = {}
    while step < total_steps:
        frame = step * repeat
        if frame >= next_eval:
            last_eval = evaluate(eval_env, agent, config.eval_episodes, step)
            wall = time.time() - t0
            eval_log.write({"frame": frame, "step": step, "episode": episode, "eval_return": last_eval,
                            "wall_time": wall, "fps": frame / max(wall, 1e-9)})
            next_eval += config.eval_every
        action = agent.act(obs, step, eval_mode=False)
        next_obs, r, term, trunc, _ = env.step(action)
        for k, v in (("obs", obs), ("action", action), ("reward", r), ("next_obs", next_obs)):
            ep[k].append(v)
        obs = next_obs
        step += 1
        metrics = agent.update(replay, step) or metrics
        if term or trunc:
            next_seq = np.asarray(ep["next_obs"])
            true = np.asarray(ep["reward"], np.float32)
            rewards = true if reward_fn is None else np.asarray(reward_fn(next_seq), np.float32)
            replay.add_episode(obs=np.asarray(ep["obs"]), action=np.asarray(ep["action"]), reward=rewards,
                               next_obs=next_seq, terminated=bool(term))
            wall = time.time() - t0
            train_log.write({"frame": step * repeat, "step": step, "episode": episode, "true_return": float(true.sum()),
                             "imitation_return": float(rewards.sum()) if reward_fn else "", "length": len(true),
                             "wall_time": wall, "fps": step * repeat / max(wall, 1e-9)})
            episode += 1
            obs, _ = env.reset()
            ep = {k: [] for k in ep}
        bar.update(repeat)
        if step % 100 == 0:
            bar.set_postfix(fps=f"{step * repeat / max(time.time() - t0, 1e-9):.0f}",
                            eval=f"{last_eval:.1f}" if last_eval is not None else "-")
    final = evaluate(eval_env, agent, config.eval_episodes, step)
    wall = time.time() - t0
    eval_log.write({"frame": total_steps * repeat, "step": step, "episode": episode, "eval_return": final,
                    "wall_time": wall, "fps": total_steps * repeat / max(wall, 1e-9)})
    bar.close()
    eval_log.close()
    train_log.close()
    summary = {"final_eval_return": final, "frames": total_steps * repeat, "episodes": episode, "wall_time": wall,
               "fps": total_steps * repeat / max(wall, 1e-9), "last_metrics": metrics}
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return summary
