"""K independent SAC agents (one per seed) trained as one batched computation (issue 24).

Small-network RL on CPU and GPU is bound by per-call overhead, not arithmetic: K seeds' updates as
one set of batched matrix products cost far less than K separate ones. Every layer holds K weight
matrices, ``W: (K, in, out)``, and applies them with one ``baddbmm`` to inputs ``(K, B, in)``; the
losses of the K seeds are summed, so each seed's gradient is that of its own loss (the seeds share no
parameter), and one Adam over the stacked tensors is K Adams, Adam being elementwise. Each seed keeps its
own numpy generator (seed-phase actions, replay indices) and its own replay buffer, as a separate run.

Written by hand rather than with ``torch.func.vmap`` over ``functional_call``: with explicit batched
products the forward and backward are a handful of kernels per layer, and a seed's slice converts to
and from a plain [`otil.agents.sac.SAC`][otil.agents.sac.SAC] (``nn.Linear`` weights are ``(out, in)``) with no
functorch state, so each seed checkpoints, evaluates and resumes as a separate run.

The maths per seed is [`otil.agents.sac.SAC`][otil.agents.sac.SAC]'s (clipped double-Q target, tanh-Gaussian actor,
temperature tuned to entropy -|A|, Polyak targets); only the noise is drawn as one tensor for all seeds,
so runs are identical in distribution to separate ones, not bitwise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from otil.agents.sac import SAC, SACConfig
from otil.agents.stacked import (MATMUL_DTYPES, StackedAgents, StackedMLP, StackedTrunk, sequential_params,
                                 stacked_params)
from otil.data.replay import ReplayBuffer

__all__ = ["MATMUL_DTYPES", "BatchedDDPG", "BatchedSAC", "StackedMLP", "StackedTrunk"]


class BatchedSAC(StackedAgents):
    """K SAC agents, one per seed in ``seeds``; see the module doc.

    Built from K `SAC` agents made exactly as separate runs make them (same seeds, so the same
    initial weights); `agent` returns seed k as a plain SAC (for checkpoints, ``otil eval``,
    demos) and `load_agents` takes K of them back (resume).
    """

    def __init__(self, *, obs_dim: int, action_dim: int, seeds: list[int], config: SACConfig = SACConfig(),
                 action_repeat: int = 2, device: str = "cpu", matmul_dtype: str = "float32") -> None:
        if not seeds:
            raise ValueError("BatchedSAC needs at least one seed")
        self.config, self.device, self.seeds = config, torch.device(device), list(seeds)
        self.k, self.action_dim = len(seeds), action_dim
        self.seed_steps = config.seed_frames // action_repeat
        self.actor_steps = self.seed_steps + config.actor_delay_frames // action_repeat  # the actor's first update
        self.agents = [SAC(obs_dim=obs_dim, action_dim=action_dim, config=config, action_repeat=action_repeat,
                           device=device, seed=s) for s in seeds]
        h, k = config.hidden_dim, self.k
        def mlp(dims: list[int]) -> StackedMLP:
            return StackedMLP(k, dims, matmul_dtype=matmul_dtype).to(self.device)

        self.actor = mlp([obs_dim, h, h, 2 * action_dim])
        self.q1, self.q2, self.q1_target, self.q2_target = (mlp([obs_dim + action_dim, h, h, 1]) for _ in range(4))
        for m in (self.q1_target, self.q2_target):
            m.requires_grad_(False)
        self.log_alpha = torch.zeros(k, device=self.device, requires_grad=True)
        self.target_entropy = config.target_entropy_per_dim * float(action_dim)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr, fused=True)
        self.critic_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=config.lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.lr, fused=True)
        self.load_agents(self.agents)

    # -- the K seeds as plain SAC agents -------------------------------------------------------------------

    def _pairs(self, a: SAC) -> list[tuple[StackedMLP, nn.Sequential]]:
        return [(self.actor, a.actor.net), (self.q1, a.critic.q1), (self.q2, a.critic.q2),
                (self.q1_target, a.critic_target.q1), (self.q2_target, a.critic_target.q2)]

    def _opts(self, a: SAC) -> list[tuple[torch.optim.Optimizer, list[Tensor], torch.optim.Optimizer, list[Tensor]]]:
        """(stacked optimiser, stacked params, the seed's optimiser, its params), params in matching order."""
        return [(self.actor_opt, stacked_params(self.actor), a.actor_opt, sequential_params(a.actor.net)),
                (self.critic_opt, stacked_params(self.q1) + stacked_params(self.q2), a.critic_opt,
                 sequential_params(a.critic.q1) + sequential_params(a.critic.q2)),
                (self.alpha_opt, [self.log_alpha], a.alpha_opt, [a.log_alpha])]

    def _load_extra(self, agents: list[SAC]) -> None:
        self.log_alpha.copy_(torch.stack([a.log_alpha.detach() for a in agents]))

    def _store_extra(self, k: int, a: SAC) -> None:
        a.log_alpha.copy_(self.log_alpha[k])

    # -- acting and learning --------------------------------------------------------------------------------

    def _policy(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self.actor(obs).chunk(2, dim=-1)
        log_std = -5.0 + 0.5 * (2.0 - -5.0) * (torch.tanh(log_std) + 1.0)  # in [-5, 2], as SAC's Actor
        return mu, log_std

    def _sample(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = self._policy(obs)
        eps = torch.randn_like(mu)
        pre = mu + log_std.exp() * eps
        logp = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2.0 * (math.log(2.0) - pre - F.softplus(-2.0 * pre))).sum(-1)  # tanh Jacobian
        return torch.tanh(pre), logp

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        """Actions ``(K, |A|)`` for observations ``(K, obs_dim)``: uniform in the seed phase (each seed's own
        generator), the mean in eval mode, a sample otherwise."""
        if not eval_mode and step < self.seed_steps:
            return self._seed_actions()
        o = torch.as_tensor(np.asarray(obs), device=self.device, dtype=torch.float32)[:, None]
        a = torch.tanh(self._policy(o)[0]) if eval_mode else self._sample(o)[0]
        return a[:, 0].cpu().numpy()

    def _critics(self, obs: Tensor, action: Tensor, target: bool = False) -> tuple[Tensor, Tensor]:
        x = torch.cat([obs, action], dim=-1)
        q1, q2 = (self.q1_target, self.q2_target) if target else (self.q1, self.q2)
        return q1(x).squeeze(-1), q2(x).squeeze(-1)

    #: the loss methods ``--compile`` compiles ([`otil.agents.compiled`][otil.agents.compiled])
    COMPILED = ("_critic_loss", "_actor_loss")

    def _critic_loss(self, obs: Tensor, action: Tensor, next_obs: Tensor, reward: Tensor, discount: Tensor,
                     alpha: Tensor) -> tuple[Tensor, Tensor]:
        """Per seed ``(K,)``: mse(Q_1, y) + mse(Q_2, y) over its batch, y as `SAC._critic_loss`; and mean Q_1."""
        with torch.no_grad():
            na, nlogp = self._sample(next_obs)
            tq1, tq2 = self._critics(next_obs, na, target=True)
            target = reward + discount * (torch.min(tq1, tq2) - alpha * nlogp)
        q1, q2 = self._critics(obs, action)
        return ((q1 - target).pow(2) + (q2 - target).pow(2)).mean(-1), q1.detach().mean(-1)

    def _actor_loss(self, obs: Tensor, alpha: Tensor) -> tuple[Tensor, Tensor]:
        """Per seed ``(K,)``: mean(alpha log pi(a|s) - min_i Q_i(s, a)); and log pi ``(K, B)``, detached."""
        a, logp = self._sample(obs)
        aq1, aq2 = self._critics(obs, a)
        return (alpha * logp - torch.min(aq1, aq2)).mean(-1), logp.detach()

    def update(self, replays: list[ReplayBuffer], step: int) -> list[dict[str, float]]:
        """``updates_per_step`` gradient steps of every seed (each on batches of its own replay); per-seed
        metrics of the last."""
        batch = self._batch(replays, step)
        if batch is None:
            return [{} for _ in range(self.k)]
        for i in range(self.config.updates_per_step):
            metrics = self._update_once(batch if i == 0 else self._batch(replays, step), step)
        return metrics

    def _update_once(self, batch: tuple[Tensor, ...], step: int) -> list[dict[str, float]]:
        obs, action, next_obs, reward, discount = batch
        alpha = self.log_alpha.exp().detach()[:, None]  # (K, 1)
        per_seed_critic, q = self._critic_loss(obs, action, next_obs, reward, discount, alpha)
        self.critic_opt.zero_grad(set_to_none=True)
        per_seed_critic.sum().backward()  # summed over seeds: each seed's gradient is its own loss's
        self.critic_opt.step()
        if step < self.actor_steps:  # the critic's update alone (actor_delay_frames)
            self._update_targets()
            stats = torch.stack([per_seed_critic.detach(), q]).cpu().tolist()
            return [{"critic_loss": stats[0][k], "q": stats[1][k]} for k in range(self.k)]

        for m in (self.q1, self.q2):
            m.requires_grad_(False)
        per_seed_actor, logp = self._actor_loss(obs, alpha)
        self.actor_opt.zero_grad(set_to_none=True)
        per_seed_actor.sum().backward()
        self.actor_opt.step()
        for m in (self.q1, self.q2):
            m.requires_grad_(True)

        per_seed_alpha = (self.log_alpha.exp()[:, None] * (-logp - self.target_entropy)).mean(-1)
        self.alpha_opt.zero_grad(set_to_none=True)
        per_seed_alpha.sum().backward()
        self.alpha_opt.step()

        self._update_targets()
        stats = torch.stack([per_seed_critic.detach(), per_seed_actor.detach(), alpha[:, 0], q,
                             -logp.mean(-1)]).cpu().tolist()
        names = ("critic_loss", "actor_loss", "alpha", "q", "entropy")
        return [{n: stats[i][k] for i, n in enumerate(names)} for k in range(self.k)]

    @torch.no_grad()
    def _update_targets(self) -> None:
        """Polyak averaging of every seed's target critics (tau)."""
        torch._foreach_lerp_(list(self.q1_target.parameters()) + list(self.q2_target.parameters()),
                             list(self.q1.parameters()) + list(self.q2.parameters()), self.config.tau)



class BatchedDDPG(StackedAgents):
    """K state-based DDPG agents (DrQ-v2's, `otil.agents.drqv2.DrQv2` on flat states), one per seed.

    The maths per seed is DrQ-v2's on states: trunk ``Linear -> LayerNorm -> tanh`` before the actor's
    and the critic's heads, clipped double Q with target policy smoothing (noise clipped at
    ``stddev_clip``), exploration std linear(1, 0.1) over ``std_schedule_steps`` agent steps, Polyak
    targets. As `BatchedSAC`, the losses of the K seeds are summed and one Adam steps the
    stacked tensors; a seed converts to and from a plain `DrQv2` (its checkpoint format).
    """

    def __init__(self, *, obs_dim: int, action_dim: int, seeds: list[int], config: Any, action_repeat: int = 2,
                 device: str = "cpu", matmul_dtype: str = "float32") -> None:
        from otil.agents.drqv2 import DrQv2

        if not seeds:
            raise ValueError("BatchedDDPG needs at least one seed")
        self.config, self.device, self.seeds = config, torch.device(device), list(seeds)
        self.k, self.action_dim = len(seeds), action_dim
        self.seed_steps = config.seed_frames // action_repeat
        self.actor_steps = self.seed_steps + config.actor_delay_frames // action_repeat  # the actor's first update
        self.agents = [DrQv2(obs_shape=(obs_dim,), action_dim=action_dim, config=config, action_repeat=action_repeat,
                             device=device, seed=s) for s in seeds]
        f, h, k = config.feature_dim, config.hidden_dim, self.k

        def trunk() -> StackedTrunk:
            return StackedTrunk(k, obs_dim, f, matmul_dtype=matmul_dtype).to(self.device)

        def mlp(dims: list[int]) -> StackedMLP:
            return StackedMLP(k, dims, matmul_dtype=matmul_dtype).to(self.device)

        self.actor_trunk, self.actor_head = trunk(), mlp([f, h, h, action_dim])
        self.critic_trunk, self.q1, self.q2 = trunk(), mlp([f + action_dim, h, h, 1]), mlp([f + action_dim, h, h, 1])
        self.target_trunk, self.q1_target, self.q2_target = trunk(), mlp([f + action_dim, h, h, 1]), mlp(
            [f + action_dim, h, h, 1])
        for m in (self.target_trunk, self.q1_target, self.q2_target):
            m.requires_grad_(False)
        self.actor_opt = torch.optim.Adam([*self.actor_trunk.parameters(), *self.actor_head.parameters()],
                                          lr=config.lr, fused=True)
        self.critic_opt = torch.optim.Adam([*self.critic_trunk.parameters(), *self.q1.parameters(),
                                            *self.q2.parameters()], lr=config.lr, fused=True)
        self.load_agents(self.agents)

    def _critic_modules(self) -> tuple[StackedTrunk, StackedMLP, StackedMLP]:
        return self.critic_trunk, self.q1, self.q2

    def _pairs(self, a: Any) -> list[tuple[nn.Module, nn.Module]]:
        return [(self.actor_trunk, a.actor.trunk), (self.actor_head, a.actor.policy),
                (self.critic_trunk, a.critic.trunk), (self.q1, a.critic.q1), (self.q2, a.critic.q2),
                (self.target_trunk, a.critic_target.trunk), (self.q1_target, a.critic_target.q1),
                (self.q2_target, a.critic_target.q2)]

    def _opts(self, a: Any) -> list[tuple[torch.optim.Optimizer, list[Tensor], torch.optim.Optimizer, list[Tensor]]]:
        actor = stacked_params(self.actor_trunk) + stacked_params(self.actor_head)
        critic = stacked_params(self.critic_trunk) + stacked_params(self.q1) + stacked_params(self.q2)
        return [(self.actor_opt, actor, a.actor_opt, list(a.actor.parameters())),
                (self.critic_opt, critic, a.critic_opt, list(a.critic.parameters()))]

    def std(self, step: int) -> float:
        frac = min(step / self.config.std_schedule_steps, 1.0)  # agent steps, as DrQv2.std
        return 1.0 + frac * (0.1 - 1.0)

    def _critics(self, obs: Tensor, action: Tensor, target: bool = False) -> tuple[Tensor, Tensor]:
        trunk, q1, q2 = (self.target_trunk, self.q1_target, self.q2_target) if target else self._critic_modules()
        x = torch.cat([trunk(obs), action], dim=-1)
        return q1(x).squeeze(-1), q2(x).squeeze(-1)

    def _mu(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.actor_head(self.actor_trunk(obs)))

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        """Actions ``(K, |A|)``: uniform in the seed phase (each seed's generator), the mean in eval mode,
        the mean plus the scheduled Gaussian noise otherwise (clamped to [-1, 1])."""
        if not eval_mode and step < self.seed_steps:
            return self._seed_actions()
        o = torch.as_tensor(np.asarray(obs), device=self.device, dtype=torch.float32)[:, None]
        mu = self._mu(o)
        a = mu if eval_mode else (mu + self.std(step) * torch.randn_like(mu)).clamp(-1.0, 1.0)
        return a[:, 0].cpu().numpy()

    #: the loss methods ``--compile`` compiles ([`otil.agents.compiled`][otil.agents.compiled])
    COMPILED = ("_critic_loss", "_actor_loss")

    def _critic_loss(self, obs: Tensor, action: Tensor, next_obs: Tensor, reward: Tensor, discount: Tensor,
                     std: Tensor) -> tuple[Tensor, Tensor]:
        """Per seed ``(K,)``: mse(Q_1, y) + mse(Q_2, y), y as `DrQv2._critic_loss` (target policy smoothing);
        and mean Q_1."""
        c = self.config
        with torch.no_grad():
            mu = self._mu(next_obs)
            noise = (torch.randn_like(mu) * std).clamp(-c.stddev_clip, c.stddev_clip)
            tq1, tq2 = self._critics(next_obs, (mu + noise).clamp(-1.0, 1.0), target=True)
            target = reward + discount * torch.min(tq1, tq2)
        q1, q2 = self._critics(obs, action)
        return ((q1 - target).pow(2) + (q2 - target).pow(2)).mean(-1), q1.detach().mean(-1)

    def _actor_loss(self, obs: Tensor, std: Tensor) -> Tensor:
        """Per seed ``(K,)``: -mean min_i Q_i(s, clip(mu(s) + clip(eps, c))), eps ~ N(0, std^2)."""
        c = self.config
        mu = self._mu(obs)
        a = (mu + (torch.randn_like(mu) * std).clamp(-c.stddev_clip, c.stddev_clip)).clamp(-1.0, 1.0)
        aq1, aq2 = self._critics(obs, a)
        return -torch.min(aq1, aq2).mean(-1)

    def update(self, replays: list[Any], step: int) -> list[dict[str, float]]:
        """One gradient step of every seed (each on a batch of its own replay); per-seed metrics."""
        c = self.config
        batch = self._batch(replays, step)
        if batch is None:
            return [{} for _ in range(self.k)]
        obs, action, next_obs, reward, discount = batch
        std = self.std(step)
        std_t = torch.tensor(std, device=self.device)  # a tensor, so that a compiled loss does not recompile per value
        per_seed_critic, q = self._critic_loss(obs, action, next_obs, reward, discount, std_t)
        self.critic_opt.zero_grad(set_to_none=True)
        per_seed_critic.sum().backward()
        self.critic_opt.step()

        critic = self._critic_modules()
        losses = [per_seed_critic.detach(), q]
        if step >= self.actor_steps:  # before: the critic's update alone (actor_delay_frames)
            for m in critic:
                m.requires_grad_(False)
            per_seed_actor = self._actor_loss(obs, std_t)
            self.actor_opt.zero_grad(set_to_none=True)
            per_seed_actor.sum().backward()
            self.actor_opt.step()
            for m in critic:
                m.requires_grad_(True)
            losses.append(per_seed_actor.detach())
        with torch.no_grad():
            live = [p for m in critic for p in m.parameters()]
            targets = [p for m in (self.target_trunk, self.q1_target, self.q2_target) for p in m.parameters()]
            torch._foreach_lerp_(targets, live, c.tau)
        stats = torch.stack(losses).cpu().tolist()
        names = ("critic_loss", "q", "actor_loss")[:len(losses)]
        return [{**{n: stats[i][k] for i, n in enumerate(names)}, "std": std} for k in range(self.k)]
