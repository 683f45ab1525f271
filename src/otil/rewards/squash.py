"""Squashing s(x) of pseudo-rewards (Section 3, "Squashing").

- ``linear``: s(x) = alpha * x (OTIL, SIL, GWIL, GDTW-IL).
- ``exp``: s(x) = alpha * exp(sigma * x), PWIL's form (Dadashi et al. 2021),
  with sigma = beta * T / sqrt(d), where T is the agent trajectory's length
  and d the dimension of the embedded observations (the observation dimension
  for state preprocessors: observation-only imitation has no action part).
  The factor T undoes the 1/T mass of each agent step in Eq. (5), so sigma
  acts on the per-step distance as in PWIL.
- ``exp_atom``: s(x) = alpha * exp(beta * T / d * x), OTR's form (Luo et al. 2023, their
  ``squashing_exponential`` with ``beta * episode_length / atom_size``): the dimension d itself, not
  its square root. Their T is the padded episode length (1000 on D4RL), which is the trajectory's
  length for full episodes; here it is the trajectory's length.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

SQUASHES = ("linear", "exp", "exp_atom")


def squash(x: Tensor, *, kind: str, scale: float, beta: float, T: int, d: int) -> Tensor:
    """Apply s(x) to pseudo-rewards ``x`` (any shape)."""
    if kind == "linear":
        return scale * x
    if kind in ("exp", "exp_atom"):
        sigma = beta * T / (math.sqrt(d) if kind == "exp" else d)
        return scale * torch.exp(sigma * x)
    raise ValueError(f"unknown squash {kind!r}; valid: {', '.join(SQUASHES)}")
