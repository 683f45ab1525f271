"""Sweeps: grids of ``otil train`` runs on one machine or a Ray cluster (``otil sweep``).

    SWEEP_DIR/
      manifest.json      every cell: its parameters, state, attempts, timings, final return, error;
                         and the groups (suites or the grid) with each cell's label in their figure
      cells/<id>/        one ``otil train`` run directory per cell, plus params.json and log.txt

A cell is one call of :func:`otil.train.imitate.imitate`; its id is readable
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
machine, ``threads`` torch threads each; ``ray`` submits each cell as a Ray
task with ``cpus_per_run`` CPUs and ``gpus_per_run`` GPUs (fractions let runs
share a GPU) to the cluster at ``address`` (None starts a local instance). On
a multi-machine cluster the sweep directory and the demos must be on a
filesystem every node sees, and every node needs otil installed.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

from otil import __version__
from otil.envs import OBS_KINDS, PREFIXES
from otil.lockfile import Busy, exclusive
from otil.rewards import OVERRIDES, PRESETS, preset_defaults, resolve_config
from otil.rewards.errors import RewarderInputError

MANIFEST = "manifest.json"
LOCK = "sweep.lock"
CELLS = "cells"
STOP = "STOP"
ENGINES = ("local", "ray")
STATES = ("pending", "running", "done", "failed", "interrupted")

#: grid keys that are ``imitate`` arguments (``env`` is ``env_id``)
RUN_KEYS = ("env_id", "obs", "method", "seed", "frames", "demos", "eval_every", "eval_episodes", "checkpoint_every",
            "action_repeat", "device", "backbone")
#: backbone settings with a key of their own (any other: ``agent.NAME``)
AGENT_KEYS = ("hidden_dim", "lr", "batch_size", "seed_frames")
_ALIASES = {"env": "env_id", "sync_every": "update_every", "seeds": "seed"}
_REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
_SHIPPED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "shipped")
#: the default demos, data/demos/<task>.npz of a clone; a non-editable install has only the package's own
#: (cartpole_swingup): other tasks need --demos
DEMO_DIR = os.path.join(_REPO, "data", "demos") if os.path.isdir(os.path.join(_REPO, "data", "demos")) else _SHIPPED


class SweepError(ValueError):
    """A sweep that cannot start: bad grid, missing demos, or a directory holding something else."""


# -- the grid ------------------------------------------------------------------------------------------------

def parse_value(text: str) -> Any:
    """'3' -> 3, '1e-4' -> 1e-4, 'true' -> True, 'none' -> None, anything else stays a string."""
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(text.lower(), text)


def _values(text: str) -> list[Any]:
    """'otil,pwil' -> ['otil', 'pwil']; '0-9' -> [0, ..., 9] (integer ranges)."""
    out: list[Any] = []
    for part in text.split(","):
        lo, sep, hi = part.partition("-")
        if sep and lo.isdigit() and hi.isdigit():
            if int(hi) < int(lo):
                raise SweepError(f"empty range {part!r}")
            out += list(range(int(lo), int(hi) + 1))
        elif part:
            out.append(parse_value(part))
    if not out:
        raise SweepError(f"no values in {text!r}")
    return out


def grid_key(key: str) -> str:
    """A grid key as the parameter it sets: ``env`` -> ``env_id``, ``top-k`` -> ``top_k``, ``agent.tau`` kept."""
    k = key.strip().replace("-", "_")
    k = _ALIASES.get(k, k)
    if k in RUN_KEYS or k in OVERRIDES or k in AGENT_KEYS or (k.startswith(("agent.", "dac.")) and len(k) > 6):
        return k
    raise SweepError(f"unknown grid key {key!r}; valid: env, {', '.join(RUN_KEYS[1:])}, any rewarder override "
                     f"({', '.join(OVERRIDES)}), {', '.join(AGENT_KEYS)}, agent.NAME for another backbone setting, "
                     "or dac.NAME for DAC's discriminator")


def parse_grid(items: list[str]) -> dict[str, list[Any]]:
    """``["method=otil,pwil", "seed=0-9"]`` -> ``{"method": [...], "seed": [0, ..., 9]}``."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise SweepError(f"grid entries are KEY=V1,V2,...; got {item!r}")
        grid[grid_key(key)] = _values(text)
    return grid


def _apply(params: dict[str, Any], key: str, value: Any) -> None:
    if key in OVERRIDES or key.startswith("dac."):
        params.setdefault("reward_overrides", {})[key.removeprefix("dac.")] = value
    elif key in AGENT_KEYS or key.startswith("agent."):
        params.setdefault("agent_overrides", {})[key.removeprefix("agent.")] = value
    else:
        params[key] = value


def expand(grid: dict[str, list[Any]], cells: list[tuple[dict[str, Any], str]] | None = None
           ) -> list[tuple[dict[str, Any], str]]:
    """Every combination of ``grid`` applied on top of each of ``cells`` (default: one empty cell).

    Returns (parameters, label): the label is the cell's own (a suite's
    variant; else its method) plus each grid key that takes several values.
    """
    base = cells if cells is not None else [({}, "")]
    varied = [k for k, vs in grid.items() if len(vs) > 1 and k not in ("env_id", "seed", "obs", "method")]
    out = []
    for params, label in base:
        for combo in itertools.product(*grid.values()) if grid else [()]:
            p = json.loads(json.dumps(params))
            for k, v in zip(grid, combo):
                _apply(p, k, v)
            name = label or str(p.get("method", "otil"))
            extra = " ".join(f"{k.removeprefix('agent.')}={v}" for k, v in zip(grid, combo) if k in varied)
            out.append((p, f"{name} {extra}".strip()))
    return out


# -- cells ---------------------------------------------------------------------------------------------------

_SHA_CACHE: dict[str, str] = {}


def _sha256(path: str) -> str:
    """The demo file's hash, once per file per sweep (every cell of a task shares the file)."""
    if path not in _SHA_CACHE:
        from otil.data.demos import file_sha256

        _SHA_CACHE[path] = file_sha256(path)
    return _SHA_CACHE[path]


def resolve_demos(env_id: str, demos: str | dict[str, str] | None) -> str:
    """The demo file of ``env_id``: a file, ``DIR/<task>.npz``, ``{env_id: file}``, or the shipped ``data/demos``."""
    task = env_id.split(":", 1)[-1]
    if not demos or (isinstance(demos, dict) and env_id not in demos) or (isinstance(demos, str) and os.path.isdir(demos)):
        if not task or task.startswith(".") or "/" in task or os.sep in task:
            raise SweepError(f"environment id {env_id!r} does not name a demo file under a directory "
                             f"(no path separators or leading dots); pass its demos with --demos {env_id}=FILE")
    if isinstance(demos, dict):
        path = demos.get(env_id) or os.path.join(DEMO_DIR, f"{task}.npz")
    elif demos and os.path.isdir(demos):
        path = os.path.join(demos, f"{task}.npz")
    else:
        path = demos or os.path.join(DEMO_DIR, f"{task}.npz")
    if not os.path.isfile(path):
        shipped = ("" if DEMO_DIR != _SHIPPED else " (this otil is installed without the repository's data/demos, "
                   "so only cartpole_swingup ships; a clone with pip install -e . has walker_walk and cheetah_run too)")
        raise SweepError(f"no demonstrations for {env_id} at {path}{shipped}; make them with 'otil expert --env "
                         f"{env_id} ...' and 'otil demos ...', or pass --demos FILE, --demos DIR (holding {task}.npz) "
                         f"or --demos {env_id}=FILE")
    return os.path.abspath(path)


def normalize(params: dict[str, Any], *, defaults: dict[str, Any], demos: str | dict[str, str] | None) -> dict[str, Any]:
    """Complete a cell's parameters and check them, so that no cell fails on a typo after the sweep started.

    Every ``imitate`` default is written out, so that an experiment's id does not depend on which of its
    values were given explicitly.
    """
    import inspect

    from otil.train.imitate import METHODS, imitate, setting_of

    implicit = {k: v.default for k, v in inspect.signature(imitate).parameters.items()
                if k in RUN_KEYS and v.default is not inspect.Parameter.empty}
    p = {**implicit, **{k: v for k, v in defaults.items() if v is not None},
         **{k: v for k, v in params.items() if v is not None}}
    for key in ("reward_overrides", "agent_overrides", "env_kwargs"):
        p[key] = {**defaults.get(key, {}), **params.get(key, {})}
    env_id = p.get("env_id")
    if not isinstance(env_id, str) or env_id.split(":", 1)[0] not in PREFIXES or ":" not in env_id:
        raise SweepError(f"environment id {env_id!r} must look like PREFIX:NAME with PREFIX in {', '.join(PREFIXES)}; "
                         "give it with --grid env=... or --tasks")
    if p.get("backbone") is None:
        p.pop("backbone", None)  # the default backbone: cell ids stay those of sweeps from before the key existed
    p["obs"] = p.get("obs") or ("pixels" if env_id.startswith("atari:") else "states")
    if p["obs"] not in OBS_KINDS:
        raise SweepError(f"obs must be one of {', '.join(OBS_KINDS)}, got {p['obs']!r}")
    if "backbone" in p and env_id.split(":", 1)[0] in ("dmc", "atari"):  # gym: the action space decides, at start
        from otil.train.run import check_backbone

        try:
            check_backbone(p["backbone"], "discrete" if env_id.startswith("atari:") else p["obs"])
        except ValueError as exc:
            raise SweepError(f"{env_id}: {exc}") from exc
    method = p["method"]
    if method not in METHODS:
        raise SweepError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    if method == "dac":
        from otil.train.imitate import check_dac_overrides

        try:
            check_dac_overrides(p["reward_overrides"])
        except RewarderInputError as exc:
            raise SweepError(f"dac on {env_id}: {exc}") from exc
    else:
        setting = setting_of(env_id, p["obs"])
        pixels = p["obs"] == "pixels"
        try:
            resolve_config(method, pixels=pixels, setting=setting, overrides=p["reward_overrides"])
        except RewarderInputError as exc:
            raise SweepError(f"{method} on {env_id}: {exc}") from exc
        default = preset_defaults(method, pixels=pixels, setting=setting)
        p["reward_overrides"] = {k: v for k, v in p["reward_overrides"].items() if default.get(k) != v}
    p["demos"] = resolve_demos(env_id, p.get("demos") or demos)
    if p["obs"] == "pixels":
        import numpy as np

        with np.load(p["demos"]) as f:  # demo sets store one array per demo: pixels_0, pixels_1, ...
            if "pixels_0" not in f.files:
                expert = f"data/experts/{env_id.split(':', 1)[-1]}"
                raise SweepError(f"{p['demos']} has no pixels; pixel runs need demos with frames: "
                                 f"otil demos --expert {expert} --pixels --out ... (from a state expert)")
    return p


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


#: the longest cell id: a directory name must fit in 255 bytes, and the paths under it in PATH_MAX
MAX_ID = 120


def cell_id(params: dict[str, Any]) -> str:
    """Readable and unique: ``<task>__<obs>__<method>[__k=v...]__s<seed>__<digest>``.

    At most :data:`MAX_ID` characters: the readable part is cut to fit, the seed and digest always stay.
    """
    parts = [params["env_id"].replace(":", "_"), params["obs"], params["method"]]
    parts += [f"{k}={_fmt(v)}" for k, v in sorted(params["reward_overrides"].items())]
    parts += [f"{k}={_fmt(v)}" for k, v in sorted(params["agent_overrides"].items())]
    if params.get("action_repeat"):
        parts.append(f"ar={params['action_repeat']}")
    if params.get("backbone"):
        parts.append(params["backbone"])
    ident = {k: v for k, v in params.items() if k not in ("demos", "device")}
    ident["demos_sha256"] = _sha256(params["demos"])
    digest = hashlib.sha1(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:8]
    tail = f"__s{params['seed']}__{digest}"
    head = "".join(c if c.isalnum() or c in "._=-" else "-" for c in "__".join(parts))
    return head[: MAX_ID - len(tail)] + tail  # the digest keeps a shortened id unique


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


# -- the manifest --------------------------------------------------------------------------------------------

def load_manifest(out: str) -> dict[str, Any]:
    path = os.path.join(out, MANIFEST)
    if not os.path.exists(path):
        return {"otil_version": __version__, "created": time.time(), "cells": {}, "groups": {}}
    with open(path) as f:
        m = json.load(f)
    if "cells" not in m or "groups" not in m:
        raise SweepError(f"{path} is not an otil sweep manifest")
    return m


@contextlib.contextmanager
def locked(out: str) -> Iterator[None]:
    """Hold the sweep at ``out`` for this process (re-entrant); another process that holds it: ``SweepError``.

    An ``flock`` on ``out/sweep.lock`` (:func:`otil.lockfile.exclusive`), released when the block ends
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


# -- running -------------------------------------------------------------------------------------------------

def _cell_command(run_dir: str, threads: int) -> list[str]:
    return [sys.executable, "-m", "otil.experiments.cell", os.path.join(run_dir, "params.json"), run_dir, str(threads)]


def _thread_env(threads: int) -> dict[str, str]:
    return {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}


def _detach() -> None:
    """In the cell's process before exec: a session of its own (a terminal's Ctrl-C reaches the sweep only,
    which forwards it), the default signal handling, and on Linux death with its parent, so a killed
    sweep or Ray worker leaves no orphan run writing into a cell that the next sweep resumes."""
    os.setsid()
    # Ray's workers run with SIGINT blocked (and may ignore it); both would pass to the cell and keep
    # it from checkpointing on a stop.
    signal.pthread_sigmask(signal.SIG_SETMASK, set())
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _spawn(cmd: list[str], log: Any, env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            env={**os.environ, **env}, preexec_fn=_detach)


def progress_frames(run_dir: str) -> int:
    """Frames a running cell has done: the last row of its train.csv (0 if none yet)."""
    try:
        with open(os.path.join(run_dir, "train.csv"), "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(f.tell() - 512, 0))
            last = f.read().decode(errors="replace").strip().splitlines()[-1]
        return int(last.split(",")[0])
    except (OSError, IndexError, ValueError):
        return 0


def _outcome(run_dir: str, rc: int | None, stopping: bool) -> dict[str, Any]:
    """What became of a cell whose process ended with ``rc``."""
    status = cell_status(run_dir)
    if rc == 0 and status == "done":
        with open(os.path.join(run_dir, "summary.json")) as f:
            s = json.load(f)
        return {"state": "done", "final_return": s.get("final_eval_return"),
                "normalized_return": s.get("normalized_return"), "run_wall_s": s.get("wall_time"), "error": None}
    err_path = os.path.join(run_dir, "error.txt")
    if rc != 0 and os.path.exists(err_path):
        with open(err_path) as f:
            lines = [ln for ln in f.read().splitlines() if ln.strip()]
        return {"state": "failed", "error": lines[-1] if lines else f"exit code {rc}"}
    if stopping or rc == 130:
        return {"state": "interrupted", "error": None}
    return {"state": "failed", "error": f"the cell's process ended with exit code {rc} and no traceback "
                                        f"(killed? out of memory?); see {os.path.join(run_dir, 'log.txt')}"}


class _Stopper:
    """SIGINT / SIGTERM while a sweep runs: the first asks the cells to stop, the second kills them."""

    def __init__(self) -> None:
        self.count = 0
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Stopper:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._on)
        return self

    def _on(self, _signum: int, _frame: Any) -> None:
        self.count += 1

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


Event = Callable[[str, str, dict[str, Any]], None]


def _run_local(jobs: list[tuple[str, str]], *, workers: int, threads: int, stopper: _Stopper, on_event: Event,
               tick: Callable[[dict[str, str]], None]) -> None:
    """A pool of ``workers`` cell processes; ``jobs`` are (cell id, run dir)."""
    queue = list(jobs)
    running: dict[str, tuple[subprocess.Popen, str, Any]] = {}
    signalled = 0
    while running or (queue and not stopper.count):
        while queue and len(running) < workers and not stopper.count:
            cid, run_dir = queue.pop(0)
            log = open(os.path.join(run_dir, "log.txt"), "a")
            proc = _spawn(_cell_command(run_dir, threads), log, _thread_env(threads))
            running[cid] = (proc, run_dir, log)
            on_event(cid, "running", {})
        if stopper.count > signalled:
            signalled = stopper.count
            for proc, _, _ in running.values():
                proc.send_signal(signal.SIGINT if signalled == 1 else signal.SIGKILL)
        for cid in [c for c, (proc, _, _) in running.items() if proc.poll() is not None]:
            proc, run_dir, log = running.pop(cid)
            log.close()
            on_event(cid, "finished", _outcome(run_dir, proc.returncode, stopper.count > 0))
        tick({cid: run_dir for cid, (_, run_dir, _) in running.items()})
        time.sleep(0.2)


def _ray_cell(run_dir: str, threads: int) -> int:
    """A Ray task: run one cell in its own process (this node's Python).

    The sweep asks it to stop by writing ``run_dir/STOP`` (``ray.cancel`` does
    not interrupt a running task): the cell then gets SIGINT and checkpoints.
    """
    stop = os.path.join(run_dir, STOP)
    with open(os.path.join(run_dir, "log.txt"), "a") as log:
        proc = _spawn(_cell_command(run_dir, threads), log, _thread_env(threads))
        try:
            while proc.poll() is None:
                if os.path.exists(stop):
                    proc.send_signal(signal.SIGINT)
                    proc.wait()
                    break
                time.sleep(0.2)
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)
            proc.wait()
    return int(proc.returncode)


def _run_ray(jobs: list[tuple[str, str]], *, address: str | None, cpus: float, gpus: float, threads: int,
             stopper: _Stopper, on_event: Event, tick: Callable[[dict[str, str]], None]) -> None:
    try:
        import ray
    except ImportError as exc:
        raise SweepError("--engine ray needs Ray: pip install 'otil[ray]' (or pip install ray)") from exc
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 **({} if address else {"num_cpus": os.cpu_count()}))
    task = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=0)(_ray_cell)
    refs = {task.remote(run_dir, threads): (cid, run_dir) for cid, run_dir in jobs}
    seen: set[str] = set()
    cancelled = 0
    try:
        while refs:
            if stopper.count > cancelled:
                cancelled = stopper.count
                for ref, (_, run_dir) in refs.items():
                    open(os.path.join(run_dir, STOP), "w").close()  # running cells checkpoint and stop
                    ray.cancel(ref, force=cancelled > 1)  # pending ones never start; a second Ctrl-C kills
            ready, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0.5)
            for ref in ready:
                cid, run_dir = refs.pop(ref)
                try:
                    rc: int | None = ray.get(ref)
                except ray.exceptions.TaskCancelledError:
                    if cid in seen:
                        on_event(cid, "finished", {"state": "interrupted", "error": None})
                    continue  # never started: stays pending
                except ray.exceptions.RayError as exc:
                    on_event(cid, "finished", {"state": "failed", "error": f"ray: {type(exc).__name__}: {exc}"[:500]})
                    continue
                if cid not in seen:
                    on_event(cid, "running", {})
                on_event(cid, "finished", _outcome(run_dir, rc, stopper.count > 0))
            for cid, run_dir in refs.values():
                if cid not in seen and os.path.exists(os.path.join(run_dir, "log.txt")):
                    seen.add(cid)
                    on_event(cid, "running", {})
            tick({cid: run_dir for cid, run_dir in refs.values() if cid in seen})
    finally:
        if started_here:
            ray.shutdown()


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
) -> dict[str, Any]:
    """Run every cell of the sweep at ``out`` that has not finished (``only``: just these ids).

    Returns the counts per state, the cells' ids by state and the sweep's wall time. Holds the
    sweep's lock throughout: a second process running or planning the same sweep is refused.
    """
    if engine not in ENGINES:
        raise SweepError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    out = os.path.abspath(out)  # Ray workers do not run in this directory
    if not load_manifest(out)["cells"]:
        raise SweepError(f"{out} has no cells; give --grid or --suite")
    with locked(out):
        return _run(out, engine=engine, workers=workers, threads=threads, address=address, cpus_per_run=cpus_per_run,
                    gpus_per_run=gpus_per_run, progress=progress, only=only)


def _run(out: str, *, engine: str, workers: int | None, threads: int | None, address: str | None,
         cpus_per_run: float, gpus_per_run: float, progress: bool, only: list[str] | None) -> dict[str, Any]:
    manifest = load_manifest(out)  # under the lock: what is on disk now, not what was read before it
    cpu = os.cpu_count() or 1
    workers = max(1, workers or int(cpu // max(cpus_per_run, 1)))
    threads = max(1, threads or (int(cpus_per_run) if engine == "ray" else cpu // workers))
    jobs, skipped = [], 0
    for cid, cell in manifest["cells"].items():
        if only is not None and cid not in only:
            continue
        run_dir = os.path.join(out, cell["dir"])
        if cell_status(run_dir) == "done":
            if cell["state"] != "done":  # finished while no sweep was watching it
                cell.update(_outcome(run_dir, 0, False))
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
    n_cells = len(jobs) + skipped
    t0 = time.time()
    from tqdm import tqdm

    bar = tqdm(total=total_frames, initial=done_frames, unit="frame", unit_scale=True, disable=not progress,
               dynamic_ncols=True, desc="sweep")

    def postfix() -> str:
        return f"done {counts['done']}/{n_cells}, running {counts['running']}, failed {counts['failed']}"

    def say(text: str) -> None:
        if progress:
            bar.write(text)
        else:
            print(text, flush=True)

    def on_event(cid: str, what: str, info: dict[str, Any]) -> None:
        cell = manifest["cells"][cid]
        if what == "running":
            counts["pending"] -= 1
            counts["running"] += 1
            cell.update(state="running", started=time.time(), attempts=cell.get("attempts", 0) + 1, error=None)
        else:
            counts["running"] -= 1
            counts[info["state"]] += 1
            cell.update(info, finished=time.time(), wall_s=time.time() - cell.get("started", time.time()))
            nonlocal done_frames
            if info["state"] == "done":
                done_frames += cell["params"]["frames"]
            state = info["state"]
            detail = (f"return {info['final_return']:.1f}" if state == "done"
                      else info["error"] if state == "failed" else "checkpointed")
            say(f"[{postfix()}] {cid}: {info['state']} ({detail}, {cell['wall_s']:.0f} s)")
        save_manifest(out, manifest)

    def tick(active: dict[str, str]) -> None:
        bar.n = min(done_frames + sum(progress_frames(d) for d in active.values()), total_frames)
        bar.set_postfix_str(postfix(), refresh=False)
        bar.refresh()

    if not progress:
        how = (f"local, {workers} at a time" if engine == "local"
               else f"ray, {cpus_per_run:g} CPU and {gpus_per_run:g} GPU per run")
        print(f"sweep {out}: {len(jobs)} cell(s) to run, {skipped} finished already ({how}, "
              f"{threads} thread(s) each)", flush=True)
    try:
        with _Stopper() as stopper:
            if engine == "local":
                _run_local(jobs, workers=workers, threads=threads, stopper=stopper, on_event=on_event, tick=tick)
            else:
                _run_ray(jobs, address=address, cpus=cpus_per_run, gpus=gpus_per_run, threads=threads,
                         stopper=stopper, on_event=on_event, tick=tick)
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
    the keyword arguments of :func:`run`.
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
    manifest, ids = plan(out, cells, groups=groups, defaults=defaults, demos=demos, save=False)  # checks every cell
    if dry_run:
        return {"planned": ids, "manifest": manifest}
    with locked(out):  # from planning to the end of the run: no other process adds or runs cells in between
        _manifest, ids = plan(out, cells, groups=groups, defaults=defaults, demos=demos)
        return run(out, only=ids, **engine)


def resume(out: str, **engine: Any) -> dict[str, Any]:
    """Run every unfinished cell of the sweep at ``out`` (``otil sweep --resume``)."""
    if not os.path.exists(os.path.join(out, MANIFEST)):
        raise SweepError(f"{out} is not a sweep directory (no {MANIFEST})")
    return run(out, **engine)


__all__ = ["ENGINES", "STATES", "SweepError", "cell_id", "cell_status", "expand", "load_manifest", "locked",
           "parse_grid", "parse_value", "plan", "progress_frames", "resolve_demos", "resume", "run", "sweep"]
