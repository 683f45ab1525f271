"""Figure 3 against POT's free-support barycenter, and Prop. 3 on it."""

import numpy as np
import ot as pot
import pytest

from otil.cli import main
from otil.experiments.figures import barycenter, linear_trajectories


def _sum_w2(x, demos):
    w = np.ones(len(x)) / len(x)
    return sum(pot.emd2(w, w, pot.dist(x, y)) for y in demos)


def test_barycenter_matches_pot_free_support_barycenter():
    demos = linear_trajectories(20)
    ours = barycenter(demos)
    init = np.random.default_rng(0).normal(scale=0.1, size=(20, 2))
    ref = pot.lp.free_support_barycenter(demos, [np.ones(20) / 20] * 4, init, numItermax=100)
    assert _sum_w2(ours, demos) == pytest.approx(_sum_w2(ref, demos), rel=1e-6)
    # it is a better barycenter than any demo, or the origin
    assert _sum_w2(ours, demos) < min(_sum_w2(d, demos) for d in demos)
    assert _sum_w2(ours, demos) < _sum_w2(np.zeros((20, 2)), demos)


def test_figure3_command_shows_the_barycenter_beats_every_demo(tmp_path, capsys):
    assert main(["figure", "3", "--out", str(tmp_path / "f3.png")]) == 0
    out = capsys.readouterr().out
    rewards = {line.split()[0] + (" " + line.split()[1] if line.split()[0] == "demo" else ""): float(line.split()[-1])
               for line in out.splitlines() if line.startswith("  ")}
    assert len(rewards) == 5
    assert all(rewards["barycenter"] > v for k, v in rewards.items() if k != "barycenter")
    assert (tmp_path / "f3.png").stat().st_size > 1000


def test_figure2_needs_a_run_with_rolling_statistics(tmp_path, capsys):
    (tmp_path / "tb").mkdir()
    assert main(["figure", "2", "--run", str(tmp_path)]) == 2
    assert "agent_standardize" in capsys.readouterr().err
