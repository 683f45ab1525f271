"""Exact optimal transport (the linear program of Eq. (1) / Eq. (4)).

    P* = argmin_{P >= 0, P 1 = a, P^T 1 = b} <C, P>

For two uniform measures of the same size the optimum is a permutation matrix
scaled by 1/n (Birkhoff-von Neumann), found by the Jonker-Volgenant assignment
solver of ``scipy.optimize.linear_sum_assignment`` in O(n^3) with a small
constant; otherwise POT's network simplex (``ot.emd``) solves the general
program. Both run in compiled code; batch elements are solved one by one.
``assignment=False`` takes the network simplex for square uniform problems too,
as `otil.ot.gw` does: on Gromov-Wasserstein's conditional-gradient directions the
assignment's time varies 10x between problems of one size and the simplex's far
less (1.15-1.24x faster over six GW solves, in two runs), while on cost matrices between
trajectories neither wins everywhere (``benchmarks/emd_solvers.py``,
docs/benchmarks/exact_solvers.md).
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np
import ot as pot
import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from otil.ot._common import SolverInfo, marginal_error, numpy_weights, plan_value, prepare


def _is_uniform_square(a: np.ndarray, b: np.ndarray) -> bool:
    n = a.shape[0]
    return n == b.shape[0] and np.allclose(a, 1.0 / n, rtol=1e-6, atol=0) and np.allclose(b, 1.0 / n, rtol=1e-6, atol=0)


def _emd_one(C: np.ndarray, a: np.ndarray, b: np.ndarray, assignment: bool = True) -> np.ndarray:
    if assignment and _is_uniform_square(a, b):
        rows, cols = linear_sum_assignment(C)
        P = np.zeros_like(C)
        P[rows, cols] = 1.0 / C.shape[0]
        return P
    # Drop padding before the network simplex: smaller problem, same optimum.
    ia, ib = np.flatnonzero(a > 0), np.flatnonzero(b > 0)
    sub = pot.emd(a[ia], b[ib], np.ascontiguousarray(C[np.ix_(ia, ib)]), numItermax=10_000_000)
    P = np.zeros_like(C)
    P[np.ix_(ia, ib)] = sub
    return P


@overload
def emd(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, assignment: bool = ..., return_info: Literal[False] = ...) -> Tensor: ...
@overload
def emd(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, assignment: bool = ..., return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def emd(C: Tensor, a: Tensor | None = None, b: Tensor | None = None, *, assignment: bool = True,
        return_info: bool = False) -> Tensor | tuple[Tensor, SolverInfo]:
    """Exact OT plan for a batch of costs ``(..., n, m)``; weights as in `sinkhorn`.

    Solved in float64, one batch element at a time; returned in ``C``'s dtype
    and device. ``assignment``: square uniform problems by the assignment solver
    (default) or, when False, by the network simplex as every other problem (the
    module doc says when each is faster); the optimum is the same.
    """
    C, Cb, ab, bb, batch = prepare(C, a, b)
    an, bn = numpy_weights(ab, bb)
    # One batch element at a time in float64: memory stays at C plus the plan.
    Pb = torch.zeros(Cb.shape, dtype=C.dtype)
    for i in range(Cb.shape[0]):
        Pb[i] = torch.from_numpy(_emd_one(Cb[i].detach().cpu().double().numpy(), an[i], bn[i], assignment))
    P = Pb.to(device=C.device).reshape(C.shape)
    if not return_info:
        return P
    err = marginal_error(Pb, torch.from_numpy(an), torch.from_numpy(bn))
    info = SolverInfo(
        iterations=1,
        marginal_error=err.to(dtype=C.dtype, device=C.device).reshape(batch),
        converged=True,
        value=plan_value(C, P),
    )
    return P, info
