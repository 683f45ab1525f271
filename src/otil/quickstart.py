"""The main job: ``otil quickstart`` imitates the shipped demonstrations on a 2-core CPU.

It composes training (`otil.train`) and reporting (`otil.experiments`), so it lives above both. It is
``otil train --method otil`` on ``dmc:cartpole_swingup`` from states with
the 10 shipped demos, observations only, and a CPU-sized backbone:

- SAC with hidden width 256 (the paper's 1024 is for GPUs),
- learning rate and seed frames set for a short budget (``QUICKSTART_AGENT``;
  the paper's Table 2 values are 1e-4 and 12000, sized for 1M-frame runs),
- action repeat 8 instead of 2 (PlaNet's and DrQ's setting for cartpole): a
  quarter of the agent steps and updates per frame. The shipped demos were
  recorded at repeat 2 and are subsampled to every 4th observation, which is
  what an agent acting every 8 frames observes of the same expert.

everything else as in the paper (OTIL's rewarder: rolling agent standard-scaling,
cosine cost, Sinkhorn, top-3, reward scale 10). It ends with the true return
next to the expert's and ``learning_curve.png`` in the run directory.
"""

from __future__ import annotations

import os
from typing import Any

from otil.data.shipped import SHIPPED_DEMOS
from otil.experiments.plots import plot_curves
from otil.experiments.runs import find_runs
from otil.train.checkpoint import CHECKPOINT
from otil.train.imitate import imitate, resume_imitate

QUICKSTART_ENV = "dmc:cartpole_swingup"
QUICKSTART_FRAMES = 100_000
QUICKSTART_ACTION_REPEAT = 8
QUICKSTART_AGENT: dict[str, Any] = {"hidden_dim": 256, "lr": 1e-3, "seed_frames": 4000}
__all__ = ["QUICKSTART_ACTION_REPEAT", "QUICKSTART_AGENT", "QUICKSTART_ENV", "QUICKSTART_FRAMES", "SHIPPED_DEMOS",
           "quickstart"]


def _check_is_quickstart(out: str) -> None:
    """Continue only a quickstart run: another command's run in ``out`` (an interrupted ``otil train`` of
    30000 frames) would otherwise be resumed with the quickstart's settings and budget."""
    import json

    from otil.train.rundir import RunDirError

    try:
        with open(os.path.join(out, "config.json")) as f:
            args = json.load(f).get("args", {})
    except (OSError, ValueError):
        args = None
    mine = (isinstance(args, dict) and args.get("env_id") == QUICKSTART_ENV and args.get("method") == "otil"
            and args.get("action_repeat") == QUICKSTART_ACTION_REPEAT
            and args.get("agent_overrides") == QUICKSTART_AGENT and not args.get("reward_overrides"))
    if not mine:
        raise RunDirError(f"{out} holds a run that is not a quickstart run; continue it with its own command "
                          f"(otil train --resume {out}), or give otil quickstart another --out "
                          f"(or --overwrite to delete it and start the quickstart there)")


def quickstart(*, out: str = "runs/quickstart", frames: int | None = None, seed: int = 0, progress: bool = True,
               demos: str | None = None, overwrite: bool = False) -> dict[str, Any]:
    """Run the quickstart imitation job; returns the run summary plus ``plot`` (the learning-curve PNG).

    A quickstart run already in ``out`` (it has a checkpoint) is continued, or shown again if it finished;
    ``overwrite`` starts it over.
    """
    demos = demos or SHIPPED_DEMOS
    if not os.path.exists(demos):
        raise FileNotFoundError(f"no demonstrations at {demos}: otil's package ships them (otil/shipped); "
                                "reinstall otil, or make demos with 'otil expert' and 'otil demos' and pass them "
                                "to 'otil train --demos'")
    frames = QUICKSTART_FRAMES if frames is None else frames
    if frames < 1000:
        raise ValueError(f"--frames must be at least 1000 (one cartpole_swingup episode), got {frames}")
    if not overwrite and os.path.exists(os.path.join(out, CHECKPOINT)):
        _check_is_quickstart(out)
        summary = resume_imitate(out, frames=frames, progress=progress)
        summary["plot"] = plot_curves(find_runs([out]), os.path.join(out, "learning_curve.png"),
                                      title="otil quickstart: imitation from observations only")
        return summary
    summary = imitate(overwrite=overwrite, env_id=QUICKSTART_ENV, demos=demos, out=out, method="otil", frames=frames, seed=seed,
                      eval_every=max(frames // 12, 1000), eval_episodes=5, checkpoint_every=frames // 2,
                      action_repeat=QUICKSTART_ACTION_REPEAT, progress=progress, agent_overrides=dict(QUICKSTART_AGENT))
    summary["plot"] = plot_curves(find_runs([out]), os.path.join(out, "learning_curve.png"),
                                  title="otil quickstart: imitation from observations only")
    return summary
