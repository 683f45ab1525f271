"""Dynamic time warping and its relatives: DTW, soft-DTW, Gromov-DTW.

An alignment of sequences x_1..x_n and y_1..y_m is a monotone path A in
{0, 1}^{n x m} from (1, 1) to (n, m) with steps (1, 0), (0, 1), (1, 1).

- ``dtw``: the path minimising <C, A>, by the dynamic program
  R_ij = C_ij + min(R_{i-1,j-1}, R_{i-1,j}, R_{i,j-1}).
- ``soft_dtw`` (Cuturi & Blondel 2017): min replaced by the soft minimum
  min_g(x) = -g log sum_k exp(-x_k / g). The value R_nm is smooth in C and its
  gradient E = dR_nm / dC is the *expected alignment* (Cuturi & Blondel,
  Algorithm 2), which serves as the alignment matrix of Eq. (5).
- ``gdtw`` (Cohen et al. 2021, "Aligning time series on incomparable
  spaces"): min_A sum_ijkl (C1_ik - C2_jl)^2 A_ij A_kl over paths, the
  quadratic objective of Eq. (6), by the paper's Frank-Wolfe-style iteration
  A <- DTW(L(A)) with L(A)_ij = sum_kl (C1_ik - C2_jl)^2 A_kl, stopping when the
  path repeats or the energy stops falling.

The dynamic programs sweep anti-diagonals (cells with i + j fixed depend only
on the two previous diagonals), vectorised over the batch and the diagonal.
Lengths come from the weights (zeros only as trailing padding); batch elements
of equal lengths are solved together. Alignments are 0/1 paths (or expected
alignments in [0, 1]), not unit-mass couplings: the rewarder rescales them.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Literal, overload

import numpy as np
import torch
from torch import Tensor

from otil.ot._common import OTInputError, SolverInfo, check_cost, check_weights, lengths_from_weights, prepare


def _diagonals(n: int, m: int):
    """Yield (i, j) index arrays (1-based, into (n+2, m+2) tables) per anti-diagonal."""
    for k in range(2, n + m + 1):
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        yield i, k - i


def _softmin3(x: np.ndarray, y: np.ndarray, z: np.ndarray, gamma: float) -> np.ndarray:
    lo = np.minimum(np.minimum(x, y), z)
    s = np.exp(-(x - lo) / gamma) + np.exp(-(y - lo) / gamma) + np.exp(-(z - lo) / gamma)
    return lo - gamma * np.log(s)


def _forward(C: np.ndarray, gamma: float | None) -> np.ndarray:
    """DP table R of shape (B, n+2, m+2); R[:, 0, 0] = 0, other borders +inf."""
    B, n, m = C.shape
    R = np.full((B, n + 2, m + 2), np.inf)
    R[:, 0, 0] = 0.0
    for i, j in _diagonals(n, m):
        a, b, c = R[:, i - 1, j - 1], R[:, i - 1, j], R[:, i, j - 1]
        best = np.minimum(np.minimum(a, b), c) if gamma is None else _softmin3(a, b, c, gamma)
        R[:, i, j] = C[:, i - 1, j - 1] + best
    return R


def _backtrack(R: np.ndarray, n: int, m: int) -> np.ndarray:
    """0/1 path matrices (B, n, m) of the hard DTW tables R."""
    B = R.shape[0]
    A = np.zeros((B, n, m))
    rows = np.arange(B)
    i = np.full(B, n)
    j = np.full(B, m)
    while True:
        A[rows, i - 1, j - 1] = 1.0
        done = (i == 1) & (j == 1)
        if done.all():
            return A
        cand = np.stack([R[rows, i - 1, j - 1], R[rows, i - 1, j], R[rows, i, j - 1]], -1)
        step = cand.argmin(-1)
        step = np.where(done, -1, step)
        i = i - ((step == 0) | (step == 1))
        j = j - ((step == 0) | (step == 2))


def _expected_alignment(C: np.ndarray, R: np.ndarray, gamma: float) -> np.ndarray:
    """Cuturi & Blondel (2017), Algorithm 2: E = d softDTW / d C, shape (B, n, m)."""
    B, n, m = C.shape
    Cp = np.zeros((B, n + 2, m + 2))
    Cp[:, 1 : n + 1, 1 : m + 1] = C
    R = R.copy()
    R[:, :, m + 1] = -np.inf
    R[:, n + 1, :] = -np.inf
    R[:, n + 1, m + 1] = R[:, n, m]
    E = np.zeros((B, n + 2, m + 2))
    E[:, n + 1, m + 1] = 1.0
    for i, j in reversed(list(_diagonals(n, m))):
        r = R[:, i, j]
        wa = np.exp((R[:, i + 1, j] - r - Cp[:, i + 1, j]) / gamma)
        wb = np.exp((R[:, i, j + 1] - r - Cp[:, i, j + 1]) / gamma)
        wc = np.exp((R[:, i + 1, j + 1] - r - Cp[:, i + 1, j + 1]) / gamma)
        E[:, i, j] = E[:, i + 1, j] * wa + E[:, i, j + 1] * wb + E[:, i + 1, j + 1] * wc
    return E[:, 1 : n + 1, 1 : m + 1]


def _by_length(a: Tensor, b: Tensor) -> dict[tuple[int, int], list[int]]:
    ns = lengths_from_weights(a, "a").tolist()
    ms = lengths_from_weights(b, "b").tolist()
    groups: dict[tuple[int, int], list[int]] = defaultdict(list)
    for k, nm in enumerate(zip(ns, ms)):
        groups[nm].append(k)
    return groups


def _solve(C: Tensor, a: Tensor | None, b: Tensor | None, gamma: float | None) -> tuple[Tensor, SolverInfo]:
    C, Cb, ab, bb, batch = prepare(C, a, b)
    Cn = Cb.detach().cpu().double().numpy()
    A = np.zeros_like(Cn)
    value = np.zeros(Cn.shape[0])
    for (n, m), idx in _by_length(ab, bb).items():
        sub = Cn[idx, :n, :m]
        R = _forward(sub, gamma)
        A[np.ix_(idx, range(n), range(m))] = _backtrack(R, n, m) if gamma is None else _expected_alignment(sub, R, gamma)
        value[idx] = R[:, n, m]
    P = torch.from_numpy(A).to(dtype=C.dtype, device=C.device).reshape(C.shape)
    zero = torch.zeros(batch, dtype=C.dtype, device=C.device)
    info = SolverInfo(iterations=1, marginal_error=zero, converged=True, value=torch.from_numpy(value).to(dtype=C.dtype, device=C.device).reshape(batch))
    return P, info


@overload
def dtw(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, return_info: Literal[False] = ...) -> Tensor: ...
@overload
def dtw(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def dtw(C: Tensor, a: Tensor | None = None, b: Tensor | None = None, *, return_info: bool = False) -> Tensor | tuple[Tensor, SolverInfo]:
    """DTW path (0/1 matrix, same shape as ``C``); ``info.value`` is the DTW cost <C, A>."""
    P, info = _solve(C, a, b, None)
    return (P, info) if return_info else P


@overload
def soft_dtw(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, gamma: float = ..., return_info: Literal[False] = ...) -> Tensor: ...
@overload
def soft_dtw(C: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, gamma: float = ..., return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def soft_dtw(C: Tensor, a: Tensor | None = None, b: Tensor | None = None, *, gamma: float = 0.01, return_info: bool = False) -> Tensor | tuple[Tensor, SolverInfo]:
    """Soft-DTW expected alignment E = d softDTW_gamma(C) / dC; ``info.value`` is softDTW_gamma(C).

    ``gamma`` is the soft-min temperature, in the units of ``C`` (-> 0 recovers DTW).
    """
    if not (isinstance(gamma, (int, float)) and gamma > 0):
        raise OTInputError(f"gamma must be a positive number, got {gamma!r}")
    P, info = _solve(C, a, b, float(gamma))
    return (P, info) if return_info else P


def quadratic_tensor(C1: Tensor, C2: Tensor, A: Tensor) -> Tensor:
    """L(A)_ij = sum_kl (C1_ik - C2_jl)^2 A_kl for symmetric C1 (n, n), C2 (m, m), batched.

    Expanded as (C1^2 A 1)_i + (C2^2 A^T 1)_j - 2 (C1 A C2)_ij, which holds for
    any A (no marginal constraint), so it serves paths and couplings alike.
    """
    rows = A.sum(-1, keepdim=True)  # (B, n, 1)
    cols = A.sum(-2, keepdim=True)  # (B, 1, m)
    return (C1 * C1) @ rows + cols @ (C2 * C2) - 2.0 * (C1 @ A @ C2)


def _check_square(C: Tensor, name: str) -> Tensor:
    C = check_cost(C, name)
    if C.shape[-1] != C.shape[-2]:
        raise OTInputError(f"{name} must be square (..., n, n), got shape {tuple(C.shape)}")
    return C


def gromov_inputs(
    C1: Tensor, C2: Tensor, a: Tensor | None, b: Tensor | None
) -> tuple[Tensor, Tensor, Tensor, Tensor, torch.Size, torch.dtype]:
    """Validate intra-costs and weights of a Gromov problem; broadcast batch dims, float64.

    Returns (C1, C2, a, b, batch shape, the caller's dtype for the output).
    """
    C1 = _check_square(C1, "C1")
    C2 = _check_square(C2, "C2")
    out_dtype = C1.dtype
    batch = torch.broadcast_shapes(C1.shape[:-2], C2.shape[:-2])
    n, m = C1.shape[-1], C2.shape[-1]
    C1 = torch.broadcast_to(C1, batch + (n, n)).double()
    C2 = torch.broadcast_to(C2, batch + (m, m)).double()
    probe = torch.zeros(batch + (n, m), dtype=torch.float64, device=C1.device)
    a = check_weights(a, probe, -2, "a")
    b = check_weights(b, probe, -1, "b")
    return C1, C2, a, b, batch, out_dtype


@overload
def gdtw(C1: Tensor, C2: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, gamma: float | None = ..., max_iter: int = ..., return_info: Literal[False] = ...) -> Tensor: ...
@overload
def gdtw(C1: Tensor, C2: Tensor, a: Tensor | None = ..., b: Tensor | None = ..., *, gamma: float | None = ..., max_iter: int = ..., return_info: Literal[True]) -> tuple[Tensor, SolverInfo]: ...


@torch.no_grad()
def gdtw(
    C1: Tensor,
    C2: Tensor,
    a: Tensor | None = None,
    b: Tensor | None = None,
    *,
    gamma: float | None = None,
    max_iter: int = 20,
    return_info: bool = False,
) -> Tensor | tuple[Tensor, SolverInfo]:
    """Gromov-DTW alignment between sequences living in different spaces.

    Args:
        C1: intra-sequence costs of the first sequences ``(..., n, n)``.
        C2: intra-sequence costs of the second ``(..., m, m)``; batch dims broadcast.
        a: weights of the first sequences (only their lengths matter: trailing zeros are padding).
        b: weights of the second sequences, likewise.
        gamma: None for hard DTW steps, else soft-DTW steps with this temperature.
        max_iter: cap on DTW solves.

    Returns:
        The alignment ``(..., n, m)``; ``info.value`` is the GDTW energy
        sum_ij L(A)_ij A_ij of the returned path.
    """
    C1, C2, a, b, batch, out_dtype = gromov_inputs(C1, C2, a, b)
    n, m = C1.shape[-1], C2.shape[-1]
    # Padding rows/columns of the intra costs must not pull the path: zero them.
    C1 = C1 * (a > 0).unsqueeze(-1) * (a > 0).unsqueeze(-2)
    C2 = C2 * (b > 0).unsqueeze(-1) * (b > 0).unsqueeze(-2)
    na = lengths_from_weights(a, "a").unsqueeze(-1).unsqueeze(-1)
    mb = lengths_from_weights(b, "b").unsqueeze(-1).unsqueeze(-1)
    # Start from the straight path: DTW on the distance to the diagonal.
    ii = torch.arange(n, dtype=torch.float64, device=C1.device).view(n, 1)
    jj = torch.arange(m, dtype=torch.float64, device=C1.device).view(1, m)
    line = (ii / (na - 1).clamp(min=1) - jj / (mb - 1).clamp(min=1)).abs()
    step = (lambda L: soft_dtw(L, a, b, gamma=gamma)) if gamma else (lambda L: dtw(L, a, b))
    A = step(line)
    best_A, best_E = A, (quadratic_tensor(C1, C2, A) * A).sum((-2, -1))
    it = 0
    for it in range(1, max_iter + 1):
        L = quadratic_tensor(C1, C2, A)
        A_new = step(L)  # DTW is well posed for costs of any sign
        E_new = (quadratic_tensor(C1, C2, A_new) * A_new).sum((-2, -1))
        better = E_new < best_E - 1e-12 * best_E.abs()
        if not better.any():
            break
        best_A = torch.where(better[..., None, None], A_new, best_A)
        best_E = torch.where(better, E_new, best_E)
        A = best_A
    zero = torch.zeros(batch, dtype=out_dtype, device=best_A.device)
    P = best_A.to(out_dtype)
    if not return_info:
        return P
    return P, SolverInfo(iterations=it, marginal_error=zero, converged=True, value=best_E.to(out_dtype))
