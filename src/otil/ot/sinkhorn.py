"""Entropic optimal transport by Sinkhorn iterations, Eq. (11).

Solves, for every batch element,

    P* = argmin_{P >= 0, P 1 = a, P^T 1 = b}  <C, P> - eps * H(P),
    H(P) = -sum_ij P_ij (log P_ij - 1),

whose solution has the form P_ij = exp((f_i + g_j - C_ij) / eps) for dual
potentials f, g (Cuturi 2013; Peyre & Cuturi 2019, Sec. 4.2).

The iteration (a stabilised kernel, over-relaxation, absorption of the scalings) is in
`otil.ot._stabilized`, whose docstring states its numerics and speed.
"""

from __future__ import annotations

import math
import warnings
from typing import Literal, overload

import torch
from torch import Tensor

from otil.ot._common import ConvergenceWarning, OTInputError, SolverInfo, plan_value, prepare
from otil.ot._stabilized import _L2_BYTES, _mv_numpy, _mv_torch, _solve
from otil.ot.masks import check_mask, check_mask_support


@overload
def sinkhorn(
    C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ..., max_iter: int = ...,
    tol: float = ..., check_every: int = ..., omega: float = ...,
    method: Literal["stabilized", "log"] = ..., return_info: Literal[False] = ..., warn: bool = ...,
    mask: Tensor | None = ..., out: Tensor | None = ..., init_g: Tensor | None = ...,
) -> Tensor: ...
@overload
def sinkhorn(
    C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ..., max_iter: int = ...,
    tol: float = ..., check_every: int = ..., omega: float = ...,
    method: Literal["stabilized", "log"] = ..., return_info: Literal[True], warn: bool = ...,
    mask: Tensor | None = ..., out: Tensor | None = ..., init_g: Tensor | None = ...,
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
    warn: bool = True,
    mask: Tensor | None = None,
    out: Tensor | None = None,
    init_g: Tensor | None = None,
) -> Tensor | tuple[Tensor, SolverInfo]:
    """Entropic OT plan of Eq. (11) for a batch of cost matrices.

    Args:
        C: costs ``(..., n, m)``; leading dims are a batch, solved at once.
        a: row weights ``(..., n)``; uniform when None. Zeros are padding:
            those rows of the plan are exactly 0.
        b: column weights ``(..., m)``, likewise.
        eps: entropic regularisation, absolute (as POT's ``reg``).
        max_iter: iteration cap.
        tol: stop once every batch element's marginal error
            ``|P 1 - a|_1 + |P^T 1 - b|_1`` is below this. float32 bottoms out near 1e-6.
        check_every: iterations before each of the first two convergence checks; later checks are spaced
            by extrapolating the error's geometric decay to ``tol`` (at most doubling the iterations done).
        omega: over-relaxation factor in [1, 2); 1 is plain Sinkhorn. Above 1 it is the starting factor,
            raised from the observed convergence rate (Young's relation) up to 1.95, and lowered back
            when a raised factor does not lower the error (`otil.ot._stabilized`).
        method: "stabilized" (default, fast) or "log" (logsumexp updates only).
        return_info: also return a `SolverInfo`.
        warn: a `ConvergenceWarning` when ``max_iter`` is reached with
            some marginal error above ``tol`` (the plan then misses the weights).
        mask: optional boolean ``(..., n, m)`` (broadcast to ``C``): the plan is
            exactly 0 where it is False, and the problem is solved over the
            plans supported on the mask (TemporalOT's masked OT, Fu et al. 2024;
            see [`otil.ot.masks`][otil.ot.masks]). Every row and column with mass needs an
            allowed entry.
        out: optional contiguous tensor of ``C``'s shape, dtype and device, other than ``C``, that the plan
            is written into (a caller solving in a loop reuses one buffer: on a CPU, fresh memory costs a
            page fault per 4 KiB on first touch, measured at about a third of an otil states reward).
        init_g: optional column potentials ``(..., m)`` in cost units to start from, typically the ``g`` of
            an earlier solve's `SolverInfo` against the same columns; the plan is the same to within ``tol``,
            in fewer iterations when the start is close (`otil.ot._stabilized._warm_kernel`). Only with
            ``method="stabilized"``.

    Returns:
        The plan ``P`` with the shape of ``C`` (and the info when asked).
    """
    C, Cb, ab, bb, maskb, chunk = _setup(C, a, b, eps=eps, max_iter=max_iter, check_every=check_every,
                                         omega=omega, method=method, mask=mask)
    beta0 = _init_beta(init_g, C, eps, method)
    B = Cb.shape[0]
    g = torch.zeros_like(bb)
    if out is None:
        P = torch.empty_like(Cb)
    else:
        P = _check_out(out, C).view(Cb.shape)
    err = torch.empty(B, dtype=Cb.dtype, device=Cb.device)
    it = 0
    for s in range(0, B, chunk):
        sl = slice(s, s + chunk)
        K, u, v, it_s, err[sl], beta = _solve(
            Cb[sl], ab[sl], bb[sl], eps=float(eps), max_iter=max_iter, tol=tol,
            check_every=check_every, omega=float(omega), method=method,
            blocked=None if maskb is None else maskb[sl], out=P[sl], init_beta=None if beta0 is None else beta0[sl],
        )
        if beta is not None:
            g[sl] = _potential(beta, bb[sl], eps)
        Ps = K.mul_(u.unsqueeze(-1)).mul_(v.unsqueeze(-2))  # the plan, in K's memory
        if Ps.data_ptr() != P[sl].data_ptr():  # built elsewhere (a rebuilt kernel, the log method)
            P[sl] = Ps
        it = max(it, it_s)
    P = P.reshape(C.shape)
    _warn_unconverged(warn, err, tol, max_iter, eps)
    if not return_info:
        return P
    info = SolverInfo(
        iterations=it,  # the most any batch element needed
        marginal_error=err.reshape(C.shape[:-2]),
        converged=bool((err < tol).all()),
        value=plan_value(C, P),
        g=g.reshape(*C.shape[:-2], C.shape[-1]) if method == "stabilized" else None,
    )
    return P, info


@torch.no_grad()
def sinkhorn_row_costs(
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
    warn: bool = True,
    mask: Tensor | None = None,
    out: Tensor | None = None,
    init_g: Tensor | None = None,
) -> tuple[Tensor, SolverInfo]:
    """The row costs sum_j C_ij P*_ij of `sinkhorn`'s plan P*, without building P*.

    Eq. (5)'s pseudo-reward of agent step i is minus its row cost. With the plan
    diag(u) K diag(v) of the stabilised kernel K, the row costs are u * ((K o C) v): one
    elementwise product and one matrix-vector product, where the plan and its product with C
    take four passes over an (n, m) matrix (measured on the otil preset's rewards, see
    docs/benchmarks/rewarder.md). Same arguments and iterates as `sinkhorn`, so the results are
    ``(sinkhorn(C, a, b, ...) * C).sum(-1)`` to float32 rounding; ``out`` is scratch memory of C's
    shape (the kernel is built in it; its contents are overwritten); ``init_g`` warm-starts as in `sinkhorn`.

    Returns:
        The row costs ``(..., n)`` and a `SolverInfo` whose ``value`` is their sum, <C, P*>.
    """
    C, Cb, ab, bb, maskb, chunk = _setup(C, a, b, eps=eps, max_iter=max_iter, check_every=check_every,
                                         omega=omega, method=method, mask=mask)
    work = None if out is None else _check_out(out, C).view(Cb.shape)
    rows, it, err, g = _row_costs(Cb, ab, bb, maskb, chunk, eps=float(eps), max_iter=max_iter, tol=tol,
                                  check_every=check_every, omega=float(omega), method=method, work=work,
                                  init_beta=_init_beta(init_g, C, eps, method))
    _warn_unconverged(warn, err, tol, max_iter, eps)
    info = SolverInfo(iterations=it, marginal_error=err.reshape(C.shape[:-2]), converged=bool((err < tol).all()),
                      value=rows.sum(-1).reshape(C.shape[:-2]),
                      g=None if g is None else g.reshape(*C.shape[:-2], C.shape[-1]))
    return rows.reshape(*C.shape[:-2], rows.shape[-1]), info


def _row_costs(Cb: Tensor, ab: Tensor, bb: Tensor, blocked: Tensor | None, chunk: int, *, eps: float, max_iter: int,
               tol: float, check_every: int, omega: float, method: str = "stabilized",
               work: Tensor | None = None, init_beta: Tensor | None = None,
               ) -> tuple[Tensor, int, Tensor, Tensor | None]:
    """`sinkhorn_row_costs` on validated inputs: costs (B, n, m), weights (B, n) and (B, m) of unit mass,
    blocked entries (B, n, m) or None, ``chunk`` problems at a time; ``work`` scratch of Cb's shape or None;
    ``init_beta`` (B, m) starting column potentials in units of eps, or None.
    Returns (row costs (B, n), iterations, marginal errors (B,), column potentials g (B, m) in cost units, None
    for ``method="log"``). The rewarder calls it directly with the
    weights it validated once (`_setup` costs about 0.1 ms a call, 4% of an otil states reward)."""
    B, n, _ = Cb.shape
    rows = torch.empty(B, n, dtype=Cb.dtype, device=Cb.device)
    err = torch.empty(B, dtype=Cb.dtype, device=Cb.device)
    g = torch.zeros_like(bb) if method == "stabilized" else None
    it = 0
    for s in range(0, B, chunk):
        sl = slice(s, s + chunk)
        K, u, v, it_s, err[sl], beta = _solve(
            Cb[sl], ab[sl], bb[sl], eps=eps, max_iter=max_iter, tol=tol, check_every=check_every, omega=omega,
            method=method, blocked=None if blocked is None else blocked[sl], out=None if work is None else work[sl],
            init_beta=None if init_beta is None else init_beta[sl],
        )
        if g is not None and beta is not None:
            g[sl] = _potential(beta, bb[sl], eps)
        K.mul_(Cb[sl])  # K o C; blocked entries and padding stay 0
        Kv = torch.from_numpy(_mv_numpy(K.numpy(), v.numpy())) if K.device.type == "cpu" else _mv_torch(K, v)
        rows[sl] = Kv.mul_(u)
        it = max(it, it_s)
    return rows, it, err, g


def _init_beta(init_g: Tensor | None, C: Tensor, eps: float, method: str) -> Tensor | None:
    """``init_g`` (..., m) in cost units, checked, as column potentials (B, m) in units of eps; None stays None."""
    if init_g is None:
        return None
    if method != "stabilized":
        raise OTInputError("init_g warm-starts the stabilised iteration only: use method='stabilized'")
    if not isinstance(init_g, Tensor) or init_g.shape != C.shape[:-2] + C.shape[-1:]:
        got = tuple(init_g.shape) if isinstance(init_g, Tensor) else type(init_g).__name__
        raise OTInputError(f"init_g must be a tensor of shape {tuple(C.shape[:-2] + C.shape[-1:])} (C's batch and "
                           f"columns), got {got}")
    if not bool(torch.isfinite(init_g).all()):
        raise OTInputError("init_g has non-finite entries")
    return init_g.to(device=C.device, dtype=C.dtype).reshape(-1, C.shape[-1]) / eps


def _potential(beta: Tensor, b: Tensor, eps: float) -> Tensor:
    """Column potentials in cost units from ``beta`` (units of eps), 0 on padded (zero-weight) columns."""
    return torch.where(b > 0, beta * eps, torch.zeros_like(beta))


def _setup(C: Tensor, a: Tensor | None, b: Tensor | None, *, eps: float, max_iter: int, check_every: int,
           omega: float, method: str, mask: Tensor | None) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor | None, int]:
    """Validate a Sinkhorn call; returns (C, C as (B, n, m), a (B, n), b (B, m), blocked entries or None, chunk)."""
    if not (isinstance(eps, (int, float)) and eps > 0 and math.isfinite(eps)):
        raise OTInputError(f"eps must be a positive number, got {eps!r}")
    if max_iter < 1 or check_every < 1:
        raise OTInputError("max_iter and check_every must be >= 1")
    if not (isinstance(omega, (int, float)) and 1.0 <= omega < 2.0):
        raise OTInputError(f"omega must be a number in [1, 2), got {omega!r}")
    if method not in ("stabilized", "log"):
        raise OTInputError(f"method must be 'stabilized' or 'log', got {method!r}")
    C, Cb, ab, bb, _ = prepare(C, a, b)
    maskb = check_mask(mask, C)
    if maskb is not None:
        maskb = maskb.reshape(Cb.shape)
        check_mask_support(maskb, ab, bb)
        maskb = ~maskb  # blocked entries
    return C, Cb, ab, bb, maskb, _chunk_size(Cb)


def _chunk_size(Cb: Tensor) -> int:
    """How many of the (B, n, m) problems to solve at a time. On CPU, chunks whose kernel fits in L2, each to
    its own convergence: the matrix-vector products then run from cache. Measured (10 x 500 x 500 float32,
    2-core EPYC, 1 MiB L2): 3x faster than interleaving all demos per iteration. Accelerators take the batch
    at once."""
    B, n, m = Cb.shape
    return max(1, _L2_BYTES // (n * m * Cb.element_size())) if Cb.device.type == "cpu" else B


def _check_out(out: Tensor, C: Tensor) -> Tensor:
    if not (isinstance(out, Tensor) and out.shape == C.shape and out.dtype == C.dtype and out.device == C.device
            and out.is_contiguous() and out.data_ptr() != C.data_ptr()):
        raise OTInputError(f"out must be a contiguous tensor of C's shape {tuple(C.shape)}, dtype {C.dtype} and "
                           f"device {C.device}, other than C")
    return out


def _warn_unconverged(warn: bool, err: Tensor, tol: float, max_iter: int, eps: float) -> None:
    if warn and not bool((err < tol).all()):
        warnings.warn(f"sinkhorn stopped at max_iter={max_iter} with marginal error {float(err.max()):.3g} > tol={tol:g} "
                      f"(eps={eps:g}): raise max_iter or eps", ConvergenceWarning, stacklevel=3)
