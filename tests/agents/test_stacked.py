"""Stacked layers: K plain networks in, the same K functions out, and back again."""

import pytest
import torch
from torch import nn

from otil.agents.stacked import StackedMLP, StackedTrunk, sequential_params, stacked_params


def _mlp(seed: int) -> nn.Sequential:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(5, 16), nn.ReLU(), nn.Linear(16, 16), nn.ReLU(), nn.Linear(16, 3))


def _trunk(seed: int) -> nn.Sequential:
    torch.manual_seed(seed)
    t = nn.Sequential(nn.Linear(5, 8), nn.LayerNorm(8), nn.Tanh())
    with torch.no_grad():  # a LayerNorm away from its identity start, so its parameters count
        t[1].weight.uniform_(0.5, 1.5)
        t[1].bias.uniform_(-0.5, 0.5)
    return t


@pytest.mark.parametrize("make, stacked", [(_mlp, lambda: StackedMLP(3, [5, 16, 16, 3])),
                                           (_trunk, lambda: StackedTrunk(3, 5, 8))])
def test_a_stack_computes_each_plain_network_and_gives_back_its_weights(make, stacked):
    nets, s = [make(i) for i in range(3)], stacked()
    s.load_from(nets)
    x = torch.randn(3, 7, 5)
    out = s(x)
    for k, net in enumerate(nets):
        torch.testing.assert_close(out[k], net(x[k]), rtol=1e-5, atol=1e-6)
    back = make(99)
    s.store_into(1, back)
    for p, q in zip(back.parameters(), nets[1].parameters()):
        assert torch.equal(p, q)
    # the parameter orders the optimiser-state conversions rely on: the plain module's, per seed
    plain = list(nets[2].parameters()) if make is _trunk else sequential_params(nets[2])
    for p, q in zip(stacked_params(s), plain):
        assert torch.equal(p[2].reshape(q.shape) if q.dim() == 1 else p[2].t(), q)
