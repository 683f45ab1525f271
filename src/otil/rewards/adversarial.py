"""DAC's adversarial reward (Kostrikov et al. 2019), from observations only.

A discriminator D(o) = sigmoid(f(o)) is trained to tell expert observations
(label 1) from the agent's (label 0) with the binary cross-entropy and a
gradient penalty (Gulrajani et al. 2017) on points between the two,

    L = -E_e[log D(o)] - E_a[log(1 - D(o))] + lambda E_x[(||grad_x f(x)|| - 1)^2],

lambda = 10 (Table 2). The reward is DAC's unbiased form
r(o) = log D(o) - log(1 - D(o)) = f(o), the logit.

It follows the paper's Algorithm 1 like every other rewarder: an episode's
rewards are computed at its end, and the discriminator takes one step each
time the agent updates ("update ... rewarder-specific networks using D"), on
a replay batch of agent observations and as many expert observations. States
use a ReLU MLP, pixels DrQ-v2's conv encoder with a linear head.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from otil.nn import MLP, ConvEncoder
from otil.rewards.errors import RewarderInputError
from otil.rewards.inputs import check_traj, demo_arrays


class DACRewarder:
    """Discriminator reward of DAC; ``rewarder(next_obs) -> (T,)`` like [`otil.rewards.Rewarder`][otil.rewards.Rewarder]."""

    def __init__(
        self,
        *,
        demos: Any,
        grad_penalty: float = 10.0,
        lr: float = 1e-4,
        batch_size: int = 256,
        update_every: int = 2,
        hidden: int = 256,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        if not grad_penalty >= 0:
            raise RewarderInputError(f"grad_penalty must be >= 0, got {grad_penalty!r}")
        for name, value in (("batch_size", batch_size), ("update_every", update_every), ("hidden", hidden)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RewarderInputError(f"dac {name} must be an integer >= 1, got {value!r}")
        if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not 0 < lr <= 1:
            raise RewarderInputError(f"dac lr must be a number in (0, 1], got {lr!r}")
        if grad_penalty > 1e6:
            raise RewarderInputError(f"dac grad_penalty must be in [0, 1e6], got {grad_penalty!r}")
        arrays = demo_arrays(demos)
        self.obs_shape = tuple(arrays[0].shape[1:])
        self.device = torch.device(device)
        self.grad_penalty, self.batch_size, self.update_every = float(grad_penalty), batch_size, update_every
        self.config = {"method": "dac", "grad_penalty": self.grad_penalty, "lr": lr, "batch_size": batch_size,
                       "update_every": update_every, "hidden": hidden}
        # the expert side: every observation but the first (rewards score o_1 .. o_T)
        expert = np.concatenate([a[1:] if len(a) > 1 else a for a in arrays])
        self.expert = torch.as_tensor(expert, device=self.device)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            if len(self.obs_shape) == 3:
                enc = ConvEncoder(obs_shape=self.obs_shape)  # type: ignore[arg-type]
                self.net: nn.Module = nn.Sequential(enc, nn.Linear(enc.repr_dim, 1))
            else:
                self.net = MLP(in_dim=int(np.prod(self.obs_shape)), out_dim=1, hidden=hidden)
        self.net.to(self.device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.rng = np.random.default_rng(seed)
        self.updates = 0
        self.last_info: dict[str, Any] = {}

    def _logits(self, x: Tensor) -> Tensor:
        return self.net(x.float() if x.dtype != torch.uint8 else x).reshape(-1)

    @torch.no_grad()
    def __call__(self, agent_obs: Any) -> np.ndarray:
        """r(o_k) = log D(o_k) - log(1 - D(o_k)) for each observation given."""
        arr = agent_obs.detach().cpu().numpy() if isinstance(agent_obs, Tensor) else np.asarray(agent_obs)
        check_traj(arr, "agent trajectory")
        if tuple(arr.shape[1:]) != self.obs_shape:
            raise RewarderInputError(f"agent observations have per-step shape {tuple(arr.shape[1:])}, demos {self.obs_shape}")
        x = torch.as_tensor(arr, device=self.device)
        r = torch.cat([self._logits(x[i : i + 1024]) for i in range(0, len(x), 1024)])
        if not torch.isfinite(r).all():  # pragma: no cover - a diverged discriminator, never an input
            raise FloatingPointError("DAC discriminator produced non-finite rewards; lower its learning rate")
        self.last_info = {"mean_logit": float(r.mean())}
        return r.cpu().numpy().astype(np.float32)

    def update_step(self, replay: Any, step: int) -> dict[str, float]:
        """One discriminator step on a replay batch (agent) and an expert batch, every ``update_every`` steps."""
        if step % self.update_every or len(replay) < self.batch_size:
            return {}
        agent = replay.sample(self.batch_size, self.rng, self.device).next_obs
        expert = self.expert[torch.as_tensor(self.rng.integers(0, len(self.expert), self.batch_size), device=self.device)]
        return self.train_on(expert=expert, agent=agent)

    def train_on(self, *, expert: Tensor, agent: Tensor) -> dict[str, float]:
        """One step of L (the module doc) on the given batches."""
        le, la = self._logits(expert), self._logits(agent)
        bce = F.binary_cross_entropy_with_logits(le, torch.ones_like(le)) + \
            F.binary_cross_entropy_with_logits(la, torch.zeros_like(la))
        u = torch.rand((len(expert),) + (1,) * (expert.dim() - 1), device=self.device)
        mix = (u * expert.float() + (1 - u) * agent.float()).requires_grad_(True)
        (grad,) = torch.autograd.grad(self.net(mix).sum(), mix, create_graph=True)
        gp = (grad.flatten(1).norm(dim=1) - 1.0).pow(2).mean()
        loss = bce + self.grad_penalty * gp
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.updates += 1
        return {"dac_loss": float(bce.detach()), "dac_grad_penalty": float(gp.detach()),
                "dac_expert_acc": float((le > 0).float().mean()), "dac_agent_acc": float((la < 0).float().mean())}

    def state_dict(self) -> dict[str, Any]:
        return {"config": self.config, "net": self.net.state_dict(), "opt": self.opt.state_dict(),
                "updates": self.updates, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["config"] != self.config:
            raise RewarderInputError("DAC state was saved with another configuration")
        self.net.load_state_dict(state["net"])
        self.opt.load_state_dict(state["opt"])
        self.updates = int(state["updates"])
        self.rng.bit_generator.state = state["rng"]
