"""``otil expert``: the flags of ``otil rl``, seeds trained further on a larger budget, demos in the same call,
the expert's backbone in best.json and in the demo meta, and no demo set replaced unless asked."""

import json

from otil.cli import main
from otil.data import load_demos

FLAGS = ["--env", "dmc:cartpole_swingup", "--seeds", "0", "--hidden-dim", "16", "--seed-frames", "500",
         "--batch-size", "32", "--backbone", "ddpg", "--eval-every", "1000", "--eval-episodes", "1",
         "--checkpoint-every", "1000", "--no-progress"]


def test_expert_takes_rl_flags_trains_further_and_writes_demos_in_one_go(tmp_path, capsys):
    out, demos = tmp_path / "ex", tmp_path / "d.npz"
    assert main(["expert", *FLAGS, "--frames", "1000", "--out", str(out), "--demos", "2", "--demos-out", str(demos)]) == 0
    best = json.loads((out / "best.json").read_text())
    assert best["backbone"] == "ddpg" and best["frames"] == 1000 and best["demos"]["num_demos"] == 2
    cfg = json.loads((out / "seed_0" / "config.json").read_text())
    assert cfg["agent"] == "ddpg" and cfg["args"]["eval_episodes"] == 1 and cfg["args"]["checkpoint_every"] == 1000
    ds = load_demos(str(demos), obs="states")
    made = ds.meta["made_by"]
    assert len(ds) == 2 and made["expert_backbone"] == "ddpg" and made["expert_frames"] == 1000
    assert made["expert_seed"] == 0 and made["expert_eval_return"] == best["best_return"]
    assert "wrote 2 demos" in capsys.readouterr().out

    # the same directory with a larger budget: the finished seed trains further from its final checkpoint
    assert main(["expert", *FLAGS, "--frames", "2000", "--out", str(out)]) == 0
    rows = (out / "seed_0" / "eval.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "1000", "2000"]
    assert json.loads((out / "best.json").read_text())["frames"] == 2000

    # a demo set is a user's file: not replaced unless asked
    assert main(["expert", *FLAGS, "--frames", "2000", "--out", str(out), "--demos", "1", "--demos-out", str(demos)]) == 2
    assert "already exists; pass --overwrite-demos to replace it, or give another --demos-out" in capsys.readouterr().err
    assert len(load_demos(str(demos))) == 2
    assert main(["expert", *FLAGS, "--frames", "2000", "--out", str(out), "--demos", "1", "--demos-out", str(demos),
                 "--overwrite-demos"]) == 0
    assert len(load_demos(str(demos))) == 1


def test_expert_refuses_to_continue_a_seed_with_other_settings(tmp_path, capsys):
    out = tmp_path / "ex"
    assert main(["expert", *FLAGS, "--frames", "1000", "--out", str(out)]) == 0
    other = [f if f != "16" else "32" for f in FLAGS]
    assert main(["expert", *other, "--frames", "2000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "hidden_dim: 16 there, 32 now" in err and "another --out" in err
    assert json.loads((out / "seed_0" / "summary.json").read_text())["frames"] == 1000  # untouched


def test_demos_refuses_to_replace_a_demo_set(tmp_path, capsys):
    target = tmp_path / "d.npz"
    target.write_bytes(b"a user's file")
    # refused before the expert is even loaded: the expert directory does not exist
    assert main(["demos", "--expert", str(tmp_path / "none"), "--out", str(target), "--no-progress"]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert target.read_bytes() == b"a user's file"
    assert main(["demos", "--expert", str(tmp_path / "none"), "--out", str(target), "--num", "0"]) == 2
    assert "at least 1" in capsys.readouterr().err
