"""Stacked layers: K networks of one shape as one batched computation, and the K plain agents behind them.

Every layer holds K weight matrices, ``W: (K, in, out)``, and applies them with one ``baddbmm`` to inputs
``(K, B, in)``. Each stacked module converts to and from K plain ``nn.Sequential`` networks
(``nn.Linear`` weights are ``(out, in)``), and `StackedAgents` does the same for whole agents:
weights, Adam moments and step counts, generators. [`otil.agents.batched`][otil.agents.batched] builds K SAC and K DDPG
agents on these.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn


#: the dtypes the hidden layers' products may run in: float32, or bfloat16 (the output layer stays float32)
MATMUL_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


class StackedMLP(nn.Module):
    """K ReLU perceptrons ``in -> h -> h -> out`` applied to ``(K, B, in)`` at once (one ``baddbmm`` per layer).

    ``matmul_dtype="bfloat16"`` runs the hidden layers' products in bfloat16 (weights stay float32, as
    do their gradients and Adam state; the output layer is float32, so Q-values and action means keep
    float32's precision). On CPUs with AMX a (10, 256, 256) product then runs about 2.7x faster; on
    one seed's (256, 256) it barely changes (benchmarks/throughput.py).
    """

    def __init__(self, k: int, dims: list[int], *, matmul_dtype: str = "float32") -> None:
        super().__init__()
        if matmul_dtype not in MATMUL_DTYPES:
            raise ValueError(f"matmul_dtype must be one of {', '.join(MATMUL_DTYPES)}, got {matmul_dtype!r}")
        self.dtype = MATMUL_DTYPES[matmul_dtype]
        self.weights = nn.ParameterList([nn.Parameter(torch.empty(k, i, o)) for i, o in zip(dims[:-1], dims[1:])])
        self.biases = nn.ParameterList([nn.Parameter(torch.empty(k, 1, o)) for o in dims[1:]])

    def forward(self, x: Tensor) -> Tensor:
        last = len(self.weights) - 1
        dt = self.dtype
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if i < last:
                x = F.relu(torch.baddbmm(b.to(dt), x.to(dt), w.to(dt)))
            else:
                x = torch.baddbmm(b, x.float(), w)
        return x

    @torch.no_grad()
    def load_from(self, nets: list[nn.Sequential]) -> None:
        """Stack K ``nn.Sequential`` MLPs (Linear, ReLU, ..., Linear) of one shape into this module."""
        linears = [[m for m in net if isinstance(m, nn.Linear)] for net in nets]
        for j, (w, b) in enumerate(zip(self.weights, self.biases)):
            w.copy_(torch.stack([ls[j].weight.t() for ls in linears]))
            b.copy_(torch.stack([ls[j].bias[None] for ls in linears]))

    @torch.no_grad()
    def store_into(self, k: int, net: nn.Sequential) -> None:
        """Copy seed ``k``'s weights into a plain ``nn.Sequential`` MLP."""
        linears = [m for m in net if isinstance(m, nn.Linear)]
        for lin, w, b in zip(linears, self.weights, self.biases):
            lin.weight.copy_(w[k].t())
            lin.bias.copy_(b[k, 0])


class StackedTrunk(nn.Module):
    """K DrQ-v2 trunks ``Linear(in, f) -> LayerNorm(f) -> tanh`` applied to ``(K, B, in)`` at once."""

    def __init__(self, k: int, dim_in: int, dim_out: int, *, matmul_dtype: str = "float32") -> None:
        super().__init__()
        if matmul_dtype not in MATMUL_DTYPES:
            raise ValueError(f"matmul_dtype must be one of {', '.join(MATMUL_DTYPES)}, got {matmul_dtype!r}")
        self.dtype = MATMUL_DTYPES[matmul_dtype]
        self.weight = nn.Parameter(torch.empty(k, dim_in, dim_out))
        self.bias = nn.Parameter(torch.empty(k, 1, dim_out))
        self.ln_weight = nn.Parameter(torch.empty(k, 1, dim_out))
        self.ln_bias = nn.Parameter(torch.empty(k, 1, dim_out))

    def forward(self, x: Tensor) -> Tensor:
        dt = self.dtype
        y = torch.baddbmm(self.bias.to(dt), x.to(dt), self.weight.to(dt)).float()
        return torch.tanh(F.layer_norm(y, y.shape[-1:]) * self.ln_weight + self.ln_bias)  # LayerNorm's eps 1e-5

    def _parts(self, trunk: nn.Sequential) -> tuple[nn.Linear, nn.LayerNorm]:
        return trunk[0], trunk[1]

    @torch.no_grad()
    def load_from(self, trunks: list[nn.Sequential]) -> None:
        """Stack K DrQ-v2 trunks (Linear, LayerNorm, Tanh) into this module."""
        parts = [self._parts(t) for t in trunks]
        self.weight.copy_(torch.stack([lin.weight.t() for lin, _ in parts]))
        self.bias.copy_(torch.stack([lin.bias[None] for lin, _ in parts]))
        self.ln_weight.copy_(torch.stack([ln.weight[None] for _, ln in parts]))
        self.ln_bias.copy_(torch.stack([ln.bias[None] for _, ln in parts]))

    @torch.no_grad()
    def store_into(self, k: int, trunk: nn.Sequential) -> None:
        lin, ln = self._parts(trunk)
        lin.weight.copy_(self.weight[k].t())
        lin.bias.copy_(self.bias[k, 0])
        ln.weight.copy_(self.ln_weight[k, 0])
        ln.bias.copy_(self.ln_bias[k, 0])


def sequential_params(net: nn.Sequential) -> list[nn.Parameter]:
    """An MLP's parameters in ``net.parameters()`` order: weight, bias of each Linear."""
    return [p for m in net if isinstance(m, nn.Linear) for p in (m.weight, m.bias)]


def stacked_params(mlp: StackedMLP | StackedTrunk) -> list[nn.Parameter]:
    """The stacked parameters in the order of the plain module's ``parameters()``."""
    if isinstance(mlp, StackedTrunk):
        return [mlp.weight, mlp.bias, mlp.ln_weight, mlp.ln_bias]
    return [p for w, b in zip(mlp.weights, mlp.biases) for p in (w, b)]


class StackedAgents:
    """What K stacked agents share: the K plain agents, and the conversions to and from them.

    A subclass names its stacked modules beside the plain agent's (`_pairs`) and its
    optimisers beside the plain agent's (`_opts`); both in matching parameter order.
    """

    k: int
    agents: list[Any]
    action_dim: int
    seed_steps: int

    def _pairs(self, a: Any) -> list[tuple[nn.Module, nn.Module]]:
        raise NotImplementedError

    def _opts(self, a: Any) -> list[tuple[torch.optim.Optimizer, list[Tensor], torch.optim.Optimizer, list[Tensor]]]:
        raise NotImplementedError

    def _load_extra(self, agents: list[Any]) -> None:
        """Copy state that is not a module's (SAC's temperature)."""

    def _store_extra(self, k: int, a: Any) -> None:
        """The inverse of `_load_extra` for seed ``k``."""

    @torch.no_grad()
    def load_agents(self, agents: list[Any]) -> None:
        """Stack K plain agents (weights, Adam moments and step counts, generators) into this one."""
        if len(agents) != self.k:
            raise ValueError(f"load_agents needs {self.k} agents, one per seed, got {len(agents)}")
        for j, (stacked, _) in enumerate(self._pairs(agents[0])):
            stacked.load_from([self._pairs(a)[j][1] for a in agents])
        self._load_extra(agents)
        for j, (opt, params, _, _) in enumerate(self._opts(agents[0])):
            per_seed = [self._opts(a)[j] for a in agents]
            if not all(seed_opt.state.get(seed_params[0]) for _, _, seed_opt, seed_params in per_seed):
                opt.state.clear()  # fresh agents: no moments yet
                continue
            for i, p in enumerate(params):
                states = [seed_opt.state[seed_params[i]] for _, _, seed_opt, seed_params in per_seed]
                moments = {}
                for key in ("exp_avg", "exp_avg_sq"):
                    t = [s[key] if p.dim() == 1 else s[key].t() if s[key].dim() == 2 else s[key][None] for s in states]
                    moments[key] = torch.stack(t).reshape(p.shape).clone()
                moments["step"] = states[0]["step"].clone()
                opt.state[p] = moments
        self.agents = list(agents)  # each keeps its own generator (seed-phase actions, replay indices)

    @torch.no_grad()
    def agent(self, k: int) -> Any:
        """Seed ``k`` (an index into ``seeds``) as a plain agent: weights, Adam state and generator."""
        a = self.agents[k]
        for stacked, plain in self._pairs(a):
            stacked.store_into(k, plain)
        self._store_extra(k, a)
        for opt, params, seed_opt, seed_params in self._opts(a):
            for p, q in zip(params, seed_params):
                s = opt.state.get(p)
                if not s:
                    continue
                moments = {}
                for key in ("exp_avg", "exp_avg_sq"):
                    m = s[key][k] if p.dim() > 1 else s[key][k:k + 1].reshape(q.shape)
                    moments[key] = (m.t() if q.dim() == 2 else m.reshape(q.shape)).clone()
                moments["step"] = s["step"].clone()
                seed_opt.state[q] = moments
        return a

    def state_dicts(self) -> list[dict[str, Any]]:
        """Each seed's checkpoint, in its plain agent's format."""
        return [self.agent(k).state_dict() for k in range(self.k)]

    def _batch(self, replays: list[Any], step: int) -> tuple[Tensor, ...] | None:
        """Each seed's mini-batch from its own replay (its own generator), stacked ``(K, B, ...)``:
        obs, action, next_obs, reward, discount; None when no update is due at ``step``."""
        c = self.config  # type: ignore[attr-defined]
        if step % c.update_every or min(len(r) for r in replays) < c.batch_size or step < self.seed_steps:
            return None
        bs = [r.sample(c.batch_size, a.rng, self.device) for r, a in zip(replays, self.agents)]  # type: ignore[attr-defined]
        obs, action, next_obs = (torch.stack([getattr(b, f).float() for b in bs]) for f in ("obs", "action", "next_obs"))
        return obs, action, next_obs, torch.stack([b.reward for b in bs]), torch.stack([b.discount for b in bs])

    def _seed_actions(self) -> np.ndarray:
        """Uniform actions of the seed phase, each seed from its own generator (as its separate run)."""
        return np.stack([a.rng.uniform(-1.0, 1.0, size=self.action_dim).astype(np.float32) for a in self.agents])
