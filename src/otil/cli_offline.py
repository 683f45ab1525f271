"""The offline commands of ``otil``: ``otil label`` (a dataset's rewards from an otil reward), ``otil offline``
(an offline learner on a dataset) and ``otil dataset`` (datasets from otil's own runs)."""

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
    agree = {k: None if v is None else round(v, 2) + 0.0 for k, v in res["label"]["agreement_with_true_rewards"].items()}
    if agree["per_episode_return"] is not None:  # rounded as printed, + 0.0 so that -0.001 reads +0.00
        print(f"the labels against the dataset's true rewards, Spearman's rho: {agree['per_episode_return']:+.2f} over "
              f"episode returns, {agree['per_step']:+.2f} over steps")
        if agree["per_episode_return"] < 0:
            print("warning: these labels order the dataset's episodes opposite to their true returns; an offline "
                  "learner is likely to learn the wrong task from them. Labelling is cheap: compare other presets or "
                  "preprocessors first (--preset P, --set preprocessor=NAME; docs/benchmarks/offline.md: the labellers "
                  "compared)")
    return 0


def _add_offline(sub: Any) -> None:
    """The ``otil offline`` subcommand."""
    from otil.offline.learners import ALGOS

    of = sub.add_parser(
        "offline", help="train an offline learner (IQL, TD3+BC) on a dataset, e.g. one relabelled by otil label",
        description="Train IQL (Kostrikov et al. 2022) or TD3+BC (Fujimoto and Gu 2021), TorchRL's losses with each "
        "paper's settings, on a dataset's transitions and its rewards (a labelled copy's pseudo-rewards: OTR; the "
        "true rewards kept beside them are never learnt from). The deterministic policy is scored in the real "
        "environment every --eval-every updates. Run directory, logs, checkpoints, --resume and otil report work as "
        "for otil train; the x axis counts gradient updates.",
        epilog="examples:\n"
        "  otil dataset suite --env dmc:walker_walk --expert data/experts/walker_walk --out datasets/walker\n"
        "  otil label --dataset datasets/walker/medium_replay.hdf5 --demos data/demos/walker_walk.npz \\\n"
        "      --out datasets/walker/medium_replay_otr.hdf5\n"
        "  otil offline --dataset datasets/walker/medium_replay_otr.hdf5 --out runs/walker_otr_iql\n"
        "  otil offline --resume runs/walker_otr_iql --updates 200000     # after a stop, or to train further")
    of.add_argument("--dataset", help="an .hdf5 file or a local Minari dataset id (otil's carry their environment)")
    of.add_argument("--out", help="run directory (refused if it holds a run, unless --overwrite)")
    of.add_argument("--algo", choices=ALGOS, default="iql", help="the offline learner (default iql)")
    of.add_argument("--env", help="environment to evaluate in; default: the dataset's record (give it for other files)")
    of.add_argument("--action-repeat", type=int, help="the dataset's action repeat, for files that do not record it")
    of.add_argument("--updates", type=int, help="gradient updates (default 100000); with --resume "
                    "a larger budget trains further")
    of.add_argument("--eval-every", type=int, default=10_000, help="updates between evaluations (default 10000)")
    of.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    of.add_argument("--checkpoint-every", type=int, default=10_000, help="updates between checkpoints (default 10000)")
    of.add_argument("--seed", type=int, default=0)
    of.add_argument("--agent", action="append", metavar="KEY=VALUE", dest="agent_overrides",
                    help="a learner setting (iql: expectile, temperature, lr, batch_size, reward_scale=none, ...; "
                    "td3bc: alpha, policy_delay, ...), repeatable")
    of.add_argument("--resume", metavar="RUN_DIR", help="continue this run from its last checkpoint")
    of.add_argument("--overwrite", action="store_true", help="start over in --out (deletes its run files)")
    of.add_argument("--device", default="cpu", help="torch device (default cpu)")
    of.add_argument("--no-progress", action="store_true", help="no bar: one line per evaluation")
    of.set_defaults(func=_offline, subparser=of)


def _offline(args: argparse.Namespace) -> int:
    from otil.commands import _agent_pairs
    from otil.offline.run import offline, resume_offline
    from otil.train.loop import LINES

    progress = LINES if args.no_progress else True
    if args.resume:
        res = resume_offline(args.resume, updates=args.updates, progress=progress)
        out = args.resume
    else:
        missing = [f for f in ("dataset", "out") if not getattr(args, f)]
        if missing:
            args.subparser.error(f"the following arguments are required: {', '.join('--' + m for m in missing)}")
        res = offline(dataset=args.dataset, out=args.out, algo=args.algo, env_id=args.env,
                      action_repeat=args.action_repeat, updates=args.updates or 100_000, eval_every=args.eval_every,
                      eval_episodes=args.eval_episodes, checkpoint_every=args.checkpoint_every, seed=args.seed,
                      agent_overrides=_agent_pairs(args.agent_overrides, "offline"), overwrite=args.overwrite,
                      progress=progress, device=args.device)
        out = args.out
    if res["interrupted"]:
        print(f"stopped at {res['updates']} updates; checkpoint saved. Continue with: otil offline --resume {out}")
    else:
        print(f"final evaluation return {res['final_eval_return']:.1f} after {res['updates']} updates "
              f"({res['updates_per_s']:.0f} updates/s); run directory {out}")
    return 0


def _add_dataset(sub: Any) -> None:
    """The ``otil dataset`` subcommand."""
    ds = sub.add_parser(
        "dataset", help="make offline datasets from otil runs: a policy's episodes, a replay, a mix, a D4RL-like suite",
        description="Write D4RL-style HDF5 datasets (with true rewards, and the environment and action repeat "
        "recorded) from otil's own runs. policy: episodes of a saved agent (its stochastic policy, or the "
        "deterministic one plus --noise); replay: the replay buffer of an otil rl run's checkpoint (medium-replay); "
        "mix: several datasets of one task in one file (medium-expert); suite: all of them for one task from one "
        "command (a SAC trained on the true reward for --medium-frames is the medium policy).",
        epilog="examples:\n"
        "  otil dataset suite --env dmc:walker_walk --expert data/experts/walker_walk --out datasets/walker\n"
        "  otil dataset policy --run runs/walker_60k --episodes 100 --out walker_medium.hdf5\n"
        "  otil dataset replay --run runs/walker_60k --out walker_medium_replay.hdf5\n"
        "  otil dataset mix walker_medium.hdf5 walker_expert.hdf5 --out walker_medium_expert.hdf5")
    ds.add_argument("kind", choices=("policy", "replay", "mix", "suite"), help="what to write (see above)")
    ds.add_argument("sources", nargs="*", help="mix: the datasets to put together")
    ds.add_argument("--run", help="policy / replay: the otil run (a finished rl, expert or train run; replay: rl)")
    ds.add_argument("--out", required=True, help="the .hdf5 file to write (suite: a directory)")
    ds.add_argument("--episodes", type=int, default=100, help="policy / suite: episodes per policy (default 100)")
    ds.add_argument("--noise", type=float, help="policy: deterministic actions plus N(0, noise^2), not the policy's own")
    ds.add_argument("--env", help="suite: the task, e.g. dmc:walker_walk")
    ds.add_argument("--expert", help="suite: the expert run of that task (e.g. data/experts/walker_walk)")
    ds.add_argument("--medium-frames", type=int, default=50_000,
                    help="suite: frames of true-reward SAC that make the medium policy (default 50000)")
    ds.add_argument("--seed", type=int, default=0)
    ds.add_argument("--minari", metavar="ID", help="also write a local Minari dataset of this id (policy, replay, mix)")
    ds.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refused)")
    ds.add_argument("--no-progress", action="store_true", help="no progress bar")
    ds.set_defaults(func=_dataset, subparser=ds)


def _dataset(args: argparse.Namespace) -> int:
    from otil.offline import make

    need = {"policy": ("run",), "replay": ("run",), "mix": (), "suite": ("env", "expert")}[args.kind]
    missing = [f for f in need if not getattr(args, f)]
    if missing:
        args.subparser.error(f"{args.kind} needs {', '.join('--' + m for m in missing)}")
    if args.kind == "mix" and len(args.sources) < 2:
        args.subparser.error("mix needs at least two datasets: otil dataset mix A.hdf5 B.hdf5 --out AB.hdf5")
    if args.kind != "mix" and args.sources:
        args.subparser.error(f"{args.kind} takes no positional datasets (got {' '.join(args.sources)})")
    if args.kind == "policy":
        res = make.policy_dataset(run=args.run, out=args.out, episodes=args.episodes, seed=args.seed, noise=args.noise,
                                  overwrite=args.overwrite, minari_id=args.minari, progress=not args.no_progress)
    elif args.kind == "replay":
        res = make.replay_dataset(run=args.run, out=args.out, overwrite=args.overwrite, minari_id=args.minari)
    elif args.kind == "mix":
        res = make.mix_datasets(sources=args.sources, out=args.out, overwrite=args.overwrite, minari_id=args.minari)
    else:
        from otil.train.loop import LINES

        man = make.make_suite(env_id=args.env, expert=args.expert, out=args.out, medium_frames=args.medium_frames,
                              episodes=args.episodes, seed=args.seed, overwrite=args.overwrite,
                              progress=LINES if args.no_progress else True)
        if man.get("interrupted"):
            print(f"stopped while training the medium policy ({man['medium_run']}); rerun the same command to continue")
            return 130
        for name, r in man["datasets"].items():
            print(f"{name}: {r['episodes']} episodes, {r['transitions']} transitions, mean return "
                  f"{r['mean_return']:.1f}: {r['out']}")
        return 0
    print(f"{res['episodes']} episodes, {res['transitions']} transitions, mean return {res['mean_return']:.1f} "
          f"(min {res['min_return']:.1f}, max {res['max_return']:.1f}): {res['out']}")
    return 0
