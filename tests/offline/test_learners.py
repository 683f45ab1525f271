"""The offline learners: TorchRL's IQL and TD3+BC losses against a transcription of the papers' definitions,
and what otil builds around them (the cosine schedule, the delayed actor, checkpoints, acting)."""

import math

import numpy as np
import pytest
import torch

pytest.importorskip("torchrl")

from otil.offline.learners import OfflineLearner, TD3BCConfig, IQLConfig, make_config  # noqa: E402

D, A, B = 5, 2, 64


def _batch(seed=0, terminated_every=7):
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(B, D, generator=g), "action": torch.rand(B, A, generator=g) * 2 - 1,
            "reward": torch.randn(B, generator=g), "next_obs": torch.randn(B, D, generator=g),
            "terminated": (torch.arange(B) % terminated_every == 0).float()}


def _net(params, td_module):
    """The network inside ``td_module`` run with ``params`` (a TorchRL functional parameter set)."""
    def run(*x):
        with params.to_module(td_module):
            return td_module.module(*x)
    return run


def test_iql_losses_are_the_papers_definitions():
    """IQL (Kostrikov et al. 2022, Eqs. 5, 6, 7): the expectile value loss on the target critics' minimum, the
    critics' squared TD error on V(s'), the advantage-weighted log-likelihood clipped at 100."""
    cfg = IQLConfig(expectile=0.7, temperature=3.0, discount=0.99)
    lrn = OfflineLearner(algo="iql", obs_dim=D, action_dim=A, config=cfg, total_updates=10, seed=1)
    L = lrn.loss
    with torch.no_grad():  # targets that differ from the online critics, so a swap of the two would show
        for p in L.target_qvalue_network_params.flatten_keys().values():
            p.add_(0.05 * torch.randn_like(p))
    b = _batch()
    out = L(lrn._tensordict(b))
    q = [_net(L.qvalue_network_params[i], L.qvalue_network) for i in range(2)]
    qt = [_net(L.target_qvalue_network_params[i], L.qvalue_network) for i in range(2)]
    v = _net(L.value_network_params, L.value_network)
    actor = lrn._policy
    with torch.no_grad():
        min_qt = torch.minimum(qt[0](b["obs"], b["action"]), qt[1](b["obs"], b["action"])).squeeze(-1)
        vs = v(b["obs"]).squeeze(-1)
        u = min_qt - vs
        value_loss = (torch.where(u > 0, 0.7, 0.3) * u ** 2).mean()
        y = b["reward"] + 0.99 * (1 - b["terminated"]) * v(b["next_obs"]).squeeze(-1)
        q_loss = sum(((qi(b["obs"], b["action"]).squeeze(-1) - y) ** 2).mean() for qi in q)
        with L.actor_network_params.to_module(L.actor_network):
            loc, scale = actor(b["obs"])
        logp = torch.distributions.Normal(loc, scale).log_prob(b["action"]).sum(-1)
        actor_loss = -(torch.exp(3.0 * u).clamp(max=100.0) * logp).mean()
    torch.testing.assert_close(out["loss_value"], value_loss, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out["loss_qvalue"], q_loss, rtol=1e-5, atol=1e-6)  # summed over the two critics
    torch.testing.assert_close(out["loss_actor"], actor_loss, rtol=1e-5, atol=1e-6)


def test_td3bc_actor_loss_is_lambda_q_against_behaviour_cloning():
    """TD3+BC (Fujimoto and Gu 2021, Eq. 3): -lambda Q_1(s, pi(s)) + (pi(s) - a)^2, lambda = alpha / mean |Q|."""
    lrn = OfflineLearner(algo="td3bc", obs_dim=D, action_dim=A, config=TD3BCConfig(alpha=2.5), total_updates=10)
    L = lrn.loss
    b = _batch(1)
    loss, _ = L.actor_loss(lrn._tensordict(b))
    q1 = _net(L.qvalue_network_params[0], L.qvalue_network)
    with torch.no_grad():
        with L.actor_network_params.to_module(L.actor_network):
            pi = lrn._policy(b["obs"])
        qv = q1(b["obs"], pi).squeeze(-1)
        want = -(2.5 / qv.abs().mean()) * qv.mean() + ((pi - b["action"]) ** 2).mean()
    torch.testing.assert_close(loss, want, rtol=1e-5, atol=1e-6)


def test_iql_actor_rate_decays_on_a_cosine_and_the_targets_follow_slowly():
    lrn = OfflineLearner(algo="iql", obs_dim=D, action_dim=A, config=IQLConfig(lr=1e-3, tau=0.005), total_updates=4)
    before = [p.clone() for p in lrn.loss.target_qvalue_network_params.flatten_keys().values()]
    online = [p.clone() for p in lrn.loss.qvalue_network_params.flatten_keys().values()]
    rates = []
    for i in range(4):
        m = lrn.update(_batch(i))
        rates.append(lrn.opt_actor.param_groups[0]["lr"])
        assert all(math.isfinite(x) for x in m.values())
    np.testing.assert_allclose(rates, [1e-3 * 0.5 * (1 + math.cos(math.pi * k / 4)) for k in (1, 2, 3, 4)], atol=1e-12)
    assert lrn.opt_critic.param_groups[0]["lr"] == 1e-3  # the critics' rate stays
    after = list(lrn.loss.target_qvalue_network_params.flatten_keys().values())
    moved = max(float((a - b).abs().max()) for a, b in zip(after, before))
    assert 0 < moved < max(float((o - b).abs().max()) for o, b in zip(online, before)) + 1e-2


def test_td3bc_updates_the_actor_every_second_step():
    lrn = OfflineLearner(algo="td3bc", obs_dim=D, action_dim=A, config=TD3BCConfig(policy_delay=2), total_updates=10)
    keys = [set(lrn.update(_batch(i))) for i in range(4)]
    assert ["loss_actor" in k for k in keys] == [False, True, False, True]


def test_state_dict_round_trips_through_a_safe_load(tmp_path):
    from otil.train import checkpoint as ckpt

    for algo, cfg in (("iql", IQLConfig()), ("td3bc", TD3BCConfig())):
        a = OfflineLearner(algo=algo, obs_dim=D, action_dim=A, config=cfg, total_updates=10, seed=3,
                           obs_mean=np.full(D, 0.5), obs_std=np.full(D, 2.0))
        for i in range(3):
            a.update(_batch(i))
        path = str(tmp_path / f"{algo}.pt")
        ckpt.save_atomic(a.state_dict(), path)
        b = OfflineLearner(algo=algo, obs_dim=D, action_dim=A, config=cfg, total_updates=10, seed=99)
        b.load_state_dict(ckpt.load(path))  # weights_only: tensors and plain containers
        obs = np.random.default_rng(0).normal(size=D).astype(np.float32)
        np.testing.assert_array_equal(a.act(obs), b.act(obs))
        assert b.updates == 3
        torch.manual_seed(7)  # TD3's target-policy noise
        ma = a.update(_batch(5))
        torch.manual_seed(7)
        mb = b.update(_batch(5))  # optimiser state came along too
        assert ma == pytest.approx(mb, rel=1e-6)
        with pytest.raises(ValueError, match="the saved learner is"):
            OfflineLearner(algo="td3bc" if algo == "iql" else "iql", obs_dim=D, action_dim=A,
                           config=TD3BCConfig() if algo == "iql" else IQLConfig(), total_updates=1).load_state_dict(
                ckpt.load(path))


def test_act_is_deterministic_within_bounds_and_standardises():
    lrn = OfflineLearner(algo="td3bc", obs_dim=D, action_dim=A, config=TD3BCConfig(), total_updates=1,
                         obs_mean=np.full(D, 3.0), obs_std=np.full(D, 2.0))
    obs = np.full(D, 3.0, np.float32)
    a = lrn.act(obs)
    assert a.shape == (A,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    np.testing.assert_array_equal(a, lrn.act(obs))
    with torch.no_grad():  # obs at the mean reaches the network as zeros
        np.testing.assert_allclose(a, lrn._policy(torch.zeros(1, D)).squeeze(0).numpy(), rtol=1e-6)


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="iql has no setting alpha"):
        make_config("iql", {"alpha": 2.5})
    with pytest.raises(ValueError, match="expectile must lie in"):
        make_config("iql", {"expectile": 1.0})
    with pytest.raises(ValueError, match="unknown offline learner 'cql'"):
        make_config("cql")
    with pytest.raises(ValueError, match="reward_scale"):
        make_config("td3bc", {"reward_scale": "max"})
    assert make_config("td3bc", {"alpha": 1.0}).alpha == 1.0
