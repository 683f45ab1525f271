"""otil dataset: a saved agent's episodes, an rl run's replay, mixes, and what each file records."""

import csv
import json
import os

import numpy as np
import pytest

from otil.offline import DatasetError
from otil.offline.datasets import read_hdf5
from otil.offline.make import mix_datasets, policy_dataset, replay_dataset

EXPERT = os.path.join(os.path.dirname(__file__), "..", "..", "data", "experts", "cartpole_swingup")


@pytest.fixture(scope="module")
def rl_run(tmp_path_factory):
    """A 3000-frame true-reward run (3 episodes of 500 steps at repeat 2; random actions, no updates)."""
    from otil.train.run import rl

    out = str(tmp_path_factory.mktemp("rl") / "run")
    rl(env_id="dmc:cartpole_swingup", out=out, frames=3000, hidden_dim=32, eval_every=3000, eval_episodes=1,
       checkpoint_every=3000, progress=False)
    return out


def test_a_policy_dataset_holds_the_agents_episodes_with_true_rewards(tmp_path):
    out = str(tmp_path / "e.hdf5")
    res = policy_dataset(run=EXPERT, out=out, episodes=2, progress=False)
    eps, attrs = read_hdf5(out)
    assert len(eps) == 2 and all(len(e) == 500 and e.observations.shape == (501, 5) for e in eps)
    assert attrs["env_id"] == "dmc:cartpole_swingup" and attrs["action_repeat"] == 2
    rec = json.loads(attrs["otil_dataset"])
    assert rec["kind"] == "policy" and rec["source"]["policy"] == "stochastic" and rec["transitions"] == 1000
    for e in eps:
        np.testing.assert_array_equal(e.infos["true_reward"], e.rewards)
        assert not e.terminated and np.all(np.abs(e.actions) <= 1)
    assert res["mean_return"] > 700  # the expert's (about 860), its stochastic policy included
    from otil.data.shipped import SHIPPED_DEMOS
    from otil.offline import label_dataset

    label_dataset(out, demos=SHIPPED_DEMOS, out=str(tmp_path / "otr.hdf5"), progress=False)  # an otil file labels
    assert read_hdf5(str(tmp_path / "otr.hdf5"))[1]["action_repeat"] == 2
    det = str(tmp_path / "n.hdf5")
    policy_dataset(run=EXPERT, out=det, episodes=1, noise=0.0, progress=False)
    again = str(tmp_path / "n2.hdf5")
    policy_dataset(run=EXPERT, out=again, episodes=1, noise=0.0, progress=False)
    np.testing.assert_array_equal(read_hdf5(det)[0][0].actions, read_hdf5(again)[0][0].actions)  # seeded
    assert not np.array_equal(read_hdf5(det)[0][0].actions, eps[0].actions)  # noise 0: the mean, not a sample
    with pytest.raises(DatasetError, match="already exists; pass --overwrite"):
        policy_dataset(run=EXPERT, out=out, episodes=1, progress=False)


def test_a_replay_dataset_is_the_runs_episodes_in_order(rl_run, tmp_path):
    out = str(tmp_path / "r.hdf5")
    res = replay_dataset(run=rl_run, out=out)
    eps, attrs = read_hdf5(out)
    with open(os.path.join(rl_run, "train.csv")) as f:
        train = list(csv.DictReader(f))
    assert res["episodes"] == len(train) == 3 and [len(e) for e in eps] == [int(r["length"]) for r in train]
    np.testing.assert_allclose([e.rewards.sum() for e in eps], [float(r["true_return"]) for r in train], rtol=1e-5)
    import h5py

    with h5py.File(out) as f:  # within an episode, a step's next observation is the following step's observation
        obs, nxt, tout = np.asarray(f["observations"]), np.asarray(f["next_observations"]), np.asarray(f["timeouts"])
    inner = ~tout[:-1]
    np.testing.assert_array_equal(nxt[:-1][inner], obs[1:][inner])
    assert attrs["env_id"] == "dmc:cartpole_swingup" and attrs["action_repeat"] == 2


def test_mixes_and_refusals(rl_run, tmp_path):
    a, b = str(tmp_path / "a.hdf5"), str(tmp_path / "b.hdf5")
    policy_dataset(run=EXPERT, out=a, episodes=1, progress=False)
    replay_dataset(run=rl_run, out=b)
    res = mix_datasets(sources=[a, b], out=str(tmp_path / "ab.hdf5"))
    assert res["episodes"] == 4 and res["kind"] == "mix"
    got, _ = read_hdf5(str(tmp_path / "ab.hdf5"))
    np.testing.assert_array_equal(got[0].observations, read_hdf5(a)[0][0].observations)
    other = str(tmp_path / "other.hdf5")
    from otil.offline.datasets import write_hdf5

    write_hdf5(other, got[:1], attrs={"env_id": "dmc:walker_walk", "action_repeat": 2})
    with pytest.raises(DatasetError, match="one environment and action repeat"):
        mix_datasets(sources=[a, other], out=str(tmp_path / "x.hdf5"))
    with pytest.raises(DatasetError, match="at least two"):
        mix_datasets(sources=[a], out=str(tmp_path / "x.hdf5"))
    with pytest.raises(DatasetError, match=r"\.hdf5 files"):
        mix_datasets(sources=[a, b], out=str(tmp_path / "x.npz"))
    with pytest.raises(DatasetError, match="no checkpoint.pt"):
        replay_dataset(run=EXPERT, out=str(tmp_path / "x.hdf5"))


def test_otil_dataset_on_the_command_line(rl_run, tmp_path, capsys):
    from otil.cli import main

    out = str(tmp_path / "p.hdf5")
    assert main(["dataset", "policy", "--run", EXPERT, "--episodes", "1", "--out", out, "--no-progress"]) == 0
    assert "1 episodes, 500 transitions, mean return" in capsys.readouterr().out
    assert main(["dataset", "replay", "--run", rl_run, "--out", str(tmp_path / "r.hdf5")]) == 0
    assert main(["dataset", "mix", out, str(tmp_path / "r.hdf5"), "--out", str(tmp_path / "m.hdf5")]) == 0
    with pytest.raises(SystemExit) as e:
        main(["dataset", "policy", "--out", out])
    assert e.value.code == 2 and "policy needs --run" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["dataset", "suite", "--out", str(tmp_path / "s")])
    assert "suite needs --env, --expert" in capsys.readouterr().err


def test_minari_copies_carry_their_environment_through_labelling_to_offline(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    pytest.importorskip("torchrl")
    from otil.data.shipped import SHIPPED_DEMOS
    from otil.offline import label_dataset
    from otil.offline.datasets import read_dataset
    from otil.offline.run import offline

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    policy_dataset(run=EXPERT, out=str(tmp_path / "e.hdf5"), episodes=1, progress=False,
                   minari_id="otiltest/cartpole/expert-v0")
    eps, meta = read_dataset("otiltest/cartpole/expert-v0")
    assert meta == {"env_id": "dmc:cartpole_swingup", "action_repeat": 2}
    np.testing.assert_allclose(eps[0].observations, read_hdf5(str(tmp_path / "e.hdf5"))[0][0].observations)
    label_dataset("otiltest/cartpole/expert-v0", demos=SHIPPED_DEMOS, out="otiltest/cartpole/expert-otr-v0",
                  progress=False)
    assert read_dataset("otiltest/cartpole/expert-otr-v0")[1] == meta
    s = offline(dataset="otiltest/cartpole/expert-otr-v0", out=str(tmp_path / "run"), algo="td3bc", updates=4,
                eval_every=4, eval_episodes=1, progress=False)  # no --env: the dataset says
    assert s["updates"] == 4
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["args"]["env_id"] == "dmc:cartpole_swingup" and cfg["dataset"]["minari_id"] == "otiltest/cartpole/expert-otr-v0"
    assert cfg["dataset"]["label"]["preset"] == "otr" and cfg["method"] == "td3bc on otr (10 demos)"
    with pytest.raises(DatasetError, match="exists"):
        policy_dataset(run=EXPERT, out=str(tmp_path / "e2.hdf5"), episodes=1, progress=False,
                       minari_id="otiltest/cartpole/expert-v0")
    assert not (tmp_path / "e2.hdf5").exists()  # refused before any work


def test_a_suite_is_four_datasets_from_one_command(tmp_path):
    from otil.offline.make import make_suite

    out = str(tmp_path / "suite")
    man = make_suite(env_id="dmc:cartpole_swingup", expert=EXPERT, out=out, medium_frames=2000, episodes=1,
                     eval_every=2000, progress=False)  # 2000 frames: random play only (4000 seed frames), enough to check the plumbing
    assert set(man["datasets"]) == {"medium", "medium_replay", "expert", "medium_expert"}
    assert [man["datasets"][k]["episodes"] for k in ("medium", "medium_replay", "expert", "medium_expert")] == [1, 2, 1, 2]
    assert man["datasets"]["expert"]["mean_return"] > 5 * man["datasets"]["medium"]["mean_return"]
    assert json.load(open(os.path.join(out, "suite.json")))["medium_sac"]["hidden_dim"] == 256
    with pytest.raises(DatasetError, match="exist; pass --overwrite"):
        make_suite(env_id="dmc:cartpole_swingup", expert=EXPERT, out=out, medium_frames=2000, episodes=1,
                   progress=False)
    with pytest.raises(DatasetError, match="an expert of dmc:cartpole_swingup, not of dmc:walker_walk"):
        make_suite(env_id="dmc:walker_walk", expert=EXPERT, out=str(tmp_path / "w"), progress=False)
