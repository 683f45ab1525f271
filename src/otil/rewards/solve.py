"""The solver stage of the rewarder (Figure 1's "solve mu^{*,n}" and Eq. (5)): how the linear OT problems of one
agent trajectory against every demo are solved, fast, on CPU and GPU.

`LinearSolves` is a part of [`otil.rewards.Rewarder`][otil.rewards.Rewarder] (its base class), split from it
so that the pipeline (inputs, features, squashing, aggregation, state) and the solving (chunks of demos sized
to the cache, kept buffers, warm starts from the last potentials, the solver's settings) each read on their
own. It uses the rewarder's ``config``, ``device``, ``demos`` and its cached demo weights; its own state is
the buffers and potentials that `Rewarder.__init__` creates.
"""

from __future__ import annotations

import inspect
from dataclasses import replace
from typing import Any

import torch
from torch import Tensor

from otil import ot
from otil.ot.sinkhorn import _chunk_size, _row_costs
from otil.rewards.config import PATH_SOLVERS, RewarderConfig

_CHUNK_BYTES = 1 << 20  # a CPU chunk's (n, M) float32 costs fit in this (L2 of the machines measured)
_ROW_COSTS_DEFAULTS = {k: p.default for k, p in inspect.signature(ot.sinkhorn_row_costs).parameters.items()
                       if k in ("eps", "max_iter", "tol", "check_every", "omega", "method")}


class LinearSolves:
    """A rewarder's solver stage: Eq. (5)'s pseudo-rewards -sum_j C_ij P_ij of the linear solvers for a batch of
    demos (`_pseudo`), and every solver's keyword arguments and effective settings (`solver_settings`)."""

    config: RewarderConfig
    device: torch.device
    demos: list[Any]
    _expert_mask: Tensor | None
    _band: tuple[int, Tensor] | None
    _work: tuple[Tensor, Tensor] | None
    _potentials: Tensor | None
    _cold_iterations: int

    def _lengths(self) -> list[int]:
        assert self._expert_mask is not None
        return [int(x) for x in self._expert_mask.sum(-1).tolist()]

    def _band_mask(self, n: int) -> Tensor | None:
        if self.config.mask != "band":
            return None
        if self._band is None or self._band[0] != n or self._band[1].shape[-1] != self._expert_mask.shape[-1]:
            self._band = (n, ot.band_masks(n, self._lengths(), self.config.mask_width,
                                           width=self._expert_mask.shape[-1], device=self.device))
        return self._band[1]

    def _row_costs(self, C: Tensor, mask: Tensor, band: Tensor | None, out: Tensor | None = None,
                   init_g: Tensor | None = None) -> tuple[Tensor, Any]:
        """sum_j C_ij P_ij (B, n) of the plan P for costs C and demo weights ``mask`` (the solver, masked by
        ``band`` or unbalanced), and the solve's info. A balanced Sinkhorn gives them without building the plan
        (`otil.ot.sinkhorn_row_costs`, its kernel in ``out`` when given) and starts from the column potentials
        ``init_g`` (B, M) when given; other solvers' plans are multiplied by C in place."""
        cfg = self.config
        kw = self._solver_kwargs(C, mask)
        if band is not None:
            kw["mask"] = band
        if cfg.solver == "sinkhorn" and (cfg.tau_a is not None or cfg.tau_b is not None):
            kw.update(tau_a=cfg.tau_a, tau_b=cfg.tau_b)
            P, info = ot.sinkhorn_unbalanced(C, None, mask, return_info=True, **kw)
        elif cfg.solver == "sinkhorn":
            if band is None and C.dim() == 3:
                # its own costs and demo weights, valid by construction: the solver's checks are skipped
                kw = {**_ROW_COSTS_DEFAULTS, **kw}
                kw.pop("warn")
                a = torch.full(C.shape[:-1], 1.0 / C.shape[-2], dtype=C.dtype, device=C.device)
                b = (mask / mask.sum(-1, keepdim=True)).to(C.dtype)

                def solve(init: Tensor | None, max_iter: int) -> tuple[Tensor, Any]:
                    beta0 = None if init is None else init / kw["eps"]
                    rows, it, err, g = _row_costs(C, a, b, None, _chunk_size(C), work=out, init_beta=beta0,
                                                  **{**kw, "max_iter": max_iter})
                    return rows, ot.SolverInfo(iterations=it, marginal_error=err, value=rows.sum(-1), g=g,
                                               converged=bool((err < kw["tol"]).all()))
            else:
                def solve(init: Tensor | None, max_iter: int) -> tuple[Tensor, Any]:
                    return ot.sinkhorn_row_costs(C, None, mask, out=out, init_g=init, **{**kw, "max_iter": max_iter})

            cap = int(kw.get("max_iter", _ROW_COSTS_DEFAULTS["max_iter"]))
            return self._warm_or_cold(solve, init_g, cap)
        else:
            P, info = getattr(ot, cfg.solver)(C, None, mask, return_info=True, **kw)
        if cfg.solver in PATH_SOLVERS:
            P.div_(C.shape[-2])
        return P.mul_(C).sum(-1), info  # in place: no third (b, n, M) tensor

    def _warm_or_cold(self, solve: Any, init_g: Tensor | None, cap: int) -> tuple[Tensor, Any]:
        """``solve(init_g, max_iter)`` warm-started, with a cold restart if that has not converged within the
        iterations the last cold solve took; cold (and that count noted) without ``init_g``.

        A start from the previous episode is not always closer than two c-transforms: measured on Freeway
        (motion_encoder, 2042 steps), the potentials of a random-play episode took an expert's episode 1000
        iterations without converging against 151 from cold on some demos, where a random episode after a
        random episode took 20-60 against 130-220. The restart bounds a warm solve at about two cold ones (a
        budget of half the cold count restarted more solves that would have converged: measured slower).
        """
        if init_g is None:
            rows, info = solve(None, cap)
            self._cold_iterations = int(info.iterations)
            return rows, info
        budget = min(cap, max(self._cold_iterations or cap, 10))
        rows, info = solve(init_g, budget)
        if info.converged or budget >= cap:
            return rows, info
        rows, cold = solve(None, cap)
        self._cold_iterations = int(cold.iterations)
        return rows, replace(cold, iterations=info.iterations + cold.iterations)

    @property
    def _chunked(self) -> bool:
        """Whether `_pseudo` solves the demos in chunks, through kept buffers: on a CPU with an absolute eps."""
        return self.device.type == "cpu" and self.config.eps_mode != "relative"

    def _chunk(self, B: int, n: int, M: int) -> int:
        """How many of B (n, M) problems `_pseudo` solves at a time: all, unless `_chunked`, where a chunk's
        float32 costs fit in `_CHUNK_BYTES`."""
        return max(1, min(B, _CHUNK_BYTES // (n * M * 4))) if self._chunked else B

    def _pseudo(self, cost_of: Any, mask: Tensor, n: int, dtype: torch.dtype,
                demo_of: Tensor | None = None) -> tuple[Tensor, Any]:
        """Eq. (5)'s per-step pseudo-rewards -sum_j C_ij P_ij (B, n) of a linear solver, and the solve's info.

        ``cost_of(sl, out)`` gives the costs (b, n, M) of the batch elements ``sl`` (written into ``out`` when
        given, of ``dtype``); ``mask`` (B, M) holds their demo weights; ``demo_of`` (B,) the demo of each
        element where that is not the identity (several episodes at once), for the band mask. On a CPU the batch is solved in chunks
        whose (n, M) costs fit in L2 cache, through two chunk-sized buffers kept between calls, so that the
        cost, the solve and the pseudo-rewards of one demo run from cache and no call touches fresh memory
        (measured, otil preset, 10 demos x 500 steps, one thread, 2-core AMD EPYC: 47 ms per call in one
        batch, of which page faults on the two fresh (N, n, M) tensors were 16 ms; see docs/benchmarks/rewarder.md);
        the memory of a call is then a chunk's, not all demos'. Elsewhere, and with a relative eps (which scales
        with the largest cost over all demos), the batch is one solve.

        With ``warm_start`` a balanced Sinkhorn starts from each demo's column potentials of the last solve
        against it (`otil.ot.sinkhorn`'s ``init_g``; `_warm_or_cold`): the plan is the same to within the
        solver's tolerance, in fewer iterations (on Freeway's 2042-step episodes about 3x, docs/benchmarks/atari.md).
        """
        cfg = self.config
        B, M = mask.shape
        band = self._band_mask(n)
        warm, N = self._potentials, (B if demo_of is None else len(self.demos))
        if not cfg.warm_start or warm is None or warm.shape != (N, M):
            warm = None
        elif demo_of is not None:
            warm = warm[demo_of]
        chunk, work = self._chunk(B, n, M), None
        if self._chunked:
            if self._work is None or self._work[0].shape != (chunk, n, M) or self._work[0].dtype != dtype:
                self._work = (torch.empty(chunk, n, M, dtype=dtype), torch.empty(chunk, n, M, dtype=dtype))
            work = self._work
        pseudo, infos = [], []
        for s in range(0, B, chunk):
            sl = slice(s, min(s + chunk, B))
            size = sl.stop - sl.start
            C = cost_of(sl, None if work is None else work[0][:size])
            b = None if band is None else band[sl] if demo_of is None else band[demo_of[sl]]
            rows, info = self._row_costs(C, mask[sl], b, out=None if work is None else work[1][:size],
                                         init_g=None if warm is None else warm[sl])
            pseudo.append(rows.neg_())  # Eq. (5)
            infos.append(info)
            del C
        if cfg.warm_start and all(i.g is not None for i in infos):  # each demo's last (several episodes: the last's)
            self._potentials = torch.cat([i.g.reshape(-1, M) for i in infos])[-N:].clone()
        if len(infos) == 1:
            return pseudo[0], infos[0]
        info = ot.SolverInfo(
            iterations=max(i.iterations for i in infos),
            marginal_error=torch.cat([i.marginal_error.reshape(-1) for i in infos]),
            converged=all(i.converged for i in infos),
            value=torch.cat([i.value.reshape(-1) for i in infos]),
        )
        return torch.cat(pseudo), info

    def _solver_kwargs(self, C: Tensor | None = None, mask: Tensor | None = None) -> dict[str, Any]:
        c, kw = self.config, {}
        if c.solver == "sinkhorn":
            kw = {"eps": 0.01 if c.eps is None else c.eps, "warn": False}  # the rewarder warns once, and counts
            if c.eps_mode == "relative" and C is not None and mask is not None:
                top = float((C * mask.unsqueeze(-2)).amax())  # the largest cost to a real (unpadded) demo step
                kw["eps"] *= max(top, 1e-6)
        elif c.solver == "sinkhorn_log":
            kw = {"eps": 0.01 if c.eps is None else c.eps}
        elif c.solver == "soft_dtw" and c.eps is not None:
            kw = {"gamma": c.eps}
        elif c.solver == "gw" and c.eps is not None:
            kw = {"eps": c.eps}
        elif c.solver == "gdtw" and c.eps is not None:
            kw = {"gamma": c.eps}
        if c.max_iter is not None and c.solver in ("sinkhorn", "sinkhorn_log", "gw", "gdtw"):
            kw["max_iter"] = c.max_iter
        if c.tol is not None and c.solver in ("sinkhorn", "sinkhorn_log", "gw"):
            kw["tol"] = c.tol
        if c.omega is not None and c.solver == "sinkhorn":
            kw["omega"] = c.omega
        return kw

    def solver_settings(self) -> dict[str, Any]:
        """The solver's effective settings: its own defaults (``eps``, ``max_iter``, ``tol``, ...) with the
        config's choices applied, as a run's config.json records them (a None in the config means the
        solver's default, which this names). With ``eps_mode="relative"`` ``eps`` is the factor of the
        episode's largest cost."""
        cfg = self.config
        unbalanced = cfg.solver == "sinkhorn" and (cfg.tau_a is not None or cfg.tau_b is not None)
        fn = ot.sinkhorn_unbalanced if unbalanced else getattr(ot, cfg.solver)
        out = {k: p.default for k, p in inspect.signature(fn).parameters.items()
               if k in ("eps", "gamma", "max_iter", "tol", "tau", "tau_a", "tau_b", "method", "omega")
               and p.default is not inspect.Parameter.empty}
        kw = self._solver_kwargs()
        kw.pop("warn", None)
        out.update(kw)
        if unbalanced:
            out.update(tau_a=cfg.tau_a, tau_b=cfg.tau_b)
        return {"solver": cfg.solver, **out, **({"eps_mode": "relative"} if cfg.eps_mode == "relative" else {})}
