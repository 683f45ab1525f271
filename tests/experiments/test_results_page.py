"""docs/results.md's tables are what its committed CSVs and run logs give (otil.experiments.results_page)."""

import os
import shutil

import pytest

from otil.experiments import results_page as rp


def test_the_committed_page_agrees_with_its_data():
    assert rp.main(["--check"]) == 0


def test_a_changed_csv_makes_the_page_disagree(tmp_path, monkeypatch, capsys):
    results = tmp_path / "results"
    shutil.copytree(rp.RESULTS, results, ignore=shutil.ignore_patterns("*.png"))
    page, readme = tmp_path / "results.md", tmp_path / "README.md"
    shutil.copy(rp.PAGE, page)
    shutil.copy(rp.README, readme)
    monkeypatch.setattr(rp, "RESULTS", str(results))
    monkeypatch.setattr(rp, "PAGE", str(page))
    monkeypatch.setattr(rp, "README", str(readme))
    assert rp.main(["--check"]) == 0
    path = results / "rewards_runs_walker.csv"
    text = path.read_text().replace("walker_walk,otil,0,300000,959.0", "walker_walk,otil,0,300000,159.0")
    path.write_text(text)
    assert rp.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert "differs from its CSVs" in err and "results.md" in err and "README.md" in err  # both show walker's otil
    assert rp.main([]) == 0 and rp.main(["--check"]) == 0  # regenerated
    assert "| 691.3 |" in page.read_text()  # the walker otil mean over (159, 952, 963)
    assert "walker_walk, states (300k, 3 seeds) | 0.70 |" in readme.read_text()


def test_the_readme_shows_otil_runs_only(monkeypatch):
    """Its column is OTIL's: a true-reward variant (the float32 DrQ-v2 run) once stood in the pixel row."""
    groups = rp.cells()
    pixel = next(line for line in rp.readme_table(groups).splitlines() if ", pixels (" in line)
    cell = groups["pixels"][0]
    tcn = cell.runs["otil --preprocessor tcn_encoder"]
    assert pixel.split("|")[2].strip() == f"{rp.score(sum(tcn) / len(tcn), cell):.2f}"
    monkeypatch.setattr(rp, "README_ROWS", (("pixels", 0, "rl in float32 (--agent precision=float32)"),))
    with pytest.raises(ValueError, match="not one of its OTIL runs"):
        rp.readme_table(groups)


def test_a_score_is_zero_at_random_play_and_one_at_the_demos():
    cell = rp.Cell(task="walker_walk", label="x", repeat=2, runs={}, demos_return=970.6)
    lo = rp.random_return("walker_walk", 2)
    assert rp.score(lo, cell) == 0.0 and rp.score(970.6, cell) == pytest.approx(1.0)
    assert rp.score(505.3, cell) == pytest.approx((505.3 - lo) / (970.6 - lo))
    assert os.path.exists(os.path.join(rp.RESULTS, "published.csv"))
    assert rp.published("states", "walker_walk", 300_000)[0] == pytest.approx((708 + 923) / 2, abs=0.5)
