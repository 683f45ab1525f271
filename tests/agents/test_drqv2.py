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


def test_the_encoder_folds_its_input_scaling_into_the_first_convolution_exactly():
    # DrQ-v2 encodes conv(x / 255 - 0.5); otil's forward computes it as (W / 255) * x + (b - 0.5 sum W)
    from otil.nn import ConvEncoder

    torch.manual_seed(0)
    enc = ConvEncoder(obs_shape=(9, 20, 20), channels=8)
    x = torch.randint(0, 256, (5, 9, 20, 20), dtype=torch.uint8)
    reference = enc.convnet(x.float() / 255.0 - 0.5).flatten(1)
    assert torch.allclose(enc(x), reference, atol=1e-6)
    enc.precision = "bfloat16"  # the same network under bfloat16 autocast: close, not equal
    assert torch.allclose(enc(x), reference, atol=5e-3) and not torch.equal(enc(x), reference)
    with pytest.raises(ValueError, match="precision must be float32 or bfloat16, got 'half'"):
        ConvEncoder(obs_shape=(9, 20, 20), precision="half")


def test_precision_auto_resolves_to_what_the_machine_runs_natively_and_a_run_records_it(monkeypatch):
    from otil import device
    from otil.train.run import build

    monkeypatch.setattr(device, "bf16_is_native", lambda dev="cpu": False)
    assert device.resolve_precision("auto") == "float32" and device.resolve_precision("bfloat16") == "bfloat16"
    monkeypatch.setattr(device, "bf16_is_native", lambda dev="cpu": True)
    assert device.resolve_precision("auto") == "bfloat16"
    *_, agent, _, _, config = build(env_id="dmc:cartpole_swingup", obs="pixels", frames=1000, seed=0, hidden_dim=8,
                                    env_kwargs={"size": 32, "action_repeat": 8})
    assert config.precision == "bfloat16" == agent.precision == agent.encoder.precision  # not "auto"
    assert agent.actor.trunk.bf16 and agent.critic.trunk.bf16
    with pytest.raises(ValueError, match=r"precision \(--agent precision=\.\.\.\) must be one of auto, float32, bfloat16"):
        DrQv2Config(precision="fp16")


def test_a_bfloat16_update_tracks_the_float32_one_on_the_same_batch():
    # the same weights and batch: the critic loss and the updated weights agree to bfloat16's precision
    from otil.data import PixelReplayBuffer

    rng = np.random.default_rng(0)
    rb = PixelReplayBuffer(capacity=100, frame_shape=(3, 24, 24), action_shape=(1,), shift=4)
    T = 40
    obs = rng.integers(0, 255, (T, 9, 24, 24), dtype=np.uint8)
    rb.add_episode(obs=obs, action=rng.uniform(-1, 1, (T, 1)).astype(np.float32), reward=rng.random(T).astype(np.float32),
                   next_obs=np.roll(obs, -1, axis=0), terminated=False)
    agents = [DrQv2(obs_shape=(9, 24, 24), action_dim=1, seed=0, config=DrQv2Config(
        hidden_dim=32, batch_size=32, seed_frames=0, update_every=1, encoder_channels=8, precision=p))
        for p in ("float32", "bfloat16")]
    agents[1].load_state_dict(agents[0].state_dict())
    losses = []
    for agent in agents:
        torch.manual_seed(1)
        losses.append(agent.update(rb, 10)["critic_loss"])
    assert losses[0] == pytest.approx(losses[1], rel=0.02)
    for p, q in zip(agents[0].encoder.parameters(), agents[1].encoder.parameters()):
        assert torch.allclose(p, q, atol=1e-3)


def test_a_pixel_run_made_before_precision_existed_resumes_in_float32(tmp_path):
    import json
    import os

    from otil.train.run import resume_args, rl

    out = str(tmp_path / "pix")
    rl(env_id="dmc:cartpole_swingup", obs="pixels", out=out, frames=1000, eval_every=1000, eval_episodes=1,
       progress=False, hidden_dim=8, seed_frames=1000, env_kwargs={"action_repeat": 8, "size": 24})
    path = os.path.join(out, "config.json")
    cfg = json.load(open(path))
    assert resume_args(out, "rl")["agent_overrides"].get("precision") is None  # recorded: resumes as it ran
    del cfg["agent_config"]["precision"]  # as an older otil wrote it
    json.dump(cfg, open(path, "w"))
    assert resume_args(out, "rl")["agent_overrides"]["precision"] == "float32"


def _saturated_bandit(penalty):
    # reward = a in 1-step episodes (best: a = 1), the actor's output bias set to -20: mu = tanh(u) = -1, and
    # tanh'(u) ~ 1e-17, so the Q gradient cannot reach the actor (what a pixel run at lr 1e-3 does to itself)
    torch.manual_seed(0)
    agent = _bandit_agent(actor_pre_tanh_penalty=penalty)
    with torch.no_grad():
        agent.actor.policy[-1].bias.fill_(-20.0)
    rb = ReplayBuffer(capacity=5000, obs_shape=(1,), action_shape=(1,))
    obs = np.zeros(1, np.float32)
    for step in range(1, 400):
        a = agent.act(obs, step, eval_mode=False)
        rb.add_episode(obs=obs[None], action=a[None], reward=a[None].astype(np.float64), next_obs=obs[None],
                       terminated=True)
        agent.update(rb, step)
    return float(agent.act(obs, 0, eval_mode=True)[0])


def test_a_saturated_actor_stays_stuck_and_the_pre_tanh_penalty_frees_it():
    assert _saturated_bandit(0.0) < -0.99
    assert _saturated_bandit(1e-3) > 0.9


def test_the_pre_tanh_penalty_adds_w_times_the_mean_square_of_u_to_the_actor_loss():
    a, b = _bandit_agent(), _bandit_agent(actor_pre_tanh_penalty=0.5)
    b.load_state_dict(a.state_dict())
    h, std = torch.randn(32, 1), torch.tensor(0.0)
    u = a.actor.pre_tanh(h)
    assert torch.allclose(b._actor_loss(h, std) - a._actor_loss(h, std), 0.5 * u.pow(2).mean())
    with pytest.raises(ValueError, match="actor_pre_tanh_penalty"):
        DrQv2Config(actor_pre_tanh_penalty=-1.0)


def test_the_temporal_contrast_is_infonce_over_the_batch_against_a_transcription():
    # ATC's loss written out per anchor: z = LN(W_c h), p = z + MLP(z), z'_j = LN'(W'_c h'_j) (momentum copy),
    # loss = mean_i -log( exp(p_i W z'_i) / sum_j exp(p_i W z'_j) )
    from otil.agents.drqv2 import TemporalContrast

    torch.manual_seed(0)
    head = TemporalContrast(20, latent=6, hidden=8)
    with torch.no_grad():  # a target that differs from the online compressor, as after training
        for p in head.target.parameters():
            p.add_(0.1 * torch.randn_like(p))
    h, hp = torch.randn(5, 20), torch.randn(5, 20)

    def w(t):
        return t.detach().double().numpy()

    def ln(x, mod):
        x = x @ w(mod[0].weight).T + w(mod[0].bias)
        x = (x - x.mean(-1, keepdims=True)) / np.sqrt(x.var(-1, keepdims=True) + mod[1].eps)
        return x * w(mod[1].weight) + w(mod[1].bias)

    hd, hpd = h.double().numpy(), hp.double().numpy()
    z = ln(hd, head.compressor)
    m = head.predictor
    p = z + np.maximum(z @ w(m[0].weight).T + w(m[0].bias), 0) @ w(m[2].weight).T + w(m[2].bias)
    zt = ln(hpd, head.target)
    W = w(head.W)
    want = np.mean([-(p[i] @ W @ zt[i]) + np.log(sum(np.exp(p[i] @ W @ zt[j]) for j in range(5))) for i in range(5)])
    loss, accuracy = head.loss(h, hp)
    assert float(loss) == pytest.approx(want, rel=1e-5)
    assert float(accuracy) == pytest.approx(np.mean([np.argmax([p[i] @ W @ zt[j] for j in range(5)]) == i for i in range(5)]))
    # only the online head gets gradients; the target follows it by tau
    loss.backward()
    assert head.W.grad is not None and all(q.grad is None for q in head.target.parameters())
    before = [q.clone() for q in head.target.parameters()]
    head.update_target()
    for b, q, o in zip(before, head.target.parameters(), head.compressor.parameters()):
        assert torch.allclose(q, b + 0.01 * (o - b))


def _brightening_replay(T=42, size=24):
    # one episode whose frames say where in time they are, whatever the random shift: noise on a level 5 t
    from otil.data import PixelReplayBuffer

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 20, (T + 3, 3, size, size), dtype=np.uint8)
    frames += (5 * np.arange(T + 3, dtype=np.uint8))[:, None, None, None]
    obs = np.stack([frames[t:t + 3].reshape(9, size, size) for t in range(T)])
    nxt = np.stack([frames[t + 1:t + 4].reshape(9, size, size) for t in range(T)])
    rb = PixelReplayBuffer(capacity=200, frame_shape=(3, size, size), action_shape=(1,), shift=2)
    rb.add_episode(obs=obs, action=rng.uniform(-1, 1, (T, 1)).astype(np.float32), reward=np.zeros(T, np.float32),
                   next_obs=nxt, terminated=False)
    return rb


def test_the_temporal_contrast_trains_the_encoder_to_tell_frames_apart_in_time():
    rb = _brightening_replay()
    cfg = dict(hidden_dim=32, batch_size=32, seed_frames=0, update_every=1, encoder_channels=8, precision="float32",
               lr=1e-3)
    agent = DrQv2(obs_shape=(9, 24, 24), action_dim=1, seed=0, config=DrQv2Config(temporal_contrast_weight=1.0, **cfg))
    plain = DrQv2(obs_shape=(9, 24, 24), action_dim=1, seed=0, config=DrQv2Config(**cfg))
    first = agent.update(rb, 10)
    assert first["contrast_loss"] == pytest.approx(np.log(32), abs=1.0)  # chance: log(batch)
    for step in range(11, 160):
        out = agent.update(rb, step)
        plain.update(rb, step)
    assert out["contrast_loss"] < 0.5 * first["contrast_loss"] and out["contrast_accuracy"] > 0.3  # chance 1/32
    assert "contrast_loss" not in plain.update(rb, 200)
    # the encoder learned from it: the same seed without the contrast ends elsewhere
    assert not all(torch.allclose(p, q) for p, q in zip(agent.encoder.parameters(), plain.encoder.parameters()))
    # checkpoints carry the head; a config without it refuses states
    again = DrQv2(obs_shape=(9, 24, 24), action_dim=1, seed=1, config=DrQv2Config(temporal_contrast_weight=1.0, **cfg))
    again.load_state_dict(agent.state_dict())
    assert torch.equal(again.contrast.W, agent.contrast.W)
    with pytest.raises(ValueError, match="temporal_contrast_weight trains the conv encoder"):
        DrQv2(obs_shape=(4,), action_dim=1, config=DrQv2Config(temporal_contrast_weight=1.0))
    with pytest.raises(ValueError, match="temporal_contrast_weight"):
        DrQv2Config(temporal_contrast_weight=-1.0)
