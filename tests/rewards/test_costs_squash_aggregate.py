import math

import numpy as np
import pytest
import torch

from otil.rewards import aggregate, concat_demos, cosine, euclidean, sqeuclidean, squash
from otil.rewards.costs import COSTS


def test_costs_match_direct_formulas(rng):
    x = torch.tensor(rng.normal(size=(7, 5)))
    y = torch.tensor(rng.normal(size=(3, 9, 5)))
    torch.testing.assert_close(euclidean(x, y), torch.cdist(x.expand(3, 7, 5), y))
    torch.testing.assert_close(sqeuclidean(x, y), torch.cdist(x.expand(3, 7, 5), y) ** 2)
    ref = 1 - torch.nn.functional.cosine_similarity(x[None, :, None, :], y[:, None, :, :], dim=-1)
    torch.testing.assert_close(cosine(x, y), ref)
    assert cosine(x, y).min() >= 0 and cosine(x, y).max() <= 2


def test_zero_vectors_never_nan():
    x = torch.zeros(3, 4)
    y = torch.randn(5, 4, generator=torch.Generator().manual_seed(0))  # sqrt of float32 cancellation: up to ~1e-3
    for f in (cosine, euclidean, sqeuclidean):
        assert torch.isfinite(f(x, y)).all() and torch.isfinite(f(x, x)).all()
    assert torch.allclose(cosine(x, y), torch.ones(3, 5))
    assert euclidean(y, y).diagonal().abs().max() < 1e-3


def test_cosine_scale_invariance():
    x = torch.randn(6, 3)
    k = torch.rand(6, 1) + 0.1
    assert torch.allclose(cosine(k * x, x).diagonal(), torch.zeros(6), atol=1e-6)


def test_squash_linear_and_pwil_exp():
    x = torch.tensor([-0.01, -0.002])
    assert torch.allclose(squash(x, kind="linear", scale=10, beta=5, T=500, d=24), 10 * x)
    sigma = 5 * 500 / math.sqrt(24)
    assert torch.allclose(squash(x, kind="exp", scale=5, beta=5, T=500, d=24), 5 * torch.exp(sigma * x))
    with pytest.raises(ValueError, match="valid: linear, exp"):
        squash(x, kind="tanh", scale=1, beta=1, T=1, d=1)


def test_aggregates():
    R = torch.tensor([[1.0, 1.0], [3.0, 3.0], [5.0, 7.0]])
    costs = torch.tensor([0.3, 0.1, 0.2])
    assert aggregate(R, costs, kind="mean", top_k=1)[0].tolist() == pytest.approx([3.0, 11 / 3])
    r, chosen = aggregate(R, costs, kind="argmax", top_k=1)
    assert chosen == [1] and r.tolist() == [3.0, 3.0]
    r, chosen = aggregate(R, costs, kind="topk", top_k=2)
    assert chosen == [1, 2] and r.tolist() == [4.0, 5.0]


def test_concat_subsamples_each_demo():
    demos = [np.arange(10)[:, None] + 100 * i for i in range(3)]
    out = concat_demos(demos, stride=3)
    assert out[:, 0].tolist() == [0, 3, 6, 9, 100, 103, 106, 109, 200, 203, 206, 209]


@pytest.mark.parametrize("name", sorted(COSTS))
def test_costs_write_into_out(name):
    x, y = torch.randn(1, 7, 3), torch.randn(4, 5, 3)
    out = torch.full((4, 7, 5), float("nan"))
    got = COSTS[name](x, y, out=out)
    assert got.data_ptr() == out.data_ptr()
    torch.testing.assert_close(got, COSTS[name](x, y))
