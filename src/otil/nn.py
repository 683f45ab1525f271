"""Small torch networks shared by rewarders and agents.

``ConvEncoder`` is DrQ-v2's pixel encoder (Yarats et al. 2021): four 3x3
convolutions with 32 channels (the first with stride 2) on frames scaled to
[-0.5, 0.5], flattened. ``MLP`` is a plain ReLU perceptron.

Speed on CPU (measured side by side by `benchmarks/pixels.py`, docs/benchmarks.md):
in float32 the convolutions run in channels-last memory order; with
``precision="bfloat16"`` they run under bfloat16 autocast (where the CPU has
AVX512-BF16 or AMX, about twice as fast). Weights, gradients and optimiser
state stay float32; the features leave the encoder as float32.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class ConvEncoder(nn.Module):
    """DrQ-v2 encoder: uint8 frames (B, C, H, W) -> features (B, repr_dim)."""

    def __init__(self, *, obs_shape: tuple[int, int, int], channels: int = 32, precision: str = "float32") -> None:
        super().__init__()
        if precision not in ("float32", "bfloat16"):
            raise ValueError(f"ConvEncoder precision must be float32 or bfloat16, got {precision!r}")
        c, h, w = obs_shape
        self.obs_shape = tuple(obs_shape)
        self.precision = precision
        self.convnet = nn.Sequential(
            nn.Conv2d(c, channels, 3, stride=2), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, stride=1), nn.ReLU(),
        )
        with torch.no_grad():
            self.repr_dim = int(self.convnet(torch.zeros(1, c, h, w)).numel())
        # float32 convolutions run in channels-last order (oneDNN's native layout; forward plus backward 1.2-1.8x
        # faster than NCHW, measured); in bfloat16 the NCHW input measured faster (the uint8 -> channels-last
        # copy costs more than it saves), so the weights stay NCHW there
        self.channels_last = precision == "float32"
        if self.channels_last:
            self.to(memory_format=torch.channels_last)

    def forward(self, obs: Tensor) -> Tensor:
        # The scaling x / 255 - 0.5 is folded into the first convolution, which has no padding, so that it is
        # exact: W * (x / 255 - 0.5) + b = (W / 255) * x + (b - 0.5 sum W). The frames go in as they are
        # (uint8 values are exact in bfloat16), which saves two passes over the batch (measured: 15% of an update).
        first = self.convnet[0]
        weight = first.weight / 255.0
        bias = first.bias - 0.5 * first.weight.sum(dim=(1, 2, 3))
        bf16 = self.precision == "bfloat16"
        x = obs.to(torch.bfloat16 if bf16 else torch.float32)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        with torch.autocast(x.device.type, dtype=torch.bfloat16, enabled=bf16):
            y = self.convnet[2:](F.relu(F.conv2d(x, weight, bias, stride=first.stride)))
        return y.float().flatten(1)  # flatten reads in (C, H, W) order whatever the memory layout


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
