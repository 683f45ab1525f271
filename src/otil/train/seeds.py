"""K seeds of one run in one process (issue 24): ``otil rl --seeds 0-9``, ``otil train --seeds 0-9``.

Algorithm 1 for K seeds at once, each with its own environments, replay buffer and rewarder, and
one [`otil.agents.batched.BatchedSAC`][otil.agents.batched.BatchedSAC] (or ``BatchedDDPG``) that acts and updates for all K as one batched
computation (small networks are bound by per-call overhead, so K seeds cost far less than K runs;
``docs/benchmarks.md``, the seeds table).

Each seed is a run of its own, under ``OUT/seed_<s>``, laid out exactly as a separate run's:
``config.json`` (the arguments of a single run with that seed), ``eval.csv``, ``train.csv``,
TensorBoard, ``checkpoint.pt`` in the single-run format (seed ``s``'s slice of the agent as a plain
SAC), ``agent.pt`` and ``summary.json``. So ``otil report``, ``otil eval`` and ``otil demos`` read
them as any run, and ``otil rl --resume OUT/seed_<s>`` continues one seed alone. ``OUT/seeds.json``
names the group; ``--resume OUT`` continues all seeds together (their checkpoints must be at the same
step, as they are on DeepMind Control, whose episodes all last 1000 / repeat steps).

Per seed the frame sequence is a separate run's: the same environment and evaluation seeds, the
same episode ends, checkpoints and evaluations at the same frames. The agents' noise is drawn as
one tensor for all seeds, so a seed's curve is identical in distribution to its separate run's,
not bitwise (``benchmarks/seeds_curves.py`` overlays them).
"""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from otil.train import checkpoint as ckpt
from otil.train.loop import (TIME_KEYS, EvalLines, LoopConfig, RunLogs, _finished_summary, checkpoint_state,
                             clear_run_files, load_checkpoint, new_counters, restore, time_split, write_summary)

GROUP_FILE = "seeds.json"


def seed_dir(out: str, seed: int) -> str:
    """Where seed ``seed`` of a group under ``out`` runs (``otil expert``'s layout too)."""
    return os.path.join(out, f"seed_{seed}")


@dataclass
class SeedRun:
    """One seed of a group: its run directory, environments, replay buffer and rewarder (None: true reward)."""

    out: str
    env: Any
    eval_env: Any
    replay: Any
    reward_fn: Any = None
    seed: int = 0
    counters: dict[str, Any] = field(default_factory=dict)


def write_group(out: str, *, command: str, seeds: list[int], matmul_dtype: str) -> None:
    """``OUT/seeds.json``: which seeds train together and how (what ``--resume OUT`` reads)."""
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, GROUP_FILE), "w") as f:
        json.dump({"command": command, "seeds": list(seeds), "matmul_dtype": matmul_dtype}, f, indent=2)


def read_group(out: str) -> dict[str, Any] | None:
    """The group ``OUT/seeds.json`` describes, or None when ``out`` is not a group of seeds."""
    path = os.path.join(out, GROUP_FILE)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        group = json.load(f)
    if not isinstance(group, dict) or not isinstance(group.get("seeds"), list) or not group["seeds"]:
        raise ValueError(f"{path} does not name a group of seeds (expected {{'command', 'seeds', 'matmul_dtype'}})")
    return group


def evaluate_seeds(envs: list[Any], agent: Any, episodes: int, step: int) -> list[float]:
    """Mean true return per seed of the deterministic policies, the K environments stepped together.

    Each environment runs its own ``episodes`` episodes exactly as [`otil.train.loop.evaluate`][otil.train.loop.evaluate]
    would (a reset, then steps to the episode's end); one whose episode ended waits for the others.
    """
    k = len(envs)
    totals = np.zeros((episodes, k))
    for e in range(episodes):
        obs = [env.reset()[0] for env in envs]
        done = [False] * k
        while not all(done):
            actions = agent.act(np.stack(obs), step, eval_mode=True)
            for i, env in enumerate(envs):
                if done[i]:
                    continue
                obs[i], r, term, trunc, _ = env.step(actions[i])
                totals[e, i] += float(r)
                done[i] = bool(term or trunc)
    return [float(v) for v in totals.mean(0)]


def train_seeds(*, runs: list[SeedRun], agent: Any, config: LoopConfig, progress: bool | str = True, resume: bool = False,
                on_resume: Callable[[], None] | None = None) -> list[dict[str, Any]]:
    """Algorithm 1 for every seed of ``runs`` at once, with one batched ``agent``; a summary per seed.

    ``agent`` is a [`otil.agents.batched.BatchedSAC`][otil.agents.batched.BatchedSAC] or ``BatchedDDPG`` over the seeds in order. ``config`` is the
    shared budget and intervals (``config.seed`` is unused: each run has its own). Checkpoints, SIGINT /
    SIGTERM, ``resume`` and ``on_resume`` behave per seed as [`otil.train.loop.train`][otil.train.loop.train] does.
    """
    if config.video:
        raise ValueError("--video is not written with --seeds; write videos of a finished seed with otil eval --video")
    repeat = int(getattr(runs[0].env, "action_repeat", 1))
    k = len(runs)
    obs: list[np.ndarray] = []
    if resume:
        states = []
        for run in runs:
            state, run.counters, finished = load_checkpoint(run.out, config, repeat)
            states.append((state, finished))
        steps = sorted({run.counters["step"] for run in runs})
        if len(steps) > 1:
            raise ValueError("the seeds' checkpoints are at different steps (" + ", ".join(
                f"seed {r.seed}: {r.counters['step'] * repeat} frames" for r in runs) + "); continue each alone with "
                "otil rl --resume DIR/seed_<s> (or otil train --resume)")
        plain = [agent.agents[i] for i in range(k)]
        for run, a, (state, _) in zip(runs, plain, states):
            with ckpt.readable(os.path.join(run.out, ckpt.CHECKPOINT)):
                a.load_state_dict(state["agent"])
                restore(state, replay=run.replay, reward_fn=run.reward_fn, env=run.env, eval_env=run.eval_env)
        agent.load_agents(plain)
        if all(f for _, f in states):
            return [_finished_summary(run.out, run.counters, repeat) for run in runs]
        if on_resume is not None:
            on_resume()
        for run in runs:
            ckpt.truncate_csv(os.path.join(run.out, "eval.csv"), run.counters["eval_rows"])
            ckpt.truncate_csv(os.path.join(run.out, "train.csv"), run.counters["train_rows"])
            obs.append(run.env.reset()[0])
    else:
        for run in runs:
            run.counters = new_counters(config)
            clear_run_files(run.out)
            obs.append(run.env.reset(seed=run.seed)[0])
            run.eval_env.reset(seed=run.seed + 10_000)
    step = runs[0].counters["step"]
    total_steps = config.frames // repeat
    logs = [RunLogs(run.out, run.counters, purge_frame=step * repeat + 1 if resume else None) for run in runs]
    t0 = time.time() - runs[0].counters["wall"]
    times = dict(runs[0].counters.get("times") or dict.fromkeys(TIME_KEYS, 0.0))
    clock = time.perf_counter
    updates = [getattr(run.reward_fn, "update_step", None) for run in runs]
    episodes = [[] for _ in runs]  # per seed: (obs, action, reward, next_obs) of the running episode
    metrics: list[dict[str, float]] = [{} for _ in runs]
    stop: dict[str, Any] = {"signal": None}
    saved_since_signal: set[int] = set()

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = signum

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}

    def save(i: int) -> None:
        c = runs[i].counters
        c.update(step=step, wall=time.time() - t0, times=dict(times))
        ckpt.save_atomic(checkpoint_state(agent_state=agent.agent(i).state_dict(), replay=runs[i].replay,
                                          reward_fn=runs[i].reward_fn, env=runs[i].env, eval_env=runs[i].eval_env,
                                          counters=c), os.path.join(runs[i].out, ckpt.CHECKPOINT))

    def run_eval() -> None:
        t = clock()
        rets = evaluate_seeds([run.eval_env for run in runs], agent, config.eval_episodes, step)
        times["eval"] += clock() - t
        for run, log, ret in zip(runs, logs, rets):
            run.counters["last_eval"] = ret
            log.evaluation(ret, frame=step * repeat, step=step, episode=run.counters["episode"], wall=time.time() - t0)
            run.counters["next_eval"] += config.eval_every
        shown(step * repeat, float(np.mean(rets)))

    shown = EvalLines(progress, total=config.frames, start=step * repeat, label=f"{k} seeds (mean): ")
    bar = tqdm(total=config.frames, initial=step * repeat, unit="frame", disable=not shown.bar, dynamic_ncols=True,
               desc=f"{k} seeds")
    interrupted = False
    try:
        if step < total_steps and step * repeat >= runs[0].counters["next_eval"]:
            run_eval()
        while step < total_steps:
            t = clock()
            actions = agent.act(np.stack(obs), step, eval_mode=False)
            t1 = clock()
            ended = []
            for i, run in enumerate(runs):
                next_obs, r, term, trunc, _ = run.env.step(actions[i])
                episodes[i].append((obs[i], actions[i], r, next_obs))
                obs[i] = next_obs
                if term or trunc:
                    ended.append((i, bool(term)))
            t2 = clock()
            times["act"] += t1 - t
            times["env"] += t2 - t1
            step += 1
            new = agent.update([run.replay for run in runs], step)
            metrics = [m or metrics[i] for i, m in enumerate(new)]
            t3 = clock()
            times["update"] += t3 - t2
            for i, fn in enumerate(updates):
                if fn is not None:
                    metrics[i] = {**metrics[i], **fn(runs[i].replay, step)}
            times["rewarder"] += clock() - t3
            bar.update(repeat)
            if step % 100 == 0:
                bar.set_postfix(fps=f"{k * step * repeat / max(time.time() - t0, 1e-9):.0f} in all")
            for i, term in ended:
                run = runs[i]
                o, a, r, n = (np.asarray(x) for x in zip(*episodes[i]))
                true = r.astype(np.float32)
                t = clock()
                rewards = true if run.reward_fn is None else np.asarray(run.reward_fn(n), np.float32)
                times["rewarder"] += clock() - t
                run.replay.add_episode(obs=o, action=a, reward=rewards, next_obs=n, terminated=term)
                logs[i].episode(frame=step * repeat, step=step, episode=run.counters["episode"], wall=time.time() - t0,
                                true=true, rewards=None if run.reward_fn is None else rewards,
                                rewarder_metrics=getattr(run.reward_fn, "metrics", {}), agent_metrics=metrics[i])
                run.counters["episode"] += 1
                episodes[i] = []
            if step < total_steps and step * repeat >= runs[0].counters["next_eval"]:
                run_eval()  # due now (a single run evaluates at the next loop top, or at an episode end before its checkpoint)
            for i, _ in ended:
                c = runs[i].counters
                if stop["signal"] is not None or step * repeat >= c["next_ckpt"]:
                    while c["next_ckpt"] <= step * repeat:
                        c["next_ckpt"] += config.checkpoint_every
                    save(i)  # at the seed's episode boundary, before its next reset draws from its env's RNG
                    if stop["signal"] is not None:
                        saved_since_signal.add(i)
                if step < total_steps:
                    obs[i] = runs[i].env.reset()[0]
            if stop["signal"] is not None and len(saved_since_signal) == k:
                interrupted = True
                break
        if not interrupted:
            run_eval()
            for i, run in enumerate(runs):
                run.counters["done"] = True
                save(i)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        bar.close()
        for log in logs:
            log.close()
    wall = time.time() - t0
    summaries = []
    for i, run in enumerate(runs):
        frames = step * repeat
        summary = {"final_eval_return": None if interrupted else run.counters["last_eval"], "frames": frames,
                   "episodes": run.counters["episode"], "wall_time": wall, "fps": frames / max(wall, 1e-9),
                   "interrupted": interrupted, "last_metrics": metrics[i], "time_split": time_split(times, wall),
                   "seeds_in_process": k, "process_fps": k * frames / max(wall, 1e-9)}
        write_summary(run.out, summary)
        summaries.append(summary)
    return summaries
