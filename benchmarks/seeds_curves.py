"""Do K seeds trained as one batched computation learn as K separate runs do? (issue 24)

Run:  python benchmarks/seeds_curves.py [--seeds 0 1 2] [--frames 100000] [--hidden 256] [--out DIR]

Trains SAC on dmc:cartpole_swingup's true reward three ways, same settings (hidden H, lr 3e-4, 4000
seed frames, action repeat 2, evaluation every 10k frames over 5 episodes with the deterministic policy):

- ``separate``: one ``otil rl`` run per seed (the reference), one after the other;
- ``batched``: ``otil rl --seeds``, the seeds in one process with one
  :class:`otil.agents.batched.BatchedSAC` (:mod:`otil.train.seeds`), float32;
- ``batched-bf16``: the same with ``--matmul-dtype bfloat16``.

Writes
``<out>/curves.csv`` (variant, seed, frame, eval_return, wall_time) and ``<out>/curves.png`` (mean over
seeds with the seeds' range), and prints the final returns and wall times side by side.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src"))

from otil.train.run import rl  # noqa: E402

ENV = "dmc:cartpole_swingup"


def curves(variant: str, seeds: list[int], frames: int, hidden: int, out: str, every: int) -> list[tuple]:
    """(seed, frame, eval_return, wall_time) rows of ``variant``: ``otil rl`` per seed, or ``otil rl --seeds``."""
    kw = dict(env_id=ENV, frames=frames, hidden_dim=hidden, seed_frames=4000, eval_every=every, eval_episodes=5,
              progress=False, agent_overrides={"lr": 3e-4}, overwrite=True)
    runs = []
    if variant == "separate":
        for s in seeds:
            rl(out=os.path.join(out, f"separate_s{s}"), seed=s, **kw)
            runs.append((s, os.path.join(out, f"separate_s{s}")))
    else:
        group = os.path.join(out, variant)
        rl(out=group, seeds=seeds, matmul_dtype="bfloat16" if variant.endswith("bf16") else "float32", **kw)
        runs = [(s, os.path.join(group, f"seed_{s}")) for s in seeds]
    return [(s, int(r["frame"]), float(r["eval_return"]), float(r["wall_time"]))
            for s, run in runs for r in csv.DictReader(open(os.path.join(run, "eval.csv")))]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--every", type=int, default=10_000, help="frames between evaluations (default 10000)")
    p.add_argument("--variants", nargs="+", default=["separate", "batched", "batched-bf16"])
    p.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", "seeds_curves"))
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    print(f"# {ENV}, SAC hidden {a.hidden}, lr 3e-4, {a.frames} frames, seeds {a.seeds}, "
          f"torch {torch.__version__} ({torch.get_num_threads()} threads)")
    table = []
    for v in a.variants:
        t0 = time.perf_counter()
        rows = curves(v, a.seeds, a.frames, a.hidden, a.out, a.every)
        wall = time.perf_counter() - t0
        table += [(v, *r) for r in rows]
        final = [r[2] for r in rows if r[1] == max(x[1] for x in rows)]
        print(f"{v}: final {np.mean(final):.1f} (seeds {', '.join(f'{x:.0f}' for x in final)}), {wall / 60:.1f} min",
              flush=True)
    with open(os.path.join(a.out, "curves.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "seed", "frame", "eval_return", "wall_time"])
        w.writerows(table)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for v in a.variants:
        frames = sorted({r[2] for r in table if r[0] == v})
        by = np.array([[r[3] for r in table if r[0] == v and r[2] == fr] for fr in frames])
        ax.plot(frames, by.mean(1), label=f"{v} (mean of {by.shape[1]})")
        ax.fill_between(frames, by.min(1), by.max(1), alpha=0.2)
    ax.set(xlabel="frames", ylabel="evaluation return (band: the seeds' range)", title=f"{ENV}, SAC hidden {a.hidden}")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "curves.png"), dpi=120)
    print(f"wrote {a.out}/curves.csv and curves.png")


if __name__ == "__main__":
    main()
