"""PWIL's greedy primal coupling (Dadashi et al. 2021, Algorithm 1).

Agent atoms arrive in time order, each with mass a_i. Atom i repeatedly takes
mass from the expert atom j of least cost C_ij that still has mass left, as
much as both can give, until its own mass is spent:

    P_ij = min(remaining_i, remaining_j)   for j in increasing C_ij.

The result is a coupling (P 1 = a, P^T 1 = b) that is generally not optimal
but is *online*: the reward of step i depends only on steps <= i, which is
what lets PWIL reward each step as it happens. The reward of Eq. (5) is then
-sum_j C_ij P_ij, PWIL's per-step cost.

The loop over agent steps is sequential by nature; every other dimension
(batch of demos, expert atoms) is vectorised, so a step costs a few masked
argmins over (B, m) instead of PWIL's per-atom Python loop.
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np
import torch
from torch import Tensor

from otil.ot._common import SolverInfo, marginal_error, numpy_weights, plan_value, prepare


def greedy_plan_numpy(C: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The greedy coupling for a batch ``C (B, n, m)``, vectorised over B.

    Masses are tracked in float64; the plan has C's dtype. Rows of C are read
    one at a time, so no float64 copy of C is made (memory: C and P only).
    """
    B, n, m = C.shape
    P = np.zeros(C.shape, dtype=C.dtype)
    left_b = b.astype(np.float64)
    rows = np.arange(B)
    tiny = 1e-15
    for i in range(n):
        need = a[:, i].copy()
        Ci = C[:, i, :].astype(np.float64)
        while True:
            active = need > tiny
            if not active.any():
                break
            cost = np.where(left_b > tiny, Ci, np.inf)
            j = cost.argmin(-1)
            give = np.minimum(need, left_b[rows, j])
            give = np.where(active & np.isfinite(cost[rows, j]), give, 0.0)
            if not (give > 0).any():
                break  # rounding left a sliver of mass with nowhere to go
            P[rows, i, j] += give
            left_b[rows, j] -= give
            need -= give
    return P


@overload
def greedy(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, return_info: Literal[False] = ...) -> Tensor: ...
@overload
def greedy(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def greedy(C: Tensor, a: Tensor | None = None, b: Tensor | None = None, *, return_info: bool = False) -> Tensor | tuple[Tensor, SolverInfo]:
    """PWIL's greedy coupling for a batch of costs ``(..., n, m)``.

    Rows are visited in index order (time order of the agent trajectory).
    Masses are tracked in float64; the plan has ``C``'s dtype and device.
    """
    C, Cb, ab, bb, batch = prepare(C, a, b)
    an, bn = numpy_weights(ab, bb)
    Pn = torch.from_numpy(greedy_plan_numpy(Cb.detach().cpu().numpy(), an, bn))
    P = Pn.to(device=C.device).reshape(C.shape)
    if not return_info:
        return P
    err = marginal_error(Pn, torch.from_numpy(an), torch.from_numpy(bn))
    info = SolverInfo(iterations=Cb.shape[-2], marginal_error=err.to(dtype=C.dtype, device=C.device).reshape(batch),
                      converged=True, value=plan_value(C, P))
    return P, info
