"""Plain log-domain Sinkhorn for a fixed number of iterations: TemporalOT's solver.

Solves the entropic problem of Eq. (11) (optionally restricted to a mask, the
masked OT of Fu et al. 2024, Eq. (6)) as the TemporalOT authors' code does
(fuyw/TemporalOT, ``utils/ot_utils.py``, ``mask_sinkhorn``): potentials
f = eps u, g = eps v start at 0 and each iteration updates the columns, then
the rows,

    v_j <- log b_j - logsumexp_i (-C_ij / eps + u_i)     (over allowed i)
    u_i <- log a_i - logsumexp_j (-C_ij / eps + v_j)     (over allowed j)

with no over-relaxation (omega = 1), in float64, for ``max_iter`` iterations
(their ``niter``, 100 in their runs). Every 10th iteration (0, 10, 20, ...) it
stops early if the column marginal's L2 error ``|P^T 1 - b|_2`` is below
``tol`` (their ``stopThr``, 1e-9). The plan is
P_ij = exp(-C_ij / eps + u_i + v_j), exactly 0 outside the mask.

Because the last update is a row update, every row of the plan sums exactly
to a_i (1/T for uniform weights) whether or not the iteration has converged,
and the column marginal carries all the error. At eps = 0.01 and 100
iterations it has not converged, so this plan differs from
[`otil.ot.sinkhorn`][otil.ot.sinkhorn]'s (over-relaxed, ending on a column update, run to a
tolerance); the ``temporal_ot`` preset uses this one to give its authors'
rewards.

A masked-out entry counts exactly 0 (the authors use a cost of 1e6 / eps,
whose exponential is 0 in float64: the same numbers). With a mask the
logsumexps run over each row's and each column's allowed entries only,
gathered once per solve, so a band of half-width k costs O(n k) per
iteration rather than O(n m): for TemporalOT's band (k = 10) against 500-step
demos, about 25x less arithmetic than the dense iteration.

Without a mask, and while every kernel entry exp(-C_ij / eps) is a normal float64 number (C / eps below
`SCALING_LIMIT`), the same iteration runs in the scaling domain, v <- b / (K^T u), u <- a / (K v) with
K = exp(-C / eps) built once: the iterates are the exponentials of the log-domain ones (equal to float64
rounding), and the two matrix products per iteration replace two logsumexps, each of which exponentiates
the whole (n, m) matrix. Measured (10 demos x 500 x 500, 100 iterations, one thread, beside a training run):
0.19 s instead of
8.7 s per call (OTR's rewarder, so a labelled episode), each problem solved on its own in NumPy so that its
kernel stays in cache. On accelerators the log-domain iteration runs as before.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal, overload

import numpy as np
import torch
from torch import Tensor

from otil.ot._common import ConvergenceWarning, OTInputError, SolverInfo, marginal_error, plan_value, prepare
from otil.ot.masks import check_mask, check_mask_support

#: the authors check convergence every 10th iteration (``if i % 10 == 0``)
CHECK_EVERY = 10
#: the dense iteration runs in the scaling domain while max C / eps stays below this: exp(-600) ~ 1e-261 is a
#: normal float64, and the scalings then stay within about e^(+-600) too (float64 overflows near e^709)
SCALING_LIMIT = 600.0


def _compact(allowed: Tensor) -> tuple[Tensor, Tensor]:
    """For each row of ``allowed`` (B, n, m): the column indices of its True entries, left-aligned and
    padded to the longest row's count, ``(B, n, w)``, and which of them are real ``(B, n, w)``."""
    counts = allowed.sum(-1)
    w = max(int(counts.max()), 1)
    pos = allowed.long().cumsum(-1) - 1  # the slot of each True entry in its row
    B, n, m = allowed.shape
    idx = torch.zeros(B, n, w + 1, dtype=torch.long, device=allowed.device)
    cols = torch.arange(m, device=allowed.device).expand(B, n, m)
    slot = torch.where(allowed, pos, torch.full_like(pos, w))  # False entries go to a spare slot, dropped below
    idx.scatter_(-1, slot, cols)
    idx = idx[..., :w]
    valid = torch.arange(w, device=allowed.device) < counts.unsqueeze(-1)
    return idx.masked_fill_(~valid, 0), valid


def _solve(C: Tensor, a: Tensor, b: Tensor, allowed: Tensor | None, *, eps: float, max_iter: int,
           tol: float) -> tuple[Tensor, int]:
    """The module doc's iteration on a batch (B, n, m) in float64; returns the plan (float64) and iterations."""
    la = torch.where(a > 0, a, torch.ones_like(a)).log().masked_fill_(a <= 0, -math.inf)
    lb = torch.where(b > 0, b, torch.ones_like(b)).log().masked_fill_(b <= 0, -math.inf)
    Mr = C.mul(-1.0 / eps)  # (B, n, m)
    B, n, m = C.shape
    u = torch.zeros(B, n, dtype=torch.float64, device=C.device)
    v = torch.zeros(B, m, dtype=torch.float64, device=C.device)
    scaling = C.device.type == "cpu" and float(Mr.min()) > -SCALING_LIMIT and bool(torch.isfinite(Mr).all())
    if allowed is None and scaling:
        # the same iteration on scalings e^u, e^v (module doc), one problem at a time: as the authors solve
        # each demo on its own (its own stopping test), and so that its kernel stays in cache
        K = Mr.exp()  # (B, n, m)
        its = []
        for k in range(B):
            Kk, ak, bk = K[k].numpy(), a[k].numpy(), b[k].numpy()
            eu = np.ones(n)
            for i in range(max_iter):
                ev = bk / (eu @ Kk)
                eu = ak / (Kk @ ev)
                if i % CHECK_EVERY == 0 and tol > 0 and np.linalg.norm(ev * (eu @ Kk) - bk) < tol:
                    break
            its.append(i + 1)
            K[k].mul_(torch.from_numpy(eu).unsqueeze(-1)).mul_(torch.from_numpy(ev).unsqueeze(-2))
        return K, max(its)
    if allowed is None:
        def col_step(u: Tensor) -> Tensor:
            return lb - torch.logsumexp(Mr + u.unsqueeze(-1), -2)

        def row_step(v: Tensor) -> Tensor:
            return la - torch.logsumexp(Mr + v.unsqueeze(-2), -1)

        def plan(u: Tensor, v: Tensor) -> Tensor:
            return (Mr + u.unsqueeze(-1) + v.unsqueeze(-2)).exp_()

        def col_sums(u: Tensor, v: Tensor) -> Tensor:
            return plan(u, v).sum(-2)
    else:
        # each row's allowed columns and each column's allowed rows, with their -C/eps
        ridx, rvalid = _compact(allowed)  # (B, n, wr)
        cidx, cvalid = _compact(allowed.transpose(-1, -2))  # (B, m, wc)
        Mrow = torch.gather(Mr, -1, ridx).masked_fill_(~rvalid, -math.inf)
        Mcol = torch.gather(Mr.transpose(-1, -2), -1, cidx).masked_fill_(~cvalid, -math.inf)
        # flat indices into u (B*n) and v (B*m)
        cflat = (cidx + torch.arange(B, device=C.device).view(B, 1, 1) * n).reshape(B, -1)
        rflat = (ridx + torch.arange(B, device=C.device).view(B, 1, 1) * m).reshape(B, -1)

        def col_step(u: Tensor) -> Tensor:
            return lb - torch.logsumexp(Mcol + u.reshape(-1)[cflat].view_as(Mcol), -1)

        def row_step(v: Tensor) -> Tensor:
            return la - torch.logsumexp(Mrow + v.reshape(-1)[rflat].view_as(Mrow), -1)

        def plan(u: Tensor, v: Tensor) -> Tensor:
            # the allowed entries in row form, added into zeros (padding slots add exp(-inf) = 0)
            vals = (Mrow + v.reshape(-1)[rflat].view_as(Mrow) + u.unsqueeze(-1)).exp_()
            return torch.zeros_like(Mr).scatter_add_(-1, ridx, vals)

        def col_sums(u: Tensor, v: Tensor) -> Tensor:
            return (Mcol + u.reshape(-1)[cflat].view_as(Mcol) + v.unsqueeze(-1)).exp_().sum(-1)

    it = 0
    for i in range(max_iter):
        it = i + 1
        v = col_step(u)
        u = row_step(v)
        if i % CHECK_EVERY == 0 and tol > 0:
            err = (col_sums(u, v) - b).norm(dim=-1)  # the authors' stopping rule: the columns' L2 error
            if bool((err < tol).all()):
                break
    return plan(u, v), it


@overload
def sinkhorn_log(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ..., max_iter: int = ...,
                 tol: float = ..., mask: Tensor | None = ..., return_info: Literal[False] = ...,
                 warn: bool = ...) -> Tensor: ...
@overload
def sinkhorn_log(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ..., max_iter: int = ...,
                 tol: float = ..., mask: Tensor | None = ..., return_info: Literal[True],
                 warn: bool = ...) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def sinkhorn_log(
    C: Tensor,
    a: Tensor | None = None,
    b: Tensor | None = None,
    *,
    eps: float = 0.01,
    max_iter: int = 100,
    tol: float = 1e-9,
    mask: Tensor | None = None,
    return_info: bool = False,
    warn: bool = False,
) -> Tensor | tuple[Tensor, SolverInfo]:
    """Entropic OT plan of Eq. (11) by TemporalOT's fixed-count log-domain Sinkhorn (module doc).

    Args:
        C: costs ``(..., n, m)``; leading dims are a batch.
        a: row weights ``(..., n)``; uniform when None. Zeros are padding.
        b: column weights ``(..., m)``, likewise.
        eps: entropic regularisation, absolute (the authors' ``epsilon``, 0.01).
        max_iter: iterations (the authors' ``niter``, 100); each is a column then a row update.
        tol: stop early when, at iteration 0, 10, 20, ..., the column marginal's L2 error is below this
            for every batch element (the authors' ``stopThr``, 1e-9); 0 never stops early.
        mask: optional boolean ``(..., n, m)``: the plan is exactly 0 where False (masked OT).
        return_info: also return a `SolverInfo`; its ``marginal_error`` is the L1 error of both
            marginals, as for [`otil.ot.sinkhorn`][otil.ot.sinkhorn] (the rows' part is 0 up to rounding).
        warn: a `ConvergenceWarning` when the L1 marginal error is above 1e-3 at the end (off by
            default: at the authors' 100 iterations it usually is, and that is their reward).

    Returns:
        The plan ``P`` with the shape and dtype of ``C`` (and the info when asked).
    """
    if not (isinstance(eps, (int, float)) and not isinstance(eps, bool) and eps > 0 and math.isfinite(eps)):
        raise OTInputError(f"eps must be a positive number, got {eps!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise OTInputError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not (isinstance(tol, (int, float)) and tol >= 0):
        raise OTInputError(f"tol must be a number >= 0, got {tol!r}")
    C, Cb, ab, bb, batch = prepare(C, a, b)
    allowed = None
    maskb = check_mask(mask, C)
    if maskb is not None:
        allowed = maskb.reshape(Cb.shape)
        check_mask_support(allowed, ab, bb)
    P64, it = _solve(Cb.double(), ab.double(), bb.double(), allowed, eps=float(eps), max_iter=max_iter,
                     tol=float(tol))
    err = marginal_error(P64, ab.double(), bb.double()).to(Cb.dtype)
    P = P64.to(Cb.dtype).reshape(C.shape)
    converged = bool((err < 1e-3).all())
    if warn and not converged:
        warnings.warn(f"sinkhorn_log ended after {it} iterations with marginal error {float(err.max()):.3g} "
                      f"(eps={eps:g}): raise max_iter or eps", ConvergenceWarning, stacklevel=2)
    if not return_info:
        return P
    info = SolverInfo(iterations=it, marginal_error=err.reshape(batch), converged=converged, value=plan_value(C, P))
    return P, info
