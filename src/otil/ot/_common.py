"""Input checks and small helpers shared by the solvers of [`otil.ot`][otil.ot].

Every solver takes a cost tensor ``C`` of shape ``(..., n, m)`` and optional
weights ``a`` of shape ``(..., n)`` and ``b`` of shape ``(..., m)``. Weights are
non-negative; zeros mark padding (an atom that carries no mass), which is how
trajectories of different lengths share one batched call. Weights are
normalised to unit mass per batch element.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor


class OTInputError(ValueError):
    """A solver was given a cost tensor or weights it cannot work with."""


class ConvergenceWarning(UserWarning):
    """A solver stopped at its iteration cap before its tolerance: the plan misses the marginals."""


@dataclass(frozen=True)
class SolverInfo:
    """Diagnostics of one (batched) solve.

    Attributes:
        iterations: iterations run (the same for every batch element).
        marginal_error: per batch element, ``|P 1 - a|_1 + |P^T 1 - b|_1``,
            the total mass misplaced by the returned plan (0 for exact solvers).
        converged: whether every batch element reached the tolerance.
        value: per batch element, the objective the solver minimises
            (``<C, P>`` for linear programs, the GW / GDTW energy otherwise).
        g: the column dual potentials ``(..., m)`` in cost units, where the solver has them (`sinkhorn` and
            `sinkhorn_row_costs` with the stabilised method, else None): the plan is
            P_ij = exp((f_i + g_j - C_ij) / eps) for some f. Passed back as ``init_g``, they warm-start a
            solve against the same columns (the next agent episode against the same demo).
    """

    iterations: int
    marginal_error: Tensor
    converged: bool
    value: Tensor
    g: Tensor | None = None


def check_cost(C: Tensor, name: str = "C") -> Tensor:
    """Return ``C`` as a floating tensor of at least 2 dims, or raise."""
    if not isinstance(C, Tensor):
        raise OTInputError(f"{name} must be a torch.Tensor, got {type(C).__name__}")
    if C.ndim < 2:
        raise OTInputError(f"{name} must have shape (..., n, m), got shape {tuple(C.shape)}")
    if C.shape[-1] == 0 or C.shape[-2] == 0:
        raise OTInputError(f"{name} has an empty side: shape {tuple(C.shape)}")
    if not C.is_floating_point():
        C = C.to(torch.get_default_dtype())
    # A sum is NaN or inf whenever an entry is, and costs one pass without a mask; only when it is not
    # finite (an entry is, or finite entries overflow the sum) are the entries checked one batch element
    # at a time (never a full-size mask). Measured: the elementwise check was 7% of an otil states reward.
    if not bool(torch.isfinite(C.sum())):
        flat = C.reshape(-1, *C.shape[-2:])
        if not all(bool(torch.isfinite(flat[k]).all()) for k in range(flat.shape[0])):
            raise OTInputError(f"{name} contains NaN or inf")
    return C


def check_weights(w: Tensor | None, C: Tensor, side: int, name: str) -> Tensor:
    """Validate weights for dimension ``side`` (-2 rows, -1 columns) of ``C``.

    Returns weights broadcast to ``C.shape[:-2] + (C.shape[side],)`` with unit
    mass per batch element, on ``C``'s device and dtype.
    """
    size = C.shape[side]
    shape = C.shape[:-2] + (size,)
    if w is None:
        return torch.full(shape, 1.0 / size, dtype=C.dtype, device=C.device)
    if not isinstance(w, Tensor):
        w = torch.as_tensor(w)
    w = w.to(dtype=C.dtype, device=C.device)
    if w.shape[-1:] != (size,):
        raise OTInputError(
            f"{name} must have shape (..., {size}) to match C of shape {tuple(C.shape)}, "
            f"got {tuple(w.shape)}"
        )
    if not torch.isfinite(w).all():
        raise OTInputError(f"{name} contains NaN or inf")
    if (w < 0).any():
        raise OTInputError(f"{name} has negative entries; weights must be >= 0")
    try:
        w = torch.broadcast_to(w, shape)
    except RuntimeError:
        raise OTInputError(
            f"{name} of shape {tuple(w.shape)} does not broadcast to the batch shape {tuple(shape)}"
        ) from None
    mass = w.sum(-1, keepdim=True)
    if (mass <= 0).any():
        raise OTInputError(f"{name} has a batch element with zero total mass")
    return w / mass


def flatten_batch(C: Tensor, a: Tensor, b: Tensor) -> tuple[Tensor, Tensor, Tensor, torch.Size]:
    """Reshape ``(..., n, m)`` inputs to one batch dim ``(B, n, m)``."""
    batch = C.shape[:-2]
    n, m = C.shape[-2:]
    return C.reshape(-1, n, m), a.reshape(-1, n), b.reshape(-1, m), batch


def prepare(C: Tensor, a: Tensor | None, b: Tensor | None) -> tuple[Tensor, Tensor, Tensor, Tensor, torch.Size]:
    """Validate ``C``, ``a``, ``b``; return (C, C as (B, n, m), a (B, n), b (B, m), batch shape)."""
    C = check_cost(C)
    a = check_weights(a, C, -2, "a")
    b = check_weights(b, C, -1, "b")
    return (C, *flatten_batch(C, a, b))


def numpy_weights(a: Tensor, b: Tensor) -> tuple[np.ndarray, np.ndarray]:
    """float64 NumPy weights renormalised to exactly balanced masses (for exact solvers)."""
    an = a.detach().cpu().double().numpy()
    bn = b.detach().cpu().double().numpy()
    return an / an.sum(-1, keepdims=True), bn / bn.sum(-1, keepdims=True)


def marginal_error(P: Tensor, a: Tensor, b: Tensor) -> Tensor:
    """``|P 1 - a|_1 + |P^T 1 - b|_1`` per batch element."""
    # sums in P's dtype: an up-cast would copy the whole plan
    return (P.sum(-1).to(a.dtype) - a).abs().sum(-1) + (P.sum(-2).to(b.dtype) - b).abs().sum(-1)


def plan_value(C: Tensor, P: Tensor) -> Tensor:
    """<C, P> per batch element, one dot product each (no full-size temporary;
    a batched bmm of (1, nm) x (nm, 1) is 100x slower on CPU)."""
    n, m = C.shape[-2:]
    Cf, Pf = C.reshape(-1, n * m), P.reshape(-1, n * m).to(C.dtype)
    return torch.stack([torch.dot(Cf[k], Pf[k]) for k in range(Cf.shape[0])]).reshape(C.shape[:-2])


def lengths_from_weights(w: Tensor, name: str) -> Tensor:
    """Valid lengths of prefix-masked weights (zeros only as trailing padding).

    The DTW-family solvers align sequences, so padding must sit at the end.
    """
    positive = w > 0
    lengths = positive.sum(-1)
    idx = torch.arange(w.shape[-1], device=w.device)
    prefix = idx < lengths[..., None]
    if not torch.equal(positive, prefix):
        raise OTInputError(
            f"{name}: DTW-type solvers need zero weights only as trailing padding "
            "(a sequence cannot skip steps)"
        )
    return lengths


def _to_numpy(out: Any) -> Any:
    """Tensors in a solver's result (a plan, a tuple, a `SolverInfo`) as numpy arrays."""
    if isinstance(out, Tensor):
        return out.detach().cpu().numpy()
    if isinstance(out, tuple):
        return tuple(_to_numpy(o) for o in out)
    if isinstance(out, SolverInfo):
        return dataclasses.replace(out, marginal_error=_to_numpy(out.marginal_error), value=_to_numpy(out.value))
    return out


def numpy_io(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Let a solver take numpy arrays and then return numpy, as POT's do (tensors in: tensors out).

    Arrays become tensors of their own dtype (float64 stays float64) on the CPU; the plan and the
    `SolverInfo` tensors come back as arrays.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if not any(isinstance(x, np.ndarray) for x in (*args, *kwargs.values())):
            return fn(*args, **kwargs)

        def conv(x: Any) -> Any:
            return torch.from_numpy(np.ascontiguousarray(x)) if isinstance(x, np.ndarray) else x

        return _to_numpy(fn(*(conv(a) for a in args), **{k: conv(v) for k, v in kwargs.items()}))

    return wrapper
