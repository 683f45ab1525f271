"""Sweep overhead: 8 tiny runs through ``otil sweep`` against the same 8 ``otil train`` commands by hand.

Run:  python benchmarks/sweep_overhead.py [--runs 8] [--workers 2] [--frames 2000] [--repeats 2]

"By hand" is what a user would type without otil sweep: the 8 ``otil train``
commands, ``--workers`` at a time (as ``xargs -P``), each with one torch
thread per core share (OMP_NUM_THREADS). The sweep runs the same 8 cells with
the same parallelism on the local engine. Both are timed end to end (process
start-up, imports and the sweep's bookkeeping included) in alternating order,
``--repeats`` times each; the script prints each wall time and the ratio of
the medians (goal: at most 1.2).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import date

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
DEMOS = os.path.join(ROOT, "data", "demos", "cartpole_swingup.npz")
OTIL = [sys.executable, "-m", "otil.cli"]


def run_args(frames: int) -> list[str]:
    return ["--frames", str(frames), "--eval-every", str(frames // 2), "--eval-episodes", "1",
            "--checkpoint-every", str(frames), "--agent", "hidden_dim=64", "--agent", "seed_frames=500",
            "--agent", "batch_size=64"]


def by_hand(out: str, *, runs: int, workers: int, frames: int) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": str(max(1, (os.cpu_count() or 1) // workers))}

    def one(seed: int) -> None:
        cmd = OTIL + ["train", "--env", "dmc:cartpole_swingup", "--demos", DEMOS, "--seed", str(seed),
                      "--out", os.path.join(out, f"s{seed}"), "--no-progress", *run_args(frames)]
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)

    t = time.perf_counter()
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(one, range(runs)))
    return time.perf_counter() - t


def by_sweep(out: str, *, runs: int, workers: int, frames: int) -> float:
    cmd = OTIL + ["sweep", "--out", out, "--grid", "env=dmc:cartpole_swingup", f"seed=0-{runs - 1}",
                  "--workers", str(workers), "--no-progress", *run_args(frames)]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=8)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--frames", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=2)
    a = p.parse_args()
    hand, sweep = [], []
    for i in range(a.repeats):
        for name, fn, times in (("by hand", by_hand, hand), ("otil sweep", by_sweep, sweep)):
            out = tempfile.mkdtemp(prefix="otil-bench-")
            try:
                times.append(fn(out, runs=a.runs, workers=a.workers, frames=a.frames))
            finally:
                shutil.rmtree(out, ignore_errors=True)
            print(f"repeat {i}: {name:10s} {times[-1]:6.1f} s", flush=True)
    med = lambda x: sorted(x)[len(x) // 2]  # noqa: E731
    print(f"\n{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {date.today()}: {a.runs} runs of "
          f"{a.frames} frames, {a.workers} at a time")
    print(f"| | wall (median of {a.repeats}) |\n|---|---:|\n| by hand | {med(hand):.1f} s |\n"
          f"| otil sweep | {med(sweep):.1f} s |\n| ratio sweep / by hand | {med(sweep) / med(hand):.2f} |")


if __name__ == "__main__":
    main()
