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
from otil.data.shipped import SHIPPED_DEMOS

ENV = "dmc:cartpole_swingup"


def rot_pickle(path, n=2, T=6, stack=3, seed=0):
    rng = np.random.default_rng(seed)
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
    # --overwrite replaces it with another file's demos (a re-import of the same file could not show that)
    _, other, _, _ = rot_pickle(tmp_path / "other.pkl", seed=1)
    assert main(["import", "rot", "--file", str(tmp_path / "other.pkl"), "--env", ENV, "--out", out,
                 "--overwrite"]) == 0
    np.testing.assert_array_equal(load_demos(out, env_id=ENV).observations[1], other[1])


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


def _g(module, name):
    """A pickle GLOBAL opcode naming module.name (protocol 0 text, read by every protocol)."""
    return b"c" + module.encode() + b"\n" + name.encode() + b"\n"


def _s(text):
    b = text.encode()
    return b"X" + len(b).to_bytes(4, "little") + b


def _call(module, name, *args):
    """A pickle that calls module.name(*args) (strings) when loaded: a crafted file's one line of code."""
    return b"\x80\x02" + _g(module, name) + b"(" + b"".join(_s(a) for a in args) + b"tR."


def _dotted(module, name):
    """Protocol 4's STACK_GLOBAL with a dotted name (what a protocol-4 pickle of a nested attribute writes)."""
    return b"\x80\x04" + _s(module) + _s(name) + b"\x93" + b")R."


def _code_payloads(marker):
    marker = str(marker)
    cmd = f"touch {marker}"
    return {
        "os.system": _call("os", "system", cmd), "posix.system": _call("posix", "system", cmd),
        "subprocess.getoutput": _call("subprocess", "getoutput", cmd),
        "subprocess.check_output": _call("subprocess", "check_output", cmd),
        "subprocess.Popen": _call("subprocess", "Popen", cmd),
        "builtins.eval": _call("builtins", "eval", f"open({marker!r}, 'w')"),
        "builtins.exec": _call("builtins", "exec", f"open({marker!r}, 'w')"),
        "builtins.getattr": _call("builtins", "getattr", "x", "y"),
        "builtins.__import__": _call("builtins", "__import__", "os"),
        "builtins.open": _call("builtins", "open", marker, "w"),
        "io.open": _call("io", "open", marker, "w"),
        "functools.partial": _call("functools", "partial", "x"),
        "numpy.load": _call("numpy", "load", marker), "numpy.loadtxt": _call("numpy", "loadtxt", marker),
        "numpy.fromfile": _call("numpy", "fromfile", marker),
        "numpy.lib.npyio.load": _call("numpy.lib.npyio", "load", marker),
        "builtins.object.__subclasses__ (protocol 4)": _dotted("builtins", "object.__subclasses__"),
        "numpy.ndarray.tofile (protocol 4)": _dotted("numpy", "ndarray.tofile"),
        "builtins.list.__class__ (protocol 4)": _dotted("builtins", "list.__class__"),
    }


@pytest.mark.parametrize("via", ["rot", "imitation"])
def test_crafted_pickles_run_no_code(tmp_path, via):
    """Each payload, inside a ROT-shaped list, is refused before it runs (with every builtins name allowed,
    or a deny-list instead of the allow-list, some of these ran)."""
    marker = tmp_path / "pwned"
    fn = import_rot if via == "rot" else import_imitation
    for name, payload in _code_payloads(marker).items():
        path = tmp_path / "bad.pkl"
        path.write_bytes(payload)
        with pytest.raises(DemoError, match="refusing to unpickle"):
            fn(str(path), env_id="dmc:cartpole_swingup", out=str(tmp_path / "x.npz"))
        assert not marker.exists(), name


def _crash_payloads():
    """Pickles built only from names the unpickler allows that made numpy read memory at an attacker's address
    (otil crashed with exit 139 on each before they were refused)."""
    def interface(shape):  # an array view of memory at an address the file chooses, of a shape the importer reads
        return {"data": (0x41414141, False), "shape": shape, "typestr": "<f8", "version": 3}

    class Evil:
        def __init__(self, shape):
            self.shape = shape

        def __reduce__(self):
            return (Trajectory, (), {"__array_interface__": interface(self.shape)})

    @dataclass
    class Holder:
        obs: object
        acts: object
        infos: object = None
        terminal: bool = True

    out = {}
    with _as_imitation_class(Trajectory):
        out["a ROT trajectory with __array_interface__"] = pickle.dumps(
            [None, Evil((1, 3, 2)), np.zeros((1, 3, 1)), np.zeros((1, 3))], protocol=2)
        out["an imitation .obs with __array_interface__"] = pickle.dumps(
            [Trajectory(obs=Evil((3, 2)), acts=np.zeros((2, 1)), infos=None, terminal=True)], protocol=2)
    # an ndarray of StringDType over the file's raw bytes, which numpy reads as pointers (protocol 5's
    # _frombuffer), its dtype named by class and by type string, as ROT's states (1 demo, 2 steps, 2 dims)
    def frombuffer(raw, dtype, shape):
        dims = b"".join(b"K" + bytes([d]) for d in shape)
        return (_g("numpy._core.numeric", "_frombuffer") + b"(C" + bytes([len(raw)]) + raw + dtype +
                b"(" + dims + b"t" + _s("C") + b"tR")

    f8 = _g("numpy", "dtype") + b"(" + _s("f8") + b"\x89\x88tR"
    for label, dtype in (("StringDType class", _g("numpy.dtypes", "StringDType") + b")R"),
                         ("dtype('T')", _g("numpy", "dtype") + b"(" + _s("T") + b"\x89\x88tR")):
        out[f"a StringDType array ({label})"] = (
            b"\x80\x05(N" + frombuffer(b"A" * 64, dtype, (1, 2, 2)) + frombuffer(bytes(16), f8, (1, 2, 1))
            + frombuffer(bytes(16), f8, (1, 2)) + b"l.")
    return out


@pytest.mark.parametrize("name", list(_crash_payloads()))
def test_crafted_pickles_cannot_point_numpy_at_memory(tmp_path, name):
    """Run in a child process: before the fix each of these killed the interpreter (SIGSEGV)."""
    import subprocess

    path = tmp_path / "bad.pkl"
    path.write_bytes(_crash_payloads()[name])
    fn = "import_imitation" if ".obs" in name else "import_rot"
    code = (f"from otil.data.importers import {fn}\nfrom otil.data.demos import DemoError\n"
            f"try:\n    {fn}({str(path)!r}, env_id='dmc:cartpole_swingup', out={str(tmp_path / 'x.npz')!r})\n"
            "except DemoError as e:\n    print('refused:', e)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert "refused: refusing to unpickle" in res.stdout


def test_a_dtypes_pickled_state_sets_only_its_byte_order(tmp_path):
    """A float64 dtype whose pickled state claims object items (flags 63) and another item size stays a plain
    float64: the array holds the file's own bytes, read as floats."""
    from otil.data import safe_pickle

    dtype = _g("numpy", "dtype") + b"(" + _s("f8") + b"\x89\x88tR" + b"(K\x03" + _s("<") + b"NNNJ\xff\xff\xff\xff" \
        + b"K\x10K\x3ftb"
    raw = np.arange(2.0).tobytes()
    data = (b"\x80\x03" + _g("numpy._core.multiarray", "_reconstruct") + b"(" + _g("numpy", "ndarray") +
            b"(K\x00tC\x01btR" + b"(K\x01(K\x02t" + dtype + b"\x89C\x10" + raw + b"tb.")
    import io

    arr = safe_pickle.load_restricted(io.BytesIO(data))
    assert type(arr) is np.ndarray and arr.dtype == np.float64 and arr.tolist() == [0.0, 1.0]


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_plain_pickles_load_as_real_arrays(tmp_path, protocol):
    rot = tmp_path / "rot.pkl"
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 255, size=(2, 6, 3, 8, 8), dtype=np.uint8)
    with open(rot, "wb") as f:
        pickle.dump([pixels, rng.normal(size=(2, 6, 5)).astype(np.float32), rng.normal(size=(2, 6, 1)),
                     rng.normal(size=(2, 6))], f, protocol=protocol)
    assert import_rot(str(rot), env_id="dmc:cartpole_swingup", out=str(tmp_path / "r.npz"))["num_demos"] == 2
    from otil.data import safe_pickle

    with open(rot, "rb") as f:
        back = safe_pickle.load_restricted(f)
    assert type(back[0]) is np.ndarray and back[0].dtype == np.uint8 and (back[0] == pixels).all()
    assert back[0].flags.writeable and back[0].flags.owndata  # a copy, not a view of the file's buffer
    scalars = [np.float32(2.5), np.int64(-3), np.bool_(True), {"k": (1, 2.0, "s", b"b")},
               np.array([{"a": 1}, None], dtype=object), np.asfortranarray(np.arange(6.0).reshape(2, 3))]
    got = safe_pickle.load_restricted(__import__("io").BytesIO(pickle.dumps(scalars, protocol=protocol)))
    assert got[:4] == scalars[:4] and got[4].tolist() == [{"a": 1}, None] and (got[5] == scalars[5]).all()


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
