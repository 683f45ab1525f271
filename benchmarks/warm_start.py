"""Sinkhorn warm-started from the previous episode's potentials against cold solves, through the otil rewarder.

Run:  python benchmarks/warm_start.py [--reps 5] [--threads 1]

With ``warm_start=True`` (the Atari default) the rewarder keeps each demo's column potentials of its last solve and
starts the next episode's solve from them (`otil.ot._stabilized._warm_kernel`); ``warm_start=False`` (the DMC
default, chosen by this script's numbers) starts every solve from two c-transforms. A warm start
timed on one episode called again would start at its own fixed point, so each rewarder here scores a sequence of
different agent episodes, alternating, and never the same one twice in a row:

- each shipped states demo set: demos 0 and 1 as two agent episodes against the other demos (an agent near the
  expert, as late in training);
- the synthetic problem of benchmarks/rewarder.py's headline (10 demos x 500 steps x 24): agent trajectories of
  unrelated random seeds (an agent that changes completely from one episode to the next: the pessimistic case).

The ``otil`` preset (agent standard-scaling refreshed every episode, so the costs change between episodes too).
Prints the median and fastest call after each rewarder's first (which is cold for both), the Sinkhorn iterations
(the most of any demo), and the largest reward difference to a cold solve at tol 1e-6, relative to the largest
reward. The Atari case (episodes of 2,042 steps) is in benchmarks/atari_rewarder.py.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import warnings
from datetime import date

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--reps", type=int, default=5, help="passes over each case's sequence of agent episodes")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = p.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    from otil.data import load_demos
    from otil.experiments.grid import DEMO_DIR
    from otil.rewards import make_rewarder
    from rewarder import trajectory

    cases = {"synthetic (unrelated agent seeds 1000-1002, demos seeds 0-9)":
             ([trajectory(500, 24, 1000 + k) for k in range(3)], [trajectory(500, 24, i) for i in range(10)])}
    for f in sorted(os.listdir(DEMO_DIR)):
        obs = [np.asarray(o, np.float32) for o in load_demos(os.path.join(DEMO_DIR, f)).observations]
        cases[f"{f[:-4]} (demos 0, 1 against the other {len(obs) - 2})"] = (obs[:2], obs[2:])
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} ({args.threads} thread), "
          f"date {date.today()}\n")
    print("| demos | cold (ms), median (fastest) | warm (ms), median (fastest) | speed-up (median) | iterations cold | "
          "warm | largest reward difference to tol 1e-6, cold | warm |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    warnings.simplefilter("ignore")
    for name, (agents, demos) in cases.items():
        refs = []
        for a in agents:  # the same rolling statistics as the sequence's own calls: a fresh rewarder per agent
            ref = make_rewarder("otil", demos, tol=1e-6, max_iter=50_000, warm_start=False)
            refs.append(ref(a))
        rw = {False: make_rewarder("otil", demos, warm_start=False), True: make_rewarder("otil", demos, warm_start=True)}
        times: dict[bool, list[float]] = {False: [], True: []}
        iters: dict[bool, list[int]] = {False: [], True: []}
        gap = {False: 0.0, True: 0.0}
        first = True
        for _ in range(args.reps):
            for a, ref in zip(agents, refs):
                for warm in (False, True):
                    t0 = time.perf_counter()
                    r = rw[warm](a)
                    dt = time.perf_counter() - t0
                    if not first:
                        times[warm].append(dt)
                        iters[warm].append(int(rw[warm].last_info["iterations"]))
                        gap[warm] = max(gap[warm], float(np.abs(r - ref).max() / np.abs(ref).max()))
                first = False
        med = {k: 1e3 * statistics.median(v) for k, v in times.items()}
        fast = {k: 1e3 * min(v) for k, v in times.items()}
        print(f"| {name} | {med[False]:.1f} ({fast[False]:.1f}) | {med[True]:.1f} ({fast[True]:.1f}) "
              f"| **{med[False] / med[True]:.2f}x** | {statistics.median(iters[False]):.0f} "
              f"| {statistics.median(iters[True]):.0f} | {gap[False]:.1e} | {gap[True]:.1e} |", flush=True)


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    main()
