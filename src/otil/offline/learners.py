"""Offline learners on TorchRL's losses: IQL (Kostrikov, Nair, Levine, ICLR 2022) and TD3+BC (Fujimoto, Gu,
NeurIPS 2021), the learners OTR and its successors train on relabelled datasets.

The losses are TorchRL's (`torchrl.objectives.IQLLoss`, `TD3BCLoss`): a kept library's, tested against a
transcription of the papers' definitions (tests/offline/test_learners.py). otil builds the networks, the
optimisers, the update schedule and the checkpoints around them, with the settings of each paper's code for
MuJoCo locomotion.

**IQL** (two Q networks, a value network V, a Gaussian actor):

- value: the expectile regression L_V = E[ |tau - 1(u < 0)| u^2 ], u = min_i Q'_i(s, a) - V(s), tau = 0.7;
- critics: L_Q = E[ (r + gamma (1 - d) V(s') - Q_i(s, a))^2 ] for each i;
- actor: advantage-weighted regression L_pi = -E[ exp(beta (min_i Q'_i(s, a) - V(s))) log pi(a | s) ], the
  weight clipped at 100, beta = 3 (TorchRL's ``temperature``);
- Q' is a Polyak average of Q (rate 0.005). The actor is IQL's: a tanh-squashed mean and a state-independent
  log standard deviation (clipped to [-5, 2]), an unsquashed Normal, so the log-likelihood of a dataset action
  at the bound is finite; its learning rate decays on a cosine over the run, as in IQL's code. Evaluation acts
  with the mean.

**TD3+BC**: TD3's critics with target-policy smoothing (noise 0.2, clipped at 0.5), and an actor updated every
second step to maximise lambda Q(s, pi(s)) - (pi(s) - a)^2 with lambda = alpha / mean |Q|, alpha = 2.5; the
observations are standardised with the dataset's mean and standard deviation (`OfflineData`).

TorchRL's vmap over the two critics is turned off (``deactivate_vmap``): on CPU the loop over two networks
measured faster (forward 62 ms against 103 ms per batch of 256 on a loaded 2-core VM, `benchmarks/offline.py`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

#: the learners by name (``otil offline --algo``)
ALGOS = ("iql", "td3bc")


@dataclass(frozen=True)
class _Shared:
    """The settings both learners have, and their checks."""

    hidden_dim: int = 256
    """width of the two hidden layers of every network"""
    lr: float = 3e-4
    """Adam learning rate"""
    batch_size: int = 256
    discount: float = 0.99
    tau: float = 0.005
    """Polyak rate of the target networks"""

    POSITIVE = ("hidden_dim", "lr", "batch_size", "tau")

    def __post_init__(self) -> None:
        for name in self.POSITIVE:
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{type(self).__name__}.{name} must be a positive number, got {v!r}")
        if not 0 < self.discount < 1:
            raise ValueError(f"{type(self).__name__}.discount must lie in (0, 1), got {self.discount}")
        if getattr(self, "reward_scale") not in ("returns", "none"):
            raise ValueError(f"reward_scale must be 'returns' or 'none', got {getattr(self, 'reward_scale')!r}")


@dataclass(frozen=True)
class IQLConfig(_Shared):
    """IQL's settings for MuJoCo locomotion (its code's ``configs/mujoco_config.py``; OTR trains with them); the
    actor's learning rate decays to 0 on a cosine over the run."""

    expectile: float = 0.7
    """tau of the value's expectile regression (0.5: the mean; towards 1: the max)"""
    temperature: float = 3.0
    """beta, the inverse temperature of the advantage weights"""
    reward_scale: str = "returns"
    """``returns``: rewards times 1000 / (max - min episode return) of the dataset, IQL's and OTR's rule for
    locomotion; ``none``: as labelled"""

    POSITIVE = (*_Shared.POSITIVE, "temperature")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.expectile < 1:
            raise ValueError(f"IQL's expectile must lie in (0, 1), got {self.expectile}")


@dataclass(frozen=True)
class TD3BCConfig(_Shared):
    """TD3+BC's settings (its code's defaults)."""

    alpha: float = 2.5
    """lambda = alpha / mean |Q| weighs Q against behaviour cloning"""
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    policy_delay: int = 2
    """one actor (and target) update every this many critic updates"""
    reward_scale: str = "none"
    """as `IQLConfig.reward_scale` (TD3+BC's code leaves rewards as they are)"""

    POSITIVE = (*_Shared.POSITIVE, "alpha", "policy_delay")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.policy_noise < 0 or self.noise_clip < 0:
            raise ValueError("policy_noise and noise_clip must be >= 0")


CONFIGS: dict[str, type] = {"iql": IQLConfig, "td3bc": TD3BCConfig}


def make_config(algo: str, overrides: dict[str, Any] | None = None) -> IQLConfig | TD3BCConfig:
    """The config of ``algo`` with ``overrides`` (``--agent KEY=VALUE``), each name checked."""
    if algo not in CONFIGS:
        raise ValueError(f"unknown offline learner {algo!r}; choose one of {', '.join(ALGOS)}")
    cls = CONFIGS[algo]
    known = {f.name: f.type for f in fields(cls)}
    bad = sorted(set(overrides or {}) - set(known))
    if bad:
        raise ValueError(f"{algo} has no setting {', '.join(bad)}; its settings: {', '.join(known)}")
    return cls(**(overrides or {}))


def _mlp(n_in: int, n_out: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, n_out))


class GaussianActor(nn.Module):
    """IQL's policy: mean tanh(f(s)), standard deviation exp(log_std) with a state-independent log_std."""

    LOG_STD = (-5.0, 2.0)

    def __init__(self, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = _mlp(obs_dim, action_dim, hidden)
        self.log_std = nn.Parameter(torch.zeros(action_dim))

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        loc = torch.tanh(self.net(obs))
        return loc, self.log_std.clamp(*self.LOG_STD).exp().expand_as(loc)


class DeterministicActor(nn.Module):
    """TD3's policy: tanh(f(s))."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = _mlp(obs_dim, action_dim, hidden)

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Q(s, a): an MLP on the concatenation."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = _mlp(obs_dim + action_dim, 1, hidden)

    def forward(self, obs: Tensor, action: Tensor) -> Tensor:
        return self.net(torch.cat([obs, action], -1))


def _import_torchrl() -> Any:
    try:
        import torchrl.objectives as objectives
    except ImportError as exc:
        raise ModuleNotFoundError("otil offline trains with TorchRL's losses: pip install 'otil[offline]' "
                          "(torchrl and tensordict)") from exc
    return objectives


class OfflineLearner:
    """IQL or TD3+BC: ``update(batch) -> metrics``, ``act(obs, step, eval_mode) -> action`` (deterministic),
    ``state_dict`` / ``load_state_dict`` (networks, targets, optimisers, update count; tensors only).

    ``batch`` is a dict of tensors: ``obs`` (B, d), ``action`` (B, k), ``reward`` (B,), ``next_obs`` (B, d),
    ``terminated`` (B,) in {0, 1}; observations already standardised where the learner asks for it.
    ``total_updates`` sets the length of IQL's cosine schedule.
    """

    def __init__(self, *, algo: str, obs_dim: int, action_dim: int, config: IQLConfig | TD3BCConfig,
                 total_updates: int, obs_mean: np.ndarray | None = None, obs_std: np.ndarray | None = None,
                 seed: int = 0, device: str = "cpu") -> None:
        objectives = _import_torchrl()
        from tensordict.nn import TensorDictModule
        from torchrl.modules import IndependentNormal, ProbabilisticActor

        if algo not in ALGOS:
            raise ValueError(f"unknown offline learner {algo!r}; choose one of {', '.join(ALGOS)}")
        self.algo, self.config, self.device = algo, config, torch.device(device)
        self.obs_dim, self.action_dim, self.total_updates = obs_dim, action_dim, max(int(total_updates), 1)
        self.updates = 0
        torch.manual_seed(seed)
        h = config.hidden_dim
        # the observation standardisation (TD3+BC's; IQL: mean 0, std 1), kept with the weights for act()
        self.obs_mean = torch.as_tensor(np.zeros(obs_dim) if obs_mean is None else obs_mean, dtype=torch.float32)
        self.obs_std = torch.as_tensor(np.ones(obs_dim) if obs_std is None else obs_std, dtype=torch.float32)
        q = TensorDictModule(Critic(obs_dim, action_dim, h), in_keys=["observation", "action"],
                             out_keys=["state_action_value"])
        if algo == "iql":
            body = TensorDictModule(GaussianActor(obs_dim, action_dim, h), in_keys=["observation"],
                                    out_keys=["loc", "scale"])
            self.actor = ProbabilisticActor(body, in_keys=["loc", "scale"], distribution_class=IndependentNormal)
            value = TensorDictModule(_mlp(obs_dim, 1, h), in_keys=["observation"], out_keys=["state_value"])
            self.loss = objectives.IQLLoss(self.actor, q, value, num_qvalue_nets=2, loss_function="l2",
                                           temperature=config.temperature, expectile=config.expectile,
                                           deactivate_vmap=True)
            self._policy = body.module
            critic_params = [*self.loss.qvalue_network_params.flatten_keys().values(),
                             *self.loss.value_network_params.flatten_keys().values()]
        else:
            from torchrl.data import Bounded

            self.actor = TensorDictModule(DeterministicActor(obs_dim, action_dim, h), in_keys=["observation"],
                                          out_keys=["action"])
            spec = Bounded(-torch.ones(action_dim), torch.ones(action_dim), (action_dim,))
            self.loss = objectives.TD3BCLoss(self.actor, q, action_spec=spec, num_qvalue_nets=2, loss_function="l2",
                                             policy_noise=config.policy_noise, noise_clip=config.noise_clip,
                                             alpha=config.alpha, deactivate_vmap=True)
            self._policy = self.actor.module
            critic_params = list(self.loss.qvalue_network_params.flatten_keys().values())
        self.loss.make_value_estimator(gamma=config.discount)
        self.opt_actor = torch.optim.Adam(self.loss.actor_network_params.flatten_keys().values(), lr=config.lr)
        self.opt_critic = torch.optim.Adam(critic_params, lr=config.lr)
        self.target = objectives.SoftUpdate(self.loss, tau=config.tau)
        self.loss.to(self.device)

    # -- acting --------------------------------------------------------------------------------------------
    def act(self, obs: np.ndarray, step: int = 0, eval_mode: bool = True) -> np.ndarray:
        """The deterministic action (IQL: the Gaussian's mean) for one observation."""
        x = (torch.as_tensor(np.asarray(obs, np.float32)) - self.obs_mean) / self.obs_std
        with torch.no_grad():
            out = self._policy(x.unsqueeze(0).to(self.device))
        loc = out[0] if isinstance(out, tuple) else out
        return loc.squeeze(0).cpu().numpy().astype(np.float32)

    # -- learning ------------------------------------------------------------------------------------------
    def _tensordict(self, batch: dict[str, Tensor]) -> Any:
        from tensordict import TensorDict

        n = batch["obs"].shape[0]
        term = batch["terminated"].reshape(n, 1).bool()
        return TensorDict({"observation": batch["obs"], "action": batch["action"],
                           ("next", "observation"): batch["next_obs"], ("next", "reward"): batch["reward"].reshape(n, 1),
                           ("next", "done"): term, ("next", "terminated"): term}, [n], device=self.device)

    def update(self, batch: dict[str, Tensor]) -> dict[str, float]:
        """One gradient step (TD3+BC: of the critics, and of the actor and targets every `policy_delay`)."""
        td = self._tensordict(batch)
        self.updates += 1
        if self.algo == "iql":
            out = self.loss(td)
            self.opt_critic.zero_grad(set_to_none=True)
            self.opt_actor.zero_grad(set_to_none=True)
            (out["loss_qvalue"] + out["loss_value"] + out["loss_actor"]).backward()
            self.opt_critic.step()
            for g in self.opt_actor.param_groups:  # IQL's cosine decay of the actor's rate
                g["lr"] = self.config.lr * 0.5 * (1 + math.cos(math.pi * min(self.updates / self.total_updates, 1.0)))
            self.opt_actor.step()
            self.target.step()
            return {k: float(out[k].detach()) for k in ("loss_actor", "loss_qvalue", "loss_value")}
        loss_q, _ = self.loss.qvalue_loss(td)
        self.opt_critic.zero_grad(set_to_none=True)
        loss_q.backward()
        self.opt_critic.step()
        metrics = {"loss_qvalue": float(loss_q.detach())}
        if self.updates % self.config.policy_delay == 0:
            loss_a, meta = self.loss.actor_loss(td)
            self.opt_actor.zero_grad(set_to_none=True)
            loss_a.backward()
            self.opt_actor.step()
            self.target.step()
            metrics.update(loss_actor=float(loss_a.detach()), bc_loss=float(meta.get("bc_loss", torch.nan)))
        return metrics

    # -- checkpoints ---------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"algo": self.algo, "config": asdict(self.config), "loss": dict(self.loss.state_dict()),
                "opt_actor": self.opt_actor.state_dict(), "opt_critic": self.opt_critic.state_dict(),
                "updates": self.updates, "obs_mean": self.obs_mean, "obs_std": self.obs_std}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("algo") != self.algo:
            raise ValueError(f"the saved learner is {state.get('algo')!r}, this run's is {self.algo!r}")
        self.loss.load_state_dict(state["loss"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.updates = int(state["updates"])
        self.obs_mean, self.obs_std = state["obs_mean"].float(), state["obs_std"].float()
