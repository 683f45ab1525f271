"""The ``otil`` command line. Subcommands are thin: parse, call a library function.

``otil quickstart`` (the main job: imitation on the shipped demos),
``otil train`` (imitation, any method and override), ``otil eval``,
``otil sweep`` (grids and the paper's suites, local or Ray), ``otil report``,
``otil figure`` (Figures 2 and 3), ``otil rl`` / ``otil expert`` / ``otil demos`` (experts and
their demonstrations), ``otil rewards-demo`` and ``otil presets`` (the
rewarders on a toy task, and Table 1 as resolved).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from otil import __version__

DEFAULT_FRAMES = 100_000  # otil rl / otil train budget when --frames is not given


class _Help(argparse.HelpFormatter):
    """Wraps prose as argparse's default formatter does, and keeps indented lines (the examples) as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        import textwrap

        return "\n".join(indent + line if not line or line.startswith(" ") else
                         textwrap.fill(line, width, initial_indent=indent, subsequent_indent=indent)
                         for line in text.splitlines())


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

    keys = ["preprocessor", "cost", "solver", "squash", "aggregate", "top_k", "scale", "num_demos", "mask",
            "context", "reward_norm"]
    print(f"{'preset':16s} " + " ".join(f"{k:>17s}" for k in keys))
    for p in PRESETS:
        d = preset_defaults(p, pixels=args.pixels)
        mask = f"band {d['mask_width']}" if d["mask"] == "band" else "none"
        print(f"{p:16s} " + " ".join(f"{str(mask if k == 'mask' else d[k]):>17s}" for k in keys))
    return 0


def _rl(args: argparse.Namespace) -> int:
    from otil.train.run import resume_rl, rl

    if args.resume:
        _check_resume_flags(args)
        summary = resume_rl(args.resume, frames=args.frames, progress=not args.no_progress, device=args.device)
        args.out, args.env = args.resume, "resumed run"
    elif not (args.env and args.out):
        raise SystemExit("otil rl: --env and --out are required (or --resume RUN_DIR)")
    else:
        summary = rl(env_id=args.env, out=args.out, frames=DEFAULT_FRAMES if args.frames is None else args.frames,
                     seed=args.seed, progress=not args.no_progress, overwrite=args.overwrite, **_seeds_kwargs(args),
                     **_wandb_kwargs(args), **_rl_kwargs(args, "rl"))
    if summary.get("interrupted"):
        print(f"stopped at {summary['frames']} frames; checkpoint saved. Continue with: otil rl --resume {args.out}")
        return 130
    if "seeds" in summary:
        _print_seeds(summary)
        return 0
    print(f"{args.env}: final evaluation return {summary['final_eval_return']:.1f} after {summary['frames']} frames "
          f"({summary['fps']:.0f} frames/s); run directory {args.out}")
    return 0


def _seeds_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``seeds`` and ``matmul_dtype`` of ``otil rl`` / ``otil train`` (none without --seeds)."""
    if args.seeds is None:
        if args.matmul_dtype is not None:
            raise ValueError("--matmul-dtype sets the products of a batched group of seeds; add --seeds")
        return {}
    if args.seed != 0:
        raise ValueError("give --seed (one run) or --seeds (several in one process), not both")
    return {"seeds": _seeds(args.seeds), "matmul_dtype": args.matmul_dtype or "float32"}


def _seeds_flags(parser: argparse.ArgumentParser) -> None:
    """--seeds and --matmul-dtype of ``otil rl`` and ``otil train``."""
    parser.add_argument("--seeds", default=None, metavar="SEEDS",
                        help="train these seeds (e.g. 0-9 or 0,2,5) in one process as one batched computation, each "
                        "a run of its own under OUT/seed_<s> (SAC from states; several times the frames/s of one run "
                        "per seed on a CPU, docs/benchmarks.md). --resume OUT continues them all")
    parser.add_argument("--matmul-dtype", choices=["float32", "bfloat16"], default=None,
                        help="with --seeds: the hidden layers' products in float32 (default) or bfloat16 (faster on "
                        "CPUs with AMX and on GPUs; weights, gradients and Adam stay float32)")


def _wandb_flags(parser: argparse.ArgumentParser) -> None:
    """--wandb and its settings (``otil rl``, ``otil train``, ``otil sweep``; :mod:`otil.train.wandb_log`)."""
    parser.add_argument("--wandb", action="store_true",
                        help="also log to Weights & Biases (TensorBoard's scalars and the evaluation videos; "
                        "WANDB_MODE=offline logs without a network); pip install 'otil[wandb]'")
    parser.add_argument("--wandb-project", default=None, help="with --wandb: the W&B project (default otil)")
    parser.add_argument("--wandb-group", default=None, help="with --wandb: the W&B group (a sweep: its directory's name)")
    if parser.prog.split()[-1] != "sweep":
        parser.add_argument("--wandb-name", default=None, help="with --wandb: the W&B run's name (default: the run "
                            "directory's name)")


def _wandb_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``wandb`` settings of --wandb (none without it; its settings alone are refused)."""
    keys = {"project": args.wandb_project, "group": args.wandb_group, "name": getattr(args, "wandb_name", None)}
    if not args.wandb:
        if any(v is not None for v in keys.values()):
            raise ValueError("--wandb-project / --wandb-group / --wandb-name set up W&B logging; add --wandb")
        return {}
    return {"wandb": {k: v for k, v in keys.items() if v is not None} or {"project": "otil"}}


def _config_flag(parser: argparse.ArgumentParser) -> None:
    """--config of ``otil rl`` and ``otil train`` (:mod:`otil.cli_config`)."""
    parser.add_argument("--config", metavar="FILE",
                        help="settings from a JSON, YAML or TOML file, under the flags given here: the flags by name "
                        "(hidden-dim: 256, agent: {tau: 0.005}), or a run's own config.json, which starts that run "
                        "again (add --seed N for another seed)")


def _print_seeds(summary: dict) -> None:
    for s, run, one in zip(summary["seeds"], summary["runs"], summary["summaries"]):
        extra = f", normalised {one['normalized_return']:.2f}" if one.get("normalized_return") is not None else ""
        print(f"seed {s}: final evaluation return {one['final_eval_return']:.1f}{extra}  ({run})")
    print(f"{len(summary['seeds'])} seeds, mean {summary['final_eval_return']:.1f}, {summary['frames']} frames each, "
          f"{summary['fps']:.0f} frames/s in all; otil report --runs {summary['out']} draws them")


def _rl_flags(parser: argparse.ArgumentParser) -> None:
    """The backbone, observation, device, evaluation and checkpoint flags of ``otil rl`` and ``otil expert``."""
    parser.add_argument("--obs", choices=["states", "pixels"], default=None,
                        help="observations: states (SAC) or pixels (DrQ-v2; Atari always pixels, DQN)")
    parser.add_argument("--backbone", choices=BACKBONE_CHOICES, default=None, help=BACKBONE_HELP)
    parser.add_argument("--hidden-dim", type=int, default=None, help="MLP width (paper: 1024; 256 is the CPU preset)")
    parser.add_argument("--seed-frames", type=int, default=None, help="random-action frames before learning (paper: 12000)")
    parser.add_argument("--lr", type=float, default=None, help="learning rate (default 1e-4)")
    parser.add_argument("--batch-size", type=int, default=None, help="mini-batch size (default 256)")
    parser.add_argument("--agent", action="append", metavar="KEY=VALUE", help="any other backbone setting, e.g. update_every=1")
    parser.add_argument("--action-repeat", type=int, default=None, help="frames per agent step (DMC default 2)")
    parser.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations (default 10000)")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    parser.add_argument("--checkpoint-every", type=int, default=50_000, help="frames between checkpoints (default 50000)")
    parser.add_argument("--device", default=None, help="torch device, e.g. cpu (default) or cuda; with --resume: the "
                        "run's own unless given")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _rl_kwargs(args: argparse.Namespace, command: str) -> dict[str, Any]:
    """``rl()`` keyword arguments from the flags of :func:`_rl_flags`."""
    agent = {k: v for k, v in (("lr", args.lr), ("batch_size", args.batch_size)) if v is not None}
    agent.update(_agent_pairs(args.agent, command))
    return {"obs": args.obs, "hidden_dim": args.hidden_dim, "seed_frames": args.seed_frames, "agent_overrides": agent,
            "backbone": args.backbone, "env_kwargs": {} if args.action_repeat is None else {"action_repeat": args.action_repeat},
            "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
            "checkpoint_every": args.checkpoint_every, "device": args.device or "cpu"}


def _seeds(text: str) -> list[int]:
    """'0-9' or '0,3,5' -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


def _expert(args: argparse.Namespace) -> int:
    from otil.train.expert import expert

    if args.demos < 0:
        raise SystemExit("otil expert: --demos must be 0 (none) or a number of demos")
    kw = _rl_kwargs(args, "expert")
    if args.device is None:  # new seeds: rl's default (cpu); resumed seeds: the device each was started on
        kw.pop("device")
    info = expert(env_id=args.env, out=args.out, seeds=_seeds(args.seeds), frames=args.frames,
                  progress=not args.no_progress, demos=args.demos, demos_out=args.demos_out, pixels=args.pixels,
                  overwrite_demos=args.overwrite_demos, **kw)
    for s, r in info["returns"].items():
        print(f"seed {s}: {r:.1f}" + ("  <- best" if int(s) == info["best_seed"] else ""))
    print(f"best run: {info['best_run']} ({info['backbone']}, {info['frames']} frames)")
    if "demos" in info:
        d = info["demos"]
        print(f"wrote {d['num_demos']} demos to {d['path']}: mean return {d['mean_return']:.1f}")
    else:
        print(f"make demos: otil demos --expert {info['best_run']} --out demos.npz")
    return 0


def _demos(args: argparse.Namespace) -> int:
    from otil.train.expert import make_demos

    res = make_demos(expert=args.expert, out=args.out, num_demos=args.num, seed=args.seed, pixels=args.pixels,
                     progress=not args.no_progress, overwrite=args.overwrite)
    print(f"wrote {res['num_demos']} demos to {res['path']}: returns " + ", ".join(f"{r:.0f}" for r in res["returns"]))
    return 0


def _agent_pairs(pairs: list[str] | None, command: str) -> dict[str, object]:
    """``--agent KEY=VALUE`` flags -> backbone overrides, values typed ('3' -> 3, '1e-4' -> 1e-4, 'true' -> True)."""
    from otil.experiments.sweep import parse_value

    agent: dict[str, object] = {}
    for kv in pairs or []:
        key, sep, val = kv.partition("=")
        if not sep:
            raise SystemExit(f"otil {command}: --agent takes KEY=VALUE, got {kv!r}")
        agent[key.replace("-", "_")] = parse_value(val)
    return agent


BACKBONE_CHOICES = ("sac", "ddpg", "drqv2", "dqn")
BACKBONE_HELP = ("RL backbone (default: by observations). States: sac (default) or ddpg (DrQ-v2's DDPG on states, "
                 "noise std linear(1, 0.1) over 1M agent steps, DrQ-v2's unit: 2M frames at repeat 2; Table 2); pixels: "
                 "drqv2 (the same noise over 500k agent steps); Atari: dqn")

#: rewarder overrides as flags: flag -> make_rewarder name
REWARD_FLAGS = {
    "preprocessor": ("preprocessor", str, "f_phi: identity, expert_standardize, agent_standardize, discriminator, "
                     "target_encoder, encoder, random_encoder (Fig. 8, 9)"),
    "cost": ("cost", str, "cosine, euclidean, sqeuclidean (Fig. 7)"),
    "solver": ("solver", str, "sinkhorn, emd, greedy, gw, gdtw, soft_dtw, dtw, identity (Fig. 10), nearest "
               "(Min-Distance), orca (ordered coverage)"),
    "squash": ("squash", str, "linear or exp (Fig. 12)"),
    "aggregate": ("aggregate", str, "mean, argmax, topk, concat"),
    "top-k": ("top_k", int, "K of the top-K aggregate (Fig. 11; default 3 states, 1 pixels/Atari)"),
    "scale": ("scale", float, "reward scale alpha (default 10 states, 200 pixels, 1000 Atari)"),
    "beta": ("beta", float, "beta of the exp squashing (PWIL: 5)"),
    "eps": ("eps", float, "entropic regularisation (sinkhorn, gw; in [1e-4, 1e3]): absolute by default, as "
            "POT's reg (the paper's 0.01 suits the cosine cost, in [0, 2]); with --eps-mode relative, times the "
            "episode's largest cost. soft_dtw / gdtw: the temperature; orca: tau (1)"),
    "eps-mode": ("eps_mode", str, "absolute (default) or relative: what sinkhorn's eps is relative to; relative "
                 "suits the euclidean cost, whose scale varies by task (10-18 on DMC states)"),
    "num-demos": ("num_demos", int, "use only the first N demos"),
    "embedding": ("embedding", str, "pixels: conv (the RL encoder's conv features) or trunk (encoder + the actor's "
                  "trunk to 50-d, as ROT; OTIL's default from DMC pixels)"),
    "sync-steps": ("sync_steps", int, "target-encoder sync period in agent steps (OTIL from DMC pixels: 10000, as "
                   "ROT); 0: every --sync-every episodes"),
    "sync-every": ("update_every", int, "P: episodes between target-encoder syncs / agent-statistics refreshes"),
    "subsample": ("subsample", int, "keep every k-th demo step (concat aggregate: default N; orca: 10)"),
    "subsample-offset": ("subsample_offset", str, "concat aggregate: first (the paper: each demo from its first "
                         "step) or random (a random start per demo, as the official PWIL code)"),
    "mask": ("mask", str, "none or band: restrict the plan to |i/n - j/m| within --mask-width steps (TemporalOT; "
             "sinkhorn and nearest)"),
    "mask-width": ("mask_width", int, "the band's half-width k in steps (temporal_ot: 2, segment_matching: 10)"),
    "context": ("context", int, "context cost: average the cost over K forward-shifted copies (temporal_ot: 3)"),
    "tau-a": ("tau_a", float, "unbalanced sinkhorn: KL penalty on the agent's marginal (default: a hard constraint)"),
    "tau-b": ("tau_b", float, "unbalanced sinkhorn: KL penalty on the demos' marginal (default: a hard constraint)"),
    "reward-norm": ("reward_norm", str, "reward magnitude: none (the paper), per_step (times T: no 1/T mass), auto "
                    "(ROT: the first episode sums to 10; temporal_ot), running (divided by the running std; orca). "
                    "The factor is logged as reward_scale"),
    "max-iter": ("max_iter", int, "solver iteration cap"),
    "tol": ("tol", float, "solver tolerance (sinkhorn: marginal error)"),
}


def _train(args: argparse.Namespace) -> int:
    from otil.train.imitate import imitate, resume_imitate

    if args.resume:
        _check_resume_flags(args)
        summary = resume_imitate(args.resume, frames=args.frames, progress=not args.no_progress, device=args.device)
        args.out = args.resume
    else:
        missing = [f"--{k}" for k in ("env", "demos", "out") if not getattr(args, k)]
        if missing:
            raise SystemExit(f"otil train: {', '.join(missing)} required (or --resume RUN_DIR)")
        agent = {k: v for k, v in (("hidden_dim", args.hidden_dim), ("lr", args.lr), ("batch_size", args.batch_size),
                                   ("seed_frames", args.seed_frames)) if v is not None}
        agent.update(_agent_pairs(args.agent, "train"))
        reward = {name: getattr(args, flag.replace("-", "_")) for flag, (name, _, _) in REWARD_FLAGS.items()
                  if getattr(args, flag.replace("-", "_")) is not None}
        if args.dac:
            if args.method != "dac":
                raise ValueError(f"--dac sets DAC's discriminator; the method is {args.method} (add --method dac)")
            reward.update(_agent_pairs(args.dac, "train"))
        summary = imitate(env_id=args.env, demos=args.demos, out=args.out, method=args.method, obs=args.obs,
                          frames=DEFAULT_FRAMES if args.frames is None else args.frames, seed=args.seed, eval_every=args.eval_every,
                          eval_episodes=args.eval_episodes,
                          device=args.device or "cpu", progress=not args.no_progress,
                          checkpoint_every=args.checkpoint_every,
                          video=args.video, action_repeat=args.action_repeat, agent_overrides=agent,
                          reward_overrides=reward, backbone=args.backbone, overwrite=args.overwrite,
                          **_seeds_kwargs(args), **_wandb_kwargs(args))
    if summary.get("interrupted"):
        print(f"stopped at {summary['frames']} frames; checkpoint saved. Continue with: otil train --resume {args.out}")
        return 130
    if "seeds" in summary:
        _print_seeds(summary)
        return 0
    _print_result(summary, args.out)
    return 0


#: the flags that may go with --resume: the rest are the run's own settings, kept in its config.json
RESUME_FLAGS = ("resume", "frames", "no_progress", "device")


def _check_resume_flags(args: argparse.Namespace) -> None:
    """Refuse flags that --resume would ignore (the run keeps the settings it was started with)."""
    given = [a.option_strings[-1] for a in args.subparser._actions
             if a.option_strings and a.dest not in (*RESUME_FLAGS, "help") and getattr(args, a.dest, None) != a.default]
    if given:
        raise ValueError(f"{', '.join(given)} cannot change a run being resumed: it keeps the settings in "
                         f"{os.path.join(args.resume, 'config.json')}; with --resume only --frames (train further), "
                         "--device and --no-progress apply. Drop them, or start a new run with --out")


def _print_result(summary: dict, out: str) -> None:
    from otil.train.scores import percent

    ret, expert = summary["final_eval_return"], summary.get("expert_return")
    line = f"true return {ret:.1f}"
    if expert is not None:
        random = summary.get("random_return")
        line += f"  |  expert {expert:.1f}" + ("" if random is None else f", random {random:.1f}")
        line += f"  |  normalised {percent(summary.get('normalized_return'))}"
    print(f"{line}  ({summary['frames']} frames, {summary['fps']:.0f} frames/s)\nrun directory: {out}")
    split = summary.get("time_split")
    if split:
        print("wall time: " + ", ".join(f"{k} {100 * split[f'{k}_share']:.1f}%"
                                        for k in ("env", "act", "update", "rewarder", "eval", "other")))


def _quickstart(args: argparse.Namespace) -> int:
    from otil.train.quickstart import quickstart

    res = quickstart(out=args.out, frames=args.frames, seed=args.seed, progress=not args.no_progress,
                     overwrite=args.overwrite)
    if res.get("interrupted"):
        print(f"stopped; continue with: otil train --resume {args.out}")
        return 130
    _print_result(res, args.out)
    print(f"learning curve: {res['plot']}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from otil.train.run import evaluate_run

    res = evaluate_run(args.run, episodes=args.episodes, seed=args.seed, video=args.video, device=args.device)
    line = f"{res['env_id']}: true return {res['mean_return']:.1f} ± {res['std_return']:.1f} over {res['episodes']} episodes"
    if "expert_return" in res:
        from otil.train.scores import percent

        line += f"  (expert {res['expert_return']:.1f}: normalised {percent(res['normalized_return'])})"
    print(line + (f"\nvideo: {res['video']}" if res["video"] else ""))
    return 0


def _rescore(args: argparse.Namespace) -> int:
    from otil.experiments import rescore as rs

    variants = [rs.parse_variant(v) for v in args.variant or []]
    res = rs.rescore(args.run, variants=variants, frames=args.frames, demos=args.demos, device=args.device,
                     progress=not args.no_progress)
    print(rs.markdown(res))
    if args.plot:
        print(f"wrote {rs.plot(res, args.plot)}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from otil.experiments.report import report, report_sweep
    from otil.experiments.sweep import MANIFEST

    if args.sweep and args.runs:
        raise SystemExit("otil report: give SWEEP_DIR or --runs, not both")
    if args.sweep:
        if not os.path.exists(os.path.join(args.sweep, MANIFEST)):
            raise FileNotFoundError(f"{args.sweep} is not a sweep directory (no {MANIFEST}); for run directories "
                                    "use otil report --runs DIR ...")
        res = report_sweep(args.sweep, args.out, partial=args.partial)
        print(res["markdown"])
        print(f"wrote {len(res['files'])} files under {res['out']}")
        return 0
    if not args.runs:
        raise SystemExit("otil report: give SWEEP_DIR or --runs RUN_DIR ...")
    res = report(args.runs, args.out or "report", partial=args.partial)
    print(res["table"])
    print(f"\n{res['runs']} runs ({len(res['left_out'])} unfinished left out); wrote " + ", ".join(res["files"]))
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from otil.experiments import sweep as sw

    engine = dict(engine=args.engine, workers=args.workers, threads=args.threads_per_run, address=args.address,
                  cpus_per_run=args.cpus_per_run, gpus_per_run=args.gpus_per_run, progress=not args.no_progress,
                  batch_seeds=args.batch_seeds, **_wandb_kwargs(args),
                  slurm={"cluster": args.submitit_cluster, "partition": args.slurm_partition, "time_min": args.slurm_time,
                         "signal_delay_s": args.slurm_signal_delay})
    if args.resume:
        res = sw.resume(args.resume, **engine)
    else:
        if not args.out:
            raise SystemExit("otil sweep: --out SWEEP_DIR is required (or --resume SWEEP_DIR)")
        demos: str | dict[str, str] | None = None
        if args.demos:  # FILE, DIR, or ENV=FILE pairs
            pairs = [d.split("=", 1) for d in args.demos if "=" in d]
            demos = dict(pairs) if pairs else args.demos[0]
        defaults: dict = {k: v for k, v in (("eval_every", args.eval_every), ("eval_episodes", args.eval_episodes),
                                            ("checkpoint_every", args.checkpoint_every),
                                            ("action_repeat", args.action_repeat), ("device", args.device)) if v is not None}
        defaults["agent_overrides"] = _agent_pairs(args.agent, "sweep")
        seeds = _seeds(args.seeds) if args.seeds and not args.seeds.isdigit() else (int(args.seeds) if args.seeds else None)
        tasks = [t for part in args.tasks or [] for t in part.split(",") if t]
        res = sw.sweep(args.out, grid=args.grid or [], suites=args.suite, tasks=tasks or None, frames=args.frames,
                       seeds=seeds, demos=demos, defaults=defaults, dry_run=args.dry_run, **engine)
        if args.dry_run:
            for cid in res["planned"]:
                print(cid)
            print(f"{len(res['planned'])} cells planned under {args.out} (nothing run: --dry-run)")
            return 0
    c = res["counts"]
    out = res["out"]
    print(f"sweep {out}: {c['done']} done, {c['failed']} failed, {c['interrupted']} interrupted, "
          f"{c['pending']} not started ({res['wall_s']:.0f} s)")
    for cid in res["cells"]["failed"]:
        print(f"  failed: {cid}: see {os.path.join(out, 'cells', cid, 'error.txt')}")
    if res["stopped"] or c["interrupted"] or c["pending"]:
        print(f"continue with: otil sweep --resume {out}")
        return 130
    print(f"report: otil report {out}")
    return 1 if c["failed"] else 0


def _figure(args: argparse.Namespace) -> int:
    from otil.experiments import figures

    if args.number == "2":
        if not args.run:
            raise SystemExit("otil figure 2: --run RUN_DIR is required (a run of otil train from states)")
        res = figures.figure2(args.run, args.out or "figure2.png")
        print(f"sigma_min in [{res['std_min'][0]:.3g}, {res['std_min'][1]:.3g}], sigma_max in "
              f"[{res['std_max'][0]:.3g}, {res['std_max'][1]:.3g}] over {res['points']} episodes; wrote {res['plot']}")
    else:
        res = figures.figure3(args.out or "figure3.png")
        print("mean-aggregated OT reward (sq. Euclidean cost, EMD, identity squashing; Prop. 3):")
        for name, r in res["rewards"].items():
            print(f"  {name:11s} {r:8.3f}")
        print(f"the barycenter scores best yet stays within radius {res['barycenter_radius']:.2f} of the origin, "
              f"unlike every demo (radius 1); wrote {res['plot']}")
    return 0



def _import(args: argparse.Namespace) -> int:
    from otil.data import importers
    from otil.data.demos import check_new_demo_file

    check_new_demo_file(args.out, args.overwrite)

    if args.format == "minari":
        if not args.dataset:
            raise SystemExit("otil import minari: --dataset ID is required")
        res = importers.import_minari(args.dataset, out=args.out, env_id=args.env)
    else:
        if not (args.file and args.env):
            raise SystemExit(f"otil import {args.format}: --file and --env are required")
        fn = importers.import_rot if args.format == "rot" else importers.import_imitation
        res = fn(args.file, env_id=args.env, out=args.out)
    print(f"wrote {res['num_demos']} demos to {res['path']}" + (f"; dropped {res['dropped']}" if "dropped" in res else ""))
    return 0


def _export(args: argparse.Namespace) -> int:
    from otil.data.importers import export_minari

    res = export_minari(args.demos, dataset_id=args.dataset)
    print(f"wrote Minari dataset {res['dataset_id']}: {res['num_demos']} episodes ({', '.join(res['kinds'])}; "
          "pixels lossless)")
    return 0


def _add_rewards_demo(sub: Any) -> None:
    """The ``otil rewards-demo`` subcommand."""
    demo = sub.add_parser("rewards-demo", help="print the rewards of every preset on a built-in toy task",
                          description="Score three toy agents against four toy expert demonstrations with each "
                          "rewarder preset (Table 1) and print the summed rewards.")
    demo.add_argument("--preset", action="append", help="only this preset (repeatable); default: all")
    demo.add_argument("--T", type=int, default=100, help="steps per trajectory (default 100)")
    demo.set_defaults(func=_rewards_demo)


def _add_rl(sub: Any) -> None:
    """The ``otil rl`` subcommand."""
    rl = sub.add_parser("rl", help="train an agent on the environment's true reward (how experts are made)",
                        description="Reinforcement learning on the true reward: SAC (DMC states), DrQ-v2 (DMC pixels), DQN (Atari). Logs "
                        "eval.csv / train.csv, config.json and agent.pt under --out.")
    rl.add_argument("--env", help="environment id, e.g. dmc:cartpole_swingup")
    rl.add_argument("--frames", type=int, default=None,
                    help="environment frames (steps x action repeat); default 100000. With --resume: a larger "
                         "budget to train further, from the last checkpoint, finished run or not")
    rl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    rl.add_argument("--out", help="run directory")
    rl.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its last checkpoint (a finished run: "
                    "nothing changes unless --frames asks for more)")
    rl.add_argument("--overwrite", action="store_true", help="start over in a directory that already holds a run (deletes its logs, checkpoint and agent)")
    _seeds_flags(rl)
    _config_flag(rl)
    _wandb_flags(rl)
    _rl_flags(rl)
    rl.set_defaults(func=_rl, subparser=rl)


def _add_expert(sub: Any) -> None:
    """The ``otil expert`` subcommand."""
    ex = sub.add_parser(
        "expert", help="train several seeds on the true reward, keep the best and roll out its demos (Section 4.1)",
        description="One 'otil rl' run per seed under OUT/seed_<s>, with the flags of 'otil rl'; OUT/best.json names "
        "the seed with the best final evaluation return, its backbone and frames. Rerunning skips finished seeds, "
        "resumes an interrupted one and trains a finished one further when --frames is larger. With --demos N the "
        "best seed's deterministic policy is rolled out into N demos in the same call.",
        epilog="example (the shipped walker_walk expert: DDPG, the fastest state backbone on this task):\n"
               "  otil expert --env dmc:walker_walk --backbone ddpg --hidden-dim 256 --lr 3e-4 --seed-frames 4000 \\\n"
               "      --frames 300000 --seeds 0-2 --out experts/walker_walk --demos 10 --demos-out data/demos/walker_walk.npz",
        formatter_class=_Help)
    ex.add_argument("--env", required=True, help="environment id, e.g. dmc:cartpole_swingup")
    ex.add_argument("--seeds", default="0-9", help="seeds, e.g. 0-9 or 0,2,5 (default 0-9, as the paper)")
    ex.add_argument("--frames", type=int, default=200_000, help="frames per seed (default 200000)")
    ex.add_argument("--out", required=True, help="directory for the runs")
    _rl_flags(ex)
    ex.add_argument("--demos", type=int, default=0, metavar="N", help="then roll out N demos of the best seed (default 0: none; the paper: 10)")
    ex.add_argument("--demos-out", default=None, help="the demo set's file (default OUT/demos.npz)")
    ex.add_argument("--pixels", action="store_true", help="with --demos: also record the 84x84 frames")
    ex.add_argument("--overwrite-demos", action="store_true", help="with --demos: replace an existing --demos-out")
    ex.set_defaults(func=_expert)


def _add_demos(sub: Any) -> None:
    """The ``otil demos`` subcommand."""
    dm = sub.add_parser("demos", help="roll out an expert into a demonstration set",
                        description="Roll out the deterministic policy of a finished 'otil rl' run and save a "
                        "lossless, self-describing demo set (.npz): states, actions, true rewards, and frames with --pixels.")
    dm.add_argument("--expert", required=True, help="run directory of the expert (has agent.pt)")
    dm.add_argument("--out", required=True, help="output file, e.g. demos/cartpole_swingup.npz")
    dm.add_argument("--num", type=int, default=10, help="number of demos (default 10, as the paper)")
    dm.add_argument("--seed", type=int, default=1000, help="seed of the first demo's episode (default 1000)")
    dm.add_argument("--pixels", action="store_true", help="also record the 84x84 frames, for pixel-based imitation")
    dm.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refused)")
    dm.add_argument("--no-progress", action="store_true", help="no progress bar")
    dm.set_defaults(func=_demos)


def _add_train(sub: Any) -> None:
    """The ``otil train`` subcommand."""
    tr = sub.add_parser(
        "train", help="imitation from observations: otil, pwil, sil, gwil, gdtw or dac (Algorithm 1)",
        formatter_class=_Help,
        description="Train an agent to imitate demonstrations from their observations only (Algorithm 1). The "
        "backbone follows the observations: SAC (DMC states), DrQ-v2 (DMC pixels), DQN (Atari). Defaults per "
        "setting follow Table 2 (reward scale 10 / 200 / 1000, top-K 3 / 1 / 1). Any rewarder choice of Table 1 "
        "is one flag, so each ablation of Figures 7-12 is one command.",
        epilog="examples:\n"
        "  otil train --env dmc:cartpole_swingup --demos data/demos/cartpole_swingup.npz --out runs/otil\n"
        "  otil train ... --method pwil                    # a baseline on the same backbone\n"
        "  otil train ... --cost euclidean                 # Figure 7's ablation\n"
        "  otil train ... --obs pixels --hidden-dim 256    # DrQ-v2 from pixels (CPU-sized)\n"
        "  otil train --resume runs/otil                   # continue after a stop\n"
        "  otil train ... --seeds 0-9 --out runs/otil10    # 10 seeds in one process, runs/otil10/seed_<s>\n"
        "  otil train --config runs/otil/config.json --seed 1 --out runs/otil_s1   # the same run, another seed")
    tr.add_argument("--env", help="environment id, e.g. dmc:cartpole_swingup")
    tr.add_argument("--demos", help="demonstration set (.npz from 'otil demos')")
    tr.add_argument("--method", default="otil", help="otil (default), pwil, sil, gwil, gdtw (the paper), dac, or "
                    "temporal_ot, orca, min_distance, segment_matching (newer work; see `otil presets`)")
    tr.add_argument("--obs", choices=["states", "pixels"], default=None, help="observations (default: states; Atari: pixels)")
    tr.add_argument("--frames", type=int, default=None,
                    help="environment frames (default 100000). With --resume: a larger budget to train further, "
                         "from the last checkpoint, finished run or not")
    tr.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    tr.add_argument("--out", help="run directory")
    tr.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its last checkpoint (a finished run: "
                    "nothing changes unless --frames asks for more)")
    tr.add_argument("--overwrite", action="store_true", help="start over in a directory that already holds a run (deletes its logs, checkpoint and agent)")
    _seeds_flags(tr)
    _config_flag(tr)
    _wandb_flags(tr)
    tr.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations (default 10000)")
    tr.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    tr.add_argument("--checkpoint-every", type=int, default=50_000, help="frames between checkpoints (default 50000)")
    tr.add_argument("--action-repeat", type=int, default=None,
                    help="frames per agent step (DMC default 2, as the paper); demos recorded at a divisor of it are subsampled")
    tr.add_argument("--video", action="store_true", help="write an mp4 of the first episode of each evaluation")
    tr.add_argument("--device", default=None, help="torch device, e.g. cpu (default) or cuda; with --resume: the "
                    "run's own unless given")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    ag = tr.add_argument_group("backbone (defaults: the paper's Table 2)")
    ag.add_argument("--backbone", choices=BACKBONE_CHOICES, default=None, help=BACKBONE_HELP)
    ag.add_argument("--hidden-dim", type=int, help="MLP width (paper 1024; 256 is the CPU preset)")
    ag.add_argument("--lr", type=float, help="learning rate (paper 1e-4)")
    ag.add_argument("--batch-size", type=int, help="mini-batch size (paper 256)")
    ag.add_argument("--seed-frames", type=int, help="random-action frames before learning (paper 12000)")
    ag.add_argument("--agent", action="append", metavar="KEY=VALUE", help="any other backbone setting, e.g. tau=0.005")
    ag.add_argument("--dac", action="append", metavar="KEY=VALUE",
                    help="--method dac: a discriminator setting: grad_penalty (Table 2: 10), lr (1e-4), batch_size "
                    "(256), update_every (2), hidden (256); quadruped from states: lr 5e-5, batch 512 (Table 2)")
    rw = tr.add_argument_group("rewarder overrides (Table 1; default: the method's preset)")
    for flag, (_, typ, help_) in REWARD_FLAGS.items():
        rw.add_argument(f"--{flag}", type=typ, default=None, help=help_)
    tr.set_defaults(func=_train, subparser=tr)


def _add_quickstart(sub: Any) -> None:
    """The ``otil quickstart`` subcommand."""
    qs = sub.add_parser("quickstart", help="the main job: imitate the shipped cartpole_swingup demos on CPU (about 3 min)",
                        description="Train otil from observations only on dmc:cartpole_swingup with the shipped "
                        "demonstrations and CPU-sized settings, then print the agent's true return next to the "
                        "expert's and write a learning-curve PNG into the run directory.")
    qs.add_argument("--out", default="runs/quickstart", help="run directory (default runs/quickstart)")
    qs.add_argument("--frames", type=int, default=None, help="frames (default: the quickstart budget)")
    qs.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    qs.add_argument("--no-progress", action="store_true", help="no progress bar")
    qs.add_argument("--overwrite", action="store_true", help="start over (by default a quickstart run already in "
                    "--out is continued, or shown again if it finished)")
    qs.set_defaults(func=_quickstart)


def _add_eval(sub: Any) -> None:
    """The ``otil eval`` subcommand."""
    ev = sub.add_parser("eval", help="score a saved agent on the true return (and write a video)",
                        description="Roll out the deterministic policy of a finished run on the true return.")
    ev.add_argument("--run", required=True, help="run directory (from otil train or otil rl)")
    ev.add_argument("--episodes", type=int, default=10, help="episodes (default 10)")
    ev.add_argument("--seed", type=int, default=20_000, help="seed of the evaluation environment (default 20000)")
    ev.add_argument("--video", metavar="MP4", help="write the first episode to this mp4 file")
    ev.add_argument("--device", default="cpu", help="torch device")
    ev.set_defaults(func=_eval)


def _add_rescore(sub: Any) -> None:
    """The ``otil rescore`` subcommand."""
    rs = sub.add_parser(
        "rescore", help="does a reward rank the run's episodes as the true return does? (Spearman, Kendall)",
        formatter_class=_Help,
        description="Score a window of a state run's stored episodes (its checkpoint's replay) again with the "
        "run's own rewarder or any preset with overrides, and compare each rewarder's imitation returns with the "
        "true returns by rank correlation. Near 1: the reward orders the episodes as the task does; near 0: it "
        "cannot tell the agent's better episodes from its worse ones, and training on it can stall. The run's own "
        "rewarder reproduces the logged imitation returns (SIL's and DAC's are rescored with their final discriminator). "
        "An 'otil rl' run (the true reward) can be rescored too, against --demos: how would a reward rank the episodes "
        "of a learner that gets the task?",
        epilog="examples:\n"
        "  otil rescore --run runs/walker_otil --frames 200000:300000\n"
        "  otil rescore --run runs/walker_rl --demos data/demos/walker_walk.npz --variant otil --variant pwil\n"
        "  otil rescore --run runs/walker_otil --variant otil \\\n"
        "      --variant euclid=otil,cost=euclidean,preprocessor=expert_standardize,eps=0.1 --variant pwil \\\n"
        "      --plot rescore.png")
    rs.add_argument("--run", required=True, help="run directory of 'otil train' or 'otil rl' on states, with its "
                    "checkpoint.pt")
    rs.add_argument("--demos", help="demonstration set to score against (default: the run's own; needed for an "
                    "'otil rl' run)")
    rs.add_argument("--variant", action="append", metavar="[LABEL=]PRESET[,key=value...]",
                    help="a rewarder to score with (repeatable). PRESET: otil, pwil, sil, gwil, gdtw, or dac (a dac "
                    "run's own discriminator); keys: preprocessor, cost, solver, squash, aggregate, top_k, scale, beta, "
                    "eps, num_demos, update_every, subsample, max_iter, tol. Default: the run's own rewarder")
    rs.add_argument("--frames", metavar="START:END", help="the episodes that ended in (START, END] frames "
                    "(default: the last third of the stored episodes)")
    rs.add_argument("--plot", metavar="PNG", help="write a scatter of imitation against true return per rewarder")
    rs.add_argument("--device", default="cpu", help="torch device for the rewarders")
    rs.add_argument("--no-progress", action="store_true", help="no progress bar")
    rs.set_defaults(func=_rescore)


def _add_report(sub: Any) -> None:
    """The ``otil report`` subcommand."""
    rp = sub.add_parser("report", help="figures and tables of a sweep, or of run directories",
                        description="Group runs by task and method (runs of one method trained with different "
                        "overrides, e.g. --cost euclidean next to the defaults, are kept apart and labelled with "
                        "them) and draw learning curves (mean, 90% percentile-bootstrap "
                        "band of the mean over seeds; Figures 4-6), normalised final returns, (R - R_random) / "
                        "(R_expert - R_random) (Figures 7-12), a Markdown table with frames to a normalised 0.9, "
                        "and across tasks the interquartile mean "
                        "with a 95% stratified bootstrap interval (Agarwal et al. 2021). Given a sweep directory, "
                        "one figure per suite, with the suite's labels.")
    rp.add_argument("sweep", nargs="?", metavar="SWEEP_DIR", help="a directory made by 'otil sweep'")
    rp.add_argument("--runs", nargs="+", help="run directories, or directories holding runs (instead of SWEEP_DIR)")
    rp.add_argument("--out", default=None, help="output directory (default SWEEP_DIR/report, or ./report for --runs)")
    rp.add_argument("--partial", action="store_true",
                    help="also draw runs (or sweep cells) that have not finished, in progress or interrupted, whose "
                    "last evaluation stands in for a final return; by default they are left out and listed with "
                    "their progress")
    rp.set_defaults(func=_report)


def _add_sweep(sub: Any) -> None:
    """The ``otil sweep`` subcommand."""
    sw = sub.add_parser(
        "sweep", help="a grid of 'otil train' runs, or a paper suite, on this machine or a Ray cluster",
        formatter_class=_Help,
        description="Run a grid of imitation runs, one run directory per cell under --out, with a manifest of "
        "every cell's state. Rerunning the same command (or --resume) skips finished cells, resumes "
        "interrupted ones from their checkpoints and retries failed ones. Ctrl-C stops every run at its next "
        "episode end with a checkpoint. One sweep at a time per directory: a second one on it is refused (watch "
        "a running sweep with: otil report SWEEP_DIR). Suites (--suite) are the paper's figures: states (Fig. 4), pixels "
        "(Fig. 5), atari (Fig. 6), cost (Fig. 7), preprocessing (Fig. 8), pixel-encoding (Fig. 9), solver "
        "(Fig. 10), top-k (Fig. 11), squashing (Fig. 12).",
        epilog="examples:\n"
        "  otil sweep --out sweeps/main --grid method=otil,pwil,dac seed=0-9 env=dmc:cartpole_swingup,dmc:walker_walk\n"
        "  otil sweep --out sweeps/fig7 --suite cost --tasks dmc:cartpole_swingup --seeds 3 --frames 100000\n"
        "  otil sweep --out sweeps/fig4 --suite states --engine ray --address auto --gpus-per-run 0.25 --device cuda\n"
        "  otil sweep --resume sweeps/fig7 && otil report sweeps/fig7\n"
        "grid keys: env, obs, method, seed, frames, demos, action_repeat, eval_every, any rewarder override\n"
        "  (cost, top_k, squash, ...), hidden_dim, lr, batch_size, seed_frames, agent.NAME; values V1,V2 or A-B.")
    sw.add_argument("--out", help="sweep directory")
    sw.add_argument("--resume", metavar="SWEEP_DIR", help="run every unfinished cell of this sweep")
    sw.add_argument("--grid", nargs="+", metavar="KEY=V1,V2", help="the grid (with --suite: multiplies each suite cell)")
    sw.add_argument("--suite", action="append", help="a paper suite (repeatable): " + ", ".join(
        ("states", "pixels", "atari", "cost", "preprocessing", "pixel-encoding", "solver", "top-k", "squashing")))
    sw.add_argument("--tasks", nargs="+", help="only these environments (comma or space separated)")
    sw.add_argument("--frames", type=int, help="frames per run (replaces the suite's budgets)")
    sw.add_argument("--seeds", help="number of seeds (3) or a list (0-2, 0,4)")
    sw.add_argument("--demos", nargs="+", help="demo file, directory of <task>.npz, or ENV=FILE pairs "
                    "(default: data/demos/<task>.npz)")
    sw.add_argument("--eval-every", type=int, help="frames between evaluations (default 10000)")
    sw.add_argument("--eval-episodes", type=int, help="episodes per evaluation (default 5)")
    sw.add_argument("--checkpoint-every", type=int, help="frames between checkpoints (default 50000)")
    sw.add_argument("--action-repeat", type=int, help="frames per agent step for every cell")
    sw.add_argument("--agent", action="append", metavar="KEY=VALUE", help="a backbone setting for every cell")
    sw.add_argument("--device", help="torch device of every run (cpu, cuda)")
    sw.add_argument("--engine", choices=["local", "ray", "submitit"], default="local",
                    help="local: a process pool on this machine (default); ray: a Ray cluster; submitit: one SLURM "
                    "job per cell, requeued from its checkpoint when pre-empted or out of time")
    sw.add_argument("--workers", type=int, help="local: runs at a time (default: CPU cores / --cpus-per-run)")
    sw.add_argument("--threads-per-run", type=int, help="torch threads per run (default: cores / workers)")
    sw.add_argument("--address", help="ray: address of a running cluster (default: start a local one)")
    sw.add_argument("--cpus-per-run", type=float, default=1, help="CPUs per run (default 1)")
    sw.add_argument("--gpus-per-run", type=float, default=0, help="ray: GPUs per run, fractions share a GPU; "
                    "submitit: GPUs per job")
    sw.add_argument("--slurm-partition", default=None, help="submitit: the SLURM partition of the jobs")
    sw.add_argument("--slurm-time", type=int, default=24 * 60, metavar="MIN",
                    help="submitit: each job's time limit in minutes (default 1440); a job that reaches it "
                    "checkpoints and is requeued")
    sw.add_argument("--slurm-signal-delay", type=int, default=None, metavar="S",
                    help="submitit: signal a job this many seconds before its time limit to checkpoint and requeue "
                    "(default: submitit's, 90)")
    sw.add_argument("--submitit-cluster", choices=["auto", "slurm", "local"], default="auto",
                    help="submitit: slurm, or local (submitit's local executor, this machine); auto: slurm where "
                    "sbatch exists")
    sw.add_argument("--batch-seeds", action="store_true",
                    help="run the cells that differ only in their seed (SAC from states) in one process as one "
                    "batched group of seeds (as otil train --seeds; each stays its own cell and run directory); "
                    "a group takes one worker and --threads-per-run threads")
    _wandb_flags(sw)
    sw.add_argument("--dry-run", action="store_true", help="list the cells and stop")
    sw.add_argument("--no-progress", action="store_true", help="one line per finished cell instead of a bar")
    sw.set_defaults(func=_sweep)


def _add_figure(sub: Any) -> None:
    """The ``otil figure`` subcommand."""
    fg = sub.add_parser("figure", help="the paper's analysis figures: 2 (sigma of agent rollouts), 3 (barycenter)",
                        description="Figure 2: min and max standard deviation of agent rollouts during training, "
                        "as logged by the rolling preprocessor of a run (--run). Figure 3: the barycenter of four "
                        "linear trajectories, which maximises the mean-aggregated reward (Prop. 3).")
    fg.add_argument("number", choices=["2", "3"], help="figure number")
    fg.add_argument("--run", help="figure 2: run directory of an otil train run from states")
    fg.add_argument("--out", help="PNG path (default figureN.png)")
    fg.set_defaults(func=_figure)


def _add_import(sub: Any) -> None:
    """The ``otil import`` subcommand."""
    im = sub.add_parser("import", help="demonstrations from ROT, Minari or imitation into otil's format",
                        description="Convert demonstrations into an otil demo set (.npz). rot: ROT's expert_demos.pkl "
                        "(no final observation: the last action and reward of each demo are dropped); minari: a "
                        "local Minari dataset; imitation: a pickled list of imitation Trajectory objects, or a "
                        "dataset saved by imitation (needs the imitation package).")
    im.add_argument("format", choices=["rot", "minari", "imitation"])
    im.add_argument("--file", help="rot / imitation: the file (or imitation dataset directory)")
    im.add_argument("--dataset", help="minari: the dataset id")
    im.add_argument("--env", help="otil environment id of the demos, e.g. dmc:cartpole_swingup (minari: if not made by otil)")
    im.add_argument("--out", required=True, help="output demo set, e.g. data/demos/cartpole_swingup.npz")
    im.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refused)")
    im.set_defaults(func=_import)


def _add_export(sub: Any) -> None:
    """The ``otil export`` subcommand."""
    exp = sub.add_parser("export", help="an otil demo set as a Minari dataset",
                         description="Write an otil demo set as a local Minari dataset (under MINARI_DATASETS_PATH); "
                         "states as Box, pixels losslessly as uint8 in a Dict observation.")
    exp.add_argument("format", choices=["minari"])
    exp.add_argument("--demos", required=True, help="otil demo set (.npz)")
    exp.add_argument("--dataset", required=True, help="Minari dataset id, e.g. otil/cartpole_swingup/expert-v0")
    exp.set_defaults(func=_export)


def _add_presets(sub: Any) -> None:
    """The ``otil presets`` subcommand."""
    pre = sub.add_parser("presets", help="list the rewarder presets of Table 1 as resolved by otil")
    pre.add_argument("--pixels", action="store_true", help="show the defaults for pixel observations")
    pre.set_defaults(func=_presets)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="otil",
        description="Imitation learning from observations with optimal transport "
        "('A Deeper Look at Optimal Transport for Imitation Learning').",
    )
    parser.add_argument("--version", action="version", version=f"otil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in (_add_rewards_demo, _add_rl, _add_expert, _add_demos, _add_train, _add_quickstart, _add_eval,
                _add_rescore, _add_report, _add_sweep, _add_figure, _add_import, _add_export, _add_presets):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    if getattr(args, "T", 2) < 2:
        parser.error("--T must be >= 2")
    from otil.data.demos import DemoError
    from otil.envs import EnvError
    from otil.ot import OTInputError
    from otil.rewards import RewarderInputError

    given = list(sys.argv[1:] if argv is None else argv)
    try:
        if args.command in ("rl", "train", "expert", "sweep", "quickstart"):  # what a run's config.json records
            from otil.train.provenance import set_command_line

            set_command_line(["otil", *given])
        if getattr(args, "config", None):
            from otil.cli_config import apply_config

            apply_config(args, given[given.index(args.command) + 1:], reward_flags=REWARD_FLAGS)
        return int(args.func(args))
    except (DemoError, EnvError, OTInputError, RewarderInputError, ValueError) as exc:  # SweepError too
        print(f"otil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:  # an optional dependency: say which extra brings it
        print(f"otil {args.command}: error: {missing_module_message(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # a missing file, a full disk, a read-only directory
        where = f" ({exc.filename})" if getattr(exc, "filename", None) and str(exc.filename) not in str(exc) else ""
        print(f"otil {args.command}: error: {exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before a run's own handler is installed (start-up) or outside runs
        print(f"otil {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        from gymnasium.error import Error as GymError

        if isinstance(exc, GymError):  # e.g. gymnasium's MuJoCo environments without mujoco installed
            print(f"otil {args.command}: error: gymnasium: {exc}", file=sys.stderr)
            return 2
        raise


#: optional modules -> the otil extra (pip install 'otil[EXTRA]') that installs them
EXTRAS = {"dm_control": "dmc", "mujoco": "dmc", "cv2": "dmc", "matplotlib": "plot", "ale_py": "atari",
          "ray": "ray", "stable_baselines3": "sb3", "minari": "minari", "h5py": "minari", "mkdocs": "docs",
          "wandb": "wandb", "submitit": "slurm"}


def missing_module_message(exc: ModuleNotFoundError) -> str:
    """One line: which module is missing and the pip line that installs it."""
    top = (exc.name or "").split(".")[0]
    if top in EXTRAS:
        return f"{top} is not installed; pip install 'otil[{EXTRAS[top]}]'"
    return f"{exc}; install the package that provides {top or 'it'}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
