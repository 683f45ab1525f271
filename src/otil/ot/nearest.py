"""Nearest-neighbour alignment: OT with the demo's marginal dropped.

Each agent atom sends all its mass a_i to its cheapest allowed demo atom:

    P_ij = a_i * [j = argmin_{j' : b_j' > 0, mask_ij'} C_ij'],

the solution of the semi-relaxed problem min_{P >= 0, P 1 = a} <C, P> (no
constraint on P^T 1). With the rewarder's Eq. (5) this is the
optimisation-free **Minimum-Distance** reward of Dong, Omori and Ross (2025,
"Is Optimal Transport Necessary for Inverse Reinforcement Learning?",
arXiv:2506.06793, Sec. 4.1): r_i = -a_i min_j c(x_i, e_j), the distance to
the nearest expert state, whatever its time. Restricted to a band
([`otil.ot.masks.band_mask`][otil.ot.masks.band_mask]) it is their **Segment-Matching** reward
(Sec. 4.2): agent step i is matched to the nearest state of the demo segment
at the same relative time, i/n ~ j/m, of half-width k steps. Either costs one
pass over C: linear in the number of demo steps per agent step.

Ties go to the earliest demo step. ``marginal_error`` reports the (unmet)
column marginal |P^T 1 - b|_1, for information; the solve always "converges".
"""

from __future__ import annotations

from typing import Literal, overload

import torch
from torch import Tensor

from otil.ot._common import SolverInfo, marginal_error, plan_value, prepare
from otil.ot.masks import check_mask, check_mask_support


@overload
def nearest(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, mask: Tensor | None = ...,
            return_info: Literal[False] = ...) -> Tensor: ...
@overload
def nearest(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, mask: Tensor | None = ...,
            return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def nearest(C: Tensor, a: Tensor | None = None, b: Tensor | None = None, *, mask: Tensor | None = None,
            return_info: bool = False) -> Tensor | tuple[Tensor, SolverInfo]:
    """Nearest-neighbour plan (module doc) for a batch of costs ``(..., n, m)``.

    Args:
        C: costs ``(..., n, m)``.
        a: agent weights ``(..., n)``; uniform when None.
        b: demo weights ``(..., m)``: only atoms with weight > 0 (not padding) can be chosen; their values
            are otherwise unused.
        mask: optional boolean ``(..., n, m)``: only True entries can be chosen (Segment-Matching's band).
    """
    C, Cb, ab, bb, batch = prepare(C, a, b)
    allowed = (bb > 0).unsqueeze(-2).expand(Cb.shape)
    maskb = check_mask(mask, C)
    if maskb is not None:
        allowed = allowed & maskb.reshape(Cb.shape)
        check_mask_support(allowed, ab, torch.zeros_like(bb))  # rows need a partner; columns need none
    big = torch.finfo(Cb.dtype).max
    j = Cb.masked_fill(~allowed, big).argmin(-1)  # (B, n); first minimum on ties
    P = torch.zeros_like(Cb).scatter_(-1, j.unsqueeze(-1), ab.unsqueeze(-1)).reshape(C.shape)
    if not return_info:
        return P
    err = marginal_error(P.reshape(Cb.shape), ab, bb).reshape(batch)
    return P, SolverInfo(iterations=0, marginal_error=err, converged=True, value=plan_value(C, P))
