"""An embedding of what the agent's last action moved, trained on the agent's own random play.

On Atari the frames are mostly what the agent does not control: on Freeway the cars fill the screen and the
chicken is 2-3 pixels of 84 x 84, so a cosine distance between frames, through a random network or one
trained for time contrast on the demos (`otil.rewards.pretrain`), says when in an episode a frame is, not
how the agent plays (docs/benchmarks/atari.md: no such embedding ranks Freeway's episodes, rho -0.31 to
+0.21). An inverse-dynamics model's features are those of what the agent controls (Pathak, Agrawal, Efros
and Darrell 2017, "Curiosity-driven Exploration by Self-supervised Prediction", Section 2.2).

The ``motion_encoder`` preprocessor embeds one observation o_t, as the rewarder needs, by the difference of
its newest frame to the frame before it (both are in o_t's frame stack):

    d_t = f_t - f_{t-1},    h(o_t) = tanh(LayerNorm(W_2 relu(W_1 vec(d_t) + b_1) + b_2))  (50 numbers),

trained with a head g to predict the action a_{t-1} that led from f_{t-1} to f_t, on the transitions of the
agent's seed phase (uniformly random actions; the agent's own, never the demonstrator's):

    discrete actions:    min  E[ -log softmax(g(h(o_t)))_{a_{t-1}} ],
    continuous actions:  min  E[ |g(h(o_t)) - a_{t-1}|^2 ].

The demos are then embedded by the same h (observations only on their side). The frame difference, rather
than the frame, is what makes this work on this budget: on Freeway an MLP on the newest frame and the
difference reached 38% held-out accuracy (chance 33%) in 800 steps, on the difference alone 81% in 4000, and
a conv encoder on (o_t, o_{t+1}) as Pathak et al. stayed at chance in 1500 (docs/benchmarks/atari.md). Ranked by the
proxy of issue 42 (14 episodes of the expert at epsilon 1 to 0), this embedding orders Freeway's episodes at
rho +0.96, where the best before was +0.21.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from otil.rewards.errors import RewarderInputError


class MotionEncoder(nn.Module):
    """uint8 frame stacks (B, k c, H, W) -> (B, feature_dim): the newest frame minus the one before, via an MLP."""

    def __init__(self, *, frame_shape: tuple[int, int, int], hidden: int = 256, feature_dim: int = 50) -> None:
        super().__init__()
        self.frame_shape, self.feature_dim = tuple(frame_shape), feature_dim
        c, h, w = self.frame_shape
        self.net = nn.Sequential(nn.Linear(c * h * w, hidden), nn.ReLU(), nn.Linear(hidden, feature_dim),
                                 nn.LayerNorm(feature_dim), nn.Tanh())

    def forward(self, obs: Tensor) -> Tensor:
        c = self.frame_shape[0]
        x = obs.float() / 255.0
        return self.net((x[:, -c:] - x[:, -2 * c:-c]).flatten(1))


def train_motion(next_obs: np.ndarray, actions: np.ndarray, *, frame_channels: int, discrete: bool,
                 num_actions: int | None = None, steps: int = 4000, batch_size: int = 128, lr: float = 1e-3,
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
