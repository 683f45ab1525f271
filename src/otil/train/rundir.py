"""A run directory is the user's: what ``otil train`` and ``otil rl`` may do with one.

- A new run refuses a directory that already holds a run (any of
  `RUN_FILES`): continue it with ``--resume DIR``, or start over with
  ``--overwrite``, which removes exactly those files (other files in the
  directory are left alone).
- One process at a time writes a run directory: `claim` holds an
  ``flock`` on ``DIR/run.lock`` for the whole run, and a second ``otil train``
  or ``otil rl`` on the same directory is refused with the first one's pid.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterator
from typing import Any

from otil.lockfile import Busy, exclusive

LOCK = "run.lock"
#: what a run writes into its directory; their presence makes the directory a run
RUN_FILES = ("config.json", "eval.csv", "train.csv", "checkpoint.pt", "agent.pt", "summary.json", "tb", "videos")


class RunDirError(ValueError):
    """A run directory that cannot be used as asked (holds a run, in use by another process)."""


class RunDirBusy(RunDirError):
    """Another process is writing the run directory (holds its lock): a grid may leave it to that process."""


def existing_run_files(out: str) -> list[str]:
    """The run files (`RUN_FILES`) that ``out`` holds."""
    return [name for name in RUN_FILES if os.path.exists(os.path.join(out, name))]


def check_no_links(out: str) -> None:
    """Refuse a run directory whose own files (`RUN_FILES`, the lock, anything inside ``tb`` and
    ``videos``) include a symbolic link: resuming would append to, and ``--overwrite`` delete, whatever it
    points at outside the run. (The directory itself may be a link, e.g. to a scratch disk.)"""
    links = [name for name in (*RUN_FILES, LOCK) if os.path.islink(os.path.join(out, name))]
    for sub in ("tb", "videos"):
        d = os.path.join(out, sub)
        if os.path.isdir(d) and not os.path.islink(d):
            for root, dirs, files in os.walk(d):
                links += [os.path.relpath(os.path.join(root, n), out) for n in (*dirs, *files)
                          if os.path.islink(os.path.join(root, n))]
    if links:
        raise RunDirError(f"{out}: {', '.join(sorted(links))} is a symbolic link; otil writes and deletes only a "
                          "run's own files, never what a link points to. Replace the link with the file itself, "
                          "or use another --out")


def clear_stale_temporaries(out: str) -> None:
    """Remove checkpoint temporaries (``.checkpoint.pt.tmp-PID``) left by a process killed while it wrote one
    (a live writer holds the run's lock, so none is in use here)."""
    try:
        names = os.listdir(out)
    except OSError:
        return
    for name in names:
        path = os.path.join(out, name)
        if name.startswith(".") and ".tmp-" in name and os.path.isfile(path) and not os.path.islink(path):
            os.remove(path)


def write_json(path: str, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` through a temporary file and a rename: a full disk leaves no empty or
    half-written file, and the error names the path (a write error alone names no file)."""
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise OSError(exc.errno, f"could not write {path}: {exc.strerror or exc}", path) from exc


def prepare_new(out: str, *, overwrite: bool, command: str) -> None:
    """Make ``out`` ready for a new run: refuse one that holds a run unless ``overwrite`` (then clear it)."""
    check_no_links(out)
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
    """Hold ``out`` for this process while the block runs; another process holding it: `RunDirError`."""
    stack = contextlib.ExitStack()
    if os.path.islink(os.path.join(out, LOCK)):
        raise RunDirError(f"{out}: {LOCK} is a symbolic link; replace it with the file itself, or use another --out")
    try:
        stack.enter_context(exclusive(os.path.join(out, LOCK)))
    except Busy as busy:
        raise RunDirBusy(f"{out} is being written by another otil process ({busy.holder}); wait for it, or stop "
                         f"it (Ctrl-C, or kill -INT PID) and continue with --resume {out}") from None
    with stack:
        check_no_links(out)  # before a resume appends to eval.csv or a new run clears the directory
        clear_stale_temporaries(out)
        yield
