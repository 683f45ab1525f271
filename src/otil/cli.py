"""The ``otil`` command line: the parser and ``main``. Subcommands are thin: parse, call a library
function (their handlers: `otil.commands`, `otil.commands_experiments` and `otil.cli_offline`; the flags
several share: `otil.cli_flags`).

``otil quickstart`` (the main job: imitation on the shipped demos),
``otil train`` (imitation, any method and override), ``otil eval``,
``otil sweep`` (grids and the paper's suites, local or Ray), ``otil report``,
``otil figure`` (Figures 2 and 3), ``otil rl`` / ``otil expert`` / ``otil demos`` (experts and
their demonstrations), ``otil rewards-demo`` and ``otil presets`` (the
rewarders on a toy task, and Table 1 as resolved).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from otil import __version__

from otil.commands import (  # noqa: F401 - the handlers, and names the tests and benchmarks import from here
    _rewards_demo, _presets, _rl, _expert, _demos, BACKBONE_CHOICES,
    BACKBONE_HELP, REWARD_FLAGS, _train, _quickstart, _eval, _import, _export,
)
from otil.commands_experiments import _figure, _report, _rescore, _sweep  # noqa: F401
from otil.cli_flags import (
    FRAME_SIZE_HELP, _compile_flag, _config_flag, _Help, _rl_flags, _seeds_flags, _wandb_flags,
)
from otil.cli_offline import _add_dataset, _add_label, _add_offline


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
    _compile_flag(rl)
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
               "      --frames 300000 --seeds 0-2 --out experts/walker_walk --demos 10 \\\n"
               "      --demos-out data/demos/walker_walk.npz",
        formatter_class=_Help)
    ex.add_argument("--env", required=True, help="environment id, e.g. dmc:cartpole_swingup")
    ex.add_argument("--seeds", default="0-9", help="seeds, e.g. 0-9 or 0,2,5 (default 0-9, as the paper)")
    ex.add_argument("--frames", type=int, default=200_000, help="frames per seed (default 200000)")
    ex.add_argument("--out", required=True, help="directory for the runs")
    _rl_flags(ex)
    _compile_flag(ex)
    ex.add_argument("--demos", type=int, default=0, metavar="N", help="then roll out N demos of the best seed (default 0: none; the paper: 10)")
    ex.add_argument("--demos-out", default=None, help="the demo set's file (default OUT/demos.npz)")
    ex.add_argument("--pixels", action="store_true", help="with --demos: also record the frames (at --frame-size)")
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
    dm.add_argument("--pixels", action="store_true", help="also record the frames (84x84 unless --frame-size), for "
                    "pixel-based imitation")
    dm.add_argument("--frame-size", type=int, default=None, metavar="N",
                    help="a state expert's frames at this side (default 84; a pixel expert records at its own size)")
    dm.add_argument("--overwrite", action="store_true", help="replace --out if it exists (otherwise refused)")
    dm.add_argument("--no-progress", action="store_true", help="no progress bar")
    dm.set_defaults(func=_demos)


def _add_train(sub: Any) -> None:
    """The ``otil train`` subcommand."""
    tr = sub.add_parser(
        "train", help="imitation from observations: otil, pwil, sil, gwil, gdtw (the paper), temporal_ot, orca, "
        "min_distance, segment_matching, or dac (Algorithm 1)",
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
        "  otil train ... --method orca --init-from runs/tot   # ORCA as its authors train it\n"
        "  otil train ... --seeds 0-9 --out runs/otil10    # 10 seeds in one process, runs/otil10/seed_<s>\n"
        "  otil train --config runs/otil/config.json --seed 1 --out runs/otil_s1   # another seed")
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
    tr.add_argument("--init-from", metavar="RUN_DIR",
                    help="start the agent from this finished run's (actor, critic, optimisers; same task and backbone), "
                    "with a new replay and this run's reward: ORCA as its authors train it, after --method temporal_ot. "
                    "Unless given: --seed-frames 0 and --agent actor_delay_frames=12000 (critic-only updates first), "
                    "as the authors'")
    _seeds_flags(tr)
    _config_flag(tr)
    _wandb_flags(tr)
    _compile_flag(tr)
    tr.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations (default 10000)")
    tr.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    tr.add_argument("--checkpoint-every", type=int, default=50_000, help="frames between checkpoints (default 50000)")
    tr.add_argument("--action-repeat", type=int, default=None,
                    help="frames per agent step (DMC default 2, as the paper); demos recorded at a divisor of it are subsampled")
    tr.add_argument("--frame-size", type=int, default=None, metavar="N", help=FRAME_SIZE_HELP)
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
        rw.add_argument(f"--{flag}", type=typ, default=None, help=help_,
                        metavar="{true,false}" if typ.__name__ == "boolean" else None)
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
        "      --plot rescore.png\n"
        "  otil rescore --run runs/cartpole_pixels_rl --demos cartpole_64.npz --frames 0:40000 \\\n"
        "      --variant random=otil,preprocessor=random_encoder --variant otil \\\n"
        "      --variant tcn=otil,preprocessor=tcn_encoder\n"
        "      (pixels: a random encoder, the run's checkpointed agent encoder, one trained on the\n"
        "      demos' frames)")
    rs.add_argument("--run", required=True, help="run directory of 'otil train' or 'otil rl' on DMC states or pixels, with its "
                    "checkpoint.pt")
    rs.add_argument("--demos", help="demonstration set to score against (default: the run's own; needed for an "
                    "'otil rl' run)")
    rs.add_argument("--variant", action="append", metavar="[LABEL=]PRESET[,key=value...]",
                    help="a rewarder to score with (repeatable). PRESET: any of otil train's --method presets, or dac (a dac "
                    "run's own discriminator); keys: any reward override (preprocessor, cost, solver, squash, aggregate, "
                    "top_k, scale, eps, ...). Default: the run's own rewarder")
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
    rp.add_argument("--strict", action="store_true",
                    help="refuse runs that repeat another run's configuration and seed (a copied run directory, a "
                    "command run twice); by default each such duplicate is left out and listed, never counted as "
                    "another seed")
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
        "  otil sweep --out sweeps/main --grid method=otil,pwil,dac seed=0-9 \\\n"
        "      env=dmc:cartpole_swingup,dmc:walker_walk\n"
        "  otil sweep --out sweeps/fig7 --suite cost --tasks dmc:cartpole_swingup --seeds 3 --frames 100000\n"
        "  otil sweep --out sweeps/fig4 --suite states --engine ray --address auto --gpus-per-run 0.25 \\\n"
        "      --device cuda\n"
        "  otil sweep --resume sweeps/fig7 && otil report sweeps/fig7\n"
        "grid keys: env, obs, method, seed, frames, demos, action_repeat, eval_every, any rewarder override\n"
        "  (cost, top_k, squash, ...), hidden_dim, lr, batch_size, seed_frames, agent.NAME;\n"
        "  values V1,V2 or A-B.")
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
    sw.add_argument("--slurm-requeues", type=int, default=3, metavar="N",
                    help="submitit: how many times a job may reach its time limit or be pre-empted and be requeued "
                    "before it counts as failed (default 3, submitit's): a cell of many --slurm-time's work needs more")
    sw.add_argument("--submitit-cluster", choices=["auto", "slurm", "local"], default="auto",
                    help="submitit: slurm, or local (submitit's local executor, this machine); auto: slurm where "
                    "sbatch exists")
    sw.add_argument("--batch-seeds", action="store_true",
                    help="run the cells that differ only in their seed (SAC or DDPG from states) in one process as one "
                    "batched group of seeds (as otil train --seeds; each stays its own cell and run directory); "
                    "a group takes one worker and --threads-per-run threads")
    _wandb_flags(sw)
    sw.add_argument("--dry-run", action="store_true",
                    help="show the plan and stop: every cell with its budget and an estimated time on this machine "
                         "(a few seconds of timing per distinct backbone setting), and the cells whose task lacks "
                         "demos, with the command that makes them")
    sw.add_argument("--no-estimate", action="store_true", help="with --dry-run: skip the timing")
    sw.add_argument("--no-progress", action="store_true", help="one line per finished cell instead of a bar")
    sw.set_defaults(func=_sweep, subparser=sw)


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
    exp = sub.add_parser("export", help="a demo set as a Minari dataset, or a run as a policy-only expert",
                         description="minari: write an otil demo set as a local Minari dataset (under "
                         "MINARI_DATASETS_PATH); states as Box, pixels losslessly as uint8 in a Dict observation. "
                         "policy: copy a finished run (config, eval.csv, summary) with an agent.pt that keeps only "
                         "what acting needs (SAC: the actor; DDPG / DrQ-v2: encoder and actor; DQN: the Q-network), "
                         "in float32: it rolls out the same demos and scores the same with otil demos and otil eval "
                         "at a fraction of the size (27 MB to 7 MB for DQN on Atari), but cannot train further.")
    exp.add_argument("format", choices=["minari", "policy"])
    exp.add_argument("--demos", help="minari: otil demo set (.npz)")
    exp.add_argument("--dataset", help="minari: Minari dataset id, e.g. otil/cartpole_swingup/expert-v0")
    exp.add_argument("--run", help="policy: a finished otil rl / otil train run directory")
    exp.add_argument("--out", help="policy: the expert directory to write, e.g. data/experts/Freeway")
    exp.add_argument("--overwrite", action="store_true", help="policy: replace the run files in --out if it holds a run")
    exp.set_defaults(func=_export)


def _add_presets(sub: Any) -> None:
    """The ``otil presets`` subcommand."""
    pre = sub.add_parser("presets", help="list the rewarder presets of Table 1 as resolved by otil")
    pre.add_argument("--pixels", action="store_true", help="show the defaults for pixel observations")
    pre.set_defaults(func=_presets)


#: an example per command without one of its own (``--help`` ends with it)
EXAMPLES = {
    "rewards-demo": "  otil rewards-demo --preset otil --preset pwil   # two presets on the toy task",
    "rl": "  otil rl --env dmc:walker_walk --backbone ddpg --hidden-dim 256 --lr 3e-4 --frames 300000 \\\n"
             "      --out runs/walker\n"
          "  otil rl --resume runs/walker --frames 500000      # train further from the last checkpoint\n"
          "  otil rl --env dmc:cartpole_swingup --seeds 0-9 --out runs/cartpole10   # 10 seeds in one process",
    "demos": "  otil demos --expert data/experts/walker_walk --num 10 --out walker.npz\n"
             "  otil demos --expert data/experts/cartpole_swingup --pixels --out cartpole_pixels.npz",
    "quickstart": "  otil quickstart                                  # about 3 minutes on 2 CPU cores\n"
                  "  otil quickstart --frames 30000 --out runs/qs --overwrite",
    "eval": "  otil eval --run runs/otil --episodes 10 --video runs/otil/episode.mp4",
    "report": "  otil report sweeps/fig7                           # a sweep: each figure's curves and table\n"
              "  otil report --runs runs/otil runs/pwil --out report   # run directories\n"
              "  otil report sweeps/fig4 --partial                 # draw unfinished runs as they are",
    "figure": "  otil figure 2 --run runs/otil --out fig2.png\n  otil figure 3 --out fig3.png",
    "import": "  otil import rot --file expert_demos.pkl --env dmc:cartpole_swingup --out cartpole.npz\n"
              "  otil import minari --dataset mujoco/pendulum/expert-v0 --out pendulum.npz   # env from the dataset\n"
              "  otil import imitation --file rollouts.pkl --env gym:Pendulum-v1 --out pendulum.npz",
    "export": "  otil export minari --demos data/demos/cartpole_swingup.npz --dataset otil/cartpole/expert-v0\n"
              "  otil export policy --run runs/freeway_dqn --out data/experts/Freeway   # a policy-only expert",
    "presets": "  otil presets            # Table 1's rows as otil resolves them from states\n"
               "  otil presets --pixels",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="otil",
        description="Imitation learning from observations with optimal transport "
        "('A Deeper Look at Optimal Transport for Imitation Learning').",
    )
    parser.add_argument("--version", action="version", version=f"otil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in (_add_rewards_demo, _add_rl, _add_expert, _add_demos, _add_train, _add_quickstart, _add_eval,
                _add_rescore, _add_report, _add_sweep, _add_figure, _add_import, _add_export, _add_presets,
                _add_label, _add_offline, _add_dataset):
        add(sub)
    for name, sp in sub.choices.items():  # every command: wrapped prose, and an example at the end of --help
        sp.formatter_class = _Help
        if not sp.epilog and name in EXAMPLES:
            sp.epilog = "example:\n" + EXAMPLES[name] if "\n" not in EXAMPLES[name] else "examples:\n" + EXAMPLES[name]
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
          "wandb": "wandb", "submitit": "slurm", "imageio_ffmpeg": "dmc", "imageio": "dmc"}


def missing_module_message(exc: ModuleNotFoundError) -> str:
    """One line: which module is missing and the pip line that installs it."""
    top = (exc.name or "").split(".")[0]
    if top in EXTRAS:
        return f"{top} is not installed; pip install 'otil[{EXTRAS[top]}]'"
    return f"{exc}; install the package that provides {top or 'it'}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
