"""Planning a sweep: the grid (``--grid KEY=V1,V2``), each cell's parameters completed and checked, its demos, its id.

A cell is one call of [`otil.train.imitate.imitate`][otil.train.imitate.imitate]. `normalize` writes out every default and
checks the cell (method, overrides, backbone, demos) before anything runs; `cell_id` names it
readably and ends in a digest of every parameter, demo contents included.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from typing import Any

from otil.envs import OBS_KINDS, PREFIXES
from otil.rewards import OVERRIDES, preset_defaults, resolve_config
from otil.rewards.errors import RewarderInputError
from otil.suggest import did_you_mean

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
#: the shipped experts (a clone's data/experts/<task>), from which pixel demos are recorded on demand
EXPERT_DIR = os.path.join(_REPO, "data", "experts")


class SweepError(ValueError):
    """A sweep that cannot start: bad grid, missing demos, or a directory holding something else."""


class MissingDemosError(SweepError):
    """A cell whose task has no demonstrations yet (the message says how to make them)."""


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


def _in_dir(directory: str, task: str, pixels: bool) -> str:
    """``DIR/<task>.npz``; for pixel cells ``DIR/<task>_pixels.npz`` first (what ``otil demos --pixels`` is told to write)."""
    if pixels and os.path.isfile(os.path.join(directory, f"{task}_pixels.npz")):
        return os.path.join(directory, f"{task}_pixels.npz")
    return os.path.join(directory, f"{task}.npz")


def resolve_demos(env_id: str, demos: str | dict[str, str] | None, *, pixels: bool = False) -> str:
    """The demo file of ``env_id``: a file, ``DIR/<task>.npz``, ``{env_id: file}``, or the shipped ``data/demos``.

    From a directory, a pixel cell takes ``<task>_pixels.npz`` when it is there (state sets ship without
    frames; `normalize` says how to make them).
    """
    task = env_id.split(":", 1)[-1]
    if not demos or (isinstance(demos, dict) and env_id not in demos) or (isinstance(demos, str) and os.path.isdir(demos)):
        if not task or task.startswith(".") or "/" in task or os.sep in task:
            raise SweepError(f"environment id {env_id!r} does not name a demo file under a directory "
                             f"(no path separators or leading dots); pass its demos with --demos {env_id}=FILE")
    if isinstance(demos, dict):
        path = demos.get(env_id) or _in_dir(DEMO_DIR, task, pixels)
    elif demos and os.path.isdir(demos):
        path = _in_dir(demos, task, pixels)
    else:
        path = demos or _in_dir(DEMO_DIR, task, pixels)
    if not os.path.isfile(path):
        shipped = ("" if DEMO_DIR != _SHIPPED else " (this otil is installed without the repository's data/demos, "
                   "so only cartpole_swingup ships; a clone with pip install -e . has walker_walk and cheetah_run too)")
        raise MissingDemosError(f"no demonstrations for {env_id} at {path}{shipped}; make them with 'otil expert --env "
                         f"{env_id} ... --demos 10 --demos-out {task}.npz', or pass --demos FILE, --demos DIR (holding "
                         f"{task}.npz) or --demos {env_id}=FILE")
    return os.path.abspath(path)


def pixel_demos_command(env_id: str, states_file: str) -> str:
    """The one command that records a task's pixel demos from its state expert, next to its state demos."""
    task = env_id.split(":", 1)[-1]
    shipped = os.path.join(EXPERT_DIR, task)
    expert = shipped if os.path.isdir(shipped) else "EXPERT_RUN (an 'otil expert' or 'otil rl' run of the task)"
    out = os.path.join(os.path.dirname(states_file), f"{task}_pixels.npz")
    return f"otil demos --expert {expert} --pixels --out {out}"


def normalize(params: dict[str, Any], *, defaults: dict[str, Any], demos: str | dict[str, str] | None,
              check_demos: bool = True) -> dict[str, Any]:
    """Complete a cell's parameters and check them, so that no cell fails on a typo after the sweep started.

    Every ``imitate`` default is written out, so that an experiment's id does not depend on which of its
    values were given explicitly. ``check_demos=False``: everything but the demo file (a dry run's cells
    that lack demos).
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
    frames = p.get("frames")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise SweepError(f"frames must be a positive integer (environment frames per run), got {frames!r}")
    from otil.train.run import check_agent_overrides

    try:  # as otil train would, before any cell starts: unknown settings, out-of-range values
        check_agent_overrides(env_id, p["obs"], p.get("backbone"), p["agent_overrides"])
    except (ValueError, TypeError) as exc:
        raise SweepError(f"{env_id}: {exc}") from exc
    method = p["method"]
    if method not in METHODS:
        raise SweepError(f"unknown method {method!r}{did_you_mean(method, METHODS)}; valid: {', '.join(METHODS)}")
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
    if not check_demos:
        return p
    p["demos"] = resolve_demos(env_id, p.get("demos") or demos, pixels=p["obs"] == "pixels")
    if p["obs"] == "pixels":
        import numpy as np

        with np.load(p["demos"]) as f:  # demo sets store one array per demo: pixels_0, pixels_1, ...
            if "pixels_0" not in f.files:
                raise MissingDemosError(f"{p['demos']} has no pixels; pixel runs need demos with frames. Record them from "
                                 f"the state expert (a few minutes; the sweep then finds them): "
                                 f"{pixel_demos_command(env_id, p['demos'])}")
    return p


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


#: the longest cell id: a directory name must fit in 255 bytes, and the paths under it in PATH_MAX
MAX_ID = 120


def cell_id(params: dict[str, Any]) -> str:
    """Readable and unique: ``<task>__<obs>__<method>[__k=v...]__s<seed>__<digest>``.

    At most `MAX_ID` characters: the readable part is cut to fit, the seed and digest always stay.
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
    # ASCII only: a character is then a byte, so MAX_ID bounds the name's bytes (a non-ASCII grid value once
    # made a 260-byte name: "File name too long")
    head = "".join(c if (c.isascii() and c.isalnum()) or c in "._=-" else "-" for c in "__".join(parts))
    return head[: MAX_ID - len(tail)] + tail  # the digest keeps a shortened id unique
