"""Presets: Table 1 row by row, with the defaults of Table 2.

| preset | preprocessor                 | solver   | cost      | squash      | aggregate |
|--------|------------------------------|----------|-----------|-------------|-----------|
| pwil   | expert_standardize           | greedy   | euclidean | exp (5, 5)  | concat    |
| sil    | discriminator                | sinkhorn | cosine    | linear      | mean      |
| gwil   | identity                     | gw       | euclidean | linear      | 1 demo    |
| gdtw   | identity                     | gdtw     | euclidean | linear      | 1 demo    |
| otil   | agent_standardize / target_encoder (pixels) | sinkhorn | cosine | linear | topk |

Table 1's "None" squashing is the linear s(x) = alpha x with the setting's
reward scale alpha (Table 2: 10 for DMC states, 200 for DMC pixels, 1000 for
Atari), so every method is trained at the same reward scale. OTIL's top-K is 3
from states and 1 from pixels (Table 2). PWIL keeps its own alpha = 5 and
beta = 5 (Dadashi et al. 2021). Whether the demos are pixels is read from
their shape: (T, C, H, W).
"""

from __future__ import annotations

from typing import Any

from torch import nn

from otil.rewards.aggregate import AGGREGATES
from otil.rewards.costs import COSTS
from otil.rewards.errors import RewarderInputError
from otil.rewards.preprocess import PREPROCESSORS
from otil.rewards.rewarder import EMBEDDINGS, EPS_MODES, GROMOV_SOLVERS, SOLVERS, Rewarder, RewarderConfig, _demo_arrays
from otil.rewards.squash import SQUASHES

PRESETS = ("otil", "pwil", "sil", "gwil", "gdtw")

#: ROT's target-encoder sync period (agent steps), the default of OTIL from DMC pixels
ROT_SYNC_STEPS = 10_000

#: reward scale alpha of Table 2, by setting
SCALES = {"states": 10.0, "pixels": 200.0, "atari": 1000.0}

#: every rewarder override, with the type of its value
OVERRIDE_TYPES: dict[str, type] = {
    "preprocessor": str, "cost": str, "solver": str, "squash": str, "aggregate": str, "top_k": int, "scale": float,
    "beta": float, "eps": float, "num_demos": int, "update_every": int, "subsample": int, "max_iter": int, "tol": float,
    "eps_mode": str, "embedding": str, "sync_steps": int,
}
OVERRIDES = tuple(OVERRIDE_TYPES)

#: the valid range of each number an override can set: (low, high), inclusive. A reward scale past 1e6 or
#: an entropic eps below 1e-4 gives non-finite rewards or plans that never meet their marginals in float32.
RANGES: dict[str, tuple[float, float]] = {
    "scale": (1e-6, 1e6), "beta": (1e-6, 1e4), "eps": (1e-4, 1e3), "tol": (1e-9, 1.0),
    "top_k": (1, 10**6), "num_demos": (1, 10**6), "update_every": (1, 10**9), "subsample": (1, 10**6),
    "max_iter": (1, 10**7), "sync_steps": (0, 10**9),
}

_CHOICES = {
    "preprocessor": PREPROCESSORS,
    "cost": tuple(COSTS),
    "solver": SOLVERS,
    "squash": SQUASHES,
    "aggregate": AGGREGATES,
    "eps_mode": EPS_MODES,
    "embedding": EMBEDDINGS,
}


def preset_defaults(preset: str, *, pixels: bool, setting: str | None = None) -> dict[str, Any]:
    """The resolved Table 1 / Table 2 choices of ``preset`` for states or pixels."""
    if preset not in PRESETS:
        raise RewarderInputError(f"unknown preset {preset!r}; valid: {', '.join(PRESETS)}")
    setting = setting or ("pixels" if pixels else "states")
    if setting not in SCALES:
        raise RewarderInputError(f"unknown setting {setting!r}; valid: {', '.join(SCALES)}")
    common = dict(scale=SCALES[setting], beta=5.0, eps=None, top_k=1, num_demos=None, update_every=1,
                  subsample=None, max_iter=None, tol=None, squash="linear", eps_mode="absolute", embedding="conv",
                  sync_steps=0)
    if preset == "otil":
        out = {**common, "preprocessor": "target_encoder" if pixels else "agent_standardize",
               "cost": "cosine", "solver": "sinkhorn", "aggregate": "topk", "top_k": 1 if pixels else 3}
        if pixels and setting != "atari":  # DMC pixels: embed and sync as ROT does (DrQ-v2's actor trunk)
            out.update(embedding="trunk", sync_steps=ROT_SYNC_STEPS)
        return out
    if preset == "pwil":
        return {**common, "preprocessor": "expert_standardize", "cost": "euclidean", "solver": "greedy",
                "squash": "exp", "scale": 5.0, "beta": 5.0, "aggregate": "concat"}
    if preset == "sil":
        return {**common, "preprocessor": "discriminator", "cost": "cosine", "solver": "sinkhorn", "aggregate": "mean"}
    solver = "gw" if preset == "gwil" else "gdtw"
    return {**common, "preprocessor": "identity", "cost": "euclidean", "solver": solver, "aggregate": "mean", "num_demos": 1}


def resolve_config(preset: str, *, pixels: bool, setting: str | None = None,
                   overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """``preset``'s Table 1 / Table 2 choices with ``overrides`` applied and checked.

    Everything a rewarder's configuration can get wrong without seeing the
    demos (names, values, combinations) raises here, so a sweep can check its
    cells before it launches any.
    """
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(OVERRIDES))
    if unknown:
        raise RewarderInputError(f"unknown override(s) {', '.join(unknown)}; valid: {', '.join(OVERRIDES)}")
    resolved = preset_defaults(preset, pixels=pixels, setting=setting)
    for name, value in overrides.items():
        if value is None and name in ("eps", "num_demos", "subsample", "max_iter", "tol"):
            resolved[name] = None
            continue
        if name in _CHOICES and value not in _CHOICES[name]:
            raise RewarderInputError(f"unknown {name} {value!r}; valid: {', '.join(_CHOICES[name])}")
        if name == "sync_steps" and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
            raise RewarderInputError(f"sync_steps must be an integer >= 0 (0: every update_every episodes), got {value!r}")
        if name in ("top_k", "num_demos", "update_every", "subsample", "max_iter"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RewarderInputError(f"{name} must be an integer >= 1, got {value!r}")
        if name in ("scale", "beta", "eps", "tol"):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise RewarderInputError(f"{name} must be a positive number, got {value!r}")
            value = float(value)
        if name in RANGES and not RANGES[name][0] <= value <= RANGES[name][1]:
            lo, hi = RANGES[name]
            hint = " (for a near-exact plan use solver=emd)" if name == "eps" and value < lo else ""
            raise RewarderInputError(f"{name} must be in [{lo:g}, {hi:g}], got {value!r}{hint}")
        resolved[name] = value
    if resolved["eps_mode"] == "relative" and resolved["solver"] != "sinkhorn":
        raise RewarderInputError(f"eps_mode='relative' applies to solver='sinkhorn', not {resolved['solver']!r}")
    if "top_k" in overrides and resolved["aggregate"] != "topk":
        raise RewarderInputError(f"top_k only applies to aggregate='topk', but aggregate is {resolved['aggregate']!r}")
    if resolved["solver"] in GROMOV_SOLVERS and resolved["aggregate"] == "concat":
        raise RewarderInputError("aggregate='concat' mixes demos into one measure; use mean, argmax or topk with Gromov solvers")
    return resolved


def make_rewarder(
    preset: str,
    demos: Any,
    *,
    encoder: nn.Module | None = None,
    setting: str | None = None,
    device: str = "cpu",
    seed: int = 0,
    **overrides: Any,
) -> Rewarder:
    """Build the rewarder of ``preset`` (one of ``PRESETS``) on ``demos``.

    Args:
        preset: otil, pwil, sil, gwil or gdtw (Table 1).
        demos: a list of arrays ``(T_i, d)`` or ``(T_i, C, H, W)``, an array
            ``(N, T, ...)``, or a demonstration set with ``.observations``.
        encoder: a torch module for the encoder-based preprocessors (or the
            discriminator's network); the loop can also ``rewarder.sync`` later.
        setting: "states", "pixels" or "atari", for the Table 2 reward scale;
            when None: "atari" for a demo set of an ``atari:`` environment,
            else "pixels" or "states" by the demos' shape.
        device: where embeddings, costs and solves live ("cpu", "cuda").
        seed: seeds the random encoder / discriminator initialisation.
        **overrides: any of ``OVERRIDES``, e.g. ``cost="euclidean"``,
            ``solver="emd"``, ``top_k=1`` (each ablation of Figures 7-12).

    Raises:
        RewarderInputError: unknown preset, override name or value (the
            message lists the valid ones), or demonstrations it cannot use.
    """
    arrays = _demo_arrays(demos)
    if setting is None:  # a loaded demo set knows its environment: Atari frames get Atari's scale, not DMC's
        meta = getattr(demos, "meta", None)
        if isinstance(meta, dict) and str(meta.get("env_id", "")).startswith("atari:"):
            setting = "atari"
    resolved = resolve_config(preset, pixels=arrays[0].ndim == 4, setting=setting, overrides=overrides)
    n_demos = min(len(arrays), resolved["num_demos"] or len(arrays))
    if resolved["aggregate"] == "topk" and resolved["top_k"] > n_demos:
        raise RewarderInputError(f"top_k must be between 1 and the number of demos ({n_demos}), got {resolved['top_k']}")
    config = RewarderConfig(preset=preset, overrides=tuple(sorted(overrides)), **resolved)
    return Rewarder(config=config, demos=arrays, encoder=encoder, device=device, seed=seed)
