"""The quickstart (the README's main job) in a reduced-frames mode."""

import json

from otil.cli import main


def test_quickstart_reduced_runs_and_reports(tmp_path, capsys):
    out = tmp_path / "qs"
    rc = main(["quickstart", "--out", str(out), "--frames", "2000", "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "true return" in text and "expert" in text and "% of expert" in text and "learning curve" in text
    assert (out / "learning_curve.png").stat().st_size > 10_000
    cfg = json.load(open(out / "config.json"))
    assert cfg["method"] == "otil" and cfg["agent_config"]["hidden_dim"] == 256
    summary = json.load(open(out / "summary.json"))
    assert summary["frames"] == 2000 and summary["expert_return"] > 800
