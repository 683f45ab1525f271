"""Command-line errors a user meets are one line naming what to do, exit 2 (Ctrl-C: 130), never a traceback."""

import sys

import numpy as np
import pytest

from otil.cli import main
from otil.data import load_demos, save_demos
from otil.data.demos import DemoError
from otil.data.shipped import SHIPPED_DEMOS

ENV = "dmc:cartpole_swingup"


@pytest.mark.parametrize("flags, message", [
    (["--scale", "inf"], "scale must be in"), (["--scale", "1e40"], "scale must be in"),
    (["--eps", "1e-12"], "eps must be in"), (["--batch-size", "0"], "batch_size (--batch-size) must be"),
    (["--hidden-dim", "0"], "hidden_dim (--hidden-dim) must be"), (["--lr", "-1"], "lr (--lr) must be"),
    (["--device", "cuda:7"], "--device cuda:7"), (["--device", "meta"], "otil runs on cpu, cuda"),
])
def test_bad_values_stop_before_training_with_the_valid_range(tmp_path, capsys, flags, message):
    out = tmp_path / "run"
    rc = main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--out", str(out), "--frames", "1000", *flags])
    assert rc == 2 and message in capsys.readouterr().err
    assert not (out / "config.json").exists()


def test_quickstart_frames_zero_is_refused(tmp_path, capsys):
    assert main(["quickstart", "--out", str(tmp_path / "q"), "--frames", "0", "--no-progress"]) == 2
    assert "--frames must be at least 1000" in capsys.readouterr().err


def test_a_missing_optional_dependency_names_the_extra(tmp_path, capsys, monkeypatch):
    for mod in ("dm_control", "dm_control.suite"):
        monkeypatch.setitem(sys.modules, mod, None)  # import raises ModuleNotFoundError
    assert main(["rl", "--env", ENV, "--out", str(tmp_path / "r"), "--frames", "1000", "--no-progress"]) == 2
    assert "dm_control is not installed; pip install 'otil[dmc]'" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["figure", "3", "--out", str(tmp_path / "f.png")]) == 2
    assert "pip install 'otil[plot]'" in capsys.readouterr().err


def test_ctrl_c_during_start_up_is_one_line(tmp_path, capsys, monkeypatch):
    import otil.train.run as run

    def interrupted(**kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "build", interrupted)
    assert main(["rl", "--env", ENV, "--out", str(tmp_path / "r"), "--no-progress"]) == 130
    assert capsys.readouterr().err.strip() == "otil rl: interrupted"


def test_a_read_only_run_directory_is_one_line(tmp_path, capsys):
    import os

    if os.geteuid() == 0:  # root writes anywhere: make the run directory a file instead
        (tmp_path / "r").write_text("")
    else:
        (tmp_path / "r").mkdir(mode=0o500)
    assert main(["rl", "--env", ENV, "--out", str(tmp_path / "r"), "--frames", "1000", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("otil rl: error:") and "Traceback" not in err


def _write(path, meta_patch=None, drop=()):
    d = load_demos(SHIPPED_DEMOS)
    save_demos(path, env_id=ENV, states=d.observations[:2], actions=d.actions[:2], rewards=d.rewards[:2])
    if meta_patch is None and not drop:
        return
    import json

    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files if k not in drop}
    meta = json.loads(str(arrays["meta"]))
    arrays["meta"] = np.array(meta_patch(meta) if callable(meta_patch) else json.dumps(meta))
    np.savez(path, **arrays)


@pytest.mark.parametrize("make, message", [
    (lambda p: open(p, "wb").close(), "not a demonstration set"),
    (lambda p: np.save(open(p, "wb"), np.zeros(3)), "a single array"),
    (lambda p: _write(p, lambda m: "[1, 2]"), "meta must be a JSON object"),
    (lambda p: _write(p, lambda m: "{not json"), "not JSON"),
    (lambda p: _write(p, lambda m: __import__("json").dumps({k: v for k, v in m.items() if k != "num_demos"})),
     "wrong type for num_demos"),
    (lambda p: _write(p, lambda m: __import__("json").dumps({**m, "num_demos": 0})), "num_demos=0"),
    (lambda p: _write(p, lambda m: __import__("json").dumps({**m, "kinds": ["sound"]})), "meta kinds"),
    (lambda p: _write(p, drop=("states_1",)), "demo 1 is missing states_1"),
])
def test_malformed_demo_files_are_demo_errors(tmp_path, make, message):
    path = str(tmp_path / "d.npz")
    make(path)
    with pytest.raises(DemoError, match=message):
        load_demos(path)


@pytest.mark.parametrize("command, flags, message", [
    ("rl", ["--matmul-dtype", "bfloat16"], "--matmul-dtype sets the products of a batched group of seeds; add --seeds"),
    ("rl", ["--seeds", "0-2", "--seed", "4"], "give --seed (one run) or --seeds (several in one process), not both"),
    ("rl", ["--seeds", "0,0"], "--seeds lists a seed twice"),
    ("rl", ["--seeds", "0-1", "--obs", "pixels"], "drqv2 runs one seed per process"),
    ("rl", ["--wandb-project", "p"], "--wandb-project / --wandb-group / --wandb-name set up W&B logging; add --wandb"),
])
def test_bad_seed_groups_are_one_line(tmp_path, capsys, command, flags, message):
    demos = ["--demos", SHIPPED_DEMOS] if command == "train" else []
    out = tmp_path / "g"
    assert main([command, "--env", ENV, *demos, "--out", str(out), "--frames", "1000", "--no-progress", *flags]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "seed_0" / "config.json").exists()


def test_a_group_resumes_only_with_the_flags_a_resume_takes(tmp_path, capsys):
    assert main(["rl", "--resume", str(tmp_path), "--seeds", "0-2"]) == 2
    assert "--seeds cannot change a run being resumed" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["train", "--env", ENV], "--out required"),
    (["train", "--out", "X"], "--env required"),
    (["rl", "--env", ENV], "--out required"),
    (["rl"], "--env, --out required"),
    (["sweep"], "--out SWEEP_DIR is required"),
])
def test_a_missing_flag_is_a_usage_error_exit_2_as_argparse_gives(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main([a if a != "X" else str(tmp_path / "x") for a in argv])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "usage: otil" in err and f"error: {message}" in err


@pytest.mark.parametrize("argv, message", [
    (["--env", "dmc:cartpol_swingup"], "unknown DMC task 'cartpol_swingup' (did you mean 'cartpole_swingup'"),
    (["--env", ENV, "--method", "otl"], "unknown method 'otl' (did you mean 'otil'"),
    (["--env", "gym:Pendulm-v1"], "(did you mean 'Pendulum-v1'"),
    (["--env", "atari:Pongg"], "(did you mean 'Pong'"),
])
def test_a_typo_in_an_env_id_or_method_names_the_closest_valid_name(tmp_path, capsys, argv, message):
    rc = main(["train", *argv, "--demos", SHIPPED_DEMOS, "--out", str(tmp_path / "r"), "--frames", "1000"])
    assert rc == 2 and message in capsys.readouterr().err


def test_train_without_demos_takes_the_shipped_set_of_its_task_or_says_how_to_make_one(tmp_path, capsys):
    out = tmp_path / "r"
    rc = main(["train", "--env", ENV, "--out", str(out), "--frames", "500", "--seed-frames", "250", "--eval-every",
               "500", "--eval-episodes", "1", "--hidden-dim", "16", "--no-progress"])
    assert rc == 0 and "cartpole_swingup" in capsys.readouterr().err
    import json

    from otil.data.demos import file_sha256

    assert json.loads((out / "config.json").read_text())["demos"]["sha256"] == file_sha256(SHIPPED_DEMOS)
    rc = main(["train", "--env", "dmc:hopper_stand", "--out", str(tmp_path / "h"), "--frames", "500"])
    err = capsys.readouterr().err
    assert rc == 2 and "no demonstrations for dmc:hopper_stand" in err and "otil expert --env dmc:hopper_stand" in err
