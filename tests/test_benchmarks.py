"""The benchmark scripts stay runnable: each imports and answers --help (their runs are hours; docs/benchmarks.md)."""

import glob
import importlib.util
import os
import sys

import pytest

BENCH = os.path.join(os.path.dirname(__file__), "..", "benchmarks")
SCRIPTS = sorted(p for p in glob.glob(os.path.join(BENCH, "*.py")) if not os.path.basename(p).startswith("_"))


def _script(name, monkeypatch):
    """benchmarks/<name>.py as a module; the scripts import their shared helpers (_loop, rewards) from there."""
    monkeypatch.syspath_prepend(BENCH)
    spec = importlib.util.spec_from_file_location(f"bench_{name}", os.path.join(BENCH, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("path", SCRIPTS, ids=os.path.basename)
def test_a_benchmark_script_imports_and_answers_help(path, monkeypatch, capsys):
    module = _script(os.path.basename(path)[:-3], monkeypatch)  # not __main__: nothing runs
    monkeypatch.setattr(sys, "argv", [path, "--help"])
    with pytest.raises(SystemExit) as exit_:
        module.main()
    assert exit_.value.code == 0
    assert "usage:" in capsys.readouterr().out


def _fake_run(path, *, frames=None, interrupted=False, checkpoint=False):
    import json

    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, "config.json"), "w") as f:
        f.write("{}")
    if frames is not None:
        with open(os.path.join(path, "summary.json"), "w") as f:
            json.dump({"frames": frames, "interrupted": interrupted}, f)
    if checkpoint:
        open(os.path.join(path, "checkpoint.pt"), "wb").close()


def test_the_long_benchmarks_skip_finished_runs_and_train_shorter_ones_on(tmp_path, monkeypatch):
    """benchmarks/rewards.py and atari.py run for hours across sessions: a run finished at the budget is
    skipped, one finished short of it (a screen's, a smoke run's) or interrupted resumes with the budget,
    one that died before its first checkpoint starts over."""
    import argparse

    rewards, atari = _script("rewards", monkeypatch), _script("atari", monkeypatch)
    a = argparse.Namespace(out=str(tmp_path / "r"), frames=None, hidden_dim=256, lr=3e-4, seed_frames=4000,
                           backbone=None)
    task, budget = "dmc:walker_walk", rewards.TASKS["dmc:walker_walk"][0]
    path = rewards.run_dir(a.out, task, "otil", 0)
    fresh = rewards.command(a, task, "otil", 0)
    assert fresh[1:3] == ["train", "--env"] and fresh[fresh.index("--frames") + 1] == str(budget)
    assert fresh[fresh.index("--demos") + 1].endswith(os.path.join("data", "demos", "walker_walk.npz"))
    a.demos = [f"{task}=old.npz", "dmc:cheetah_run=other.npz"]  # --demos TASK=FILE: an earlier set
    assert rewards.command(a, task, "otil", 0)[fresh.index("--demos") + 1] == "old.npz"
    assert "--demos" not in rewards.command(a, task, "rl", 0)  # the true reward needs none
    assert "--config" not in fresh
    a.config = "states-cpu"  # the recommended state backbone, for the true reward and the imitation alike
    for method in ("rl", "otil"):
        cmd = rewards.command(a, task, method, 0)
        assert cmd[cmd.index("--config") + 1] == "states-cpu"
    warm = rewards.command(a, task, "orca@temporal_ot", 1)  # ORCA from the same seed's TemporalOT run
    assert warm[warm.index("--init-from") + 1] == rewards.run_dir(a.out, task, "temporal_ot", 1)
    assert warm[warm.index("--method") + 1] == "orca" and "--seed-frames" not in warm  # the warm start's own
    assert rewards.jobs_of([task], [1], ["orca@temporal_ot"]) == [(task, "rl", 1), (task, "temporal_ot", 1),
                                                                  (task, "orca@temporal_ot", 1)]
    _fake_run(path, frames=budget)
    assert rewards.command(a, task, "otil", 0) is None
    _fake_run(path, frames=budget // 3, checkpoint=True)
    assert rewards.command(a, task, "otil", 0)[1:] == ["train", "--resume", path, "--frames", str(budget), "--no-progress"]
    _fake_run(path, frames=budget, interrupted=True, checkpoint=True)
    assert rewards.command(a, task, "otil", 0)[2] == "--resume"
    os.remove(os.path.join(path, "checkpoint.pt"))
    os.remove(os.path.join(path, "summary.json"))
    assert rewards.command(a, task, "otil", 0)[-1] == "--overwrite"  # died before its first checkpoint

    b = argparse.Namespace(out=str(tmp_path / "a"), seed=0, seed_frames=80_000, eps_frames=250_000,
                           eval_every=50_000, eval_episodes=3)
    dqn = os.path.join(b.out, "Freeway", "dqn")
    _fake_run(dqn, frames=400_000, checkpoint=True)  # the screen's run, for the curves' 1M
    assert atari._run(b, "Freeway", "dqn", 1_000_000)[1:] == ["rl", "--resume", dqn, "--frames", "1000000",
                                                               "--no-progress"]
    assert atari._run(b, "Freeway", "dqn", 400_000) is None


def test_the_rewards_table_keeps_rows_of_lost_runs_and_the_logs_of_new_ones(tmp_path, monkeypatch, capsys):
    """A session's runs are tabulated into a CSV that already holds earlier sessions' seeds (whose run
    directories are gone): those rows stay, a run on disk replaces its own row, and the new runs' logs
    are copied beside the CSV so that their curves outlive the run directories."""
    import argparse
    import csv
    import json

    rewards = _script("rewards", monkeypatch)
    a = argparse.Namespace(out=str(tmp_path / "out"), frames=None, csv=str(tmp_path / "rows.csv"), plot=None,
                           logs=str(tmp_path / "logs"))
    head = ["task", "method", "seed", "frames", "final_return", "true_reward_return", "ratio"]
    with open(a.csv, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        w.writerow(["finger_spin", "otil", 0, 300000, 507.0, 534.2, 0.949])  # an earlier session's, run gone
        w.writerow(["finger_spin", "otil", 1, 300000, 1.0, 2.0, 0.5])  # stale: its run is on disk again
        w.writerow(["finger_spin", "rl", 2, 300000, 500.0, 500.0, ""])  # the true reward of seed 2, run gone
        # taken against seed 2's true reward of its day (400): the table holds seed 2's row now (500)
        w.writerow(["finger_spin", "sil", 2, 300000, 300.0, 400.0, 0.75])
    for method, seed, final in (("rl", 1, 600.0), ("otil", 1, 540.0), ("otil", 2, 450.0)):
        path = rewards.run_dir(a.out, "dmc:finger_spin", method, seed)
        _fake_run(path, frames=300_000)
        with open(os.path.join(path, "eval.csv"), "w") as f:
            f.write(f"frame,eval_return\n150000,100.0\n300000,{final}\n")
        with open(os.path.join(path, "summary.json"), "w") as f:
            json.dump({"frames": 300_000, "fps": 200.0}, f)
    rewards.table(a)
    with open(a.csv, newline="") as f:
        got = {(r["method"], int(r["seed"])): r for r in csv.DictReader(f)}
    assert sorted(got) == [("otil", 0), ("otil", 1), ("otil", 2), ("rl", 1), ("rl", 2), ("sil", 2)]
    assert float(got[("sil", 2)]["ratio"]) == 0.6 and float(got[("sil", 2)]["true_reward_return"]) == 500.0
    assert float(got[("otil", 0)]["ratio"]) == 0.949 and got[("otil", 0)]["frames_to_90"] == ""
    assert float(got[("otil", 1)]["ratio"]) == 0.9 and float(got[("otil", 1)]["final_return"]) == 540.0
    assert float(got[("otil", 2)]["ratio"]) == 0.9  # against the true-reward row the CSV kept
    assert "kept 3 rows" in capsys.readouterr().out
    assert rewards.plotted(rewards.csv_rows(a.csv)) == ["otil", "sil"]  # every method but the true reward
    # a try outside the named variants (otil-top_k=1) comes after them, not dropped
    assert rewards.plotted([{"method": m} for m in ("otil-top_k=1", "rl", "otil-scale=30", "dac", "otil")]) == \
        ["otil", "dac", "otil-scale=30", "otil-top_k=1"]
    # --plot-also: another table's tasks get their own panels, titled with its label, beside this table's
    extra = [{"task": "walker_walk", "method": "otil"}, {"task": "finger_spin", "method": "sil"}]
    assert [(t, [r["method"] for r in g]) for t, g in rewards.panels(rewards.csv_rows(a.csv), [("shipped", extra)])] == \
        [("finger_spin", ["otil", "otil", "otil", "rl", "rl", "sil"]), ("finger_spin, shipped", ["sil"]),
         ("walker_walk, shipped", ["otil"])]

    # a later session: the CSV's true-reward row stands in for a run the disk lacks; nothing trains again
    started = []
    monkeypatch.setattr(rewards, "_launch", lambda cmd, log: started.append(cmd) or 0)
    a.workers, a.hidden_dim, a.lr, a.seed_frames, a.backbone = 1, 256, 3e-4, 4000, None
    rewards.launch(a, [("dmc:finger_spin", "rl", 2), ("dmc:finger_spin", "otil", 2), ("dmc:finger_spin", "rl", 3)])
    assert rewards.jobs_of(["dmc:finger_spin"], [2], ["rl", "otil"]) == [("dmc:finger_spin", "rl", 2),
                                                                         ("dmc:finger_spin", "otil", 2)]
    assert "rl seed 2: 500.0 from" in capsys.readouterr().out
    assert len(started) == 1 and started[0][started[0].index("--seed") + 1] == "3"
    started.clear()  # a warm start waits for its source, whatever the order it was named in
    rewards.launch(a, [("dmc:finger_spin", "orca@temporal_ot", 5), ("dmc:finger_spin", "temporal_ot", 5)])
    assert [c[c.index("--method") + 1] for c in started] == ["temporal_ot", "orca"]
    logs = os.path.join(a.logs, "finger_spin", "otil_s1")
    assert sorted(os.listdir(logs)) == ["config.json", "eval.csv", "summary.json"]
    assert not os.path.exists(os.path.join(a.logs, "finger_spin", "otil_s0"))


def test_the_atari_curves_take_demos_from_a_kept_expert_without_training_one(tmp_path, monkeypatch):
    import argparse

    atari = _script("atari", monkeypatch)
    launched, called = [], []
    monkeypatch.setattr(atari, "_launch_all", lambda a, runs, workers: launched.extend(runs))
    monkeypatch.setattr(atari.subprocess, "call", lambda cmd: called.append(cmd) or 0)
    a = argparse.Namespace(out=str(tmp_path), game="Freeway", expert="data/experts/Freeway")
    atari.curves(a)
    assert launched == [("Freeway", "otil")]
    assert called[0][1:4] == ["demos", "--expert", "data/experts/Freeway"]
    a.expert, launched[:], called[:] = None, [], []
    atari.curves(a)
    assert launched == [("Freeway", "dqn"), ("Freeway", "otil")]
    assert called[0][3] == os.path.join(str(tmp_path), "Freeway", "dqn")


def test_the_early_phase_table_sets_the_reward_per_step_beside_alpha_times_entropy(tmp_path, monkeypatch):
    from torch.utils.tensorboard import SummaryWriter

    early = _script("early_phase", monkeypatch)
    run = tmp_path / "group" / "seed_0"
    os.makedirs(run / "tb")
    with open(run / "train.csv", "w") as f:  # 4 episodes of 500 steps, 1000 frames each
        f.write("frame,step,episode,true_return,imitation_return,length,wall_time,fps\n")
        for i, imitation in enumerate([-5.0, -10.0, -20.0, -40.0]):
            f.write(f"{1000 * (i + 1)},{500 * (i + 1)},{i},{10 * i},{imitation},500,1.0,1.0\n")
    writer = SummaryWriter(str(run / "tb"))
    for frame, alpha, entropy in ((1000, 0.1, 0.5), (2000, 0.1, 0.3), (3000, 0.05, -1.0), (4000, 0.05, -1.0)):
        writer.add_scalar("agent/alpha", alpha, frame)
        writer.add_scalar("agent/entropy", entropy, frame)
        writer.add_scalar("agent/q", 1.0, frame)
    writer.close()
    assert early.run_dirs([str(tmp_path / "group")]) == [str(run)]
    rows = early.table(str(run), window=2000, until=4000)
    assert [r["frames"] for r in rows] == [2000, 4000]
    assert rows[0]["reward_per_step"] == pytest.approx(-7.5 / 500) and rows[1]["reward_per_step"] == pytest.approx(-30 / 500)
    assert rows[0]["alpha_h"] == pytest.approx(0.1 * 0.4) and rows[1]["alpha_h"] == pytest.approx(-0.05)
    assert rows[0]["ratio"] == pytest.approx((-7.5 / 500) / 0.04, rel=1e-5)
    assert rows[1]["true_return"] == pytest.approx(25.0) and rows[1]["imitation_return"] == pytest.approx(-30.0)


def _offline_grid(tmp_path, monkeypatch):
    """benchmarks/offline_compare.py, and a grid directory whose suite is made (a small medium-replay set):
    only the labelling and learning remain."""
    from tests.offline.test_label import _dataset

    grid = _script("offline_compare", monkeypatch)
    ddir = tmp_path / "datasets" / "cartpole_swingup"
    ddir.mkdir(parents=True)
    (ddir / "suite.json").write_text("{}")
    _dataset(str(ddir / "medium_replay.hdf5"), episodes=5, T=40)
    return grid, ddir


def test_the_offline_grid_puts_each_labellings_screen_beside_its_learners_return(tmp_path, monkeypatch, capsys):
    """benchmarks/offline_compare.py labels a suite's dataset with each preset, trains a learner per labelling
    and seed, and writes the ratios to the true rewards with the labels' rank correlations from the label
    record (the screen otil label prints) into one CSV and one plot."""
    import csv
    import json

    import otil.offline.run as offline_run
    from otil.offline.label import label_record
    grid, ddir = _offline_grid(tmp_path, monkeypatch)
    finals = {"true": 200.0, "otr": 180.0, "otil": 50.0}

    def fake_offline(*, dataset, out, **kw):
        name = os.path.basename(os.path.dirname(out)).rsplit("_d", 1)[0]
        os.makedirs(out)
        summary = {"final_eval_return": finals[name], "interrupted": False}
        with open(os.path.join(out, "summary.json"), "w") as f:
            json.dump(summary, f)
        return summary

    monkeypatch.setattr(offline_run, "offline", fake_offline)
    assert grid.main(["--out", str(tmp_path), "--tasks", "cartpole_swingup", "--presets", "otr", "otil",
                      "--demos", "1", "--seeds", "0"]) == 0
    with open(tmp_path / "offline_compare.csv") as f:
        rows = {r["labeller"]: r for r in csv.DictReader(f)}
    assert float(rows["otr"]["ratio_to_true_rewards"]) == pytest.approx(0.9)
    for preset in ("otr", "otil"):
        agree = label_record(str(ddir / f"medium_replay_{preset}_d1.hdf5"))["agreement_with_true_rewards"]
        assert float(rows[preset]["rho_episode_return"]) == pytest.approx(agree["per_episode_return"])
        assert float(rows[preset]["rho_step"]) == pytest.approx(agree["per_step"])
    assert os.path.getsize(tmp_path / "offline_compare.png") > 0
    assert grid.main(["--out", str(tmp_path), "--tasks", "cartpole_swingup", "--presets", "otr", "otil",
                      "--demos", "1", "--seeds", "0"]) == 0  # finished runs and labellings are kept, not redone


def test_the_offline_grid_stops_cleanly_when_a_run_is_interrupted(tmp_path, monkeypatch, capsys):
    """A learner stopped by Ctrl-C or SIGTERM returns an interrupted summary without a final return: the grid
    says how to continue and exits 130 instead of failing on the missing number."""
    import json

    import otil.offline.run as offline_run

    grid, ddir = _offline_grid(tmp_path, monkeypatch)

    def stopped_offline(*, dataset, out, **kw):
        os.makedirs(out)
        summary = {"final_eval_return": None, "interrupted": True}
        with open(os.path.join(out, "summary.json"), "w") as f:
            json.dump(summary, f)
        return summary

    monkeypatch.setattr(offline_run, "offline", stopped_offline)
    assert grid.main(["--out", str(tmp_path), "--tasks", "cartpole_swingup", "--presets", "otr",
                      "--demos", "1", "--seeds", "0"]) == 130
    assert "rerun the same command to continue" in capsys.readouterr().out


def test_the_offline_grid_leaves_a_run_that_another_grid_process_is_writing_to_it(tmp_path, monkeypatch, capsys):
    """Two grid processes on one --out (disjoint --presets, two cores) both reach the true rewards' runs: the one
    that finds a run locked by the other skips it and goes on, rather than failing or writing it twice."""
    import csv
    import json
    import multiprocessing

    import otil.offline.run as offline_run
    from otil.train.rundir import claim

    grid, _ = _offline_grid(tmp_path, monkeypatch)
    trained = []

    def fake_offline(*, dataset, out, **kw):
        with claim(out):  # as the learner: the run directory's lock first
            trained.append(out)
            os.makedirs(out, exist_ok=True)
            summary = {"final_eval_return": 180.0, "interrupted": False}
            with open(os.path.join(out, "summary.json"), "w") as f:
                json.dump(summary, f)
        return summary

    monkeypatch.setattr(offline_run, "offline", fake_offline)
    true_run = tmp_path / "runs" / "cartpole_swingup" / "medium_replay" / "true_d0" / "seed_0"
    true_run.mkdir(parents=True)
    ctx = multiprocessing.get_context("fork")
    held, release = ctx.Event(), ctx.Event()
    other = ctx.Process(target=_hold_run_lock, args=(str(true_run), held, release))
    other.start()
    try:
        assert held.wait(30)
        assert grid.main(["--out", str(tmp_path), "--tasks", "cartpole_swingup", "--presets", "otr",
                          "--demos", "1", "--seeds", "0"]) == 0
    finally:
        release.set()
        other.join(30)
    assert "is being run by another process: skipped" in capsys.readouterr().out
    assert [os.path.basename(os.path.dirname(t)) for t in trained] == ["otr_d1"]  # the true run was left alone
    with open(tmp_path / "offline_compare.csv") as f:
        rows = {r["labeller"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"otr"}


def _hold_run_lock(run, held, release):
    """Another grid process, writing ``run``: holds its lock until ``release``."""
    from otil.train.rundir import claim

    with claim(run):
        held.set()
        release.wait(60)


def test_the_offline_grid_reports_its_finished_runs_over_the_seeds_both_sides_have(tmp_path, monkeypatch, capsys):
    """--report labels and trains nothing: it tables the finished runs, leaves out a labelling without one and
    takes each ratio over the seeds the labelling and IQL on the true rewards share."""
    import csv
    import json

    import otil.offline.run as offline_run

    grid, ddir = _offline_grid(tmp_path, monkeypatch)

    def fake_offline(*, dataset, out, **kw):
        os.makedirs(out)
        summary = {"final_eval_return": {"true": 200.0, "otr": 180.0}[out.split(os.sep)[-2].rsplit("_d", 1)[0]],
                   "updates": 500, "interrupted": False}
        with open(os.path.join(out, "summary.json"), "w") as f:
            json.dump(summary, f)
        return summary

    monkeypatch.setattr(offline_run, "offline", fake_offline)
    args = ["--out", str(tmp_path), "--tasks", "cartpole_swingup", "--demos", "1"]
    assert grid.main([*args, "--presets", "otr", "--seeds", "0"]) == 0
    seed1 = tmp_path / "runs" / "cartpole_swingup" / "medium_replay" / "true_d0" / "seed_1"
    seed1.mkdir()
    (seed1 / "summary.json").write_text(json.dumps({"final_eval_return": 100.0, "updates": 500}))

    def no_training(**kw):
        raise AssertionError("--report trained")

    monkeypatch.setattr(offline_run, "offline", no_training)
    plotted = {}
    monkeypatch.setattr(grid, "plot", lambda rows, dots, path: plotted.update(
        {r["labeller"]: d for r, d in zip(rows, dots)}))
    assert grid.main([*args, "--presets", "otr", "otil", "--seeds", "0", "1", "--report"]) == 0
    # the plot's dots: each seed's final over the true rewards' mean on the shared seeds; their mean is the ratio
    assert plotted["true"] == pytest.approx([200 / 150, 100 / 150]) and plotted["otr"] == pytest.approx([0.9])
    with open(tmp_path / "offline_compare.csv") as f:
        rows = {r["labeller"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"true", "otr"}  # otil was never labelled: left out, not labelled now
    assert not (ddir / "medium_replay_otil_d1.hdf5").exists()
    assert rows["true"]["seeds"] == "2" and float(rows["true"]["mean_final_return"]) == pytest.approx(150.0)
    assert rows["otr"]["seeds"] == "1" and float(rows["otr"]["ratio_to_true_rewards"]) == pytest.approx(0.9)
    assert rows["otr"]["updates"] == "500"
    assert grid.main(["--out", str(tmp_path / "empty"), "--tasks", "cartpole_swingup", "--report"]) == 1
    assert "no finished run" in capsys.readouterr().out
