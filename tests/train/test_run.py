"""What ``otil rl`` / ``otil train`` build: the n-step returns of each backbone's replay (Table 2) and the override."""

import numpy as np
import pytest

from otil.train.run import build

GAMMA = 0.99


@pytest.mark.parametrize(("backbone", "nstep"), [("sac", 1), ("ddpg", 1)])
def test_state_backbones_use_one_step_returns_as_table_2(backbone, nstep):
    _, _, _, replay, _, cfg = build(env_id="dmc:cartpole_swingup", obs="states", frames=1000, seed=0, hidden_dim=8,
                                    backbone=backbone)
    assert cfg.nstep == replay.nstep == nstep


def test_nstep_is_a_backbone_setting_and_the_replay_sums_that_many_rewards():
    _, _, _, replay, _, cfg = build(env_id="dmc:cartpole_swingup", obs="states", frames=1000, seed=0, hidden_dim=8,
                                    backbone="ddpg", agent_overrides={"nstep": 3})
    assert cfg.nstep == replay.nstep == 3
    T, d = 20, 5
    reward = np.arange(1, T + 1, dtype=np.float32)
    obs = np.arange(T * d, dtype=np.float32).reshape(T, d)
    replay.add_episode(obs=obs, action=np.zeros((T, 1), np.float32), reward=reward, next_obs=obs + 1000,
                       terminated=False)
    b = replay.sample(256, np.random.default_rng(0))
    t = b.obs[:, 0].numpy().astype(int) // d  # the step each sample starts at
    mid = t < T - 3  # a full 3-step window inside the episode
    want = reward[t[mid]] + GAMMA * reward[t[mid] + 1] + GAMMA ** 2 * reward[t[mid] + 2]
    np.testing.assert_allclose(b.reward.numpy().ravel()[mid], want, rtol=1e-5)
    np.testing.assert_allclose(b.discount.numpy().ravel()[mid], GAMMA ** 3, rtol=1e-6)
    # the bootstrap observation is the one 3 steps on
    np.testing.assert_array_equal(b.next_obs[mid, 0].numpy(), obs[t[mid] + 2, 0] + 1000)


def test_a_bad_nstep_is_refused_naming_the_range():
    with pytest.raises(ValueError, match=r"nstep.*\[1, 1000\]"):
        build(env_id="dmc:cartpole_swingup", obs="states", frames=1000, seed=0, hidden_dim=8,
              agent_overrides={"nstep": 0})
