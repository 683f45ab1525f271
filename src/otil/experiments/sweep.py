"""Sweeps: grids of ``otil train`` runs on one machine or a Ray cluster (``otil sweep``).

    SWEEP_DIR/
      manifest.json      every cell: its parameters, state, attempts, timings, final return, error;
                         and the groups (suites or the grid) with each cell's label in their figure
      cells/<id>/        one ``otil train`` run directory per cell, plus params.json and log.txt

A cell is one call of [`otil.train.imitate.imitate`][otil.train.imitate.imitate]; its id is readable
(task, observations, method, overrides, seed) and ends in a digest of every
parameter, demo contents included, so the same experiment always lands in the
same directory and a changed one never reuses it. Overrides equal to the
method's default are dropped first, so e.g. ``top_k=3`` of Figure 11 and
``cost=cosine`` of Figure 7 are the same OTIL cell, run once.

Each cell runs in a fresh process (``python -m otil.experiments.cell``), so
runs share no state, a crash (even a segfault) is that cell's alone, and its
output goes to the cell's ``log.txt``. Running a sweep again is idempotent: a
cell whose run finished is skipped, one with a checkpoint resumes from it,
one that failed is tried again. On Ctrl-C (SIGINT) or SIGTERM every running
cell gets SIGINT (on Ray through a ``STOP`` file in its directory, which the
task watches), checkpoints at its next episode end and exits; the sweep
records them as interrupted and returns. A second Ctrl-C kills them (each
keeps its last periodic checkpoint).

One process at a time plans or runs a sweep directory: it holds an exclusive
lock on ``SWEEP_DIR/sweep.lock`` while it does, and a second ``otil sweep`` on
the same directory is refused with the holder's pid, rather than both keeping
a manifest in memory and the last to save dropping the other's cells. The lock
is an ``flock``, so it dies with its process: a killed sweep leaves none.

Engines: ``local`` (default) is a pool of ``workers`` processes on this
machine, ``threads`` torch threads each; ``submitit`` submits each cell as a SLURM job
(`otil.experiments.slurm`: requeued from its checkpoint on pre-emption); ``ray`` submits each cell as a Ray
task with ``cpus_per_run`` CPUs and ``gpus_per_run`` GPUs (fractions let runs
share a GPU) to the cluster at ``address`` (None starts a local instance). On
a multi-machine cluster the sweep directory and the demos must be on a
filesystem every node sees, and every node needs otil installed. With ``batch_seeds``
(``--batch-seeds``) the cells that differ only in their seed (SAC or DDPG from states) run as one process,
a batched group of seeds ([`otil.train.seeds`][otil.train.seeds]), on either engine.

Modules: `otil.experiments.grid` plans (grid, checks, demos, cell ids),
`otil.experiments.manifest` keeps the manifest and the lock, `otil.experiments.engines`
runs cells (local pool, Ray), `otil.experiments.progress` draws the bar; this module ties them
together (`sweep`, `run`, `resume`).
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

from otil.experiments.engines import ENGINES, outcome, run_local, run_ray, Stopper, progress_frames
from otil.experiments.progress import SweepProgress
from otil.experiments.grid import (AGENT_KEYS, DEMO_DIR, EXPERT_DIR, MAX_ID, RUN_KEYS, SweepError, cell_id, expand, grid_key,
                                   normalize, parse_grid, parse_value, resolve_demos)
from otil.experiments.manifest import (CELLS, LOCK, MANIFEST, STATES, STOP, cell_status, load_manifest, locked, plan,
                                       save_manifest)

def run(
    out: str,
    *,
    engine: str = "local",
    workers: int | None = None,
    threads: int | None = None,
    address: str | None = None,
    cpus_per_run: float = 1,
    gpus_per_run: float = 0,
    progress: bool = True,
    only: list[str] | None = None,
    batch_seeds: bool = False,
    wandb: dict[str, Any] | None = None,
    slurm: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run every cell of the sweep at ``out`` that has not finished (``only``: just these ids).

    ``batch_seeds``: cells that differ only in their seed (SAC or DDPG from states) run in one process as one
    batched group of seeds ([`otil.train.seeds`][otil.train.seeds]), each still its own cell and run directory.
    ``wandb``: each cell logs to Weights & Biases too, as a run named by its cell id in the group
    ``wandb["group"]`` (default: the sweep directory's name); the settings reach the cells through
    ``OTIL_WANDB``, so they are not part of the cells' parameters or ids. ``slurm``: the
    ``submitit`` engine's job settings, ``cluster`` (auto, slurm, local), ``partition``,
    ``time_min``, ``signal_delay_s`` and ``requeues`` (`otil.experiments.slurm`).

    Returns the counts per state, the cells' ids by state and the sweep's wall time. Holds the
    sweep's lock throughout: a second process running or planning the same sweep is refused.
    """
    if engine not in ENGINES:
        raise SweepError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    out = os.path.abspath(out)  # Ray workers do not run in this directory
    if not load_manifest(out)["cells"]:
        raise SweepError(f"{out} has no cells; give --grid or --suite")
    env = {}
    if wandb:
        from otil.train.wandb_log import check_settings

        if batch_seeds:
            raise SweepError("--wandb logs one W&B run per process: give --batch-seeds or --wandb, not both")
        env["OTIL_WANDB"] = json.dumps({**check_settings(wandb), "group": wandb.get("group") or os.path.basename(out)})
    with locked(out):
        return _run(out, engine=engine, workers=workers, threads=threads, address=address, cpus_per_run=cpus_per_run,
                    gpus_per_run=gpus_per_run, progress=progress, only=only, batch_seeds=batch_seeds, env=env,
                    slurm=dict(slurm or {}))


def batchable(params: dict[str, Any]) -> bool:
    """Whether a cell's run can join a batched group of seeds: SAC or DDPG from states (``otil train --seeds``)."""
    return (params.get("obs") == "states" and params.get("backbone") in (None, "sac", "ddpg")
            and not str(params.get("env_id", "")).startswith("atari:") and not params.get("video"))


def seed_units(jobs: list[tuple[str, str]], cells: dict[str, Any]) -> list[list[tuple[str, str]]]:
    """``jobs`` (cell id, run dir) grouped into the units a process runs: the batchable cells that differ
    only in their seed together (in seed order), every other cell alone."""
    units: dict[str, list[tuple[str, str]]] = {}
    for cid, run_dir in jobs:
        p = cells[cid]["params"]
        key = json.dumps({k: v for k, v in p.items() if k != "seed"}, sort_keys=True, default=str) if batchable(p) else cid
        units.setdefault(key, []).append((cid, run_dir))
    return [sorted(u, key=lambda job: cells[job[0]]["params"]["seed"]) for u in units.values()]


def _run(out: str, *, engine: str, workers: int | None, threads: int | None, address: str | None,
         cpus_per_run: float, gpus_per_run: float, progress: bool, only: list[str] | None,
         batch_seeds: bool, env: dict[str, str], slurm: dict[str, Any]) -> dict[str, Any]:
    manifest = load_manifest(out)  # under the lock: what is on disk now, not what was read before it
    cpu = os.cpu_count() or 1
    workers = max(1, workers or int(cpu // max(cpus_per_run, 1)))
    threads = max(1, threads or (int(cpus_per_run) if engine != "local" else cpu // workers))
    jobs, skipped = [], 0
    for cid, cell in manifest["cells"].items():
        if only is not None and cid not in only:
            continue
        run_dir = os.path.join(out, cell["dir"])
        if cell_status(run_dir) == "done":
            if cell["state"] != "done":  # finished while no sweep was watching it
                cell.update(outcome(run_dir, 0, False))
            skipped += 1
            continue
        os.makedirs(run_dir, exist_ok=True)
        with open(os.path.join(run_dir, "params.json"), "w") as f:
            json.dump(cell["params"], f, indent=1)
        for stale in ("error.txt", STOP):
            if os.path.exists(os.path.join(run_dir, stale)):
                os.remove(os.path.join(run_dir, stale))
        cell["state"] = "pending"
        jobs.append((cid, run_dir))
    save_manifest(out, manifest)
    mine = [c for cid, c in manifest["cells"].items() if only is None or cid in only]
    total_frames = sum(c["params"]["frames"] for c in mine)
    done_frames = sum(c["params"]["frames"] for c in mine if c["state"] == "done")
    counts = {s: 0 for s in STATES}
    counts["done"] = skipped
    counts["pending"] = len(jobs)
    t0 = time.time()
    bar = SweepProgress(total_frames=total_frames, done_frames=done_frames, counts=counts, enabled=progress)

    def on_event(cid: str, what: str, info: dict[str, Any]) -> None:
        cell = manifest["cells"][cid]
        if what == "running":
            bar.started()
            cell.update(state="running", started=time.time(), attempts=cell.get("attempts", 0) + 1, error=None)
        else:
            cell.update(info, finished=time.time(), wall_s=time.time() - cell.get("started", time.time()))
            bar.finished(cid, info, frames=cell["params"]["frames"], wall_s=cell["wall_s"])
        save_manifest(out, manifest)

    units = seed_units(jobs, manifest["cells"]) if batch_seeds else [[job] for job in jobs]
    if not progress:
        how = (f"local, {workers} at a time" if engine == "local"
               else f"{engine}, {cpus_per_run:g} CPU and {gpus_per_run:g} GPU per run")
        grouped = f" in {len(units)} process(es), seeds batched" if batch_seeds else ""
        print(f"sweep {out}: {len(jobs)} cell(s) to run{grouped}, {skipped} finished already ({how}, "
              f"{threads} thread(s) each)", flush=True)
    try:
        with Stopper() as stopper:
            if engine == "local":
                run_local(units, workers=workers, threads=threads, stopper=stopper, on_event=on_event, tick=bar.tick,
                          env=env)
            elif engine == "ray":
                run_ray(units, address=address, cpus=cpus_per_run, gpus=gpus_per_run, threads=threads,
                         stopper=stopper, on_event=on_event, tick=bar.tick, env=env)
            else:
                try:
                    from otil.experiments.slurm import run_submitit
                except ModuleNotFoundError as exc:
                    raise SweepError("--engine submitit needs submitit: pip install 'otil[slurm]' "
                                     "(or pip install submitit)") from exc
                run_submitit(units, folder=os.path.join(out, "submitit"), cluster=slurm.get("cluster", "auto"),
                             partition=slurm.get("partition"), time_min=int(slurm.get("time_min", 24 * 60)),
                             cpus=cpus_per_run, gpus=gpus_per_run, threads=threads, stopper=stopper,
                             on_event=on_event, tick=bar.tick, env=env, signal_delay_s=slurm.get("signal_delay_s"),
                             requeues=int(slurm.get("requeues", 3)))
            stopped = stopper.count > 0
    finally:
        bar.close()
        save_manifest(out, manifest)
    by_state: dict[str, list[str]] = {s: [] for s in STATES}
    for cid, cell in manifest["cells"].items():
        if only is None or cid in only:
            by_state[cell["state"]].append(cid)
    return {"counts": {s: len(v) for s, v in by_state.items()}, "cells": by_state, "wall_s": time.time() - t0,
            "stopped": stopped, "out": out}


#: sweep defaults -> the otil sweep flag that sets them (agent_overrides: --agent KEY=VALUE; others: --grid KEY=V)
_DEFAULT_FLAGS = {"eval_every": "--eval-every", "eval_episodes": "--eval-episodes",
                  "checkpoint_every": "--checkpoint-every", "action_repeat": "--action-repeat", "device": "--device"}


def sweep_command(out: str, *, grid: dict[str, list[Any]], suites: list[str] | None, tasks: list[str] | None,
                  frames: int | None, seeds: int | list[int] | None, demos: str | dict[str, str] | None,
                  defaults: dict[str, Any] | None) -> str:
    """The ``otil sweep`` command line that plans the same cells (what a report prints to reproduce them)."""
    import shlex

    parts = ["otil", "sweep", "--out", out]
    for name in suites or []:
        parts += ["--suite", name]
    grid = dict(grid)
    for k, v in (defaults or {}).items():
        if v is None or k in _DEFAULT_FLAGS or k == "agent_overrides":
            continue
        grid.setdefault(k, [v])
    if grid:
        parts += ["--grid", *(f"{k}={','.join(map(str, v))}" for k, v in grid.items())]
    if tasks:
        parts += ["--tasks", ",".join(tasks)]
    if frames:
        parts += ["--frames", str(frames)]
    if seeds is not None:
        parts += ["--seeds", str(seeds) if isinstance(seeds, int) else ",".join(map(str, seeds))]
    if isinstance(demos, dict):
        parts += ["--demos", *(f"{k}={v}" for k, v in demos.items())]
    elif demos:
        parts += ["--demos", demos]
    for k, flag in _DEFAULT_FLAGS.items():
        if (defaults or {}).get(k) is not None:
            parts += [flag, str(defaults[k])]
    for k, v in ((defaults or {}).get("agent_overrides") or {}).items():
        parts += ["--agent", f"{k}={v}"]
    return shlex.join(parts)


def dry_run_plan(cells: list[tuple[dict[str, Any], str, str]], *, defaults: dict[str, Any] | None,
                 demos: str | dict[str, str] | None) -> dict[str, Any]:
    """``--dry-run``: every cell checked and listed, those whose task lacks demonstrations included (with the
    command that makes them), nothing written. ``planned``: the ids of the cells that can run; ``cells``: one
    row per cell (id or None, group, label, params, the missing-demos message or None)."""
    from otil.experiments.grid import MissingDemosError, cell_id, normalize

    rows, planned = [], []
    for params, label, group in cells:
        try:
            p = normalize(params, defaults=defaults or {}, demos=demos)
        except MissingDemosError as exc:
            p = normalize(params, defaults=defaults or {}, demos=None, check_demos=False)
            rows.append({"id": None, "group": group, "label": label, "params": p, "missing": str(exc)})
            continue
        cid = cell_id(p)
        if cid not in planned:
            planned.append(cid)
            rows.append({"id": cid, "group": group, "label": label, "params": p, "missing": None})
    return {"planned": planned, "cells": rows}


def sweep(
    out: str,
    *,
    grid: list[str] | dict[str, list[Any]] | None = None,
    suites: list[str] | None = None,
    tasks: list[str] | None = None,
    frames: int | None = None,
    seeds: int | list[int] | None = None,
    demos: str | dict[str, str] | None = None,
    defaults: dict[str, Any] | None = None,
    dry_run: bool = False,
    **engine: Any,
) -> dict[str, Any]:
    """Plan the cells of ``grid`` and/or ``suites`` under ``out`` and run those not finished.

    ``grid``: ``["method=otil,pwil", "seed=0-2", "env=dmc:cartpole_swingup"]``
    (or parsed); with ``suites`` it multiplies each suite cell. ``tasks``,
    ``frames`` and ``seeds`` shrink the suites (``frames`` and ``seeds`` also
    fill in a grid that lacks them). ``defaults``: parameters of every cell
    (``eval_every``, ``agent_overrides``, ``action_repeat``, ...). ``engine``:
    the keyword arguments of `run`.
    """
    from otil.experiments.suites import SUITES, suite_cells

    g = parse_grid(grid) if isinstance(grid, list) else dict(grid or {})
    cells: list[tuple[dict[str, Any], str, str]] = []
    groups: dict[str, dict[str, Any]] = {}
    for name in suites or []:
        if name not in SUITES:
            raise SweepError(f"unknown suite {name!r}; valid: {', '.join(SUITES)}")
        s = SUITES[name]
        groups[name] = {"figure": s.figure, "description": s.description}
        cells += [(p, label, name) for p, label in expand(g, suite_cells(name, tasks=tasks, frames=frames, seeds=seeds))]
    if not suites:
        if not g:
            raise SweepError("give a grid (--grid KEY=V1,V2 ...) or a suite (--suite NAME)")
        if tasks and "env_id" not in g:
            g["env_id"] = list(tasks)
        if "seed" not in g and seeds is not None:
            g["seed"] = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
        base = [({"frames": frames} if frames else {}, "")]
        groups["grid"] = {"figure": None, "description": "otil sweep --grid " + " ".join(
            f"{k}={','.join(map(str, v))}" for k, v in g.items())}
        cells = [(p, label, "grid") for p, label in expand(g, base)]
    command = sweep_command(out, grid=g, suites=suites, tasks=tasks, frames=frames, seeds=seeds, demos=demos,
                            defaults=defaults)
    for group in groups.values():
        group["command"] = command
    if dry_run:
        return dry_run_plan(cells, defaults=defaults, demos=demos)
    plan(out, cells, groups=groups, defaults=defaults, demos=demos, save=False)  # checks every cell
    with locked(out):  # from planning to the end of the run: no other process adds or runs cells in between
        _manifest, ids = plan(out, cells, groups=groups, defaults=defaults, demos=demos)
        return run(out, only=ids, **engine)


def resume(out: str, **engine: Any) -> dict[str, Any]:
    """Run every unfinished cell of the sweep at ``out`` (``otil sweep --resume``)."""
    if not os.path.exists(os.path.join(out, MANIFEST)):
        raise SweepError(f"{out} is not a sweep directory (no {MANIFEST})")
    return run(out, **engine)


#: the public names of the sweep's modules (grid, manifest, engines), importable from here as before the split
__all__ = ["AGENT_KEYS", "CELLS", "DEMO_DIR", "ENGINES", "EXPERT_DIR", "LOCK", "MANIFEST", "MAX_ID", "RUN_KEYS", "STATES", "STOP",
           "SweepError", "cell_id", "cell_status", "expand", "grid_key", "load_manifest", "locked", "normalize",
           "parse_grid", "parse_value", "plan", "progress_frames", "resolve_demos", "resume", "run", "save_manifest",
           "sweep"]
