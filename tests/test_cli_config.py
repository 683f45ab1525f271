"""otil train / rl --config FILE (otil.cli_config): files under flags, and a run's config.json run again."""

import json
import os

import pytest

from otil.cli import main
from otil.data.shipped import SHIPPED_DEMOS

ENV = "dmc:cartpole_swingup"
TINY = ["--frames", "1000", "--eval-every", "500", "--eval-episodes", "1", "--no-progress"]


def cfg(run):
    with open(os.path.join(run, "config.json")) as f:
        return json.load(f)


def evals(run):
    with open(os.path.join(run, "eval.csv")) as f:
        return [line.split(",")[3] for line in f.read().split()[1:]]


def test_a_runs_config_json_runs_it_again_exactly_and_with_another_seed(tmp_path):
    a, b, c = (str(tmp_path / n) for n in "abc")
    assert main(["rl", "--env", ENV, "--hidden-dim", "32", "--seed-frames", "500", "--seed", "3",
                 "--agent", "tau=0.02", "--lr", "3e-4", "--out", a, *TINY]) == 0
    assert main(["rl", "--config", os.path.join(a, "config.json"), "--out", b, "--no-progress"]) == 0
    assert cfg(b)["args"] == cfg(a)["args"] and evals(b) == evals(a)  # the same run: the same returns
    assert main(["rl", "--config", os.path.join(a, "config.json"), "--out", c, "--seed", "4", "--no-progress"]) == 0
    assert cfg(c)["args"] == {**cfg(a)["args"], "seed": 4}
    prov = cfg(b)["provenance"]
    assert prov["argv"] == ["otil", "rl", "--config", os.path.join(a, "config.json"), "--out", b, "--no-progress"]
    assert prov["otil_version"] and prov["torch"] and "python" in prov and cfg(b)["effective"]["action_repeat"] == 2


def test_a_train_config_json_keeps_its_reward_and_agent_overrides(tmp_path):
    a, b, d, e = (str(tmp_path / n) for n in "abde")
    common = ["--env", ENV, "--demos", SHIPPED_DEMOS, "--hidden-dim", "32", "--seed-frames", "500", *TINY]
    assert main(["train", *common, "--cost", "euclidean", "--top-k", "1", "--eps", "0.05", "--agent", "tau=0.02",
                 "--frames", "1000", "--out", a]) == 0
    assert main(["train", "--config", os.path.join(a, "config.json"), "--out", b, "--no-progress"]) == 0
    assert cfg(b)["args"] == cfg(a)["args"]
    assert cfg(b)["args"]["reward_overrides"] == {"cost": "euclidean", "top_k": 1, "eps": 0.05}
    assert cfg(b)["effective"]["solver"] == {"solver": "sinkhorn", "eps": 0.05, "max_iter": 1000, "tol": 1e-3,
                                             "method": "stabilized", "omega": 1.7}
    assert main(["train", *common, "--method", "dac", "--dac", "lr=5e-5", "--frames", "1000", "--out", d]) == 0
    assert main(["train", "--config", os.path.join(d, "config.json"), "--out", e, "--no-progress"]) == 0
    assert cfg(e)["args"]["reward_overrides"] == {"lr": 5e-5} and cfg(e)["args"] == cfg(d)["args"]


@pytest.mark.parametrize("name, text", [
    ("c.yaml", "env: dmc:cartpole_swingup\nhidden-dim: 32\nseed_frames: 1000\nframes: 2000\nagent: {tau: 0.02}\n"),
    ("c.toml", 'env = "dmc:cartpole_swingup"\nhidden-dim = 32\nseed_frames = 1000\nframes = 2000\nagent = ["tau=0.02"]\n'),
    ("c.json", '{"env": "dmc:cartpole_swingup", "hidden_dim": 32, "seed-frames": 1000, "frames": 2000, '
               '"agent": {"tau": 0.02}}'),
])
def test_a_file_of_flags_fills_what_the_command_line_does_not_give(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    out = str(tmp_path / "r")
    assert main(["rl", "--config", str(path), "--frames", "1000", "--eval-episodes", "1", "--out", out,
                 "--no-progress"]) == 0
    args = cfg(out)["args"]
    assert args["frames"] == 1000  # the flag wins over the file
    assert args["hidden_dim"] == 32 and args["seed_frames"] == 1000 and args["agent_overrides"] == {"tau": 0.02}
    assert args["eval_episodes"] == 1 and args["eval_every"] == 10_000  # a flag; the default where neither says


def test_agent_pairs_of_the_command_line_merge_with_the_files_key_by_key(tmp_path):
    # --agent on the command line used to replace the file's whole agent table (a preset's settings were lost)
    path = tmp_path / "c.toml"
    path.write_text('env = "dmc:cartpole_swingup"\nhidden-dim = 32\nseed-frames = 1000\n'
                    '[agent]\ntau = 0.02\nupdate_every = 4\n')
    out = str(tmp_path / "r")
    assert main(["rl", "--config", str(path), "--agent", "update_every=3", "--agent", "nstep=2", "--frames", "1000",
                 "--eval-episodes", "1", "--out", out, "--no-progress"]) == 0
    assert cfg(out)["args"]["agent_overrides"] == {"tau": 0.02, "update_every": 3, "nstep": 2}


@pytest.mark.parametrize("text, message", [
    ("bogus: 1\n", "unknown setting(s) bogus for otil rl; valid:"),
    ("obs: sideways\n", "obs must be one of states, pixels, got 'sideways'"),
    ("env: [unclosed\n", "is not valid YAML"),
    ("- a\n- b\n", "must hold a mapping of settings, not list"),
    ("agent: 3\n", "agent takes a mapping (KEY: VALUE) or a list of 'KEY=VALUE'"),
])
def test_bad_config_files_are_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    assert main(["rl", "--env", ENV, "--config", str(path), "--out", str(tmp_path / "r")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r" / "config.json").exists()


def test_config_is_refused_with_resume_and_across_commands(tmp_path, capsys):
    run = str(tmp_path / "a")
    assert main(["rl", "--env", ENV, "--hidden-dim", "32", "--out", run, *TINY[:2], "--no-progress"]) == 0
    assert main(["train", "--config", os.path.join(run, "config.json"), "--out", str(tmp_path / "b")]) == 2
    assert "that config.json is of 'otil rl', not 'otil train'" in capsys.readouterr().err
    assert main(["rl", "--resume", run, "--config", os.path.join(run, "config.json")]) == 2
    assert "--config starts a run; --resume continues one" in capsys.readouterr().err


def test_a_pixel_runs_frame_size_and_action_repeat_come_back_as_flags():
    """--frame-size is stored as env_kwargs['size'] (and the action repeat beside it): a config.json of a
    CPU-sized pixel run replays both, for otil rl and otil train (configs as otil 0.1 writes them)."""
    from otil.cli_config import run_config_flags

    rl_args = {"env_id": ENV, "obs": "pixels", "frames": 100000, "seed": 0, "hidden_dim": 256,
               "env_kwargs": {"action_repeat": 8, "size": 64}, "agent_overrides": {"encoder_channels": 16}}
    flags = run_config_flags({"command": "rl", "args": rl_args}, "rl", {})
    assert (flags["frame_size"], flags["action_repeat"], flags["obs"]) == (64, 8, "pixels")
    assert flags["agent"] == ["encoder_channels=16"]
    train_args = {"env_id": ENV, "demos": "d.npz", "method": "otil", "obs": "pixels", "frames": 100000, "seed": 0,
                  "action_repeat": 8, "env_kwargs": {"size": 64, "action_repeat": 8}, "agent_overrides": {},
                  "reward_overrides": {}}
    flags = run_config_flags({"command": "train", "args": train_args}, "train", {})
    assert (flags["frame_size"], flags["action_repeat"]) == (64, 8)


def test_a_compiled_or_warm_started_runs_config_json_gives_those_flags_back():
    """``--compile`` and ``--init-from`` are kept in a run's args as compile_mode and init_from."""
    from otil.cli_config import run_config_flags

    args = {"env_id": ENV, "demos": "d.npz", "method": "orca", "compile_mode": "default", "init_from": "runs/tot"}
    flags = run_config_flags({"command": "train", "args": args}, "train", {})
    assert (flags["compile"], flags["init_from"]) == ("default", "runs/tot")
    rl = run_config_flags({"command": "rl", "args": {"env_id": ENV, "compile_mode": "reduce-overhead"}}, "rl", {})
    assert rl["compile"] == "reduce-overhead"


@pytest.mark.parametrize("setting, message", [
    ({"overwrite": "false"}, r"overwrite \(--overwrite\) is a switch and takes true or false, got 'false' \(a str\)"),
    ({"no_progress": 1}, r"no_progress \(--no-progress\) is a switch"),
    ({"frames": 1000.5}, r"frames \(--frames\) takes an integer, got 1000.5"),
    ({"frames": [1000]}, r"frames \(--frames\) takes an integer, got \[1000\] \(a list\)"),
    ({"seed": True}, r"seed \(--seed\) takes an integer, got True"),
    ({"lr": "big"}, r"lr \(--lr\) takes a number, got 'big'"),
    ({"env": 3}, r"env \(--env\) takes a string"),
])
def test_config_values_are_type_checked_against_their_flags(tmp_path, capsys, setting, message):
    """A boolean given as the string "false" once counted as true and deleted a finished run (--overwrite)."""
    run = str(tmp_path / "run")
    assert main(["rl", "--env", ENV, "--hidden-dim", "32", "--seed-frames", "500", "--out", run, *TINY]) == 0
    before = open(os.path.join(run, "eval.csv")).read()
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"env": ENV, "frames": 1000, **setting}))
    assert main(["rl", "--config", str(path), "--out", run]) == 2
    import re

    assert re.search(message, capsys.readouterr().err)
    assert open(os.path.join(run, "eval.csv")).read() == before  # the finished run is untouched


def test_a_shipped_preset_is_taken_by_name_and_a_wrong_name_lists_them():
    from otil.cli_config import SHIPPED, load_file

    assert "pixels-cpu" in SHIPPED
    flags = load_file("pixels-cpu")
    assert flags["obs"] == "pixels" and flags["agent"]["update_every"] == 1 and flags["frame-size"] == 64
    assert flags["agent"]["actor_pre_tanh_penalty"] == 1e-3
    with pytest.raises(FileNotFoundError, match="no such file \\(shipped presets: .*pixels-cpu"):
        load_file("pixels-gpu")
    states = load_file("states-cpu")  # the recommended DMC states backbone: one update per agent step
    assert states == {"hidden-dim": 256, "lr": 3e-4, "seed-frames": 4000, "agent": {"update_every": 1}}


def test_warm_start_takes_true_or_false_on_the_command_line_and_in_a_file(tmp_path, capsys):
    from otil.commands import REWARD_FLAGS

    assert REWARD_FLAGS["warm-start"][1]("off") is False and REWARD_FLAGS["warm-start"][1]("True") is True
    with pytest.raises(SystemExit):
        main(["train", "--env", ENV, "--demos", SHIPPED_DEMOS, "--warm-start", "sometimes", "--out", str(tmp_path / "a")])
    assert "argument --warm-start: invalid boolean value: 'sometimes'" in capsys.readouterr().err
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"env": ENV, "demos": SHIPPED_DEMOS, "warm_start": 0}))
    assert main(["train", "--config", str(path), "--out", str(tmp_path / "b")]) == 2
    assert "warm_start (--warm-start) takes true or false, got 0 (a int)" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "a") and not os.path.exists(tmp_path / "b")
