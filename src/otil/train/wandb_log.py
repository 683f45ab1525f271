"""Weights & Biases logging of a run (``--wandb``), off by default; TensorBoard stays the record.

    otil train ... --wandb --wandb-project otil --wandb-group walker    # one W&B run per run directory
    otil sweep ... --wandb                                              # group: the sweep; name: the cell id

The W&B run mirrors the run's TensorBoard scalars (``sync_tensorboard``: evaluation returns, episode
returns, rewarder diagnostics, agent losses, x axis = frames) and gets each evaluation video
(``--video``). Its config is the run's ``config.json``. Its id is kept in ``<run>/wandb.json``, so a
resumed run (``--resume``) goes on in the same W&B run. Set ``WANDB_MODE=offline`` to log without a
network (``wandb sync`` uploads later); W&B writes under ``<run>/wandb``.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from typing import Any

#: the keys of ``--wandb`` settings (``imitate(wandb=...)``, ``rl(wandb=...)``)
KEYS = ("project", "group", "name", "entity", "tags", "mode")
ID_FILE = "wandb.json"


def check_settings(settings: dict[str, Any] | None) -> dict[str, Any] | None:
    """``settings`` with unknown keys refused; None (or False) means W&B is off."""
    if not settings:
        return None
    unknown = sorted(set(settings) - set(KEYS))
    if unknown:
        raise ValueError(f"unknown W&B setting(s) {', '.join(unknown)}; valid: {', '.join(KEYS)}")
    return dict(settings)


@contextlib.contextmanager
def wandb_run(out: str, settings: dict[str, Any] | None) -> Iterator[Any]:
    """A W&B run for the run in ``out`` while the block trains (None, and nothing imported, when off).

    Started before the run's TensorBoard writer exists, so that W&B mirrors its scalars.
    """
    settings = check_settings(settings)
    if settings is None:
        yield None
        return
    try:
        import wandb
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError("--wandb needs Weights & Biases: pip install 'otil[wandb]' (or pip install wandb)",
                                  name="wandb") from exc
    id_path = os.path.join(out, ID_FILE)
    run_id = None
    if os.path.exists(id_path):
        with open(id_path) as f:
            run_id = json.load(f).get("id")
    config = {}
    if os.path.exists(os.path.join(out, "config.json")):
        with open(os.path.join(out, "config.json")) as f:
            config = json.load(f)
    run = wandb.init(project=settings.get("project") or "otil", group=settings.get("group"),
                     name=settings.get("name") or os.path.basename(os.path.abspath(out)), entity=settings.get("entity"),
                     tags=settings.get("tags"), mode=settings.get("mode"), dir=out, id=run_id, resume="allow",
                     config=config, sync_tensorboard=True, reinit="finish_previous")
    with open(id_path, "w") as f:
        json.dump({"id": run.id, "project": run.project, "url": getattr(run, "url", None)}, f)
    try:
        yield run
    finally:
        run.finish()


def log_video(path: str, frame: int) -> None:
    """An evaluation video to the active W&B run, if there is one (``wandb`` imported and a run started)."""
    wandb = sys.modules.get("wandb")
    if wandb is not None and getattr(wandb, "run", None) is not None and os.path.exists(path):
        wandb.log({"eval/video": wandb.Video(path, format="mp4"), "eval/video_frame": frame})
