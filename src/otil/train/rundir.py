"""A run directory is the user's: what ``otil train`` and ``otil rl`` may do with one.

- A new run refuses a directory that already holds a run (any of
  :data:`RUN_FILES`): continue it with ``--resume DIR``, or start over with
  ``--overwrite``, which removes exactly those files (other files in the
  directory are left alone).
- One process at a time writes a run directory: :func:`claim` holds an
  ``flock`` on ``DIR/run.lock`` for the whole run, and a second ``otil train``
  or ``otil rl`` on the same directory is refused with the first one's pid.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator

from otil.lockfile import Busy, exclusive

LOCK = "run.lock"
#: what a run writes into its directory; their presence makes the directory a run
RUN_FILES = ("config.json", "eval.csv", "train.csv", "checkpoint.pt", "agent.pt", "summary.json", "tb", "videos")


class RunDirError(ValueError):
    """A run directory that cannot be used as asked (holds a run, in use by another process)."""


def existing_run_files(out: str) -> list[str]:
    """The run files (:data:`RUN_FILES`) that ``out`` holds."""
    return [name for name in RUN_FILES if os.path.exists(os.path.join(out, name))]


def prepare_new(out: str, *, overwrite: bool, command: str) -> None:
    """Make ``out`` ready for a new run: refuse one that holds a run unless ``overwrite`` (then clear it)."""
    found = existing_run_files(out)
    if found and not overwrite:
        raise RunDirError(f"{out} already holds a run ({', '.join(found)}); continue it with: otil {command} "
                          f"--resume {out}, or start it over with --overwrite (deletes those files), or pick "
                          "another --out")
    for name in found:
        path = os.path.join(out, name)
        shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
    os.makedirs(out, exist_ok=True)


@contextlib.contextmanager
def claim(out: str) -> Iterator[None]:
    """Hold ``out`` for this process while the block runs; another process holding it: :class:`RunDirError`."""
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(exclusive(os.path.join(out, LOCK)))
    except Busy as busy:
        raise RunDirError(f"{out} is being written by another otil process ({busy.holder}); wait for it, or stop "
                          f"it (Ctrl-C, or kill -INT PID) and continue with --resume {out}") from None
    with stack:
        yield
