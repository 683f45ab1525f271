"""Entropic optimal transport by Sinkhorn iterations, Eq. (11).

Solves, for every batch element,

    P* = argmin_{P >= 0, P 1 = a, P^T 1 = b}  <C, P> - eps * H(P),
    H(P) = -sum_ij P_ij (log P_ij - 1),

whose solution has the form P_ij = exp((f_i + g_j - C_ij) / eps) for dual
potentials f, g (Cuturi 2013; Peyre & Cuturi 2019, Sec. 4.2).

Numerics. With the cosine cost (values in [0, 2]) and eps = 0.01 the plain
kernel exp(-C / eps) reaches exp(-200), far below float32's smallest normal
number, so the textbook iteration underflows to 0 / 0. We iterate on the
*stabilised kernel* K = exp((f_i + g_j - C_ij)/eps) with the potentials
absorbed every ``check_every`` iterations (Schmitzer 2019, "Stabilized sparse
scaling algorithms for entropy regularized transport problems"): after each
absorption K is the current plan, whose entries are at most 1, so nothing
overflows, and entries below exp(-60) are set to exactly 0 (their mass is
< 1e-26) so the matrix-vector products never touch denormal numbers, which
are slow on x86. Should anything non-finite appear anyway, the block is redone
with log-domain (logsumexp) updates, which cannot overflow.

Speed. The iteration is over-relaxed (Thibault et al. 2017, "Overrelaxed
Sinkhorn-Knopp algorithm"): u <- u^(1-omega) (a / K v)^omega, and likewise v.
omega = 1 is plain Sinkhorn. A block whose marginal error grows is rolled back
and omega is halved towards 1, so the iteration never diverges. With the
default omega = 1.7 the solver reaches a given marginal error at eps = 0.01 in
about 5x fewer iterations than plain Sinkhorn; 1.6 to 1.8 was best on every
cost structure we measured (smooth trajectories, Gaussian clouds, squared
euclidean, a demo against itself), see docs/benchmarks.md.
"""

from __future__ import annotations

import math
from typing import Literal, overload

import numpy as np
import torch
from torch import Tensor

from otil.ot._common import OTInputError, SolverInfo, marginal_error, plan_value, prepare

# Kernel entries are floored at exp(-60) (padding is masked to exact 0): keeps
# float32 away from denormals; the mass this adds is below n*m*exp(-40) ~ 2e-11
# for n = m = 2000 even after in-place absorption (see _REBUILD).
_LOG_FLOOR = -60.0
_FLOOR = math.exp(_LOG_FLOOR)
_REBUILD = 20.0


def _mv(K: Tensor, v: Tensor, transpose: bool = False) -> Tensor:
    """Batched matrix-vector product ``K v`` (or ``K^T v``) for K of shape (B, n, m).

    On CPU this loops over the batch with NumPy's BLAS gemv on zero-copy views:
    measured on torch 2.13 / NumPy 2.4 (10 x 500 x 500 float32, 2 cores) it
    is 1.4x faster than a loop of ``torch.mv`` and 2.9x faster than
    ``torch.bmm`` with a trailing unit dimension, which does not reach gemv.
    The products are memory-bound, so this is most of Sinkhorn's time. On
    accelerators one bmm launch beats B small kernels.
    """
    if K.device.type == "cpu":
        Kn, vn = K.numpy(), v.numpy()
        if transpose:
            return torch.from_numpy(np.stack([vn[i] @ Kn[i] for i in range(Kn.shape[0])]))
        return torch.from_numpy(np.stack([Kn[i] @ vn[i] for i in range(Kn.shape[0])]))
    Kt = K.transpose(1, 2) if transpose else K
    return torch.bmm(Kt, v.unsqueeze(-1)).squeeze(-1)


def _kernel(alpha: Tensor, beta: Tensor, C: Tensor, eps: float) -> Tensor:
    """exp(alpha_i + beta_j - C_ij / eps), floored at exp(_LOG_FLOOR); potentials in units of eps.

    Built in one new tensor with in-place passes: the solver's memory stays at
    about two cost tensors (C and K).
    """
    X = torch.add(alpha.unsqueeze(-1), beta.unsqueeze(-2)).sub_(C, alpha=1.0 / eps)
    return X.clamp_(min=_LOG_FLOOR).exp_()


def _plan(alpha: Tensor, beta: Tensor, C: Tensor, eps: float, row_pad: Tensor, col_pad: Tensor) -> Tensor:
    """The plan for potentials alpha, beta, with padded rows and columns exactly 0."""
    P = _kernel(alpha, beta, C, eps)
    # broadcast in-place products: no full-size boolean mask
    if row_pad.any():
        P.mul_((~row_pad).unsqueeze(-1).to(P.dtype))
    if col_pad.any():
        P.mul_((~col_pad).unsqueeze(-2).to(P.dtype))
    return P


def _log_step(alpha: Tensor, beta: Tensor, C: Tensor, eps: float, la: Tensor, lb: Tensor) -> tuple[Tensor, Tensor]:
    """One log-domain Sinkhorn iteration (always finite), one batch element at a time for memory."""
    alpha = torch.stack([la[k] - torch.logsumexp(beta[k] - C[k] / eps, dim=-1) for k in range(C.shape[0])])
    beta = torch.stack([lb[k] - torch.logsumexp(alpha[k].unsqueeze(-1) - C[k] / eps, dim=-2) for k in range(C.shape[0])])
    return alpha, beta


def _safe_log(w: Tensor) -> Tensor:
    return torch.where(w > 0, w, torch.ones_like(w)).log().masked_fill(w <= 0, -math.inf)


@overload
def sinkhorn(
    C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ..., max_iter: int = ...,
    tol: float = ..., check_every: int = ..., omega: float = ...,
    method: Literal["stabilized", "log"] = ..., return_info: Literal[False] = ...,
) -> Tensor: ...
@overload
def sinkhorn(
    C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ..., max_iter: int = ...,
    tol: float = ..., check_every: int = ..., omega: float = ...,
    method: Literal["stabilized", "log"] = ..., return_info: Literal[True],
) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def sinkhorn(
    C: Tensor,
    a: Tensor | None = None,
    b: Tensor | None = None,
    *,
    eps: float = 0.01,
    max_iter: int = 1000,
    tol: float = 1e-3,
    check_every: int = 5,
    omega: float = 1.7,
    method: Literal["stabilized", "log"] = "stabilized",
    return_info: bool = False,
) -> Tensor | tuple[Tensor, SolverInfo]:
    """Entropic OT plan of Eq. (11) for a batch of cost matrices.

    Args:
        C: costs ``(..., n, m)``; leading dims are a batch, solved at once.
        a, b: weights ``(..., n)`` / ``(..., m)``; uniform when None. Zeros are
            padding: those rows / columns of the plan are exactly 0.
        eps: entropic regularisation, absolute (as POT's ``reg``).
        max_iter: iteration cap.
        tol: stop once every batch element's marginal error
            ``|P 1 - a|_1 + |P^T 1 - b|_1`` is below this (checked every
            ``check_every`` iterations). float32 bottoms out near 1e-6.
        omega: over-relaxation factor in [1, 2); 1 is plain Sinkhorn (module doc).
        method: "stabilized" (default, fast) or "log" (logsumexp updates only).
        return_info: also return a :class:`SolverInfo`.

    Returns:
        The plan ``P`` with the shape of ``C`` (and the info when asked).
    """
    if not (isinstance(eps, (int, float)) and eps > 0 and math.isfinite(eps)):
        raise OTInputError(f"eps must be a positive number, got {eps!r}")
    if max_iter < 1 or check_every < 1:
        raise OTInputError("max_iter and check_every must be >= 1")
    if not (isinstance(omega, (int, float)) and 1.0 <= omega < 2.0):
        raise OTInputError(f"omega must be a number in [1, 2), got {omega!r}")
    if method not in ("stabilized", "log"):
        raise OTInputError(f"method must be 'stabilized' or 'log', got {method!r}")
    C, Cb, ab, bb, batch = prepare(C, a, b)
    eps = float(eps)  # the potentials alpha, beta below are in units of eps
    la, lb = _safe_log(ab), _safe_log(bb)
    row_pad, col_pad = ab <= 0, bb <= 0
    a_safe = ab.masked_fill(row_pad, 1.0)
    b_safe = bb.masked_fill(col_pad, 1.0)
    u_init = (~row_pad).to(Cb.dtype)  # padding keeps scaling 0: its rows stay empty
    v_init = (~col_pad).to(Cb.dtype)

    # First iteration in the log domain: every row and column of the first
    # stabilised kernel then carries mass, whatever the scale of C / eps.
    alpha, beta = _log_step(torch.zeros_like(ab), torch.zeros_like(bb), Cb, eps, la, lb)
    it = 1
    K: Tensor | None = None
    Kv: Tensor | None = None  # K @ 1 for the current K, when known
    w = float(omega)
    prev_err = math.inf
    while it < max_iter:
        steps = min(check_every, max_iter - it)
        it += steps
        if method == "log":
            for _ in range(steps):
                alpha, beta = _log_step(alpha, beta, Cb, eps, la, lb)
            err = marginal_error(_plan(alpha, beta, Cb, eps, row_pad, col_pad), ab, bb)
        else:
            if K is None:
                K, drift, Kv = _kernel(alpha, beta, Cb, eps), 0.0, None
            u, v = u_init, v_init
            for step in range(steps):
                if step or Kv is None:
                    Kv = _mv(K, v)
                un = a_safe / Kv
                u = (un if w == 1.0 else un.pow(w) * u.pow(1.0 - w)).masked_fill_(row_pad, 0.0)
                Ktu = _mv(K, u, transpose=True)
                vn = b_safe / Ktu
                v = (vn if w == 1.0 else vn.pow(w) * v.pow(1.0 - w)).masked_fill_(col_pad, 0.0)
            # Marginals of diag(u) K diag(v): columns from the last products for
            # free; rows cost one product, which is also K' 1 for the absorbed
            # K' = diag(u) K diag(v) that the next block starts from.
            rows = u * _mv(K, v)
            cols = v * Ktu
            err = (rows - ab).abs().sum(-1) + (cols - bb).abs().sum(-1)
            ok = bool(torch.isfinite(err).all()) and bool(((u > 0) | row_pad).all() and ((v > 0) | col_pad).all())
            if ok and not (w > 1.0 and float(err.max()) > prev_err):
                lu, lv = u.log(), v.log()
                alpha, beta = alpha + lu, beta + lv
                # Absorb into K in place (2 cheap passes) while the scalings
                # absorbed since K was built stay moderate: entries floored at
                # exp(_LOG_FLOOR) then stay below exp(_LOG_FLOOR + _REBUILD),
                # negligible mass. Otherwise rebuild K from the potentials.
                drift += float(lu.masked_fill(row_pad, 0).abs().max() + lv.masked_fill(col_pad, 0).abs().max())
                if drift < _REBUILD:
                    K.mul_(u.unsqueeze(-1)).mul_(v.unsqueeze(-2)).clamp_(min=_FLOOR)
                    Kv = rows
                else:
                    K = None
            elif w > 1.0:
                # Roll the block back (alpha, beta and K are untouched), relax omega.
                w = 1.0 if w < 1.1 else 1.0 + (w - 1.0) / 2.0
                Kv = None
                continue
            else:  # plain Sinkhorn failed in float arithmetic: log-domain steps
                K = None
                for _ in range(steps):
                    alpha, beta = _log_step(alpha, beta, Cb, eps, la, lb)
                err = marginal_error(_plan(alpha, beta, Cb, eps, row_pad, col_pad), ab, bb)
        prev_err = float(err.max())
        if prev_err < tol:
            break

    K = Kv = None  # free the kernel before the plan is built
    P = _plan(alpha, beta, Cb, eps, row_pad, col_pad)
    err = marginal_error(P, ab, bb)
    P = P.reshape(C.shape)
    if not return_info:
        return P
    info = SolverInfo(
        iterations=it,
        marginal_error=err.reshape(batch),
        converged=bool((err < tol).all()),
        value=plan_value(C, P),
    )
    return P, info
