"""Statistics over seeds and tasks: IQM and its stratified bootstrap interval, bootstrap bands, frames to 90%,
against direct computations (scipy, the exact bootstrap law)."""

import itertools

import numpy as np
import pytest
from scipy import stats

from otil.experiments.runs import Run, frames_to
from otil.experiments.stats import aggregate, iqm, mean_ci, median_hit, stratified_bootstrap_ci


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


def test_intervals_stay_inside_the_seeds_range_unlike_student_t():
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


def test_median_frames_to_90_counts_a_seed_that_never_got_there_as_later_than_any():
    assert median_hit([80_000, None, 100_000]) == 100_000  # 2 of 3 got there: the median is defined
    assert median_hit([65_000, 85_000, 65_000]) == 65_000
    assert median_hit([80_000, None, None]) is None  # 1 of 3: the median seed never got there
    assert median_hit([10, None]) is None and median_hit([]) is None
