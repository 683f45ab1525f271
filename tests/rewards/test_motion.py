"""The motion_encoder preprocessor: an inverse-dynamics embedding of what the last action moved."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from otil.data import PixelReplayBuffer
from otil.rewards import RewarderInputError, make_rewarder
from otil.rewards.motion import train_motion

SIZE, K = 16, 4
MOVES = {0: 0, 1: -1, 2: 1}  # Freeway's NOOP, UP, DOWN: the dot's row moves by this
BOTTOM = SIZE - 2


def _episode(actions, rng, *, distractor=True):
    """16 x 16 frames (T + 1) over a fixed noisy background, in stacks of 4: a dot the actions move up and
    down, as Freeway's chicken (it starts at the bottom, stops there, and starts again from the bottom once it
    reaches the top), and (``distractor``) a bright block that drifts left to right on its own, as Freeway's
    cars do, bigger than the dot."""
    y, frames = BOTTOM, []
    background = rng.integers(0, 30, size=(1, SIZE, SIZE), dtype=np.uint8)
    for t, a in enumerate([0, *actions]):
        y = min(y + MOVES[int(a)], BOTTOM)
        y = BOTTOM if y < 1 else y
        f = background.copy()
        f[0, y, 3] = 255
        if distractor:
            c = (t + int(rng.integers(2))) % (SIZE - 4)
            f[0, 10:14, c:c + 4] = 200
        frames.append(f)
    F = np.concatenate(frames)
    return np.stack([F[np.maximum(np.arange(t - K + 1, t + 1), 0)] for t in range(len(F))])  # (T + 1, K, H, W)


def _play(n, T, p_up, rng):
    acts = [np.where(rng.random(T) < p, 1, rng.integers(0, 3, T)) for p in p_up[:n]]
    return [_episode(a, rng) for a in acts], acts


def _pairs(episodes, actions):
    return np.concatenate([e[1:] for e in episodes]), np.concatenate(actions)


def test_it_predicts_the_last_action_from_one_observation_despite_a_bigger_moving_distractor():
    rng = np.random.default_rng(0)
    eps, acts = _play(16, 120, [0.0] * 16, rng)
    net, info = train_motion(*_pairs(eps, acts), frame_channels=1, discrete=True, num_actions=3, steps=600, seed=0)
    # the dot's step, not the block's drift (at the bottom, DOWN looks as NOOP does, as on Freeway)
    assert info["heldout_accuracy"] > max(0.65, info["chance"] + 0.2)
    assert info["loss_last"] < 0.5 * info["loss_first"]
    assert net(torch.as_tensor(eps[0][1:])).shape == (120, 50)


def test_a_motion_embeds_the_same_wherever_on_the_screen_it_happens():
    """The max over the image: an UP step at row 12 and at row 8 (a shift by the encoder's stride, 4) give the
    same features; an MLP on the flattened difference, this module's first version, gave different ones."""
    rng = np.random.default_rng(6)
    eps, acts = _play(8, 120, [0.0] * 8, rng)
    net, _ = train_motion(*_pairs(eps, acts), frame_channels=1, discrete=True, num_actions=3, steps=300, seed=0)

    def step(row, move):
        obs = np.zeros((2, 1, 2, SIZE, SIZE), np.uint8)
        obs[:, 0, 0, row, 4], obs[:, 0, 1, row + move, 4] = 255, 255
        return net(torch.as_tensor(obs[:, 0]))[0]

    up_low, up_high, down_low = step(12, -1), step(8, -1), step(12, 1)
    assert torch.allclose(up_low, up_high, atol=1e-5)
    assert (up_low - down_low).abs().max() > 0.1


def test_continuous_actions_are_regressed():
    rng = np.random.default_rng(1)
    eps, acts = [], []
    for _ in range(16):
        a = rng.uniform(-1, 1, size=(100, 1)).astype(np.float32)
        eps.append(_episode(np.where(a[:, 0] > 0, 2, 1), rng, distractor=False))  # down for a > 0, up otherwise
        acts.append(a)
    _, info = train_motion(*_pairs(eps, acts), frame_channels=1, discrete=False, steps=600, seed=0)
    assert info["heldout_r2"] > 0.5  # the sign of the action is in the frames, its size is not: R^2 near 0.75


def test_the_reward_ranks_episodes_by_how_often_they_do_what_the_demos_do():
    rng = np.random.default_rng(2)
    demos = [_episode(np.ones(120, int), rng) for _ in range(3)]  # the demonstrator always goes up
    r = make_rewarder("otil", demos, preprocessor="motion_encoder", setting="atari")
    r.preprocessor.steps = 1000  # of 4000 in a run: enough for the test's dot
    with pytest.raises(RewarderInputError, match="learns from the agent's own play"):
        r(demos[0][1:])
    seed_eps, seed_acts = _play(8, 120, [0.0] * 8, rng)  # the seed phase: uniform random actions
    r.fit_play(*_pairs(seed_eps, seed_acts), frame_channels=1, discrete=True, num_actions=3)
    p_up = np.linspace(0.0, 1.0, 8)
    eps, _ = _play(8, 120, p_up, rng)
    returns = [float(r(e[1:]).sum()) for e in eps]
    assert spearmanr(returns, p_up).statistic > 0.9
    # the state round trip gives the same rewards; a fresh rewarder refuses to score before it
    state = r.state_dict()
    r2 = make_rewarder("otil", demos, preprocessor="motion_encoder", setting="atari")
    r2.load_state_dict(state)
    assert np.array_equal(r2(eps[3][1:]), r(eps[3][1:]))
    old = {**state, "preprocessor": {k: v for k, v in state["preprocessor"].items() if k != "arch"}}
    with pytest.raises(RewarderInputError, match="MLP of otil before 2026-12-24"):
        r2.load_state_dict(old)  # a checkpoint of the first version's network


def test_within_an_episode_a_step_that_does_what_the_demos_do_earns_more_in_every_mix_of_actions():
    """The per-step credit DQN learns from (on Freeway, the MLP of this module's first version paid UP less
    than NOOP within an episode while ranking whole episodes right; docs/benchmarks/atari.md)."""
    rng = np.random.default_rng(7)
    demos = [_episode(np.ones(120, int), rng) for _ in range(3)]
    r = make_rewarder("otil", demos, preprocessor="motion_encoder", setting="atari")
    r.preprocessor.steps = 1000
    r.fit_play(*_pairs(*_play(8, 120, [0.0] * 8, rng)), frame_channels=1, discrete=True, num_actions=3)
    for p in (0.0, 0.2, 0.4, 0.7, 0.9):
        (e,), (a,) = _play(1, 300, [p], rng)
        step = r(e[1:])
        assert step[a == 1].mean() > max(step[a == 0].mean(), step[a == 2].mean()) + 1e-3, p


def test_fit_play_errors_name_the_problem():
    rng = np.random.default_rng(3)
    demos = [_episode(np.ones(40, int), rng) for _ in range(2)]
    with pytest.raises(RewarderInputError, match="does not learn from the agent's play"):
        make_rewarder("otil", demos, preprocessor="random_encoder", setting="atari").fit_play(
            demos[0][1:], np.ones(40, int), frame_channels=1, discrete=True, num_actions=3)
    r = make_rewarder("otil", demos, preprocessor="motion_encoder", setting="atari")
    with pytest.raises(RewarderInputError, match="at least 20"):
        r.fit_play(demos[0][1:5], np.ones(4, int), frame_channels=1, discrete=True, num_actions=3)
    with pytest.raises(RewarderInputError, match="2 frames of 3 channels"):
        r.fit_play(demos[0][1:], np.ones(40, int), frame_channels=3, discrete=True, num_actions=3)
    with pytest.raises(RewarderInputError, match="pixel observations"):
        make_rewarder("otil", [np.zeros((30, 4), np.float32)] * 3, preprocessor="motion_encoder")


@pytest.mark.parametrize("shift", [0, 2])
def test_the_replay_gives_each_transitions_newest_frames_and_action_and_relabels_its_episodes(shift):
    rng = np.random.default_rng(4)
    eps, acts = _play(3, 30, [0.0] * 3, rng)
    rb = PixelReplayBuffer(capacity=200, frame_shape=(1, SIZE, SIZE), action_shape=(), frame_stack=K,
                           action_dtype=np.int64, shift=shift)
    for e, a in zip(eps, acts):
        rb.add_episode(obs=e[:-1], action=a, reward=np.zeros(30, np.float32), next_obs=e[1:], terminated=False)
    obs, act = rb.recent_pairs()
    assert np.array_equal(obs, np.concatenate([e[1:, -2:] for e in eps])) and np.array_equal(act, np.concatenate(acts))
    seen = []

    def score(next_obs):
        seen.append(next_obs)
        return next_obs[:, -1].mean(axis=(1, 2)).astype(np.float32)

    assert rb.relabel(score) == 3
    assert all(np.array_equal(s, e[1:]) for s, e in zip(seen, eps))  # the stacks the environment served
    assert np.allclose(rb.reward[:90], np.concatenate([e[1:, -1].mean(axis=(1, 2)) for e in eps]))


def test_the_loop_rewards_zero_until_the_seed_phase_ends_then_fits_once_and_relabels():
    from otil.train.imitate import LoopRewarder

    rng = np.random.default_rng(5)
    demos = [_episode(np.ones(100, int), rng) for _ in range(2)]
    # cold solves: the relabelled rewards are compared with a later call's exactly
    rewarder = make_rewarder("otil", demos, preprocessor="motion_encoder", setting="atari", warm_start=False)
    rewarder.preprocessor.steps = 1000
    loop = LoopRewarder(rewarder=rewarder, agent=SimpleNamespace(seed_steps=500, num_actions=3))
    rb = PixelReplayBuffer(capacity=2000, frame_shape=(1, SIZE, SIZE), action_shape=(), frame_stack=K,
                           action_dtype=np.int64)
    eps, acts = _play(5, 100, [0.0] * 5, rng)
    for i, (e, a) in enumerate(zip(eps, acts)):
        r = loop(e[1:])
        assert not r.any()
        rb.add_episode(obs=e[:-1], action=a, reward=r, next_obs=e[1:], terminated=False)
        assert loop.update_step(rb, 100 * (i + 1) - 2) == {}  # before the agent's first update: nothing yet
    metrics = loop.update_step(rb, 499)  # the step before the agent's first update (its step 500)
    assert metrics["motion_heldout_accuracy"] > 0.6 and loop.fit_info["relabelled_episodes"] == 5
    assert np.allclose(rb.reward[:100], rewarder(eps[0][1:])) and rb.reward[:500].std() > 0
    assert loop.update_step(rb, 600) == {}  # once
    assert loop(eps[1][1:]).std() > 0
