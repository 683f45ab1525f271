"""Total frames/s of K seeds, the whole tool: ``otil rl --seeds`` (one process) against K ``otil rl`` processes.

Run:  python benchmarks/seeds_throughput.py [--ks 1 4 10] [--frames 6000] [--hidden 256] [--out DIR]

Each side trains SAC on dmc:cartpole_swingup's true reward from scratch, K seeds of ``--frames`` frames
each (1000 seed frames, one evaluation episode at the start and the end), logs, checkpoints and all:
what a user's runs cost, start-up included. Separate processes start together with
``cores // K`` torch threads each (at least 1); the batched process gets every core. Prints total
frames/s (K x frames over the wall time of the whole side) and the ratio, batched over separate; run it
on an otherwise idle machine. ``benchmarks/throughput.py --seeds-only`` times the training loop alone.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def command(out: str, frames: int, hidden: int, seeds: str | None, seed: int, dtype: str | None) -> list[str]:
    cmd = [sys.executable, "-m", "otil", "rl", "--env", "dmc:cartpole_swingup", "--frames", str(frames),
           "--hidden-dim", str(hidden), "--seed-frames", "1000", "--eval-every", str(frames), "--eval-episodes", "1",
           "--checkpoint-every", str(frames), "--out", out, "--no-progress", "--overwrite"]
    cmd += ["--seeds", seeds] if seeds else ["--seed", str(seed)]
    return cmd + (["--matmul-dtype", dtype] if dtype else [])


def run_side(cmds: list[list[str]], threads: int) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
           "PYTHONPATH": os.path.join(ROOT, "src")}
    t0 = time.perf_counter()
    procs = [subprocess.Popen(c, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for c in cmds]
    for p, c in zip(procs, cmds):
        if p.wait() != 0:
            raise SystemExit(f"{' '.join(c)} failed: {p.stderr.read().decode()[-2000:]}")
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ks", nargs="+", type=int, default=[1, 4, 10])
    p.add_argument("--frames", type=int, default=6000, help="frames per seed (default 6000)")
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "out", "seeds_throughput"))
    a = p.parse_args()
    cores = os.cpu_count() or 1
    print(f"# seeds throughput, the whole tool: {platform.processor() or platform.machine()}, {cores} cores, "
          f"SAC hidden {a.hidden}, {a.frames} frames per seed, dmc:cartpole_swingup")
    print("| K | K processes (frames/s) | otil rl --seeds | ratio | --seeds, bf16 products | ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    for k in a.ks:
        shutil.rmtree(a.out, ignore_errors=True)
        total = k * a.frames
        sep = run_side([command(os.path.join(a.out, f"sep{s}"), a.frames, a.hidden, None, s, None) for s in range(k)],
                       max(cores // k, 1))
        seeds = f"0-{k - 1}" if k > 1 else "0"
        bat = run_side([command(os.path.join(a.out, "group"), a.frames, a.hidden, seeds, 0, None)], cores)
        bf = run_side([command(os.path.join(a.out, "group_bf16"), a.frames, a.hidden, seeds, 0, "bfloat16")], cores)
        print(f"| {k} | {total / sep:.0f} | {total / bat:.0f} | {sep / bat:.2f}x | {total / bf:.0f} | {sep / bf:.2f}x |",
              flush=True)


if __name__ == "__main__":
    main()
