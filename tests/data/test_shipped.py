"""The demonstration set and expert the project ships (data/), as a user would load them."""

import os

import numpy as np
import pytest

from otil.data import load_demos
from otil.train.loop import evaluate

ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "data")
DEMOS = os.path.join(ROOT, "demos", "cartpole_swingup.npz")
EXPERT = os.path.join(ROOT, "experts", "cartpole_swingup")


def test_shipped_demos_load_for_states_and_pixels():
    st = load_demos(DEMOS, obs="states", env_id="dmc:cartpole_swingup")
    px = load_demos(DEMOS, obs="pixels", env_id="dmc:cartpole_swingup")
    assert len(st) == len(px) == 10
    assert st.observations[0].shape == (501, 5) and px.observations[0].shape == (501, 9, 84, 84)
    assert st.returns.min() >= 800  # the expert quality goal of issue 3
    assert st.meta["made_by"]["command"] == "otil demos"


@pytest.mark.parametrize("episodes", [1])
def test_shipped_expert_reaches_800(episodes):
    from otil.envs import make
    from otil.train.run import load_agent

    agent, cfg = load_agent(EXPERT)
    env = make(cfg["args"]["env_id"], seed=123)
    env.reset(seed=123)
    assert evaluate(env, agent, episodes, 0) >= 800
    assert np.isfinite(cfg["agent_config"]["lr"])
