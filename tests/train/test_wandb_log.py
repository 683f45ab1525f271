"""--wandb (otil.train.wandb_log) against the real wandb package in offline mode: no network, no mock.

The offline run file (``wandb/offline-run-*/run-*.wandb``) is read back record by record: W&B's
leveldb-style log (7-byte header, 32 KiB blocks of chunks: crc32 4, length 2, type 1) of
``wandb_internal_pb2.Record`` protobufs.
"""

import csv
import glob
import json
import os
import struct
import time

import numpy as np
import pytest

wandb = pytest.importorskip("wandb")  # the wandb extra is part of make test's install

from otil.train.run import resume_rl, rl  # noqa: E402
from otil.train.wandb_log import log_video, wandb_run  # noqa: E402

KW = dict(env_id="dmc:cartpole_swingup", hidden_dim=32, seed_frames=1000, eval_every=1000, eval_episodes=1,
          progress=False)


@pytest.fixture(autouse=True)
def offline(monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")


def records(run_dir):
    """(run records, history rows) of every offline W&B run under ``run_dir``, oldest first."""
    from wandb.proto import wandb_internal_pb2 as pb

    runs, history = [], []
    for path in sorted(glob.glob(os.path.join(run_dir, "wandb", "offline-run-*", "run-*.wandb"))):
        raw = open(path, "rb").read()
        pos, chunks, buf = 7, [], b""
        while pos + 7 <= len(raw):
            left = 32768 - pos % 32768
            if left < 7:
                pos += left
                continue
            _crc, length, kind = struct.unpack("<IHB", raw[pos:pos + 7])
            if length == 0 and kind == 0:
                pos += left
                continue
            data, pos = raw[pos + 7:pos + 7 + length], pos + 7 + length
            if kind == 1:
                chunks.append(data)
            elif kind == 2:
                buf = data
            elif kind == 3:
                buf += data
            elif kind == 4:
                chunks.append(buf + data)
        for data in chunks:
            r = pb.Record()
            r.ParseFromString(data)
            what = r.WhichOneof("record_type")
            if what == "run":
                runs.append(r.run)
            elif what == "history":
                history.append({i.key or "/".join(i.nested_key): json.loads(i.value_json) for i in r.history.item})
    return runs, history


def records_with(run_dir, wanted, timeout=30.0):
    """``records(run_dir)`` once ``wanted(history)`` holds, re-read for up to ``timeout`` s.

    W&B's service process writes the offline file; under a loaded machine (pytest -n 2 beside a
    training run) its last block can land a moment after ``run.finish()`` returns.
    """
    deadline = time.monotonic() + timeout
    while True:
        runs, history = records(run_dir)
        if wanted(history) or time.monotonic() > deadline:
            return runs, history
        time.sleep(0.2)


def test_a_run_logs_its_scalars_and_config_and_resumes_in_the_same_wandb_run(tmp_path):
    out = str(tmp_path / "r")
    rl(out=out, frames=2000, seed=0, wandb={"project": "otil-test", "group": "cartpole"}, **KW)
    evals = lambda h: [row["global_step"] for row in h if "eval/return" in row]  # noqa: E731
    runs, history = records_with(out, lambda h: 2000 in evals(h) and any("agent/critic_loss" in r for r in h))
    assert runs[0].project == "otil-test" and runs[0].run_group == "cartpole" and runs[0].display_name == "r"
    config = {i.key: json.loads(i.value_json) for i in runs[0].config.update}
    assert config["command"] == "rl" and config["args"]["wandb"] == {"project": "otil-test", "group": "cartpole"}
    want = [(int(r["frame"]), float(r["eval_return"])) for r in csv.DictReader(open(os.path.join(out, "eval.csv")))]
    got = [(h["global_step"], h["eval/return"]) for h in history if "eval/return" in h]
    assert [f for f, _ in got] == [f for f, _ in want]  # TensorBoard's scalars, mirrored, x axis = frames
    assert [r for _, r in got] == pytest.approx([r for _, r in want], rel=1e-6)  # (TensorBoard stores float32)
    assert any("train/true_return" in h for h in history) and any("agent/critic_loss" in h for h in history)
    first = json.load(open(os.path.join(out, "wandb.json")))["id"]
    resume_rl(out, frames=3000, progress=False)  # the resumed run logs on into the same W&B run
    runs, history = records_with(out, lambda h: 3000 in evals(h))
    assert len(runs) == 2 and {r.run_id for r in runs} == {first}
    assert max(h["global_step"] for h in history if "eval/return" in h) == 3000


def test_evaluation_videos_go_to_the_active_wandb_run(tmp_path):
    from otil.train.video import write_video

    video = str(tmp_path / "eval.mp4")
    write_video(video, [np.full((64, 64, 3), i * 20, np.uint8) for i in range(8)], fps=30)
    log_video(video, 1000)  # no W&B run: nothing happens
    with wandb_run(str(tmp_path), {"project": "otil-test"}):
        log_video(video, 1000)
    _, history = records_with(str(tmp_path), lambda h: any("eval/video/_type" in row for row in h))
    (row,) = [h for h in history if "eval/video/_type" in h]
    assert row["eval/video/_type"] == "video-file" and row["eval/video_frame"] == 1000
    assert os.path.exists(os.path.join(glob.glob(str(tmp_path / "wandb" / "offline-run-*"))[0], "files",
                                       row["eval/video/path"]))  # the mp4 itself, to be uploaded


def test_bad_wandb_settings_and_groups_of_seeds_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown W&B setting.*projcet"):
        rl(out=str(tmp_path / "a"), frames=1000, wandb={"projcet": "x"}, **KW)
    with pytest.raises(ValueError, match="--wandb logs one run per process"):
        rl(out=str(tmp_path / "b"), frames=1000, seeds=[0, 1], wandb={"project": "x"}, **KW)


def test_a_sweep_logs_each_cell_as_a_wandb_run_named_by_its_id(tmp_path):
    from otil.experiments import sweep as sw
    from otil.data.shipped import SHIPPED_DEMOS

    out = str(tmp_path / "fig")
    sw.sweep(out, grid=["env=dmc:cartpole_swingup", "seed=0"], frames=1000, demos=SHIPPED_DEMOS, progress=False,
             defaults={"eval_every": 1000, "eval_episodes": 1, "agent_overrides": {"hidden_dim": 32, "seed_frames": 500}},
             wandb={"project": "otil-test"})
    cells = sw.load_manifest(out)["cells"]
    assert {c["state"] for c in cells.values()} == {"done"}
    for cid, cell in cells.items():
        runs, _ = records(os.path.join(out, cell["dir"]))
        assert runs[0].display_name == os.path.basename(cell["dir"]) and runs[0].run_group == "fig"
        assert "wandb" not in cell["params"]  # not a parameter of the cell: its id is the same with or without
