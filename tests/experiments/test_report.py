"""Robust aggregates across tasks: IQM and its stratified bootstrap interval, against direct computations."""

import itertools
import os

import numpy as np
import pytest
from scipy import stats

from otil.experiments.report import Run, aggregate, frames_to, iqm, stratified_bootstrap_ci


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    x = np.random.default_rng(0).normal(size=(7, 3))
    assert iqm(x) == pytest.approx(stats.trim_mean(x.ravel(), 0.25))
    assert iqm(np.array([0.0, 0.0, 0.0, 100.0])) == pytest.approx(0.0)  # an outlier run does not move it


def test_stratified_bootstrap_matches_the_exact_bootstrap_distribution():
    # 2 tasks x 3 runs: all 27 x 27 resamples are equally likely; their IQMs are the exact bootstrap law
    per_task = [np.array([0.1, 0.5, 0.9]), np.array([0.3, 0.35, 1.0])]
    exact = np.array([iqm(np.concatenate([per_task[0][list(i)], per_task[1][list(j)]]))
                      for i in itertools.product(range(3), repeat=3) for j in itertools.product(range(3), repeat=3)])
    lo, hi = stratified_bootstrap_ci(per_task, reps=100_000, level=0.9)

    def cdf(v):
        return (exact <= v + 1e-12).mean()

    # the interval's ends are the exact law's 5% and 95% quantiles (up to Monte Carlo error)
    assert cdf(lo) >= 0.05 - 0.01 and (exact < lo - 1e-12).mean() <= 0.05 + 0.01
    assert cdf(hi) >= 0.95 - 0.01 and (exact < hi - 1e-12).mean() <= 0.95 + 0.01


def test_bootstrap_resamples_within_each_task_only():
    # one run per task: every stratified resample is the data itself, so the interval is a point;
    # pooling the tasks before resampling would give a wide interval instead
    assert stratified_bootstrap_ci([np.array([0.0]), np.array([1.0])], reps=2000) == (0.5, 0.5)
    lo, hi = stratified_bootstrap_ci([np.array([0.0, 1.0])], reps=2000)
    assert lo < 0.5 < hi


def _run(task, method, seed, final, expert=100.0):
    """A run whose random policy scores 0 (no random return recorded: the score is final / expert)."""
    return Run(path="", env_id=task, method=method, seed=seed, frames=np.array([0, 10]),
               returns=np.array([0.0, final]), expert_return=expert)


def test_aggregate_pools_tasks_by_method():
    runs = [_run(t, m, s, f) for t, fs in (("a", (90, 100, 80)), ("b", (50, 60, 70)))
            for m in ("x",) for s, f in enumerate(fs)]
    runs += [_run("a", "y", 0, 10), _run("b", "y", 0, 20, expert=None)]  # no expert: left out of the aggregate
    rows = {r["method"]: r for r in aggregate(runs, reps=500)}
    assert rows["x"]["tasks"] == 2 and rows["x"]["runs"] == 6
    assert rows["x"]["iqm"] == pytest.approx(stats.trim_mean([0.9, 1.0, 0.8, 0.5, 0.6, 0.7], 0.25))
    lo, hi = rows["x"]["iqm_ci"]
    assert lo <= rows["x"]["iqm"] <= hi
    assert rows["y"]["runs"] == 1 and rows["y"]["iqm"] == pytest.approx(0.1)


def _run_dir(path, seed, returns, summary):
    """A run directory as otil train leaves it: config.json, eval.csv, and summary.json once it has ended."""
    import json

    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"method": "otil", "args": {"env_id": "dmc:t", "seed": seed},
                                                  "demos": {"mean_return": 100.0}}))
    (path / "eval.csv").write_text("frame,eval_return\n" + "".join(f"{10 * (i + 1)},{r}\n" for i, r in enumerate(returns)))
    if summary is not None:
        (path / "summary.json").write_text(json.dumps(summary))


def test_report_leaves_out_runs_that_have_not_finished(tmp_path):
    from otil.experiments.report import report

    _run_dir(tmp_path / "runs" / "s0", 0, [50, 90], {"interrupted": False})
    _run_dir(tmp_path / "runs" / "s1", 1, [50, 70], {"interrupted": False})
    _run_dir(tmp_path / "runs" / "s2", 2, [5], {"interrupted": True})  # stopped after one evaluation
    _run_dir(tmp_path / "runs" / "s3", 3, [1], None)  # still running: no summary yet
    res = report([str(tmp_path / "runs")], str(tmp_path / "rep"))
    (row,) = res["rows"]
    assert row["seeds"] == 2 and row["final_return"] == pytest.approx(80.0) and row["unfinished"] == 0
    assert row["frames_to_90"] == [20, None] and row["median_frames_to_90"] is None
    assert sorted(os.path.basename(p) for p in res["left_out"]) == ["s2", "s3"]
    assert "left out" in (tmp_path / "rep" / "summary.md").read_text()
    res = report([str(tmp_path / "runs")], str(tmp_path / "rep2"), partial=True)
    (row,) = res["rows"]
    assert row["seeds"] == 4 and row["unfinished"] == 2 and res["left_out"] == []
    assert "4 (2 unfinished)" in res["table"]


def test_report_of_only_unfinished_runs_says_to_pass_partial(tmp_path):
    from otil.experiments.report import report

    _run_dir(tmp_path / "runs" / "s0", 0, [5], {"interrupted": True})
    with pytest.raises(FileNotFoundError, match="--partial"):
        report([str(tmp_path / "runs")], str(tmp_path / "rep"))


def test_report_of_one_seed_gives_no_interval(tmp_path):
    from otil.experiments.report import report

    _run_dir(tmp_path / "runs" / "s0", 0, [50, 90], {"interrupted": False})
    res = report([str(tmp_path / "runs")], str(tmp_path / "rep"))
    assert "90.0 (1 seed, no CI)" in res["table"] and "0.90 (1 seed, no CI)" in res["table"]
    assert "[" not in res["table"].splitlines()[-1]
    _run_dir(tmp_path / "runs" / "s1", 1, [50, 70], {"interrupted": False})
    res = report([str(tmp_path / "runs")], str(tmp_path / "rep"))
    # two seeds: the bootstrap means are 70, 80 or 90 (1/4, 1/2, 1/4): the 90% interval is [70, 90]
    assert "80.0 [70.0, 90.0]" in res["table"]


def test_intervals_stay_inside_the_seeds_range_unlike_student_t():
    from otil.experiments.report import mean_ci

    finals = np.array([[990.0], [995.0], [620.0]])  # three seeds near a task's ceiling of 1000
    m, lo, hi = mean_ci(finals)
    t_half = stats.t.ppf(0.95, 2) * finals.std(0, ddof=1) / np.sqrt(3)
    assert m + t_half > 1000  # what the old band drew: above the feasible range
    assert 620 <= lo < m < hi <= 995


def test_normalised_scores_use_the_random_return():
    from otil.train.scores import normalized_score

    # Pendulum-like: expert -150, random -1200; an agent at -800 is 38% of the way, not 141%
    assert normalized_score(-800.0, -150.0, -1200.0) == pytest.approx(400 / 1050)
    assert normalized_score(-800.0, -150.0, None) is None  # old ratio undefined for a negative expert
    assert normalized_score(50.0, 10.0, 10.0) is None  # expert no better than random: no score
    run = Run(path="", env_id="gym:P", method="otil", seed=0, frames=np.array([0, 10, 20]),
              returns=np.array([-1200.0, -300.0, -200.0]), expert_return=-150.0, random_return=-1200.0)
    assert frames_to(run) == 20  # (-200 + 1200) / 1050 = 0.95


def _override_run(path, seed, *, reward=None, agent=None, backbone=None, final=90.0):
    import json

    path.mkdir(parents=True)
    args = {"env_id": "dmc:t", "seed": seed, "reward_overrides": reward or {}, "agent_overrides": agent or {},
            "backbone": backbone}
    (path / "config.json").write_text(json.dumps({"method": "otil", "args": args, "demos": {"mean_return": 100.0}}))
    (path / "eval.csv").write_text(f"frame,eval_return\n10,50\n20,{final}\n")
    (path / "summary.json").write_text(json.dumps({"interrupted": False}))


def test_runs_of_one_method_with_different_overrides_are_not_averaged_together(tmp_path):
    from otil.experiments.report import find_runs, report

    shared = {"hidden_dim": 256, "lr": 3e-4}  # every run has these: they stay out of the labels
    _override_run(tmp_path / "a" / "s0", 0, agent=shared, final=90.0)
    _override_run(tmp_path / "a" / "s1", 1, agent=shared, final=70.0)
    _override_run(tmp_path / "b" / "s0", 0, agent=shared, reward={"cost": "euclidean", "eps": 0.1}, final=40.0)
    _override_run(tmp_path / "c" / "s0", 0, agent={**shared, "update_every": 1}, reward={"update_every": 10})
    _override_run(tmp_path / "d" / "s0", 0, agent={**shared, "lr": 1e-4}, backbone="ddpg")
    labels = sorted(r.method for r in find_runs([str(tmp_path)]))
    assert labels == ["otil", "otil", "otil [ddpg]",  # one ddpg run: nothing to tell apart within its group
                      "otil agent.update_every=1,update_every=10", "otil cost=euclidean,eps=0.1"]
    rows = {r["method"]: r for r in report([str(tmp_path)], str(tmp_path / "rep"))["rows"]}
    assert rows["otil"]["seeds"] == 2 and rows["otil"]["final_return"] == pytest.approx(80.0)
    assert rows["otil cost=euclidean,eps=0.1"]["final_return"] == pytest.approx(40.0)
    _override_run(tmp_path / "e" / "s0", 0, agent={**shared, "lr": 1e-4}, backbone="ddpg")
    _override_run(tmp_path / "f" / "s0", 0, agent=shared, backbone="ddpg")
    assert sorted(r.method for r in find_runs([str(tmp_path / d) for d in "def"])) == [
        "otil [ddpg] lr=0.0001", "otil [ddpg] lr=0.0001", "otil [ddpg] lr=0.0003"]


def test_median_frames_to_90_counts_a_seed_that_never_got_there_as_later_than_any():
    from otil.experiments.report import median_hit

    assert median_hit([80_000, None, 100_000]) == 100_000  # 2 of 3 got there: the median is defined
    assert median_hit([65_000, 85_000, 65_000]) == 65_000
    assert median_hit([80_000, None, None]) is None  # 1 of 3: the median seed never got there
    assert median_hit([10, None]) is None and median_hit([]) is None


def test_a_report_of_runs_lists_the_commands_that_made_them(tmp_path):
    from otil.cli import main
    from otil.experiments.report import report

    for s in (0, 1):
        assert main(["rl", "--env", "dmc:cartpole_swingup", "--frames", "1000", "--hidden-dim", "32",
                     "--eval-every", "500", "--eval-episodes", "1", "--seed", str(s), "--out",
                     str(tmp_path / "runs" / f"s{s}"), "--no-progress"]) == 0
    res = report([str(tmp_path / "runs")], str(tmp_path / "rep"))
    assert len(res["commands"]) == 2 and all(c.startswith("otil rl --env dmc:cartpole_swingup") for c in res["commands"])
    assert res["commands"][1] in (tmp_path / "rep" / "summary.md").read_text()
