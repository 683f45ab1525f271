"""The paper's experiments as named suites (``otil sweep --suite NAME``).

A suite is a grid: tasks (each with a frame budget) x variants (a method plus
rewarder overrides, with the label its figure uses) x seeds. The main results
compare methods (Figures 4-6); each ablation keeps OTIL and changes one module
of Figure 1 (Figures 7-12), so its variants are OTIL with one override.

Seeds follow Section 4.1: 10 per configuration on DeepMind Control, 5 on Atari.
The paper's text names cartpole swingup, cheetah run, acrobot, quadruped and
humanoid, and does not list per-task budgets; the other tasks and every
budget here are our choices (the usual DMC easy / medium / hard split of
DrQ-v2 and ROT). Shrink any suite with ``--tasks``, ``--frames`` and ``--seeds``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Variant:
    """One line of a figure: a method and the rewarder overrides that make it."""

    label: str
    method: str = "otil"
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Suite:
    """A figure of the paper as a grid of ``otil train`` runs."""

    name: str
    figure: str
    description: str
    obs: str
    tasks: dict[str, int]
    """environment id -> frame budget"""
    variants: tuple[Variant, ...]
    seeds: int


_STATE_TASKS = {
    "dmc:cartpole_swingup": 500_000, "dmc:finger_spin": 1_000_000, "dmc:walker_walk": 1_000_000,
    "dmc:cheetah_run": 1_000_000, "dmc:hopper_hop": 2_000_000, "dmc:quadruped_run": 2_000_000,
    "dmc:humanoid_stand": 3_000_000, "dmc:humanoid_walk": 3_000_000,
}
_PIXEL_TASKS = {
    "dmc:cartpole_swingup": 500_000, "dmc:finger_spin": 1_000_000, "dmc:walker_walk": 1_000_000,
    "dmc:cheetah_run": 1_000_000, "dmc:acrobot_swingup": 2_000_000, "dmc:hopper_hop": 2_000_000,
    "dmc:quadruped_run": 2_000_000, "dmc:reacher_hard": 1_000_000,
}
_ATARI_TASKS = {"atari:Pong": 10_000_000, "atari:Breakout": 10_000_000}
# The ablations ran from states (Figures 7, 8, 10-12) or pixels (Figure 9) on a few tasks each;
# acrobot is where Figure 11's top-k matters.
_ABLATION_STATES = {"dmc:cartpole_swingup": 500_000, "dmc:acrobot_swingup": 1_000_000,
                    "dmc:walker_walk": 1_000_000, "dmc:cheetah_run": 1_000_000}
#: the budgets of the rewards comparison (cartpole at action repeat 8 in benchmarks/rewards.py)
_REWARD_TASKS = {"dmc:cartpole_swingup": 100_000, "dmc:walker_walk": 300_000, "dmc:cheetah_run": 500_000}
_ABLATION_PIXELS = {"dmc:cartpole_swingup": 500_000, "dmc:walker_walk": 1_000_000, "dmc:cheetah_run": 1_000_000}

SUITES: dict[str, Suite] = {s.name: s for s in (
    Suite("states", "Figure 4", "OTIL against SIL, DAC and PWIL from states (SAC backbone)", "states", _STATE_TASKS,
          (Variant("otil", "otil"), Variant("sil", "sil"), Variant("dac", "dac"), Variant("pwil", "pwil")), 10),
    Suite("pixels", "Figure 5", "OTIL against SIL and DAC from pixels (DrQ-v2 backbone)", "pixels", _PIXEL_TASKS,
          (Variant("otil", "otil"), Variant("sil", "sil"), Variant("dac", "dac")), 10),
    Suite("atari", "Figure 6", "OTIL against DAC on Atari (DQN backbone)", "pixels", _ATARI_TASKS,
          (Variant("otil", "otil"), Variant("dac", "dac")), 5),
    Suite("cost", "Figure 7", "OTIL with the cosine and the Euclidean cost", "states", _ABLATION_STATES,
          (Variant("cosine", overrides={"cost": "cosine"}), Variant("euclidean", overrides={"cost": "euclidean"})), 10),
    Suite("preprocessing", "Figure 8", "OTIL from states with each preprocessor f_phi", "states", _ABLATION_STATES,
          (Variant("identity", overrides={"preprocessor": "identity"}),
           Variant("discriminator", overrides={"preprocessor": "discriminator"}),
           Variant("expert standardize", overrides={"preprocessor": "expert_standardize"}),
           Variant("agent standardize", overrides={"preprocessor": "agent_standardize"})), 10),
    Suite("pixel-encoding", "Figure 9", "OTIL from pixels with each observation encoder", "pixels", _ABLATION_PIXELS,
          (Variant("disc.", overrides={"preprocessor": "discriminator"}),
           Variant("no target net.", overrides={"preprocessor": "encoder"}),
           Variant("target net.", overrides={"preprocessor": "target_encoder"}),
           Variant("random", overrides={"preprocessor": "random_encoder"})), 10),
    Suite("solver", "Figure 10", "OTIL with each alignment: Soft-DTW, identity, EMD, Sinkhorn", "states", _ABLATION_STATES,
          (Variant("soft-dtw", overrides={"solver": "soft_dtw"}), Variant("identity", overrides={"solver": "identity"}),
           Variant("emd", overrides={"solver": "emd"}), Variant("sinkhorn", overrides={"solver": "sinkhorn"})), 10),
    Suite("top-k", "Figure 11", "OTIL with k = 1, 2, 3, 5, 10 in the top-k aggregate (10 demos: k=10 is the mean)",
          "states", _ABLATION_STATES, tuple(Variant(f"k={k}", overrides={"top_k": k}) for k in (1, 2, 3, 5, 10)), 10),
    Suite("squashing", "Figure 12", "OTIL with linear and exponential reward squashing", "states", _ABLATION_STATES,
          (Variant("linear", overrides={"squash": "linear"}), Variant("exp", overrides={"squash": "exp"})), 10),
    Suite("rewards", "beyond the paper", "every reward from states: the paper's presets, DAC, the newer presets, and "
          "OTIL / PWIL with one new part (benchmarks/rewards.py runs it beside the true reward)", "states", _REWARD_TASKS,
          (*(Variant(m, m) for m in ("otil", "pwil", "sil", "gwil", "gdtw", "dac", "temporal_ot", "orca", "min_distance",
                                     "segment_matching")),
           Variant("otil per-step", "otil", {"reward_norm": "per_step"}), Variant("otil auto", "otil", {"reward_norm": "auto"}),
           Variant("otil scale 30", "otil", {"scale": 30.0}),
           Variant("pwil official", "pwil", {"subsample_offset": "random"})), 3),
)}


def suite_cells(name: str, *, tasks: list[str] | None = None, frames: int | None = None,
                seeds: int | list[int] | None = None) -> list[tuple[dict[str, Any], str]]:
    """The cells of suite ``name`` as (partial ``otil train`` parameters, figure label).

    ``tasks`` keeps only those environments (they must be in the suite, or any
    ``dmc:``/``atari:`` id to run the suite elsewhere); ``frames`` replaces every
    budget; ``seeds`` is a count (0..n-1) or a list.
    """
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; valid: {', '.join(SUITES)}")
    suite = SUITES[name]
    chosen = dict(suite.tasks)
    if tasks:
        chosen = {t: suite.tasks.get(t, max(suite.tasks.values())) for t in tasks}
    if seeds is None:
        seed_list = list(range(suite.seeds))
    elif isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"--seeds must be >= 1, got {seeds}")
        seed_list = list(range(seeds))
    else:
        seed_list = list(seeds)
    cells = []
    for env_id, budget in chosen.items():
        for v in suite.variants:
            for seed in seed_list:
                params = {"env_id": env_id, "obs": suite.obs, "method": v.method, "seed": seed,
                          "frames": frames or budget, "reward_overrides": dict(v.overrides)}
                cells.append((params, v.label))
    return cells
