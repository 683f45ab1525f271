"""Small torch networks shared by rewarders and agents.

``ConvEncoder`` is DrQ-v2's pixel encoder (Yarats et al. 2021): four 3x3
convolutions with 32 channels (the first with stride 2) on frames scaled to
[-0.5, 0.5], flattened. ``MLP`` is a plain ReLU perceptron.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ConvEncoder(nn.Module):
    """DrQ-v2 encoder: uint8 frames (B, C, H, W) -> features (B, repr_dim)."""

    def __init__(self, *, obs_shape: tuple[int, int, int], channels: int = 32) -> None:
        super().__init__()
        c, h, w = obs_shape
        self.obs_shape = tuple(obs_shape)
        self.convnet = nn.Sequential(
            nn.Conv2d(c, channels, 3, stride=2), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(),
        )
        with torch.no_grad():
            self.repr_dim = int(self.convnet(torch.zeros(1, c, h, w)).numel())

    def forward(self, obs: Tensor) -> Tensor:
        x = obs.float() / 255.0 - 0.5
        return self.convnet(x).flatten(1)


class MLP(nn.Module):
    """ReLU perceptron ``in_dim -> hidden ... -> out_dim``."""

    def __init__(self, *, in_dim: int, out_dim: int, hidden: int = 256, layers: int = 2) -> None:
        super().__init__()
        dims = [in_dim] + [hidden] * layers
        mods: list[nn.Module] = []
        for i, o in zip(dims[:-1], dims[1:]):
            mods += [nn.Linear(i, o), nn.ReLU()]
        mods.append(nn.Linear(dims[-1], out_dim))
        self.net = nn.Sequential(*mods)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)
