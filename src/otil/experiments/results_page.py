"""docs/results.md's tables, generated from the committed CSVs and run logs, so that a page and its data
cannot disagree.

    python -m otil.experiments.results_page            # rewrite the tables in docs/results.md
    python -m otil.experiments.results_page --check    # exit 1 if the page differs from what the data give

One normalisation: a score is (R - R_random) / (R_demos - R_random), 0 for random play and 1 for the
demonstrations the run imitated. R is the mean over seeds of each run's final evaluation return;
R_random is the task's random-play return at the run's action repeat (`otil.train.scores`, from
``shipped/random_returns.json``); R_demos the mean return of the demo set. Beside each method's score
stand the true reward's on the same backbone and budget (otil's ``rl`` runs, the baseline every ratio in
this project is taken against) and, where one exists, the published figure at the same frames
(``docs/results/published.csv``: SAC from TD-MPC2's ``results/sac``, one of its steps being two frames;
DrQ's Table 1 from pixels), each with its source under the table.

A table is written between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` in the page.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from dataclasses import dataclass, field
from statistics import mean

from otil.train.scores import SHIPPED_TABLE, _read_table, normalized_score, random_key

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
RESULTS = os.path.join(ROOT, "docs", "results")
PAGE = os.path.join(ROOT, "docs", "results.md")
README = os.path.join(ROOT, "README.md")
#: the README's five rows: (setting, index of the cell in its table, method); its column is OTIL's, so each
#: method is an OTIL run (the pixel row: the best pixel preset)
README_ROWS = (("states", 0, "otil"), ("states", 7, "otil"), ("states", 8, "otil"),
               ("pixels", 0, "otil --preprocessor tcn_encoder"),
               ("atari", 0, "otil --preprocessor motion_encoder"))


@dataclass(frozen=True)
class Cell:
    """One row group of a table: a task at a budget, its runs by method, and what to normalise with."""

    task: str
    """DMC task or Atari game, as in the CSVs (``cartpole_swingup``, ``Freeway``)"""
    label: str
    """the budget and setting, as the table shows it"""
    repeat: int
    """the runs' action repeat (R_random depends on it)"""
    runs: dict[str, list[float]] = field(default_factory=dict)
    """method -> final returns, one per seed; ``rl`` is the true reward on the same backbone"""
    demos_return: float = 0.0
    frames: int = 0


def _env_id(task: str) -> str:
    return f"atari:{task}" if task[:1].isupper() else f"dmc:{task}"


def random_return(task: str, repeat: int) -> float:
    """R_random from the shipped table only (`otil.train.scores`): the page depends on committed data, not on
    this machine's cache."""
    return float(_read_table(SHIPPED_TABLE)[random_key(_env_id(task), action_repeat=repeat)]["mean"])


def score(ret: float, cell: Cell) -> float:
    return normalized_score(ret, cell.demos_return, random_return(cell.task, cell.repeat))


def published(setting: str, task: str, frames: int) -> tuple[float, str] | None:
    """(return, source) of the published figure for ``task`` at ``frames``, if ``published.csv`` has one."""
    with open(os.path.join(RESULTS, "published.csv")) as f:
        for row in csv.DictReader(f):
            if row["setting"] == setting and row["task"] == task and int(row["frames"]) == frames:
                return float(row["return"]), row["source"]
    return None


def from_rewards_csv(name: str, task: str, label: str, repeat: int, methods: tuple[str, ...] | None = None) -> Cell:
    """The runs of ``task`` in ``docs/results/<name>`` (``benchmarks/rewards.py table`` writes these)."""
    runs: dict[str, list[float]] = {}
    demos, frames = 0.0, 0
    with open(os.path.join(RESULTS, name)) as f:
        for row in csv.DictReader(f):
            if row["task"] != task or (methods is not None and row["method"] not in methods):
                continue
            runs.setdefault(row["method"], []).append(float(row["final_return"]))
            demos = float(row["expert_return"]) if row.get("expert_return") else demos
            frames = int(row["frames"])
    if not runs:
        raise ValueError(f"{name} has no runs of {task}")
    return Cell(task=task, label=label, repeat=repeat, runs=runs, demos_return=demos, frames=frames)


def from_run_logs(task: str, label: str, repeat: int, runs: dict[str, list[str]], at_frame: int | None = None) -> Cell:
    """Final returns from committed run logs (``docs/results/run_logs/.../eval.csv``), or the evaluation at
    ``at_frame`` (a run that went on further); R_demos from the imitation runs' own ``config.json`` (the demo
    set they imitated)."""
    out: dict[str, list[float]] = {}
    demos, frames = 0.0, 0
    for method, dirs in runs.items():
        for d in dirs:
            path = os.path.join(RESULTS, "run_logs", d)
            with open(os.path.join(path, "eval.csv")) as f:
                rows = list(csv.DictReader(f))
            last = rows[-1] if at_frame is None else next((r for r in rows if int(r["frame"]) == at_frame), None)
            if last is None:
                raise ValueError(f"{path}/eval.csv has no evaluation at frame {at_frame}")
            out.setdefault(method, []).append(float(last["eval_return"]))
            frames = int(last["frame"])
            with open(os.path.join(path, "config.json")) as f:
                cfg = json.load(f)
            if cfg.get("demos"):
                demos = float(cfg["demos"]["mean_return"])
    return Cell(task=task, label=label, repeat=repeat, runs=out, demos_return=demos, frames=frames)


def cells() -> dict[str, list[Cell]]:
    """The tables of the page: setting -> its cells."""
    issue42, reacher = "pixels_cartpole_64px_issue42/", "pixels_reacher_easy_64px_issue42/"
    return {
        "states": [
            from_rewards_csv("rewards_runs_cartpole_lr1e-3.csv", "cartpole_swingup",
                             "cartpole_swingup, 100k frames, repeat 8, SAC 256 lr 1e-3", 8),
            from_rewards_csv("rewards_runs.csv", "cartpole_swingup", "cartpole_swingup, 100k frames, repeat 8, "
                             "SAC 256 lr 3e-4", 8, ("rl", "otil", "otil-scale=30", "otil-reward_norm=auto", "pwil",
                                                    "dac", "sil", "temporal_ot")),
            from_rewards_csv("rewards_runs_states_cpu.csv", "cartpole_swingup", "cartpole_swingup, 100k frames, "
                             "repeat 8, SAC 256 lr 3e-4, one update per agent step (--config states-cpu): (2) on "
                             "the recommended backbone", 8, ("rl", "otil", "otil-scale=30", "temporal_ot",
                                                             "segment_matching", "pwil", "dac", "sil")),
            from_run_logs("cartpole_swingup", "cartpole_swingup, 100k frames, repeat 2, SAC 256, one update per "
                          "agent step (--config states-cpu)", 2,
                          {"rl": [f"sac_states_issue43/sac_cartpole_upd1_3seeds/seed_{s}" for s in range(3)],
                           "otil-scale=30": [f"sac_states_issue43/otil_cartpole_states_cpu_scale30/seed_{s}" for s in range(3)],
                           "otil-reward_norm=per_step,scale=1": [f"sac_states_issue43/otil_cartpole_perstep/seed_{s}" for s in range(3)],
                           "otil": [f"sac_states_issue43/otil_cartpole_upd1_3seeds/seed_{s}" for s in range(3)]},
                          at_frame=100_000),
            from_run_logs("walker_walk", "walker_walk, 100k frames, SAC 256, one update per agent step (--config "
                          "states-cpu; otil-scale=30 on older code: the same command and seeds in (6) evaluated 354 "
                          "at 100k)", 2,
                          {"rl": [f"sac_states_issue43/sac_walker_upd1_s{s}" for s in range(3)],
                           "otil-scale=30": [f"sac_states_issue43/otil_walker_scale30/seed_{s}" for s in range(3)],
                           "otil-reward_norm=running,scale=1": [f"sac_states_issue43/otil_walker_running/seed_{s}"
                                                                for s in range(3)]},
                          at_frame=100_000),
            from_run_logs("walker_walk", "walker_walk, 200k frames, SAC 256, one update per agent step (--config "
                          "states-cpu); otil-scale=180 is 30 |A|, resumed at 60k", 2,
                          {"rl": [f"sac_states_issue43/sac_walker_upd1_s{s}" for s in range(3)],
                           "otil-scale=30": [f"sac_states_issue43/otil_walker_scale30_200k/seed_{s}" for s in range(3)],
                           "otil-scale=180": [f"sac_states_issue43/otil_walker_scale180/seed_{s}" for s in range(3)]},
                          at_frame=200_000),
            from_run_logs("walker_walk", "walker_walk, 300k frames, SAC 256, one update per agent step (--config "
                          "states-cpu): the runs of (6) resumed to 300k; the true reward on this backbone stopped at "
                          "200k (its score in (6))", 2,
                          {"otil-scale=30": [f"sac_states_issue43/otil_walker_scale30_200k/seed_{s}" for s in range(3)],
                           "otil-scale=180": [f"sac_states_issue43/otil_walker_scale180/seed_{s}" for s in range(3)]},
                          at_frame=300_000),
            from_rewards_csv("rewards_runs_walker.csv", "walker_walk", "walker_walk, 300k frames, SAC 256", 2,
                             ("rl", "otil", "otil-scale=30", "otil-reward_norm=auto", "segment_matching",
                              "temporal_ot", "pwil", "dac", "sil", "min_distance")),
            from_rewards_csv("rewards_runs.csv", "cheetah_run", "cheetah_run, 500k frames, SAC 256", 2,
                             ("rl", "otil", "otil-scale=30", "otil-reward_norm=auto", "segment_matching",
                              "temporal_ot", "dac", "pwil", "sil")),
            from_rewards_csv("rewards_runs_finger.csv", "finger_spin", "finger_spin, 300k frames, SAC 256", 2),
        ],
        "pixels": [
            from_run_logs("cartpole_swingup", "cartpole_swingup, 64 px, 100k frames, repeat 8, --config pixels-cpu", 8,
                          {"rl": [issue42 + f"cartpole_drq_preset_pen1e-3_s{s}" for s in range(3)],
                           "rl in float32 (--agent precision=float32)": [issue42 + "cartpole_drq_preset_pen1e-3_fp32_s0"],
                           "otil --preprocessor tcn_encoder": [issue42 + f"cartpole_otil_tcn_pen1e-3_s{s}" for s in range(3)],
                           "otil, ATC's temporal contrast (--embedding contrast)": [issue42 + "cartpole_otil_atc_s0"]}),
            from_run_logs("reacher_easy", "reacher_easy, 64 px, 100k frames, repeat 4, --config pixels-cpu (5 evaluation "
                          "episodes, each near 0 or 900: imitation seed 0's evaluations were 0-10 from 10k to 90k frames "
                          "and 381 at 100k, its training episodes of the last 20k frames average 53; seeds 1 and 2 were "
                          "at 0-25 from 30k frames to 100k and end at 0)", 4,
                          {"rl": [reacher + f"reacher_drq_s{s}" for s in range(3)],
                           "otil --preprocessor tcn_encoder": [reacher + f"reacher_otil_tcn_s{s}" for s in range(3)]}),
        ],
        "atari": [
            from_run_logs("Freeway", "Freeway, 500k frames (DQN: 450k; 3 evaluation episodes of the greedy policy: "
                          "motion_encoder's seed 4 evaluated 21.7 at 450k frames and 0.7 at 500k, while its training "
                          "episodes of the last 100k frames average 18.0, the 4 seeds' 17.6-21.1)", 4,
                          {"rl": ["atari_freeway/dqn_450k"], "otil": ["atari_freeway/otil_500k"],
                           "otil --preprocessor tcn_encoder": ["atari_freeway/otil_tcn_500k"],
                           "otil --preprocessor motion_encoder": ["atari_freeway/otil_motionconv_500k",
                                                                  "atari_freeway/otil_motionconv_500k_s1",
                                                                  "atari_freeway/otil_motionconv_500k_s2",
                                                                  "atari_freeway/otil_motion_warm_500k_s4"],
                           "otil --preprocessor motion_encoder, its first version (an MLP, 01092a1)":
                               ["atari_freeway/otil_motion_500k"]}),
        ],
    }


def table(setting: str, group: list[Cell]) -> str:
    """The markdown table of one setting, and under it what each row group ran and normalised with."""
    lines = ["| run | method | seeds | return | score | true reward | published |",
             "|---|---|---:|---:|---:|---:|---:|"]
    notes: list[str] = []
    sources: list[str] = []
    for n, cell in enumerate(group, 1):
        rl = cell.runs.get("rl")
        base = f"{score(mean(rl), cell):.2f} ({len(rl)})" if rl else "-"
        pub = published(setting, cell.task, cell.frames)
        if pub and f"{cell.task}: {pub[1]}" not in sources:
            sources.append(f"{cell.task}: {pub[1]}")
        pub_s = f"{score(pub[0], cell):.2f} ({pub[0]:.0f})" if pub else "-"
        methods = sorted((m for m in cell.runs if m != "rl"), key=lambda m: -mean(cell.runs[m]))
        for m in methods:
            rets = cell.runs[m]
            lines.append(f"| {cell.task} ({n}) | {m} | {len(rets)} | {mean(rets):.1f} | **{score(mean(rets), cell):.2f}** "
                         f"| {base} | {pub_s} |")
        notes.append(f"- ({n}) {cell.label}; R_random {random_return(cell.task, cell.repeat):.1f}, "
                     f"R_demos {cell.demos_return:.1f}.")
    lines += ["", *notes, "",
              "True reward: its score on the same backbone and budget (its seeds in brackets); published: the score of "
              "the published return (in brackets) at the same frames."]
    if sources:
        lines += ["", "Published figures: " + "; ".join(sources) + "."]
    return "\n".join(lines)


def readme_table(groups: dict[str, list[Cell]]) -> str:
    """The README's short table: OTIL's score on five settings beside the true reward's and the published."""
    lines = ["| setting (frames) | OTIL | true reward, same backbone | published at these frames |",
             "|---|---:|---:|---:|"]
    for setting, i, method in README_ROWS:
        cell = groups[setting][i]
        if not method.startswith("otil") or method not in cell.runs:
            raise ValueError(f"README row {setting}/{cell.task}: {method!r} is not one of its OTIL runs "
                             f"({', '.join(m for m in cell.runs if m.startswith('otil'))})")
        rets, rl = cell.runs[method], cell.runs["rl"]
        pub = published(setting, cell.task, cell.frames)
        seeds = f", {len(rets)} seed{'s' if len(rets) > 1 else ''}"
        lines.append(f"| {cell.task}, {setting} ({cell.frames // 1000}k{seeds}) | {score(mean(rets), cell):.2f} "
                     f"| {score(mean(rl), cell):.2f} | {f'{score(pub[0], cell):.2f}' if pub else '-'} |")
    return "\n".join(lines)


def render(page: str, groups: dict[str, list[Cell]]) -> str:
    """``page`` with each ``<!-- results:NAME -->`` block replaced by NAME's table."""
    for name, group in groups.items():
        start, end = f"<!-- results:{name} -->", f"<!-- /results:{name} -->"
        if start not in page or end not in page:
            raise ValueError(f"{PAGE} has no {start} ... {end} block")
        head, rest = page.split(start, 1)
        _old, tail = rest.split(end, 1)
        page = f"{head}{start}\n{table(name, group)}\n{end}{tail}"
    return page


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true", help="exit 1 if docs/results.md differs from its data")
    args = p.parse_args(argv)
    groups = cells()
    stale = []
    for path in (PAGE, README):
        with open(path) as f:
            old = f.read()
        new = render(old, groups) if path == PAGE else render_readme(old, groups)
        if new == old:
            continue
        stale.append(os.path.relpath(path, ROOT))
        if not args.check:
            with open(path, "w") as f:
                f.write(new)
    if args.check and stale:
        print(f"{', '.join(stale)} differs from its CSVs: run python -m otil.experiments.results_page", file=sys.stderr)
        return 1
    return 0


def render_readme(text: str, groups: dict[str, list[Cell]]) -> str:
    """The README with its results block regenerated."""
    start, end = "<!-- results:readme -->", "<!-- /results:readme -->"
    if start not in text or end not in text:
        raise ValueError(f"{README} has no {start} ... {end} block")
    head, rest = text.split(start, 1)
    return f"{head}{start}\n{readme_table(groups)}\n{end}{rest.split(end, 1)[1]}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
