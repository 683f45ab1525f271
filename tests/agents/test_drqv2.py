"""DrQ-v2's agent on flat states: the DDPG backbone of Table 2's state setting (``--backbone ddpg``)."""

import numpy as np
import pytest
import torch

from otil.agents import DrQv2, DrQv2Config
from otil.data import ReplayBuffer


def _bandit_agent(**kw):
    cfg = DrQv2Config(hidden_dim=64, feature_dim=16, lr=3e-3, batch_size=64, seed_frames=0, update_every=1,
                      std_schedule_steps=1000, **kw)
    return DrQv2(obs_shape=(1,), action_dim=1, config=cfg, action_repeat=1, seed=0)


def test_ddpg_on_states_learns_a_one_step_bandit():
    # reward = -(a - 0.5)^2 in 1-step episodes: the deterministic policy must move to 0.5 (it starts near 0)
    torch.manual_seed(0)
    agent = _bandit_agent()
    assert isinstance(agent.encoder, torch.nn.Identity) and agent.encoder_opt is None
    rb = ReplayBuffer(capacity=5000, obs_shape=(1,), action_shape=(1,))
    obs = np.zeros(1, np.float32)
    start = agent.act(obs, 0, eval_mode=True)[0]
    for step in range(1, 1500):
        a = agent.act(obs, step, eval_mode=False)
        rb.add_episode(obs=obs[None], action=a[None], reward=np.array([-(a[0] - 0.5) ** 2]), next_obs=obs[None],
                       terminated=True)
        agent.update(rb, step)
    assert abs(start - 0.5) > 0.2 and abs(agent.act(obs, 0, eval_mode=True)[0] - 0.5) < 0.1
    assert agent.std(1500) == pytest.approx(0.1)  # the schedule ended at its floor


def test_state_dict_round_trip_without_an_encoder_optimiser():
    a, b = _bandit_agent(), _bandit_agent()
    for p in a.actor.parameters():
        p.data.add_(1.0)
    state = a.state_dict()
    assert "encoder_opt" not in state
    b.load_state_dict(state)
    obs = np.full(1, 0.3, np.float32)
    assert b.act(obs, 0, eval_mode=True) == pytest.approx(a.act(obs, 0, eval_mode=True))


def test_observations_must_be_pixel_stacks_or_flat_states():
    with pytest.raises(ValueError, match=r"pixel stacks \(C, H, W\) or flat states \(d,\).*\(3, 4\)"):
        DrQv2(obs_shape=(3, 4), action_dim=1)


def test_the_noise_schedule_counts_agent_steps_as_drqv2_does():
    cfg = DrQv2Config(hidden_dim=8, feature_dim=4, std_schedule_steps=500_000)
    agent = DrQv2(obs_shape=(1,), action_dim=1, config=cfg, action_repeat=2, seed=0)
    # 250k agent steps (500k frames at repeat 2) are half way: std 0.55, not the 0.1 a frame count gives
    assert agent.std(250_000) == pytest.approx(0.55) and agent.std(500_000) == pytest.approx(0.1)


def test_runs_made_with_the_frame_schedule_load_with_the_same_noise():
    from otil.train.run import build

    _, _, agent, _, _, cfg = build(env_id="dmc:cartpole_swingup", obs="states", frames=1000, seed=0, hidden_dim=8,
                                   backbone="ddpg", agent_overrides={"std_schedule_frames": 1_000_000})
    assert cfg.std_schedule_steps == 500_000 and agent.std(250_000) == pytest.approx(0.55)
