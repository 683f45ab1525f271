"""A sweep directory's manifest and lock: which cells it holds, their state, and one process at a time.

``SWEEP_DIR/manifest.json`` holds every cell (parameters, state, attempts, timings, final return, error)
and the groups (suites or the grid) with each cell's label in their figure; it is written atomically.
``SWEEP_DIR/sweep.lock`` is an ``flock`` held while a process plans or runs the sweep.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Iterator
from typing import Any

from otil import __version__
from otil.experiments.grid import SweepError, cell_id, normalize
from otil.lockfile import Busy, exclusive

MANIFEST = "manifest.json"
LOCK = "sweep.lock"
CELLS = "cells"
STOP = "STOP"
STATES = ("pending", "running", "done", "failed", "interrupted")


def cell_status(run_dir: str) -> str:
    """From the files, not the manifest (which a killed sweep may have left saying 'running'):
    ``done`` (the run finished), ``resume`` (it has a checkpoint) or ``new``."""
    try:
        with open(os.path.join(run_dir, "summary.json")) as f:
            s = json.load(f)
        if not s.get("interrupted") and s.get("final_eval_return") is not None:
            return "done"
    except (OSError, ValueError):
        pass
    return "resume" if os.path.exists(os.path.join(run_dir, "checkpoint.pt")) else "new"


def load_manifest(out: str) -> dict[str, Any]:
    path = os.path.join(out, MANIFEST)
    if not os.path.exists(path):
        return {"otil_version": __version__, "created": time.time(), "cells": {}, "groups": {}}
    with open(path) as f:
        m = json.load(f)
    if not isinstance(m, dict) or not isinstance(m.get("cells"), dict) or "groups" not in m:
        raise SweepError(f"{path} is not an otil sweep manifest")
    for cid, cell in m["cells"].items():
        if not isinstance(cell, dict):
            raise SweepError(f"{path}: cell {cid!r} is not a record; the manifest was edited or is damaged")
        cell["dir"] = cell_dir(cid, manifest=path)  # from the id, never from the file: no '../' escapes
    return m


def cell_dir(cid: str, *, manifest: str = MANIFEST) -> str:
    """A cell's run directory, ``cells/<id>``, for a well-formed id (ASCII letters, digits and ``._=-``, as
    [`otil.experiments.grid.cell_id`][otil.experiments.grid.cell_id] makes them); anything else was not written by otil."""
    from otil.experiments.grid import MAX_ID

    if (not isinstance(cid, str) or not cid or len(cid) > MAX_ID or cid in (".", "..")
            or any(not (c.isascii() and (c.isalnum() or c in "._=-")) for c in cid)):
        raise SweepError(f"{manifest}: cell id {cid!r} is not one otil makes (ASCII letters, digits, '._=-', at "
                         f"most {MAX_ID} characters); the manifest was edited or is damaged")
    return os.path.join(CELLS, cid)


@contextlib.contextmanager
def locked(out: str) -> Iterator[None]:
    """Hold the sweep at ``out`` for this process (re-entrant); another process that holds it: ``SweepError``.

    An ``flock`` on ``out/sweep.lock`` (`otil.lockfile.exclusive`), released when the block ends
    or the process dies; the file names the holder for the refusal's message.
    """
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(exclusive(os.path.join(out, LOCK)))
    except Busy as busy:
        raise SweepError(f"{out} is in use by another otil sweep ({busy.holder}); see its progress with: otil report "
                         f"{out}; wait for it to finish, or stop it (Ctrl-C, or kill -INT PID) and continue "
                         f"with: otil sweep --resume {out}") from None
    with stack:
        yield


def save_manifest(out: str, manifest: dict[str, Any]) -> None:
    """Atomic: a reader (``otil report`` while the sweep runs) never sees a torn file."""
    manifest["updated"] = time.time()
    path = os.path.join(out, MANIFEST)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(manifest, f, indent=1)
    os.replace(tmp, path)


def plan(out: str, cells: list[tuple[dict[str, Any], str, str]], *, groups: dict[str, dict[str, Any]] | None = None,
         defaults: dict[str, Any] | None = None, demos: str | dict[str, str] | None = None, save: bool = True
         ) -> tuple[dict[str, Any], list[str]]:
    """Add ``cells`` (parameters, label, group name) to the sweep at ``out``; returns its manifest and their ids.

    Cells already there keep their state; every cell is checked before any is written (``save=False``:
    nothing is).
    """
    planned = []
    for params, label, group in cells:
        p = normalize(params, defaults=defaults or {}, demos=demos)
        planned.append((cell_id(p), p, label, group))
    with locked(out) if save else contextlib.nullcontext():
        manifest = load_manifest(out)
        for cid, p, label, group in planned:
            cell = manifest["cells"].setdefault(cid, {"dir": os.path.join(CELLS, cid), "state": "pending",
                                                      "attempts": 0})
            cell["params"] = p
            g = manifest["groups"].setdefault(group, {"members": []})
            g.update((groups or {}).get(group, {}))
            if [cid, label] not in g["members"]:
                g["members"].append([cid, label])
        if save:
            save_manifest(out, manifest)
    return manifest, list(dict.fromkeys(cid for cid, _, _, _ in planned))
