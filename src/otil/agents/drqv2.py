"""DrQ-v2 (Yarats et al. 2021) for DMC from pixels, and its DDPG form for states.

DDPG with: DrQ-v2's conv encoder trained by the critic loss only; random-shift
augmentation (pad 4, random crop at an integer offset: done by the replay at
sampling, `otil.data.pixel_replay` with ``shift=4``, or by `random_shift`);
n-step returns (the replay's ``nstep``, 3); clipped double Q; a deterministic
actor with scheduled exploration noise, std = linear(1.0 -> 0.1 over
``std_schedule_steps`` agent steps), clipped at 0.3 in the target policy
smoothing. The schedule counts agent steps, not frames, as DrQ-v2's does (its
``schedule(stddev_schedule, step)`` is called with the global agent step; a
frame is a step times the action repeat), so "linear(1, 0.1, 500000)" means
the same here as there: 1M frames at action repeat 2.
``agent.encoder`` is the RL encoder that OTIL's target encoder copies (Eq. 10).

With flat observations (``obs_shape=(d,)``) the same agent is the state-based
DDPG that Table 2's "DDPG exploration schedule linear(1, 0.1, 1000000)
(states)" describes: the encoder is the identity, there is no augmentation,
and the rest (trunk, heads, noise schedule, clipped double Q) is unchanged.
``otil train --backbone ddpg`` selects it; SAC stays the state default.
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
from otil.device import PRECISIONS, resolve_precision
from otil.nn import ConvEncoder


@dataclass(frozen=True)
class DrQv2Config:
    """Hyper-parameters (defaults: the paper's Table 2 for DMC pixels)."""

    def __post_init__(self) -> None:
        check_config(self)  # bad values stop here, naming the valid range
        if self.precision not in PRECISIONS:
            raise ValueError(f"DrQv2Config.precision (--agent precision=...) must be one of {', '.join(PRECISIONS)}, "
                             f"got {self.precision!r}")

    lr: float = 1e-4
    """Adam learning rate"""
    batch_size: int = 256
    """mini-batch size"""
    hidden_dim: int = 1024
    """MLP width of actor and critic heads"""
    feature_dim: int = 50
    """trunk output (LayerNorm + tanh) on top of the encoder"""
    encoder_channels: int = 32
    """channels of each of the encoder's 4 conv layers (DrQ-v2: 32; fewer is a CPU-sized choice)"""
    discount: float = 0.99
    """gamma (n-step discounting is done by the replay)"""
    tau: float = 0.01
    """critic target soft-update rate"""
    update_every: int = 2
    """one update every this many agent steps"""
    seed_frames: int = 12000
    """uniformly random actions for the first frames"""
    std_schedule_steps: int = 500_000
    """exploration std goes linearly from 1.0 to 0.1 over these agent steps (DrQ-v2's unit; frames = steps x repeat)"""
    stddev_clip: float = 0.3
    """clip of the target policy smoothing noise"""
    nstep: int = 3
    """n of the n-step returns the replay forms (Table 2: 3 for DMC pixels, as DrQ-v2's code; 1 for DMC
    states, which the DDPG states backbone sets)"""
    actor_delay_frames: int = 0
    """critic-only updates for these frames after the seed frames: the actor waits, so that a warm-started
    critic (``otil train --init-from``) learns the new reward before the policy moves (ORCA's authors: 12000)"""

    actor_pre_tanh_penalty: float = 0.0
    """weight w of a penalty w * mean(u^2) on the actor's pre-tanh output u (mu = tanh(u)), as rlkit's DDPG
    ``policy_pre_activation_weight``: without it Adam can drive |u| to 10-25 within 10k frames, where
    tanh'(u) < 1e-8 and the actor never moves again (measured on cartpole_swingup from pixels at lr 1e-3:
    a constant action, eval return 75 for the rest of the run). 0: DrQ-v2 as published."""

    temporal_contrast_weight: float = 0.0
    """weight of an auxiliary temporal-contrast loss on the conv encoder (ATC: Stooke, Lee, Abbeel and Laskin
    2021, "Decoupling Representation Learning from Reinforcement Learning"): the encoding of a frame stack and
    that of the stack n steps later in the same transition are the positive pair of an InfoNCE loss whose
    negatives are the batch's other transitions (`DrQv2._temporal_contrast`). With it the encoder means
    "where in time" before the critic has learned anything, which the encoder-based rewards
    (``target_encoder``, ``encoder``) read. 0: DrQ-v2 as published (the encoder learns from the critic alone)."""

    precision: str = "auto"
    """the arithmetic of the conv encoder and the trunks' first Linear: ``bfloat16`` (autocast; weights,
    gradients and Adam stay float32) or ``float32``; ``auto``: bfloat16 where it is native
    (`otil.device.bf16_is_native`), else float32. A run records the value it resolved to."""

    @classmethod
    def cpu(cls, **kw: Any) -> "DrQv2Config":
        """A smaller preset for CPU-only work (hidden 256, batch 128), labelled as such in logs."""
        return cls(**{"hidden_dim": 256, "batch_size": 128, **kw})


#: DrQ-v2's random-shift padding in pixels; `otil.data.PixelReplayBuffer` (``shift=``) stores frames padded by it
SHIFT_PAD = 4


def random_shift(x: Tensor, pad: int = SHIFT_PAD, generator: torch.Generator | None = None) -> Tensor:
    """DrQ-v2's augmentation: replicate-pad by ``pad`` and take a random crop of the original size.

    DrQ-v2 does it with one bilinear ``grid_sample`` whose sampling points fall on pixel centres shifted by
    whole pixels, that is an integer crop. Here the crop is one gather: output pixel (i, j) of image n reads
    input pixel (clamp(i + dy_n - pad), clamp(j + dx_n - pad)), the clamp being the replicate padding, with
    (dy_n, dx_n) uniform in {0, ..., 2 pad}^2. It works on uint8 frames and returns the crops in
    channels-last order. Training does not call it: the replay built for DrQ-v2 (``shift=SHIFT_PAD``)
    stores padded frames and samples shifted crops, which is cheaper still (`otil.data.pixel_replay`);
    this is the path for batches from elsewhere.
    """
    n, _, h, w = x.shape
    shift = torch.randint(0, 2 * pad + 1, size=(n, 2), device=x.device, generator=generator)
    rows = (shift[:, :1] - pad + torch.arange(h, device=x.device)).clamp_(0, h - 1)  # (n, h)
    cols = (shift[:, 1:] - pad + torch.arange(w, device=x.device)).clamp_(0, w - 1)  # (n, w)
    n_idx = torch.arange(n, device=x.device)[:, None, None]
    # advanced indices separated by a slice put their dims first: (n, h, w, c), i.e. NCHW in channels-last order
    return x[n_idx, :, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)


class _Trunk(nn.Sequential):
    """Linear -> LayerNorm -> tanh. With ``bf16`` the Linear (repr_dim x feature_dim: 10,000 x 50 at 64 px,
    the largest matrix of the agent) runs under bfloat16 autocast; LayerNorm and everything after stay float32."""

    def __init__(self, repr_dim: int, feature_dim: int, bf16: bool = False) -> None:
        super().__init__(nn.Linear(repr_dim, feature_dim), nn.LayerNorm(feature_dim), nn.Tanh())
        self.bf16 = bf16

    def forward(self, h: Tensor) -> Tensor:
        with torch.autocast(h.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            y = self[0](h)
        return self[2](self[1](y.float()))


class Actor(nn.Module):
    def __init__(self, repr_dim: int, action_dim: int, feature_dim: int, hidden: int, bf16: bool = False) -> None:
        super().__init__()
        self.trunk = _Trunk(repr_dim, feature_dim, bf16)
        self.policy = nn.Sequential(nn.Linear(feature_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                    nn.Linear(hidden, action_dim))

    def pre_tanh(self, h: Tensor) -> Tensor:
        """u, the action mean before its squashing: mu = tanh(u)"""
        return self.policy(self.trunk(h))

    def forward(self, h: Tensor) -> Tensor:
        return torch.tanh(self.pre_tanh(h))


class Critic(nn.Module):
    def __init__(self, repr_dim: int, action_dim: int, feature_dim: int, hidden: int, bf16: bool = False) -> None:
        super().__init__()
        self.trunk = _Trunk(repr_dim, feature_dim, bf16)

        def q() -> nn.Sequential:
            return nn.Sequential(nn.Linear(feature_dim + action_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU(), nn.Linear(hidden, 1))

        self.q1, self.q2 = q(), q()

    def forward(self, h: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([self.trunk(h), a], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


class TemporalContrast(nn.Module):
    """ATC's contrast head: a compressor z = LayerNorm(W_c h), a residual predictor p = z + MLP(z), and a
    bilinear similarity logits_ij = p_i^T W z'_j against the positives' compressed encodings z' from an
    exponential-moving-average copy of the compressor (ATC's momentum target, rate ``tau``)."""

    def __init__(self, repr_dim: int, latent: int = 128, hidden: int = 512, tau: float = 0.01) -> None:
        super().__init__()
        self.compressor = nn.Sequential(nn.Linear(repr_dim, latent), nn.LayerNorm(latent))
        self.predictor = nn.Sequential(nn.Linear(latent, hidden), nn.ReLU(), nn.Linear(hidden, latent))
        self.W = nn.Parameter(torch.empty(latent, latent))
        nn.init.orthogonal_(self.W)
        self.target = copy.deepcopy(self.compressor).requires_grad_(False)
        self.tau = tau

    def loss(self, h: Tensor, h_pos: Tensor) -> tuple[Tensor, Tensor]:
        """InfoNCE -mean_i log softmax_j(logits_ij)_i, logits_ij = p(h_i)^T W z'(h_pos_j); and the accuracy of
        picking each anchor's own positive among the batch (a diagnostic; chance is 1 / batch)."""
        z = self.compressor(h.float())
        p = z + self.predictor(z)
        with torch.no_grad():
            zt = self.target(h_pos.float())
        logits = p @ self.W @ zt.T
        logits = logits - logits.amax(1, keepdim=True).detach()  # as ATC: stable, same softmax
        labels = torch.arange(len(h), device=h.device)
        return F.cross_entropy(logits, labels), (logits.argmax(1) == labels).float().mean().detach()

    @torch.no_grad()
    def update_target(self) -> None:
        for p, tp in zip(self.compressor.parameters(), self.target.parameters()):
            tp.lerp_(p, self.tau)


class DrQv2:
    """DrQ-v2 agent: ``act(obs, step, eval_mode)``, ``update(replay, step)``, ``encoder``."""

    def __init__(self, *, obs_shape: tuple[int, ...], action_dim: int, config: DrQv2Config = DrQv2Config(),
                 action_repeat: int = 2, device: str = "cpu", seed: int = 0) -> None:
        self.config, self.device, self.action_dim = config, torch.device(device), action_dim
        self.action_repeat = action_repeat
        self.seed_steps = config.seed_frames // action_repeat
        self.actor_steps = self.seed_steps + config.actor_delay_frames // action_repeat  # the actor's first update
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.pixels = len(obs_shape) == 3
        if not self.pixels and len(obs_shape) != 1:
            raise ValueError(f"DrQv2 takes pixel stacks (C, H, W) or flat states (d,), got observations shaped {obs_shape}")
        self.precision = resolve_precision(config.precision, self.device)
        self.encoder: nn.Module = (ConvEncoder(obs_shape=obs_shape, channels=config.encoder_channels,  # type: ignore[arg-type]
                                               precision=self.precision)
                                   if self.pixels else nn.Identity())
        self.encoder.to(self.device)
        r = self.encoder.repr_dim if self.pixels else int(obs_shape[0])
        f, h = config.feature_dim, config.hidden_dim
        bf16 = self.pixels and self.precision == "bfloat16"
        self.actor = Actor(r, action_dim, f, h, bf16).to(self.device)
        self.critic = Critic(r, action_dim, f, h, bf16).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        if config.temporal_contrast_weight and not self.pixels:
            raise ValueError("DrQv2Config.temporal_contrast_weight trains the conv encoder of pixels; states have none")
        self.contrast = TemporalContrast(r).to(self.device) if config.temporal_contrast_weight else None
        # the identity encoder of states has nothing to train
        enc_params = list(self.encoder.parameters()) + (
            [p for p in self.contrast.parameters() if p.requires_grad] if self.contrast is not None else [])
        self.encoder_opt = torch.optim.Adam(enc_params, lr=config.lr) if self.pixels else None
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr)

    def _augment(self, x: Tensor) -> Tensor:
        return random_shift(x) if self.pixels else x.float()  # the encoder scales uint8 frames itself

    def std(self, step: int) -> float:
        frac = min(step / self.config.std_schedule_steps, 1.0)  # agent steps, as DrQ-v2 counts them
        return 1.0 + frac * (0.1 - 1.0)

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int, eval_mode: bool) -> np.ndarray:
        if not eval_mode and step < self.seed_steps:
            return self.rng.uniform(-1.0, 1.0, size=self.action_dim).astype(np.float32)
        o = torch.as_tensor(obs, device=self.device)[None]
        mu = self.actor(self.encoder(o if self.pixels else o.float()))[0]
        if eval_mode:
            return mu.cpu().numpy()
        a = mu + self.std(step) * torch.randn_like(mu)
        return a.clamp(-1.0, 1.0).cpu().numpy()

    #: the loss methods ``--compile`` compiles ([`otil.agents.compiled`][otil.agents.compiled])
    COMPILED = ("_critic_loss", "_actor_loss")

    def _critic_loss(self, obs: Tensor, action: Tensor, next_obs: Tensor, reward: Tensor, discount: Tensor,
                     std: Tensor, shifted: bool = False) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        """mse(Q_1, y) + mse(Q_2, y), y = r + discount min_i Q'_i(h', clip(mu(h') + clip(eps, c)) ), eps ~ N(0, std^2),
        h = encoder(aug(obs)), plus w times the temporal contrast of (h, h') when ``temporal_contrast_weight``
        w > 0; and the detached encoding h (the actor's input), mean Q_1, and the contrast's (loss, accuracy)
        (None without it). ``shifted``: the replay has augmented obs and next_obs already."""
        c = self.config
        aug = (lambda x: x) if shifted else self._augment
        h = self.encoder(aug(obs))
        with torch.no_grad():
            next_h = self.encoder(aug(next_obs))
            mu = self.actor(next_h)
            noise = (torch.randn_like(mu) * std).clamp(-c.stddev_clip, c.stddev_clip)
            tq1, tq2 = self.critic_target(next_h, (mu + noise).clamp(-1.0, 1.0))
            target = reward + discount * torch.min(tq1, tq2)
        q1, q2 = self.critic(h, action)
        loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        aux = None
        if self.contrast is not None:
            # the positive is next_obs (n steps later), encoded for the target above: ATC encodes it with a
            # momentum copy of the encoder, which would cost one more conv pass per update; here the online
            # encoder's stop-gradient encoding goes through the compressor's momentum copy
            contrast, accuracy = self.contrast.loss(h, next_h)
            loss = loss + c.temporal_contrast_weight * contrast
            aux = torch.stack([contrast.detach(), accuracy])
        return loss, h.detach(), q1.mean().detach(), aux

    def _actor_loss(self, h: Tensor, std: Tensor) -> Tensor:
        """-mean min_i Q_i(h, clip(mu(h) + clip(eps, c))) + w mean(u(h)^2), eps ~ N(0, std^2), mu = tanh(u), on the
        detached encoding h (w: ``actor_pre_tanh_penalty``)."""
        c = self.config
        u = self.actor.pre_tanh(h)
        mu = torch.tanh(u)
        a = (mu + (torch.randn_like(mu) * std).clamp(-c.stddev_clip, c.stddev_clip)).clamp(-1.0, 1.0)
        aq1, aq2 = self.critic(h, a)
        loss = -torch.min(aq1, aq2).mean()
        return loss + c.actor_pre_tanh_penalty * u.pow(2).mean() if c.actor_pre_tanh_penalty else loss

    def update(self, replay: Any, step: int) -> dict[str, float]:
        c = self.config
        if step % c.update_every or len(replay) < c.batch_size or step < self.seed_steps:
            return {}
        b = replay.sample(c.batch_size, self.rng, self.device)
        std = self.std(step)
        std_t = torch.tensor(std, device=self.device)  # a tensor, so that a compiled loss does not recompile per value
        critic_loss, h, q, aux = self._critic_loss(b.obs, b.action.float(), b.next_obs, b.reward, b.discount, std_t,
                                              b.shifted)
        for opt in (self.encoder_opt, self.critic_opt):
            if opt is not None:
                opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        if self.encoder_opt is not None:
            self.encoder_opt.step()

        out = {"critic_loss": float(critic_loss.detach()), "q": float(q), "std": std}
        if aux is not None:
            self.contrast.update_target()
            out.update(contrast_loss=float(aux[0]), contrast_accuracy=float(aux[1]))
        if step >= self.actor_steps:  # before: the critic's update alone (actor_delay_frames)
            actor_loss = self._actor_loss(h, std_t)
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            out["actor_loss"] = float(actor_loss.detach())
        with torch.no_grad():
            for p, tp in zip(self.critic.parameters(), self.critic_target.parameters()):
                tp.lerp_(p, c.tau)
        return out

    #: the modules acting needs: what a policy-only ``agent.pt`` keeps ([`otil.train.policy`][otil.train.policy])
    POLICY = ("encoder", "actor")

    def state_dict(self) -> dict[str, Any]:
        return {"config": asdict(self.config), **{k: getattr(self, k).state_dict() for k in self._parts()},
                "rng": self.rng.bit_generator.state}

    def _parts(self) -> tuple[str, ...]:
        return ("encoder", "actor", "critic", "critic_target", "actor_opt", "critic_opt") + (
            ("encoder_opt",) if self.encoder_opt is not None else ()) + (("contrast",) if self.contrast is not None else ())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for k in self._parts():
            getattr(self, k).load_state_dict(state[k])
        self.rng.bit_generator.state = state["rng"]
