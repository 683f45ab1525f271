"""otil offline: run directories, resume, dataset checks, evaluation in the real environment, the command line."""

import csv
import json
import os
import signal

import h5py
import numpy as np
import pytest
import torch

pytest.importorskip("torchrl")

from otil.offline import DatasetError  # noqa: E402
from otil.offline.datasets import Episode, read_hdf5, write_hdf5  # noqa: E402
from otil.offline.learners import OfflineLearner  # noqa: E402
from otil.offline.run import OfflineData, offline  # noqa: E402
from otil.train.rundir import RunDirError  # noqa: E402

ENV = "dmc:cartpole_swingup"
EXPERT = os.path.join(os.path.dirname(__file__), "..", "..", "data", "experts", "cartpole_swingup")


def _dataset(path, *, episodes=3, T=50, seed=0, env_id=ENV, obs_dim=5, true_scale=1.0, labelled=0.5):
    """Random-action episodes written as otil writes them (env_id and repeat recorded); ``rewards`` are a
    label (constant ``labelled``), ``infos/true_reward`` the true ones."""
    rng = np.random.default_rng(seed)
    eps = [Episode(observations=rng.normal(size=(T + 1, obs_dim)).astype(np.float32),
                   actions=rng.uniform(-1, 1, (T, 1)).astype(np.float32),
                   rewards=np.full(T, labelled, np.float32), infos={"true_reward": true_scale * rng.random(T).astype(np.float32)})
           for _ in range(episodes)]
    write_hdf5(path, eps, attrs={"env_id": env_id, "action_repeat": 8})
    return eps


def _run(tmp_path, name="run", **kw):
    args = dict(dataset=str(tmp_path / "d.hdf5"), out=str(tmp_path / name), algo="td3bc", updates=30, eval_every=10,
                eval_episodes=1, checkpoint_every=10, log_every=5, progress=False)
    return offline(**{**args, **kw})


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_a_run_writes_otil_trains_files_and_evaluates_in_the_environment(tmp_path):
    _dataset(str(tmp_path / "d.hdf5"))
    s = _run(tmp_path)
    out = tmp_path / "run"
    assert not s["interrupted"] and s["updates"] == 30 and np.isfinite(s["final_eval_return"])
    for name in ("config.json", "eval.csv", "train.csv", "checkpoint.pt", "agent.pt", "summary.json", "tb"):
        assert (out / name).exists(), name
    rows = _rows(out / "eval.csv")
    assert [int(r["frame"]) for r in rows] == [0, 10, 20, 30]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["command"] == "offline" and cfg["x_unit"] == "gradient updates" and cfg["args"]["action_repeat"] == 8
    assert len(cfg["dataset"]["sha256"]) == 64 and cfg["dataset"]["transitions"] == 150
    # cartpole_swingup at repeat 8 lasts 125 agent steps: the evaluation ran in the real environment
    assert 0 <= s["final_eval_return"] <= 125
    with pytest.raises(RunDirError, match="already holds a run"):
        _run(tmp_path)
    from otil.experiments.runs import find_runs

    (run,) = find_runs([str(out)])
    assert run.method == "td3bc on the file's rewards" and list(run.frames) == [0, 10, 20, 30]
    from otil.experiments.plots import curves_figure

    assert run.x_unit == "gradient updates" and curves_figure([run]).axes[0].get_xlabel() == "gradient updates"


def test_runs_are_named_by_the_rewards_they_learnt_from(tmp_path):
    from otil.data import load_demos
    from otil.data.shipped import SHIPPED_DEMOS
    from otil.offline import label_dataset

    _dataset(str(tmp_path / "raw.hdf5"))
    label_dataset(str(tmp_path / "raw.hdf5"), demos=SHIPPED_DEMOS, out=str(tmp_path / "d.hdf5"),
                  overrides={"num_demos": 1}, progress=False)
    _run(tmp_path, updates=2, eval_every=2)
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["method"] == "td3bc on otr (1 demo)"
    assert cfg["demos"]["mean_return"] == pytest.approx(float(load_demos(SHIPPED_DEMOS).returns[0]))
    from otil.experiments.runs import find_runs

    (run,) = find_runs([str(tmp_path / "run")])
    assert run.expert_return == pytest.approx(cfg["demos"]["mean_return"]) and run.score(run.final) is not None


def test_learning_uses_the_labels_never_the_true_rewards(tmp_path):
    eps = _dataset(str(tmp_path / "d.hdf5"), labelled=0.25, true_scale=7.0)
    got, _ = read_hdf5(str(tmp_path / "d.hdf5"))
    data = OfflineData.from_episodes(got, reward_scale="none")
    assert np.all(data.reward == 0.25)
    np.testing.assert_allclose(data.true_returns, [e.infos["true_reward"].sum() for e in eps], rtol=1e-5)
    scaled = OfflineData.from_episodes(got, reward_scale="returns")  # every return equal: no range to scale by
    assert scaled.reward_scale == 1.0
    got[0].rewards = got[0].rewards * 3  # returns 37.5 and 12.5: 1000 / 25
    assert OfflineData.from_episodes(got, reward_scale="returns").reward_scale == pytest.approx(40.0)


class Killed(BaseException):
    """A SIGKILL: the process ends where it is, no checkpoint and no summary written."""


@pytest.mark.parametrize("how", ["sigint", "sigkill"])
def test_interrupted_and_resumed_equals_one_straight_run(tmp_path, monkeypatch, how):
    _dataset(str(tmp_path / "d.hdf5"))
    straight = _run(tmp_path, "straight", eval_every=5)
    update = OfflineLearner.update

    def stop_at_17(self, batch):
        out = update(self, batch)
        if self.updates == 17:
            if how == "sigkill":  # between checkpoints (10 and 20): rows 15 and beyond must go on resume
                raise Killed
            signal.raise_signal(signal.SIGINT)  # Ctrl-C: the run saves a checkpoint and stops
        return out

    monkeypatch.setattr(OfflineLearner, "update", stop_at_17)
    if how == "sigkill":
        with pytest.raises(Killed):
            _run(tmp_path, "stopped", eval_every=5)
        assert [r["frame"] for r in _rows(tmp_path / "stopped" / "eval.csv")] == ["0", "5", "10", "15"]
    else:
        s = _run(tmp_path, "stopped", eval_every=5)
        assert s["interrupted"] and s["updates"] == 17 and not (tmp_path / "stopped" / "agent.pt").exists()
    monkeypatch.setattr(OfflineLearner, "update", update)
    s2 = offline(dataset=str(tmp_path / "d.hdf5"), out=str(tmp_path / "stopped"), updates=30, resume=True,
                 progress=False)
    assert s2["updates"] == 30 and not s2["interrupted"]
    a, b = _rows(tmp_path / "straight" / "eval.csv"), _rows(tmp_path / "stopped" / "eval.csv")
    assert [r["frame"] for r in a] == [r["frame"] for r in b]  # no gap, no duplicate row
    np.testing.assert_allclose([float(r["eval_return"]) for r in a], [float(r["eval_return"]) for r in b], rtol=1e-5)
    wa = torch.load(tmp_path / "straight" / "agent.pt", weights_only=True)["loss"]
    wb = torch.load(tmp_path / "stopped" / "agent.pt", weights_only=True)["loss"]
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], msg=k)
    assert straight["final_eval_return"] == pytest.approx(s2["final_eval_return"], rel=1e-5)
    # a finished run given a larger budget trains further
    s3 = offline(dataset=str(tmp_path / "d.hdf5"), out=str(tmp_path / "stopped"), updates=40, resume=True,
                 progress=False)
    assert s3["updates"] == 40 and [r["frame"] for r in _rows(tmp_path / "stopped" / "eval.csv")][-4:] == ["25", "30", "35", "40"]
    assert json.loads((tmp_path / "stopped" / "config.json").read_text())["args"]["updates"] == 40


def test_bad_datasets_are_refused_by_name(tmp_path):
    d = str(tmp_path / "d.hdf5")
    _dataset(d, obs_dim=7)
    with pytest.raises(DatasetError, match=r"observations are shaped \(7,\), the environment's \(5,\)"):
        _run(tmp_path)
    _dataset(d, env_id="dmc:walker_walk", obs_dim=24)
    with pytest.raises(DatasetError, match="a dataset of dmc:walker_walk, not of dmc:cartpole_swingup"):
        _run(tmp_path, env_id=ENV)
    eps = _dataset(d)
    eps[0].actions[3] = 4.0
    write_hdf5(d, eps, attrs={"env_id": ENV})
    with pytest.raises(DatasetError, match="outside the environment's bounds"):
        _run(tmp_path)
    eps[0].actions[3] = 0.0
    eps[1].observations[2, 1] = np.nan
    write_hdf5(d, eps, attrs={})
    with pytest.raises(DatasetError, match="does not say which environment"):
        _run(tmp_path)
    with pytest.raises(DatasetError, match="observations hold NaN"):
        _run(tmp_path, env_id=ENV)
    with h5py.File(d, "w") as f:
        f["observations"] = np.zeros((4, 5), np.float32)
    with pytest.raises(DatasetError, match="no actions, rewards"):
        _run(tmp_path, env_id=ENV)
    assert not (tmp_path / "run" / "config.json").exists()  # nothing written for a refused dataset


def test_resume_refuses_a_dataset_that_changed(tmp_path):
    _dataset(str(tmp_path / "d.hdf5"))
    _run(tmp_path, updates=10)
    _dataset(str(tmp_path / "d.hdf5"), seed=1)
    with pytest.raises(DatasetError, match="changed since"):
        offline(dataset="", out=str(tmp_path / "run"), updates=20, resume=True, progress=False)


def test_otil_offline_on_the_command_line(tmp_path, capsys):
    from otil.cli import main

    _dataset(str(tmp_path / "d.hdf5"))
    with pytest.raises(SystemExit) as e:
        main(["offline", "--out", str(tmp_path / "x")])
    assert e.value.code == 2 and "--dataset" in capsys.readouterr().err
    rc = main(["offline", "--dataset", str(tmp_path / "d.hdf5"), "--out", str(tmp_path / "cli"), "--algo", "iql",
               "--updates", "20", "--eval-every", "10", "--eval-episodes", "1", "--agent", "expectile=0.9",
               "--no-progress"])
    captured = capsys.readouterr()
    assert rc == 0 and "after 20 updates" in captured.out and "update 10/20  eval return" in captured.err
    cfg = json.loads((tmp_path / "cli" / "config.json").read_text())
    assert cfg["agent_config"]["expectile"] == 0.9 and cfg["agent"] == "iql"
    assert main(["offline", "--dataset", str(tmp_path / "d.hdf5"), "--out", str(tmp_path / "y"),
                 "--agent", "alpha=3"]) == 2
    assert "iql has no setting alpha" in capsys.readouterr().err
    assert main(["offline", "--resume", str(tmp_path / "cli"), "--updates", "30", "--no-progress"]) == 0
    assert os.path.exists(tmp_path / "cli" / "agent.pt")
    capsys.readouterr()
    assert main(["eval", "--run", str(tmp_path / "cli"), "--episodes", "1"]) == 0  # otil eval reads offline runs
    assert "dmc:cartpole_swingup: true return" in capsys.readouterr().out


@pytest.mark.slow
def test_iql_on_a_small_expert_dataset_improves_over_its_first_evaluation(tmp_path):
    """A small IQL run (600 updates) on 5 episodes of the shipped cartpole expert and its noisy copy."""
    from otil.offline.make import mix_datasets, policy_dataset

    expert = EXPERT
    policy_dataset(run=expert, out=str(tmp_path / "e.hdf5"), episodes=3, progress=False)
    policy_dataset(run=expert, out=str(tmp_path / "n.hdf5"), episodes=2, noise=1.0, seed=5, progress=False)
    mix_datasets(sources=[str(tmp_path / "e.hdf5"), str(tmp_path / "n.hdf5")], out=str(tmp_path / "d.hdf5"))
    s = offline(dataset=str(tmp_path / "d.hdf5"), out=str(tmp_path / "iql"), algo="iql", updates=600,
                eval_every=300, eval_episodes=2, checkpoint_every=600, progress=False)
    rows = _rows(tmp_path / "iql" / "eval.csv")
    first, last = float(rows[0]["eval_return"]), s["final_eval_return"]
    assert last > first + 100, (first, last)  # 29 -> 178 here (random play: about 27)
