"""SAC's update schedule: ``updates_per_step`` gradient steps per due update, each on a fresh mini-batch."""

from dataclasses import asdict

import numpy as np
import pytest
import torch

from otil.agents import SAC, SACConfig
from otil.data import ReplayBuffer

CFG = SACConfig(hidden_dim=32, lr=1e-3, batch_size=16, seed_frames=0, update_every=1)


def _replay() -> ReplayBuffer:
    rng = np.random.default_rng(0)
    r = ReplayBuffer(capacity=200, obs_shape=(3,), action_shape=(2,))
    r.add_episode(obs=rng.normal(size=(50, 3)).astype(np.float32),
                  action=rng.uniform(-1, 1, size=(50, 2)).astype(np.float32),
                  reward=rng.normal(size=50).astype(np.float32),
                  next_obs=rng.normal(size=(50, 3)).astype(np.float32), terminated=False)
    return r


def _weights(agent: SAC) -> list[torch.Tensor]:
    sd = agent.state_dict()
    return [t.clone() for key in ("actor", "critic", "critic_target") for t in sd[key].values()] + [sd["log_alpha"]]


@pytest.mark.parametrize("ups", [2, 3])
def test_k_updates_per_step_are_k_single_updates_on_successive_batches(monkeypatch, ups):
    """One call with ``updates_per_step=k`` equals k calls of one update each (the same generator draws the
    same k batches), weights and optimiser state alike; the metrics are the last update's."""
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)  # no policy noise: both paths deterministic
    many = SAC(obs_dim=3, action_dim=2, config=SACConfig(**{**asdict(CFG), "updates_per_step": ups}),
               action_repeat=1, seed=0)
    one = SAC(obs_dim=3, action_dim=2, config=CFG, action_repeat=1, seed=0)
    replay = _replay()
    got = many.update(replay, 0)
    for step in range(ups):
        want = one.update(replay, step)
    assert got == pytest.approx(want, rel=1e-6)
    for a, b in zip(_weights(many), _weights(one)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert many.rng.bit_generator.state == one.rng.bit_generator.state


def test_no_update_is_due_before_the_seed_frames_or_off_schedule():
    agent = SAC(obs_dim=3, action_dim=2, config=SACConfig(**{**asdict(CFG), "updates_per_step": 4, "update_every": 2}),
                action_repeat=1, seed=0)
    before = _weights(agent)
    assert agent.update(_replay(), 1) == {}  # 1 % update_every: not due, however many updates per step
    for a, b in zip(before, _weights(agent)):
        assert torch.equal(a, b)
    assert agent.update(_replay(), 2)


@pytest.mark.parametrize("bad", [0, -1, 1.5])
def test_a_bad_updates_per_step_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="updates_per_step"):
        SACConfig(updates_per_step=bad)
