"""otil: imitation learning from observations with optimal transport.

Implements the modular OT reward framework of "A Deeper Look at Optimal
Transport for Imitation Learning" (Section 3, Table 1): preprocessor, cost,
solver, pseudo-reward, squashing and aggregation, with PWIL, SIL, GWIL,
GDTW-IL and OTIL as presets.

    import otil
    rewarder = otil.make_rewarder("otil", otil.load_demos("data/demos/cartpole_swingup.npz"))
    rewards = rewarder(agent_observations)             # (T, d) -> (T,)
    summary = otil.imitate(env_id="dmc:cartpole_swingup", demos="data/demos/cartpole_swingup.npz",
                           out="runs/otil", frames=100_000)   # otil train, from Python
    env = otil.make_env("dmc:cartpole_swingup")        # or, after import otil.envs, gymnasium.make("otil/dmc-cartpole_swingup-v0")
"""

from __future__ import annotations

from typing import Any

__version__ = "0.2.0"

#: the public names importable from ``otil`` itself, and where they live (imported on first use, so that
#: ``import otil`` stays light)
_EXPORTS = {
    "make_rewarder": "otil.rewards", "PRESETS": "otil.rewards", "load_demos": "otil.data", "save_demos": "otil.data",
    "make_env": ("otil.envs", "make"), "imitate": "otil.train", "rl": "otil.train",
}
__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    import importlib

    where = _EXPORTS.get(name)
    if where is None:
        raise AttributeError(f"module 'otil' has no attribute {name!r}")
    module, attr = where if isinstance(where, tuple) else (where, name)
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value
