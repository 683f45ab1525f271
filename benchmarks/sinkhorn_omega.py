"""The otil preset's rewarder with omega raised from the convergence rate (the default) against a fixed omega.

Run:  python benchmarks/sinkhorn_omega.py [--reps 7] [--threads 1]

For each shipped demo set (demo 0 as the agent, the other demos as demos) and a synthetic problem like
benchmarks/rewarder.py's headline (`trajectory`, agent seed 0, demos seeds 1-10; the headline's are 1000 and
0-9): one `make_rewarder("otil", ...)` call with `otil.ot._stabilized._ADAPT` off (omega fixed at 1.7, as
before 2026-12-21) and on, interleaved, the fastest of ``--reps`` calls each; the solver iterations
(the most any demo needed); and each reward's largest difference to a tight solve
(tol 1e-6), relative to the largest reward. Prints a Markdown table with the speed ratio.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings
from datetime import date

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=7)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    from otil.data import load_demos
    from otil.experiments.grid import DEMO_DIR
    from otil.ot import _stabilized
    from otil.rewards import make_rewarder
    from rewarder import trajectory

    cases = {"synthetic (agent seed 0, demos seeds 1-10)": (trajectory(500, 24, 0), [trajectory(500, 24, i + 1) for i in range(10)])}
    for f in sorted(os.listdir(DEMO_DIR)):
        obs = [np.asarray(o, np.float32) for o in load_demos(os.path.join(DEMO_DIR, f)).observations]
        cases[f[:-4]] = (obs[0], obs[1:])
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} ({args.threads} thread), "
          f"date {date.today()}\n")
    print("| demos | fixed omega (ms) | raised omega (ms) | speed-up | iterations (most of any demo), fixed | raised "
          "| largest reward difference to tol 1e-6, fixed | raised |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    warnings.simplefilter("ignore")
    for name, (agent, demos) in cases.items():
        ref = make_rewarder("otil", demos, tol=1e-6, max_iter=50_000)(agent)
        times: dict[bool, list[float]] = {False: [], True: []}
        info: dict[bool, tuple[int, float]] = {}
        for _ in range(args.reps):
            for flag in (False, True):
                _stabilized._ADAPT = flag
                rw = make_rewarder("otil", demos, warm_start=False)
                t0 = time.perf_counter()
                r = rw(agent)
                times[flag].append(time.perf_counter() - t0)
                info[flag] = (int(rw.last_info["iterations"]), float(np.abs(r - ref).max() / np.abs(ref).max()))
        t = {k: 1e3 * min(v) for k, v in times.items()}
        print(f"| {name} | {t[False]:.1f} | {t[True]:.1f} | **{t[False] / t[True]:.2f}x** | {info[False][0]} | {info[True][0]} "
              f"| {info[False][1]:.1e} | {info[True][1]:.1e} |")
    _stabilized._ADAPT = True


if __name__ == "__main__":
    sys.path.insert(0, HERE)
    main()
