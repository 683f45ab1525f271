"""otil label: a dataset's episodes scored by a preset against demos, exactly as the online rewarder scores them."""

import json
import pickle

import h5py
import numpy as np
import pytest

from otil.data import load_demos
from otil.data.shipped import SHIPPED_DEMOS
from otil.offline import DatasetError, label_dataset
from otil.offline.datasets import read_hdf5
from otil.offline.label import label_record
from otil.rewards import make_rewarder


def _dataset(path, *, episodes=4, T=60, seed=0, next_obs=True):
    """A D4RL-style file of noisy copies of the shipped cartpole demos (5-d states), cut to T steps."""
    demos = load_demos(SHIPPED_DEMOS)
    rng = np.random.default_rng(seed)
    obs, nxt, act, rew, term, tout = [], [], [], [], [], []
    for i in range(episodes):
        o = demos.observations[i % len(demos)][: T + 1] + 0.1 * (i + 1) * rng.normal(size=(T + 1, 5)).astype(np.float32)
        obs.append(o[:-1]), nxt.append(o[1:]), act.append(rng.uniform(-1, 1, (T, 1)).astype(np.float32))
        rew.append(rng.random(T).astype(np.float32))
        term.append(np.zeros(T, bool)), tout.append(np.arange(T) == T - 1)
    with h5py.File(path, "w") as f:
        f["observations"], f["actions"], f["rewards"] = np.concatenate(obs), np.concatenate(act), np.concatenate(rew)
        f["terminals"], f["timeouts"] = np.concatenate(term), np.concatenate(tout)
        if next_obs:
            f["next_observations"] = np.concatenate(nxt)
    return [np.concatenate([o, n[-1:]]) for o, n in zip(obs, nxt)], rew


@pytest.mark.parametrize("preset", ["otr", "otil"])
def test_labels_are_the_online_rewarders_on_the_same_episodes(tmp_path, preset):
    src, out = str(tmp_path / "medium.hdf5"), str(tmp_path / "labelled.hdf5")
    episodes, true = _dataset(src)
    res = label_dataset(src, demos=SHIPPED_DEMOS, out=out, preset=preset, progress=False)
    assert res["episodes"] == 4 and res["steps"] == 240 and res["steps_per_s"] > 0
    online = make_rewarder(preset, load_demos(SHIPPED_DEMOS))  # fed the episodes in the dataset's order
    got, _ = read_hdf5(out)
    for ep, obs, r in zip(got, episodes, true):
        np.testing.assert_allclose(ep.rewards, online(obs[1:]), rtol=1e-6)  # o_{t+1} scores transition t
        np.testing.assert_array_equal(ep.infos["true_reward"], r)  # the true rewards, kept beside
        np.testing.assert_array_equal(ep.observations, obs)
    record = label_record(out)
    assert record["preset"] == preset and record["demos"]["num_demos"] == 10 and len(record["demos"]["sha256"]) == 64
    assert record["rewarder"]["solver"] == ("sinkhorn_log" if preset == "otr" else "sinkhorn")
    with pytest.raises(DatasetError, match="already exists; pass --overwrite"):
        label_dataset(src, demos=SHIPPED_DEMOS, out=out, progress=False)
    # labelling a labelled file again keeps the first, true rewards
    again = str(tmp_path / "again.hdf5")
    label_dataset(out, demos=SHIPPED_DEMOS, out=again, preset="otr", progress=False)
    np.testing.assert_array_equal(read_hdf5(again)[0][0].infos["true_reward"], true[0])


def test_a_file_without_next_observations_takes_the_following_row(tmp_path):
    src = str(tmp_path / "d.hdf5")
    episodes, _ = _dataset(src, episodes=2, T=30, next_obs=False)
    got, _ = read_hdf5(src)
    # episode 0 ends at a timeout and episode 1 starts on the next row: its next observation is that row
    assert len(got[0]) == 30 and np.array_equal(got[0].observations[:30], episodes[0][:30])
    assert len(got[-1]) == 29  # the file's last step has no next observation: dropped


def test_bad_datasets_and_demos_are_refused_by_name(tmp_path):
    bad = str(tmp_path / "bad.hdf5")
    with h5py.File(bad, "w") as f:
        f["observations"] = np.zeros((5, 5), np.float32)
    with pytest.raises(DatasetError, match="not a D4RL-style dataset: no actions, rewards"):
        label_dataset(bad, demos=SHIPPED_DEMOS, out=str(tmp_path / "o.hdf5"), progress=False)
    src = str(tmp_path / "d.hdf5")
    _dataset(src, episodes=1, T=20)
    with h5py.File(src, "a") as f:  # another task's observations: 7-d
        for k in ("observations", "next_observations"):
            del f[k]
            f[k] = np.zeros((20, 7), np.float32)
    with pytest.raises(DatasetError, match=r"shaped \(7,\), the demos' \(5,\): demos of another task"):
        label_dataset(src, demos=SHIPPED_DEMOS, out=str(tmp_path / "o.hdf5"), progress=False)
    with pytest.raises(DatasetError, match="must be of one kind"):
        label_dataset(src, demos=SHIPPED_DEMOS, out="otil/x-v0", progress=False)


class _Boom:
    def __reduce__(self):
        return (exec, ("import builtins; builtins.OTIL_PWNED = True",))


def test_a_crafted_dataset_file_runs_no_code(tmp_path):
    import builtins

    src = str(tmp_path / "crafted.hdf5")
    _dataset(src, episodes=2, T=20)
    payload = np.void(pickle.dumps(_Boom()))
    with h5py.File(src, "a") as f:
        f.attrs["otil_label"] = np.void(pickle.dumps(_Boom()))  # not JSON: read as bytes, never unpickled
        f["infos/evil"] = np.array([payload] * 40)
    out = str(tmp_path / "o.hdf5")
    label_dataset(src, demos=SHIPPED_DEMOS, out=out, progress=False)
    assert not getattr(builtins, "OTIL_PWNED", False)
    assert json.loads(h5py.File(out, "r").attrs["otil_label"])["preset"] == "otr"


def test_a_local_minari_dataset_in_gives_one_out(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    from gymnasium import spaces
    from minari.data_collector import EpisodeBuffer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    episodes, true = _dataset(str(tmp_path / "d.hdf5"), episodes=3, T=40)
    buffers = [EpisodeBuffer(id=i, observations=o, actions=np.zeros((40, 1), np.float32), rewards=list(map(float, r)),
                             terminations=[False] * 40, truncations=[False] * 39 + [True])
               for i, (o, r) in enumerate(zip(episodes, true))]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers("otiltest/cartpole/medium-v0", buffers, algorithm_name="test",
                                           observation_space=spaces.Box(-np.inf, np.inf, (5,), np.float32),
                                           action_space=spaces.Box(-1, 1, (1,), np.float32))
    res = label_dataset("otiltest/cartpole/medium-v0", demos=SHIPPED_DEMOS, out="otiltest/cartpole/medium-otr-v0",
                        progress=False)
    assert res["episodes"] == 3
    ds = minari.load_dataset("otiltest/cartpole/medium-otr-v0")
    online = make_rewarder("otr", load_demos(SHIPPED_DEMOS))
    for ep, obs, r in zip(ds.iterate_episodes(), episodes, true):
        np.testing.assert_allclose(ep.rewards, online(obs[1:]), rtol=1e-5)
        np.testing.assert_allclose(ep.infos["true_reward"], r, rtol=1e-6)
    assert label_record("otiltest/cartpole/medium-otr-v0")["preset"] == "otr"


def test_otil_label_on_the_command_line(tmp_path, capsys):
    from otil.cli import main

    src, out = str(tmp_path / "d.hdf5"), str(tmp_path / "o.hdf5")
    _dataset(src, episodes=2, T=30)
    assert main(["label", "--dataset", src, "--demos", SHIPPED_DEMOS, "--out", out, "--preset", "otil",
                 "--set", "scale=30", "--no-progress"]) == 0
    assert "labelled 2 episodes (60 steps) with otil" in capsys.readouterr().out
    assert label_record(out)["rewarder"]["scale"] == 30.0
    assert main(["label", "--dataset", src, "--demos", SHIPPED_DEMOS, "--out", out, "--no-progress"]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert main(["label", "--dataset", src, "--demos", SHIPPED_DEMOS, "--out", str(tmp_path / "x.hdf5"),
                 "--set", "scale", "--no-progress"]) == 2
    assert "--set takes KEY=VALUE" in capsys.readouterr().err


def test_label_agreement_is_spearmans_rho_per_step_and_per_episode_return():
    from otil.offline.label import label_agreement

    rng = np.random.default_rng(3)
    true = [rng.random(20) * (i + 1) for i in range(5)]
    labels = [t + rng.normal(scale=0.5, size=t.shape) for t in true]

    def ranks_pearson(a, b):  # Spearman without ties, from its definition: Pearson's r of the ranks
        ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
        return np.corrcoef(ra, rb)[0, 1]

    got = label_agreement(labels, true)
    assert got["per_step"] == pytest.approx(ranks_pearson(np.concatenate(labels), np.concatenate(true)))
    assert got["per_episode_return"] == pytest.approx(
        ranks_pearson([x.sum() for x in labels], [x.sum() for x in true]))
    assert label_agreement([-x for x in true], true)["per_episode_return"] == pytest.approx(-1.0)
    zeros = [np.zeros(20) for _ in true]  # an unlabelled dataset: nothing to rank
    assert label_agreement(labels, zeros) == {"per_step": None, "per_episode_return": None}
    assert label_agreement(labels[:2], true[:2])["per_episode_return"] is None  # two returns rank nothing


@pytest.mark.parametrize("sign", [1, -1])
def test_otil_label_says_how_the_labels_rank_the_true_returns(tmp_path, capsys, sign):
    from otil.cli import main

    src, out = str(tmp_path / "d.hdf5"), str(tmp_path / "o.hdf5")
    episodes, _ = _dataset(src, episodes=5, T=30)
    online = make_rewarder("otr", load_demos(SHIPPED_DEMOS))
    labels = [online(obs[1:]) for obs in episodes]
    with h5py.File(src, "a") as f:  # true rewards that rank the episodes as the labels do, or the reverse
        f["rewards"][...] = sign * np.concatenate(labels)
    assert main(["label", "--dataset", src, "--demos", SHIPPED_DEMOS, "--out", out, "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert f"Spearman's rho: {sign:+.2f} over episode returns, {sign:+.2f} over steps" in text
    assert ("warning: these labels order the dataset's episodes opposite to their true returns" in text) == (sign < 0)
    assert label_record(out)["agreement_with_true_rewards"]["per_episode_return"] == pytest.approx(sign)
