"""Range checks for the backbones' configs: a bad value stops before training, naming the valid range.

(A batch of 0 trains on NaN losses, a width of 0 builds an empty network; both used to "train".)
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

#: field -> (low, high, what), inclusive; a field of a config not named here is not range-checked
RANGES: dict[str, tuple[float, float]] = {
    "lr": (1e-8, 1.0), "batch_size": (1, 1 << 20), "hidden_dim": (1, 1 << 16), "feature_dim": (1, 1 << 16),
    "encoder_channels": (1, 1 << 12), "discount": (0.0, 1.0), "tau": (1e-6, 1.0), "init_temperature": (1e-8, 1e3),
    "target_entropy_per_dim": (-100.0, 100.0),
    "update_every": (1, 1 << 20), "updates_per_step": (1, 1000), "nstep": (1, 1000),
    "seed_frames": (0, 1 << 40), "actor_delay_frames": (0, 1 << 40), "std_schedule_steps": (1, 1 << 40), "stddev_clip": (1e-6, 10.0),
    "actor_pre_tanh_penalty": (0.0, 1e3), "temporal_contrast_weight": (0.0, 1e3),
    "eps_start": (0.0, 1.0), "eps_end": (0.0, 1.0), "eps_frames": (1, 1 << 40), "eval_eps": (0.0, 1.0),
}


def check_config(config: Any) -> None:
    """Raise ``ValueError`` naming the first field of ``config`` whose value has the wrong type or range."""
    name = type(config).__name__
    for f in fields(config):
        value = getattr(config, f.name)
        if f.name not in RANGES:
            continue
        lo, hi = RANGES[f.name]
        want_int = f.type in (int, "int")
        ok_type = (isinstance(value, int) if want_int else isinstance(value, (int, float))) and not isinstance(value, bool)
        if not ok_type or not math.isfinite(value) or not lo <= value <= hi:
            kind = "an integer" if want_int else "a number"
            raise ValueError(f"{name}.{f.name} (--{f.name.replace('_', '-')}) must be {kind} in [{lo:g}, {hi:g}], "
                             f"got {value!r}")
