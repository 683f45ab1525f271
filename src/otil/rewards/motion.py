"""An embedding of what the agent's last action moved, trained on the agent's own random play.

On Atari the frames are mostly what the agent does not control: on Freeway the cars fill the screen and the
chicken is 2-3 pixels of 84 x 84, so a cosine distance between frames, through a random network or one
trained for time contrast on the demos (`otil.rewards.pretrain`), says when in an episode a frame is, not
how the agent plays (docs/benchmarks/atari.md: no such embedding ranks Freeway's episodes, rho -0.31 to
+0.21). An inverse-dynamics model's features are those of what the agent controls (Pathak, Agrawal, Efros
and Darrell 2017, "Curiosity-driven Exploration by Self-supervised Prediction", Section 2.2).

The ``motion_encoder`` preprocessor embeds one observation o_t, as the rewarder needs, by the difference of
its newest frame to the frame before it (both are in o_t's frame stack), through two convolutions whose
responses are max-pooled over the whole image:

    d_t = f_t - f_{t-1},    h(o_t) = tanh(LayerNorm(W max_{i,j} conv_2(relu(conv_1(d_t)))_{:,i,j} + b))  (50 numbers)

(conv_1: 16 channels, 4 x 4, stride 2; conv_2: 32 channels, 3 x 3, stride 2; relu after each), trained with a
head g to predict the action a_{t-1} that led from f_{t-1} to f_t, on the transitions of the agent's seed
phase (uniformly random actions; the agent's own, never the demonstrator's):

    discrete actions:    min  E[ -log softmax(g(h(o_t)))_{a_{t-1}} ],
    continuous actions:  min  E[ |g(h(o_t)) - a_{t-1}|^2 ].

The demos are then embedded by the same h (observations only on their side).

- The frame difference, rather than the frame, is what makes the action learnable on this budget: the
  background and whatever stands still cancel. On Freeway an MLP on the newest frame and the difference
  reached 38% held-out accuracy (chance 33%) in 800 steps, on the difference alone 81% in 4000, and a conv
  encoder on (o_t, o_{t+1}) as Pathak et al. stayed at chance in 1500 (docs/benchmarks/atari.md).
- The max over the image is what makes the reward's per-step credit right. An MLP on the flattened difference
  (this module's first version) encodes where the motion is as well as what it is; on Freeway it ordered
  whole episodes (rho +0.96) but paid an UP step less than a NOOP step within an episode (the uniform
  marginals couple a low chicken's steps to the demos' steps at every height), and DQN learnt nothing from
  it in 500k frames. With the max, a step's features are the same wherever on the screen the chicken is,
  and an UP step earns more than a NOOP or DOWN step in every mix of actions measured (all UP to uniformly
  random), at rho +0.97 over the episodes; held-out accuracy 0.88.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from otil.rewards.errors import RewarderInputError


class MotionEncoder(nn.Module):
    """uint8 frame stacks (B, k c, H, W) -> (B, feature_dim): two convolutions on the newest frame minus the one
    before it, max-pooled over the image (so the features say what moved, not where), then a linear layer."""

    def __init__(self, *, frame_shape: tuple[int, int, int], channels: tuple[int, int] = (16, 32),
                 feature_dim: int = 50) -> None:
        super().__init__()
        self.frame_shape, self.feature_dim = tuple(frame_shape), feature_dim
        c, (c1, c2) = self.frame_shape[0], channels
        # channels-last convolutions: measured on Freeway's 84 x 84 frames (one thread, 2-core AMD EPYC), an
        # episode of 2042 steps embeds in 0.33 s against 2.4 s in NCHW layout, and a training step of batch
        # 64 takes 0.46x the time; the results agree to 4e-7
        self.conv = nn.Sequential(nn.Conv2d(c, c1, 4, stride=2, padding=1), nn.ReLU(),
                                  nn.Conv2d(c1, c2, 3, stride=2, padding=1), nn.ReLU()
                                  ).to(memory_format=torch.channels_last)
        self.out = nn.Sequential(nn.Linear(c2, feature_dim), nn.LayerNorm(feature_dim), nn.Tanh())

    def forward(self, obs: Tensor) -> Tensor:
        c = self.frame_shape[0]
        x = obs[:, -2 * c:].float() / 255.0  # the two newest frames only: a 4-frame stack converts half as much
        d = (x[:, c:] - x[:, :c]).contiguous(memory_format=torch.channels_last)
        return self.out(self.conv(d).amax(dim=(2, 3)))


def train_motion(next_obs: np.ndarray, actions: np.ndarray, *, frame_channels: int, discrete: bool,
                 num_actions: int | None = None, steps: int = 2000, batch_size: int = 64, lr: float = 1e-3,
                 holdout: float = 0.1, seed: int = 0) -> tuple[MotionEncoder, dict[str, Any]]:
    """Train a `MotionEncoder` to predict ``actions[i]`` (a_{t-1}) from ``next_obs[i]`` (o_t); see the module doc.

    ``next_obs``: (N, k c, H, W) uint8 stacks (k >= 2; only the newest two frames are used), ``actions``:
    (N,) integers in [0, num_actions) or (N, dA) floats. The last ``holdout`` of the pairs is held out; the
    returned info has the held-out accuracy (discrete) or R^2 (continuous), the first and last loss.
    Deterministic for a seed.
    """
    obs = np.asarray(next_obs)
    if obs.ndim != 4 or obs.shape[1] < 2 * frame_channels or obs.shape[1] % frame_channels:
        raise RewarderInputError(f"motion_encoder needs stacks of at least 2 frames of {frame_channels} channels, "
                                 f"got observations shaped {obs.shape[1:]}")
    n = len(obs)
    if n < 20 or len(actions) != n:
        raise RewarderInputError(f"motion_encoder needs at least 20 (observation, action) pairs of equal count, got "
                                 f"{n} observations and {len(actions)} actions")
    gen = torch.Generator().manual_seed(seed)
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        enc = MotionEncoder(frame_shape=(frame_channels, *obs.shape[2:]))
        out = int(num_actions) if discrete else int(np.prod(np.shape(actions)[1:]) or 1)
        head = nn.Sequential(nn.ReLU(), nn.Linear(enc.feature_dim, out))
    # only the two newest frames are kept: a seed phase of 20k Atari transitions is 280 MB, not 560
    x = torch.as_tensor(np.ascontiguousarray(obs[:, -2 * frame_channels:]))
    y = torch.as_tensor(np.asarray(actions), dtype=torch.long if discrete else torch.float32)
    if not discrete:
        y = y.reshape(n, -1)
    train_n = max(n - max(int(n * holdout), 1), 1)
    opt = torch.optim.Adam([*enc.parameters(), *head.parameters()], lr=lr)

    def loss_of(pred: Tensor, target: Tensor) -> Tensor:
        return F.cross_entropy(pred, target) if discrete else F.mse_loss(pred, target)

    losses = []
    for _ in range(steps):
        i = torch.randint(0, train_n, (batch_size,), generator=gen)
        loss = loss_of(head(enc(x[i])), y[i])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    with torch.no_grad():
        pred = torch.cat([head(enc(x[j:j + 1024])) for j in range(train_n, n, 1024)])
        held = y[train_n:]
        if discrete:
            score = {"heldout_accuracy": float((pred.argmax(-1) == held).float().mean()),
                     "chance": float(torch.bincount(held, minlength=out).max()) / max(len(held), 1)}
        else:
            var = float(held.var(0, unbiased=False).sum())
            score = {"heldout_r2": 1.0 - float(((pred - held) ** 2).mean(0).sum()) / max(var, 1e-12)}
    k = max(steps // 10, 1)
    info = {"pairs": n, "steps": steps, "loss_first": float(np.mean(losses[:k])),
            "loss_last": float(np.mean(losses[-k:])), **score}
    return enc.eval().requires_grad_(False), info
