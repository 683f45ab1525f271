"""otil's environments as gymnasium ids (otil.envs.registration)."""

import subprocess
import sys

import gymnasium as gym
import numpy as np

from otil.envs import make
from otil.envs.registration import DMC_TASKS, atari_games, gym_id, register_envs


def test_every_dmc_task_is_registered_and_the_list_is_dm_controls():
    from dm_control import suite

    assert sorted(DMC_TASKS) == sorted(f"{d}_{t}" for d, t in suite.ALL_TASKS)
    ids = register_envs()
    assert register_envs() == ids  # registering twice changes nothing
    assert {gym_id(f"dmc:{t}") for t in DMC_TASKS} <= set(gym.registry)
    assert "otil/atari-Pong-v0" in gym.registry and "Pong" in atari_games()
    from otil.experiments.suites import SUITES

    suite_games = {t.split(":", 1)[1] for s in SUITES.values() for t in s.tasks if t.startswith("atari:")}
    assert set(atari_games()) == suite_games  # registered: every game of the suites


def test_gym_make_builds_the_same_environment_as_make_with_its_keyword_arguments():
    env = gym.make("otil/dmc-cartpole_swingup-v0", action_repeat=8, seed=3)
    ref = make("dmc:cartpole_swingup", action_repeat=8, seed=3)
    assert env.unwrapped.action_repeat == 8
    a, b = env.reset(seed=5)[0], ref.reset(seed=5)[0]
    assert np.array_equal(a, b)
    step = np.zeros(env.action_space.shape, np.float32)
    assert np.array_equal(env.step(step)[0], ref.step(step)[0])


def test_the_module_prefix_registers_from_a_fresh_process():
    code = ("import gymnasium as gym; e = gym.make('otil.envs:otil/dmc-walker_walk-v0'); "
            "print(e.reset(seed=0)[0].shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "(24,)"
