"""emd, greedy and identity against independent references."""

import numpy as np
import ot as pot
import pytest
import torch
from scipy.optimize import linear_sum_assignment

from otil.ot import OTInputError, emd, greedy, identity


@pytest.mark.parametrize("n", [5, 40])
def test_emd_matches_linear_sum_assignment(rng, n):
    C = rng.uniform(0, 2, size=(3, n, n))
    P = emd(torch.tensor(C))
    for k in range(3):
        r, c = linear_sum_assignment(C[k])
        assert (P[k].numpy() * C[k]).sum() == pytest.approx(C[k][r, c].sum() / n, rel=1e-12)
        ref = np.zeros((n, n)); ref[r, c] = 1 / n
        np.testing.assert_allclose(P[k].numpy(), ref)


def test_emd_without_the_assignment_shortcut_is_the_same_optimum(rng, monkeypatch):
    """assignment=False (the network simplex, as Gromov-Wasserstein's directions take it) on square uniform
    problems: no assignment solve, the assignment's optimal value, and a plan that is a permutation over n."""
    import sys

    emd_module = sys.modules["otil.ot.emd"]  # the module (otil.ot exports the function under its name)

    def refuse(C):
        raise AssertionError("assignment=False called the assignment solver")

    monkeypatch.setattr(emd_module, "linear_sum_assignment", refuse)
    n = 30
    C = rng.uniform(0, 2, size=(2, n, n))
    C[1] = np.round(C[1], 1)  # many ties, as in a GW direction
    P = emd(torch.tensor(C), assignment=False).numpy()
    for k in range(2):
        r, c = linear_sum_assignment(C[k])
        assert (P[k] * C[k]).sum() == pytest.approx(C[k][r, c].sum() / n, rel=1e-12)
        assert np.allclose(np.sort(P[k].ravel())[-n:], 1 / n) and np.allclose(P[k].sum(0), 1 / n)


def test_emd_general_weights_and_padding_match_pot(rng):
    C = rng.uniform(0, 2, size=(2, 8, 11))
    a = np.zeros((2, 8)); a[0] = rng.uniform(size=8); a[1, :5] = rng.uniform(size=5)
    b = np.ones((2, 11)); b[1, 7:] = 0
    a /= a.sum(-1, keepdims=True); b /= b.sum(-1, keepdims=True)
    P, info = emd(torch.tensor(C), torch.tensor(a), torch.tensor(b), return_info=True)
    for k in range(2):
        ref = pot.emd2(a[k], b[k], C[k])
        assert float(info.value[k]) == pytest.approx(ref, rel=1e-10)
    assert info.marginal_error.max() < 1e-12
    assert P[1, 5:].abs().max() == 0 and P[1, :, 7:].abs().max() == 0


def pwil_reference(C: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Direct transcription of PWIL's rewarder loop (Dadashi et al. 2021, Alg. 1)."""
    n, m = C.shape
    P = np.zeros((n, m))
    left = list(b)
    alive = list(range(m))
    for i in range(n):
        weight = a[i]
        norms = [C[i, j] for j in alive]
        while weight > 1e-15:
            k = int(np.argmin(norms))
            j = alive[k]
            if weight >= left[j]:
                P[i, j] += left[j]
                weight -= left[j]
                del alive[k], norms[k]
                left[j] = 0.0
            else:
                P[i, j] += weight
                left[j] -= weight
                weight = 0.0
    return P


@pytest.mark.parametrize("n,m", [(10, 10), (13, 7), (6, 20)])
def test_greedy_matches_pwil_transcription(rng, n, m):
    C = rng.uniform(0, 3, size=(4, n, m))
    P, info = greedy(torch.tensor(C), return_info=True)
    for k in range(4):
        np.testing.assert_allclose(P[k].numpy(), pwil_reference(C[k], np.ones(n) / n, np.ones(m) / m), atol=1e-12)
    assert info.marginal_error.max() < 1e-12


def test_greedy_is_online():
    # The plan of row i depends only on rows <= i.
    C = torch.rand(1, 12, 12, dtype=torch.float64)
    P = greedy(C)
    C2 = C.clone()
    C2[0, 8:] = torch.rand(4, 12, dtype=torch.float64)
    P2 = greedy(C2)
    torch.testing.assert_close(P[0, :8], P2[0, :8])


def test_identity_alignment_pads_with_last_frame():
    P = identity(torch.zeros(4, 6))
    L = 6
    expected = torch.zeros(4, 6)
    for t in range(L):
        expected[min(t, 3), min(t, 5)] += 1 / L
    torch.testing.assert_close(P, expected)
    assert P.sum() == pytest.approx(1.0)
    a = torch.tensor([[0.5, 0.5, 0.0, 0.0]])
    P = identity(torch.zeros(1, 4, 3), a)
    assert P[0, 2:].sum() == 0 and P[0, 1, 2] == pytest.approx(1 / 3)


def test_identity_rejects_holes_in_padding():
    with pytest.raises(OTInputError, match="trailing"):
        identity(torch.zeros(3, 3), torch.tensor([1.0, 0.0, 1.0]))
