import numpy as np
import pytest

from otil.envs import EnvError, make


def run_episode(env, max_steps=10_000):
    obs, info = env.reset(seed=0)
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        total += r
        n += 1
        if term or trunc or n >= max_steps:
            return obs, info, total, n, term, trunc


def test_dmc_states_episode_is_500_steps_of_1000_frames():
    env = make("dmc:cartpole_swingup", seed=0)
    assert env.action_repeat == 2
    obs, info = env.reset(seed=0)
    assert obs.shape == (5,) and obs.dtype == np.float32
    assert np.array_equal(obs, info["state"])
    obs, info, total, n, term, trunc = run_episode(env)
    assert n == 500 and trunc and not term
    assert 0 <= total <= 1000


def test_dmc_reward_is_summed_over_the_action_repeat():
    e1 = make("dmc:cartpole_swingup", seed=3, action_repeat=1)
    e2 = make("dmc:cartpole_swingup", seed=3, action_repeat=2)
    e1.reset(seed=3), e2.reset(seed=3)
    a = np.array([0.3], np.float32)
    r1 = e1.step(a)[1] + e1.step(a)[1]
    obs2, r2, *_ = e2.step(a)
    assert r2 == pytest.approx(r1)


def test_dmc_pixels_stack_three_frames_and_record_the_state():
    env = make("dmc:cartpole_swingup", obs="pixels", seed=0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (9, 84, 84) and obs.dtype == np.uint8
    assert info["pixels"].shape == (3, 84, 84) and info["state"].shape == (5,)
    assert np.array_equal(obs[:3], obs[6:])  # reset repeats the first frame
    obs2, *_ , info2 = env.step(env.action_space.sample())
    assert np.array_equal(obs2[:3], obs[3:6]) and np.array_equal(obs2[6:], info2["pixels"])


def test_dmc_same_seed_same_trajectory():
    def roll(seed):
        env = make("dmc:walker_walk", seed=seed)
        env.reset(seed=seed)
        rng = np.random.default_rng(0)
        return np.array([env.step(rng.uniform(-1, 1, 6).astype(np.float32))[0] for _ in range(20)])
    assert np.array_equal(roll(1), roll(1)) and not np.array_equal(roll(1), roll(2))


def test_atari_dqn_preprocessing():
    env = make("atari:Pong", seed=0)
    assert env.action_repeat == 4
    obs, info = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8 and np.array_equal(info["pixels"], obs)
    prev = obs
    for t in range(40):  # the stack is oldest first: each step shifts it by one frame
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert obs.shape == (4, 84, 84) and np.array_equal(obs[:-1], prev[1:]), t
        prev = obs


def test_atari_reward_is_summed_over_the_four_skipped_frames():
    import ale_py
    import gymnasium as gym

    gym.register_envs(ale_py)
    ours = make("atari:Breakout", seed=0, noop_max=0)
    raw = gym.make("ALE/Breakout-v5", frameskip=1, repeat_action_probability=0.0, full_action_space=False)
    ours.reset(seed=3)
    raw.reset(seed=3)
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(400):
        a = int(rng.integers(4))
        _, r, term, trunc, _ = ours.step(a)
        raw_r = 0.0
        for _ in range(4):
            _, rr, raw_term, raw_trunc, _ = raw.step(a)
            raw_r += rr
            if raw_term or raw_trunc:
                break
        assert r == raw_r
        total += r
        if term or trunc:
            break
    assert total > 0  # the comparison saw rewards, not only zeros


def test_atari_seeding_same_seed_same_play_other_seed_other_play():
    def roll(seed):
        env = make("atari:Pong", seed=seed)
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        for _ in range(30):
            frames.append(env.step(1)[0])
        return np.stack(frames)

    assert np.array_equal(roll(1), roll(1)) and not np.array_equal(roll(1), roll(2))  # 0-30 random no-ops


def test_gym_classic_control():
    env = make("gym:Pendulum-v1", seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,) and obs.dtype == np.float32 and env.action_repeat == 1
    *_, n, term, trunc = run_episode(env)
    assert n == 200 and trunc


@pytest.mark.parametrize(
    "env_id,obs,match",
    [
        ("cartpole", None, "PREFIX:NAME"),
        ("mujoco:Ant", None, "valid: dmc, atari, gym"),
        ("dmc:cartpole_swing", None, "valid: .*cartpole_swingup"),
        ("atari:Pongg", None, "valid: .*Pong"),
        ("atari:Pong", "states", "pixels only"),
        ("gym:NoSuchEnv-v0", None, "unknown gymnasium"),
        ("dmc:cartpole_swingup", "rgb", "states, pixels"),
    ],
)
def test_bad_ids(env_id, obs, match):
    with pytest.raises(EnvError, match=match):
        make(env_id, obs=obs)


def test_pixels_for_an_env_that_cannot_render_here():
    try:
        import pygame  # noqa: F401
        pytest.skip("pygame installed: CartPole can render")
    except ImportError:
        pass
    with pytest.raises(EnvError, match="cannot render"):
        make("gym:CartPole-v1", obs="pixels")


def test_a_frame_size_is_refused_outside_dmc_with_an_env_error():
    """Atari frames are 84 x 84 (the paper's preprocessing) and gym tasks have none: ``size`` is refused by name,
    not passed on to fail as a TypeError inside ALE or gymnasium."""
    for env_id in ("atari:Pong", "gym:Pendulum-v1"):
        with pytest.raises(EnvError, match="is not a DMC task"):
            make(env_id, size=64)


def test_a_custom_gym_env_is_made_from_its_module_as_gymnasium_does(tmp_path, monkeypatch):
    (tmp_path / "otil_test_envs.py").write_text(
        "import gymnasium as gym\nimport numpy as np\n\n"
        "class Walk(gym.Env):\n"
        "    observation_space = gym.spaces.Box(-1, 1, (2, 2), np.float32)\n"
        "    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)\n"
        "    def reset(self, seed=None, options=None):\n"
        "        super().reset(seed=seed)\n"
        "        return np.zeros((2, 2), np.float32), {}\n"
        "    def step(self, a):\n"
        "        return np.ones((2, 2), np.float32), 1.0, False, True, {}\n\n"
        "gym.register('OtilTestWalk-v0', entry_point=Walk)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    env = make("gym:otil_test_envs:OtilTestWalk-v0", seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and env.env_id == "gym:otil_test_envs:OtilTestWalk-v0"  # the module kept, for resume
    with pytest.raises(EnvError, match="cannot import 'no_such_module_xyz'"):
        make("gym:no_such_module_xyz:Env-v0")
    with pytest.raises(EnvError, match="gym:MODULE:ENV-ID"):
        make("gym::Env-v0")
