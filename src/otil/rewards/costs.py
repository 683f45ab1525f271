"""Ground costs c(x, y) between embedded observations (Section 3, "Cost").

All functions take x ``(..., n, d)`` and y ``(..., m, d)`` (batch dims
broadcast) and return ``(..., n, m)``. None of them returns NaN: zero-norm
vectors have cosine cost 1 (orthogonal to everything) and the euclidean
distances are clamped at 0 before the square root.
"""

from __future__ import annotations

from collections.abc import Callable

from torch import Tensor

_NORM_EPS = 1e-8


def cosine(x: Tensor, y: Tensor) -> Tensor:
    """Eq. (8): C_ij = 1 - <x_i, y_j> / (|x_i| |y_j|), in [0, 2]."""
    xn = x / x.norm(dim=-1, keepdim=True).clamp(min=_NORM_EPS)
    yn = y / y.norm(dim=-1, keepdim=True).clamp(min=_NORM_EPS)
    return (xn @ yn.transpose(-1, -2)).neg_().add_(1.0).clamp_(0.0, 2.0)  # in place: one (n, m) tensor


def sqeuclidean(x: Tensor, y: Tensor) -> Tensor:
    """C_ij = |x_i - y_j|^2, via |x|^2 + |y|^2 - 2 <x, y> (one matmul)."""
    xx = (x * x).sum(-1, keepdim=True)
    yy = (y * y).sum(-1).unsqueeze(-2)
    return (x @ y.transpose(-1, -2)).mul_(-2.0).add_(xx).add_(yy).clamp_(min=0.0)


def euclidean(x: Tensor, y: Tensor) -> Tensor:
    """C_ij = |x_i - y_j| (PWIL's cost)."""
    return sqeuclidean(x, y).sqrt_()


COSTS: dict[str, Callable[[Tensor, Tensor], Tensor]] = {
    "cosine": cosine,
    "euclidean": euclidean,
    "sqeuclidean": sqeuclidean,
}
