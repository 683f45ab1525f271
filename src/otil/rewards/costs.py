"""Ground costs c(x, y) between embedded observations (Section 3, "Cost").

All functions take x ``(..., n, d)`` and y ``(..., m, d)`` (batch dims
broadcast) and return ``(..., n, m)``, written into ``out`` when one is given
(a contiguous tensor of that shape, which a caller reuses across calls). None of them returns NaN: a zero-norm
vector has cosine cost 1 to every non-zero vector (orthogonal to it) and 0 to
another zero vector (the same point: a constant trajectory standardised by its
own statistics matches constant demos), and the euclidean distances are
clamped at 0 before the square root.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

_NORM_EPS = 1e-8


def cosine(x: Tensor, y: Tensor, out: Tensor | None = None) -> Tensor:
    """Eq. (8): C_ij = 1 - <x_i, y_j> / (|x_i| |y_j|), in [0, 2]."""
    nx, ny = x.norm(dim=-1, keepdim=True), y.norm(dim=-1, keepdim=True)
    xn, yn = x / nx.clamp(min=_NORM_EPS), y / ny.clamp(min=_NORM_EPS)
    # 1 - <xn, yn> in the product's own pass (baddbmm's beta * 1 + alpha * x y^T), then one clamp: measured
    # 2.3x faster than a product followed by negate, add and clamp (10 x 500 x 500, one thread, Intel Xeon);
    # on the 2-core AMD EPYC into a reused 500 x 500 buffer, 176 us against 204 us
    bx, by = xn.shape[:-2], yn.shape[:-2]
    batch = bx if bx == by else torch.broadcast_shapes(bx, by)  # (a Python-level function: 6 us a call)
    (n, d), m = xn.shape[-2:], yn.shape[-2]
    xb, yb = xn.expand(*batch, n, d).reshape(-1, n, d), yn.expand(*batch, m, d).reshape(-1, m, d)
    one = torch.ones((1, 1, 1), dtype=xb.dtype, device=x.device)
    flat = None if out is None else out.view(-1, n, m)
    C = torch.baddbmm(one, xb, yb.transpose(-1, -2), alpha=-1.0, out=flat).clamp_(0.0, 2.0).reshape(*batch, n, m)
    zx = nx < _NORM_EPS
    if bool(zx.any()):  # two zero vectors are the same point
        zy = ny < _NORM_EPS
        if bool(zy.any()):
            C.masked_fill_(zx & zy.transpose(-1, -2), 0.0)
    return C


def sqeuclidean(x: Tensor, y: Tensor, out: Tensor | None = None) -> Tensor:
    """C_ij = |x_i - y_j|^2, via |x|^2 + |y|^2 - 2 <x, y> (one matmul)."""
    xx = (x * x).sum(-1, keepdim=True)
    yy = (y * y).sum(-1).unsqueeze(-2)
    return torch.matmul(x, y.transpose(-1, -2), out=out).mul_(-2.0).add_(xx).add_(yy).clamp_(min=0.0)


def euclidean(x: Tensor, y: Tensor, out: Tensor | None = None) -> Tensor:
    """C_ij = |x_i - y_j| (PWIL's cost)."""
    return sqeuclidean(x, y, out).sqrt_()


COSTS: dict[str, Callable[..., Tensor]] = {
    "cosine": cosine,
    "euclidean": euclidean,
    "sqeuclidean": sqeuclidean,
}
