"""Every otil reward as an offline labeller: IQL on each preset's labels against IQL on the true rewards.

Run:  python benchmarks/offline_compare.py --out offline_grid [--tasks cartpole_swingup walker_walk cheetah_run]
          [--presets otr otil pwil sil gwil gdtw temporal_ot orca min_distance segment_matching] [--demos 1 10]
          [--seeds 0 1 2]
          [--dataset medium_replay] [--updates 100000] [--medium-frames 50000] [--report]

For each task: the D4RL-like suite from otil's expert (`otil dataset suite`, made once), the chosen dataset
labelled by every preset against the first 1 and 10 shipped demos (`otil label --set num_demos=N`), and one
IQL run (`otil offline`) per labelling and seed, beside IQL on the file's true rewards. Everything is kept
under --out and skipped when already there (a finished run), resumed when interrupted; rerun the same
command to continue. Writes OUT/offline_compare.csv (one row per task, labeller, demos: the mean final true
return over seeds, its seeds, the ratio to IQL on the true rewards, and how the labels rank against the
file's true rewards, Spearman's rho per episode return and per step, from the label record) and
OUT/offline_compare.png (the ratios per task, a dot per seed; and each labelling's ratio against its
per-episode rho, the screen `otil label` prints), and prints the table. Each ratio is over the seeds the
labelling and IQL on the true rewards both have. `--report` trains and labels nothing: the table, CSV and plot of
the runs finished so far (a labelling with no finished seed is left out), while a grid runs or after it stopped.

Two cores: run two processes on one --out with disjoint --presets (each labels its own presets; the true
rewards' runs go to whichever process reaches them first, the other skips a run the first is writing), then
`--report` once both have ended.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")
sys.path.insert(0, os.path.join(ROOT, "src"))

from otil.rewards.presets import PRESETS  # noqa: E402


def finished(run: str) -> dict | None:
    """The summary of a finished offline run (its final return and updates), else None."""
    try:
        with open(os.path.join(run, "summary.json")) as f:
            s = json.load(f)
    except (OSError, ValueError):
        return None
    return s if complete(s) else None


def complete(summary: dict) -> bool:
    """Whether a learner's summary is of a finished run (not stopped by Ctrl-C or SIGTERM, a final return)."""
    return not summary.get("interrupted") and summary.get("final_eval_return") is not None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--tasks", nargs="+", default=["cartpole_swingup", "walker_walk", "cheetah_run"])
    ap.add_argument("--presets", nargs="+", default=list(PRESETS),
                    help="the labellers (default: every preset)")
    ap.add_argument("--demos", nargs="+", type=int, default=[1, 10])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--dataset", default="medium_replay", choices=["medium", "medium_replay", "medium_expert"])
    ap.add_argument("--updates", type=int, default=100_000)
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--medium-frames", type=int, default=50_000)
    ap.add_argument("--episodes", type=int, default=100, help="episodes per policy in the suite")
    ap.add_argument("--report", action="store_true",
                    help="train and label nothing: write the table and plot of the runs finished so far")
    args = ap.parse_args(argv)

    from otil.offline.label import label_dataset, label_record
    from otil.offline.make import make_suite
    from otil.offline.run import offline, resume_offline
    from otil.train.loop import LINES
    from otil.train.rundir import RunDirBusy

    rows = []
    for task in args.tasks:
        ddir = os.path.join(args.out, "datasets", task)
        if not os.path.exists(os.path.join(ddir, "suite.json")):
            if args.report:
                continue
            make_suite(env_id=f"dmc:{task}", expert=os.path.join(ROOT, "data", "experts", task), out=ddir,
                       medium_frames=args.medium_frames, episodes=args.episodes, progress=LINES)
        source = os.path.join(ddir, f"{args.dataset}.hdf5")
        demos = os.path.join(ROOT, "data", "demos", f"{task}.npz")
        labels = [("true", 0, source)]
        for preset in args.presets:
            for n in args.demos:
                path = os.path.join(ddir, f"{args.dataset}_{preset}_d{n}.hdf5")
                if not os.path.exists(path):
                    if args.report:
                        continue
                    res = label_dataset(source, demos=demos, out=path, preset=preset, overrides={"num_demos": n},
                                        progress=False)
                    print(f"{task}: labelled {args.dataset} with {preset} ({n} demos): {res['steps_per_s']:.0f} "
                          "steps/s", flush=True)
                labels.append((preset, n, path))
        for name, n, path in labels:
            finals: dict[int, float] = {}
            updates = set()
            for seed in args.seeds:
                run = os.path.join(args.out, "runs", task, args.dataset, f"{name}_d{n}", f"seed_{seed}")
                s = finished(run)
                if s is None:
                    if args.report:
                        continue
                    print(f"{task} {name} ({n} demos) seed {seed}", flush=True)
                    try:
                        if os.path.exists(os.path.join(run, "checkpoint.pt")):
                            s = resume_offline(run, updates=args.updates, progress=LINES)
                        else:
                            s = offline(dataset=path, out=run, updates=args.updates, eval_every=args.eval_every,
                                        checkpoint_every=args.eval_every, seed=seed, overwrite=True, progress=LINES)
                    except RunDirBusy:  # a second grid process on the same --out (other --presets) runs it
                        print(f"{run} is being run by another process: skipped; --report after both end tables it",
                              flush=True)
                        continue
                    if not complete(s):  # Ctrl-C or SIGTERM: checkpointed, not finished
                        print(f"stopped in {run}; rerun the same command to continue", flush=True)
                        return 130
                finals[seed] = float(s["final_eval_return"])
                updates.add(s.get("updates", args.updates))
            if not finals:
                continue
            agree = (label_record(path) or {}).get("agreement_with_true_rewards", {}) if name != "true" else \
                {"per_episode_return": 1.0, "per_step": 1.0}
            rows.append({"task": task, "dataset": args.dataset, "labeller": name, "demos": n, "seeds": len(finals),
                         "updates": " ".join(str(u) for u in sorted(updates)),
                         "mean_final_return": sum(finals.values()) / len(finals),
                         "finals": " ".join(f"{x:.1f}" for x in finals.values()),
                         "rho_episode_return": agree.get("per_episode_return"), "rho_step": agree.get("per_step"),
                         "_finals": finals})
    true = {r["task"]: r["_finals"] for r in rows if r["labeller"] == "true"}
    dots: list[list[float]] = []  # per row, each seed's final over the true rewards' mean (their mean: the ratio)
    for r in rows:
        finals = r.pop("_finals")
        both = [k for k in finals if k in true.get(r["task"], {})]  # the same seeds on both sides
        base = sum(true[r["task"]][k] for k in both)
        r["ratio_to_true_rewards"] = sum(finals[k] for k in both) / base if base else float("nan")
        dots.append([finals[k] * len(both) / base for k in both] if base else [])
    if not rows:
        print(f"no finished run under {args.out}")
        return 1
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "offline_compare.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"{'task':18s} {'labeller':18s} {'demos':>5s} {'seeds':>5s} {'final return':>12s} {'/ true':>7s}")
    for r in rows:
        print(f"{r['task']:18s} {r['labeller']:18s} {r['demos']:5d} {r['seeds']:5d} {r['mean_final_return']:12.1f} "
              f"{r['ratio_to_true_rewards']:7.2f}")
    plot(rows, dots, os.path.join(args.out, "offline_compare.png"))
    return 0


def plot(rows: list[dict], dots: list[list[float]], path: str) -> None:
    """The ratio of each labelling per task (a bar, and a dot per seed: its final return over the true rewards'
    mean on the same seeds), and each ratio against its labels' rank correlation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({r["task"] for r in rows})
    fig, axes = plt.subplots(1, len(tasks) + 1, figsize=(5 * (len(tasks) + 1), 3.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        idx = [i for i, r in enumerate(rows) if r["task"] == task]
        rs = [rows[i] for i in idx]
        ax.bar(range(len(rs)), [r["ratio_to_true_rewards"] for r in rs])
        for x, i in enumerate(idx):
            ax.scatter([x] * len(dots[i]), dots[i], color="k", s=8, zorder=3,
                       label="one seed" if x == 0 and dots[i] else None)
        ax.axhline(0.9, color="k", ls="--", lw=1, label="0.9 of IQL on true rewards")
        top = max([r["ratio_to_true_rewards"] for r in rs if math.isfinite(r["ratio_to_true_rewards"])]
                  + [d for i in idx for d in dots[i]] + [1.0])
        ax.set_ylim(0, 1.3 * top)  # room for the legend above the bars
        ax.set_xticks(range(len(rs)), [f"{r['labeller']}" + (f" ({r['demos']})" if r["demos"] else "") for r in rs],
                      rotation=60, ha="right", fontsize=8)
        lo, hi = min(r["seeds"] for r in rs), max(r["seeds"] for r in rs)
        seeds = f"{lo}-{hi} seeds" if lo != hi else f"{hi} seed{'s' if hi != 1 else ''}"
        ax.set_title(f"{task}, {rs[0]['dataset']}, {seeds}\nIQL, {rs[0]['updates']} updates", fontsize=10)
        ax.set_ylabel("final return / IQL on true rewards")
        ax.legend(fontsize=8)
    ax = axes[0][-1]  # the screen: does the labels' ranking of the true returns predict the learner's return?
    for task in tasks:
        rs = [r for r in rows if r["task"] == task and r["labeller"] != "true" and r["rho_episode_return"] is not None]
        ax.scatter([r["rho_episode_return"] for r in rs], [r["ratio_to_true_rewards"] for r in rs], label=task, s=18)
    ax.axhline(0.9, color="k", ls="--", lw=1)
    ax.set_xlabel("labels' Spearman rho with the true episode returns")
    ax.set_ylabel("final return / IQL on true rewards")
    ax.set_title("the screen otil label prints")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
