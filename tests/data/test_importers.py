"""Importers from ROT, Minari and imitation, each on a small file the test writes in the foreign format."""

import os
import contextlib
import pickle
import sys
import types
from dataclasses import dataclass

import numpy as np
import pytest

from otil.cli import main
from otil.data import load_demos
from otil.data.demos import DemoError
from otil.data.importers import import_imitation, import_minari, import_rot
from otil.train.quickstart import SHIPPED_DEMOS

ENV = "dmc:cartpole_swingup"


def rot_pickle(path, n=2, T=6, stack=3):
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, size=(n, T, 3 * stack, 8, 8), dtype=np.uint8)
    states = rng.normal(size=(n, T, 5)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(n, T, 1)).astype(np.float32)
    rewards = rng.uniform(0, 1, size=(n, T)).astype(np.float32)
    with open(path, "wb") as f:
        pickle.dump([pixels, states, actions, rewards], f)
    return pixels, states, actions, rewards


def test_rot_demos_keep_every_observation_and_drop_the_unmatched_last_step(tmp_path, capsys):
    pixels, states, actions, rewards = rot_pickle(tmp_path / "expert_demos.pkl")
    out = str(tmp_path / "d.npz")
    assert main(["import", "rot", "--file", str(tmp_path / "expert_demos.pkl"), "--env", ENV, "--out", out]) == 0
    assert "dropped the last action and reward" in capsys.readouterr().out
    s = load_demos(out, env_id=ENV)
    assert len(s) == 2 and s.observations[0].shape == (6, 5)  # T observations = T - 1 steps
    np.testing.assert_array_equal(s.observations[1], states[1])
    np.testing.assert_array_equal(s.actions[0], actions[0, :5])
    np.testing.assert_allclose(s.returns, rewards[:, :5].sum(1), rtol=1e-6)
    assert s.meta["made_by"]["source_returns"] == pytest.approx(rewards.sum(1).tolist())
    p = load_demos(out, obs="pixels", frame_stack=1)
    np.testing.assert_array_equal(p.observations[0], pixels[0, :, -3:])  # the newest frame of each stack
    # the set now exists: importing again is refused unless asked, and the file is untouched
    before = open(out, "rb").read()
    assert main(["import", "rot", "--file", str(tmp_path / "expert_demos.pkl"), "--env", ENV, "--out", out]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err and open(out, "rb").read() == before
    assert main(["import", "rot", "--file", str(tmp_path / "expert_demos.pkl"), "--env", ENV, "--out", out,
                 "--overwrite"]) == 0


@pytest.mark.parametrize("bad, message", [
    ({"not": "a list"}, "a list [pixels, states, actions, rewards]"),
    ([None, None, np.zeros((1, 4, 1)), np.zeros((1, 4))], "neither pixels nor states"),
    ([None, np.zeros((2, 4, 5)), np.zeros((2, 3, 1)), np.zeros((2, 4))], "actions has (2, 3)"),
    ([np.zeros((1, 4, 3, 8, 8), np.float32), None, np.zeros((1, 4, 1)), np.zeros((1, 4))], "pixels must be uint8"),
    ([np.zeros((1, 4, 4, 8, 8), np.uint8), None, np.zeros((1, 4, 1)), np.zeros((1, 4))], "not a stack of 3-channel"),
    ([None, np.zeros((1, 4, 5)), np.zeros((1, 4, 1)), np.full((1, 4), np.nan)], "NaN"),
])
def test_rot_import_names_what_is_wrong(tmp_path, bad, message):
    path = tmp_path / "bad.pkl"
    with open(path, "wb") as f:
        pickle.dump(bad, f)
    with pytest.raises(DemoError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        import_rot(str(path), env_id=ENV, out=str(tmp_path / "d.npz"))
    (tmp_path / "junk.pkl").write_bytes(b"not a pickle")
    with pytest.raises(DemoError, match="not a readable pickle"):
        import_rot(str(tmp_path / "junk.pkl"), env_id=ENV, out=str(tmp_path / "d.npz"))


def test_minari_round_trip_is_lossless_for_states_and_pixels(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    assert main(["export", "minari", "--demos", SHIPPED_DEMOS, "--dataset", "otil/cartpole/expert-v0"]) == 0
    import minari

    ds = minari.load_dataset("otil/cartpole/expert-v0")
    ep = next(ds.iterate_episodes())
    assert ds.total_episodes == 10 and ep.observations["pixels"].dtype == np.uint8
    assert ds.storage.metadata["jpeg_encoding"] is False
    out = str(tmp_path / "back.npz")
    assert main(["import", "minari", "--dataset", "otil/cartpole/expert-v0", "--out", out]) == 0  # env id travels
    for obs in ("states", "pixels"):
        a, b = load_demos(SHIPPED_DEMOS, obs=obs), load_demos(out, obs=obs, env_id=ENV)
        assert all(np.array_equal(x, y) for x, y in zip(a.observations, b.observations))
        np.testing.assert_allclose(a.returns, b.returns, rtol=1e-6)
    with pytest.raises(DemoError, match="no local Minari dataset 'otil/nope-v0'.*local datasets: otil/cartpole"
                                        ".*minari download otil/nope-v0"):
        import_minari("otil/nope-v0", out=out)


def test_minari_dataset_from_elsewhere_needs_the_env_id(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    obs = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    buf = EpisodeBuffer(id=0, observations=obs, actions=np.zeros((4, 1), np.float32), rewards=[1.0] * 4,
                        terminations=[False] * 4, truncations=[False] * 3 + [True])
    minari.create_dataset_from_buffers("other/pendulum/expert-v0", [buf], algorithm_name="x",
                                       observation_space=gym.spaces.Box(-np.inf, np.inf, (3,), np.float32),
                                       action_space=gym.spaces.Box(-2, 2, (1,), np.float32))
    with pytest.raises(DemoError, match="not made by otil and names no gymnasium environment"):
        import_minari("other/pendulum/expert-v0", out=str(tmp_path / "d.npz"))
    import_minari("other/pendulum/expert-v0", out=str(tmp_path / "d.npz"), env_id="gym:Pendulum-v1")
    s = load_demos(str(tmp_path / "d.npz"), env_id="gym:Pendulum-v1")
    np.testing.assert_array_equal(s.observations[0], obs)
    np.testing.assert_allclose(s.returns, [4.0])


@dataclass
class Trajectory:  # the fields of imitation.data.types.TrajectoryWithRew
    obs: np.ndarray
    acts: np.ndarray
    infos: object
    terminal: bool
    rews: np.ndarray | None = None


def test_imitation_trajectories_from_memory_and_from_a_pickle(tmp_path, capsys):
    rng = np.random.default_rng(0)
    trajs = [Trajectory(obs=rng.normal(size=(8, 3)), acts=rng.normal(size=(7, 1)), infos=None, terminal=True,
                        rews=np.ones(7)) for _ in range(3)]
    out = str(tmp_path / "d.npz")
    import_imitation(trajs, env_id="gym:Pendulum-v1", out=out)
    s = load_demos(out)
    assert len(s) == 3 and s.returns.tolist() == [7.0] * 3
    np.testing.assert_allclose(s.observations[2], trajs[2].obs, rtol=1e-6)
    with open(tmp_path / "final.pkl", "wb") as f, _as_imitation_class(Trajectory):
        pickle.dump(trajs, f)  # names imitation.data.types.Trajectory, as imitation's own pickles do
    assert main(["import", "imitation", "--file", str(tmp_path / "final.pkl"), "--env", "gym:Pendulum-v1",
                 "--out", str(tmp_path / "e.npz")]) == 0
    assert load_demos(str(tmp_path / "e.npz")).returns.tolist() == [7.0] * 3
    bad = [Trajectory(obs=np.zeros((7, 3)), acts=np.zeros((7, 1)), infos=None, terminal=True)]
    with pytest.raises(DemoError, match="7 observations for 7 actions"):
        import_imitation(bad, env_id="gym:Pendulum-v1", out=out)
    with pytest.raises(DemoError, match="not a trajectory with .obs and .acts"):
        import_imitation([{"obs": 1}], env_id="gym:Pendulum-v1", out=out)
    os.makedirs(tmp_path / "saved")
    with pytest.raises(DemoError, match="needs the imitation package"):
        import_imitation(str(tmp_path / "saved"), env_id="gym:Pendulum-v1", out=out)


@contextlib.contextmanager
def _as_imitation_class(cls):
    """Pickle ``cls`` under imitation's name (the package is not installed here; loading gets a plain record)."""
    saved = (cls.__module__, cls.__qualname__)
    mods = {name: types.ModuleType(name) for name in ("imitation", "imitation.data", "imitation.data.types")}
    mods["imitation.data.types"].Trajectory = cls
    cls.__module__, cls.__qualname__ = "imitation.data.types", "Trajectory"
    sys.modules.update(mods)
    try:
        yield
    finally:
        cls.__module__, cls.__qualname__ = saved
        for name in mods:
            del sys.modules[name]


class _Payload:
    """Unpickling this calls ``open(path, 'w')``: what a crafted file could do."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.mark.parametrize("protocol", [2, 5])
def test_crafted_pickles_run_no_code_and_plain_ones_load(tmp_path, protocol):
    marker = str(tmp_path / "pwned")
    for fn in (import_rot, import_imitation):
        path = tmp_path / f"bad_{fn.__name__}.pkl"
        with open(path, "wb") as f:
            pickle.dump([_Payload(marker), np.zeros((2, 3)), np.zeros((2, 3, 1)), np.zeros((2, 3))], f, protocol=protocol)
        with pytest.raises(DemoError, match=r"refusing to unpickle (io|builtins)\.open"):
            fn(str(path), env_id="dmc:cartpole_swingup", out=str(tmp_path / "x.npz"))
        assert not os.path.exists(marker)
    rot = tmp_path / "rot.pkl"
    rng = np.random.default_rng(0)
    with open(rot, "wb") as f:
        pickle.dump([None, rng.normal(size=(2, 6, 5)).astype(np.float32), rng.normal(size=(2, 6, 1)),
                     rng.normal(size=(2, 6))], f, protocol=protocol)
    assert import_rot(str(rot), env_id="dmc:cartpole_swingup", out=str(tmp_path / "r.npz"))["num_demos"] == 2


def test_minari_import_takes_the_environment_from_the_datasets_env_spec(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    env = gym.make("Pendulum-v1")
    obs = np.stack([env.reset(seed=0)[0]] + [env.step(np.zeros(1, np.float32))[0] for _ in range(4)]).astype(np.float32)
    buf = EpisodeBuffer(id=0, observations=obs, actions=np.zeros((4, 1), np.float32), rewards=[-1.0] * 4,
                        terminations=[False] * 4, truncations=[False] * 3 + [True])
    minari.create_dataset_from_buffers("other/pendulum/spec-v0", [buf], env=env, algorithm_name="x")
    res = import_minari("other/pendulum/spec-v0", out=str(tmp_path / "d.npz"))
    assert res["env_id"] == "gym:Pendulum-v1"
    np.testing.assert_array_equal(load_demos(str(tmp_path / "d.npz"), env_id="gym:Pendulum-v1").observations[0], obs)
