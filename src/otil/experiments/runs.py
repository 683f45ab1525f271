"""Run directories as evaluation curves: what ``otil report`` and the sweep report read.

A run directory is what ``otil train`` (or ``otil rl``) writes: ``config.json``
and ``eval.csv``, and ``summary.json`` once it ends. A run still in progress (no
summary) or stopped (``"interrupted": true``) has not finished (``Run.finished``).
Runs of one task and method trained with different overrides are labelled apart
(`find_runs`), so they are never averaged into one curve.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import re
from collections import defaultdict
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Run:
    """One run's evaluation curve and identity."""

    path: str
    env_id: str
    method: str
    seed: int
    frames: np.ndarray
    returns: np.ndarray
    expert_return: float | None
    finished: bool = True  # summary.json says the run ended (not in progress, not interrupted)
    settings: tuple[tuple[str, str], ...] = ()  # its overrides: the rewarder's, the backbone's (agent.*), action repeat
    labelled: bool = False  # its label was given (a sweep's), not made from the method
    random_return: float | None = None  # random play's mean return: its environment and repeat's baseline
    # (otil.train.scores.random_baseline), else what the run recorded (None: recorded before otil kept it)
    frames_budget: int | None = None  # the --frames the run was started with (None: not recorded)
    x_unit: str = "frames"  # what ``frames`` counts: environment frames, or gradient updates (otil offline)

    @property
    def final(self) -> float:
        return float(self.returns[-1])

    def score(self, ret: float | np.ndarray) -> Any:
        """Normalised score of ``ret``: (R - R_random) / (R_expert - R_random), or None without an expert."""
        from otil.train.scores import normalized_score

        return normalized_score(ret, self.expert_return, self.random_return)



def find_runs(paths: list[str]) -> list[Run]:
    """Every run directory at or below ``paths`` (a run dir has config.json and eval.csv)."""
    runs: list[Run] = []
    for root in paths:
        if not os.path.isdir(root):
            raise FileNotFoundError(f"{root} is not a directory of runs")
        for dirpath, _dirs, files in sorted(os.walk(root)):
            if "config.json" in files and "eval.csv" in files:
                run = load_run(dirpath)
                if run is not None:
                    runs.append(run)
    if not runs:
        raise FileNotFoundError(f"no runs (directories with config.json and eval.csv) under {', '.join(paths)}")
    return _tell_apart(runs)


def _tell_apart(runs: list[Run]) -> list[Run]:
    """Runs of one task and method that were trained with different overrides (an ablation next to the
    defaults, two learning rates) would be averaged into one curve: label each with the settings that
    differ within its group, e.g. ``otil [ddpg] cost=euclidean,eps=0.1``. Backbone settings all runs share
    stay out; rewarder overrides are always shown, since they change the method (a lone run of
    ``otil reward_norm=auto`` is not the paper's OTIL)."""
    groups: dict[tuple[str, str], list[int]] = defaultdict(list)
    for i, r in enumerate(runs):
        if not r.labelled:
            groups[(r.env_id, r.method)].append(i)
    out = list(runs)
    for members in groups.values():
        settings = [dict(runs[i].settings) for i in members]
        keys = sorted({k for s in settings for k in s})
        rewarder_keys = {k for k in keys if not k.startswith("agent.") and k not in _RUN_KEYS}
        labelled_by = [k for k in keys if k in rewarder_keys or len({s.get(k) for s in settings}) > 1]
        for i, s in zip(members, settings):
            shown = ",".join(f"{_setting_name(k, rewarder_keys)}={s[k]}" for k in labelled_by if k in s)
            if shown:
                out[i] = dataclasses.replace(runs[i], method=f"{runs[i].method} {shown}")
    return out


#: settings of a run that are neither the rewarder's nor the backbone's: shown only where they differ in a group
_RUN_KEYS = ("action_repeat", "demos")


def duplicates(runs: list[Run]) -> tuple[list[Run], list[tuple[Run, Run]]]:
    """Runs that repeat another run's configuration and seed, and the runs without them.

    Two runs are one seed of one configuration when they share the task, the method as labelled (its
    overrides, backbone settings, action repeat and demo set, `find_runs`), the frame budget and the
    seed: a copy of a run directory, or the same command run twice. Averaging both in would count one
    seed twice and narrow the interval. The first of each (by path) is kept; each later one is returned
    with the run it repeats, for the caller to report (or refuse).
    """
    seen: dict[tuple[Any, ...], Run] = {}
    kept: list[Run] = []
    dups: list[tuple[Run, Run]] = []
    for r in sorted(runs, key=lambda r: r.path):
        key = (r.env_id, r.method, r.settings, r.frames_budget, r.seed)
        if key in seen:
            dups.append((r, seen[key]))
        else:
            seen[key] = r
            kept.append(r)
    order = {id(r): i for i, r in enumerate(runs)}
    return sorted(kept, key=lambda r: order[id(r)]), dups


def _setting_name(key: str, rewarder_keys: set[str]) -> str:
    """A backbone setting (``agent.lr``) is shown bare (``lr``) unless the rewarder has one of that name
    (``update_every``: how often the agent statistics refresh, and how often the backbone updates)."""
    bare = key.removeprefix("agent.")
    return key if bare != key and bare in rewarder_keys else bare


def load_run(path: str) -> Run | None:
    with open(os.path.join(path, "config.json")) as f:
        cfg = json.load(f)
    with open(os.path.join(path, "eval.csv")) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    args = cfg.get("args", {})
    method = cfg.get("method") or ("rl (true reward)" if cfg.get("command") == "rl" else "?")
    if args.get("backbone"):  # chosen explicitly (--backbone): runs of one method on two backbones stay apart
        method = f"{method} [{args['backbone']}]"
    if init := (cfg.get("effective") or {}).get("init_from"):  # a warm start (--init-from): another method's agent
        method = f"{method} after {init.get('method')}"
    label = cfg.get("label") or method
    settings = {**args.get("reward_overrides", {}), **{f"agent.{k}": v for k, v in args.get("agent_overrides", {}).items()}}
    # the repeat the run used (its config's "effective"), so --action-repeat 2 and DMC's default of 2 are one setting
    repeat = (cfg.get("effective") or {}).get("action_repeat") or args.get("action_repeat")
    if repeat is not None:
        settings["action_repeat"] = repeat
    demos = cfg.get("demos") or {}
    if demos.get("sha256"):  # runs on two demo sets are two configurations, not two seeds of one
        settings["demos"] = str(demos["sha256"])[:12]
    random = (cfg.get("demos") or {}).get("random_return")
    if repeat is not None and args.get("env_id"):  # one baseline per environment and repeat, whatever the run kept
        from otil.train.scores import random_baseline

        known = random_baseline(str(args["env_id"]), action_repeat=int(repeat), env_kwargs=args.get("env_kwargs"),
                                measure=False)
        random = known["mean"] if known is not None else random
    try:
        with open(os.path.join(path, "summary.json")) as f:
            finished = not json.load(f).get("interrupted")
    except (OSError, ValueError):  # not written yet: the run is in progress (or was killed)
        finished = False
    return Run(path=path, env_id=args.get("env_id", "?"), method=label, seed=int(args.get("seed", 0)),
               frames=np.array([int(r["frame"]) for r in rows]), returns=np.array([float(r["eval_return"]) for r in rows]),
               expert_return=(cfg.get("demos") or {}).get("mean_return"), finished=finished,
               settings=tuple(sorted((k, str(v)) for k, v in settings.items())), labelled=bool(cfg.get("label")),
               random_return=random,
               frames_budget=_int_or_none(args.get("frames", args.get("updates"))),
               x_unit=str(cfg.get("x_unit") or "frames"))


def _int_or_none(x: Any) -> int | None:
    try:
        return None if x is None else int(x)
    except (TypeError, ValueError):
        return None



def natural(text: str) -> list[Any]:
    """Sort key that puts k=2 before k=10."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def group(runs: list[Run]) -> dict[tuple[str, str], list[Run]]:
    out: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in runs:
        out[(r.env_id, r.method)].append(r)
    return dict(sorted(out.items(), key=lambda kv: (kv[0][0], natural(kv[0][1]))))


def frames_to(run: Run, fraction: float = 0.9) -> int | None:
    """First evaluation frame with a normalised score >= ``fraction`` (None if never, or no expert)."""
    scores = run.score(run.returns)
    if scores is None:
        return None
    hit = np.nonzero(scores >= fraction)[0]
    return int(run.frames[hit[0]]) if len(hit) else None

