"""A run directory is the user's: no silent restart, no code from its files, one writer, resume completes."""

import json
import os
import shutil
import subprocess
import sys
import time

import pytest
import torch

from otil.cli import main
from otil.train import checkpoint as ckpt
from otil.train.rundir import RunDirError
from otil.train.run import resume_rl, rl
from otil.train.saved import evaluate_run, load_run

KW = dict(env_id="dmc:cartpole_swingup", frames=2000, hidden_dim=32, seed_frames=1000, eval_every=1000,
          eval_episodes=1, checkpoint_every=1000, progress=False)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("runs") / "done")
    rl(out=out, seed=0, **KW)
    return out


@pytest.fixture
def run(finished, tmp_path):
    out = str(tmp_path / "run")
    shutil.copytree(finished, out)
    return out


class _Payload:
    """Unpickling this calls ``open(path, 'w')``: what a crafted file could do."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_crafted_agent_or_checkpoint_runs_no_code(run, tmp_path):
    marker = tmp_path / "pwned"
    for name in ("agent.pt", "checkpoint.pt"):
        torch.save({"x": _Payload(str(marker))}, os.path.join(run, name))
        with pytest.raises(ckpt.CheckpointError, match="not opened"):
            ckpt.load(os.path.join(run, name))
    with pytest.raises(ckpt.CheckpointError):
        load_run(run)
    with pytest.raises(ckpt.CheckpointError):
        resume_rl(run, frames=3000, progress=False)
    assert not marker.exists()
    assert main(["eval", "--run", run, "--episodes", "1"]) == 2 and not marker.exists()


def test_checkpoint_round_trips_numpy_state_through_weights_only(finished):
    import numpy as np

    path = os.path.join(finished, ckpt.CHECKPOINT)
    # the file itself holds only what weights_only admits (tensors, containers, numbers): numpy state is
    # stored as tensors and restored on load, so torch's own safe loader reads it with no allow-list
    raw = torch.load(path, map_location="cpu", weights_only=True)
    assert isinstance(raw, dict) and not isinstance(raw["replay"]["obs"], np.ndarray)
    state = ckpt.load(path)
    assert isinstance(state["replay"]["obs"], np.ndarray) and state["replay"]["obs"].dtype == np.float32
    assert isinstance(state["rng"]["numpy"][1], np.ndarray)  # np.random's MT19937 key
    assert state["counters"]["done"] is True


def test_symlinks_among_a_runs_files_are_refused_before_anything_is_written(run, tmp_path):
    """eval.csv linked to an outside file: --resume once truncated and appended to it; tb linked: --overwrite
    deleted the run's files and then failed."""
    outside = tmp_path / "outside.csv"
    outside.write_text("precious\n")
    os.remove(os.path.join(run, "eval.csv"))
    os.symlink(outside, os.path.join(run, "eval.csv"))
    with pytest.raises(RunDirError, match="eval.csv is a symbolic link"):
        resume_rl(run, frames=3000, progress=False)
    with pytest.raises(RunDirError, match="symbolic link"):
        rl(out=run, seed=1, overwrite=True, **KW)
    assert outside.read_text() == "precious\n" and os.path.exists(os.path.join(run, "agent.pt"))
    os.remove(os.path.join(run, "eval.csv"))
    shutil.copy(os.path.join(run, "train.csv"), os.path.join(run, "eval.csv"))
    elsewhere = tmp_path / "elsewhere"
    shutil.move(os.path.join(run, "tb"), elsewhere)
    os.symlink(elsewhere, os.path.join(run, "tb"))
    before = sorted(os.listdir(run))
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--out", run, "--overwrite", "--frames", "1000",
                 "--no-progress"]) == 2
    assert sorted(os.listdir(run)) == before and os.listdir(elsewhere)  # nothing deleted, here or there


def test_a_checkpoint_temporary_left_by_a_kill_is_cleared(run):
    stale = os.path.join(run, ".checkpoint.pt.tmp-99999")
    open(stale, "wb").write(b"half a checkpoint")
    resume_rl(run, frames=2000, progress=False)  # finished: nothing to train, the temporary goes
    assert not os.path.exists(stale)
    open(stale, "wb").write(b"half a checkpoint")
    rl(out=run, seed=1, overwrite=True, **{**KW, "frames": 1000})
    assert not os.path.exists(stale)


def test_new_run_refuses_a_directory_holding_a_run(run):
    before = open(os.path.join(run, "eval.csv")).read()
    with pytest.raises(RunDirError, match="--resume"):
        rl(out=run, seed=1, **KW)
    assert open(os.path.join(run, "eval.csv")).read() == before  # nothing touched
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--out", run, "--frames", "1000", "--no-progress"]) == 2


def test_overwrite_starts_over_with_one_event_file(run):
    open(os.path.join(run, "notes.txt"), "w").write("mine")
    rl(out=run, seed=1, overwrite=True, **KW)
    assert len(os.listdir(os.path.join(run, "tb"))) == 1
    assert open(os.path.join(run, "notes.txt")).read() == "mine"  # not a run file: left alone
    assert json.load(open(os.path.join(run, "config.json")))["args"]["seed"] == 1


def test_resuming_a_finished_run_changes_nothing(run):
    files = {n: open(os.path.join(run, n), "rb").read() for n in ("agent.pt", "eval.csv", "train.csv", "summary.json")}
    score = evaluate_run(run, episodes=1)["mean_return"]
    summary = resume_rl(run, progress=False)
    assert summary["final_eval_return"] == json.loads(files["summary.json"])["final_eval_return"]
    for n, data in files.items():
        assert open(os.path.join(run, n), "rb").read() == data, n
    assert evaluate_run(run, episodes=1)["mean_return"] == score


def test_run_killed_after_its_final_checkpoint_is_completed_by_resume(run, finished):
    os.remove(os.path.join(run, "summary.json"))
    os.remove(os.path.join(run, "agent.pt"))
    summary = resume_rl(run, progress=False)
    want = json.load(open(os.path.join(finished, "summary.json")))
    assert summary["final_eval_return"] == want["final_eval_return"] and summary["frames"] == want["frames"]
    assert json.load(open(os.path.join(run, "summary.json")))["final_eval_return"] == want["final_eval_return"]
    got, ref = ckpt.load(os.path.join(run, "agent.pt")), ckpt.load(os.path.join(finished, "agent.pt"))
    assert all(torch.equal(got["actor"][k], ref["actor"][k]) for k in ref["actor"])


def test_a_second_process_is_refused(run):
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from otil.train.rundir import claim\n"
        f"with claim({run!r}):\n    print('held', flush=True); time.sleep(60)")], stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline().strip() == b"held"
        with pytest.raises(RunDirError, match=f"pid {holder.pid}"):
            resume_rl(run, frames=3000, progress=False)
    finally:
        holder.kill()
        holder.wait(timeout=60)
    time.sleep(0.1)
    resume_rl(run, frames=3000, progress=False)  # the lock died with its holder


def test_flags_given_with_resume_are_refused(run, capsys):
    assert main(["rl", "--resume", run, "--env", "dmc:walker_walk", "--seed", "3"]) == 2
    err = capsys.readouterr().err
    assert "--env" in err and "--seed" in err and "config.json" in err


def test_a_full_disk_leaves_the_old_checkpoint_and_no_temp_file(tmp_path, monkeypatch):
    path = str(tmp_path / "c.pt")
    ckpt.save_atomic({"a": 1}, path)

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(ckpt.CheckpointError, match="No space left"):
        ckpt.save_atomic({"a": 2}, path)
    monkeypatch.undo()
    assert ckpt.load(path) == {"a": 1} and os.listdir(tmp_path) == ["c.pt"]


@pytest.mark.parametrize("damage, message", [
    (lambda s: {}, "not an otil checkpoint: it lacks agent"),
    (lambda s: {**s, "counters": {**s["counters"], "step": -5}}, "counters step are missing or not integers >= 0"),
    (lambda s: {**s, "agent": {}}, "does not fit this run"),
])
def test_a_damaged_checkpoint_gets_a_message_not_a_traceback(run, capsys, damage, message):
    """A checkpoint {} raised a KeyError; one with a negative step resumed and wrote frames going backwards."""
    path = os.path.join(run, ckpt.CHECKPOINT)
    ckpt.save_atomic(damage(ckpt.load(path)), path)
    before = open(os.path.join(run, "eval.csv")).read()
    assert main(["rl", "--resume", run, "--frames", "3000", "--no-progress"]) == 2
    assert message in capsys.readouterr().err
    assert open(os.path.join(run, "eval.csv")).read() == before


@pytest.mark.parametrize("damage", [lambda s: {}, lambda s: {**s, "actor": {"0.weight": torch.zeros(3, 3)}}])
def test_a_damaged_agent_gets_a_message_not_a_traceback(run, capsys, damage):
    path = os.path.join(run, "agent.pt")
    ckpt.save_atomic(damage(ckpt.load(path)), path)
    assert main(["eval", "--run", run, "--episodes", "1"]) == 2
    assert "agent.pt does not fit this run" in capsys.readouterr().err


def test_a_full_disk_at_start_leaves_no_empty_config_and_names_the_file(tmp_path, capsys, monkeypatch):
    """A full disk once left an empty config.json and a message that named no file."""
    import errno

    from otil.train import rundir

    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rundir.os, "fsync", full)
    out = str(tmp_path / "run")
    assert main(["rl", "--env", "dmc:cartpole_swingup", "--out", out, "--frames", "1000", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "could not write" in err and "config.json" in err and "No space left" in err
    assert not os.path.exists(os.path.join(out, "config.json"))
    assert not [n for n in os.listdir(out) if ".tmp-" in n]
    monkeypatch.setattr(rundir.os, "fsync", real_fsync)


@pytest.mark.parametrize("edit, message", [
    ({"frames": "abc"}, "args.frames must be an integer >= 1, got 'abc'"),
    ({"eval_episodes": 0}, "args.eval_episodes must be an integer >= 1"),
    ({"agent_overrides": [1]}, "args.agent_overrides must be a mapping"),
])
def test_a_hand_edited_config_json_gets_a_message_on_resume(run, capsys, edit, message):
    path = os.path.join(run, "config.json")
    cfg = json.load(open(path))
    cfg["args"].update(edit)
    json.dump(cfg, open(path, "w"))
    assert main(["rl", "--resume", run, "--frames", "3000", "--no-progress"]) == 2
    assert message in capsys.readouterr().err
    open(path, "w").write("{not json")
    assert main(["rl", "--resume", run, "--no-progress"]) == 2
    assert "config.json is not valid JSON" in capsys.readouterr().err
