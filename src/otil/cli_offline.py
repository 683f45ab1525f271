"""The offline commands of ``otil``: ``otil label`` (a dataset's rewards from an otil reward)."""

from __future__ import annotations

import argparse
from typing import Any


def _add_label(sub: Any) -> None:
    """The ``otil label`` subcommand."""
    lb = sub.add_parser(
        "label", help="relabel an offline dataset's rewards with any otil reward against demos (OTR)",
        description="Score every episode of an offline dataset against demonstrations with a rewarder preset "
        "(the otr preset by default: OTR, Luo et al. 2023) and write a copy whose rewards are the new ones, with "
        "the true rewards kept beside them (infos/true_reward) and a record of what labelled it (the resolved "
        "rewarder, the demos' sha256, the otil version). Datasets: D4RL-style HDF5 files (observations, actions, "
        "rewards, terminals, timeouts, next_observations), or local Minari datasets by id (nothing is "
        "downloaded). The reward of transition (o_t, a_t, o_t+1) scores o_t+1, as in training.",
        epilog="examples:\n"
        "  otil label --dataset walker_medium.hdf5 --demos data/demos/walker_walk.npz --out walker_otr.hdf5\n"
        "  otil label --dataset otil/walker/medium-v0 --demos walker.npz --out otil/walker/medium-pwil-v0 \\\n"
        "      --preset pwil\n"
        "  otil label ... --preset otil --set scale=30 --set top_k=1   # any preset, any override")
    lb.add_argument("--dataset", required=True, help="an .hdf5 file or a local Minari dataset id")
    lb.add_argument("--demos", required=True, help="otil demo set (.npz) of the same task")
    lb.add_argument("--out", required=True, help="the labelled copy: an .hdf5 path, or a Minari id for a Minari input")
    lb.add_argument("--preset", default="otr", help="rewarder preset (default otr; any of otil presets)")
    lb.add_argument("--set", action="append", metavar="KEY=VALUE", dest="overrides",
                    help="a reward override (cost, solver, squash, scale, top_k, ...), repeatable")
    lb.add_argument("--env", help="the demos' environment id, checked against the demo file")
    lb.add_argument("--device", default="cpu", help="torch device for the rewarder")
    lb.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refused)")
    lb.add_argument("--no-progress", action="store_true", help="no progress bar")
    lb.set_defaults(func=_label, subparser=lb)


def _label(args: argparse.Namespace) -> int:
    from otil.commands import _agent_pairs
    from otil.offline import label_dataset

    overrides = _agent_pairs(args.overrides, "label")
    res = label_dataset(args.dataset, demos=args.demos, out=args.out, preset=args.preset, overrides=overrides,
                        env_id=args.env, overwrite=args.overwrite, progress=not args.no_progress, device=args.device)
    print(f"labelled {res['episodes']} episodes ({res['steps']} steps) with {args.preset} in {res['seconds']:.1f} s "
          f"({res['steps_per_s']:.0f} steps/s): {res['out']}")
    return 0
