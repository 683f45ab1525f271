"""otil sweep: grids and suites planned and run on the local engine; failures, locks, report. Stopping and
resuming sweeps in their own processes, and the Ray and submitit engines: test_sweep_engines.py."""

import json
import os
import shutil
import subprocess
import sys
import time

import pytest

from otil.cli import main
from otil.experiments import sweep as sw
from otil.experiments.report import report_sweep
from otil.experiments.suites import SUITES, suite_cells
from otil.data.shipped import SHIPPED_DEMOS

ENV = "dmc:cartpole_swingup"
TINY = dict(eval_every=1000, eval_episodes=1, checkpoint_every=1000,
            agent_overrides={"hidden_dim": 32, "seed_frames": 500, "batch_size": 64})


def states(manifest):
    return {cid: c["state"] for cid, c in manifest["cells"].items()}


@pytest.fixture(scope="module")
def cost_sweep(tmp_path_factory):
    """Figure 7's suite shrunk to one task, one seed, 1000 frames: two cells on the local engine."""
    out = str(tmp_path_factory.mktemp("sweep") / "fig7")
    res = sw.sweep(out, suites=["cost"], tasks=[ENV], seeds=1, frames=1000, defaults=TINY, progress=False)
    return out, res


def test_local_engine_runs_every_cell_in_its_own_run_directory(cost_sweep):
    out, res = cost_sweep
    assert res["counts"]["done"] == 2 and res["counts"]["failed"] == 0
    m = sw.load_manifest(out)
    assert set(states(m).values()) == {"done"}
    labels = sorted(label for _, label in m["groups"]["cost"]["members"])
    assert labels == ["cosine", "euclidean"] and m["groups"]["cost"]["figure"] == "Figure 7"
    for cell in m["cells"].values():
        run_dir = os.path.join(out, cell["dir"])
        cfg = json.load(open(os.path.join(run_dir, "config.json")))
        assert cfg["args"]["frames"] == 1000 and cfg["args"]["seed"] == 0
        assert cfg["rewarder"]["cost"] == cell["params"]["reward_overrides"].get("cost", "cosine")
        assert cell["attempts"] == 1 and cell["final_return"] is not None


def test_rerunning_the_same_sweep_runs_nothing(cost_sweep, monkeypatch):
    out, _ = cost_sweep
    before = {cid: os.path.getmtime(os.path.join(out, c["dir"], "summary.json"))
              for cid, c in sw.load_manifest(out)["cells"].items()}
    started: list = []
    real = sw.run_local

    def counting(units, **kw):
        started.extend(units)
        return real(units, **kw)

    monkeypatch.setattr(sw, "run_local", counting)
    res = sw.sweep(out, suites=["cost"], tasks=[ENV], seeds=1, frames=1000, defaults=TINY, progress=False)
    assert started == [] and res["counts"]["done"] == 2  # no cell was started again (counted, not timed)
    after = sw.load_manifest(out)["cells"]
    assert all(c["attempts"] == 1 for c in after.values())
    assert before == {cid: os.path.getmtime(os.path.join(out, c["dir"], "summary.json")) for cid, c in after.items()}


def test_report_of_a_sweep_draws_each_suite_with_its_labels(cost_sweep, tmp_path, capsys):
    out, _ = cost_sweep
    assert main(["report", out, "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "summary.md").read_text()
    assert "## cost (Figure 7)" in text and "| cosine |" in text and "| euclidean |" in text
    assert "IQM (95% CI)" in text
    for f in ("curves.png", "normalized.png", "iqm.png"):
        assert (tmp_path / "rep" / "cost" / f).stat().st_size > 1000
    agg = json.load(open(tmp_path / "rep" / "summary.json"))["cost"]["aggregate"]
    assert {a["method"] for a in agg} == {"cosine", "euclidean"} and all(a["runs"] == 1 for a in agg)


def test_figure2_reads_the_rolling_statistics_of_a_run(cost_sweep, tmp_path, capsys):
    out, _ = cost_sweep
    cell = next(c for c in sw.load_manifest(out)["cells"].values() if not c["params"]["reward_overrides"])
    assert main(["figure", "2", "--run", os.path.join(out, cell["dir"]), "--out", str(tmp_path / "f2.png")]) == 0
    assert (tmp_path / "f2.png").stat().st_size > 1000
    assert "sigma_min in" in capsys.readouterr().out


def test_same_experiment_same_cell_and_default_overrides_are_dropped():
    a = sw.normalize({"env_id": ENV, "method": "otil", "reward_overrides": {"top_k": 3, "cost": "cosine"}},
                     defaults={"frames": 1000}, demos=None)
    b = sw.normalize({"env_id": ENV, "method": "otil"}, defaults={"frames": 1000}, demos=None)
    assert a["reward_overrides"] == {} and sw.cell_id(a) == sw.cell_id(b)
    c = sw.normalize({"env_id": ENV, "method": "otil", "reward_overrides": {"top_k": 1}}, defaults={"frames": 1000},
                     demos=None)
    d = sw.normalize({"env_id": ENV, "method": "otil"}, defaults={"frames": 2000}, demos=None)
    assert len({sw.cell_id(x) for x in (a, c, d)}) == 3 and "top_k=1" in sw.cell_id(c)
    # the default backbone leaves the id as it was before the backbone key existed (existing sweeps resume)
    assert sw.cell_id(b) == "dmc_cartpole_swingup__states__otil__s0__471baba2"
    assert sw.cell_id(sw.normalize({"env_id": ENV, "method": "otil", "backbone": None}, defaults={"frames": 1000},
                                   demos=None)) == sw.cell_id(b)
    e = sw.normalize({"env_id": ENV, "method": "otil", "backbone": "ddpg"}, defaults={"frames": 1000}, demos=None)
    assert "__ddpg__" in sw.cell_id(e) and sw.cell_id(e) != sw.cell_id(b)


def test_grid_parsing_and_expansion():
    g = sw.parse_grid(["method=otil,pwil", "seed=0-2", "env=dmc:cartpole_swingup", "top-k=1,3", "agent.tau=0.01"])
    assert g["seed"] == [0, 1, 2] and g["top_k"] == [1, 3] and g["env_id"] == [ENV]
    cells = sw.expand(g)
    assert len(cells) == 12
    params, label = cells[0]
    assert params["reward_overrides"] == {"top_k": 1} and params["agent_overrides"] == {"tau": 0.01}
    assert label == "otil top_k=1"  # seeds and envs are not part of a label; varied overrides are
    # every suite lists tasks, budgets and seeds, and shrinks
    for name, s in SUITES.items():
        assert s.tasks and s.variants and s.seeds in ((3,) if s.figure == "beyond the paper" else (5, 10)), name
    assert len(suite_cells("top-k", tasks=[ENV], seeds=2, frames=5000)) == 5 * 2
    assert len(suite_cells("states")) == 8 * 4 * 10


@pytest.mark.parametrize("argv, message", [
    (["--grid", "cots=euclidean", "env=dmc:cartpole_swingup"], "unknown grid key 'cots'"),
    (["--grid", "cost=manhattan", "env=dmc:cartpole_swingup"], "unknown cost 'manhattan'; valid: cosine"),
    (["--grid", "method=bc", "env=dmc:cartpole_swingup"], "unknown method 'bc'; valid: otil"),
    (["--grid", "method=dac", "cost=euclidean", "env=dmc:cartpole_swingup"], "do not apply to dac"),
    # a demo directory without walker_walk.npz (data/demos ships one since walker's expert)
    (["--suite", "cost", "--tasks", "dmc:walker_walk", "--demos", "{dir}"], "no demonstrations for dmc:walker_walk"),
    (["--suite", "figure-99"], "unknown suite 'figure-99'; valid: states"),
    (["--grid", "method=otil"], "environment id None must look like PREFIX:NAME"),
    (["--grid", "env=dmc:cartpole_swingup", "backbone=sac,dqn"], "backbone 'dqn' does not train from states"),
    (["--grid", "env=dmc:cartpole_swingup", "obs=pixels", "--demos", "{bad}"], "no demonstrations"),
    # checked as otil train would check them, before any cell starts (these once passed --dry-run)
    (["--grid", "env=dmc:cartpole_swingup", "agent.nosuch=1", "--dry-run"], "unknown SACConfig setting(s) nosuch"),
    (["--grid", "env=dmc:cartpole_swingup", "agent.hidden_dim=0", "--dry-run"], "hidden_dim (--hidden-dim) must be"),
    (["--grid", "env=dmc:cartpole_swingup", "agent.lr=-1", "--dry-run"], "lr (--lr) must be a number"),
    (["--grid", "env=dmc:cartpole_swingup", "frames=0", "--dry-run"], "frames must be a positive integer"),
])
def test_bad_sweeps_fail_before_any_cell_runs(tmp_path, capsys, argv, message):
    out = tmp_path / "s"
    args = [a.replace("{bad}", str(tmp_path / "none.npz")).replace("{dir}", str(tmp_path)) for a in argv]
    rc = main(["sweep", "--out", str(out), *args])
    assert rc == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_pixel_cells_need_demos_with_pixels(tmp_path):
    from otil.data import load_demos, save_demos

    d = load_demos(SHIPPED_DEMOS)
    path = str(tmp_path / "states_only.npz")
    save_demos(path, env_id=ENV, states=d.observations, actions=d.actions, rewards=d.rewards)
    assert sw.normalize({"env_id": ENV}, defaults={"frames": 1000}, demos=path)["demos"] == path
    with pytest.raises(sw.SweepError, match="has no pixels"):
        sw.normalize({"env_id": ENV, "obs": "pixels"}, defaults={"frames": 1000}, demos=path)
    # a demo directory with the state set only: the error is the one command that records the pixel set there
    folder = tmp_path / "demos"
    folder.mkdir()
    task = ENV.split(":")[1]
    os.replace(path, folder / f"{task}.npz")
    with pytest.raises(sw.SweepError) as err:
        sw.normalize({"env_id": ENV, "obs": "pixels"}, defaults={"frames": 1000}, demos=str(folder))
    assert f"otil demos --expert {sw.EXPERT_DIR}/{task} --pixels --out {folder}/{task}_pixels.npz" in str(err.value)
    # once recorded (here: the shipped set, which has frames), pixel cells take it and state cells keep theirs
    shutil.copy(SHIPPED_DEMOS, folder / f"{task}_pixels.npz")
    pix = sw.normalize({"env_id": ENV, "obs": "pixels"}, defaults={"frames": 1000}, demos=str(folder))
    assert pix["demos"] == str(folder / f"{task}_pixels.npz")
    assert sw.normalize({"env_id": ENV}, defaults={"frames": 1000}, demos=str(folder))["demos"] == str(folder / f"{task}.npz")


def test_every_cell_of_every_suite_plans_against_demos_with_the_kinds_it_needs(tmp_path):
    import numpy as np

    from otil.data import save_demos

    atari = str(tmp_path / "atari.npz")
    save_demos(atari, env_id="atari:Pong", states=None, actions=[np.zeros(4, np.int64)], rewards=[np.ones(4)],
               pixels=[np.zeros((5, 1, 84, 84), np.uint8)], action_space={"kind": "discrete", "n": 6})
    for name, suite in SUITES.items():  # the shipped cartpole set has states and frames
        demos = {t: atari if t.startswith("atari:") else SHIPPED_DEMOS for t in suite.tasks}
        res = sw.sweep(str(tmp_path / name), suites=[name], seeds=1, demos=demos, dry_run=True, progress=False)
        assert len(res["planned"]) >= len(suite.tasks), name


def test_long_ablation_ids_are_bounded_and_stay_unique(tmp_path):
    over = {"preprocessor": "expert_standardize", "cost": "sqeuclidean", "solver": "soft_dtw", "squash": "exp",
            "aggregate": "argmax", "beta": 7.5, "eps": 0.05, "num_demos": 7, "update_every": 3, "max_iter": 500,
            "tol": 1e-5, "scale": 12.5}
    agent = {"hidden_dim": 512, "lr": 3e-4, "batch_size": 512, "seed_frames": 4000, "tau": 0.005,
             "update_every": 2, "std_schedule_steps": 500000}
    ids = {sw.cell_id(sw.normalize({"env_id": "dmc:quadruped_run", "method": "otil", "reward_overrides": over,
                                    "agent_overrides": {**agent, "nstep": n}, "action_repeat": 4, "backbone": "ddpg"},
                                   defaults={"frames": 1000}, demos=SHIPPED_DEMOS)) for n in (1, 2)}
    assert len(ids) == 2 and all(len(i) <= sw.MAX_ID for i in ids)
    os.makedirs(tmp_path / "cells" / next(iter(ids)) / "tb")  # a directory name the filesystem takes


def test_cell_ids_are_ascii_so_their_length_bounds_their_bytes(tmp_path):
    """A non-ASCII grid value once gave a 260-byte directory name ("File name too long")."""
    cid = sw.cell_id(sw.normalize({"env_id": "gym:Pendulum-v1", "method": "otil",
                                   "agent_overrides": {"hidden_dim": 32}, "reward_overrides": {}},
                                  defaults={"frames": 1000, "label": "é" * 200}, demos=SHIPPED_DEMOS))
    long = sw.cell_id({"env_id": "dmc:ünïcödé_" + "ß" * 300, "obs": "states", "method": "otil", "seed": 0,
                       "reward_overrides": {}, "agent_overrides": {}, "demos": SHIPPED_DEMOS})
    for c in (cid, long):
        assert c.isascii() and len(c.encode()) <= sw.MAX_ID
    os.makedirs(tmp_path / "cells" / long / "tb")


def test_a_tampered_manifest_cannot_send_a_cell_outside_the_sweep(tmp_path):
    """A cell whose "dir" says ../../../escape/x made --resume delete files there and write a run; the
    directory comes from the cell's id, and an id otil could not have made is refused."""
    import json

    from otil.experiments.manifest import plan

    out = tmp_path / "s"
    plan(str(out), [({"env_id": ENV, "method": "otil"}, "otil", "g")], defaults={"frames": 1000}, demos=SHIPPED_DEMOS)
    path = out / sw.MANIFEST
    m = json.loads(path.read_text())
    (cid, cell), = m["cells"].items()
    cell["dir"] = "../../../escape/x"
    path.write_text(json.dumps(m))
    assert sw.load_manifest(str(out))["cells"][cid]["dir"] == os.path.join("cells", cid)
    m["cells"] = {"../../escape": cell}
    path.write_text(json.dumps(m))
    with pytest.raises(sw.SweepError, match="not one otil makes"):
        sw.load_manifest(str(out))
    assert not (tmp_path / "escape").exists()


def test_an_env_id_cannot_point_the_default_demos_outside_data_demos(tmp_path):
    for env in ("dmc:../../etc/x", "gym:../x", "dmc:.hidden"):
        with pytest.raises(sw.SweepError, match="--demos"):
            sw.normalize({"env_id": env}, defaults={"frames": 1000}, demos=None)
    cid = sw.cell_id(sw.normalize({"env_id": "gym:a/../../b"}, defaults={"frames": 1000}, demos=SHIPPED_DEMOS))
    assert "/" not in cid and os.path.dirname(os.path.join("cells", cid)) == "cells"


def test_a_failing_cell_is_recorded_and_the_others_finish(tmp_path, capsys):
    out = str(tmp_path / "s")
    # a demo file that exists but is not a demo set passes planning (which checks settings, not demo contents)
    # and fails in the run; with one worker it runs first, and the good cell still runs after it
    (tmp_path / "bogus.npz").write_bytes(b"not an npz")
    bad = {"env_id": ENV, "frames": 1000, "demos": str(tmp_path / "bogus.npz")}
    _, ids = sw.plan(out, [(bad, "bad", "grid"), ({"env_id": ENV, "frames": 1000}, "good", "grid")], defaults=TINY)
    res = sw.run(out, workers=1, progress=False)
    assert res["counts"]["failed"] == 1 and res["counts"]["done"] == 1
    m = sw.load_manifest(out)
    failed = m["cells"][ids[0]]
    assert failed["state"] == "failed" and "bogus" in failed["error"] and m["cells"][ids[1]]["state"] == "done"
    assert "Traceback" in open(os.path.join(out, failed["dir"], "error.txt")).read()
    # a rerun tries the failed cell again (and only it); the CLI names it and exits non-zero
    assert main(["sweep", "--resume", out, "--no-progress"]) == 1
    text = capsys.readouterr().out
    assert f"failed: {ids[0]}" in text and "1 cell(s) to run, 1 finished already" in text
    assert sw.load_manifest(out)["cells"][ids[0]]["attempts"] == 2


def test_one_process_at_a_time_holds_a_sweep_and_a_killed_holder_leaves_no_lock(tmp_path, capsys):
    out = str(tmp_path / "s")
    sw.plan(out, [({"env_id": ENV, "frames": 1000}, "", "grid")], defaults=TINY)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from otil.experiments.sweep import locked\n"
                               f"with locked({out!r}):\n    print('held', flush=True); time.sleep(600)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        # a second driver could otherwise save a manifest that drops the other's cells: it is refused instead
        for attempt in (lambda: sw.run(out, progress=False),
                        lambda: sw.plan(out, [({"env_id": ENV, "frames": 2000}, "", "grid")], defaults=TINY),
                        lambda: sw.sweep(out, grid=[f"env={ENV}"], frames=1000, defaults=TINY, progress=False)):
            with pytest.raises(sw.SweepError, match=rf"in use by another otil sweep \(pid {holder.pid} on "):
                attempt()
        assert len(sw.load_manifest(out)["cells"]) == 1  # the refused plan wrote nothing
        assert main(["sweep", "--resume", out, "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"otil report {out}" in err and f"otil sweep --resume {out}" in err
    finally:
        holder.kill()  # SIGKILL: no cleanup runs, yet the flock goes with the process
        holder.wait(timeout=60)
    with sw.locked(out), sw.locked(out):  # free again, and re-entrant within one process
        assert sw.load_manifest(out)["cells"]


def test_batch_seeds_groups_the_cells_that_differ_only_in_their_seed():
    cells = {}
    for method in ("otil", "pwil"):
        for seed in (2, 0, 1):
            cells[f"{method}{seed}"] = {"params": {"env_id": ENV, "obs": "states", "method": method, "seed": seed,
                                                  "backbone": None}}
    cells["ddpg0"] = {"params": {"env_id": ENV, "obs": "states", "method": "otil", "seed": 0, "backbone": "ddpg"}}
    cells["ddpg1"] = {"params": {"env_id": ENV, "obs": "states", "method": "otil", "seed": 1, "backbone": "ddpg"}}
    cells["px0"] = {"params": {"env_id": ENV, "obs": "pixels", "method": "otil", "seed": 0, "backbone": None}}
    cells["px1"] = {"params": {"env_id": ENV, "obs": "pixels", "method": "otil", "seed": 1, "backbone": None}}
    units = sw.seed_units([(cid, f"/d/{cid}") for cid in cells], cells)
    assert sorted([cid for cid, _ in u] for u in units) == [
        ["ddpg0", "ddpg1"], ["otil0", "otil1", "otil2"], ["pwil0", "pwil1", "pwil2"], ["px0"], ["px1"]]


def test_a_sweeps_report_prints_the_command_that_plans_the_same_cells(cost_sweep, tmp_path, capsys):
    import shlex

    out, _ = cost_sweep
    md = report_sweep(out, str(tmp_path / "rep"))["markdown"]
    line = next(ln.strip() for ln in md.splitlines() if ln.strip().startswith("otil sweep --out"))
    assert "--agent hidden_dim=32" in line and "--eval-every 1000" in line and "--suite cost" in line
    capsys.readouterr()
    assert main([*shlex.split(line)[1:], "--dry-run"]) == 0  # the printed command, run: the same cells
    planned = [ln.split()[0] for ln in capsys.readouterr().out.splitlines() if ln.startswith("dmc_")]
    assert sorted(planned) == sorted(sw.load_manifest(out)["cells"])


def test_a_dry_run_shows_the_whole_plan_with_times_and_the_cells_that_lack_demos(tmp_path, capsys):
    out = tmp_path / "plan"
    rc = main(["sweep", "--grid", "env=dmc:cartpole_swingup,dmc:hopper_stand", "method=otil,pwil", "seed=0",
               "--frames", "20000", "--agent", "hidden_dim=16", "--dry-run", "--out", str(out), "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0 and not out.exists()  # nothing written
    lines = [line for line in text.splitlines() if "dmc:" in line and "20000" in line]
    assert len(lines) == 4 and sum("MISSING" in line for line in lines) == 2  # hopper's cells, shown all the same
    cart = [line for line in lines if "cartpole" in line]
    assert all("cartpole_swingup.npz" in line and ("s " in line or "min" in line) for line in cart), text
    assert "2 cells ready to run" in text and "2 more once their demos exist" in text
    assert "estimated time, one cell at a time on this machine" in text
    assert "otil expert --env dmc:hopper_stand" in text  # how to make what is missing
    rc = main(["sweep", "--grid", "env=dmc:cartpole_swingup", "seed=0", "--frames", "1000", "--dry-run",
               "--no-estimate", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "estimated time" not in text and "1 cells ready" in text


def test_a_cells_estimate_is_its_frames_at_the_measured_seconds_per_frame():
    from otil.experiments.estimate import format_duration, seconds_per_frame
    from otil.experiments.grid import normalize

    p = normalize({"env_id": "dmc:cartpole_swingup", "frames": 10_000, "agent_overrides": {"hidden_dim": 16}},
                  defaults={}, demos=None, check_demos=False)
    slow = normalize({**p, "agent_overrides": {"hidden_dim": 512, "batch_size": 512}}, defaults={}, demos=None,
                     check_demos=False)
    fast_s, slow_s = seconds_per_frame(p), seconds_per_frame(slow)
    assert 0 < fast_s < slow_s < 1.0  # a wider backbone's update costs more per frame
    assert format_duration(7260) == "2 h 01 min" and format_duration(125) == "2 min" and format_duration(9) == "9 s"
