"""The training loop of Algorithm 1 (paper Appendix C), with the true reward or an imitation reward.

    for each agent step:
        if the episode is done:
            r_1..T = reward_fn(next observations)   # imitation; true rewards when None
            add the relabelled episode to replay
        a_t ~ pi(.|o_t); o_{t+1} = env.step(a_t)
        agent.update(replay, step); reward_fn.update_step(replay, step)   # adversarial rewarders

Frames are counted as steps x action repeat (DrQ-v2's convention); budgets and
log rows are in frames. Every ``eval_every`` frames the deterministic policy
is scored on the true return over ``eval_episodes`` episodes of a separate
environment (the agent never sees the true reward when imitating). Each
evaluation appends a row to ``<out>/eval.csv``; each episode a row to
``<out>/train.csv``; both also go to TensorBoard under ``<out>/tb`` (x axis:
frames). ``summary.json`` holds the final return and the split of wall
time between acting, environment steps, agent updates, the rewarder (rewards
at episode ends and its own training) and evaluation.

The reward function is any callable ``next_obs (T, ...) -> (T,)``; when it
has ``update_step(replay, step) -> metrics`` (DAC's discriminator) the loop
calls it after every agent update, and ``state_dict`` / ``load_state_dict``
put it into checkpoints.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from otil.data.replay import ReplayBuffer
from otil.train import checkpoint as ckpt
from otil.train.video import VIDEO_SIZE, write_video
from otil.train.wandb_log import log_video

RewardFn = Callable[[np.ndarray], np.ndarray]
TIME_KEYS = ("act", "env", "update", "rewarder", "eval")


#: ``progress=`` value of a run that prints one line per evaluation and no bar (``--no-progress`` on the CLI)
LINES = "lines"


class EvalLines:
    """What a run shows while it trains. ``progress=True``: a tqdm bar on a terminal, and one line per
    evaluation when stderr is not one (a pipe, a log file, a batch job), where a bar would be one long
    line; ``progress="lines"`` (`LINES`): the lines only; ``False``: nothing (library calls, sweep cells)."""

    def __init__(self, progress: bool | str, *, total: int, start: int, label: str = "", unit: str = "frame") -> None:
        tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.bar = progress is True and tty
        self.lines = progress == LINES or (progress is True and not tty)
        self.total, self.start, self.label, self.unit, self.t0 = total, start, label, unit, time.time()

    def __call__(self, frame: int, ret: float) -> None:
        """frame 20000/100000  eval return 312.4  85 frames/s  ETA 0:15:41"""
        if not self.lines:
            return
        fps = (frame - self.start) / max(time.time() - self.t0, 1e-9)
        eta = (self.total - frame) / fps if fps > 0 else float("nan")
        eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) and eta < 86400 * 30 else "-"
        print(f"{self.label}{self.unit} {frame}/{self.total}  eval return {ret:.1f}  {fps:.0f} {self.unit}s/s  ETA {eta_s}",
              file=sys.stderr, flush=True)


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
    checkpoint_every: int = 50_000
    """frames between checkpoints (written at the next episode end)"""
    video: bool = False
    """write the first episode of each evaluation to <out>/videos/eval_<frame>.mp4"""

    def __post_init__(self) -> None:
        for name in ("frames", "eval_every", "eval_episodes", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")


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


def _frame(env: Any, obs: np.ndarray) -> np.ndarray:
    """The environment's rendering (DMC at VIDEO_SIZE), or the newest frame of a pixel observation (Atari's grey)."""
    img = None
    if getattr(env, "render_mode", None) == "rgb_array":
        try:
            img = env.render(size=VIDEO_SIZE)
        except TypeError:  # a renderer without a size
            img = env.render()
    return np.asarray(img) if img is not None else np.asarray(obs)[-1]


def evaluate(env: Any, agent: Any, episodes: int, step: int, *, video: str | None = None) -> float:
    """Mean true return of the deterministic policy over ``episodes`` episodes.

    ``video``: write the first episode's rendered frames to this mp4 path.
    """
    returns = []
    for i in range(episodes):
        obs, _ = env.reset()
        frames = [_frame(env, obs)] if video and i == 0 else None
        done, total = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(agent.act(obs, step, eval_mode=True))
            total += float(r)
            done = term or trunc
            if frames is not None:
                frames.append(_frame(env, obs))
        returns.append(total)
        if frames is not None and video is not None:
            write_video(video, frames, fps=30)
    return float(np.mean(returns))


def time_split(times: dict[str, float], wall: float) -> dict[str, float]:
    """Seconds per part of the loop, their shares of wall time, and the rest ("other": logging, replay inserts)."""
    out = {f"{k}_s": float(v) for k, v in times.items()}
    out["other_s"] = max(wall - sum(times.values()), 0.0)
    for k in (*times, "other"):
        out[f"{k}_share"] = out[f"{k}_s"] / max(wall, 1e-9)
    return out


class RunLogs:
    """A run's logs: ``eval.csv``, ``train.csv`` and TensorBoard under ``<out>/tb`` (x axis: frames).

    ``counters`` (the run's, checkpointed) counts the rows each CSV holds, so that a resumed run cuts
    them back to its checkpoint. After a resume, TensorBoard events past ``purge_frame`` are purged
    (the episode that ended at the checkpoint's frame, and an evaluation due there, stay).
    """

    def __init__(self, out: str, counters: dict[str, Any], *, purge_frame: int | None = None) -> None:
        self.counters = counters
        self.eval_log = CSVLog(os.path.join(out, "eval.csv"), ["frame", "step", "episode", "eval_return", "wall_time", "fps"])
        self.tb = SummaryWriter(os.path.join(out, "tb"), purge_step=purge_frame)
        self.train_log = CSVLog(os.path.join(out, "train.csv"),
                                ["frame", "step", "episode", "true_return", "imitation_return", "length", "wall_time", "fps"])

    def evaluation(self, ret: float, *, frame: int, step: int, episode: int, wall: float) -> None:
        self.eval_log.write({"frame": frame, "step": step, "episode": episode, "eval_return": ret,
                             "wall_time": wall, "fps": frame / max(wall, 1e-9)})
        self.tb.add_scalar("eval/return", ret, frame)
        self.counters["eval_rows"] += 1

    def episode(self, *, frame: int, step: int, episode: int, wall: float, true: np.ndarray, rewards: np.ndarray | None,
                rewarder_metrics: dict[str, float], agent_metrics: dict[str, float]) -> None:
        """One finished episode: its true return, its imitation return (``rewards``; None on the true reward)."""
        fps = frame / max(wall, 1e-9)
        self.train_log.write({"frame": frame, "step": step, "episode": episode, "true_return": float(true.sum()),
                              "imitation_return": "" if rewards is None else float(rewards.sum()), "length": len(true),
                              "wall_time": wall, "fps": fps})
        self.counters["train_rows"] += 1
        self.tb.add_scalar("train/true_return", float(true.sum()), frame)
        self.tb.add_scalar("train/fps", fps, frame)
        if rewards is not None:
            self.tb.add_scalar("train/imitation_return", float(rewards.sum()), frame)
            for k, v in rewarder_metrics.items():  # solver diagnostics, discriminator losses
                self.tb.add_scalar(f"rewarder/{k}", v, frame)
        for k, v in agent_metrics.items():
            self.tb.add_scalar(f"agent/{k}", v, frame)

    def close(self) -> None:
        self.tb.close()
        self.eval_log.close()
        self.train_log.close()


def new_counters(config: LoopConfig) -> dict[str, Any]:
    """The checkpointed counters of a run that has not started."""
    return {"step": 0, "episode": 0, "next_eval": 0, "next_ckpt": config.checkpoint_every, "wall": 0.0,
            "eval_rows": 0, "train_rows": 0, "last_eval": None, "times": dict.fromkeys(TIME_KEYS, 0.0)}


#: what every checkpoint holds, and the counters that must be integers >= 0
CHECKPOINT_KEYS = ("agent", "replay", "rng", "env_rng", "eval_env_rng", "counters")
COUNTER_KEYS = ("step", "episode", "next_eval", "next_ckpt", "eval_rows", "train_rows")


def check_checkpoint(state: Any, path: str) -> dict[str, Any]:
    """The counters of a checkpoint that has every part a resume needs; a `CheckpointError` naming what is
    missing or wrong otherwise (a checkpoint ``{}`` raised a KeyError; one with a negative step resumed and
    wrote frames going backwards)."""
    if not isinstance(state, dict) or (missing := [k for k in CHECKPOINT_KEYS if k not in state]):
        raise ckpt.CheckpointError(f"{path} is not an otil checkpoint: it lacks "
                                   f"{', '.join(missing) if isinstance(state, dict) else 'everything'}")
    counters = state["counters"]
    bad = [k for k in COUNTER_KEYS if not isinstance(counters, dict) or isinstance(counters.get(k), bool)
           or not isinstance(counters.get(k), int) or counters[k] < 0]
    if bad:
        raise ckpt.CheckpointError(f"{path}: its counters {', '.join(bad)} are missing or not integers >= 0; the "
                                   "file was edited or damaged: resume from another copy, or start over with "
                                   "--overwrite")
    return counters


def load_checkpoint(out: str, config: LoopConfig, repeat: int) -> tuple[dict[str, Any], dict[str, Any], bool]:
    """(checkpoint, its counters made ready to continue up to ``config.frames``, whether the run is finished).

    A budget below the frames already run is refused; a finished run given a larger budget goes on
    (its final evaluation stands for the one due at its last frame).
    """
    ckpt_path = os.path.join(out, ckpt.CHECKPOINT)
    if not os.path.exists(ckpt_path):
        kept = (" (an expert kept without it, as the shipped ones and `otil export policy` keep them, cannot train "
                "further: train a new run with --out)" if os.path.exists(os.path.join(out, "agent.pt")) else "")
        raise FileNotFoundError(f"--resume: no {ckpt.CHECKPOINT} in {out}; nothing to resume{kept}")
    state = ckpt.load(ckpt_path)
    counters = check_checkpoint(state, ckpt_path)
    reached = counters["step"] * repeat
    if config.frames // repeat < counters["step"]:
        raise ValueError(f"--frames {config.frames} is below the {reached} frames {out} has already run; "
                         f"give --frames {reached} or more")
    finished = bool(counters.get("done")) and config.frames // repeat == counters["step"]
    if counters.get("done") and not finished:
        counters["done"] = False  # a finished run extended to a larger budget
        while counters["next_eval"] <= reached:  # its final evaluation stands for the one due at this frame
            counters["next_eval"] += config.eval_every
    return state, counters, finished


def restore(state: dict[str, Any], *, replay: Any, reward_fn: Any, env: Any, eval_env: Any) -> None:
    """Put a checkpoint's replay, rewarder, RNGs and environment RNGs back (the agent is the caller's)."""
    replay.load_state_dict(state["replay"])
    if reward_fn is not None and hasattr(reward_fn, "load_state_dict") and state.get("rewarder") is not None:
        reward_fn.load_state_dict(state["rewarder"])
    ckpt.set_global_rng_state(state["rng"])
    ckpt.set_env_rng_state(env, state["env_rng"])
    ckpt.set_env_rng_state(eval_env, state["eval_env_rng"])


def checkpoint_state(*, agent_state: dict[str, Any], replay: Any, reward_fn: Any, env: Any, eval_env: Any,
                     counters: dict[str, Any]) -> dict[str, Any]:
    """What ``checkpoint.pt`` holds: everything `restore` and the agent need to continue exactly."""
    return {"agent": agent_state, "replay": replay.state_dict(),
            "rewarder": reward_fn.state_dict() if hasattr(reward_fn, "state_dict") else None,
            "rng": ckpt.global_rng_state(), "env_rng": ckpt.env_rng_state(env),
            "eval_env_rng": ckpt.env_rng_state(eval_env), "counters": dict(counters)}


def clear_run_files(out: str) -> None:
    """A new run: no logs or checkpoint of an earlier one (the run directory was cleared with consent)."""
    for name in ("eval.csv", "train.csv", ckpt.CHECKPOINT):
        if os.path.exists(os.path.join(out, name)):
            os.remove(os.path.join(out, name))


def train(
    *,
    env: Any,
    eval_env: Any,
    agent: Any,
    replay: ReplayBuffer,
    config: LoopConfig,
    out: str,
    reward_fn: RewardFn | None = None,
    progress: bool | str = True,
    resume: bool = False,
    on_resume: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run Algorithm 1; returns a summary (final evaluation return, frames, wall time).

    Checkpoints (``checkpoint.pt``, atomic) are written at the first episode end
    after every ``config.checkpoint_every`` frames, and at the next episode end
    after SIGINT or SIGTERM, which then stops the run (``summary["interrupted"]``).
    ``resume=True`` continues from ``<out>/checkpoint.pt``, up to ``config.frames``,
    which may be larger than the budget the run was started with (a finished
    run then goes on from its final checkpoint). ``on_resume`` is called once
    the checkpoint has been found to fit that budget, before training goes on.
    """
    os.makedirs(out, exist_ok=True)
    repeat = int(getattr(env, "action_repeat", 1))
    ckpt_path = os.path.join(out, ckpt.CHECKPOINT)
    counters = new_counters(config)
    if resume:
        state, counters, finished = load_checkpoint(out, config, repeat)
        with ckpt.readable(ckpt_path):
            agent.load_state_dict(state["agent"])
            restore(state, replay=replay, reward_fn=reward_fn, env=env, eval_env=eval_env)
        if finished:  # nothing to train; the agent above is the final one (a run killed before its summary ends here)
            return _finished_summary(out, counters, repeat)
        if on_resume is not None:
            on_resume()
        ckpt.truncate_csv(os.path.join(out, "eval.csv"), counters["eval_rows"])
        ckpt.truncate_csv(os.path.join(out, "train.csv"), counters["train_rows"])
        obs, _ = env.reset()
    else:
        clear_run_files(out)
        obs, _ = env.reset(seed=config.seed)
        eval_env.reset(seed=config.seed + 10_000)
    logs = RunLogs(out, counters, purge_frame=counters["step"] * repeat + 1 if resume else None)
    total_steps = config.frames // repeat
    step, episode = counters["step"], counters["episode"]
    t0 = time.time() - counters["wall"]
    last_eval = counters["last_eval"]
    times = counters.setdefault("times", dict.fromkeys(TIME_KEYS, 0.0))
    clock = time.perf_counter
    update_step = getattr(reward_fn, "update_step", None)
    ep: dict[str, list] = {"obs": [], "action": [], "reward": [], "next_obs": []}
    stop = {"signal": None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = signum

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}

    def save() -> None:
        counters.update(step=step, episode=episode, wall=time.time() - t0, last_eval=last_eval)
        ckpt.save_atomic(checkpoint_state(agent_state=agent.state_dict(), replay=replay, reward_fn=reward_fn, env=env,
                                          eval_env=eval_env, counters=counters), ckpt_path)

    def run_eval() -> float:
        t = clock()
        video = os.path.join(out, "videos", f"eval_{step * repeat:08d}.mp4") if config.video else None
        ret = evaluate(eval_env, agent, config.eval_episodes, step, video=video)
        if video is not None:
            log_video(video, step * repeat)  # to W&B, when a run is active (otil.train.wandb_log)
        times["eval"] += clock() - t
        return ret

    shown = EvalLines(progress, total=config.frames, start=step * repeat)

    def log_eval(ret: float) -> None:
        logs.evaluation(ret, frame=step * repeat, step=step, episode=episode, wall=time.time() - t0)
        shown(step * repeat, ret)

    bar = tqdm(total=config.frames, initial=step * repeat, unit="frame", disable=not shown.bar, dynamic_ncols=True)
    metrics: dict[str, float] = {}
    try:
        while step < total_steps:
            if step * repeat >= counters["next_eval"]:
                last_eval = run_eval()
                log_eval(last_eval)
                counters["next_eval"] += config.eval_every
            t = clock()
            action = agent.act(obs, step, eval_mode=False)
            t1 = clock()
            next_obs, r, term, trunc, _ = env.step(action)
            t2 = clock()
            times["act"] += t1 - t
            times["env"] += t2 - t1
            for k, v in (("obs", obs), ("action", action), ("reward", r), ("next_obs", next_obs)):
                ep[k].append(v)
            obs = next_obs
            step += 1
            metrics = agent.update(replay, step) or metrics
            t3 = clock()
            times["update"] += t3 - t2
            if update_step is not None:
                metrics = {**metrics, **update_step(replay, step)}
                times["rewarder"] += clock() - t3
            bar.update(repeat)
            if step % 100 == 0:
                bar.set_postfix(fps=f"{step * repeat / max(time.time() - t0, 1e-9):.0f}",
                                eval=f"{last_eval:.1f}" if last_eval is not None else "-")
            if not (term or trunc):
                continue
            next_seq = np.asarray(ep["next_obs"])
            true = np.asarray(ep["reward"], np.float32)
            t = clock()
            rewards = true if reward_fn is None else np.asarray(reward_fn(next_seq), np.float32)
            times["rewarder"] += clock() - t
            replay.add_episode(obs=np.asarray(ep["obs"]), action=np.asarray(ep["action"]), reward=rewards,
                               next_obs=next_seq, terminated=bool(term))
            logs.episode(frame=step * repeat, step=step, episode=episode, wall=time.time() - t0, true=true,
                         rewards=None if reward_fn is None else rewards,
                         rewarder_metrics=getattr(reward_fn, "metrics", {}), agent_metrics=metrics)
            episode += 1
            ep = {k: [] for k in ep}
            if step < total_steps and step * repeat >= counters["next_eval"]:  # due now: before a checkpoint here
                last_eval = run_eval()
                log_eval(last_eval)
                counters["next_eval"] += config.eval_every
            if stop["signal"] is not None or step * repeat >= counters["next_ckpt"]:
                while counters["next_ckpt"] <= step * repeat:
                    counters["next_ckpt"] += config.checkpoint_every
                save()  # at an episode boundary, before the next reset draws from the env's RNG
                if stop["signal"] is not None:
                    break
            if step < total_steps:  # none after the last episode: a budget raised on resume resets from the saved state
                obs, _ = env.reset()
        interrupted = stop["signal"] is not None
        final = None
        if not interrupted:
            final = last_eval = run_eval()
            log_eval(final)
            counters["done"] = True
            save()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        bar.close()
        logs.close()
    wall = time.time() - t0
    summary = {"final_eval_return": final, "frames": step * repeat, "episodes": episode, "wall_time": wall,
               "fps": step * repeat / max(wall, 1e-9), "interrupted": interrupted, "last_metrics": metrics,
               "time_split": time_split(times, wall)}
    write_summary(out, summary)
    return summary


def write_summary(out: str, summary: dict[str, Any]) -> None:
    """``<out>/summary.json``, atomically (a reader never sees a torn file)."""
    path = os.path.join(out, "summary.json")
    with open(path + ".tmp", "w") as f:
        json.dump(summary, f, indent=2)
    os.replace(path + ".tmp", path)


def _finished_summary(out: str, counters: dict[str, Any], repeat: int) -> dict[str, Any]:
    """The summary of a run whose final checkpoint is written: its summary.json, or rebuilt from the checkpoint.

    ``already_finished`` tells the caller that nothing was trained (its agent.pt stands, if it has one).
    """
    path = os.path.join(out, "summary.json")
    summary = None
    if os.path.exists(path):
        with open(path) as f, contextlib.suppress(ValueError):
            summary = json.load(f)
    if not summary or summary.get("interrupted") or summary.get("final_eval_return") is None:
        frames, wall = counters["step"] * repeat, counters["wall"]
        summary = {"final_eval_return": counters["last_eval"], "frames": frames, "episodes": counters["episode"],
                   "wall_time": wall, "fps": frames / max(wall, 1e-9), "interrupted": False, "last_metrics": {},
                   "time_split": time_split(counters["times"], wall)}
        write_summary(out, summary)
    return {**summary, "already_finished": True}
