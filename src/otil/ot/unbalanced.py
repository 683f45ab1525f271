"""Unbalanced entropic OT: the marginals are KL penalties instead of constraints.

Solves, for every batch element,

    min_{P >= 0} <C, P> - eps H(P) + tau_a KL(P 1 | a) + tau_b KL(P^T 1 | b)

(Chizat, Peyre, Schmitzer and Vialard 2018, "Scaling algorithms for unbalanced
optimal transport problems", Sec. 4; Sejourne et al. 2019). The Sinkhorn
iteration becomes u <- (a / K v)^(tau_a / (tau_a + eps)), v likewise: in the log
domain with potentials alpha = log u, beta = log v (units of eps),

    alpha_i = tau_a / (tau_a + eps) * (log a_i - LSE_j(beta_j - C_ij / eps)).

tau = None is the balanced constraint (exponent 1, Eq. (11)); tau = 0 frees that
side entirely. This matches POT's ``ot.unbalanced.sinkhorn_unbalanced(a, b, C,
reg=eps, reg_m=(tau_a, tau_b))`` (its "reg_type='entropy'"). An agent that
visits states no demo has then moves less mass there instead of being forced to
pay for transporting it; the plan's total mass is no longer 1.

Iterations are log-domain (always finite) and batched over all elements; they
stop when no potential moves by more than ``tol`` (in units of eps) over a check.
Padding (zero weights) and masks carry exactly zero mass, as in
[`otil.ot.sinkhorn`][otil.ot.sinkhorn].
"""

from __future__ import annotations

import math
import warnings
from typing import Literal, overload

import torch
from torch import Tensor

from otil.ot._common import ConvergenceWarning, OTInputError, SolverInfo, marginal_error, plan_value, prepare
from otil.ot.masks import check_mask, check_mask_support
from otil.ot._stabilized import _LOG_FLOOR, _logsumexp_, _safe_log


def _exponent(tau: float | None, eps: float, name: str) -> float:
    if tau is None:
        return 1.0
    if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (tau >= 0 and math.isfinite(tau)):
        raise OTInputError(f"{name} must be a number >= 0 (or None: the balanced constraint), got {tau!r}")
    return float(tau) / (float(tau) + eps)


@overload
def sinkhorn_unbalanced(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ...,
                        tau_a: float | None = ..., tau_b: float | None = ..., max_iter: int = ..., tol: float = ...,
                        check_every: int = ..., mask: Tensor | None = ..., return_info: Literal[False] = ...,
                        warn: bool = ...) -> Tensor: ...
@overload
def sinkhorn_unbalanced(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, eps: float = ...,
                        tau_a: float | None = ..., tau_b: float | None = ..., max_iter: int = ..., tol: float = ...,
                        check_every: int = ..., mask: Tensor | None = ..., return_info: Literal[True],
                        warn: bool = ...) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def sinkhorn_unbalanced(
    C: Tensor,
    a: Tensor | None = None,
    b: Tensor | None = None,
    *,
    eps: float = 0.01,
    tau_a: float | None = 1.0,
    tau_b: float | None = 1.0,
    max_iter: int = 1000,
    tol: float = 1e-4,
    check_every: int = 5,
    mask: Tensor | None = None,
    return_info: bool = False,
    warn: bool = True,
) -> Tensor | tuple[Tensor, SolverInfo]:
    """Unbalanced entropic plan (module doc) for a batch of costs ``(..., n, m)``.

    Args:
        C: costs ``(..., n, m)``, as [`otil.ot.sinkhorn`][otil.ot.sinkhorn].
        a: row weights ``(..., n)`` (normalised to unit mass; zeros are padding); uniform when None.
        b: column weights ``(..., m)``, likewise.
        eps: entropic regularisation (absolute).
        tau_a: KL penalty weight of the agent (row) marginal; None: a hard constraint.
        tau_b: KL penalty weight of the demo (column) marginal; None: a hard constraint.
        max_iter: iteration cap.
        tol: stop when the potentials move by at most this (units of eps) between checks.
        check_every: iterations between checks.
        mask: optional boolean ``(..., n, m)``: the plan is exactly 0 where it is False.
        return_info: also return a `SolverInfo`.
        warn: a `ConvergenceWarning` when ``max_iter`` is reached first.

    Returns:
        The plan (and a `SolverInfo` whose ``marginal_error`` is the distance to the *given*
        marginals, which an unbalanced plan need not meet; ``converged`` refers to ``tol``).
    """
    if not (isinstance(eps, (int, float)) and eps > 0 and math.isfinite(eps)):
        raise OTInputError(f"eps must be a positive number, got {eps!r}")
    if max_iter < 1 or check_every < 1:
        raise OTInputError("max_iter and check_every must be >= 1")
    fa, fb = _exponent(tau_a, eps, "tau_a"), _exponent(tau_b, eps, "tau_b")
    C, Cb, ab, bb, batch = prepare(C, a, b)
    maskb = check_mask(mask, C)
    blocked = None
    if maskb is not None:
        maskb = maskb.reshape(Cb.shape)
        check_mask_support(maskb, ab, bb)
        blocked = ~maskb
    la, lb = _safe_log(ab), _safe_log(bb)
    keep_r, keep_c = ab > 0, bb > 0
    S = Cb.mul(-1.0 / eps)
    alpha, beta = torch.zeros_like(ab), torch.zeros_like(bb)
    it, delta = 0, math.inf
    while it < max_iter:
        prev = (alpha, beta)
        for _ in range(min(check_every, max_iter - it)):
            alpha = (la - _logsumexp_(S + beta.unsqueeze(-2), -1, blocked)).mul_(fa).masked_fill_(~keep_r, 0.0)
            beta = (lb - _logsumexp_(S + alpha.unsqueeze(-1), -2, blocked)).mul_(fb).masked_fill_(~keep_c, 0.0)
            it += 1
        delta = float(torch.maximum((alpha - prev[0]).abs().amax(), (beta - prev[1]).abs().amax()))
        if delta < tol:
            break
    X = (S + alpha.unsqueeze(-1) + beta.unsqueeze(-2)).clamp_(min=_LOG_FLOOR)
    X.masked_fill_(~(keep_r.unsqueeze(-1) & keep_c.unsqueeze(-2)), -math.inf)
    if blocked is not None:
        X.masked_fill_(blocked, -math.inf)
    P = X.exp_()
    converged = delta < tol
    if warn and not converged:
        warnings.warn(f"sinkhorn_unbalanced stopped at max_iter={max_iter} with potentials still moving by "
                      f"{delta:.3g} > tol={tol:g} (eps={eps:g}): raise max_iter or eps", ConvergenceWarning, stacklevel=2)
    P = P.reshape(C.shape)
    if not return_info:
        return P
    err = marginal_error(P.reshape(Cb.shape), ab, bb).reshape(batch)
    return P, SolverInfo(iterations=it, marginal_error=err, converged=converged, value=plan_value(C, P))
