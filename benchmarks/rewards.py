"""Every reward against the true reward, one backbone: the paper's presets, DAC and the newer ones.

Run (each phase restarts where it stopped: finished runs are skipped, stopped ones resume):
  python benchmarks/rewards.py screen  [--tasks ...] [--methods ...] [--workers 2]   # seed 0, every method
  (a method is a preset, dac, or PRESET:key=value,... with rewarder overrides, e.g. otil:reward_norm=per_step;
   METHOD@SOURCE starts from the same seed's finished SOURCE run, ``otil train --init-from``: orca@temporal_ot is
   ORCA as its authors train it, at twice the budget in all; SOURCE runs first, in the same phase)
  python benchmarks/rewards.py confirm --methods otil A B [--seeds 0 1 2]             # 3 seeds of a few
  python benchmarks/rewards.py table   [--csv docs/results/rewards_runs.csv] [--plot docs/results/rewards.png]

Tasks and budgets (issue 21): cartpole_swingup 100k frames at action repeat 8,
walker_walk 300k and cheetah_run 500k at repeat 2; finger_spin, the fourth task
with shipped demos, 300k at repeat 2; demos from data/demos (or ``--demos TASK=FILE``). The
backbone is the same for every method and for the true-reward run beside them
(``otil rl``, same seed): SAC, hidden 256, lr 3e-4, 4000 seed frames (or
``--backbone ddpg``; ``--config states-cpu`` for the recommended state backbone, one update per
agent step). Each run is its own process at one thread (``OMP_NUM_THREADS=1``), ``--workers``
at a time, under --out/<task>/<method>_s<seed>.

``table`` reports, per run: the final evaluation return over the true-reward
run's (same seed), frames until an evaluation reaches 90% of the demos'
return, the Spearman correlation of the run's own reward with the true return
over its first and last third of stored episodes (``otil rescore``), the
rewarder's share of wall time and frames/s; per method the mean over seeds.
It writes the per-run rows as CSV and a bar plot of the ratios. Rows already in the CSV whose run is
not under --out any more (a machine lost it, or it ran on another machine) are kept, so one CSV gathers
the seeds of several sessions; a run under --out replaces its row. Each tabulated run's logs (config,
eval and train CSVs, summary; no weights, replay or TensorBoard) are copied to --logs, so the curves
can be drawn again (``otil report --runs``) once the run directories are gone. The true reward does not
depend on the demos or the method, so ``screen`` and ``confirm`` do not train a true-reward run again
when the CSV (``--csv``: one per backbone setting) holds its row at the budget: ratios use that row.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import json
import os
import platform
import shutil
import subprocess
import sys
from datetime import date
from typing import Any

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "src"))

#: task -> (frames, action repeat)
TASKS = {"dmc:cartpole_swingup": (100_000, 8), "dmc:walker_walk": (300_000, 2), "dmc:cheetah_run": (500_000, 2),
         "dmc:finger_spin": (300_000, 2)}
PAPER = ["otil", "pwil", "sil", "gwil", "gdtw", "dac"]
NEWER = ["temporal_ot", "orca", "min_distance", "segment_matching"]
#: the paper's presets with one new part: reward magnitude (issue 21, item 2), PWIL as its official code (item 3)
#: OTIL with Figure 12's exp squashing (per-step rewards of order one, like PWIL's) and with three times
#: Table 2's reward scale (the scale that closed cartpole's gap at lr 3e-4, docs/benchmarks.md)
VARIANTS = ["otil:reward_norm=per_step", "otil:reward_norm=auto", "otil:reward_norm=running", "otil:squash=exp",
            "otil:scale=30", "pwil:subsample_offset=random"]
RL = "rl"  # the true-reward run


def run_dir(out: str, task: str, method: str, seed: int) -> str:
    return os.path.join(out, task.split(":", 1)[1], f"{method.replace(':', '-')}_s{seed}")


def source_of(method: str) -> str | None:
    """The method whose run ``METHOD@SOURCE`` starts from (``--init-from``); None for a run from scratch."""
    return method.partition("@")[2] or None


def variant_flags(method: str) -> list[str]:
    """``PRESET:key=value,...`` -> ``--method PRESET --key value ...`` (the flags of ``otil train``)."""
    from otil.cli import REWARD_FLAGS

    preset, _, rest = method.partition("@")[0].partition(":")
    flag_of = {name: flag for flag, (name, _, _) in REWARD_FLAGS.items()}
    out = ["--method", preset]
    for pair in filter(None, rest.split(",")):
        key, _, value = pair.partition("=")
        if key not in flag_of:
            raise SystemExit(f"{method}: unknown override {key!r}; valid: {', '.join(sorted(flag_of))}")
        out += [f"--{flag_of[key]}", value]
    return out


def done(path: str, frames: int) -> bool:
    """The run at ``path`` finished with at least ``frames`` frames (one that finished with fewer, a smoke
    run or a screen's, is not done: ``--resume --frames`` trains it further)."""
    try:
        with open(os.path.join(path, "summary.json")) as f:
            summary = json.load(f)
    except FileNotFoundError:
        return False
    return not summary.get("interrupted") and int(summary.get("frames", 0)) >= frames


def demo_pairs(a: argparse.Namespace) -> dict[str, str]:
    """``--demos TASK=FILE ...`` as {task: file} (none given: empty)."""
    return dict(d.split("=", 1) for d in getattr(a, "demos", None) or [])


def demos_file(a: argparse.Namespace, task: str) -> str:
    """The demo set of ``task``: the one ``--demos TASK=FILE`` names, else ``data/demos/<task>.npz``."""
    return demo_pairs(a).get(task) or os.path.join(ROOT, "data", "demos", f"{task.split(':', 1)[1]}.npz")


def check_demos(p: argparse.ArgumentParser, pairs: list[str] | None, example: str) -> None:
    """Refuse ``--demos`` values that are not ``TASK=FILE`` pairs (``p.error``: exit 2, the usage)."""
    if any("=" not in d or d.startswith("=") or d.endswith("=") for d in pairs or []):
        p.error(f"--demos takes TASK=FILE pairs, e.g. {example}")


def command(a: argparse.Namespace, task: str, method: str, seed: int) -> list[str] | None:
    """The otil command that starts, resumes or skips (None) one run."""
    path = run_dir(a.out, task, method, seed)
    frames, repeat = TASKS[task]
    frames = a.frames or frames
    if done(path, frames):
        return None
    exe = [os.path.join(os.path.dirname(sys.executable), "otil")]
    verb = "rl" if method == RL else "train"
    if os.path.exists(os.path.join(path, "checkpoint.pt")):
        return [*exe, verb, "--resume", path, "--frames", str(frames), "--no-progress"]
    cmd = [*exe, verb, "--env", task, "--out", path, "--frames", str(frames), "--seed", str(seed),
           "--hidden-dim", str(a.hidden_dim), "--lr", str(a.lr),
           "--eval-every", str(frames // 30 // 1000 * 1000 or 1000), "--checkpoint-every", str(frames // 10),
           "--no-progress"]
    if source := source_of(method):  # the warm start's own seed phase (none) and actor delay
        cmd += ["--init-from", run_dir(a.out, task, source, seed)]
    else:
        cmd += ["--seed-frames", str(a.seed_frames)]
    if a.backbone:
        cmd += ["--backbone", a.backbone]
    if config := getattr(a, "config", None):
        cmd += ["--config", config]
    cmd += ["--action-repeat", str(repeat)]
    if method != RL:
        cmd += [*variant_flags(method), "--demos", demos_file(a, task)]
    if os.path.isdir(path) and os.listdir(path):
        cmd.append("--overwrite")  # a run that died before its first checkpoint
    return cmd


def _launch(cmd: list[str], log: str) -> int:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": os.path.join(ROOT, "src")}
    os.makedirs(os.path.dirname(log), exist_ok=True)
    with open(log, "a") as f:
        return subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)


def csv_rows(path: str) -> list[dict[str, Any]]:
    """The rows of a table CSV (:func:`table`), cells as numbers; none if there is no such file."""
    if not path or not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return [{k: (v if k in ("task", "method") else _number(v)) for k, v in r.items()} for r in csv.DictReader(f)]


def kept_true_returns(path: str, frames_of: dict[str, int]) -> dict[tuple[str, int], float]:
    """(task name, seed) -> final return of the true-reward runs that the CSV at ``path`` holds at the budget.

    A machine that lost its run directories keeps these rows, and the true reward does not depend on the
    demos or the method, so a later session compares against them instead of training the run again. The
    CSV is the same backbone's (one CSV per backbone setting, as ``--csv`` names it).
    """
    return {(r["task"], int(r["seed"])): float(r["final_return"]) for r in csv_rows(path)
            if r["method"] == RL and r["task"] in frames_of and (r["frames"] or 0) >= frames_of[r["task"]]}


def launch(a: argparse.Namespace, jobs: list[tuple[str, str, int]]) -> None:
    kept = kept_true_returns(a.csv, {t.split(":", 1)[1]: a.frames or f for t, (f, _) in TASKS.items()})

    def from_csv(task: str, method: str, seed: int) -> bool:  # a true-reward run the CSV holds and the disk lacks
        return (method == RL and (task.split(":", 1)[1], seed) in kept
                and not os.path.exists(os.path.join(run_dir(a.out, task, RL, seed), "summary.json")))

    for t, m, s in filter(lambda j: from_csv(*j), jobs):
        print(f"{t} rl seed {s}: {kept[t.split(':', 1)[1], s]:.1f} from {a.csv} (its run is not on disk)")
    jobs = [j for j in jobs if not from_csv(*j)]
    for wave in ([j for j in jobs if not source_of(j[1])], [j for j in jobs if source_of(j[1])]):  # sources first
        if not wave:
            continue
        todo = [(j, c) for j in wave if (c := command(a, *j)) is not None]
        print(f"{len(wave) - len(todo)} of {len(wave)} runs finished; running {len(todo)}, {a.workers} at a time")
        with cf.ThreadPoolExecutor(a.workers) as pool:
            futures = {pool.submit(_launch, c, run_dir(a.out, *j) + ".log"): j for j, c in todo}
            for fut in cf.as_completed(futures):
                task, method, seed = futures[fut]
                print(f"{task} {method} seed {seed}: exit {fut.result()}", flush=True)


def _evals(path: str) -> list[tuple[int, float]]:
    with open(os.path.join(path, "eval.csv")) as f:
        return [(int(r["frame"]), float(r["eval_return"])) for r in csv.DictReader(f)]


def _spearman(path: str, frames: int, window: str) -> float | None:
    from otil.experiments.rescore import RescoreError, rescore

    lo, hi = (0, frames // 3) if window == "early" else (2 * frames // 3, frames)
    try:
        rows = rescore(path, frames=(lo, hi), progress=False)["rows"]
    except (RescoreError, ValueError, FileNotFoundError):
        return None
    rho = rows[-1].get("spearman")
    return None if rho is None or not np.isfinite(rho) else float(rho)


def rows(a: argparse.Namespace) -> list[dict[str, Any]]:
    import warnings

    from otil.data import load_demos
    from otil.ot import ConvergenceWarning

    warnings.simplefilter("ignore", ConvergenceWarning)  # temporal_ot's banded plans, known and counted in runs

    out = []
    for task, (frames, _) in TASKS.items():
        frames = getattr(a, "frames", None) or frames
        name = task.split(":", 1)[1]
        base = os.path.join(a.out, name)
        if not os.path.isdir(base):
            continue
        expert = float(np.mean(load_demos(demos_file(a, task)).meta["returns"]))
        runs = sorted(d for d in os.listdir(base) if os.path.exists(os.path.join(base, d, "summary.json")))
        true = {s: r for (t, s), r in kept_true_returns(getattr(a, "csv", ""), {name: frames}).items() if t == name}
        for d in runs:
            method, seed = d.rsplit("_s", 1)
            if method == RL:
                true[int(seed)] = _evals(os.path.join(base, d))[-1][1]
        for d in runs:
            method, seed = d.rsplit("_s", 1)
            path = os.path.join(base, d)
            with open(os.path.join(path, "summary.json")) as f:
                s = json.load(f)
            if s.get("interrupted"):
                continue
            ev = _evals(path)
            hit = next((fr for fr, r in ev if r >= 0.9 * expert), None)
            t = true.get(int(seed))
            out.append({
                "task": name, "method": method, "seed": int(seed), "frames": s["frames"],
                "final_return": round(ev[-1][1], 1), "true_reward_return": None if t is None else round(t, 1),
                "ratio": None if not t or method == RL else round(ev[-1][1] / t, 3),
                "expert_return": round(expert, 1), "frames_to_90": hit,
                "spearman_early": None if method == RL else _spearman(path, frames, "early"),
                "spearman_late": None if method == RL else _spearman(path, frames, "late"),
                "rewarder_share": round(s.get("time_split", {}).get("rewarder_share", float("nan")), 4),
                "fps": round(s.get("fps", float("nan")), 1),
            })
    return out


#: what of a run directory is kept beside the CSV: its curves and settings, a few hundred kB at most
LOG_FILES = ("config.json", "eval.csv", "train.csv", "summary.json")


def keep_logs(a: argparse.Namespace, rs: list[dict[str, Any]]) -> None:
    """Copy each tabulated run's :data:`LOG_FILES` to ``a.logs/<task>/<run>``."""
    for r in rs:
        name = f"{r['method']}_s{r['seed']}"
        src, dst = os.path.join(a.out, r["task"], name), os.path.join(a.logs, r["task"], name)
        os.makedirs(dst, exist_ok=True)
        for f in LOG_FILES:
            if os.path.exists(os.path.join(src, f)):
                shutil.copy2(os.path.join(src, f), os.path.join(dst, f))


def _number(text: str) -> int | float | None:
    """A CSV cell as :func:`rows` wrote it: empty for None, an int, or a float."""
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        return float(text)


def merged(rs: list[dict[str, Any]], path: str) -> list[dict[str, Any]]:
    """``rs`` and the rows of the CSV at ``path`` for runs that ``rs`` does not hold (same task, method, seed),
    each ratio against the true-reward row of its own seed where the result holds one."""
    key = lambda r: (r["task"], r["method"], int(r["seed"]))  # noqa: E731
    have = {key(r) for r in rs}
    kept = [r for r in csv_rows(path) if key(r) not in have]
    if kept:
        print(f"kept {len(kept)} rows of {path} whose runs are not under the --out given")
    out = sorted(rs + kept, key=key)
    # a kept row's ratio was taken against the true-reward runs of its day: take it again against the
    # same-seed true-reward row the table holds now (a later session may have run or replaced it)
    true = {(r["task"], int(r["seed"])): r["final_return"] for r in out if r["method"] == RL}
    for r in out:
        t = true.get((r["task"], int(r["seed"])))
        if r["method"] != RL and t and t != r.get("true_reward_return"):  # (equal: keep the unrounded ratio)
            r["true_reward_return"], r["ratio"] = t, round(r["final_return"] / t, 3)
    return out


def table(a: argparse.Namespace) -> None:
    rs = rows(a)
    if rs and a.logs:
        keep_logs(a, rs)
    rs = merged(rs, a.csv)
    if not rs:
        raise SystemExit(f"no finished runs under {a.out}")
    keys = list(dict.fromkeys(k for r in rs for k in r))
    with open(a.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rs)
    fmt = lambda v, p="{:.2f}": "-" if v is None else p.format(v)  # noqa: E731
    print(f"# rewards benchmark, {date.today()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores\n")
    print("| task | method | seeds | final return | / true reward | frames to 90% | rho early | rho late | rewarder share |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rs:
        groups.setdefault((r["task"], r["method"]), []).append(r)
    for (task, method), g in sorted(groups.items()):
        mean = lambda k: None if any(r.get(k) is None for r in g) else float(np.mean([r[k] for r in g]))  # noqa: E731
        hits = [r["frames_to_90"] for r in g if r.get("frames_to_90") is not None]
        print(f"| {task} | {method} | {len(g)} | {mean('final_return'):.0f} | {fmt(mean('ratio'))} | "
              f"{len(hits)}/{len(g)}" + (f" ({min(hits) // 1000}k)" if hits else "") + f" | {fmt(mean('spearman_early'))} | "
              f"{fmt(mean('spearman_late'))} | {fmt(mean('rewarder_share'), '{:.1%}')} |")
    print(f"\nrows: {a.csv}")
    if a.plot:
        also = [(label, csv_rows(path)) for label, path in a.plot_also or []]  # (LABEL, CSV) pairs, parsed by main
        plot(rs, a.plot, also=also)
        print(f"plot: {a.plot}")


def plotted(rs: list[dict[str, Any]]) -> list[str]:
    """The methods of ``rs`` a plot shows: the named ones in their order, then every other variant (a try)."""
    named = PAPER + NEWER + [v.replace(":", "-") for v in VARIANTS]
    return [m for m in named if any(r["method"] == m for r in rs)] + sorted({r["method"] for r in rs} - set(named) - {RL})


def panels(rs: list[dict[str, Any]], also: list[tuple[str, list[dict[str, Any]]]] = ()
           ) -> list[tuple[str, list[dict[str, Any]]]]:
    """The plot's panels, (title, rows): one per task of ``rs``, then one per task of each labelled extra table."""
    out = [(t, [r for r in rs if r["task"] == t]) for t in sorted({r["task"] for r in rs})]
    for label, extra in also:
        out += [(f"{t}, {label}", [r for r in extra if r["task"] == t]) for t in sorted({r["task"] for r in extra})]
    return out


def plot(rs: list[dict[str, Any]], path: str, also: list[tuple[str, list[dict[str, Any]]]] = ()) -> None:
    """One panel per task (:func:`panels`), a horizontal bar per method the task has rows of (long names fit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [(title, g, plotted(g)) for title, g in panels(rs, also)]
    fig, axes = plt.subplots(len(shown), 1, figsize=(8.0, sum(1.0 + 0.22 * len(m) for _, _, m in shown) + 0.8),
                             squeeze=False, gridspec_kw={"height_ratios": [max(len(m), 1) + 3 for _, _, m in shown]})
    for ax, (title, g, methods) in zip(axes[:, 0], shown):
        vals = [[r["ratio"] for r in g if r["method"] == m and r["ratio"] is not None] for m in methods]
        y = np.arange(len(methods))[::-1]
        ax.barh(y, [np.mean(v) if v else np.nan for v in vals], height=0.7,
                color=["C0" if m in PAPER else "C2" if m in NEWER else "C1" for m in methods])
        for yi, v in zip(y, vals):
            ax.scatter(v, [yi] * len(v), color="k", s=8, zorder=3)
        ax.axvline(0.9, color="C3", lw=1, ls="--")
        ax.set_yticks(y, [f"{m} ({len(v)})" for m, v in zip(methods, vals)], fontsize=7)
        ax.set_ylim(-0.7, len(methods) - 0.3)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("final return / true-reward return (same seed)", fontsize=8)
    fig.text(0.5, 0.005, "bars: mean over seeds (dots: seeds; in brackets: how many). Blue: the paper's presets and DAC;\n"
             "green: newer presets; orange: a paper preset with overrides. Dashed: the goal, 0.9 of the true-reward run.",
             ha="center", va="bottom", fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("phase", choices=["screen", "confirm", "table"])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--methods", nargs="+", default=None, help="screen: every method; confirm: otil and the best two")
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="screen: 0; confirm: 0 1 2")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--frames", type=int, default=None, help="one budget for every task (a smoke run; default the issue's)")
    p.add_argument("--hidden-dim", type=int, default=256)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--seed-frames", type=int, default=4000)
    p.add_argument("--backbone", choices=["sac", "ddpg"], default=None)
    p.add_argument("--config", default=None, help="an `otil --config` for every run, e.g. states-cpu (one update "
                   "per agent step); the flags above still set width, lr and seed frames. Give it its own --csv")
    p.add_argument("--demos", nargs="+", default=None, metavar="TASK=FILE",
                   help="demo sets other than data/demos/<task>.npz, e.g. "
                        "dmc:finger_spin=data/demos/finger_spin_ddpg780.npz (the set of the finger rows of 2026-12-18)")
    p.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "out", "rewards"))
    p.add_argument("--csv", default=os.path.join(ROOT, "docs", "results", "rewards_runs.csv"))
    p.add_argument("--plot", default=os.path.join(ROOT, "docs", "results", "rewards.png"))
    p.add_argument("--plot-also", nargs="+", default=None, metavar="LABEL=CSV",
                   help="table: also plot the rows of these tables, a panel per task titled 'TASK, LABEL', e.g. "
                        "'the shipped demos=docs/results/rewards_runs_walker.csv'")
    p.add_argument("--logs", default=os.path.join(ROOT, "docs", "results", "run_logs", "rewards"),
                   help="table: copy each run's logs (config, CSVs, summary) here; '' for none")
    a = p.parse_args()
    check_demos(p, a.demos, "dmc:finger_spin=data/demos/finger_spin_ddpg780.npz")
    a.plot_also = [pair.partition("=")[::2] for pair in a.plot_also or []]
    for label, path in a.plot_also:
        if not label or not path:
            p.error("--plot-also takes LABEL=CSV pairs, e.g. 'the shipped demos=docs/results/rewards_runs_walker.csv'")
        if not os.path.exists(path):
            p.error(f"--plot-also: no table at {path}")
    if a.phase == "table":
        return table(a)
    if a.phase == "confirm" and not a.methods:
        raise SystemExit("confirm: name the methods, e.g. --methods otil min_distance temporal_ot")
    methods = a.methods or PAPER + NEWER + VARIANTS
    seeds = a.seeds or ([0] if a.phase == "screen" else [0, 1, 2])
    launch(a, jobs_of(a.tasks, seeds, methods))


def jobs_of(tasks: list[str], seeds: list[int], methods: list[str]) -> list[tuple[str, str, int]]:
    """(task, method, seed) of every run, the true reward's first per seed, each once (``--methods rl`` names
    the run every seed has anyway: two processes on one directory otherwise), with the source of each
    ``METHOD@SOURCE``."""
    every = [RL, *(x for m in methods for x in (source_of(m), m) if x)]
    return list(dict.fromkeys((t, m, s) for t in tasks for s in seeds for m in every))


if __name__ == "__main__":
    main()
