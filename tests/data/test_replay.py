import numpy as np
import pytest
import torch

from otil.data import ReplayBuffer


def episode(T, start=0.0, d=2):
    obs = (start + np.arange(T, dtype=np.float32))[:, None].repeat(d, 1)
    return dict(obs=obs, action=np.zeros((T, 1), np.float32), reward=np.arange(T, dtype=np.float32) + start,
                next_obs=obs + 1)


def test_nstep_returns_stop_at_episode_end_and_bootstrap_correctly():
    rb = ReplayBuffer(capacity=100, obs_shape=(2,), action_shape=(1,), nstep=3, gamma=0.5)
    rb.add_episode(**episode(5), terminated=True)
    rng = np.random.default_rng(0)
    b = rb.sample(200, rng)
    t = b.obs[:, 0].numpy().astype(int)
    for k in range(200):
        i = t[k]
        h = min(3, 5 - i)
        ret = sum(0.5**j * (i + j) for j in range(h))
        assert b.reward[k].item() == pytest.approx(ret)
        assert b.next_obs[k, 0].item() == i + h
        terminal = i + h == 5
        assert b.discount[k].item() == pytest.approx(0.0 if terminal else 0.5**h)


def test_truncated_episode_bootstraps():
    rb = ReplayBuffer(capacity=10, obs_shape=(2,), action_shape=(1,), nstep=1, gamma=0.9)
    rb.add_episode(**episode(3), terminated=False)
    b = rb.sample(50, np.random.default_rng(0))
    assert (b.discount.numpy() == np.float32(0.9)).all()


def test_ring_buffer_wraps_and_keeps_windows_consistent():
    rb = ReplayBuffer(capacity=7, obs_shape=(2,), action_shape=(1,), nstep=2, gamma=1.0)
    for e in range(4):
        rb.add_episode(**episode(3, start=100 * e), terminated=True)
    assert len(rb) == 7
    b = rb.sample(500, np.random.default_rng(1))
    # every sampled window stays inside one episode
    assert ((b.next_obs[:, 0] - b.obs[:, 0]) <= 2).all() and ((b.next_obs[:, 0] - b.obs[:, 0]) >= 1).all()


def test_bad_episodes_rejected():
    rb = ReplayBuffer(capacity=10, obs_shape=(2,), action_shape=(1,))
    ep = episode(3)
    ep["reward"] = ep["reward"][:2]
    with pytest.raises(ValueError, match="one non-zero length"):
        rb.add_episode(**ep, terminated=True)
    ep = episode(3)
    ep["reward"][1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        rb.add_episode(**ep, terminated=True)


def _pixel_episode(rng, T, k=3):
    frames = rng.integers(0, 255, size=(T + 1, 3, 16, 16), dtype=np.uint8)
    stacks = np.stack([np.concatenate([frames[max(t - j, 0)] for j in range(k - 1, -1, -1)]) for t in range(T + 1)])
    return {"obs": stacks[:-1], "action": rng.normal(size=(T, 1)).astype(np.float32),
            "reward": rng.normal(size=T).astype(np.float32), "next_obs": stacks[1:], "terminated": False}


@pytest.mark.parametrize("episodes", [2, 9])  # 9 episodes of 7 wrap both rings (capacity 40, 62 frames)
def test_pixel_replay_checkpoints_only_its_used_part_and_resumes_exactly(episodes):
    import io

    import torch

    from otil.data import PixelReplayBuffer
    from otil.train import checkpoint as ckpt

    rng = np.random.default_rng(0)
    make = lambda: PixelReplayBuffer(capacity=40, frame_shape=(3, 16, 16), action_shape=(1,), frame_stack=3)  # noqa: E731
    rb = make()
    for _ in range(episodes):
        rb.add_episode(**_pixel_episode(rng, 7))
    buf = io.BytesIO()
    torch.save(ckpt.to_safe(rb.state_dict()), buf)  # as checkpoints are written and read (weights_only)
    state = ckpt.from_safe(torch.load(io.BytesIO(buf.getvalue()), weights_only=True))
    assert len(state["frames"]) == min(8 * episodes, rb.frame_cap) and len(state["action"]) == min(7 * episodes, 40)
    if episodes == 2:  # 16 frames of 62 saved, not the whole ring
        assert len(buf.getvalue()) < rb.frames.nbytes / 2
    back = make()
    back.load_state_dict(state)
    a, b = rb.sample(64, np.random.default_rng(1)), back.sample(64, np.random.default_rng(1))
    for f in ("obs", "action", "reward", "discount", "next_obs"):
        assert torch.equal(getattr(a, f), getattr(b, f))
    ep = _pixel_episode(rng, 7)
    rb.add_episode(**ep)
    back.add_episode(**ep)  # the resumed ring goes on writing where the first one would
    assert np.array_equal(rb.frames, back.frames) and rb.fpos == back.fpos


def test_a_checkpointed_buffer_grows_into_a_larger_one_as_if_built_with_it():
    """``--resume --frames`` rebuilds the replay larger; the saved ring goes on in order."""
    big, full = (ReplayBuffer(capacity=c, obs_shape=(2,), action_shape=(1,), nstep=2, gamma=0.9) for c in (12, 6))
    for e in range(2):  # two episodes of 3 fill the small ring exactly: its next write is at 0
        for rb in (big, full):
            rb.add_episode(**episode(3, start=100 * e), terminated=False)
    assert full.pos == 0 and len(full) == 6
    grown = ReplayBuffer(capacity=12, obs_shape=(2,), action_shape=(1,), nstep=2, gamma=0.9)
    grown.load_state_dict(full.state_dict())
    for rb in (big, grown):
        rb.add_episode(**episode(3, start=200), terminated=True)
    assert len(grown) == len(big) == 9 and grown.pos == big.pos == 9
    a, b = big.sample(64, np.random.default_rng(3)), grown.sample(64, np.random.default_rng(3))
    for f in ("obs", "action", "reward", "discount", "next_obs"):
        assert torch.equal(getattr(a, f), getattr(b, f))


def test_a_wrapped_or_too_large_checkpoint_is_refused_with_the_reason():
    rb = ReplayBuffer(capacity=7, obs_shape=(2,), action_shape=(1,))
    for e in range(3):
        rb.add_episode(**episode(3, start=100 * e), terminated=True)  # 9 transitions in 7: wrapped, next write at 2
    with pytest.raises(ValueError, match="has wrapped and cannot grow to 20"):
        ReplayBuffer(capacity=20, obs_shape=(2,), action_shape=(1,)).load_state_dict(rb.state_dict())
    with pytest.raises(ValueError, match="holds 7 transitions, more than this buffer's capacity 5"):
        ReplayBuffer(capacity=5, obs_shape=(2,), action_shape=(1,)).load_state_dict(rb.state_dict())


def test_pixel_replay_grows_on_resume_as_if_built_larger():
    from otil.data import PixelReplayBuffer

    rng = np.random.default_rng(0)
    make = lambda c: PixelReplayBuffer(capacity=c, frame_shape=(3, 16, 16), action_shape=(1,), frame_stack=3)  # noqa: E731
    small, big = make(14), make(40)
    for _ in range(2):  # 14 transitions fill the small ring exactly
        ep = _pixel_episode(rng, 7)
        small.add_episode(**ep)
        big.add_episode(**ep)
    assert small.pos == 0
    grown = make(40)
    grown.load_state_dict(small.state_dict())
    ep = _pixel_episode(rng, 7)
    for rb in (big, grown):
        rb.add_episode(**ep)
    assert (grown.pos, grown.fpos, len(grown)) == (big.pos, big.fpos, len(big)) == (21, 24, 21)
    a, b = big.sample(64, np.random.default_rng(1)), grown.sample(64, np.random.default_rng(1))
    for f in ("obs", "action", "reward", "discount", "next_obs"):
        assert torch.equal(getattr(a, f), getattr(b, f))
    for _ in range(3):  # 5 episodes of 7 in 14: wrapped
        small.add_episode(**_pixel_episode(rng, 7))
    with pytest.raises(ValueError, match="has wrapped"):
        make(40).load_state_dict(small.state_dict())


def _offset(served, sampled, pad=4):
    """The (dy, dx) at which ``sampled`` is a crop of ``served`` replicate-padded by ``pad``, or None."""
    padded = np.pad(served, ((0, 0), (pad, pad), (pad, pad)), mode="edge")
    h, w = served.shape[1:]
    return next(((dy, dx) for dy in range(2 * pad + 1) for dx in range(2 * pad + 1)
                 if np.array_equal(padded[:, dy:dy + h, dx:dx + w], sampled)), None)


def test_a_shifted_pixel_replay_samples_drqv2_random_shift_crops_of_the_served_stacks():
    # shift=4: each sampled stack is the served stack, replicate-padded by 4 and cropped at one offset in
    # [0, 8]^2 for all its frames; obs and next_obs independently; every offset occurs
    from otil.data import PixelReplayBuffer

    ep = _pixel_episode(np.random.default_rng(0), 7)
    plain = PixelReplayBuffer(capacity=40, frame_shape=(3, 16, 16), action_shape=(1,), frame_stack=3)
    shifted = PixelReplayBuffer(capacity=40, frame_shape=(3, 16, 16), action_shape=(1,), frame_stack=3, shift=4)
    for rb in (plain, shifted):
        rb.add_episode(**ep)
    a, b = plain.sample(400, np.random.default_rng(1)), shifted.sample(400, np.random.default_rng(1))
    assert not a.shifted and b.shifted and b.obs.dtype == torch.uint8 and b.obs.shape == a.obs.shape
    assert torch.equal(a.reward, b.reward) and torch.equal(a.action, b.action)  # the same transitions
    offsets = {f: [_offset(x, y) for x, y in zip(getattr(a, f).numpy(), getattr(b, f).numpy())]
               for f in ("obs", "next_obs")}
    assert None not in offsets["obs"] + offsets["next_obs"], "a sampled stack is not a crop of the served one"
    seen = set(offsets["obs"])
    assert {dy for dy, _ in seen} == set(range(9)) and {dx for _, dx in seen} == set(range(9))
    assert sum(p != q for p, q in zip(offsets["obs"], offsets["next_obs"])) > 350  # drawn independently (80/81)


def test_a_shifted_pixel_replay_resumes_from_an_unpadded_checkpoint_and_refuses_a_mismatch():
    # runs checkpointed before the replay stored padded frames resume into the padded one
    from otil.data import PixelReplayBuffer

    rng = np.random.default_rng(0)
    make = lambda s: PixelReplayBuffer(capacity=40, frame_shape=(3, 16, 16), action_shape=(1,), shift=s)  # noqa: E731
    old, new = make(0), make(4)
    for _ in range(3):
        ep = _pixel_episode(rng, 7)
        old.add_episode(**ep)
        new.add_episode(**ep)
    back = make(4)
    back.load_state_dict(old.state_dict())
    assert np.array_equal(back.frames, new.frames)
    with pytest.raises(ValueError, match=r"checkpointed frames are shaped \(3, 24, 24\).*shift 0"):
        make(0).load_state_dict(new.state_dict())
    with pytest.raises(ValueError, match=r"shift must be in \[0, 16\)"):
        make(16)
