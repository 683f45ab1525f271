"""The gymnasium wrapper and the Stable-Baselines3 callback, on short runs of Pendulum."""

import gymnasium as gym
import numpy as np
import pytest

from otil.integrations.gymnasium import OTRewardWrapper
from otil.rewards import make_rewarder
from tests.conftest import smooth_traj


def demos():
    return [smooth_traj(50, 3, seed) for seed in range(3)]


def stateless_rewarder():
    # fixed expert statistics and cold solves: the same observations always get the same rewards, so tests can
    # recompute them
    return make_rewarder("otil", demos(), preprocessor="expert_standardize", top_k=2, warm_start=False)


def pendulum(T=50):
    return gym.wrappers.TimeLimit(gym.make("Pendulum-v1").unwrapped, max_episode_steps=T)


@pytest.mark.parametrize("mode", ["zero", "env"])
def test_wrapper_hands_the_episode_rewards_over_at_its_end(mode):
    seen = []
    env = OTRewardWrapper(pendulum(), rewarder=stateless_rewarder(), reward=mode,
                          on_episode=lambda r, o: seen.append((r, o)))
    env.reset(seed=0)
    next_obs, returned, true = [], [], []
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        next_obs.append(obs)
        returned.append(r)
        true.append(info["true_reward"])
        done = term or trunc
        assert ("otil_rewards" in info) == done  # only the last step knows the episode's rewards
    assert info["otil_rewards"].shape == (50,) and info["otil_rewards"].dtype == np.float32
    np.testing.assert_allclose(info["otil_rewards"], stateless_rewarder()(np.stack(next_obs)), rtol=1e-5)
    assert info["true_return"] == pytest.approx(sum(true))
    assert returned == ([0.0] * 50 if mode == "zero" else true)
    assert len(seen) == 1 and np.array_equal(seen[0][1], np.stack(next_obs))


def test_wrapper_rejects_bad_input():
    with pytest.raises(ValueError, match="reward must be one of zero, env"):
        OTRewardWrapper(pendulum(), rewarder=stateless_rewarder(), reward="true")
    env = OTRewardWrapper(pendulum(5), rewarder=lambda o: np.zeros(len(o) + 1))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"returned shape \(6,\) for 5 observations"):
        for _ in range(5):
            env.step(env.action_space.sample())


def test_sb3_callback_relabels_every_finished_episode_in_the_replay_buffer():
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env

    from otil.integrations.sb3 import OTRelabelCallback

    venv = make_vec_env(lambda: pendulum(50), n_envs=2, seed=0)
    # several envs: SB3 trains every step (episodic training takes one env), on whatever the buffer holds
    model = SAC("MlpPolicy", venv, learning_starts=60, batch_size=32, policy_kwargs={"net_arch": [32, 32]},
                seed=0, device="cpu")
    cb = OTRelabelCallback(rewarder=stateless_rewarder())
    model.learn(total_timesteps=2 * 130, callback=cb)  # 2 envs x 130 steps: 2 episodes each, and 30 steps more
    buf, r = model.replay_buffer, stateless_rewarder()
    assert cb.episodes == 4 and buf.pos == 130
    for env in range(2):
        for start in (0, 50):  # each finished episode holds its own OT rewards, in its own rows
            rows = slice(start, start + 50)
            np.testing.assert_allclose(buf.rewards[rows, env], r(buf.next_observations[rows, env]), rtol=1e-5)
        assert (buf.rewards[100:130, env] == 0).all()  # the unfinished episode: no true reward leaks in
    assert not np.allclose(buf.rewards[:100], 0)


def test_sb3_callback_names_what_it_cannot_do():
    from stable_baselines3 import PPO, SAC

    from otil.integrations.sb3 import OTRelabelCallback

    with pytest.raises(TypeError, match="off-policy"):
        PPO("MlpPolicy", pendulum(), n_steps=64, device="cpu").learn(64, callback=OTRelabelCallback(rewarder=stateless_rewarder()))
    with pytest.raises(ValueError, match="optimize_memory_usage=False"):
        SAC("MlpPolicy", pendulum(), optimize_memory_usage=True, replay_buffer_kwargs={"handle_timeout_termination": False},
            device="cpu").learn(10, callback=OTRelabelCallback(rewarder=stateless_rewarder()))


def test_the_sb3_example_runs_end_to_end(tmp_path):
    import os
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    res = subprocess.run([sys.executable, os.path.join(root, "examples", "sb3_sac_cartpole.py"), "--frames", "2000",
                          "--eval-every", "1000", "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "SB3 SAC + otil rewarder: final true return" in res.stdout and "2 episodes relabelled" in res.stdout  # 2000 frames at repeat 8: 2 episodes
    assert len((tmp_path / "eval.csv").read_text().splitlines()) == 3  # header + 2 evaluations


class _Walk(gym.Env):
    """A 1-D walk whose episodes end (terminated) after exactly 7 steps: no time-limit bootstrap."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.x = 0, 0.0
        return np.array([self.x, self.t], np.float32), {}

    def step(self, action):
        self.t += 1
        self.x += 1.0 if action else -1.0
        return np.array([self.x, self.t], np.float32), 1.0, self.t == 7, False, {}


def test_sb3_rollout_callback_relabels_whole_and_cut_episodes_and_recomputes_advantages():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from otil.integrations.sb3 import OTRolloutCallback

    class Check(OTRolloutCallback):  # what SB3 trains on: the buffer after the callback's rollout end
        seen: list = []

        def _on_rollout_end(self):
            super()._on_rollout_end()
            b = self.model.rollout_buffer
            self.seen.append((b.rewards.copy(), b.observations.copy(), b.values.copy(), b.episode_starts.copy(),
                              b.returns.copy(), b.advantages.copy(), self.locals["values"].cpu().numpy().ravel(),
                              self.locals["dones"].copy()))

    # the reward of an episode's step is its time index (from the observation), so a cut episode's
    # prefix and the whole episode give its steps the same rewards; 10 steps per rollout cut episodes of 7
    rewarder = lambda obs: obs[:, 1].astype(np.float32)  # noqa: E731
    env = make_vec_env(_Walk, n_envs=2, seed=0)
    model = PPO("MlpPolicy", env, n_steps=10, batch_size=20, n_epochs=1, gamma=0.9, gae_lambda=0.8, seed=0)
    cb = Check(rewarder=rewarder)
    model.learn(60, callback=cb)
    assert len(cb.seen) == 3 and cb.episodes == 8  # 3 rollouts of 10 steps in 2 envs: 4 whole 7-step episodes each
    for rewards, obs, values, starts, returns, adv, last_values, dones in cb.seen:
        t_next = obs[:, :, 1] + 1  # the step's next observation's time index = its reward
        np.testing.assert_allclose(rewards, t_next)  # every row: whole episodes and cut ones, no true reward (1.0)
        gae = np.zeros(2)
        for step in reversed(range(10)):  # GAE of the relabelled rewards, as SB3 computes it
            nonterm = 1.0 - (dones.astype(float) if step == 9 else starts[step + 1])
            nxt = last_values if step == 9 else values[step + 1]
            delta = rewards[step] + 0.9 * nxt * nonterm - values[step]
            gae = delta + 0.9 * 0.8 * nonterm * gae
            np.testing.assert_allclose(adv[step], gae, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(returns, adv + values, rtol=1e-5, atol=1e-5)


def test_sb3_rollout_callback_refuses_off_policy_models():
    from stable_baselines3 import DQN

    from otil.integrations.sb3 import OTRolloutCallback

    model = DQN("MlpPolicy", _Walk(), learning_starts=0)
    with pytest.raises(TypeError, match="on-policy SB3 model.*off-policy: OTRelabelCallback"):
        model.learn(10, callback=OTRolloutCallback(rewarder=lambda o: np.zeros(len(o), np.float32)))
