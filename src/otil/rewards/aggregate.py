"""Aggregation of the rewards given by N demonstrations (Section 3, "Aggregation").

Input: per-demo rewards R of shape (N, T) and per-demo OT costs (N,) (the
objective each solve reached: <C, P*> or the GW/GDTW energy).

- ``mean``: Eq. (7), r_t = (1/N) sum_n R_nt (SIL).
- ``argmax``: the rewards of the closest demo (smallest OT cost).
- ``topk``: Eq. (12), the mean over the K closest demos (OTIL).
- ``topk_reward``: the mean over the K demos whose squashed rewards sum highest (OTR's ``aggregate_top_k``,
  which ranks by the episode's reward, not by the OT cost; with the exp squashing the two orders can
  differ, as exp(-c) rewards a demo matched closely on some steps over one matched evenly).
- ``concat``: PWIL's choice; it acts *before* solving (the demos are
  concatenated and subsampled into one expert trajectory, see
  `concat_demos`), so here N = 1 and it is the identity.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

AGGREGATES = ("mean", "argmax", "topk", "topk_reward", "concat")


def aggregate(R: Tensor, costs: Tensor, *, kind: str, top_k: int) -> tuple[Tensor, list[int]]:
    """Combine per-demo rewards; returns (rewards (T,), indices of the demos used)."""
    N = R.shape[0]
    if kind in ("mean", "concat"):
        return R.mean(0), list(range(N))
    k = 1 if kind == "argmax" else top_k
    key = -R.sum(-1) if kind == "topk_reward" else costs  # highest reward first, or lowest cost
    # stable sort: ties go to the earlier demo
    order = torch.sort(key, stable=True).indices[:k]
    return R[order].mean(0), [int(i) for i in order]


#: where each demo's subsampling starts: its first step (the paper), or a random offset in [0, stride) per demo
SUBSAMPLE_OFFSETS = ("first", "random")


def concat_demos(demos: list[np.ndarray], *, stride: int, offsets: list[int] | None = None) -> np.ndarray:
    """PWIL's expert measure: every ``stride``-th step of each demo, concatenated.

    The default stride N (the number of demos) subsamples the concatenation to
    about one trajectory's length, "the same shape as a single agent
    trajectory" (Section 3). Each demo keeps its first observation unless
    ``offsets`` gives where each demo's subsampling starts: the official PWIL
    (google-research/pwil, ``filter_demonstrations``) starts each demo at a
    random offset in [0, stride), so the N demos do not all contribute their
    (similar) initial states, which otherwise reward an agent that stays near
    the start.
    """
    offsets = offsets or [0] * len(demos)
    return np.concatenate([np.asarray(d)[o::stride] for d, o in zip(demos, offsets)])
