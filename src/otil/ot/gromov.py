"""Gromov-Wasserstein optimal transport (Peyre, Cuturi & Solomon 2016), square loss.

Compares measures living in different spaces through their intra-space costs
C1 (n x n) and C2 (m x m):

    GW(C1, C2) = min_{P in M(a, b)} E(P),
    E(P) = sum_ijkl (C1_ik - C2_jl)^2 P_ij P_kl = <L(P), P>,

with L(P) = (C1^2 a) 1^T + 1 (C2^2 b)^T - 2 C1 P C2 for symmetric costs on the
coupling set M(a, b). The reward of Eq. (6) is r_i = -sum_j L(P*)_ij P*_ij.

- ``eps=None`` (default): conditional gradient (Frank-Wolfe) as POT's
  ``ot.gromov.gromov_wasserstein``: start from a b^T, take the exact-OT
  direction for the gradient 2 L(P), and step with the exact line search of
  the quadratic objective.
- ``eps > 0``: entropic GW by projected mirror descent (Peyre et al. 2016),
  P <- Sinkhorn(2 L(P), eps), as POT's ``entropic_gromov_wasserstein``.

GW is non-convex: both return a stationary point, which depends on the start.
Costs are assumed symmetric (every cost of [`otil.rewards`][otil.rewards] is).
"""

from __future__ import annotations

from typing import Literal, overload

import torch
from torch import Tensor

from otil.ot._common import OTInputError, SolverInfo, marginal_error
from otil.ot.dtw import gromov_inputs, quadratic_tensor
from otil.ot.emd import emd
from otil.ot.sinkhorn import sinkhorn


def gw_energy(C1: Tensor, C2: Tensor, P: Tensor) -> Tensor:
    """E(P) = sum_ijkl (C1_ik - C2_jl)^2 P_ij P_kl, batched."""
    return (quadratic_tensor(C1, C2, P) * P).sum((-2, -1))


def _line_search(CDC: Tensor, G: Tensor, D: Tensor, L: Tensor) -> Tensor:
    """argmin_{t in [0, 1]} E(G + t D) for a feasible direction D (marginals of D are 0), given CDC = C1 D C2.

    E(G + tD) = E(G) + t (<L(G), D> - 2 <C1 D C2, G>) - 2 t^2 <C1 D C2, D>,
    since the linear part of L depends on the marginals only.
    """
    quad = -2.0 * (CDC * D).sum((-2, -1))
    lin = (L * D).sum((-2, -1)) - 2.0 * (CDC * G).sum((-2, -1))
    t_vertex = (-lin / (2.0 * quad)).clamp(0.0, 1.0)
    t_end = torch.where(quad + lin < 0, torch.ones_like(lin), torch.zeros_like(lin))
    return torch.where(quad > 0, t_vertex, t_end)


@overload
def gw(C1: Tensor, C2: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float | None = ..., max_iter: int = ..., tol: float = ..., return_info: Literal[False] = ...) -> Tensor: ...
@overload
def gw(C1: Tensor, C2: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float | None = ..., max_iter: int = ..., tol: float = ..., return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def gw(
    C1: Tensor,
    C2: Tensor,
    a: Tensor | None = None,
    b: Tensor | None = None,
    *,
    eps: float | None = None,
    max_iter: int = 100,
    tol: float = 1e-9,
    return_info: bool = False,
) -> Tensor | tuple[Tensor, SolverInfo]:
    """Gromov-Wasserstein coupling between intra-costs C1 ``(..., n, n)`` and C2 ``(..., m, m)``.

    Batch dims broadcast; weights as in [`otil.ot.sinkhorn`][otil.ot.sinkhorn]. Solved in
    float64, returned in C1's dtype. ``tol`` bounds the relative or absolute
    energy change (conditional gradient, as POT's tol_rel / tol_abs) or the
    L1 change of the plan (entropic).
    """
    if eps is not None and not (isinstance(eps, (int, float)) and eps > 0):
        raise OTInputError(f"eps must be None (exact) or a positive number, got {eps!r}")
    C1, C2, a, b, batch, out_dtype = gromov_inputs(C1, C2, a, b)
    G = a.unsqueeze(-1) * b.unsqueeze(-2)
    L = quadratic_tensor(C1, C2, G)
    energy = (L * G).sum((-2, -1))
    it = 0
    for it in range(1, max_iter + 1):
        if eps is None:
            D = emd(2.0 * L, a, b, assignment=False) - G  # the network simplex: faster here (emd's doc)
            CDC = C1 @ D @ C2
            t = _line_search(CDC, G, D, L)[..., None, None]
            G = G + t * D
            # L(G + tD) = L(G) - 2t C1 D C2: D has zero marginals, so only L's product term moves. The one
            # product per iteration (the line search's) serves both; POT's loop computes two.
            L = L - 2.0 * t * CDC
            new = (L * G).sum((-2, -1))
            delta = (energy - new).abs()
            done = ((delta <= tol * new.abs()) | (delta <= tol)).all()
        else:
            G_new = sinkhorn(2.0 * L, a, b, eps=eps, tol=1e-9, max_iter=10_000, warn=False)  # an inner step
            done = ((G_new - G).abs().sum((-2, -1)) <= tol).all()
            G = G_new
            L = quadratic_tensor(C1, C2, G)
            new = (L * G).sum((-2, -1))
        energy = new
        if done:
            break
    P = G.to(out_dtype)
    if not return_info:
        return P
    info = SolverInfo(
        iterations=it,
        marginal_error=marginal_error(G, a, b).to(out_dtype),
        converged=bool(done) if max_iter else False,
        value=energy.to(out_dtype),
    )
    return P, info
