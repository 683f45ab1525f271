"""Reward magnitude as a named choice (``reward_norm``), applied after aggregation.

Every plan carries unit mass and each agent step 1/T of it (Eq. (5)), so with
the linear squashing an episode's rewards sum to -alpha * OT cost: about -10 in
all for OTIL from states, which an RL agent's entropy bonus can swamp.

- ``none``: the paper's rewards, unchanged (the default of the paper's presets).
- ``per_step``: times T, removing the 1/T factor: r_t = -alpha sum_j P'_tj C_tj
  with P' the plan's rows renormalised to unit mass (linear squashing only;
  the exp squashing already undoes 1/T inside sigma, and ORCA's coverage has
  no mass).
- ``auto``: ROT's automatic scale (Haldar et al. 2023; ``sinkhorn_rew_scale *
  auto_rew_scale_factor / |sum of the first episode's rewards|``, factor 10):
  from the first episode with a nonzero total on, rewards are multiplied by
  ``AUTO_TARGET / |sum of that episode's rewards|``, so that episode sums to
  -10 (or +10); the scale then stays fixed. TemporalOT runs this way.
- ``running``: divided by the running standard deviation of all per-step
  rewards seen so far (Welford's algorithm, this episode included), not
  centred, so a fixed-horizon return only changes scale.

The factor applied is logged as ``reward_scale`` (``Rewarder.last_info``).
"""

from __future__ import annotations

import math
from typing import Any

from torch import Tensor

REWARD_NORMS = ("none", "per_step", "auto", "running")

#: ROT's auto_rew_scale_factor: the first episode's rewards sum to this in magnitude
AUTO_TARGET = 10.0


class RewardNormalizer:
    """The state of one ``reward_norm`` choice (module doc); ``state_dict`` for checkpoints."""

    def __init__(self, kind: str) -> None:
        if kind not in REWARD_NORMS:
            raise ValueError(f"unknown reward_norm {kind!r}; valid: {', '.join(REWARD_NORMS)}")
        self.kind = kind
        self.auto_scale: float | None = None
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    def __call__(self, rewards: Tensor) -> tuple[Tensor, float]:
        """The normalised rewards ``(T,)`` and the factor applied."""
        if self.kind == "none":
            return rewards, 1.0
        if self.kind == "per_step":
            factor = float(rewards.shape[0])
        elif self.kind == "auto":
            if self.auto_scale is None:
                total = abs(float(rewards.double().sum()))
                if total > 0 and math.isfinite(AUTO_TARGET / total):
                    self.auto_scale = AUTO_TARGET / total
            factor = 1.0 if self.auto_scale is None else self.auto_scale
        else:
            self._observe(rewards)
            std = math.sqrt(self.m2 / self.count) if self.count else 0.0
            factor = 1.0 / std if std > 1e-8 else 1.0
        return rewards * factor, factor

    def _observe(self, rewards: Tensor) -> None:
        """Merge the batch's mean and variance into the running ones (Chan et al.'s parallel Welford)."""
        x = rewards.double()
        n_b = int(x.numel())
        if n_b == 0:
            return
        mean_b, m2_b = float(x.mean()), float(((x - x.mean()) ** 2).sum())
        n = self.count + n_b
        delta = mean_b - self.mean
        self.mean += delta * n_b / n
        self.m2 += m2_b + delta * delta * self.count * n_b / n
        self.count = n

    def state_dict(self) -> dict[str, Any]:
        return {"auto_scale": self.auto_scale, "count": self.count, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.auto_scale = None if state.get("auto_scale") is None else float(state["auto_scale"])
        self.count, self.mean, self.m2 = int(state.get("count", 0)), float(state.get("mean", 0.0)), float(state.get("m2", 0.0))
