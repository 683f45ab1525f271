"""The ``otil`` command line. Subcommands are thin: parse, call a library function.

Today: ``otil rewards-demo`` (the OT rewarders on a built-in toy task),
``otil presets`` (Table 1 as the rewarders resolve it) and ``otil rl`` (SAC on
the true reward). Imitation, experts, demonstrations, sweeps and reports come
with the next issues.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from otil import __version__


def toy_trajectory(T: int, *, angle: float, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """A point moving at unit speed from the origin in direction ``angle`` (Figure 3's trajectories)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, T)[:, None]
    x = t * np.array([[np.cos(angle), np.sin(angle)]])
    return (x + noise * rng.normal(size=x.shape)).astype(np.float32)


def _rewards_demo(args: argparse.Namespace) -> int:
    from otil.rewards import make_rewarder

    angles = [0.0, 0.1, 0.2, 0.3]
    demos = [toy_trajectory(args.T, angle=a, noise=0.01, seed=i) for i, a in enumerate(angles)]
    agents = {
        "expert-like (angle 0.1)": toy_trajectory(args.T, angle=0.1, noise=0.01, seed=10),
        "wrong way (angle 2.0)": toy_trajectory(args.T, angle=2.0, noise=0.01, seed=11),
        "standing still": np.zeros((args.T, 2), np.float32) + 0.01 * np.random.default_rng(12).normal(size=(args.T, 2)).astype(np.float32),
    }
    presets = args.preset or ["otil", "pwil", "sil", "gwil", "gdtw"]
    print(f"otil {__version__}: OT imitation rewards on a toy task")
    print(f"{len(demos)} expert demos: points moving from the origin at angles {angles} ({args.T} steps each)\n")
    header = f"{'preset':8s}" + "".join(f"{name:>26s}" for name in agents)
    print(header + "\n" + "-" * len(header))
    for preset in presets:
        rewarder = make_rewarder(preset, demos)
        cells = []
        for obs in agents.values():
            r = rewarder(obs)
            cells.append(f"{r.sum():>14.3f} (demo {rewarder.last_info['chosen'][0]})")
        print(f"{preset:8s}" + "".join(f"{c:>26s}" for c in cells))
    print("\nEach cell: the episode's summed imitation reward (higher is closer to the experts) and the")
    print("closest demo. The Wasserstein rewarders rank the expert-like agent first. The Gromov ones")
    print("(gwil, gdtw) compare shapes up to isometry, so a rotated copy of the experts (the wrong-way")
    print("agent) scores as well as the expert-like one: the invariance behind cross-domain imitation.")
    return 0


def _presets(args: argparse.Namespace) -> int:
    from otil.rewards import PRESETS, preset_defaults

    keys = ["preprocessor", "cost", "solver", "squash", "aggregate", "top_k", "scale", "num_demos"]
    print(f"{'preset':8s} " + " ".join(f"{k:>18s}" for k in keys))
    for p in PRESETS:
        d = preset_defaults(p, pixels=args.pixels)
        print(f"{p:8s} " + " ".join(f"{str(d[k]):>18s}" for k in keys))
    return 0


def _rl(args: argparse.Namespace) -> int:
    from otil.train.run import resume_rl, rl

    if args.resume:
        summary = resume_rl(args.resume, progress=not args.no_progress)
        args.out, args.env = args.resume, "resumed run"
    elif not (args.env and args.out):
        raise SystemExit("otil rl: --env and --out are required (or --resume RUN_DIR)")
    else:
        summary = rl(env_id=args.env, obs=args.obs, out=args.out, frames=args.frames, seed=args.seed, hidden_dim=args.hidden_dim,
                     seed_frames=args.seed_frames, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                     device=args.device, progress=not args.no_progress, checkpoint_every=args.checkpoint_every)
    if summary.get("interrupted"):
        print(f"stopped at {summary['frames']} frames; checkpoint saved. Continue with: otil rl --resume {args.out}")
        return 130
    print(f"{args.env}: final evaluation return {summary['final_eval_return']:.1f} after {summary['frames']} frames "
          f"({summary['fps']:.0f} frames/s); run directory {args.out}")
    return 0


def _seeds(text: str) -> list[int]:
    """'0-9' or '0,3,5' -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


def _expert(args: argparse.Namespace) -> int:
    from otil.train.run import expert

    info = expert(env_id=args.env, out=args.out, seeds=_seeds(args.seeds), frames=args.frames,
                  hidden_dim=args.hidden_dim, progress=not args.no_progress)
    for s, r in info["returns"].items():
        print(f"seed {s}: {r:.1f}" + ("  <- best" if int(s) == info["best_seed"] else ""))
    print(f"best run: {info['best_run']}  (make demos: otil demos --expert {info['best_run']} --out demos.npz)")
    return 0


def _demos(args: argparse.Namespace) -> int:
    from otil.train.run import make_demos

    res = make_demos(expert=args.expert, out=args.out, num_demos=args.num, seed=args.seed, pixels=args.pixels,
                     progress=not args.no_progress)
    print(f"wrote {res['num_demos']} demos to {res['path']}: returns " + ", ".join(f"{r:.0f}" for r in res["returns"]))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="otil",
        description="Imitation learning from observations with optimal transport "
        "('A Deeper Look at Optimal Transport for Imitation Learning').",
    )
    parser.add_argument("--version", action="version", version=f"otil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo = sub.add_parser("rewards-demo", help="print the rewards of every preset on a built-in toy task",
                          description="Score three toy agents against four toy expert demonstrations with each "
                          "rewarder preset (Table 1) and print the summed rewards.")
    demo.add_argument("--preset", action="append", help="only this preset (repeatable); default: all")
    demo.add_argument("--T", type=int, default=100, help="steps per trajectory (default 100)")
    demo.set_defaults(func=_rewards_demo)
    rl = sub.add_parser("rl", help="train an agent on the environment's true reward (how experts are made)",
                        description="Reinforcement learning on the true reward: SAC (DMC states), DrQ-v2 (DMC pixels), DQN (Atari). Logs "
                        "eval.csv / train.csv, config.json and agent.pt under --out.")
    rl.add_argument("--env", help="environment id, e.g. dmc:cartpole_swingup")
    rl.add_argument("--obs", choices=["states", "pixels"], default=None,
                    help="observations: states (SAC) or pixels (DrQ-v2; Atari always pixels, DQN)")
    rl.add_argument("--frames", type=int, default=100_000, help="environment frames (steps x action repeat); default 100000")
    rl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    rl.add_argument("--out", help="run directory")
    rl.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its last checkpoint")
    rl.add_argument("--checkpoint-every", type=int, default=50_000, help="frames between checkpoints (default 50000)")
    rl.add_argument("--hidden-dim", type=int, default=None, help="MLP width (paper: 1024; 256 is the CPU preset)")
    rl.add_argument("--seed-frames", type=int, default=None, help="random-action frames before learning (paper: 12000)")
    rl.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations (default 10000)")
    rl.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    rl.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    rl.add_argument("--no-progress", action="store_true", help="no progress bar")
    rl.set_defaults(func=_rl)
    ex = sub.add_parser("expert", help="train several seeds on the true reward and keep the best (Section 4.1)",
                        description="One 'otil rl' run per seed under OUT/seed_<s>; OUT/best.json names the seed with "
                        "the best final evaluation return. Rerunning skips finished seeds and resumes an interrupted one.")
    ex.add_argument("--env", required=True, help="environment id, e.g. dmc:cartpole_swingup")
    ex.add_argument("--seeds", default="0-9", help="seeds, e.g. 0-9 or 0,2,5 (default 0-9, as the paper)")
    ex.add_argument("--frames", type=int, default=200_000, help="frames per seed (default 200000)")
    ex.add_argument("--hidden-dim", type=int, default=None, help="MLP width (paper 1024; 256 for CPU)")
    ex.add_argument("--out", required=True, help="directory for the runs")
    ex.add_argument("--no-progress", action="store_true", help="no progress bar")
    ex.set_defaults(func=_expert)
    dm = sub.add_parser("demos", help="roll out an expert into a demonstration set",
                        description="Roll out the deterministic policy of a finished 'otil rl' run and save a "
                        "lossless, self-describing demo set (.npz): states, actions, true rewards, and frames with --pixels.")
    dm.add_argument("--expert", required=True, help="run directory of the expert (has agent.pt)")
    dm.add_argument("--out", required=True, help="output file, e.g. demos/cartpole_swingup.npz")
    dm.add_argument("--num", type=int, default=10, help="number of demos (default 10, as the paper)")
    dm.add_argument("--seed", type=int, default=1000, help="seed of the first demo's episode (default 1000)")
    dm.add_argument("--pixels", action="store_true", help="also record the 84x84 frames, for pixel-based imitation")
    dm.add_argument("--no-progress", action="store_true", help="no progress bar")
    dm.set_defaults(func=_demos)
    pre = sub.add_parser("presets", help="list the rewarder presets of Table 1 as resolved by otil")
    pre.add_argument("--pixels", action="store_true", help="show the defaults for pixel observations")
    pre.set_defaults(func=_presets)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    if getattr(args, "T", 2) < 2:
        parser.error("--T must be >= 2")
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
