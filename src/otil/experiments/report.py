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
  per seed (`otil.train.scores`; runs without a recorded random return
  use R_random = 0), with the same 90% interval;
- frames to 90% of the expert: per seed, the first evaluation with a
  normalised score of 0.9 or more; a seed that never gets there counts as not reached;
- across tasks (Agarwal et al. 2021): the interquartile mean (IQM) of the
  expert-normalised final returns of all runs of a method, the mean of the
  middle 50% of the pooled scores, with a 95% stratified bootstrap interval
  (runs resampled with replacement within each task).

``otil report SWEEP_DIR`` does all of it per group of a sweep (each suite's
figure, with its variants' labels), see `report_sweep`.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

# The parts, re-exported: ``from otil.experiments.report import find_runs, plot_curves, ...`` keeps working.
from otil.experiments.plots import plot_aggregate, plot_curves, plot_normalized
from otil.experiments.runs import Run, duplicates, find_runs, frames_to, group, load_run, natural
from otil.experiments.stats import (CI_NOTE, aggregate, iqm, mean_ci, median_hit, stratified_bootstrap_ci,
                                    summarize)

__all__ = ["CI_NOTE", "DuplicateRunsError", "Run", "aggregate", "duplicates", "find_runs", "frames_to", "group", "iqm", "load_run", "markdown",
           "markdown_aggregate", "mean_ci", "median_hit", "natural", "plot_aggregate", "plot_curves",
           "plot_normalized", "report", "report_sweep", "run_commands", "stratified_bootstrap_ci", "summarize",
           "sweep_runs"]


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


class DuplicateRunsError(ValueError):
    """``otil report --strict`` found runs that repeat another run's configuration and seed."""


def _duplicate_note(dups: list[tuple[Run, Run]]) -> str:
    return "; ".join(f"{d.path} repeats {k.path} ({d.method}, seed {d.seed})" for d, k in dups)


def report(paths: list[str], out: str, *, partial: bool = False, strict: bool = False) -> dict[str, Any]:
    """Write ``curves.png``, ``normalized.png`` (when demos give an expert return) and ``summary.md`` to ``out``.

    Runs that have not finished are left out and listed (``left_out``), or with ``partial`` drawn with the
    others and counted in the table's seeds column. A run that repeats another's configuration and seed
    ([`otil.experiments.runs.duplicates`][otil.experiments.runs.duplicates]: a copied directory, a command run twice) is one seed, not
    two: it is left out and listed (``duplicates``), or with ``strict`` refused (`DuplicateRunsError`).
    """
    found = find_runs(paths)
    found, dups = duplicates(found)
    if dups and strict:
        raise DuplicateRunsError(f"{len(dups)} run(s) repeat another run's configuration and seed: "
                                 f"{_duplicate_note(dups)}; remove them, or drop --strict to leave them out")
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
    baselines = sorted({(r["env_id"], r["random_return"]) for r in rows if r.get("random_return") is not None})
    if baselines:
        table += "\n\nRandom play (0 on the normalised scale): " + ", ".join(f"{e} {v:.1f}" for e, v in baselines)
    if dups:
        table += (f"\n\nDuplicates, left out (each repeats another run's configuration and seed, so it is not "
                  f"another seed): {_duplicate_note(dups)}")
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
            "left_out": [r.path for r in left_out], "duplicates": [d.path for d, _ in dups], "commands": commands}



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
            run = load_run(path) if has_evals else None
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
