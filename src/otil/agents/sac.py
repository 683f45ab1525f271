"""Soft Actor-Critic (Haarnoja et al. 2018) for DMC from states.

One readable file, drqv2-style API:

    agent = SAC(obs_dim=5, action_dim=1, config=SACConfig())
    action = agent.act(obs, step, eval_mode=False)
    metrics = agent.update(replay, step)

Critic: two Q networks, clipped double-Q target
y = r + discount * (min_i Q'_i(s', a') - alpha log pi(a'|s')), a' ~ pi(.|s'),
with Polyak-averaged targets (tau). Actor: tanh-squashed Gaussian maximising
min_i Q_i(s, a) - alpha log pi(a|s). Temperature alpha tuned to a target
entropy of -|A|. ``encoder`` is the identity for states (kept so a rewarder's
target encoder can always sync from ``agent.encoder``).
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from otil.agents.checks import check_config
from otil.data.replay import ReplayBuffer


@dataclass(frozen=True)
class SACConfig:
    """Hyper-parameters (defaults: the paper's Table 2 for DMC states)."""

    def __post_init__(self) -> None:
        check_config(self)  # bad values stop here, naming the valid range

    lr: float = 1e-4
    """Adam learning rate of actor, critic and temperature"""
    batch_size: int = 256
    """mini-batch size"""
    hidden_dim: int = 1024
    """width of the two hidden layers of actor and critic"""
    discount: float = 0.99
    """gamma"""
    tau: float = 0.01
    """critic target soft-update rate"""
    init_temperature: float = 0.1
    """initial alpha"""
    target_entropy_per_dim: float = -1.0
    """the temperature is tuned to a policy entropy of this times |A| (SAC's heuristic: -1, a target entropy
    of -|A|); lower asks for a more deterministic policy sooner, so alpha and the entropy bonus alpha H fall
    faster, which matters when the reward per step is small against alpha H (imitation early on,
    ``benchmarks/early_phase.py``)"""
    update_every: int = 2
    """one gradient update every this many agent steps"""
    updates_per_step: int = 1
    """gradient updates each time an update is due, each on a fresh mini-batch: the update-to-data ratio is
    ``updates_per_step / update_every`` per agent step (REDQ and DroQ take 20, with a critic ensemble or dropout
    to keep it stable; more than one costs that many times the update's compute per frame). Measured at 2 with
    `--scale 30` from states: ahead in the first half of 100k frames on cartpole_swingup and walker_walk, level
    at 100k (docs/benchmarks/early_phase.md)"""
    seed_frames: int = 12000
    """uniformly random actions for the first frames"""
    nstep: int = 1
    """n of the n-step returns the replay forms (Table 2: 1 for DMC states)"""
    actor_delay_frames: int = 0
    """critic-only updates for these frames after the seed frames: the actor and the temperature wait, so that
    a warm-started critic (``otil train --init-from``) learns the new reward before the policy moves (ORCA's
    authors: 12000)"""

    @classmethod
    def cpu(cls, **kw: Any) -> "SACConfig":
        """A smaller preset for CPU-only work (hidden 256), labelled as such in logs."""
        return cls(**{"hidden_dim": 256, **kw})


def _mlp(i: int, o: int, h: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, o))


class Actor(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = _mlp(obs_dim, 2 * action_dim, hidden)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self.net(obs).chunk(2, dim=-1)
        log_std = torch.tanh(log_std)
        log_std = -5.0 + 0.5 * (2.0 - -5.0) * (log_std + 1.0)  # in [-5, 2], as in DrQ
        return mu, log_std

    def sample(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self(obs)
        std = log_std.exp()
        eps = torch.randn_like(mu)
        pre = mu + std * eps
        a = torch.tanh(pre)
        logp = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2.0 * (math.log(2.0) - pre - F.softplus(-2.0 * pre))).sum(-1)  # tanh Jacobian
        return a, logp


class Critic(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.q1 = _mlp(obs_dim + action_dim, 1, hidden)
        self.q2 = _mlp(obs_dim + action_dim, 1, hidden)

    def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([obs, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


class SAC:
    """SAC agent; see the module doc."""

    def __init__(
        self, *, obs_dim: int, action_dim: int, config: SACConfig = SACConfig(), action_repeat: int = 2,
        device: str = "cpu", seed: int = 0,
    ) -> None:
        self.config, self.device = config, torch.device(device)
        self.seed_steps = config.seed_frames // action_repeat  # frames = agent steps x action repeat
        self.actor_steps = self.seed_steps + config.actor_delay_frames // action_repeat  # the actor's first update
        self.action_dim = action_dim
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        h = config.hidden_dim
        self.encoder: nn.Module = nn.Identity()
        self.actor = Actor(obs_dim, action_dim, h).to(self.device)
        self.critic = Critic(obs_dim, action_dim, h).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.init_temperature), device=self.device, requires_grad=True)
        self.target_entropy = config.target_entropy_per_dim * float(action_dim)
        # fused Adam: one kernel per step instead of several per parameter (measurable at these small sizes)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.lr, fused=True)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        """Action in [-1, 1]^k: uniform during seed frames, the mean in eval mode, a sample otherwise."""
        if not eval_mode and step < self.seed_steps:
            return self.rng.uniform(-1.0, 1.0, size=self.action_dim).astype(np.float32)
        o = torch.as_tensor(obs, device=self.device, dtype=torch.float32)[None]
        if eval_mode:
            a = torch.tanh(self.actor(o)[0])
        else:
            a = self.actor.sample(o)[0]
        return a[0].cpu().numpy()

    #: the loss methods ``--compile`` compiles ([`otil.agents.compiled`][otil.agents.compiled])
    COMPILED = ("_critic_loss", "_actor_loss")

    def _critic_loss(self, obs: Tensor, action: Tensor, next_obs: Tensor, reward: Tensor, discount: Tensor,
                     alpha: Tensor) -> tuple[Tensor, Tensor]:
        """mse(Q_1, y) + mse(Q_2, y), y = r + discount (min_i Q'_i(s', a') - alpha log pi(a'|s')); and mean Q_1."""
        with torch.no_grad():
            na, nlogp = self.actor.sample(next_obs)
            tq1, tq2 = self.critic_target(next_obs, na)
            target = reward + discount * (torch.min(tq1, tq2) - alpha * nlogp)
        q1, q2 = self.critic(obs, action)
        return F.mse_loss(q1, target) + F.mse_loss(q2, target), q1.mean().detach()

    def _actor_loss(self, obs: Tensor, alpha: Tensor) -> tuple[Tensor, Tensor]:
        """mean(alpha log pi(a|s) - min_i Q_i(s, a)), a ~ pi(.|s); and log pi (for the temperature's loss)."""
        a, logp = self.actor.sample(obs)
        aq1, aq2 = self.critic(obs, a)
        return (alpha * logp - torch.min(aq1, aq2)).mean(), logp.detach()

    def update(self, replay: ReplayBuffer, step: int) -> dict[str, float]:
        """``updates_per_step`` gradient steps of critic, actor and temperature, every ``update_every`` steps
        (the critic's alone before ``actor_delay_frames`` have passed after the seed frames); the last one's
        metrics."""
        c = self.config
        if step % c.update_every or len(replay) < c.batch_size or step < self.seed_steps:
            return {}
        for _ in range(c.updates_per_step):
            metrics = self._update_once(replay, step)
        return metrics

    def _update_once(self, replay: ReplayBuffer, step: int) -> dict[str, float]:
        c = self.config
        b = replay.sample(c.batch_size, self.rng, self.device)
        obs = b.obs.float()
        alpha = self.log_alpha.exp().detach()
        critic_loss, q = self._critic_loss(obs, b.action.float(), b.next_obs.float(), b.reward, b.discount, alpha)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        if step < self.actor_steps:
            self._update_target()
            return {"critic_loss": float(critic_loss.detach()), "q": float(q)}

        self.critic.requires_grad_(False)  # the actor step needs no critic weight gradients
        actor_loss, logp = self._actor_loss(obs, alpha)
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        self.critic.requires_grad_(True)

        alpha_loss = (self.log_alpha.exp() * (-logp - self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()

        self._update_target()
        return {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach()), "alpha": float(alpha),
                "q": float(q), "entropy": float(-logp.mean().detach())}

    @torch.no_grad()
    def _update_target(self) -> None:
        """Polyak averaging of the target critic: theta' <- theta' + tau (theta - theta')."""
        torch._foreach_lerp_(self._target_params, self._critic_params, self.config.tau)

    #: the modules acting needs: what a policy-only ``agent.pt`` keeps ([`otil.train.policy`][otil.train.policy])
    POLICY = ("actor",)

    def state_dict(self) -> dict[str, Any]:
        return {
            "config": asdict(self.config), "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(), "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        self.rng.bit_generator.state = state["rng"]
