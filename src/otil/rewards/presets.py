"""Presets: Table 1 row by row, with the defaults of Table 2.

| preset | preprocessor                 | solver   | cost      | squash      | aggregate |
|--------|------------------------------|----------|-----------|-------------|-----------|
| pwil   | expert_standardize           | greedy   | euclidean | exp (5, 5)  | concat    |
| sil    | discriminator                | sinkhorn | cosine    | linear      | mean      |
| gwil   | identity                     | gw       | euclidean | linear      | 1 demo    |
| gdtw   | identity                     | gdtw     | euclidean | linear      | 1 demo    |
| otil   | agent_standardize / target_encoder (pixels) | sinkhorn | cosine | linear | topk |

Newer work, from the same parts (the preprocessor is OTIL's, so a comparison
isolates the alignment; each row's module cites the equations):

| preset           | solver                 | cost                 | reward_norm | aggregate     |
|------------------|------------------------|----------------------|-------------|---------------|
| temporal_ot      | sinkhorn_log, band mask k=10 | cosine, context 3 | auto (ROT) | argmax      |
| orca             | orca (tau 1), every 10th demo step | cosine, context 3 | running | argmax     |
| min_distance     | nearest                | cosine               | none        | concat (all)  |
| segment_matching | nearest, band mask k=10 | cosine              | none        | argmax        |

TemporalOT: Fu et al., NeurIPS 2024 (masked OT Eq. (6), context cost Eq. (5);
as their ``main.py`` runs it: ``--mask_k 10`` (10 is also ORCA's
reimplementation; 2 is only the class default of their ``models/temporalot.py``),
context 3, eps 0.01, their solver (plain log-domain Sinkhorn, 100 iterations,
ending on a row update: [`otil.ot.sinkhorn_log`][otil.ot.sinkhorn_log]), the closest demo, ROT's
automatic reward scale). ORCA: Huey et al., ICML 2025 ([`otil.ot.orca`][otil.ot.orca];
the same context-3 cost as TemporalOT, as in their ``models/rl.py``,
``context_num: 3``, the shifts taken at the demo's full resolution; started
from scratch unless ``otil train --init-from`` a TemporalOT run, as their
``train.sh`` does; subgoals every 10th demo step and a running reward scale
are otil's choices, as the coverage probability of 500 subgoals underflows,
see ORCA_SUBSAMPLE). Min-Distance and Segment-Matching: Dong, Omori
and Ross 2025 ([`otil.ot.nearest`][otil.ot.nearest]); the segment half-width k = 10 steps is
otil's choice.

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

from otil.rewards.aggregate import AGGREGATES, SUBSAMPLE_OFFSETS
from otil.rewards.costs import COSTS
from otil.rewards.errors import RewarderInputError
from otil.rewards.preprocess import PREPROCESSORS
from otil.rewards.normalize import REWARD_NORMS
from otil.rewards.config import (
    EMBEDDINGS, EPS_MODES, GROMOV_SOLVERS, MASK_SOLVERS, MASKS, SOLVERS, TCN_ARCHS, RewarderConfig,
)
from otil.rewards.inputs import demo_arrays
from otil.rewards.rewarder import Rewarder
from otil.rewards.squash import SQUASHES
from otil.suggest import boolean, did_you_mean

#: the paper's five presets, then newer work (module doc)
PAPER_PRESETS = ("otil", "pwil", "sil", "gwil", "gdtw")
PRESETS = (*PAPER_PRESETS, "temporal_ot", "orca", "min_distance", "segment_matching", "otr")

#: OTR's Sinkhorn (Luo et al. 2023, their rewarder.py: ott's sinkhorn, epsilon 0.01, max_iterations 100,
#: threshold 1e-9) and squashing (configs/otr_iql_mujoco.py: exponential, alpha 5, beta 5)
OTR_ITERS = 100

#: ROT's target-encoder sync period (agent steps), the default of OTIL from DMC pixels
ROT_SYNC_STEPS = 10_000

#: ORCA's subgoals: every 10th demo step. Its reward is a product over the subgoals of probabilities below 1,
#: which for a 500-step demo underflows float32 (exactly 0 for every shipped demo against every other at tau 1)
ORCA_SUBSAMPLE = 10

#: TemporalOT's Sinkhorn iterations (their niter) and band half-width (their main.py's --mask_k). The solve has
#: not converged after 100 iterations at eps 0.01 (the column marginal carries the error: their last update is
#: a row update); otil keeps the authors' count, so such runs report non-converged solves
TEMPORAL_OT_ITERS = 100
TEMPORAL_OT_MASK_K = 10
#: TemporalOT's (and ORCA's) context length: the cost averages 3 forward-shifted copies (their context_num)
CONTEXT_NUM = 3

#: reward scale alpha of Table 2, by setting
SCALES = {"states": 10.0, "pixels": 200.0, "atari": 1000.0}

#: every rewarder override, with the type of its value
OVERRIDE_TYPES: dict[str, type] = {
    "preprocessor": str, "cost": str, "solver": str, "squash": str, "aggregate": str, "top_k": int, "scale": float,
    "beta": float, "eps": float, "num_demos": int, "update_every": int, "subsample": int, "max_iter": int, "tol": float,
    "eps_mode": str, "embedding": str, "sync_steps": int, "mask": str, "mask_width": int, "context": int,
    "tau_a": float, "tau_b": float, "reward_norm": str, "subsample_offset": str, "omega": float,
    "tcn_arch": str, "warm_start": boolean,
}
OVERRIDES = tuple(OVERRIDE_TYPES)

#: the valid range of each number an override can set: (low, high), inclusive. A reward scale past 1e6 or
#: an entropic eps below 1e-4 gives non-finite rewards or plans that never meet their marginals in float32.
RANGES: dict[str, tuple[float, float]] = {
    "scale": (1e-6, 1e6), "beta": (1e-6, 1e4), "eps": (1e-4, 1e3), "tol": (1e-9, 1.0),
    "top_k": (1, 10**6), "num_demos": (1, 10**6), "update_every": (1, 10**9), "subsample": (1, 10**6),
    "max_iter": (1, 10**7), "sync_steps": (0, 10**9), "mask_width": (0, 10**6), "context": (1, 1000),
    "tau_a": (0.0, 1e6), "tau_b": (0.0, 1e6), "omega": (1.0, 1.99),
}
#: overrides whose value may be None (the solver's default, or a hard marginal constraint for tau_a / tau_b)
_NULLABLE = ("eps", "num_demos", "subsample", "max_iter", "tol", "tau_a", "tau_b", "omega")

_CHOICES = {
    "preprocessor": PREPROCESSORS,
    "cost": tuple(COSTS),
    "solver": SOLVERS,
    "squash": SQUASHES,
    "aggregate": AGGREGATES,
    "eps_mode": EPS_MODES,
    "embedding": EMBEDDINGS,
    "mask": MASKS,
    "reward_norm": REWARD_NORMS,
    "subsample_offset": SUBSAMPLE_OFFSETS,
    "tcn_arch": TCN_ARCHS,
}


def preset_defaults(preset: str, *, pixels: bool, setting: str | None = None) -> dict[str, Any]:
    """The resolved Table 1 / Table 2 choices of ``preset`` for states or pixels."""
    if preset not in PRESETS:
        raise RewarderInputError(f"unknown preset {preset!r}{did_you_mean(preset, PRESETS)}; valid: {', '.join(PRESETS)}")
    setting = setting or ("pixels" if pixels else "states")
    if setting not in SCALES:
        raise RewarderInputError(f"unknown setting {setting!r}; valid: {', '.join(SCALES)}")
    common = dict(scale=SCALES[setting], beta=5.0, eps=None, top_k=1, num_demos=None, update_every=1,
                  subsample=None, max_iter=None, tol=None, squash="linear", eps_mode="absolute", embedding="conv",
                  sync_steps=0, mask="none", mask_width=TEMPORAL_OT_MASK_K, context=1,
                  tau_a=None, tau_b=None, reward_norm="none",
                  subsample_offset="first", omega=None, tcn_arch="nature" if setting == "atari" else "drqv2",
                  warm_start=setting == "atari")  # measured: docs/benchmarks/rewarder.md (2026-12-24)
    if preset in ("temporal_ot", "orca", "min_distance", "segment_matching"):
        out = {**common, "preprocessor": "target_encoder" if pixels else "agent_standardize", "cost": "cosine",
               "aggregate": "argmax"}
        if pixels and setting != "atari":
            out.update(embedding="trunk", sync_steps=ROT_SYNC_STEPS)
        if preset == "temporal_ot":
            out.update(solver="sinkhorn_log", mask="band", mask_width=TEMPORAL_OT_MASK_K, context=CONTEXT_NUM,
                       reward_norm="auto", max_iter=TEMPORAL_OT_ITERS)
        elif preset == "orca":
            out.update(solver="orca", eps=1.0, subsample=ORCA_SUBSAMPLE, context=CONTEXT_NUM, reward_norm="running")
        elif preset == "min_distance":
            out.update(solver="nearest", aggregate="concat", subsample=1)
        else:
            out.update(solver="nearest", mask="band", mask_width=10)
        return out
    if preset == "otr":
        # OTR as its authors label D4RL: raw observations, the cosine cost, plain log-domain Sinkhorn for
        # 100 iterations at eps 0.01 (ott's lse-mode iteration, which ends on a row update: every agent step
        # carries its 1/T), exp(-beta T / d c) squashing, the demo whose rewards sum highest
        out = {**common, "preprocessor": "target_encoder" if pixels else "identity", "cost": "cosine",
               "solver": "sinkhorn_log", "eps": 0.01, "max_iter": OTR_ITERS, "tol": 1e-9, "squash": "exp_atom",
               "scale": 5.0, "beta": 5.0, "aggregate": "topk_reward", "top_k": 1}
        if pixels and setting != "atari":
            out.update(embedding="trunk", sync_steps=ROT_SYNC_STEPS)
        return out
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
        if value is None and name in _NULLABLE:
            resolved[name] = None
            continue
        if name in _CHOICES and value not in _CHOICES[name]:
            raise RewarderInputError(f"unknown {name} {value!r}; valid: {', '.join(_CHOICES[name])}")
        if name == "sync_steps" and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
            raise RewarderInputError(f"sync_steps must be an integer >= 0 (0: every update_every episodes), got {value!r}")
        if name in ("mask_width", "context") and (isinstance(value, bool) or not isinstance(value, int)):
            raise RewarderInputError(f"{name} must be an integer, got {value!r}")
        if name in ("tau_a", "tau_b"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RewarderInputError(f"{name} must be a number >= 0 (or None: a hard marginal), got {value!r}")
            value = float(value)
        if name in ("top_k", "num_demos", "update_every", "subsample", "max_iter"):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise RewarderInputError(f"{name} must be an integer >= 1, got {value!r}")
        if name == "warm_start" and not isinstance(value, bool):
            raise RewarderInputError(f"warm_start must be True or False, got {value!r}")
        if name == "omega" and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise RewarderInputError(f"omega must be a number in [1, 2) (1: plain Sinkhorn), got {value!r}")
        if name in ("scale", "beta", "eps", "tol", "omega"):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise RewarderInputError(f"{name} must be a positive number, got {value!r}")
            value = float(value)
        if name in RANGES and not RANGES[name][0] <= value <= RANGES[name][1]:
            lo, hi = RANGES[name]
            hint = " (for a near-exact plan use solver=emd)" if name == "eps" and value < lo else ""
            raise RewarderInputError(f"{name} must be in [{lo:g}, {hi:g}], got {value!r}{hint}")
        resolved[name] = value
    _check_combination(resolved, overrides)
    if resolved["eps_mode"] == "relative" and resolved["solver"] != "sinkhorn":
        raise RewarderInputError(f"eps_mode='relative' applies to solver='sinkhorn', not {resolved['solver']!r}")
    if "top_k" in overrides and resolved["aggregate"] not in ("topk", "topk_reward"):
        raise RewarderInputError(f"top_k only applies to aggregate='topk' or 'topk_reward', but aggregate is "
                                 f"{resolved['aggregate']!r}")
    if resolved["solver"] in GROMOV_SOLVERS and resolved["aggregate"] == "concat":
        raise RewarderInputError("aggregate='concat' mixes demos into one measure; use mean, argmax or topk with Gromov solvers")
    return resolved


def _check_combination(r: dict[str, Any], overrides: dict[str, Any]) -> None:
    """Choices that only apply to some parts: say which, rather than ignore them."""
    solver = r["solver"]
    if r["mask"] == "band" and solver not in MASK_SOLVERS:
        raise RewarderInputError(f"mask='band' applies to the solvers {', '.join(MASK_SOLVERS)}, not {solver!r}")
    if "mask_width" in overrides and r["mask"] != "band":
        raise RewarderInputError("mask_width only applies with mask='band'")
    if r["context"] > 1 and solver in GROMOV_SOLVERS:
        raise RewarderInputError(f"context > 1 is a cost between two trajectories' steps; the Gromov solver "
                                 f"{solver!r} compares each trajectory with itself")
    if r["omega"] is not None and (solver != "sinkhorn" or r["tau_a"] is not None or r["tau_b"] is not None):
        raise RewarderInputError(f"omega (over-relaxation) applies to the balanced solver='sinkhorn', not {solver!r}"
                                 + (" with tau_a / tau_b" if solver == "sinkhorn" else ""))
    if (r["tau_a"] is not None or r["tau_b"] is not None) and solver != "sinkhorn":
        raise RewarderInputError(f"tau_a / tau_b (unbalanced OT) apply to solver='sinkhorn', not {solver!r}")
    if r["reward_norm"] == "per_step" and (r["squash"] != "linear" or solver == "orca"):
        raise RewarderInputError("reward_norm='per_step' removes the 1/T mass of Eq. (5) and applies to the linear "
                                 "squash of a plan; the exp squash already rescales by T, and ORCA's coverage has no mass")
    if r["subsample_offset"] != "first" and r["aggregate"] != "concat":
        raise RewarderInputError("subsample_offset applies to aggregate='concat' (PWIL's subsampled demos)")
    if "warm_start" in overrides and r["warm_start"] and solver != "sinkhorn":
        raise RewarderInputError(f"warm_start applies to solver='sinkhorn' (its column potentials), not {solver!r}")
    if "tcn_arch" in overrides and r["preprocessor"] != "tcn_encoder":
        raise RewarderInputError(f"tcn_arch applies to preprocessor='tcn_encoder', not {r['preprocessor']!r}")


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
        preset: otil, pwil, sil, gwil or gdtw (Table 1), or temporal_ot, orca,
            min_distance, segment_matching (newer work, module doc).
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
    arrays = demo_arrays(demos)
    if setting is None:  # a loaded demo set knows its environment: Atari frames get Atari's scale, not DMC's
        meta = getattr(demos, "meta", None)
        if isinstance(meta, dict) and str(meta.get("env_id", "")).startswith("atari:"):
            setting = "atari"
    resolved = resolve_config(preset, pixels=arrays[0].ndim == 4, setting=setting, overrides=overrides)
    n_demos = min(len(arrays), resolved["num_demos"] or len(arrays))
    if resolved["aggregate"] in ("topk", "topk_reward") and resolved["top_k"] > n_demos:  # top-3 of 2: the top 2
        import warnings

        given = "top_k" in overrides
        warnings.warn(f"top_k={resolved['top_k']} ({'given' if given else f'the {preset} preset'}) is more than the "
                      f"{n_demos} demos: using top_k={n_demos}", UserWarning, stacklevel=2)
        resolved["top_k"] = n_demos
    config = RewarderConfig(preset=preset, overrides=tuple(sorted(overrides)), **resolved)
    return Rewarder(config=config, demos=arrays, encoder=encoder, device=device, seed=seed)
