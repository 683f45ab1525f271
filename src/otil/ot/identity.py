"""Time-index alignment (the "identity" solver of Figure 10).

Step t of one trajectory is aligned with step t of the other. When lengths
differ, the shorter trajectory is padded with its last frame: with
L = max(n, m), i(t) = min(t, n - 1), j(t) = min(t, m - 1),

    P_{i(t), j(t)} += 1 / L   for t = 0 .. L - 1,

a coupling of unit mass. If the agent is shorter, its last step is aligned
with every remaining expert step; if the expert is shorter, every remaining
agent step is aligned with the expert's last frame. Lengths come from the
weights (zeros only as trailing padding); the weights' values are otherwise
ignored, as time alignment has no notion of mass.
"""

from __future__ import annotations

from typing import Literal, overload

import torch
from torch import Tensor

from otil.ot._common import SolverInfo, lengths_from_weights, plan_value, prepare


@overload
def identity(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, return_info: Literal[False] = ...) -> Tensor: ...
@overload
def identity(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def identity(C: Tensor, a: Tensor | None = None, b: Tensor | None = None, *, return_info: bool = False) -> Tensor | tuple[Tensor, SolverInfo]:
    """Time-index alignment matrix for a batch of costs ``(..., n, m)``."""
    C, Cb, ab, bb, batch = prepare(C, a, b)
    ns = lengths_from_weights(ab, "a").tolist()
    ms = lengths_from_weights(bb, "b").tolist()
    P = torch.zeros_like(Cb)
    for k, (n, m) in enumerate(zip(ns, ms)):
        L = max(n, m)
        t = torch.arange(L, device=C.device)
        P[k].index_put_((t.clamp(max=n - 1), t.clamp(max=m - 1)), torch.full((L,), 1.0 / L, dtype=C.dtype, device=C.device), accumulate=True)
    P = P.reshape(C.shape)
    if not return_info:
        return P
    zero = torch.zeros(batch, dtype=C.dtype, device=C.device)
    return P, SolverInfo(iterations=0, marginal_error=zero, converged=True, value=plan_value(C, P))
