"""--compile: torch.compile of the backbones' losses (otil.agents.compiled), its fallback and its plumbing."""

import json
import warnings

import numpy as np
import pytest
import torch

from otil.agents import DQN, SAC, DQNConfig, SACConfig
from otil.agents.batched import BatchedDDPG
from otil.agents.compiled import COMPILE_MODES, check_mode, compile_losses
from otil.agents.drqv2 import DrQv2Config
from otil.cli import build_parser
from otil.data import ReplayBuffer


def _batch(k: int = 2, b: int = 5, obs: int = 3, act: int = 2):
    g = torch.Generator().manual_seed(0)
    return (torch.randn(k, b, obs, generator=g), torch.rand(k, b, act, generator=g) * 2 - 1,
            torch.randn(k, b, obs, generator=g), torch.rand(k, b, generator=g), torch.full((k, b), 0.99))


def _ddpg() -> BatchedDDPG:
    return BatchedDDPG(obs_dim=3, action_dim=2, seeds=[0, 1], config=DrQv2Config(hidden_dim=8, feature_dim=4))


@pytest.fixture
def no_cxx():
    """A machine without a working C++ compiler, as Inductor sees it (a real compilation failure, not a mock)."""
    import torch._inductor.config as inductor

    torch._dynamo.reset()
    with inductor.patch({"cpp.cxx": ("/nonexistent/c++",)}):
        yield
    torch._dynamo.reset()


def test_modes_are_checked_and_the_cli_offers_the_same_ones():
    assert check_mode(None) is None and check_mode("default") == "default"
    with pytest.raises(ValueError, match="--compile must be one of default, reduce-overhead"):
        check_mode("max-speed")
    parser = build_parser()
    for command in ("rl", "train", "expert"):
        sub = parser._subparsers._group_actions[0].choices[command]
        (flag,) = [a for a in sub._actions if "--compile" in a.option_strings]
        assert tuple(flag.choices) == COMPILE_MODES, command


def test_an_agent_without_losses_to_compile_is_refused_by_name():
    dqn = DQN(obs_shape=(4, 84, 84), num_actions=3, config=DQNConfig(), action_repeat=4, seed=0)
    with pytest.raises(ValueError, match="DQN has none to compile"):
        compile_losses(dqn, mode="default")
    assert compile_losses(dqn, mode=None) is dqn  # off: nothing changes


def test_a_compiled_loss_and_its_gradients_equal_the_eager_ones():
    # DDPG's critic loss with the smoothing noise at std 0 is deterministic, so eager and compiled must agree
    eager, compiled = _ddpg(), compile_losses(_ddpg(), mode="default")
    batch, zero = _batch(), torch.tensor(0.0)
    grads = []
    for agent in (eager, compiled):
        loss, q = agent._critic_loss(*batch, zero)
        assert ("CompiledFunction" in loss.grad_fn.name()) == (agent is compiled)  # Inductor's graph ran, not eager
        loss.sum().backward()
        grads.append([p.grad.clone() for p in agent.q1.parameters()])
        assert agent is eager or agent._critic_loss.fallback_reason is None
    (le, qe), (lc, qc) = eager._critic_loss(*batch, zero), compiled._critic_loss.eager(*batch, zero)
    torch.testing.assert_close(lc, le)
    torch.testing.assert_close(qc, qe)
    torch.testing.assert_close(compiled._critic_loss(*batch, zero)[0], le, rtol=1e-5, atol=1e-6)
    for ge, gc in zip(*grads):
        torch.testing.assert_close(gc, ge, rtol=1e-5, atol=1e-6)


def test_a_failed_compilation_warns_once_and_runs_eagerly(no_cxx):
    agent = compile_losses(_ddpg(), mode="default")
    batch, zero = _batch(), torch.tensor(0.0)
    want = _ddpg()._critic_loss(*batch, zero)[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first = agent._critic_loss(*batch, zero)[0]
        second = agent._critic_loss(*batch, zero)[0]
    messages = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(messages) == 1 and "BatchedDDPG._critic_loss failed" in messages[0] and "C++ compiler" in messages[0]
    assert "runs eagerly" in messages[0]
    torch.testing.assert_close(first, want)
    torch.testing.assert_close(second, want)


def test_an_error_in_the_loss_itself_still_surfaces(no_cxx):
    agent = compile_losses(_ddpg(), mode="default")
    obs, action, next_obs, reward, discount = _batch()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(RuntimeError):  # a wrongly shaped observation fails eagerly too
            agent._critic_loss(obs[..., :2], action, next_obs, reward, discount, torch.tensor(0.0))


def test_rl_records_compile_and_finishes_after_a_fallback(tmp_path, no_cxx):
    from otil.train.run import rl

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = rl(env_id="dmc:cartpole_swingup", out=str(tmp_path / "r"), frames=1200, hidden_dim=16, seed_frames=1000,
               eval_every=1200, eval_episodes=1, progress=False, compile_mode="default",
               agent_overrides={"batch_size": 32})
    assert np.isfinite(s["final_eval_return"])
    assert sum("SAC._critic_loss failed" in str(w.message) for w in caught) == 1
    assert json.load(open(tmp_path / "r" / "config.json"))["args"]["compile_mode"] == "default"
    with pytest.raises(ValueError, match="--compile must be one of"):
        rl(env_id="dmc:cartpole_swingup", out=str(tmp_path / "bad"), frames=1000, compile_mode="fast", progress=False)


@pytest.mark.slow
def test_sac_learns_a_one_step_bandit_with_compiled_losses():
    # test_rl_smoke's bandit, with both losses compiled: the compiled gradients must still drive learning
    torch.manual_seed(0)
    agent = compile_losses(SAC(obs_dim=1, action_dim=1, config=SACConfig(hidden_dim=64, lr=3e-3, batch_size=64,
                                                                         seed_frames=0, update_every=1),
                               action_repeat=1, seed=0), mode="default")
    rb = ReplayBuffer(capacity=5000, obs_shape=(1,), action_shape=(1,))
    obs = np.zeros(1, np.float32)
    for step in range(1, 1500):
        a = agent.act(obs, step, eval_mode=False)
        rb.add_episode(obs=obs[None], action=a[None], reward=np.array([-(a[0] - 0.5) ** 2]), next_obs=obs[None],
                       terminated=True)
        agent.update(rb, step)
    assert agent._critic_loss.fallback_reason is None and agent._actor_loss.fallback_reason is None
    assert abs(agent.act(obs, 0, eval_mode=True)[0] - 0.5) < 0.15
