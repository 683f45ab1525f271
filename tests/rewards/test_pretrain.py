"""The tcn_encoder preprocessor: an encoder trained on demo frames by single-view time-contrastive learning."""

import numpy as np
import pytest
import torch

from otil.rewards import RewarderInputError
from otil.rewards.pretrain import train_tcn


def _videos(n=3, T=40, size=16, seed=0):
    """A bright bar sweeping left to right over noise: the bar's column is the task's phase, t / T."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        v = rng.integers(0, 60, size=(T, 3, size, size), dtype=np.uint8)
        for t in range(T):
            c = int(t * (size - 2) / (T - 1))
            v[t, :, :, c:c + 2] = 250
        out.append(v)
    return out


def test_frames_near_in_time_embed_closer_than_far_ones_across_demos():
    videos = _videos()
    net, losses = train_tcn(videos, steps=150, anchors=12, videos_per_step=3, channels=8, pad=1, seed=0)
    assert np.mean(losses[-15:]) < 0.7 * np.mean(losses[:15])
    held_out = _videos(n=1, seed=7)[0]  # a fourth demo, not trained on: its phase should map to the same place
    z = torch.nn.functional.normalize(net(torch.as_tensor(held_out)), dim=-1)
    ref = torch.nn.functional.normalize(net(torch.as_tensor(videos[0])), dim=-1)
    nearest = (z @ ref.T).argmax(1).numpy()  # for each held-out frame, the most similar frame of demo 0
    assert np.mean(np.abs(nearest - np.arange(40))) < 6  # the same phase, not an arbitrary frame
    assert not any(p.requires_grad for p in net.parameters())


def test_the_preprocessor_trains_once_is_deterministic_and_keeps_its_weights_across_a_resume():
    from otil.rewards.preprocess import make_preprocessor

    videos = _videos(n=2, T=30)
    a, b = (make_preprocessor("tcn_encoder", seed=3) for _ in range(2))
    for p in (a, b):
        p.steps = 5
        p.fit_demos(videos)
    assert torch.equal(a.transform(videos[0]), b.transform(videos[0])) and a.pretrain_info["steps"] == 5
    c = make_preprocessor("tcn_encoder", seed=4)
    c.steps = 5
    c.fit_demos(videos)
    assert not torch.equal(c.transform(videos[0]), a.transform(videos[0]))
    c.load_state_dict(a.state_dict())
    assert torch.equal(c.transform(videos[0]), a.transform(videos[0])) and c.pretrain_info == a.pretrain_info
    a.sync(torch.nn.Linear(1, 1))  # the agent's encoder is not used
    assert torch.equal(a.transform(videos[0]), b.transform(videos[0]))


def test_states_and_short_demos_are_refused_with_the_reason():
    with pytest.raises(RewarderInputError, match=r"embeds pixel observations.*\(T, C, H, W\)"):
        train_tcn([np.zeros((40, 5), np.float32)])
    with pytest.raises(RewarderInputError, match="demos of at least 16 steps.*the shortest has 10"):
        train_tcn(_videos(T=10))
