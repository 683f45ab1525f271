"""DQN (Mnih et al. 2015) for Atari, with n-step returns.

Nature CNN on (4, 84, 84) uint8 stacks (scaled to [0, 1]) -> Q(s, .); the
target network is Polyak-averaged (Table 2's soft-update rate 0.01); Huber
loss on the n-step target r + discount * max_a Q'(s', a) (the replay does the
n-step sums, 3 by default); epsilon-greedy exploration decaying linearly.
``agent.encoder`` is the convolutional part (for OTIL's target encoder).
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from otil.agents.checks import check_config


@dataclass(frozen=True)
class DQNConfig:
    """Hyper-parameters (defaults: the paper's Table 2 for Atari)."""

    def __post_init__(self) -> None:
        check_config(self)  # bad values stop here, naming the valid range

    lr: float = 6.25e-5
    """Adam learning rate"""
    batch_size: int = 64
    """mini-batch size"""
    hidden_dim: int = 512
    """width of the fully connected layer"""
    discount: float = 0.99
    """gamma"""
    tau: float = 0.01
    """target soft-update rate"""
    update_every: int = 4
    """one update every this many agent steps"""
    seed_frames: int = 800_000
    """uniformly random actions for the first frames (Table 2)"""
    eps_start: float = 1.0
    """initial epsilon"""
    eps_end: float = 0.01
    """final epsilon"""
    eps_frames: int = 1_000_000
    """frames over which epsilon decays linearly"""
    eval_eps: float = 0.001
    """epsilon of the evaluation policy"""
    nstep: int = 3
    """n of the n-step returns the replay forms (Table 2: 3 for Atari)"""


class NatureEncoder(nn.Module):
    def __init__(self, in_channels: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(in_channels, 32, 8, stride=4), nn.ReLU(), nn.Conv2d(32, 64, 4, stride=2),
                                 nn.ReLU(), nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            self.repr_dim = int(self.net(torch.zeros(1, in_channels, 84, 84)).shape[-1])

    def forward(self, obs: Tensor) -> Tensor:
        return self.net(obs.float() / 255.0)


class QNet(nn.Module):
    def __init__(self, in_channels: int, num_actions: int, hidden: int) -> None:
        super().__init__()
        self.encoder = NatureEncoder(in_channels)
        self.head = nn.Sequential(nn.Linear(self.encoder.repr_dim, hidden), nn.ReLU(), nn.Linear(hidden, num_actions))

    def forward(self, obs: Tensor) -> Tensor:
        return self.head(self.encoder(obs))


class DQN:
    """DQN agent: ``act(obs, step, eval_mode)``, ``update(replay, step)``, ``encoder``."""

    def __init__(self, *, obs_shape: tuple[int, int, int], num_actions: int, config: DQNConfig = DQNConfig(),
                 action_repeat: int = 4, device: str = "cpu", seed: int = 0) -> None:
        self.config, self.device, self.num_actions = config, torch.device(device), num_actions
        self.action_repeat = action_repeat
        self.seed_steps = config.seed_frames // action_repeat
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.q = QNet(obs_shape[0], num_actions, config.hidden_dim).to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.encoder = self.q.encoder
        self.opt = torch.optim.Adam(self.q.parameters(), lr=config.lr, eps=1.5e-4)

    def epsilon(self, step: int) -> float:
        c = self.config
        frac = min(max(step * self.action_repeat - c.seed_frames, 0) / c.eps_frames, 1.0)
        return c.eps_start + frac * (c.eps_end - c.eps_start)

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        eps = self.config.eval_eps if eval_mode else (1.0 if step < self.seed_steps else self.epsilon(step))
        if self.rng.random() < eps:
            return np.array(self.rng.integers(self.num_actions), dtype=np.int64)
        q = self.q(torch.as_tensor(np.asarray(obs), device=self.device)[None])
        return np.array(int(q.argmax(-1)), dtype=np.int64)

    def update(self, replay: Any, step: int) -> dict[str, float]:
        c = self.config
        if step % c.update_every or len(replay) < c.batch_size or step < self.seed_steps:
            return {}
        b = replay.sample(c.batch_size, self.rng, self.device)
        with torch.no_grad():
            target = b.reward + b.discount * self.q_target(b.next_obs).max(-1).values
        q = self.q(b.obs).gather(1, b.action.long().view(-1, 1)).squeeze(1)
        loss = F.smooth_l1_loss(q, target)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.q.parameters(), 10.0)
        self.opt.step()
        with torch.no_grad():
            for p, tp in zip(self.q.parameters(), self.q_target.parameters()):
                tp.lerp_(p, c.tau)
        return {"q_loss": float(loss.detach()), "q": float(q.mean().detach()), "epsilon": self.epsilon(step)}

    #: the modules acting needs: what a policy-only ``agent.pt`` keeps ([`otil.train.policy`][otil.train.policy])
    POLICY = ("q",)

    def state_dict(self) -> dict[str, Any]:
        return {"config": asdict(self.config), "q": self.q.state_dict(), "q_target": self.q_target.state_dict(),
                "opt": self.opt.state_dict(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        self.opt.load_state_dict(state["opt"])
        self.rng.bit_generator.state = state["rng"]
