"""The quickstart (the README's main job) in a reduced-frames mode."""

import json

import os

from otil.cli import main
from otil.data.shipped import SHIPPED_DEMOS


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


def test_quickstart_continues_only_a_quickstart_run(tmp_path, capsys):
    """On another command's interrupted run it once resumed that run with the quickstart's budget (30000 ->
    100000 frames); now it refuses and says how to continue it."""
    import json

    from otil.train import checkpoint as ckpt
    from otil.train.imitate import imitate

    run = str(tmp_path / "mine")
    imitate(env_id="dmc:cartpole_swingup", demos=SHIPPED_DEMOS, out=run, method="pwil", frames=1000,
            eval_every=1000, eval_episodes=1, checkpoint_every=1000, progress=False,
            agent_overrides={"hidden_dim": 32, "seed_frames": 500})
    assert os.path.exists(os.path.join(run, ckpt.CHECKPOINT))
    before = json.load(open(os.path.join(run, "config.json")))
    assert main(["quickstart", "--out", run, "--no-progress"]) == 2
    assert "not a quickstart run" in capsys.readouterr().err
    assert json.load(open(os.path.join(run, "config.json"))) == before
