"""Learning curves and expert-normalised returns from run directories (``otil report``).

A run directory is what ``otil train`` (or ``otil rl``) writes: ``config.json``
and ``eval.csv``, and ``summary.json`` once it ends. A run still in progress (no
summary) or stopped (``"interrupted": true``) has not finished: its last
evaluation is not a final return, so it is left out and listed, unless asked
for (``partial=True``, ``otil report --runs ... --partial``). Runs are grouped
by task and method, and by the overrides they were trained with where those
differ between runs of one method (each group is labelled with them, e.g.
``otil cost=euclidean``); seeds of one group are aggregated as the paper's figures do:

- learning curves (Figures 4-6): the mean true return across seeds with a 90%
  percentile-bootstrap band of the mean (seeds resampled with replacement),
  on the evaluation frames every seed reached. A bootstrap interval stays
  within the seeds' range, so it never leaves the task's feasible returns
  (a Student-t band with 3 seeds ran below 0 and above 1000 on DMC);
- normalised final returns (Figures 7-12): (R - R_random) / (R_expert - R_random)
  per seed (:mod:`otil.train.scores`; runs without a recorded random return
  use R_random = 0), with the same 90% interval;
- frames to 90% of the expert: per seed, the first evaluation with a
  normalised score of 0.9 or more; a seed that never gets there counts as not reached;
- across tasks (Agarwal et al. 2021): the interquartile mean (IQM) of the
  expert-normalised final returns of all runs of a method, the mean of the
  middle 50% of the pooled scores, with a 95% stratified bootstrap interval
  (runs resampled with replacement within each task).

``otil report SWEEP_DIR`` does all of it per group of a sweep (each suite's
figure, with its variants' labels), see :func:`report_sweep`.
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
    random_return: float | None = None  # a random policy's mean return (None: recorded before otil kept it)

    @property
    def final(self) -> float:
        return float(self.returns[-1])

    def score(self, ret: float | np.ndarray) -> Any:
        """Normalised score of ``ret``: (R - R_random) / (R_expert - R_random), or None without an expert."""
        from otil.train.scores import normalized_score

        return normalized_score(ret, self.expert_return, self.random_return)


def median_hit(hits: list[int | None]) -> float | None:
    """The median over seeds of the first frame at 0.9, a seed that never got there counting as later than
    any (right-censored): defined once more than half the seeds got there (2 of 3), None before."""
    t = np.sort(np.array([np.inf if h is None else h for h in hits], dtype=float))
    med = float(np.median(t)) if len(t) else np.inf
    return med if np.isfinite(med) else None


def find_runs(paths: list[str]) -> list[Run]:
    """Every run directory at or below ``paths`` (a run dir has config.json and eval.csv)."""
    runs: list[Run] = []
    for root in paths:
        if not os.path.isdir(root):
            raise FileNotFoundError(f"{root} is not a directory of runs")
        for dirpath, _dirs, files in sorted(os.walk(root)):
            if "config.json" in files and "eval.csv" in files:
                run = _load(dirpath)
                if run is not None:
                    runs.append(run)
    if not runs:
        raise FileNotFoundError(f"no runs (directories with config.json and eval.csv) under {', '.join(paths)}")
    return _tell_apart(runs)


def _tell_apart(runs: list[Run]) -> list[Run]:
    """Runs of one task and method that were trained with different overrides (an ablation next to the
    defaults, two learning rates) would be averaged into one curve: label each with the settings that
    differ within its group, e.g. ``otil [ddpg] cost=euclidean,eps=0.1``. Settings all runs share stay out."""
    groups: dict[tuple[str, str], list[int]] = defaultdict(list)
    for i, r in enumerate(runs):
        if not r.labelled:
            groups[(r.env_id, r.method)].append(i)
    out = list(runs)
    for members in groups.values():
        settings = [dict(runs[i].settings) for i in members]
        keys = sorted({k for s in settings for k in s})
        differ = [k for k in keys if len({s.get(k) for s in settings}) > 1]
        rewarder_keys = {k for k in keys if not k.startswith("agent.")}
        for i, s in zip(members, settings):
            shown = ",".join(f"{_setting_name(k, rewarder_keys)}={s[k]}" for k in differ if k in s)
            if shown:
                out[i] = dataclasses.replace(runs[i], method=f"{runs[i].method} {shown}")
    return out


def _setting_name(key: str, rewarder_keys: set[str]) -> str:
    """A backbone setting (``agent.lr``) is shown bare (``lr``) unless the rewarder has one of that name
    (``update_every``: how often the agent statistics refresh, and how often the backbone updates)."""
    bare = key.removeprefix("agent.")
    return key if bare != key and bare in rewarder_keys else bare


def _load(path: str) -> Run | None:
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
    label = cfg.get("label") or method
    settings = {**args.get("reward_overrides", {}), **{f"agent.{k}": v for k, v in args.get("agent_overrides", {}).items()}}
    if args.get("action_repeat") is not None:
        settings["action_repeat"] = args["action_repeat"]
    try:
        with open(os.path.join(path, "summary.json")) as f:
            finished = not json.load(f).get("interrupted")
    except (OSError, ValueError):  # not written yet: the run is in progress (or was killed)
        finished = False
    return Run(path=path, env_id=args.get("env_id", "?"), method=label, seed=int(args.get("seed", 0)),
               frames=np.array([int(r["frame"]) for r in rows]), returns=np.array([float(r["eval_return"]) for r in rows]),
               expert_return=(cfg.get("demos") or {}).get("mean_return"), finished=finished,
               settings=tuple(sorted((k, str(v)) for k, v in settings.items())), labelled=bool(cfg.get("label")),
               random_return=(cfg.get("demos") or {}).get("random_return"))


#: the interval of every band, bar and table entry: a 90% percentile bootstrap of the mean across seeds
CI_NOTE = "90% bootstrap CI of the mean over seeds"


def mean_ci(x: np.ndarray, level: float = 0.90, *, reps: int = 4000, seed: int = 0
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over axis 0 (seeds) and its ``level`` percentile-bootstrap interval (lo, hi); lo = hi = mean for one seed.

    The seeds are resampled with replacement ``reps`` times (a fixed ``seed``: a report is reproducible);
    the interval lies within the seeds' own range, so within the task's feasible returns.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    mean = x.mean(0)
    if n < 2:
        return mean, mean.copy(), mean.copy()
    idx = np.random.default_rng(seed).integers(0, n, size=(reps, n))
    means = x[idx].mean(1)
    lo, hi = np.percentile(means, [50 * (1 - level), 50 * (1 + level)], axis=0)
    return mean, lo, hi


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


def summarize(runs: list[Run]) -> list[dict[str, Any]]:
    """One row per (task, method): seeds, final return, normalised return (mean, 90% CI), frames to 90%."""
    rows = []
    for (env_id, method), rs in group(runs).items():
        finals = np.array([r.final for r in rs])
        m, lo, hi = mean_ci(finals)
        row: dict[str, Any] = {"env_id": env_id, "method": method, "seeds": len(rs), "final_return": float(m),
                               "final_return_ci": [float(lo), float(hi)], "frames": int(max(r.frames[-1] for r in rs)),
                               "unfinished": sum(not r.finished for r in rs)}
        scores = [r.score(r.final) for r in rs]
        if all(s is not None for s in scores):
            nm, nlo, nhi = mean_ci(np.array(scores))
            hits = [frames_to(r) for r in rs]
            reached = [h_ for h_ in hits if h_ is not None]
            row.update(expert_return=float(rs[0].expert_return), random_return=rs[0].random_return,
                       normalized=float(nm), normalized_ci=[float(nlo), float(nhi)],
                       frames_to_90=hits, reached_90=f"{len(reached)}/{len(rs)}",
                       median_frames_to_90=median_hit(hits))
        rows.append(row)
    return rows


def _frames_tick(x: float, _pos: int) -> str:
    """Frames on an axis: 300k, 1.5M."""
    return f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1e3:g}k" if abs(x) >= 1e3 else f"{x:g}"


def plot_curves(runs: list[Run], path: str, *, title: str | None = None) -> str:
    """Figure 4-6 style: one panel per task, mean return with a 90% band per method, expert as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    groups = group(runs)
    tasks = sorted({env for env, _ in groups})
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        expert = None
        for (env_id, method), rs in groups.items():
            if env_id != task:
                continue
            n = min(len(r.frames) for r in rs)
            x = rs[0].frames[:n]
            mean, lo, hi = mean_ci(np.stack([r.returns[:n] for r in rs]))
            ax.plot(x, mean, label=f"{method} ({len(rs)} seed{'s' if len(rs) > 1 else ''})")
            ax.fill_between(x, lo, hi, alpha=0.25)
            expert = expert or rs[0].expert_return
        if expert:
            ax.axhline(expert, color="k", ls="--", lw=1, label="expert")
        ax.set_title(task)
        ax.set_xlabel("frames")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_frames_tick))
        ax.set_ylabel(f"episode return (true)\nband: {CI_NOTE}", fontsize=9)
        long = max(len(label) for label in ax.get_legend_handles_labels()[1]) > 28
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=1 if long else 2,
                  frameon=False)  # under the panel: a legend never covers a curve
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_normalized(runs: list[Run], path: str) -> str:
    """Figure 7-12 style: normalised final return per method and task, with 90% bootstrap intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in summarize(runs) if "normalized" in r]
    if not rows:
        raise ValueError("no run has demos with an expert return to normalise by")
    tasks = sorted({r["env_id"] for r in rows})
    methods = sorted({r["method"] for r in rows}, key=natural)
    width = 0.8 / len(methods)
    fig, ax = plt.subplots(figsize=(max(4, 1.6 * len(tasks) * len(methods) ** 0.5), 3.6))
    for j, m in enumerate(methods):
        xs, ys, lo, hi = [], [], [], []
        for i, t in enumerate(tasks):
            for r in rows:
                if r["env_id"] == t and r["method"] == m:
                    xs.append(i + j * width)
                    ys.append(r["normalized"])
                    lo.append(r["normalized"] - r["normalized_ci"][0])
                    hi.append(r["normalized_ci"][1] - r["normalized"])
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=m)
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set_xticks([i + width * (len(methods) - 1) / 2 for i in range(len(tasks))], tasks)
    ax.set_ylabel(f"normalised final return\n(R - random) / (expert - random)\nbars: {CI_NOTE}", fontsize=8)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))  # beside the bars, never over them
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _pm(mean: float, ci: list[float], digits: int, n: int) -> str:
    """``mean [lo, hi]``; one seed has no interval, and "[x, x]" would read as certainty."""
    lo, hi = ci
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]" if n > 1 else f"{mean:.{digits}f} (1 seed, no CI)"


def markdown(rows: list[dict[str, Any]]) -> str:
    """The summary table (what ``otil report`` prints and writes)."""
    lines = ["| task | method | seeds | frames | final return (90% CI) | normalised (90% CI) | reached 0.9 | "
             "median frames to 0.9 |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        norm = _pm(r["normalized"], r["normalized_ci"], 2, r["seeds"]) if "normalized" in r else "-"
        med = r.get("median_frames_to_90")
        seeds = f"{r['seeds']} ({r['unfinished']} unfinished)" if r.get("unfinished") else str(r["seeds"])
        lines.append(f"| {r['env_id']} | {r['method']} | {seeds} | {r['frames']} | "
                     f"{_pm(r['final_return'], r['final_return_ci'], 1, r['seeds'])} | {norm} | {r.get('reached_90', '-')} | "
                     f"{'-' if med is None else f'{med:.0f}'} |")
    return "\n".join(lines)


def run_commands(runs: list[Run]) -> list[str]:
    """The distinct command lines the runs were started with (``provenance.argv`` in their config.json),
    in the runs' order; runs made before otil recorded them, or from Python, have none."""
    import shlex

    out: list[str] = []
    for r in runs:
        try:
            with open(os.path.join(r.path, "config.json")) as f:
                argv = (json.load(f).get("provenance") or {}).get("argv")
        except (OSError, ValueError):
            continue
        if argv and argv[0] == "otil":
            line = shlex.join(argv)
            if line not in out:
                out.append(line)
    return out


def report(paths: list[str], out: str, *, partial: bool = False) -> dict[str, Any]:
    """Write ``curves.png``, ``normalized.png`` (when demos give an expert return) and ``summary.md`` to ``out``.

    Runs that have not finished are left out and listed (``left_out``), or with ``partial`` drawn with the
    others and counted in the table's seeds column.
    """
    found = find_runs(paths)
    runs = found if partial else [r for r in found if r.finished]
    left_out = [r for r in found if not r.finished and not partial]
    if not runs:
        raise FileNotFoundError(f"no finished runs under {', '.join(paths)}: {len(left_out)} in progress or "
                                "interrupted; pass --partial to draw them as they are")
    os.makedirs(out, exist_ok=True)
    rows = summarize(runs)
    files = [plot_curves(runs, os.path.join(out, "curves.png"))]
    if any("normalized" in r for r in rows):
        files.append(plot_normalized(runs, os.path.join(out, "normalized.png")))
    table = markdown(rows)
    if left_out:
        table += "\n\nNot finished, left out (--partial draws them): " + ", ".join(
            f"{r.path} ({r.method}, seed {r.seed}, last evaluation at {r.frames[-1]} frames)" for r in left_out)
    commands = run_commands(runs)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("# otil report\n\nRuns: " + ", ".join(paths) + "\n\n" + table + "\n\n"
                f"Intervals ([lo, hi]) and bands: {CI_NOTE} (percentile bootstrap). Normalised: "
                "(R - R_random) / (R_expert - R_random).\n")
        if commands:
            f.write("\nThe commands that made these runs (from their config.json; otil train --config "
                    "RUN/config.json runs one again):\n\n" + "".join(f"    {c}\n" for c in commands))
    files.append(os.path.join(out, "summary.md"))
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(rows, f, indent=2)
    return {"rows": rows, "table": table, "files": files, "runs": len(runs),
            "left_out": [r.path for r in left_out], "commands": commands}


# -- robust aggregates across tasks (Agarwal et al. 2021) ---------------------------------------------------
# Written here rather than taken from the rliable package: rliable 1.2 imports arch, whose current
# release fails to import with pandas 3 (and the pair brings pandas, seaborn and statsmodels for
# twenty lines of numpy). The definitions are rliable's: IQM = scipy.stats.trim_mean(scores, 0.25)
# over all runs and tasks; CIs are percentile intervals of the stratified bootstrap.

def iqm(scores: np.ndarray, axis: int | None = None) -> np.ndarray:
    """Interquartile mean: the mean of the scores between the 25th and 75th percentiles (25% cut each side)."""
    from scipy import stats

    x = np.asarray(scores, dtype=float)
    return stats.trim_mean(x.ravel() if axis is None else x, 0.25, axis=axis)


def stratified_bootstrap_ci(per_task: list[np.ndarray], *, reps: int = 5000, level: float = 0.95,
                            seed: int = 0) -> tuple[float, float]:
    """Percentile interval of the IQM when each task's runs are resampled with replacement.

    ``per_task``: one array of scores (one per run) for each task; tasks may have different run counts.
    """
    rng = np.random.default_rng(seed)
    samples = [np.asarray(s, dtype=float)[rng.integers(0, len(s), size=(reps, len(s)))] for s in per_task]
    stats_ = iqm(np.concatenate(samples, axis=1), axis=1)
    lo, hi = np.percentile(stats_, [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)


def aggregate(runs: list[Run], *, reps: int = 5000, seed: int = 0) -> list[dict[str, Any]]:
    """Per method, over every task with an expert return: IQM of normalised final returns and its 95% CI."""
    scores: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        score = r.score(r.final)
        if score is not None:
            scores[r.method][r.env_id].append(score)
    rows = []
    for method, by_task in sorted(scores.items(), key=lambda kv: natural(kv[0])):
        per_task = [np.array(v) for _, v in sorted(by_task.items())]
        pooled = np.concatenate(per_task)
        lo, hi = stratified_bootstrap_ci(per_task, reps=reps, seed=seed)
        rows.append({"method": method, "tasks": len(per_task), "runs": int(len(pooled)), "iqm": float(iqm(pooled)),
                     "iqm_ci": [lo, hi], "mean": float(pooled.mean()), "median": float(np.median(pooled))})
    return rows


def plot_aggregate(rows: list[dict[str, Any]], path: str, *, title: str | None = None) -> str:
    """rliable-style interval plot: the IQM of each method with its 95% stratified bootstrap interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 0.5 + 0.45 * len(rows)))
    for i, r in enumerate(rows):
        lo, hi = r["iqm_ci"]
        ax.plot([lo, hi], [i, i], lw=6, alpha=0.5, solid_capstyle="butt")
        ax.plot([r["iqm"]], [i], "k|", ms=14)
    ax.set_yticks(range(len(rows)), [r["method"] for r in rows])
    ax.axvline(1.0, color="k", ls="--", lw=1)
    ax.set_xlabel("IQM of the normalised final return (95% CI)")
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def markdown_aggregate(rows: list[dict[str, Any]]) -> str:
    lines = ["| method | tasks | runs | IQM (95% CI) | mean | median |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lo, hi = r["iqm_ci"]
        lines.append(f"| {r['method']} | {r['tasks']} | {r['runs']} | {r['iqm']:.2f} [{lo:.2f}, {hi:.2f}] | "
                     f"{r['mean']:.2f} | {r['median']:.2f} |")
    return "\n".join(lines)


def sweep_runs(sweep_dir: str, *, partial: bool = False) -> dict[str, dict[str, Any]]:
    """Each group of a sweep: its figure, description, its runs (labelled as in its figure), how many of
    its cells have not finished, and for each of those its progress.

    A cell counts as finished when its run directory says so (summary.json, not interrupted), whatever
    the manifest last recorded. ``partial``: unfinished cells with an evaluation are among the runs too.
    """
    from otil.experiments.engines import progress_frames
    from otil.experiments.manifest import cell_status, load_manifest

    manifest = load_manifest(sweep_dir)
    out: dict[str, dict[str, Any]] = {}
    for name, g in manifest["groups"].items():
        runs, progress = [], []
        for cid, label in g["members"]:
            cell = manifest["cells"][cid]
            path = os.path.join(sweep_dir, cell["dir"])
            has_evals = all(os.path.exists(os.path.join(path, f)) for f in ("config.json", "eval.csv"))
            run = _load(path) if has_evals else None
            if run is not None:
                run = dataclasses.replace(run, method=label)
            done = cell_status(path) == "done" and run is not None
            if not done:
                progress.append({"cell": cid, "label": label, "seed": cell["params"]["seed"],
                                 "state": cell["state"], "frames": progress_frames(path),
                                 "budget": cell["params"]["frames"],
                                 "last_eval": None if run is None else (int(run.frames[-1]), run.final)})
            if run is not None and (done or partial):
                runs.append(run)
        out[name] = {"figure": g.get("figure"), "description": g.get("description", ""), "runs": runs,
                     "unfinished": len(progress), "progress": progress, "cells": len(g["members"]),
                     "command": g.get("command")}
    return out


def markdown_progress(progress: list[dict[str, Any]]) -> str:
    """The unfinished cells of a group: state, frames done of the budget, last evaluation."""
    lines = ["| cell | seed | state | frames | last evaluation |", "|---|---:|---|---:|---|"]
    for p in progress:
        last = "-" if p["last_eval"] is None else f"{p['last_eval'][1]:.1f} at {p['last_eval'][0]}"
        lines.append(f"| {p['label'] or p['cell']} | {p['seed']} | {p['state']} | {p['frames']} / {p['budget']} | "
                     f"{last} |")
    return "\n".join(lines)


def report_sweep(sweep_dir: str, out: str | None = None, *, partial: bool = False) -> dict[str, Any]:
    """Each group's figure of a sweep: ``<out>/<group>/{curves,normalized,iqm}.png`` and one ``summary.md``.

    ``out`` defaults to ``SWEEP_DIR/report``. Cells that have not finished are
    listed with their progress and left out of the figures and tables, or with
    ``partial`` drawn as they are (their last evaluation standing in for a
    final return), so a report can be drawn while the sweep runs.
    """
    out = out or os.path.join(sweep_dir, "report")
    os.makedirs(out, exist_ok=True)
    groups = sweep_runs(sweep_dir, partial=partial)
    doc = [f"# otil sweep report\n\nSweep: {os.path.abspath(sweep_dir)}\n"]
    files, result = [], {}
    for name, g in groups.items():
        head = f"## {name}" + (f" ({g['figure']})" if g["figure"] else "")
        doc.append(f"{head}\n\n{g['description']}\n")
        if g.get("command"):
            doc.append(f"Reproduce (plans the same cells; finished ones are skipped):\n\n    {g['command']}\n")
        if g["unfinished"]:
            how = ("drawn as they are: their last evaluation stands in for a final return" if partial
                   else "left out (--partial draws them as they are)")
            doc.append(f"{g['unfinished']} of {g['cells']} cells have not finished, {how}:\n\n"
                       + markdown_progress(g["progress"]) + "\n")
        if not g["runs"]:
            doc.append("No finished runs yet.\n")
            continue
        gdir = os.path.join(out, name)
        os.makedirs(gdir, exist_ok=True)
        rows = summarize(g["runs"])
        gfiles = [plot_curves(g["runs"], os.path.join(gdir, "curves.png"), title=head.lstrip("# "))]
        table = markdown(rows)
        agg = aggregate(g["runs"])
        if agg:
            gfiles.append(plot_normalized(g["runs"], os.path.join(gdir, "normalized.png")))
            gfiles.append(plot_aggregate(agg, os.path.join(gdir, "iqm.png"), title=head.lstrip("# ")))
        doc += [f"![learning curves]({name}/curves.png)\n"]
        doc += [f"![normalised returns]({name}/normalized.png)\n", f"![IQM]({name}/iqm.png)\n"] if agg else []
        doc += [table + "\n"]
        if agg:
            doc += ["Across tasks: interquartile mean of the normalised final returns, 95% stratified "
                    "bootstrap interval.\n", markdown_aggregate(agg) + "\n"]
        files += gfiles
        result[name] = {"rows": rows, "aggregate": agg, "table": table, "files": gfiles}
    doc.append(f"Curve bands and [lo, hi] intervals: {CI_NOTE} (percentile bootstrap); normalised returns are "
               "(R - R_random) / (R_expert - R_random).\n")
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(doc))
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump({k: {"rows": v["rows"], "aggregate": v["aggregate"]} for k, v in result.items()}, f, indent=2)
    files += [os.path.join(out, "summary.md"), os.path.join(out, "summary.json")]
    return {"groups": result, "files": files, "markdown": "\n".join(doc), "out": out}
