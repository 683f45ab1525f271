"""The flags that several ``otil`` subcommands share (seeds, compile, W&B, --config, the backbone's and the
environment's), and the help formatter of the subcommands with examples; `otil.cli` builds the parser.
"""

from __future__ import annotations

import argparse

from otil.commands import BACKBONE_CHOICES, BACKBONE_HELP


class _Help(argparse.HelpFormatter):
    """Wraps prose as argparse's default formatter does, and keeps indented lines (the examples) as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        import textwrap

        return "\n".join(indent + line if not line or line.startswith(" ") else
                         textwrap.fill(line, width, initial_indent=indent, subsequent_indent=indent)
                         for line in text.splitlines())


def _seeds_flags(parser: argparse.ArgumentParser) -> None:
    """--seeds and --matmul-dtype of ``otil rl`` and ``otil train``."""
    parser.add_argument("--seeds", default=None, metavar="SEEDS",
                        help="train these seeds (e.g. 0-9 or 0,2,5) in one process as one batched computation, each "
                        "a run of its own under OUT/seed_<s> (SAC or DDPG from states; several times the frames/s of one run "
                        "per seed on a CPU, docs/benchmarks.md). --resume OUT continues them all")
    parser.add_argument("--matmul-dtype", choices=["float32", "bfloat16"], default=None,
                        help="with --seeds: the hidden layers' products in float32 (default) or bfloat16 (faster on "
                        "CPUs with AMX and on GPUs; weights, gradients and Adam stay float32)")


def _compile_flag(parser: argparse.ArgumentParser) -> None:
    """--compile of ``otil rl``, ``otil expert`` and ``otil train`` ([`otil.agents.compiled`][otil.agents.compiled])."""
    # otil.agents.compiled.COMPILE_MODES, spelled out so that the parser needs no torch (a test keeps them equal)
    parser.add_argument("--compile", choices=["default", "reduce-overhead"], default=None, metavar="MODE",
                        help="torch.compile the backbone's critic and actor losses (SAC, DDPG, DrQ-v2): 'default', or "
                        "'reduce-overhead' (adds CUDA graphs, for GPUs). Off by default: on this project's 2-core CPU it "
                        "measured no faster (docs/benchmarks.md); a failed compilation warns and runs eagerly")


def _wandb_flags(parser: argparse.ArgumentParser) -> None:
    """--wandb and its settings (``otil rl``, ``otil train``, ``otil sweep``; [`otil.train.wandb_log`][otil.train.wandb_log])."""
    parser.add_argument("--wandb", action="store_true",
                        help="also log to Weights & Biases (TensorBoard's scalars and the evaluation videos; "
                        "WANDB_MODE=offline logs without a network); pip install 'otil[wandb]'")
    parser.add_argument("--wandb-project", default=None, help="with --wandb: the W&B project (default otil)")
    parser.add_argument("--wandb-group", default=None, help="with --wandb: the W&B group (a sweep: its directory's name)")
    if parser.prog.split()[-1] != "sweep":
        parser.add_argument("--wandb-name", default=None, help="with --wandb: the W&B run's name (default: the run "
                            "directory's name)")


FRAME_SIZE_HELP = ("DMC pixels: the side of the rendered square frame (default 84, the paper's); a smaller frame is "
                   "a CPU-sized choice (docs/benchmarks.md). Pixel demos must be rendered at the same size: "
                   "otil demos --pixels --frame-size N")


def _config_flag(parser: argparse.ArgumentParser) -> None:
    """--config of ``otil rl`` and ``otil train`` (`otil.cli_config`)."""
    parser.add_argument("--config", metavar="FILE",
                        help="settings from a JSON, YAML or TOML file, under the flags given here: the flags by name "
                        "(hidden-dim: 256, agent: {tau: 0.005}), or a run's own config.json, which starts that run "
                        "again (add --seed N for another seed)")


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
    parser.add_argument("--frame-size", type=int, default=None, metavar="N", help=FRAME_SIZE_HELP)
    parser.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations (default 10000)")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    parser.add_argument("--checkpoint-every", type=int, default=50_000, help="frames between checkpoints (default 50000)")
    parser.add_argument("--device", default=None, help="torch device, e.g. cpu (default) or cuda; with --resume: the "
                        "run's own unless given")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
