"""BatchedSAC: K seeds in one batched computation are K separate SAC agents (issue 24).

With the policy noise set to zero (both code paths draw it with ``torch.randn_like``), a batched
update must give every seed exactly the losses and weights its own SAC gets from the same batch; a
seed's slice must round-trip through SAC's checkpoint format; and with noise the batched agent must
learn a bandit as SAC does.
"""

from dataclasses import asdict

import numpy as np
import pytest
import torch

from otil.agents import SAC, SACConfig
from otil.agents.batched import BatchedSAC
from otil.data import ReplayBuffer

SEEDS = [0, 1, 2]
CFG = SACConfig(hidden_dim=32, lr=1e-3, batch_size=16, seed_frames=0, update_every=1)


def _replays(seed: int, obs_dim: int = 3, action_dim: int = 2) -> list[ReplayBuffer]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in SEEDS:
        r = ReplayBuffer(capacity=200, obs_shape=(obs_dim,), action_shape=(action_dim,))
        T = 50
        r.add_episode(obs=rng.normal(size=(T, obs_dim)).astype(np.float32),
                      action=rng.uniform(-1, 1, size=(T, action_dim)).astype(np.float32),
                      reward=rng.normal(size=T).astype(np.float32),
                      next_obs=rng.normal(size=(T, obs_dim)).astype(np.float32), terminated=False)
        out.append(r)
    return out


def _flat(agent: SAC) -> torch.Tensor:
    sd = agent.state_dict()
    parts = [t.flatten() for key in ("actor", "critic", "critic_target") for t in sd[key].values()]
    return torch.cat([*parts, sd["log_alpha"].reshape(1)])


@pytest.mark.parametrize("delay,target,ups", [(0, -1.0, 1), (2, -1.0, 1), (0, -3.0, 1), (2, -1.0, 3)])
def test_a_batched_update_is_each_seeds_own_update(monkeypatch, delay, target, ups):
    """delay 2: the critic alone at steps 0-1; ups 3: three updates per step, each on fresh batches."""
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)  # no policy noise: both paths deterministic
    cfg = SACConfig(**{**asdict(CFG), "actor_delay_frames": delay, "target_entropy_per_dim": target,
                       "updates_per_step": ups})
    separate = [SAC(obs_dim=3, action_dim=2, config=cfg, action_repeat=1, seed=s) for s in SEEDS]
    batched = BatchedSAC(obs_dim=3, action_dim=2, seeds=SEEDS, config=cfg, action_repeat=1)
    for k, a in enumerate(separate):  # built as separate runs build them: the same initial weights
        assert torch.equal(_flat(batched.agent(k)), _flat(a))
    replays = _replays(0)
    for step in range(3):
        got = batched.update(replays, step)
        want = [a.update(r, step) for a, r in zip(separate, replays)]
        for g, w in zip(got, want):
            assert g.keys() == w.keys() and all(abs(g[n] - w[n]) <= 1e-4 * (1 + abs(w[n])) for n in w), (g, w)
    for k, a in enumerate(separate):
        torch.testing.assert_close(_flat(batched.agent(k)), _flat(a), rtol=1e-4, atol=1e-5)
    obs = np.random.default_rng(1).normal(size=(len(SEEDS), 3)).astype(np.float32)
    acts = batched.act(obs, 10, eval_mode=True)
    for k, a in enumerate(separate):
        np.testing.assert_allclose(acts[k], a.act(obs[k], 10, eval_mode=True), rtol=1e-4, atol=1e-5)


def test_a_seed_round_trips_through_sacs_checkpoint_and_resumes_identically(monkeypatch):
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)
    replays = _replays(1)
    batched = BatchedSAC(obs_dim=3, action_dim=2, seeds=SEEDS, config=CFG, action_repeat=1)
    for step in range(2):
        batched.update(replays, step)
    states = batched.state_dicts()
    fresh = []
    for s, sd in zip(SEEDS, states):
        a = SAC(obs_dim=3, action_dim=2, config=CFG, action_repeat=1, seed=100 + s)
        a.load_state_dict(sd)  # SAC's own format: what otil eval and a separate resume read
        fresh.append(a)
    resumed = BatchedSAC(obs_dim=3, action_dim=2, seeds=SEEDS, config=CFG, action_repeat=1)
    resumed.load_agents(fresh)
    a_next, b_next = batched.update(replays, 2), resumed.update(replays, 2)
    assert a_next == b_next  # same weights, Adam moments and step counts, replay generators
    for k in range(len(SEEDS)):
        assert torch.equal(_flat(batched.agent(k)), _flat(resumed.agent(k)))
    with pytest.raises(ValueError, match="needs 3 agents"):
        resumed.load_agents(fresh[:2])


def test_bfloat16_products_stay_close_to_float32_and_bad_dtypes_are_named(monkeypatch):
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)
    replays = _replays(2)
    full, half = (BatchedSAC(obs_dim=3, action_dim=2, seeds=SEEDS, config=CFG, action_repeat=1, matmul_dtype=d)
                  for d in ("float32", "bfloat16"))
    for step in range(3):
        got, want = half.update(replays, step), full.update(replays, step)
        for g, w in zip(got, want):
            assert all(abs(g[n] - w[n]) <= 0.05 * (1 + abs(w[n])) for n in w), (g, w)
    assert half.actor.weights[0].dtype == torch.float32  # master weights stay float32
    with pytest.raises(ValueError, match="matmul_dtype must be one of float32, bfloat16"):
        BatchedSAC(obs_dim=3, action_dim=2, seeds=SEEDS, config=CFG, matmul_dtype="float16")


@pytest.mark.parametrize("matmul_dtype", ["float32", "bfloat16"])
def test_batched_seeds_each_learn_a_one_step_bandit(matmul_dtype):
    # reward = -(a - 0.5)^2 for 1-step episodes: every seed's mean action must approach 0.5 (as SAC's test)
    torch.manual_seed(0)
    cfg = SACConfig(hidden_dim=64, lr=3e-3, batch_size=64, seed_frames=0, update_every=1)
    agent = BatchedSAC(obs_dim=1, action_dim=1, seeds=[0, 1, 2, 3], config=cfg, action_repeat=1,
                       matmul_dtype=matmul_dtype)
    replays = [ReplayBuffer(capacity=5000, obs_shape=(1,), action_shape=(1,)) for _ in range(agent.k)]
    obs = np.zeros((agent.k, 1), np.float32)
    for step in range(1500):
        acts = agent.act(obs, step, eval_mode=False)
        for r, a in zip(replays, acts):
            r.add_episode(obs=obs[:1], action=a[None], reward=np.array([-(a[0] - 0.5) ** 2], np.float32),
                          next_obs=obs[:1], terminated=True)
        agent.update(replays, step)
    final = agent.act(obs, 10**6, eval_mode=True)[:, 0]
    assert np.all(np.abs(final - 0.5) < 0.15), final
    assert len(set(np.round(final, 6))) == agent.k  # four different seeds, not one agent four times


DDPG_CFG = dict(hidden_dim=32, feature_dim=8, lr=1e-3, batch_size=16, seed_frames=0, update_every=1, std_schedule_steps=100)


def _flat_ddpg(agent) -> torch.Tensor:
    sd = agent.state_dict()
    return torch.cat([t.flatten() for key in ("actor", "critic", "critic_target") for t in sd[key].values()])


@pytest.mark.parametrize("delay", [0, 2])  # 2: steps 0 and 1 update the critic alone (actor_delay_frames)
def test_a_batched_ddpg_update_is_each_seeds_own_update_and_round_trips_its_checkpoint(monkeypatch, delay):
    from otil.agents.batched import BatchedDDPG
    from otil.agents.drqv2 import DrQv2, DrQv2Config

    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)  # no exploration / smoothing noise: deterministic
    cfg = DrQv2Config(**DDPG_CFG, actor_delay_frames=delay)
    separate = [DrQv2(obs_shape=(3,), action_dim=2, config=cfg, action_repeat=1, seed=s) for s in SEEDS]
    batched = BatchedDDPG(obs_dim=3, action_dim=2, seeds=SEEDS, config=cfg, action_repeat=1)
    for k, a in enumerate(separate):
        assert torch.equal(_flat_ddpg(batched.agent(k)), _flat_ddpg(a))
    replays = _replays(3)
    for step in range(3):
        got = batched.update(replays, step)
        want = [a.update(r, step) for a, r in zip(separate, replays)]
        for g, w in zip(got, want):
            assert g.keys() == w.keys() and all(abs(g[n] - w[n]) <= 1e-4 * (1 + abs(w[n])) for n in w), (g, w)
    for k, a in enumerate(separate):
        torch.testing.assert_close(_flat_ddpg(batched.agent(k)), _flat_ddpg(a), rtol=1e-4, atol=1e-5)
    obs = np.random.default_rng(1).normal(size=(len(SEEDS), 3)).astype(np.float32)
    acts = batched.act(obs, 10, eval_mode=True)
    for k, a in enumerate(separate):
        np.testing.assert_allclose(acts[k], a.act(obs[k], 10, eval_mode=True), rtol=1e-4, atol=1e-5)
    fresh = []
    for s, sd in zip(SEEDS, batched.state_dicts()):  # DrQv2's own format: what a separate resume reads
        a = DrQv2(obs_shape=(3,), action_dim=2, config=cfg, action_repeat=1, seed=100 + s)
        a.load_state_dict(sd)
        fresh.append(a)
    resumed = BatchedDDPG(obs_dim=3, action_dim=2, seeds=SEEDS, config=cfg, action_repeat=1)
    resumed.load_agents(fresh)
    assert batched.update(replays, 3) == resumed.update(replays, 3)  # Adam moments and generators came along


def test_the_temperature_rises_below_its_target_entropy_and_falls_above_it():
    # a tanh-squashed Gaussian in [-1, 1]^2 has entropy at most 2 log 2: a target of +10 per dim is out of
    # reach (alpha must rise), one of -10 per dim is far below the policy's (alpha must fall)
    for target, sign in ((10.0, 1.0), (-10.0, -1.0)):
        cfg = SACConfig(**{**asdict(CFG), "target_entropy_per_dim": target})
        agent, batched = SAC(obs_dim=3, action_dim=2, config=cfg, seed=0), BatchedSAC(
            obs_dim=3, action_dim=2, seeds=SEEDS, config=cfg)
        assert agent.target_entropy == batched.target_entropy == 2 * target
        before = float(agent.log_alpha)
        agent.update(_replays(0)[0], 0)
        batched.update(_replays(0), 0)
        assert sign * (float(agent.log_alpha) - before) > 0
        assert all(sign * (float(la) - before) > 0 for la in batched.log_alpha)
    with pytest.raises(ValueError, match="target_entropy_per_dim"):
        SACConfig(target_entropy_per_dim=float("nan"))
