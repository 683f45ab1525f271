"""Labelling speed: steps per second of ``otil label`` with each preset, on a synthetic D4RL-style dataset.

Run:  python benchmarks/label.py [--episodes 40] [--presets otr otil pwil temporal_ot] [--threads 1]

The dataset: ``--episodes`` noisy copies of the shipped cartpole_swingup demos (500 steps each, 5-d states),
labelled against the 10 shipped demos. Prints one row per preset: episodes, steps, seconds, steps/s, and the
time to label a 1M-step dataset at that rate.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def make_dataset(path: str, episodes: int, seed: int = 0) -> int:
    import h5py
    import numpy as np

    from otil.data import load_demos
    from otil.data.shipped import SHIPPED_DEMOS

    demos = load_demos(SHIPPED_DEMOS)
    rng = np.random.default_rng(seed)
    obs, nxt, term, tout = [], [], [], []
    for i in range(episodes):
        o = demos.observations[i % len(demos)] + 0.2 * rng.normal(size=demos.observations[0].shape).astype(np.float32)
        T = len(o) - 1
        obs.append(o[:-1]), nxt.append(o[1:]), term.append(np.zeros(T, bool)), tout.append(np.arange(T) == T - 1)
    n = sum(len(x) for x in obs)
    with h5py.File(path, "w") as f:
        f["observations"], f["next_observations"] = np.concatenate(obs), np.concatenate(nxt)
        f["actions"], f["rewards"] = np.zeros((n, 1), np.float32), np.zeros(n, np.float32)
        f["terminals"], f["timeouts"] = np.concatenate(term), np.concatenate(tout)
    return n


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--presets", nargs="+", default=["otr", "otil", "pwil", "temporal_ot"])
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = p.parse_args(argv)
    import warnings

    import torch

    from otil.data.shipped import SHIPPED_DEMOS
    from otil.offline import label_dataset

    if args.threads:
        torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "d.hdf5")
        steps = make_dataset(src, args.episodes)
        print(f"| preset | episodes | steps | seconds | steps/s | 1M steps would take |\n|---|---:|---:|---:|---:|---:|")
        for preset in args.presets:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = label_dataset(src, demos=SHIPPED_DEMOS, out=os.path.join(tmp, f"{preset}.hdf5"), preset=preset,
                                    progress=False)
            print(f"| {preset} | {res['episodes']} | {res['steps']} | {res['seconds']:.1f} | {res['steps_per_s']:.0f} "
                  f"| {1e6 / res['steps_per_s'] / 60:.0f} min |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
