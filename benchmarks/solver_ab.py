"""A/B of the Sinkhorn iteration file in one process: an earlier `otil/ot/_stabilized.py` against the current one.

Run:  git show REV:src/otil/ot/_stabilized.py > /tmp/old_stabilized.py
      python benchmarks/solver_ab.py /tmp/old_stabilized.py [--reps 15]

One `make_rewarder("otil", ...)` call on a synthetic problem like benchmarks/rewarder.py's headline (agent seed 0,
demos seeds 1-10) and on each of
the cartpole, walker and cheetah demo sets (demo 0 as the agent), with the old file's `_solve` and the current one
swapped in turn into `otil.ot.sinkhorn`, and ROT's loop (benchmarks/rewarder.py's `rot_loop`) beside them; the
fastest and the median of ``--reps`` interleaved calls, and the ratios.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))
sys.path.insert(0, HERE)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old", help="an earlier otil/ot/_stabilized.py")
    p.add_argument("--reps", type=int, default=15)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    import otil.ot.sinkhorn  # noqa: F401  (the module, not the function otil.ot exports under that name)
    from otil.data import load_demos
    from otil.experiments.grid import DEMO_DIR
    from otil.ot import _stabilized as new
    from otil.rewards import make_rewarder
    from rewarder import rot_loop, trajectory

    sk = sys.modules["otil.ot.sinkhorn"]
    spec = importlib.util.spec_from_file_location("old_stabilized", args.old)
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    old_solve = old._solve

    def solve_as_now(*a, init_beta=None, **k):  # a file from before the warm start (2026-12-24): 5 results, cold
        assert init_beta is None, "the rewarder here solves cold (warm_start=False)"
        out = old_solve(*a, **k)
        return out if len(out) == 6 else (*out, None)

    old._solve = solve_as_now
    cases = {"synthetic": (trajectory(500, 24, 0), [trajectory(500, 24, i + 1) for i in range(10)])}
    for task in ("cartpole_swingup", "walker_walk", "cheetah_run"):
        obs = [np.asarray(o, np.float32) for o in load_demos(os.path.join(DEMO_DIR, f"{task}.npz")).observations]
        cases[task] = (obs[0], obs[1:])
    print("| problem | ROT loop (ms) | old (ms) | new (ms) | new / old, fastest (median) | ROT / new | iterations old, new |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, (agent, demos) in cases.items():
        rw = make_rewarder("otil", demos, warm_start=False)
        t: dict[str, list[float]] = {"rot": [], "old": [], "new": []}
        its = {}
        for _ in range(args.reps):
            t0 = time.perf_counter()
            rot_loop(agent, demos)
            t["rot"].append(time.perf_counter() - t0)
            for which, mod in (("old", old), ("new", new)):
                sk._solve = mod._solve
                t0 = time.perf_counter()
                rw(agent)
                t[which].append(time.perf_counter() - t0)
                its[which] = rw.last_info["iterations"]
        sk._solve = new._solve
        m = {k: 1e3 * min(v) for k, v in t.items()}
        med = {k: statistics.median(v) for k, v in t.items()}
        print(f"| {name} | {m['rot']:.1f} | {m['old']:.1f} | {m['new']:.1f} | {m['new'] / m['old']:.3f} "
              f"({med['new'] / med['old']:.3f}) | {m['rot'] / m['new']:.2f}x | {its['old']}, {its['new']} |")


if __name__ == "__main__":
    main()
