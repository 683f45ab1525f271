"""The ``otil`` commands: one handler per subcommand, ``handler(args) -> exit code``.

Each takes the parsed flags (`otil.cli.build_parser`), calls the library and prints the result;
the parser and the error handling are `otil.cli`'s.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

import numpy as np

from otil import __version__
from otil.suggest import boolean


class UsageError(ValueError):
    """A flag missing or malformed on the command line: ``main`` prints it after ``otil CMD: error:`` and
    exits 2, as argparse does for its own checks."""


def _run_progress(args: argparse.Namespace) -> bool | str:
    """A training command's display: the bar (lines off a terminal), or with --no-progress one line per
    evaluation ([`otil.train.loop.EvalLines`][otil.train.loop.EvalLines])."""
    from otil.train.loop import LINES

    return LINES if args.no_progress else True


DEFAULT_FRAMES = 100_000  # otil rl / otil train budget when --frames is not given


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
        summary = resume_rl(args.resume, frames=args.frames, progress=_run_progress(args), device=args.device)
        args.out, args.env = args.resume, "resumed run"
    elif not (args.env and args.out):
        missing = [f"--{k}" for k in ("env", "out") if not getattr(args, k)]
        args.subparser.error(f"{', '.join(missing)} required (or --resume RUN_DIR)")
    else:
        summary = rl(env_id=args.env, out=args.out, frames=DEFAULT_FRAMES if args.frames is None else args.frames,
                     seed=args.seed, progress=_run_progress(args), overwrite=args.overwrite, **_seeds_kwargs(args),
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


def _wandb_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``wandb`` settings of --wandb (none without it; its settings alone are refused)."""
    keys = {"project": args.wandb_project, "group": args.wandb_group, "name": getattr(args, "wandb_name", None)}
    if not args.wandb:
        if any(v is not None for v in keys.values()):
            raise ValueError("--wandb-project / --wandb-group / --wandb-name set up W&B logging; add --wandb")
        return {}
    return {"wandb": {k: v for k, v in keys.items() if v is not None} or {"project": "otil"}}


def _print_seeds(summary: dict) -> None:
    for s, run, one in zip(summary["seeds"], summary["runs"], summary["summaries"]):
        extra = f", normalised {one['normalized_return']:.2f}" if one.get("normalized_return") is not None else ""
        print(f"seed {s}: final evaluation return {one['final_eval_return']:.1f}{extra}  ({run})")
    print(f"{len(summary['seeds'])} seeds, mean {summary['final_eval_return']:.1f}, {summary['frames']} frames each, "
          f"{summary['fps']:.0f} frames/s in all; otil report --runs {summary['out']} draws them")


def _rl_kwargs(args: argparse.Namespace, command: str) -> dict[str, Any]:
    """``rl()`` keyword arguments from the flags of `otil.cli._rl_flags`."""
    agent = {k: v for k, v in (("lr", args.lr), ("batch_size", args.batch_size)) if v is not None}
    agent.update(_agent_pairs(args.agent, command))
    return {"obs": args.obs, "hidden_dim": args.hidden_dim, "seed_frames": args.seed_frames, "agent_overrides": agent,
            "backbone": args.backbone, "env_kwargs": _env_kwargs(args),
            "eval_every": args.eval_every, "eval_episodes": args.eval_episodes,
            "checkpoint_every": args.checkpoint_every, "device": args.device or "cpu", "compile_mode": args.compile}


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The environment options of ``--action-repeat`` and ``--frame-size`` (DMC only: Atari frames are 84 x 84)."""
    from otil.envs import check_frame_size

    check_frame_size(args.env, args.frame_size)  # before demos load and agents build, not at the first env
    return {k: v for k, v in (("action_repeat", args.action_repeat), ("size", args.frame_size)) if v is not None}


def _seeds(text: str, flag: str = "--seeds") -> list[int]:
    """'0-9' or '0,3,5' (or both: '0-2,7') -> list of ints >= 0; a clear error naming ``flag`` otherwise."""
    from otil.train.run import MAX_SEEDS

    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        if not (lo.isdigit() and (not dash or hi.isdigit())):
            raise ValueError(f"{flag}: seeds are integers >= 0, as 0-9 or 0,3,5; got {part!r}"
                             + (" (a negative seed)" if part.startswith("-") else ""))
        a, b = int(lo), int(hi) if dash else int(lo)
        if b < a:
            raise ValueError(f"{flag}: {part!r} runs from high to low; write {b}-{a}")
        if len(out) + b - a + 1 > MAX_SEEDS:
            raise ValueError(f"{flag} {text} names more than {MAX_SEEDS} seeds; at most {MAX_SEEDS} in one process")
        out += range(a, b + 1)
    return out


def _expert(args: argparse.Namespace) -> int:
    from otil.train.expert import expert

    if args.demos < 0:
        raise UsageError("--demos must be 0 (none) or a number of demos")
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
                     frame_size=args.frame_size, progress=not args.no_progress, overwrite=args.overwrite)
    print(f"wrote {res['num_demos']} demos to {res['path']}: returns " + ", ".join(f"{r:.0f}" for r in res["returns"]))
    return 0


def _agent_pairs(pairs: list[str] | None, command: str) -> dict[str, object]:
    """``--agent KEY=VALUE`` flags -> backbone overrides, values typed ('3' -> 3, '1e-4' -> 1e-4, 'true' -> True)."""
    from otil.experiments.sweep import parse_value

    agent: dict[str, object] = {}
    for kv in pairs or []:
        key, sep, val = kv.partition("=")
        if not sep:
            raise UsageError(f"--{'set' if command == 'label' else 'agent'} takes KEY=VALUE, got {kv!r}")
        agent[key.replace("-", "_")] = parse_value(val)
    return agent


BACKBONE_CHOICES = ("sac", "ddpg", "drqv2", "dqn")
BACKBONE_HELP = ("RL backbone (default: by observations). States: sac (default) or ddpg (DrQ-v2's DDPG on states, "
                 "noise std linear(1, 0.1) over 1M agent steps, DrQ-v2's unit: 2M frames at repeat 2; Table 2); pixels: "
                 "drqv2 (the same noise over 500k agent steps); Atari: dqn. n-step returns as Table 2: 1 on states, 3 on "
                 "pixels and Atari; --agent nstep=N sets another (DrQ-v2's code: 3)")

#: rewarder overrides as flags: flag -> make_rewarder name
REWARD_FLAGS = {
    "preprocessor": ("preprocessor", str, "f_phi: identity, expert_standardize, agent_standardize, discriminator, "
                     "target_encoder, encoder, random_encoder (Fig. 8, 9), tcn_encoder (pixels: an encoder pretrained on "
                     "the demos' frames by time-contrastive learning), motion_encoder (pixels: an inverse-dynamics embedding "
                     "of what the last action moved, trained on the agent's own seed-phase play; Atari)"),
    "cost": ("cost", str, "cosine, euclidean, sqeuclidean (Fig. 7)"),
    "solver": ("solver", str, "sinkhorn, sinkhorn_log (TemporalOT's: plain log-domain, a fixed count of "
               "iterations, ending on a row update), emd, greedy, gw, gdtw, soft_dtw, dtw, identity (Fig. 10), "
               "nearest (Min-Distance), orca (ordered coverage)"),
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
                  "trunk to 50-d, as ROT; OTIL's default from DMC pixels) or contrast (encoder + the agent's "
                  "temporal-contrast head, with --agent temporal_contrast_weight=1)"),
    "sync-steps": ("sync_steps", int, "target-encoder sync period in agent steps (OTIL from DMC pixels: 10000, as "
                   "ROT); 0: every --sync-every episodes"),
    "sync-every": ("update_every", int, "P: episodes between target-encoder syncs / agent-statistics refreshes"),
    "subsample": ("subsample", int, "keep every k-th demo step (concat aggregate: default N; orca: 10)"),
    "subsample-offset": ("subsample_offset", str, "concat aggregate: first (the paper: each demo from its first "
                         "step) or random (a random start per demo, as the official PWIL code)"),
    "mask": ("mask", str, "none or band: restrict the plan to |i/n - j/m| within --mask-width steps (TemporalOT; "
             "sinkhorn, sinkhorn_log and nearest)"),
    "mask-width": ("mask_width", int, "the band's half-width k in steps (temporal_ot, segment_matching: 10)"),
    "tcn-arch": ("tcn_arch", str, "tcn_encoder's network: drqv2 (DrQ-v2's convolutions; DMC pixels) or nature "
                 "(the Nature DQN's, 5x cheaper per frame; the Atari default)"),
    "context": ("context", int, "context cost: average the cost over K forward-shifted copies (temporal_ot, "
                "orca: 3)"),
    "tau-a": ("tau_a", float, "unbalanced sinkhorn: KL penalty on the agent's marginal (default: a hard constraint)"),
    "tau-b": ("tau_b", float, "unbalanced sinkhorn: KL penalty on the demos' marginal (default: a hard constraint)"),
    "reward-norm": ("reward_norm", str, "reward magnitude: none (the paper), per_step (times T: no 1/T mass), auto "
                    "(ROT: the first episode sums to 10; temporal_ot), running (divided by the running std; orca). "
                    "The factor is logged as reward_scale"),
    "max-iter": ("max_iter", int, "solver iteration cap"),
    "tol": ("tol", float, "solver tolerance (sinkhorn: marginal error; sinkhorn_log: the columns' L2 error)"),
    "omega": ("omega", float, "sinkhorn's over-relaxation factor in [1, 2) (default 1.7; 1: plain Sinkhorn)"),
    "warm-start": ("warm_start", boolean, "true or false: sinkhorn starts each demo's solve from its potentials "
                   "of the previous episode's (the same plan to within --tol; about 3x fewer iterations on Atari, "
                   "where it is the default); false (the DMC default) makes an episode's rewards independent of "
                   "the episodes before it"),
}


def _train(args: argparse.Namespace) -> int:
    from otil.train.imitate import imitate, resume_imitate

    if args.resume:
        _check_resume_flags(args)
        summary = resume_imitate(args.resume, frames=args.frames, progress=_run_progress(args), device=args.device)
        args.out = args.resume
    else:
        missing = [f"--{k}" for k in ("env", "out") if not getattr(args, k)]
        if missing:
            args.subparser.error(f"{', '.join(missing)} required (or --resume RUN_DIR)")
        if not args.demos:  # the shipped set for the task, as otil sweep does (a clear error where none ships)
            from otil.experiments.grid import resolve_demos

            args.demos = resolve_demos(args.env, None, pixels=args.obs == "pixels")
            print(f"otil train: demos {args.demos}", file=sys.stderr)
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
                          device=args.device or "cpu", progress=_run_progress(args),
                          checkpoint_every=args.checkpoint_every,
                          video=args.video, action_repeat=args.action_repeat,
                          env_kwargs={k: v for k, v in _env_kwargs(args).items() if k != "action_repeat"},
                          agent_overrides=agent,
                          reward_overrides=reward, backbone=args.backbone, overwrite=args.overwrite,
                          compile_mode=args.compile, init_from=args.init_from, **_seeds_kwargs(args),
                          **_wandb_kwargs(args))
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
    from otil.quickstart import quickstart

    res = quickstart(out=args.out, frames=args.frames, seed=args.seed, progress=_run_progress(args),
                     overwrite=args.overwrite)
    if res.get("interrupted"):
        print(f"stopped; continue with: otil train --resume {args.out}")
        return 130
    _print_result(res, args.out)
    print(f"learning curve: {res['plot']}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from otil.train.saved import evaluate_run

    res = evaluate_run(args.run, episodes=args.episodes, seed=args.seed, video=args.video, device=args.device)
    line = f"{res['env_id']}: true return {res['mean_return']:.1f} ± {res['std_return']:.1f} over {res['episodes']} episodes"
    if "expert_return" in res:
        from otil.train.scores import percent

        line += f"  (expert {res['expert_return']:.1f}: normalised {percent(res['normalized_return'])})"
    print(line + (f"\nvideo: {res['video']}" if res["video"] else ""))
    return 0


def _import(args: argparse.Namespace) -> int:
    from otil.data import importers
    from otil.data.demos import check_new_demo_file

    check_new_demo_file(args.out, args.overwrite)

    if args.format == "minari":
        if not args.dataset:
            raise UsageError("--dataset ID is required")
        res = importers.import_minari(args.dataset, out=args.out, env_id=args.env)
    else:
        if not (args.file and args.env):
            raise UsageError("--file and --env are required")
        fn = importers.import_rot if args.format == "rot" else importers.import_imitation
        res = fn(args.file, env_id=args.env, out=args.out)
    print(f"wrote {res['num_demos']} demos to {res['path']}" + (f"; dropped {res['dropped']}" if "dropped" in res else ""))
    return 0


def _export(args: argparse.Namespace) -> int:
    if args.format == "policy":
        from otil.train.saved import export_policy

        if not (args.run and args.out):
            raise UsageError("--run RUN and --out DIR are required")
        res = export_policy(args.run, args.out, overwrite=args.overwrite)
        print(f"wrote the policy of {res['run']} to {res['out']}: agent.pt {res['bytes_before'] / 1e6:.2f} MB -> "
              f"{res['bytes_after'] / 1e6:.2f} MB (acts the same; cannot train further)")
        return 0
    from otil.data.importers import export_minari

    if not (args.demos and args.dataset):
        raise UsageError("--demos FILE and --dataset ID are required")
    res = export_minari(args.demos, dataset_id=args.dataset)
    print(f"wrote Minari dataset {res['dataset_id']}: {res['num_demos']} episodes ({', '.join(res['kinds'])}; "
          "pixels lossless)")
    return 0
