"""The stabilised-kernel Sinkhorn iteration behind `otil.ot.sinkhorn` and `otil.ot.sinkhorn_row_costs`.

Numerics. With the cosine cost (values in [0, 2]) and eps = 0.01 the plain
kernel exp(-C / eps) reaches exp(-200), far below float32's smallest normal
number, so the textbook iteration underflows to 0 / 0. We iterate on a
*stabilised kernel* K = exp((f_i + g_j - C_ij)/eps) (Schmitzer 2019,
"Stabilized sparse scaling algorithms for entropy regularized transport
problems"). The first potentials are two c-transforms (row and column maxima
of -C / eps), so K starts at most 1 with an entry 1 in every row and column.
The scalings u, v of the plan diag(u) K diag(v) are balanced (u c, v / c is
the same plan) and absorbed into the potentials and K once a floored entry
could grow by e^15 or a scaling leaves [e^-40, e^40], so nothing overflows; entries
below exp(-60) are held at exp(-60) (their mass is < 1e-26) so the
matrix-vector products never touch denormal numbers, which are slow on x86
(the log-domain steps floor their terms the same way, for the same reason,
see ``_logsumexp_``). Should anything non-finite appear anyway, the block is
redone with log-domain (logsumexp) updates, which cannot overflow.

Speed. The iteration is over-relaxed (Thibault et al. 2017, "Overrelaxed
Sinkhorn-Knopp algorithm"): u <- u^(1-omega) (a / K v)^omega, and likewise v.
omega = 1 is plain Sinkhorn. A block whose marginal error grows is rolled back
and omega is halved towards 1, so the iteration never diverges. With the
default omega = 1.7 the solver reaches a given marginal error at eps = 0.01 in
about 5x fewer iterations than plain Sinkhorn; 1.6 to 1.8 was best on every
cost structure we measured (smooth trajectories, Gaussian clouds, squared
euclidean, a demo against itself), see docs/benchmarks.md. omega is then raised
from the convergence rate seen between checks (`_raise_omega`): problems that
converge slowly (many demo sets) want 1.85-1.9. The checks themselves are spaced
by extrapolating that rate to ``tol`` (`_next_block`).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from otil.ot._common import marginal_error

# Kernel entries are floored at exp(-60) (padding is masked to exact 0): keeps
# float32 away from denormals; the mass this adds is below n*m*exp(-30) ~ 4e-7
# for n = m = 2000 even after in-place absorption of scalings up to e^30 in all
# (_REBUILD), below float32's resolution of a unit mass sum.
_LOG_FLOOR = -60.0
_FLOOR = math.exp(_LOG_FLOOR)
_REBUILD = 30.0
_L2_BYTES = 1 << 20


def _mv_numpy(K: np.ndarray, v: np.ndarray) -> np.ndarray:
    if K.shape[0] == 1:
        return (K[0] @ v[0])[None]
    return np.stack([K[i] @ v[i] for i in range(K.shape[0])])


def _mvT_numpy(K: np.ndarray, u: np.ndarray) -> np.ndarray:
    if K.shape[0] == 1:
        return (u[0] @ K[0])[None]
    return np.stack([u[i] @ K[i] for i in range(K.shape[0])])


def _mv_torch(K: Tensor, v: Tensor) -> Tensor:
    return torch.bmm(K, v.unsqueeze(-1)).squeeze(-1)


def _mvT_torch(K: Tensor, u: Tensor) -> Tensor:
    return torch.bmm(u.unsqueeze(-2), K).squeeze(-2)


def _plan(alpha: Tensor, beta: Tensor, C: Tensor, eps: float, keep_r: Tensor, keep_c: Tensor,
          blocked: Tensor | None = None) -> Tensor:
    """The plan (or a kernel to rebuild from) exp(alpha_i + beta_j - C_ij / eps), floored at exp(_LOG_FLOOR);
    potentials in units of eps; exactly 0 in padded rows and columns and where ``blocked`` is True.

    Built in one new tensor with in-place passes. Blocked entries and padded lines go to -inf before the exp:
    potentials can be large there (a padded column's potential is 0 while a row's reaches C / eps, about 200
    for the cosine cost at eps 0.01), and exp would overflow float32 (and a product zeroing it make NaN).
    """
    alpha, beta = alpha.masked_fill(~keep_r, -math.inf), beta.masked_fill(~keep_c, -math.inf)
    X = torch.add(alpha.unsqueeze(-1), beta.unsqueeze(-2)).sub_(C, alpha=1.0 / eps).clamp_(min=_LOG_FLOOR)
    if blocked is not None:
        X.masked_fill_(blocked, -math.inf)
    P = _exp_(X)
    _zero_padding_(P, keep_r, keep_c)  # the clamp lifted padding to the floor
    return P


def _exp_(X: Tensor) -> Tensor:
    """exp in place. On CPU through NumPy, whose float32 exp is about 2x torch's here: measured on a
    500 x 500 kernel (arguments in [-60, 0], one thread, 2-core AMD EPYC), the c-transform kernel took
    0.46 ms with torch's exp and 0.32 ms with NumPy's; results agree to 1 ulp."""
    if X.device.type == "cpu" and X.dtype in (torch.float32, torch.float64) and X.is_contiguous():
        x = X.numpy()
        np.exp(x, out=x)
        return X
    return X.exp_()


def _logsumexp_(X: Tensor, dim: int, blocked: Tensor | None = None) -> Tensor:
    """log sum_dim exp(X), overwriting X; terms below exp(_LOG_FLOOR) times the largest count as that.

    Written here because torch.logsumexp (and exp) on CPU take a 10-25x slower path whenever a
    result falls in float32's denormal range (arguments from about -87 to -104), where -C / eps
    often lands (it reaches -200 for the cosine cost at eps = 0.01). Measured, one thread: the
    log step of one shipped walker or cheetah demo against the 9 others, 81-86 ms with
    torch.logsumexp, 5.8 ms with this; results equal (the floor adds at most n * exp(-60) ~ 1e-23
    of relative mass). Rows whose largest entry is -inf (none in a solve: every row and column
    has some mass) stay -inf. Where ``blocked`` (a boolean mask) is True a term counts exactly 0.
    """
    if blocked is not None:
        X.masked_fill_(blocked, -math.inf)
    m = X.amax(dim=dim, keepdim=True)
    finite = torch.isfinite(m)
    m = torch.where(finite, m, torch.zeros_like(m))
    E = X.sub_(m).clamp_(min=_LOG_FLOOR)
    if blocked is not None:
        E.masked_fill_(blocked, -math.inf)
    out = E.exp_().sum(dim).log_().add_(m.squeeze(dim))
    return out.masked_fill_(~finite.squeeze(dim), -math.inf)


def _log_step(alpha: Tensor, beta: Tensor, C: Tensor, eps: float, la: Tensor, lb: Tensor,
              blocked: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """One log-domain Sinkhorn iteration (always finite), one batch element at a time for memory."""
    r = range(C.shape[0])
    bk = (lambda k: None) if blocked is None else (lambda k: blocked[k])
    alpha = torch.stack([la[k] - _logsumexp_(C[k].mul(-1.0 / eps).add_(beta[k]), dim=-1, blocked=bk(k)) for k in r])
    beta = torch.stack([lb[k] - _logsumexp_(C[k].mul(-1.0 / eps).add_(alpha[k].unsqueeze(-1)), dim=-2, blocked=bk(k))
                        for k in r])
    return alpha, beta


def _safe_log(w: Tensor) -> Tensor:
    return torch.where(w > 0, w, torch.ones_like(w)).log().masked_fill(w <= 0, -math.inf)


def _scaling_block(xp, K, a, b, keep_r, keep_c, u, v, Kv, w: float, steps: int, mv, mvT):
    """``steps`` over-relaxed Sinkhorn iterations on a fixed stabilised kernel K, from scalings u, v and Kv = K v.

    Written once for NumPy (CPU) and torch (accelerators): ``xp`` is the array
    module, ``mv`` / ``mvT`` the batched products. Padded rows / columns have
    all-zero kernel rows / columns, so their scaling (0 / 0) is reset to 1 by
    ``where`` and they move no mass (``keep_r`` / ``keep_c`` are None when there is
    no padding). Returns new u, v (the inputs are not modified), K^T u and K v of them: the plan
    diag(u) K diag(v) has the row sums u * (K v) and the column sums v * (K^T u), so the convergence
    check needs no product of its own, and the next block starts from K v (two products per iteration).
    """
    Ktu = None
    for _ in range(steps):
        un = a / Kv
        u = un if w == 1.0 else un * (u / un) ** (1.0 - w)  # = un^w u^(1-w), one power
        if keep_r is not None:
            u = xp.where(keep_r, u, 1.0)
        Ktu = mvT(K, u)
        vn = b / Ktu
        v = vn if w == 1.0 else vn * (v / vn) ** (1.0 - w)
        if keep_c is not None:
            v = xp.where(keep_c, v, 1.0)
        Kv = mv(K, v)
    return u, v, Ktu, Kv


def _c_transform_kernel(C: Tensor, eps: float, keep_r: Tensor, keep_c: Tensor, blocked: Tensor | None,
                        out: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """Potentials from two c-transforms and their stabilised kernel, without an exp in the potentials.

    alpha_i = -max_j (-C_ij / eps), then beta_j = -max_i (alpha_i - C_ij / eps) (units of eps), so that
    K_ij = exp(alpha_i + beta_j - C_ij / eps) is at most 1 with an entry exactly 1 in every row and every
    column: the scaling iterations start from a kernel in which all rows and columns carry mass, whatever
    the scale of C / eps. (A log-domain Sinkhorn step does the same with two logsumexps, each with an exp
    pass; these are two max-reductions.) Padded rows and columns, and blocked
    entries, are exactly 0 in K; other entries are floored at exp(_LOG_FLOOR).
    """
    if blocked is None and bool(keep_r.all()) and bool(keep_c.all()):  # the common case, in 6 passes over K, not 8
        alpha = C.amin(-1).mul_(1.0 / eps)
        S = torch.sub(alpha.unsqueeze(-1), C, alpha=1.0 / eps, out=out)  # alpha_i - C_ij / eps in one pass
        beta = S.amax(-2).neg_()
        _exp_(S.add_(beta.unsqueeze(-2)).clamp_(min=_LOG_FLOOR))
        return alpha, beta, S
    S = torch.mul(C, -1.0 / eps, out=out) if out is not None else C.mul(-1.0 / eps)
    if blocked is not None:
        S.masked_fill_(blocked, -math.inf)
    if not bool(keep_r.all()):  # padding takes no part in the maxima
        S.masked_fill_(~keep_r.unsqueeze(-1), -math.inf)
    if not bool(keep_c.all()):
        S.masked_fill_(~keep_c.unsqueeze(-2), -math.inf)
    alpha = S.amax(-1).neg_()
    alpha = torch.where(torch.isfinite(alpha), alpha, torch.zeros_like(alpha))  # padded rows: no finite entry
    S.add_(alpha.unsqueeze(-1))
    beta = S.amax(-2).neg_()
    beta = torch.where(torch.isfinite(beta), beta, torch.zeros_like(beta))
    S.add_(beta.unsqueeze(-2))
    # the clamp lifts -inf (padding, blocked) to the floor: those entries are zeroed again after the exp
    zero = torch.isneginf(S) if (blocked is not None or not bool(keep_r.all() and keep_c.all())) else None
    _exp_(S.clamp_(min=_LOG_FLOOR))
    if zero is not None:
        S.masked_fill_(zero, 0.0)
    return alpha, beta, S


#: a warm start's columns are lifted until their largest kernel entry is at least exp(-_WARM_LIFT)
_WARM_LIFT = 10.0


def _warm_kernel(C: Tensor, eps: float, beta0: Tensor, keep_r: Tensor, keep_c: Tensor, blocked: Tensor | None,
                 out: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """Potentials and stabilised kernel from given column potentials ``beta0`` (units of eps): a warm start.

    alpha_i = -max_j (beta0_j - C_ij / eps) (the c-transform of beta0), so every row of
    K_ij = exp(alpha_i + beta_j - C_ij / eps) has an entry exactly 1; beta = beta0 except where a column's
    largest entry would be below exp(-_WARM_LIFT), which is lifted to that (a column that the start gives
    almost no mass would otherwise need a scaling of e^60 to reach its weight). The fixed point, and so the
    plan to within ``tol``, does not depend on the start; the iterations do. Measured on Freeway's rewards
    (an agent episode of 2042 steps against 10 demos, motion_encoder, eps 0.01): starting from the
    potentials of the agent's previous episode (or one 15 episodes earlier) took 20-80 iterations per demo
    where two c-transforms took 50-320, a solve about 3x faster (docs/benchmarks/atari.md, 2026-12-24).
    """
    # padded columns start at -inf, so the first pass masks them; blocked entries and padded rows are filled
    beta_in = torch.where(keep_c, beta0.to(C.dtype), torch.full_like(beta0, -math.inf, dtype=C.dtype))
    S = torch.sub(beta_in.unsqueeze(-2), C, alpha=1.0 / eps, out=out)  # beta0_j - C_ij / eps
    if blocked is not None:
        S.masked_fill_(blocked, -math.inf)
    if not bool(keep_r.all()):
        S.masked_fill_(~keep_r.unsqueeze(-1), -math.inf)
    alpha = S.amax(-1).neg_()
    alpha = torch.where(torch.isfinite(alpha), alpha, torch.zeros_like(alpha))
    S.add_(alpha.unsqueeze(-1))
    lift = S.amax(-2).neg_().sub_(_WARM_LIFT).clamp_(min=0.0)  # columns whose largest entry is below e^-LIFT
    lift = torch.where(keep_c & torch.isfinite(lift), lift, torch.zeros_like(lift))
    beta = torch.where(keep_c, beta0.to(C.dtype), torch.zeros_like(lift)) + lift
    if bool((lift > 0).any()):
        S.add_(lift.unsqueeze(-2))
    _exp_(S.clamp_(min=_LOG_FLOOR))  # the clamp lifts -inf to the floor: blocked entries and padding zeroed again
    if blocked is not None:
        S.masked_fill_(blocked, 0.0)
    _zero_padding_(S, keep_r, keep_c)
    return alpha, beta, S


def _solve(
    C: Tensor, a: Tensor, b: Tensor, *, eps: float, max_iter: int, tol: float, check_every: int, omega: float, method: str,
    blocked: Tensor | None = None, out: Tensor | None = None, init_beta: Tensor | None = None,
) -> tuple[Tensor, Tensor, Tensor, int, Tensor, Tensor | None]:
    """Sinkhorn on a batch (B, n, m); returns (K, u, v, iterations, marginal error (B,), beta (B, m)), the plan
    being diag(u) K diag(v) (its caller builds it, or only what it needs of it: `sinkhorn_row_costs`), and
    beta the column potentials of that plan in units of eps (None for ``method="log"``).

    ``blocked``: None, or a boolean (B, n, m), True where the plan must be exactly 0 (a mask's False).
    ``out``: a (B, n, m) tensor K may be built in (the returned K is then usually ``out``).
    ``init_beta``: column potentials (B, m) in units of eps to start from (`_warm_kernel`), e.g. a previous
    solve's against the same columns; None starts from two c-transforms.
    """
    keep_r, keep_c = a > 0, b > 0
    if method == "log":
        P, it, err = _solve_log(C, a, b, _safe_log(a), _safe_log(b), keep_r, keep_c, eps=eps, max_iter=max_iter,
                                tol=tol, check_every=check_every, blocked=blocked)
        return P, torch.ones_like(a), torch.ones_like(b), it, err, None
    cpu = C.device.type == "cpu"
    if cpu:
        xp, mv, mvT = np, _mv_numpy, _mvT_numpy
        a_x, b_x, kr_x, kc_x = a.numpy(), b.numpy(), keep_r.numpy(), keep_c.numpy()
    else:
        xp, mv, mvT = torch, _mv_torch, _mvT_torch
        a_x, b_x, kr_x, kc_x = a, b, keep_r, keep_c
    if bool(keep_r.all()):
        kr_x = None
    if bool(keep_c.all()):
        kc_x = None
    as_t = torch.from_numpy if cpu else (lambda x: x)

    # The kernel and the scalings u, v, with the plan diag(u) K diag(v). The scalings are absorbed into the
    # potentials and K (three passes over K) only when they have grown large (_ABSORB, _GAUGE), not after
    # every block: profiled, absorbing after every block (and the rebuilds it led to) took about a sixth of
    # an otil states reward. Every check below works on the scalings' extremes (one scalar per problem), not
    # on their logarithms: a block's bookkeeping is a handful of small operations.
    if init_beta is None:
        alpha, beta, K = _c_transform_kernel(C, eps, keep_r, keep_c, blocked, out)
    else:
        alpha, beta, K = _warm_kernel(C, eps, init_beta, keep_r, keep_c, blocked, out)
    Kx = K.numpy() if cpu else K
    u, v = xp.ones_like(a_x), xp.ones_like(b_x)
    Kv = mv(Kx, v)
    if init_beta is not None:
        # u matched to the given potentials first (a plain half-step): an over-relaxed step from u = 1 would
        # move away from a start that is already the fixed point (measured: 37 iterations from the converged
        # potentials at omega 1.7, 5 with this)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = a_x / Kv
        if kr_x is not None:
            u = xp.where(kr_x, u, 1.0)
    drift = 0.0  # scalings absorbed in place since K was built from the potentials
    it = 0
    w = float(omega)
    prev_err = math.inf
    err = torch.full_like(a[..., 0], math.inf)
    block, last = check_every, (0, math.inf)
    adapt = w > 1.0 and _ADAPT
    w_good = w  # the largest omega whose block lowered the error
    # below this the error's decay is set by rounding, not by the iteration: the rate says nothing about omega
    rounding = 1e3 * torch.finfo(C.dtype).eps
    while it < max_iter:
        steps = min(block, max_iter - it)
        it += steps
        # Overflow inside a diverging block is detected below and rolled back.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            un, vn, Ktu, Kvn = _scaling_block(xp, Kx, a_x, b_x, kr_x, kc_x, u, v, Kv, w, steps, mv, mvT)
            err_x = xp.abs(un * Kvn - a_x).sum(-1) + xp.abs(vn * Ktu - b_x).sum(-1)  # padding: 0 - 0
            umax, vmax = xp.amax(un, -1), xp.amax(vn, -1)
            umin, vmin = xp.amin(un, -1), xp.amin(vn, -1)
            ok = bool(xp.isfinite(err_x).all()) and bool(umin.min() > 0) and bool(vmin.min() > 0)
        block_err = float(err_x.max()) if ok else math.inf
        if ok and not (w > 1.0 and block_err > prev_err * (_SLACK if w > w_good else 1.0)):
            u, v, Kv, err = un, vn, Kvn, as_t(err_x)
            if block_err <= prev_err:
                w_good = w
            # u c, v / c is the same plan: balance the two (their largest entries equal) so that neither drifts
            # towards overflow; K v scales with v
            lumax, lvmax, lumin = xp.log(umax), xp.log(vmax), xp.log(umin)
            c = (lumax - lvmax) / 2.0
            s = xp.exp(c)[..., None]
            u, v, Kv = u / s, v * s, Kv * s
            # An entry held at the floor stands for one below it; scaled by u_i v_j it stays below
            # floor * e^(max log u + max log v) in the plan (the same before and after balancing): that growth,
            # not the gauge, is what must stay small.
            grow = float((lumax + lvmax).max())
            gauge = float(xp.maximum(lumax - c, c - lumin).max())  # the balanced log u's largest magnitude
            if grow > _ABSORB or gauge > _GAUGE:  # absorb: potentials, K in place or rebuilt
                alpha, beta = alpha + as_t(xp.log(u)), beta + as_t(xp.log(v))
                drift += max(grow, 0.0)
                if drift < _REBUILD:
                    K.mul_(as_t(u).unsqueeze(-1)).mul_(as_t(v).unsqueeze(-2))
                    _floor_(K, blocked, keep_r, keep_c)
                else:
                    K = _plan(alpha, beta, C, eps, keep_r, keep_c, blocked)
                Kx = K.numpy() if cpu else K
                u, v = xp.ones_like(a_x), xp.ones_like(b_x)
                Kv = mv(Kx, v)
                if drift >= _REBUILD:
                    # The iterate was on a kernel whose floored entries had grown (by up to e^drift, and by the
                    # block's own growth within it); the rebuilt kernel is exact, so its error is what counts.
                    # Measured on a shipped hopper demo: 2e-4 before the rebuild, 4.6e-2 after.
                    err = as_t(xp.abs(Kv - a_x).sum(-1) + xp.abs(mvT(Kx, u) - b_x).sum(-1))  # u = v = 1
                    drift = 0.0
        elif w > 1.0:
            # Roll the block back (u, v, K v and K are untouched), relax omega.
            w = w_good if w > w_good else (1.0 if w < 1.1 else 1.0 + (w - 1.0) / 2.0)
            w_good = w
            block, adapt = check_every, False
            continue
        else:  # plain Sinkhorn failed in float arithmetic: log-domain steps from the last good potentials
            la, lb = _safe_log(a), _safe_log(b)
            alpha, beta = alpha + as_t(xp.log(u)), beta + as_t(xp.log(v))
            for _ in range(steps):
                alpha, beta = _log_step(alpha, beta, C, eps, la, lb, blocked)
            K = _plan(alpha, beta, C, eps, keep_r, keep_c, blocked)
            Kx = K.numpy() if cpu else K
            u, v, drift = xp.ones_like(a_x), xp.ones_like(b_x), 0.0
            Kv = mv(Kx, v)
            err = marginal_error(K, a, b)
        prev_err = float(err.max())
        if prev_err < tol:
            break
        log_rate = _log_rate(last, (it, prev_err))
        block = _next_block(log_rate, it, prev_err, tol, check_every)
        if adapt and prev_err > rounding and log_rate is not None:
            w = _raise_omega(math.exp(log_rate), w)
        last = (it, prev_err)
    return K, as_t(u), as_t(v), it, err, beta + as_t(xp.log(v))


_ADAPT = True  # raise omega from the observed rate (False: the fixed omega of before, for A/B measurements)
_OMEGA_MAX = 1.95
_SLACK = 2.0  # the first block after omega was raised may raise the error this much (a transient) before it is rolled back


def _log_rate(last: tuple[int, float], now: tuple[int, float]) -> float | None:
    """log of the marginal error's decay per iteration between two checks (iteration, error); None unless it fell."""
    (j, e_j), (k, e_k) = last, now
    if not (0.0 < e_k < e_j < math.inf) or k <= j:
        return None
    return (math.log(e_k) - math.log(e_j)) / (k - j)


def _raise_omega(lam: float, w: float) -> float:
    """omega for the next block, from the rate lambda per iteration between the last two checks.

    Young's relation for over-relaxation, (lambda + omega - 1)^2 = lambda omega^2 mu^2, gives the rate mu^2
    of plain Sinkhorn, and omega* = 2 / (1 + sqrt(1 - mu^2)) is the best factor for it (Thibault et al. 2017,
    Sec. 3; Lehmann et al. 2022, "A note on overrelaxation in the Sinkhorn algorithm"). Where lambda is at
    most about omega - 1, omega is at or above the optimum and is kept. omega is only raised (at most to
    _OMEGA_MAX), and `_solve` returns to the last omega that lowered the error once a raised one does not.
    Measured on the shipped demo sets (each demo against the other 9, otil preset): 1.6x-2.3x fewer
    iterations on walker, cheetah, cartpole and finger demos, the same on the synthetic headline and reacher.
    """
    if lam <= w - 1.0 + 0.02:
        return w
    mu2 = min((lam + w - 1.0) ** 2 / (lam * w * w), 1.0)
    return max(w, min(2.0 / (1.0 + math.sqrt(1.0 - mu2)), _OMEGA_MAX))


def _next_block(log_rho: float | None, k: int, e_k: float, tol: float, check_every: int) -> int:
    """Iterations before the next convergence check: Sinkhorn's marginal error falls about geometrically
    (linear convergence, Franklin and Lorenz 1989), so the rate between the last two checks, e_k / e_j =
    rho^(k - j) (``log_rho``: `_log_rate`, None unless the error fell), predicts the n with e_k rho^n = tol
    at iteration k. Capped at the iterations done so far (a block that must be rolled back costs at most as
    much again), and ``check_every`` while the error does not fall.

    A check (marginal error, scaling extremes, balancing) costs about one iteration's two products at
    T = 500, so fixed checks every 5 iterations were a seventh of a solve; and the last fixed block
    overshot tol by 2.5 iterations on average. Measured: docs/benchmarks/rewarder.md (2026-12-21).
    """
    cap = max(check_every, k)
    if log_rho is None:
        return check_every
    if tol <= 0.0:
        return cap
    n = math.ceil((math.log(tol) - math.log(e_k)) / log_rho - 1e-9)
    return int(min(max(n, 1), cap))


_ABSORB = 15.0  # absorb the scalings once max log u + max log v (what a floored entry may grow by) exceeds this
_GAUGE = 40.0  # or once a balanced scaling leaves [e^-40, e^40] (float32 overflows near e^88)


def _floor_(K: Tensor, blocked: Tensor | None, keep_r: Tensor, keep_c: Tensor) -> None:
    """Floor K at exp(_LOG_FLOOR) in place, keeping blocked entries and padding exactly 0."""
    K.clamp_(min=_FLOOR)
    if blocked is not None:
        K.masked_fill_(blocked, 0.0)
    _zero_padding_(K, keep_r, keep_c)


def _zero_padding_(K: Tensor, keep_r: Tensor, keep_c: Tensor) -> None:
    """Zero K's padded rows and columns. On a CPU touching only those (a broadcast product passes over all of K:
    on Freeway's 2042 x 2048 kernels a pass is about 14 ms, as long as 7 of the iteration's products); on an
    accelerator in one broadcast fill (a pass is cheap there, a per-problem loop is not)."""
    for keep, dim in ((keep_r, 0), (keep_c, 1)):  # rows, then columns, of each (n, m) problem
        if bool(keep.all()):
            continue
        if K.device.type != "cpu":
            K.masked_fill_(~keep.unsqueeze(-1 if dim == 0 else -2), 0.0)  # a fill, not a product: inf * 0 is NaN
            continue
        for k in range(K.shape[0]):
            idx = (~keep[k]).nonzero().squeeze(-1)
            if idx.numel():
                K[k].index_fill_(dim, idx, 0.0)


def _solve_log(C: Tensor, a: Tensor, b: Tensor, la: Tensor, lb: Tensor, keep_r: Tensor, keep_c: Tensor, *,
               eps: float, max_iter: int, tol: float, check_every: int,
               blocked: Tensor | None) -> tuple[Tensor, int, Tensor]:
    """``method="log"``: logsumexp updates only, checked every ``check_every`` iterations."""
    alpha, beta = _log_step(torch.zeros_like(a), torch.zeros_like(b), C, eps, la, lb, blocked)
    it = 1
    while it < max_iter:
        steps = min(check_every, max_iter - it)
        it += steps
        for _ in range(steps):
            alpha, beta = _log_step(alpha, beta, C, eps, la, lb, blocked)
        if float(marginal_error(_plan(alpha, beta, C, eps, keep_r, keep_c, blocked), a, b).max()) < tol:
            break
    P = _plan(alpha, beta, C, eps, keep_r, keep_c, blocked)
    return P, it, marginal_error(P, a, b)


