"""The quickstart (the README's main job) in a reduced-frames mode."""

import json

from otil.cli import main


def test_quickstart_reduced_runs_and_reports(tmp_path, capsys):
    out = tmp_path / "qs"
    rc = main(["quickstart", "--out", str(out), "--frames", "2000", "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "true return" in text and "expert" in text and "normalised" in text and "learning curve" in text
    assert (out / "learning_curve.png").stat().st_size > 10_000
    cfg = json.load(open(out / "config.json"))
    assert cfg["method"] == "otil" and cfg["agent_config"]["hidden_dim"] == 256
    summary = json.load(open(out / "summary.json"))
    assert summary["frames"] == 2000 and summary["expert_return"] > 800


def test_running_the_quickstart_again_shows_the_finished_run_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), "--frames", "1000", "--no-progress"]) == 0
    first = json.load(open(out / "summary.json"))
    agent = (out / "agent.pt").read_bytes()
    assert main(["quickstart", "--out", str(out), "--frames", "1000", "--no-progress"]) == 0  # nothing retrained
    assert json.load(open(out / "summary.json"))["final_eval_return"] == first["final_eval_return"]
    assert (out / "agent.pt").read_bytes() == agent
    assert main(["quickstart", "--out", str(out), "--frames", "1000", "--seed", "1", "--overwrite", "--no-progress"]) == 0
    assert json.load(open(out / "config.json"))["args"]["seed"] == 1
