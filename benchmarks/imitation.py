"""Sample efficiency and time split of imitation from states: otil against pwil, dac and sil.

Run:  python benchmarks/imitation.py [--tasks dmc:cartpole_swingup] [--methods otil pwil dac sil]
                                     [--seeds 0 1 2] [--frames 100000] [--action-repeat 8] [--out DIR]
                                     [--demos dmc:cheetah_run=data/demos/cheetah_run_sac690.npz]

Every method trains on the same backbone (SAC on states), budget, seeds and
exploration (Section 4.2), from the task's demos in data/demos/<task>.npz.
The grid runs as an ``otil sweep`` (one cell after the other by default, or
``--workers`` at a time); a finished cell is not rerun, so the script can be
restarted. At the end it writes the report (curves with 90% bands across
seeds, normalised returns, frames to a normalised 0.9) to --out and
prints the table and each method's split of wall time (environment, acting,
updates, rewarder, evaluation).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from datetime import date

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from otil.experiments.report import find_runs, report  # noqa: E402
from otil.experiments.sweep import sweep  # noqa: E402
from rewards import check_demos, demo_pairs, demos_file  # noqa: E402  (--demos TASK=FILE, shared with rewards.py)

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["dmc:cartpole_swingup"])
    p.add_argument("--methods", nargs="+", default=["otil", "pwil", "dac", "sil"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--action-repeat", type=int, default=None, help="environment action repeat (DMC default 2)")
    p.add_argument("--hidden-dim", type=int, default=256)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed-frames", type=int, default=4000)
    p.add_argument("--eval-every", type=int, default=5000)
    p.add_argument("--backbone", choices=["sac", "ddpg"], default=None, help="state backbone (default sac)")
    p.add_argument("--demos", nargs="+", default=None, metavar="TASK=FILE",
                   help="demo sets other than data/demos/<task>.npz, e.g. dmc:cheetah_run=data/demos/cheetah_run_sac690.npz "
                        "(the set the numbers in docs/benchmarks.md measured before 2026-12-17 used)")
    p.add_argument("--workers", type=int, default=1,
                   help="runs at a time (default 1, each with every core, as docs/benchmarks.md measured)")
    p.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "out", "imitation"))
    a = p.parse_args()
    agent = {"hidden_dim": a.hidden_dim, "lr": a.lr, "seed_frames": a.seed_frames}
    print(f"# imitation benchmark, {date.today()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(f"backbone {(a.backbone or 'sac').upper()} {agent}, action repeat {a.action_repeat or 'default'}, {a.frames} frames, seeds {a.seeds}\n")
    check_demos(p, a.demos, "dmc:cheetah_run=data/demos/cheetah_run_sac690.npz")
    tasks = []
    for task in a.tasks:
        demos = demos_file(a, task)
        if os.path.exists(demos):
            tasks.append(task)
        else:
            print(f"skip {task}: no demos at {demos} (make them with otil expert + otil demos)")
    # one sweep cell per (task, method, seed); finished cells are skipped, interrupted ones resume
    sweep(a.out, grid={"env_id": tasks, "method": a.methods, "seed": a.seeds}, frames=a.frames, demos=demo_pairs(a) or None,
          defaults={"eval_every": a.eval_every, "eval_episodes": 5, "checkpoint_every": a.frames // 4,
                    "action_repeat": a.action_repeat, "agent_overrides": agent, "backbone": a.backbone},
          workers=a.workers, progress=False)
    res = report([a.out], os.path.join(a.out, "report"))
    print("\n" + res["table"] + "\n")
    print("| method | env | act | update | rewarder | eval | other | frames/s |\n|---|---:|---:|---:|---:|---:|---:|---:|")
    splits: dict[str, list] = {}
    for run in find_runs([a.out]):
        if run.finished:  # a stopped run is partial: its split is of its first frames
            with open(os.path.join(run.path, "summary.json")) as f:
                s = json.load(f)
            if s.get("time_split"):
                splits.setdefault(run.method, []).append((s["time_split"], s["fps"]))
    for method, rows in sorted(splits.items()):
        share = {k: 100 * np.mean([r[0][f"{k}_share"] for r in rows]) for k in ("env", "act", "update", "rewarder", "eval", "other")}
        print(f"| {method} | " + " | ".join(f"{share[k]:.1f}%" for k in share) + f" | {np.mean([r[1] for r in rows]):.0f} |")
    print(f"\nreport: {', '.join(res['files'])}")


if __name__ == "__main__":
    main()
