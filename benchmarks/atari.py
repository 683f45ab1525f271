"""DQN and OTIL on Atari on a CPU: which game learns within the machine's budget, then its two curves.

Run (each phase restarts where it stopped: finished runs are skipped, stopped ones resume):
  python benchmarks/atari.py screen  [--games Boxing Pong Freeway] [--frames 500000] [--workers 2]
  python benchmarks/atari.py curves  --game Boxing [--frames 1000000]   # DQN, its demos, then OTIL from them
  python benchmarks/atari.py curves  --game Freeway --expert data/experts/Freeway   # OTIL from a kept expert
  python benchmarks/atari.py table   [--out DIR]

Issue 22 asks for one DQN curve on the true reward and one OTIL curve on a game
where DQN learns within about 1-2M frames on this machine, with demos from that
DQN run. ``screen`` trains DQN on the true reward of each candidate for a short
budget and ``table`` ranks them by how far the best evaluation rose above the
random policy's return, in units of the random policy's spread, per million
frames, next to the frames/s each reached: the evidence for the pick.
``curves`` then trains DQN on the picked game for the full budget, rolls its
greedy policy out into 10 demos (``otil demos``) and trains OTIL from them with
the same backbone, seed and budget. With ``--expert DIR`` (a DQN run kept with
``otil export policy``, as ``data/experts/Freeway`` is) the demos come from that
expert and no DQN run is trained: its curve is the one kept beside it.

The backbone is the paper's DQN (Table 2: Adam at 6.25e-5, batch 64, soft
target updates, one update every 4 agent steps) with a CPU-sized start:
Table 2's 800k random frames and epsilon decay over 1M frames fit runs of tens
of millions of frames, so here learning starts after ``--seed-frames`` (80k:
Dopamine's DQN starts after 20k agent steps) and epsilon decays over
``--eps-frames`` (250k). Each run is its own process at one thread, ``--workers``
at a time, under --out/<game>/<dqn|otil>.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import json
import os
import platform
import subprocess
import sys
from datetime import date

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "src"))

from rewards import _launch, done  # noqa: E402  (one run per process at one thread, logged; finished runs)

#: candidates whose games end by themselves: Pong at 21 points, Boxing and Freeway on a clock. (An untrained
#: greedy Breakout player never presses FIRE, so each of its evaluation episodes runs to ALE's 108k-frame cap:
#: 257 s each on this machine, shared, before any learning.) The 400k-frame screen of 2026-12-18 picked
#: Freeway: 18 at 400k against random play's 0, while Pong and Boxing stayed at or below random
#: (docs/benchmarks.md), so ``curves --game Freeway --frames 1000000`` is the run.
GAMES = ["Boxing", "Pong", "Freeway"]


def _exe() -> str:
    return os.path.join(os.path.dirname(sys.executable), "otil")


def _run(a: argparse.Namespace, game: str, method: str, frames: int) -> list[str] | None:
    """The otil command that starts, resumes or skips (None) the ``method`` run on ``game``."""
    path = os.path.join(a.out, game, method)
    if done(path, frames):
        return None
    verb = "rl" if method == "dqn" else "train"
    if os.path.exists(os.path.join(path, "checkpoint.pt")):
        return [_exe(), verb, "--resume", path, "--frames", str(frames), "--no-progress"]
    cmd = [_exe(), verb, "--env", f"atari:{game}", "--out", path, "--frames", str(frames), "--seed", str(a.seed),
           "--seed-frames", str(a.seed_frames), "--agent", f"eps_frames={a.eps_frames}",
           "--eval-every", str(a.eval_every), "--eval-episodes", str(a.eval_episodes),
           "--checkpoint-every", str(a.eval_every * 5), "--no-progress"]
    if method == "otil":
        cmd += ["--method", "otil", "--demos", os.path.join(a.out, game, "demos.npz")]
    if os.path.isdir(path) and os.listdir(path):
        cmd.append("--overwrite")  # a run that died before its first checkpoint
    return cmd


def _launch_all(a: argparse.Namespace, runs: list[tuple[str, str]], workers: int) -> None:
    """Start or resume the (game, method) runs, ``workers`` at a time; each logs to --out/<game>/<method>.log."""
    todo = [(g, m, c) for g, m in runs if (c := _run(a, g, m, a.frames)) is not None]
    print(f"{len(runs) - len(todo)} of {len(runs)} runs finished; running {len(todo)}, {workers} at a time", flush=True)
    with cf.ThreadPoolExecutor(workers) as pool:
        futures = {pool.submit(_launch, c, os.path.join(a.out, g, f"{m}.log")): f"{g} {m}" for g, m, c in todo}
        for fut in cf.as_completed(futures):
            print(f"{futures[fut]}: exit {fut.result()}", flush=True)


def screen(a: argparse.Namespace) -> None:
    _launch_all(a, [(g, "dqn") for g in a.games], a.workers)


def curves(a: argparse.Namespace) -> None:
    if not a.game:
        raise SystemExit("curves: name the game the screen picked, e.g. --game Boxing")
    if not a.expert:
        _launch_all(a, [(a.game, "dqn")], 1)
    demos = os.path.join(a.out, a.game, "demos.npz")
    if not os.path.exists(demos):
        os.makedirs(os.path.dirname(demos), exist_ok=True)
        code = subprocess.call([_exe(), "demos", "--expert", a.expert or os.path.join(a.out, a.game, "dqn"),
                                "--num", "10", "--out", demos, "--no-progress"])
        if code:
            raise SystemExit(f"otil demos failed ({code})")
    _launch_all(a, [(a.game, "otil")], 1)


def _evals(path: str) -> list[tuple[int, float]]:
    with open(os.path.join(path, "eval.csv")) as f:
        return [(int(r["frame"]), float(r["eval_return"])) for r in csv.DictReader(f)]


def _random(game: str, episodes: int) -> tuple[float, float]:
    """Mean and standard deviation of the uniformly random policy's return (the games' own full length)."""
    from otil.envs import make

    env = make(f"atari:{game}", seed=50_000)
    rets = []
    for i in range(episodes):
        env.reset(seed=50_000 + i)
        total, done = 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            total, done = total + float(r), term or trunc
        rets.append(total)
    return float(np.mean(rets)), float(np.std(rets))


def table(a: argparse.Namespace) -> None:
    print(f"# Atari on CPU, {date.today()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores\n")
    print("| game | method | frames | random (std) | eval return at 25% / 50% / 100% of the run | best | "
          "rise / random std per 1M frames | frames/s |")
    print("|---|---|---:|---:|---|---:|---:|---:|")
    for game in sorted(os.listdir(a.out)):
        methods = [m for m in ("dqn", "otil") if os.path.exists(os.path.join(a.out, game, m, "eval.csv"))]
        if methods:
            mean, std = _random(game, a.random_episodes)  # once per game: both methods are measured against it
        for method in methods:
            path = os.path.join(a.out, game, method)
            ev = _evals(path)
            last = ev[-1][0]
            at = [min(ev, key=lambda e: abs(e[0] - f * last))[1] for f in (0.25, 0.5, 1.0)]
            best = max(r for _, r in ev)
            rise = (best - mean) / max(std, 1.0) / max(last / 1e6, 1e-9)
            fps = "-"
            if os.path.exists(os.path.join(path, "summary.json")):
                with open(os.path.join(path, "summary.json")) as f:
                    fps = f"{json.load(f).get('fps', float('nan')):.0f}"
            print(f"| {game} | {method} | {last} | {mean:.1f} ({std:.1f}) | {' / '.join(f'{x:.1f}' for x in at)} | "
                  f"{best:.1f} | {rise:.1f} | {fps} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("phase", choices=["screen", "curves", "table"])
    p.add_argument("--games", nargs="+", default=GAMES, help="screen: the candidates")
    p.add_argument("--game", help="curves: the game the screen picked")
    p.add_argument("--expert", help="curves: the demos' DQN expert (a run directory); none: train one under --out")
    p.add_argument("--frames", type=int, default=None, help="per run (default: screen 500000, curves 1000000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seed-frames", type=int, default=80_000)
    p.add_argument("--eps-frames", type=int, default=250_000)
    p.add_argument("--eval-every", type=int, default=100_000)
    p.add_argument("--eval-episodes", type=int, default=3)
    p.add_argument("--random-episodes", type=int, default=10, help="table: episodes of the random policy per game")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "out", "atari"))
    a = p.parse_args()
    a.frames = a.frames or (500_000 if a.phase == "screen" else 1_000_000)
    {"screen": screen, "curves": curves, "table": table}[a.phase](a)


if __name__ == "__main__":
    main()
