"""otil's environments as gymnasium ids, so ``gym.make`` builds them (issue 25).

    import gymnasium as gym
    import otil.envs                                   # registers the ids
    env = gym.make("otil/dmc-cartpole_swingup-v0")     # = otil.envs.make("dmc:cartpole_swingup")
    env = gym.make("otil/dmc-walker_walk-v0", obs="pixels", action_repeat=4)
    env = gym.make("otil/atari-Pong-v0")
    env = gym.make("otil.envs:otil/dmc-cheetah_run-v0")  # imports otil.envs first, from any process

Ids: ``otil/dmc-<domain>_<task>-v0`` for every DeepMind Control Suite task, and
``otil/atari-<Game>-v0`` for the Atari games of the paper's suites. ``gym.make``'s keyword arguments
go to [`otil.envs.make`][otil.envs.make]: ``obs`` ("states" or "pixels"), ``seed``, and the environment's own
(DMC: ``action_repeat``, ``frame_stack``, ``size``, ``camera``, ``record_pixels``; Atari:
``frame_stack``, ``noop_max``, ``max_episode_frames``). Episodes end where the environment ends them (DMC: 1000 frames),
so no ``TimeLimit`` is added. Other games: ``otil.envs.make("atari:<Game>")``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

#: dm_control.suite.ALL_TASKS as domain_task (dm_control 1.0.x; tests/envs check it against the suite)
DMC_TASKS = (
    "acrobot_swingup", "acrobot_swingup_sparse", "ball_in_cup_catch", "cartpole_balance", "cartpole_balance_sparse",
    "cartpole_swingup", "cartpole_swingup_sparse", "cartpole_three_poles", "cartpole_two_poles", "cheetah_run",
    "dog_fetch", "dog_run", "dog_stand", "dog_trot", "dog_walk", "finger_spin", "finger_turn_easy", "finger_turn_hard",
    "fish_swim", "fish_upright", "hopper_hop", "hopper_stand", "humanoid_CMU_run", "humanoid_CMU_stand",
    "humanoid_CMU_walk", "humanoid_run", "humanoid_run_pure_state", "humanoid_stand", "humanoid_walk", "lqr_lqr_2_1",
    "lqr_lqr_6_2", "manipulator_bring_ball", "manipulator_bring_peg", "manipulator_insert_ball",
    "manipulator_insert_peg", "pendulum_swingup", "point_mass_easy", "point_mass_hard", "quadruped_escape",
    "quadruped_fetch", "quadruped_run", "quadruped_walk", "reacher_easy", "reacher_hard", "stacker_stack_2",
    "stacker_stack_4", "swimmer_swimmer15", "swimmer_swimmer6", "walker_run", "walker_stand", "walker_walk",
)


def gym_id(env_id: str) -> str:
    """``dmc:cartpole_swingup`` -> ``otil/dmc-cartpole_swingup-v0``."""
    prefix, name = env_id.split(":", 1)
    return f"otil/{prefix}-{name}-v0"


def _entry(env_id: str, **kw: Any) -> gym.Env:
    from otil.envs import make

    return make(env_id, **kw)


#: the Atari games of otil's suites (Figure 6; `otil.experiments.suites`, which tests/envs checks against),
#: kept here so that the environments do not import the experiments above them
ATARI_GAMES = ("Breakout", "Pong")


def atari_games() -> list[str]:
    """The Atari games of otil's suites (Figure 6)."""
    return list(ATARI_GAMES)


def register_envs() -> list[str]:
    """Register every id (once; a second call changes nothing) and return them."""
    ids = []
    for env_id in [f"dmc:{t}" for t in DMC_TASKS] + [f"atari:{g}" for g in atari_games()]:
        gid = gym_id(env_id)
        if gid not in gym.registry:
            gym.register(id=gid, entry_point=_entry, kwargs={"env_id": env_id}, disable_env_checker=True)
        ids.append(gid)
    return ids
