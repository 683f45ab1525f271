"""otil sweep in its own process: Ctrl-C, a kill and --resume on the local engine, with seeds batched, on a real
local Ray instance, and as submitit jobs (SLURM's local executor). Its own module so that pytest-xdist runs
these long tests beside test_sweep.py's."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from otil.experiments import sweep as sw
from otil.experiments.report import report_sweep
from otil.data.shipped import SHIPPED_DEMOS
from tests.experiments.test_sweep import ENV, TINY, states


def _sweep_process(out, *extra):
    cmd = [sys.executable, "-m", "otil.cli", "sweep", "--out", out, "--grid", f"env={ENV}", "seed=0-2",
           "--frames", "3000", "--eval-every", "1000", "--eval-episodes", "1", "--checkpoint-every", "1000",
           "--agent", "hidden_dim=32", "--agent", "seed_frames=500", "--agent", "batch_size=64",
           "--workers", "1", "--threads-per-run", "1", "--no-progress", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait(pred, timeout=600):  # generous: a loaded machine ran this 2.4x slower
    t = time.time()
    while not pred():
        assert time.time() - t < timeout, "timed out"
        time.sleep(0.2)


def test_stop_mid_sweep_then_resume_skips_finished_and_resumes_interrupted(tmp_path):
    out = str(tmp_path / "s")
    proc = _sweep_process(out)
    manifest = os.path.join(out, sw.MANIFEST)

    def one_done_and_one_past_a_checkpoint():
        if not os.path.exists(manifest):
            return False
        m = sw.load_manifest(out)
        running = [c for c in m["cells"].values() if c["state"] == "running"]
        return ("done" in states(m).values() and running
                and os.path.exists(os.path.join(out, running[0]["dir"], "checkpoint.pt")))

    _wait(one_done_and_one_past_a_checkpoint)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    text = proc.communicate(timeout=600)[0]  # generous, as _wait: a loaded CI run took over 120 s to stop
    assert proc.returncode == 130, text
    assert "continue with: otil sweep --resume" in text
    m = sw.load_manifest(out)
    assert sorted(states(m).values()) == ["done", "interrupted", "pending"]
    done = next(c for c in m["cells"].values() if c["state"] == "done")
    interrupted = next(c for c in m["cells"].values() if c["state"] == "interrupted")
    done_mtime = os.path.getmtime(os.path.join(out, done["dir"], "summary.json"))
    stopped_at = json.load(open(os.path.join(out, interrupted["dir"], "summary.json")))["frames"]
    assert 0 < stopped_at < 3000

    # the report of a stopped sweep lists the unfinished cells with their progress; --partial draws them
    seed_of = {c["state"]: c["params"]["seed"] for c in m["cells"].values()}
    rep = report_sweep(out, str(tmp_path / "rep"))["markdown"]
    assert "2 of 3 cells have not finished, left out" in rep
    assert f"| {seed_of['interrupted']} | interrupted | {stopped_at} / 3000 | " in rep
    assert f"| {seed_of['pending']} | pending | 0 / 3000 | - |" in rep
    rows = report_sweep(out, str(tmp_path / "rep"), partial=True)["groups"]["grid"]["rows"]
    assert [(r["seeds"], r.get("unfinished")) for r in rows] == [(2, 1)]  # the pending cell has no evaluation

    res = sw.resume(out, progress=False, workers=2)
    assert res["counts"]["done"] == 3
    m = sw.load_manifest(out)
    assert os.path.getmtime(os.path.join(out, done["dir"], "summary.json")) == done_mtime  # not rerun
    assert m["cells"][next(k for k, c in m["cells"].items() if c["dir"] == done["dir"])]["attempts"] == 1
    log = open(os.path.join(out, interrupted["dir"], "log.txt")).read()
    assert "resuming" in log
    frames = [int(r.split(",")[0]) for r in open(os.path.join(out, interrupted["dir"], "train.csv")).read().split()[1:]]
    assert frames == sorted(set(frames)) and frames[-1] == 3000  # one row per episode: no gap, no duplicate


def _pids_running(*parts: str) -> list[int]:
    """Processes whose command line holds every one of ``parts``, read from /proc."""
    pids = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError):
            continue
        if entry.isdigit() and all(p in cmd for p in parts):
            pids.append(int(entry))
    return pids


def _cell_pids(tmp_path) -> list[int]:
    """Processes running a sweep cell of this test (their command line names tmp_path), read from /proc."""
    return _pids_running("otil.experiments.cell", str(tmp_path))


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads worker processes from /proc")
def test_a_killed_sweep_takes_its_runs_with_it(tmp_path):
    out = str(tmp_path / "s")
    proc = _sweep_process(out, "--workers", "2")
    _wait(lambda: os.path.exists(os.path.join(out, sw.MANIFEST))
          and list(states(sw.load_manifest(out)).values()).count("running") == 2)
    assert _cell_pids(tmp_path)  # this test's workers only, not other processes on the machine
    proc.kill()
    proc.wait(timeout=60)
    _wait(lambda: not _cell_pids(tmp_path))  # they go with it; how fast depends on the machine's load, not asserted
    res = sw.resume(out, progress=False)  # a stale "running" in the manifest is not believed
    assert res["counts"]["done"] == 3


def test_ray_engine_on_a_real_local_instance_stops_and_resumes(tmp_path):
    import ray  # noqa: F401 - the ray extra is part of make test's install: a missing Ray fails here

    out = str(tmp_path / "s")
    proc = _sweep_process(out, "--engine", "ray")  # 3 cells, 2 at a time on a 2-CPU instance
    _wait(lambda: os.path.exists(os.path.join(out, sw.MANIFEST)) and any(
        os.path.exists(os.path.join(out, c["dir"], "checkpoint.pt")) for c in sw.load_manifest(out)["cells"].values()))
    proc.send_signal(signal.SIGINT)  # Ctrl-C: running Ray tasks checkpoint and stop, pending ones never start
    text = proc.communicate(timeout=600)[0]  # generous, as _wait: a loaded CI run took over 120 s to stop
    assert proc.returncode == 130, text
    m = sw.load_manifest(out)
    assert "interrupted" in states(m).values(), text
    # a cell the stop reached before its first episode has written nothing yet (it restarts from scratch);
    # the others stopped mid-run with a checkpoint
    stopped = {cid: json.load(open(os.path.join(out, c["dir"], "summary.json")))["frames"]
               for cid, c in m["cells"].items()
               if c["state"] == "interrupted" and os.path.exists(os.path.join(out, c["dir"], "summary.json"))}
    assert all(0 < f < 3000 for f in stopped.values())
    res = sw.resume(out, progress=False, engine="ray")
    assert res["counts"]["done"] == 3, sw.load_manifest(out)
    for cid in stopped:
        assert "resuming" in open(os.path.join(out, m["cells"][cid]["dir"], "log.txt")).read()


def test_a_batched_sweep_stops_and_resumes_each_seed_as_its_own_cell(tmp_path):
    out = str(tmp_path / "s")
    proc = _sweep_process(out, "--batch-seeds")  # 3 seeds: one process
    _wait(lambda: os.path.exists(os.path.join(out, sw.MANIFEST)) and any(
        os.path.exists(os.path.join(out, c["dir"], "checkpoint.pt")) for c in sw.load_manifest(out)["cells"].values()))
    proc.send_signal(signal.SIGINT)
    text = proc.communicate(timeout=600)[0]  # generous, as _wait: a loaded CI run took over 120 s to stop
    assert proc.returncode == 130, text
    assert "3 cell(s) to run in 1 process(es), seeds batched" in text
    m = sw.load_manifest(out)
    assert set(states(m).values()) == {"interrupted"}
    stopped = {json.load(open(os.path.join(out, c["dir"], "summary.json")))["frames"] for c in m["cells"].values()}
    assert len(stopped) == 1 and 0 < stopped.pop() < 3000  # the seeds stopped together, mid-run
    res = sw.resume(out, progress=False, batch_seeds=True)
    assert res["counts"]["done"] == 3
    m = sw.load_manifest(out)
    dirs = sorted((c["params"]["seed"], os.path.join(out, c["dir"])) for c in m["cells"].values())
    assert "resuming 3 seeds in one process" in open(os.path.join(dirs[0][1], "log.txt")).read()
    assert "trained in one process with" in open(os.path.join(dirs[1][1], "log.txt")).read()
    for seed, run_dir in dirs:
        assert json.load(open(os.path.join(run_dir, "config.json")))["args"]["seed"] == seed
        assert json.load(open(os.path.join(run_dir, "summary.json")))["seeds_in_process"] == 3
        frames = [int(r.split(",")[0]) for r in open(os.path.join(run_dir, "train.csv")).read().split()[1:]]
        assert frames == [1000, 2000, 3000]  # one row per episode: no gap, no duplicate
    assert all(c["attempts"] == 2 and c["final_return"] is not None for c in m["cells"].values())


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="finds the job processes in /proc")
def test_submitit_engine_runs_each_cell_as_a_job_requeued_from_its_checkpoint_at_its_time_limit(tmp_path):
    import threading

    pytest.importorskip("submitit")  # the slurm extra is part of make test's install
    out = str(tmp_path / "s")
    folder = os.path.join(out, "submitit")
    # SLURM signals a job (USR2) before its time limit or on pre-emption. Here the test sends that signal to
    # both jobs once both cells have a checkpoint (a file event, not a clock: a loaded machine once spent a
    # whole 10 s attempt starting a cell, and submitit's local executor restarts a job at most 6 times);
    # each job checkpoints its cell and is requeued, and the cell goes on from its checkpoint
    signalled: list[int] = []

    def signal_both_jobs_once_both_cells_checkpointed() -> None:
        deadline = time.time() + 600
        while time.time() < deadline:
            cells = os.path.join(out, sw.CELLS)
            dirs = [os.path.join(cells, d) for d in os.listdir(cells)] if os.path.isdir(cells) else []
            jobs = _pids_running("submitit.core._submit", folder)
            if len(dirs) == 2 and len(jobs) == 2 and all(os.path.exists(os.path.join(d, "checkpoint.pt")) for d in dirs):
                for pid in jobs:
                    os.kill(pid, signal.SIGUSR2)
                signalled.extend(jobs)
                return
            time.sleep(0.2)

    watcher = threading.Thread(target=signal_both_jobs_once_both_cells_checkpointed, daemon=True)
    watcher.start()
    res = sw.sweep(out, grid=[f"env={ENV}", "seed=0-1"], frames=9000, demos=SHIPPED_DEMOS, progress=False,
                   defaults={**TINY, "checkpoint_every": 1000}, engine="submitit",
                   slurm={"cluster": "local", "time_min": 60})
    watcher.join(timeout=10)
    assert len(signalled) == 2, "the jobs were never signalled"
    assert res["counts"]["done"] == 2, sw.load_manifest(out)
    cells = [os.path.join(out, c["dir"]) for c in sw.load_manifest(out)["cells"].values()]
    for d in cells:
        log = open(os.path.join(d, "log.txt")).read()
        assert "resuming" in log, log  # requeued at least once, from its checkpoint
        frames = [int(r.split(",")[0]) for r in open(os.path.join(d, "train.csv")).read().split()[1:]]
        assert frames == list(range(1000, 9001, 1000))  # no gap, no duplicate
    assert any(f.endswith("_submitted.pkl") for f in os.listdir(os.path.join(out, "submitit")))  # the job files


def test_submitit_engine_records_a_failing_cell_and_a_ctrl_c_stops_and_resumes_as_the_local_engine(tmp_path):
    pytest.importorskip("submitit")
    out = str(tmp_path / "s")
    slurm = {"cluster": "local", "time_min": 30}
    # a demo file that exists but is not a demo set passes planning (which checks settings, not demo contents)
    # and fails in the run; with one worker it runs first, and the good cell still runs after it
    (tmp_path / "bogus.npz").write_bytes(b"not an npz")
    bad = {"env_id": ENV, "frames": 1000, "demos": str(tmp_path / "bogus.npz")}
    # the good cell is long enough that a Ctrl-C after its first checkpoint lands mid-run on a loaded machine
    # (at 6000 frames a CI run beside two training runs finished it before the signal arrived)
    _, (bad_id, good_id) = sw.plan(out, [(bad, "bad", "grid"), ({"env_id": ENV, "frames": 12000}, "good", "grid")],
                                   defaults=TINY)
    driver = subprocess.Popen([sys.executable, "-c", "from otil.experiments import sweep as sw\n"
                               f"sw.run({out!r}, engine='submitit', progress=False, slurm={slurm!r})"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def bad_failed_and_good_past_a_checkpoint():
        m = sw.load_manifest(out)
        return (m["cells"][bad_id]["state"] == "failed"
                and os.path.exists(os.path.join(out, m["cells"][good_id]["dir"], "checkpoint.pt")))

    try:
        _wait(bad_failed_and_good_past_a_checkpoint)
        driver.send_signal(signal.SIGINT)  # Ctrl-C: the running job's cell checkpoints and stops
        text = driver.communicate(timeout=180)[0]
    finally:
        driver.kill()
    m = sw.load_manifest(out)
    assert m["cells"][bad_id]["state"] == "failed" and "bogus" in m["cells"][bad_id]["error"], text
    good = m["cells"][good_id]
    assert good["state"] == "interrupted", text
    assert 0 < json.load(open(os.path.join(out, good["dir"], "summary.json")))["frames"] < 12000
    res = sw.resume(out, progress=False, engine="submitit", slurm=slurm)  # both are tried again
    m = sw.load_manifest(out)
    assert res["counts"] == {**res["counts"], "done": 1, "failed": 1} and m["cells"][bad_id]["attempts"] == 2
    assert "resuming" in open(os.path.join(out, good["dir"], "log.txt")).read()
    frames = [int(r.split(",")[0]) for r in open(os.path.join(out, good["dir"], "train.csv")).read().split()[1:]]
    assert frames == list(range(1000, 12001, 1000))  # no gap, no duplicate
