"""A non-editable install (pip install .) has what the quickstart needs, and the LICENSE the metadata declares."""

import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_a_non_editable_install_ships_the_quickstart_demos_and_the_license(tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), REPO],
                   check=True, cwd=tmp_path, capture_output=True, timeout=300)
    assert (target / "otil" / "shipped" / "cartpole_swingup.npz").is_file()
    (info,) = [p for p in os.listdir(target) if p.startswith("otil-") and p.endswith(".dist-info")]
    assert (target / info / "licenses" / "LICENSE").is_file()
    probe = ("from otil.data.shipped import SHIPPED_DEMOS; from otil.data import load_demos; "
             "print(SHIPPED_DEMOS, len(load_demos(SHIPPED_DEMOS)))")
    out = subprocess.run([sys.executable, "-c", probe], env={**os.environ, "PYTHONPATH": str(target)}, cwd=tmp_path,
                         capture_output=True, text=True, check=True, timeout=120).stdout.split()
    assert out[0].startswith(str(target)) and out[1] == "10"  # the installed copy, not the clone's data/
