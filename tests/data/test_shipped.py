"""The demonstration set and expert the project ships (data/), as a user would load them."""

import os

import numpy as np
import pytest

from otil.data import load_demos
from otil.train.loop import evaluate

ROOT = os.path.join(os.path.dirname(__file__), "..", "..", "data")
DEMOS = os.path.join(ROOT, "demos", "cartpole_swingup.npz")
WALKER_MIN = 900  # issue 23: the DDPG expert of 2026-12-17 (965 at 300k frames), demos 950-989
CHEETAH_MIN = 750  # issue 23: the DDPG expert of 2026-12-17 (821 at 1M frames), demos 795-827
FINGER_MIN = 780  # issue 23: the DDPG expert of 2026-12-18 (821 at 500k frames), demos 788-837 (mean 817: target 800)
REACHER_MIN = 900  # issue 42: the states-cpu SAC expert of 2026-12-24 (970 at 150k frames), demos 933-1000


def test_shipped_demos_load_for_states_and_pixels():
    st = load_demos(DEMOS, obs="states", env_id="dmc:cartpole_swingup")
    px = load_demos(DEMOS, obs="pixels", env_id="dmc:cartpole_swingup")
    assert len(st) == len(px) == 10
    assert st.observations[0].shape == (501, 5) and px.observations[0].shape == (501, 9, 84, 84)
    assert st.returns.min() >= 800  # the expert quality goal of issue 3
    assert st.meta["made_by"]["command"] == "otil demos"


def test_shipped_walker_demos_are_states_of_their_expert():
    d = load_demos(os.path.join(ROOT, "demos", "walker_walk.npz"), obs="states", env_id="dmc:walker_walk")
    assert len(d) == 10 and d.observations[0].shape == (501, 24)
    assert d.returns.min() >= WALKER_MIN  # the expert's level (docs/benchmarks.md, expert quality)
    assert "pixels" not in d.meta["kinds"]  # states only: with frames the set would be 27 MB
    made = d.meta["made_by"]
    assert made["expert_backbone"] == "ddpg" and made["expert_frames"] == 300_000
    old = load_demos(os.path.join(ROOT, "demos", "walker_walk_sac765.npz"), obs="states", env_id="dmc:walker_walk")
    assert len(old) == 10 and 740 < old.returns.mean() < 790  # the earlier benchmarks' demos, kept to rerun them


def test_shipped_cheetah_demos_are_states_of_their_expert():
    d = load_demos(os.path.join(ROOT, "demos", "cheetah_run.npz"), obs="states", env_id="dmc:cheetah_run")
    assert len(d) == 10 and d.observations[0].shape == (501, 17)
    assert d.returns.min() >= CHEETAH_MIN
    assert "pixels" not in d.meta["kinds"]
    made = d.meta["made_by"]
    assert made["expert_backbone"] == "ddpg" and made["expert_frames"] == 1_000_000
    old = load_demos(os.path.join(ROOT, "demos", "cheetah_run_sac690.npz"), obs="states", env_id="dmc:cheetah_run")
    assert len(old) == 10 and 690 < old.returns.mean() < 730  # the earlier benchmarks' demos, kept to rerun them


def test_shipped_finger_demos_are_states_of_their_expert():
    d = load_demos(os.path.join(ROOT, "demos", "finger_spin.npz"), obs="states", env_id="dmc:finger_spin")
    assert len(d) == 10 and d.observations[0].shape == (501, 9)
    assert d.returns.min() >= FINGER_MIN and d.returns.mean() >= 800  # issue 23's target is the demos' mean
    made = d.meta["made_by"]
    assert made["expert_backbone"] == "ddpg" and made["expert_frames"] == 500_000
    old = load_demos(os.path.join(ROOT, "demos", "finger_spin_ddpg780.npz"), obs="states", env_id="dmc:finger_spin")
    assert len(old) == 10 and 740 < old.returns.mean() < 790  # the earlier benchmarks' demos, kept to rerun them


def test_shipped_reacher_easy_demos_are_states_of_their_expert():
    """Issue 42's second pixel task: the set ships states only; its 64-px frames are rendered on demand."""
    d = load_demos(os.path.join(ROOT, "demos", "reacher_easy.npz"), obs="states", env_id="dmc:reacher_easy")
    assert len(d) == 10 and d.observations[0].shape == (501, 6)
    assert d.returns.min() >= REACHER_MIN and "pixels" not in d.meta["kinds"]
    made = d.meta["made_by"]
    assert made["expert_backbone"] == "sac" and made["expert_frames"] == 150_000


# the cartpole expert meets issue 3's goal (800), walker and cheetah issue 23's (900 and 750)
@pytest.mark.parametrize(("task", "least"), [("cartpole_swingup", 800), ("walker_walk", WALKER_MIN),
                                             ("cheetah_run", CHEETAH_MIN), ("finger_spin", FINGER_MIN),
                                             ("reacher_easy", REACHER_MIN)])
def test_shipped_experts_reach_their_level(task, least):
    from otil.envs import make
    from otil.train.run import run_env_kwargs
    from otil.train.saved import load_agent

    agent, cfg = load_agent(os.path.join(ROOT, "experts", task))
    env = make(cfg["args"]["env_id"], seed=123, **run_env_kwargs(cfg["args"]))
    env.reset(seed=123)
    assert evaluate(env, agent, 1, 0) >= least
    assert np.isfinite(cfg["agent_config"]["lr"])


def test_shipped_data_stays_under_25_mb():
    """The project's rule for the data it ships (demo sets, small expert weights): under 25 MB in all."""
    shipped = os.path.join(os.path.dirname(__file__), "..", "..", "src", "otil", "shipped")
    total = sum(os.path.getsize(os.path.join(d, f)) for top in (ROOT, shipped) for d, _, files in os.walk(top)
                for f in files if not os.path.islink(os.path.join(d, f)))
    assert total < 25e6, f"data/ and the package's shipped files hold {total / 1e6:.1f} MB"


def test_docs_table_of_shipped_data_matches_the_files():
    """docs/demonstrations.md, "What ships": each row's demo returns and expert backbone are the file's own."""
    import re

    with open(os.path.join(ROOT, "..", "docs", "demonstrations.md")) as f:
        rows = [line for line in f if re.match(r"\| `dmc:\w+`", line)]
    checked = 0
    for row in rows:
        _, task, demos, expert, returns, _ = (c.strip() for c in row.split("|"))
        path = re.search(r"data/demos/\w+\.npz", demos).group(0)
        d = load_demos(os.path.join(ROOT, "..", path), obs="states", env_id=task.split("`")[1])
        lo, hi = (float(x) for x in returns.split("-"))
        assert abs(d.returns.min() - lo) <= 1 and abs(d.returns.max() - hi) <= 1, (path, returns, d.returns)
        made = d.meta["made_by"]
        if "expert_backbone" in made:  # the sets made before backbones were recorded are SAC's
            assert expert.lower().startswith(made["expert_backbone"]), (path, expert, made["expert_backbone"])
        checked += 1
    assert checked == len(os.listdir(os.path.join(ROOT, "demos")))  # every shipped set has its row


def test_shipped_freeway_expert_is_a_policy_only_dqn_that_crosses_the_road():
    """data/experts/Freeway (issue 22): the 450k-frame DQN kept policy-only (6.7 MB, not 27 MB); its demos are
    made on demand (``otil demos --expert data/experts/Freeway``). It scores what always pressing UP does (23 on
    this episode) and no more: the floor is that policy's return on the same episode."""
    from otil.train import checkpoint as ckpt
    from otil.train.saved import load_run

    path = os.path.join(ROOT, "experts", "Freeway")
    state = ckpt.load(os.path.join(path, "agent.pt"))
    assert state["policy_only"] and set(state) == {"policy_only", "config", "rng", "q"}
    agent, env, cfg = load_run(path, seed=123)
    assert cfg["agent"] == "dqn" and cfg["args"]["frames"] == 450_000
    env.reset(seed=123)
    expert = evaluate(env, agent, 1, 0)

    class AlwaysUp:  # the trivial policy that crosses the road: random play scores 0, this about 22
        def act(self, obs, step, eval_mode=True):
            return 1  # UP

    env.reset(seed=123)
    up = evaluate(env, AlwaysUp(), 1, 0)
    assert up >= 20 and expert >= up, (expert, up)  # a floor below always-UP (18) could not tell them apart
