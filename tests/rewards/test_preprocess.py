"""Preprocessors: statistics, refresh periods, encoder syncing, expert-embedding caching."""

import numpy as np
import pytest
import torch
from torch import nn

from otil.nn import ConvEncoder
from otil.rewards import make_rewarder
from tests.conftest import smooth_traj


def test_expert_standardize_uses_concatenated_demo_statistics():
    demos = [smooth_traj(30, 3, i) * 4 + 1 for i in range(3)]
    r = make_rewarder("pwil", demos)
    X = np.concatenate(demos)
    np.testing.assert_allclose(r.preprocessor.mean.numpy(), X.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(r.preprocessor.std.numpy(), X.std(0), rtol=1e-5)


def test_agent_standardize_refreshes_every_p_episodes_and_logs_std():
    demos = [smooth_traj(30, 3, i) for i in range(3)]
    r = make_rewarder("otil", demos, update_every=2)
    pre = r.preprocessor
    calls = []
    orig = pre.transform
    pre.transform = lambda x: calls.append(len(x)) or orig(x)  # count expert re-embeddings
    a0, a1, a2 = (smooth_traj(20, 3, 10 + i) * (i + 1) for i in range(3))
    r(a0)
    np.testing.assert_allclose(pre.mean.numpy(), a0.mean(0), rtol=1e-5, atol=1e-6)
    n0 = len(calls)
    r(a1)  # episode 1: P = 2, statistics of episode 0 kept, expert embeddings cached
    np.testing.assert_allclose(pre.mean.numpy(), a0.mean(0), rtol=1e-5, atol=1e-6)
    assert len(calls) == n0 + 1
    r(a2)  # episode 2: refresh, demos re-embedded
    np.testing.assert_allclose(pre.std.numpy(), a2.std(0), rtol=1e-5)
    assert len(calls) == n0 + 1 + 1 + len(demos)
    assert [h[0] for h in pre.std_history] == [0, 2]
    assert pre.std_history[1][2] == pytest.approx(float(a2.std(0).max()), rel=1e-5)


class Counting(nn.Module):
    def __init__(self):
        super().__init__()
        self.enc = ConvEncoder(obs_shape=(3, 16, 16))
        self.calls = 0

    def forward(self, x):
        self.calls += 1
        return self.enc(x)


def pixel_demos(n=3, T=6):
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, size=(T, 3, 16, 16), dtype=np.uint8) for _ in range(n)]


def test_pixel_otil_defaults_and_target_encoder_sync():
    demos = pixel_demos()
    agent_encoder = Counting()
    r = make_rewarder("otil", demos, encoder=agent_encoder)
    assert r.config.preprocessor == "target_encoder" and r.config.top_k == 1 and r.config.scale == 200.0
    target = r.preprocessor.net
    assert target is not agent_encoder  # a copy
    out = r(demos[0])
    assert out.shape == (6,) and np.isfinite(out).all() and r.last_info["chosen"] == [0]
    calls = target.calls
    r(demos[1])
    assert target.calls == calls + 1  # only the agent trajectory: expert embeddings cached
    with torch.no_grad():
        for p in agent_encoder.parameters():
            p.add_(0.1)
    before = r(demos[1])
    r.sync(agent_encoder)  # Eq. (10): copy the RL encoder's weights
    for p, q in zip(agent_encoder.parameters(), target.parameters()):
        assert torch.equal(p, q)
    calls = target.calls
    after = r(demos[1])
    assert target.calls == calls + 1 + len(demos)  # re-embedded after the sync
    assert not np.allclose(before, after)


def test_live_encoder_recomputes_every_episode_and_random_encoder_is_frozen():
    demos = pixel_demos()
    live = Counting()
    r = make_rewarder("otil", demos, preprocessor="encoder", encoder=live)
    r(demos[0])
    c = live.calls
    r(demos[0])
    assert live.calls == c + 1 + len(demos)
    rnd = make_rewarder("otil", demos, preprocessor="random_encoder", warm_start=False)  # pure calls
    out1 = rnd(demos[2])
    rnd.sync(Counting())  # ignored: the random encoder never changes
    np.testing.assert_allclose(rnd(demos[2]), out1)
    assert rnd.last_info["chosen"] == [2]


def test_discriminator_step_increases_the_ot_cost():
    torch.manual_seed(0)
    demos = [smooth_traj(40, 4, i) for i in range(3)]
    agent = smooth_traj(40, 4, 9)
    r = make_rewarder("sil", demos)
    first = r.update(agent)["discriminator_ot_cost"]
    for _ in range(30):
        last = r.update(agent)["discriminator_ot_cost"]
    assert last > first
    assert np.isfinite(r(agent)).all()


def test_discriminator_on_pixels():
    demos = pixel_demos(2, 5)
    r = make_rewarder("sil", demos)
    out = r(demos[0])
    assert out.shape == (5,) and np.isfinite(out).all()
    assert "discriminator_ot_cost" in r.update(demos[1])


class _Pool(nn.Module):
    """A fixed embedding with no parameters: the newest frame, average-pooled."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.avg_pool2d(x[:, -1:].float(), 4).flatten(1)


def test_an_encoder_without_parameters_embeds():
    demos = pixel_demos()
    r = make_rewarder("otil", demos, preprocessor="target_encoder", encoder=_Pool())
    out = r(demos[1])
    assert np.isfinite(out).all() and r.last_info["chosen"] == [1]
