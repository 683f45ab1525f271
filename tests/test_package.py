"""The package's own surface: top-level names, python -m otil, a light import."""

import os
import subprocess
import sys

import pytest

import otil


def test_top_level_names_are_the_libraries_own():
    from otil.data import load_demos, save_demos
    from otil.envs import make
    from otil.rewards import PRESETS, make_rewarder
    from otil.train import imitate, rl

    assert otil.make_rewarder is make_rewarder and otil.PRESETS is PRESETS
    assert otil.load_demos is load_demos and otil.save_demos is save_demos and otil.make_env is make
    assert otil.imitate is imitate and otil.rl is rl
    assert set(otil.__all__) >= {"make_rewarder", "load_demos", "make_env", "imitate", "rl"}
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        otil.nope  # noqa: B018


def test_import_otil_is_light_and_python_m_otil_is_the_command():
    out = subprocess.run([sys.executable, "-c", "import sys, otil; print('torch' in sys.modules)"],
                         capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False"
    out = subprocess.run([sys.executable, "-m", "otil", "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and otil.__version__ in out.stdout


def test_a_rewarders_repr_shows_its_resolved_config_and_demos():
    demos = otil.load_demos(os.path.join(os.path.dirname(__file__), "..", "data", "demos", "cartpole_swingup.npz"))
    text = repr(otil.make_rewarder("pwil", demos))
    assert text.startswith("Rewarder(preset='pwil', demos=1 x 510 steps of (5,)")  # PWIL concatenates its demos
    for choice in ("preprocessor='expert_standardize'", "cost='euclidean'", "solver='greedy'", "squash='exp'",
                   "aggregate='concat'"):
        assert choice in text
    assert "cost='cosine'" in repr(otil.make_rewarder("otil", demos, cost="cosine"))


def test_the_layers_import_downwards_only():
    # envs, agents, rewards and train sit below experiments (sweeps, reports), which sit below the quickstart
    # and the CLI; a finished run is loaded by one module (otil.train.saved), which run.py does not import
    import subprocess
    import sys

    code = ("import sys, pkgutil, importlib, otil.train, otil.envs, otil.rewards, otil.agents\n"
            "for m in pkgutil.iter_modules(otil.train.__path__): importlib.import_module('otil.train.' + m.name)\n"
            "print(sorted(k for k in sys.modules if k.startswith(('otil.experiments', 'otil.quickstart', 'otil.cli'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
    code = "import sys, otil.train.run, otil.train.policy; print('otil.train.saved' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
