"""The OT rewarder: Figure 1's pipeline as one object.

    agent trajectory o^a (T steps)          demos o^{e_1} .. o^{e_N}
              |   preprocess f_phi (one shared instance)   |
              +--------------> cost C^n ------------------+   (all N at once)
                           solve  mu^{*,n}                      (one batched call)
                 pseudo-reward r^n  (Eq. 5, or Eq. 6 for GW / GDTW)
                           squash s(r^n)
                 aggregate over n (mean Eq. 7, argmax, top-K Eq. 12)
                               -> r_1..r_T

Reward alignment convention: ``rewarder(obs)[k]`` scores ``obs[k]``, one
reward per observation given. The training loop passes the *next*
observations o_1..o_T of an episode, so the reward of transition
(o_t, a_t, o_{t+1}) scores o_{t+1}, the observation the action produced (as
ROT does). Demonstrations keep all their observations, first and last.

Magnitudes: every plan carries unit mass and each agent step 1/T of it, so
with the linear squashing the rewards of an episode sum to
-alpha * OT cost (Eq. (21) for a single demo). DTW-type alignments (0/1 paths,
soft-DTW's expected alignment) are divided by T for the same scale.

Padding: demos of different lengths are padded to the longest with zero
weight, which carries no mass; the agent trajectory is never padded.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from otil import ot
from otil.device import check_device
from otil.memory import available_memory
from otil.ot import ConvergenceWarning
from otil.rewards.aggregate import AGGREGATES, aggregate, concat_demos
from otil.rewards.config import (
    CONFIG_DEFAULTS, EMBEDDINGS, EPS_MODES, GROMOV_SOLVERS, LINEAR_SOLVERS, MASK_SOLVERS, MASKS, SOLVERS, PATH_SOLVERS,
    RewarderConfig,
)
from otil.rewards.costs import COSTS
from otil.rewards.errors import RewarderInputError
from otil.rewards.inputs import check_traj, demo_arrays
from otil.rewards.normalize import REWARD_NORMS, RewardNormalizer
from otil.rewards.preprocess import PREPROCESSORS, Preprocessor, make_preprocessor
from otil.rewards.solve import LinearSolves
from otil.rewards.squash import SQUASHES, squash

class Rewarder(LinearSolves):
    """Turns an agent trajectory into one OT pseudo-reward per observation.

    Build with [`otil.rewards.make_rewarder`][otil.rewards.make_rewarder]. Call ``rewarder(obs)``
    with ``obs`` of shape ``(T, d)`` or ``(T, C, H, W)``; get a float32 numpy
    array ``(T,)``. ``last_info`` describes the last call: ``chosen`` (demo
    indices aggregated), ``costs`` (per-demo OT costs), ``iterations`` and
    ``marginal_error`` (solver diagnostics), ``converged``; with rolling agent
    standard-scaling also ``std_min`` / ``std_max``, the extremes of the
    current sigma (Figure 2).
    """

    def __init__(
        self,
        *,
        config: RewarderConfig,
        demos: Any,
        encoder: nn.Module | None = None,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        self.config = config
        try:
            self.device = check_device(device)
        except ValueError as exc:
            raise RewarderInputError(str(exc)) from None
        arrays = demo_arrays(demos)
        if config.num_demos is not None:
            arrays = arrays[: config.num_demos]
        self.obs_shape: tuple[int, ...] = tuple(arrays[0].shape[1:])
        if config.aggregate in ("topk", "topk_reward") and not 1 <= config.top_k <= len(arrays):
            raise RewarderInputError(f"top_k must be between 1 and the number of demos ({len(arrays)}), got {config.top_k}")
        self.preprocessor: Preprocessor = make_preprocessor(
            config.preprocessor, encoder=encoder, update_every=config.update_every, seed=seed, device=self.device,
            tcn_arch=config.tcn_arch,
        )
        self.preprocessor.check_obs(self.obs_shape, "the demos")
        # Statistics (Eq. 2) come from every step of every demo, before PWIL's subsampling.
        self.preprocessor.fit_demos(arrays)
        if config.aggregate == "concat":
            stride = config.subsample or len(arrays)
            offsets = None
            if config.subsample_offset == "random":  # official PWIL: a random start per demo, drawn once
                offsets = [int(o) for o in np.random.default_rng(seed).integers(0, stride, size=len(arrays))]
            arrays = [concat_demos(arrays, stride=stride, offsets=offsets)]
        self._full_demos: list[np.ndarray] | None = None
        if config.aggregate != "concat" and config.subsample:  # each demo's every k-th step (ORCA's subgoals)
            if config.context > 1:  # the context cost's shifts are steps of the demo itself, not of its subgoals
                self._full_demos = arrays
            arrays = [np.ascontiguousarray(d[:: config.subsample]) for d in arrays]
        self.demos = arrays
        # agent episodes are about as long as the demos (one environment): check that a solve fits up front
        self.check_memory(max(len(d) for d in arrays))
        self._cache_version = -1
        self._expert: Tensor | None = None  # (N, M, k), zero-padded
        self._expert_mask: Tensor | None = None  # (N, M) weights, 0 on padding
        self._expert_intra: Tensor | None = None  # (N, M, M), Gromov solvers
        self.episodes = 0
        self.non_converged = 0  # solves that stopped at max_iter above tol
        self.normalizer = RewardNormalizer(config.reward_norm)
        self._context: Tensor | None = None  # (K, N, M, k): the demos' forward-shifted copies
        self._band: tuple[int, Tensor] | None = None  # (agent length, (N, n, M) band mask)
        self._work: tuple[Tensor, Tensor] | None = None  # a CPU chunk's cost and plan buffers, kept between calls
        self._potentials: Tensor | None = None  # (N, M): each demo's Sinkhorn column potentials, last solve (`_pseudo`)
        self._cold_iterations = 0  # the iterations of the last solve from a cold start (`_warm_or_cold`'s budget)
        self.last_info: dict[str, Any] = {}

    def __repr__(self) -> str:
        """The resolved config (every choice of Table 1 as this rewarder applies it) and the demos it holds."""
        cfg = self.config.to_dict()
        preset = cfg.pop("preset")
        choices = ", ".join(f"{k}={v!r}" for k, v in cfg.items() if v is not None)
        lengths = sorted({len(d) for d in self.demos})
        steps = f"{lengths[0]}" if len(lengths) == 1 else f"{lengths[0]}-{lengths[-1]}"
        return (f"Rewarder(preset={preset!r}, demos={len(self.demos)} x {steps} steps of {self.obs_shape}, "
                f"device={str(self.device)!r}, {choices})")

    def solve_bytes(self, n: int) -> int:
        """About the memory one call needs for an agent trajectory of ``n`` steps: the costs, the plan and a
        solver's scratch, (N, n, M) float32 each (the Gromov solvers add the (N, M, M) intra-demo costs); on a
        CPU a linear solver holds one chunk of demos at a time (`_pseudo`), so N is the chunk's."""
        N, M = len(self.demos), max(len(d) for d in self.demos)
        if self.config.solver in LINEAR_SOLVERS:
            N = self._chunk(N, n, M)
        total = 3 * N * n * M * 4
        if self.config.solver in GROMOV_SOLVERS:
            total += N * M * M * 4 + n * n * 4
        return total

    def check_memory(self, n: int) -> None:
        """Refuse, with the numbers, a trajectory length whose solve could not fit in the memory available
        (a demo of 10^6 steps ended in an out-of-memory traceback at the first episode's end)."""
        need, have = self.solve_bytes(n), available_memory()
        if have is not None and need > 0.8 * have:
            M = max(len(d) for d in self.demos)
            raise RewarderInputError(
                f"an agent trajectory of {n} steps against {len(self.demos)} demo(s) of up to {M} steps needs about "
                f"{need / 2**30:.1f} GiB for one solve, but {have / 2**30:.1f} GiB is available: subsample the demos "
                f"(subsample=k keeps every k-th step), use fewer (num_demos=...), or shorter demos")

    # -- the pipeline ----------------------------------------------------
    def _check_agent(self, agent_obs: Any) -> np.ndarray:
        arr = agent_obs.detach().cpu().numpy() if isinstance(agent_obs, Tensor) else np.asarray(agent_obs)
        check_traj(arr, "agent trajectory")
        arr = np.ascontiguousarray(arr)  # negative strides (x[::-1]) are copied once
        self.preprocessor.check_obs(tuple(arr.shape[1:]), "the agent trajectory")
        if tuple(arr.shape[1:]) != self.obs_shape and self.config.solver not in GROMOV_SOLVERS:
            raise RewarderInputError(
                f"agent observations have per-step shape {tuple(arr.shape[1:])} but the demos have {self.obs_shape}; "
                f"only the Gromov solvers ({', '.join(GROMOV_SOLVERS)}) compare trajectories of different spaces"
            )
        return arr

    def _expert_features(self) -> tuple[Tensor, Tensor]:
        pre = self.preprocessor
        if self._expert is None or pre.always_recompute or pre.version != self._cache_version:
            feats = [pre.transform(d) for d in self.demos]
            M = max(len(f) for f in feats)
            X = torch.zeros(len(feats), M, feats[0].shape[-1], device=self.device)
            mask = torch.zeros(len(feats), M, device=self.device)
            for i, f in enumerate(feats):
                X[i, : len(f)] = f
                mask[i, : len(f)] = 1.0
            self._expert, self._expert_mask, self._expert_intra, self._context = X, mask, None, None
            if self._full_demos is not None:
                self._context = self._subsampled_context([pre.transform(d) for d in self._full_demos], M)
            self._cache_version = pre.version
        assert self._expert_mask is not None
        return self._expert, self._expert_mask

    def _subsampled_context(self, full: list[Tensor], M: int) -> Tensor:
        """(K, N, M, k): context copy s of demo n holds, at subgoal j, full-resolution step min(j k + s, L_n - 1),
        so that C_ij = (1/K) sum_s c(x_{i+s}, e_{jk+s}) (Eq. (5) at the demo's own time step), zero-padded."""
        K, stride = self.config.context, int(self.config.subsample)
        out = torch.zeros(K, len(full), M, full[0].shape[-1], device=self.device)
        for d, f in enumerate(full):
            j = torch.arange(0, len(f), stride, device=f.device)
            for s in range(K):
                out[s, d, : len(j)] = f[(j + s).clamp(max=len(f) - 1)]
        return out

    def _cost(self, xa: Tensor, XE: Tensor, demos: slice = slice(None), out: Tensor | None = None) -> Tensor:
        """C (N, n, M) of the agent against the demos ``XE[demos]``: the plain cost, or TemporalOT's context cost
        (written into ``out`` when given)."""
        cost, K = COSTS[self.config.cost], self.config.context
        if K == 1:
            return cost(xa.unsqueeze(0), XE[demos], out=out)
        if self._context is None:  # the demos' shifted copies, each clipped at its own last step
            lengths = torch.tensor(self._lengths(), device=XE.device)
            j = torch.arange(XE.shape[1], device=XE.device)
            idx = [torch.minimum(j + s, (lengths - 1).clamp(min=0).unsqueeze(-1)) for s in range(K)]  # (N, M) each
            self._context = torch.stack([torch.gather(XE, 1, i.unsqueeze(-1).expand(-1, -1, XE.shape[-1])) for i in idx])
        n = xa.shape[0]
        t = torch.arange(n, device=xa.device)
        C = cost(xa.unsqueeze(0), self._context[0, demos], out=out)
        for s in range(1, K):
            C.add_(cost(xa[(t + s).clamp(max=n - 1)].unsqueeze(0), self._context[s, demos]))
        return C.div_(K)

    @torch.no_grad()
    def __call__(self, agent_obs: Any) -> np.ndarray:
        """Pseudo-rewards ``(T,)`` for one agent trajectory (see the module doc for alignment)."""
        obs = self._check_agent(agent_obs)
        self.check_memory(len(obs))
        cfg = self.config
        pre = self.preprocessor
        pre.observe(obs)
        xa = pre.transform(obs)  # (n, k)
        XE, mask = self._expert_features()  # (N, M, k), (N, M)
        n = xa.shape[0]
        cost = COSTS[cfg.cost]
        if cfg.solver in LINEAR_SOLVERS or cfg.solver == "orca":
            if xa.shape[-1] != XE.shape[-1]:
                raise RewarderInputError(f"agent embeddings have dimension {xa.shape[-1]}, demos {XE.shape[-1]}")
            if cfg.solver == "orca":  # ORCA's reward is its ordered-coverage probability, not Eq. (5)
                C = self._cost(xa, XE)  # (N, n, M): every demo in one batch
                pseudo = ot.orca(C, mask, tau=1.0 if cfg.eps is None else cfg.eps).float()
                zero = torch.zeros(C.shape[0], device=C.device)
                info = ot.SolverInfo(iterations=n, marginal_error=zero, converged=True, value=-pseudo.sum(-1))
                del C
            else:
                pseudo, info = self._pseudo(lambda sl, out: self._cost(xa, XE, sl, out), mask, n, XE.dtype)
        else:
            Ca = cost(xa, xa)  # (n, n)
            if self._expert_intra is None:
                self._expert_intra = cost(XE, XE)  # (N, M, M), cached with the features
            Ce = self._expert_intra
            P, info = getattr(ot, cfg.solver)(Ca.unsqueeze(0), Ce, None, mask, return_info=True, **self._solver_kwargs())
            if cfg.solver in PATH_SOLVERS:
                P.div_(n)
            pseudo = -(ot.quadratic_tensor(Ca.double(), Ce.double(), P.double()) * P.double()).sum(-1).float()  # Eq. (6)
        ot_costs = -pseudo.sum(-1)  # (N,): <C, P> (or the quadratic energy)
        squashed = squash(pseudo, kind=cfg.squash, scale=cfg.scale, beta=cfg.beta, T=n, d=xa.shape[-1])
        rewards, chosen = aggregate(squashed, ot_costs, kind=cfg.aggregate, top_k=cfg.top_k)
        rewards, reward_scale = self.normalizer(rewards)
        if not torch.isfinite(rewards).all():  # pragma: no cover - a bug, never an input
            raise FloatingPointError(f"rewarder produced non-finite rewards (solver {cfg.solver}); please report")
        self.episodes += 1
        if not info.converged:
            self.non_converged += 1
            # TemporalOT's and OTR's solvers as published run 100 log-domain iterations, converged or not: that is the
            # method, not a problem to warn about on every first run (counted all the same); a cap or a
            # tolerance the user set is warned about as for any other preset
            as_published = (cfg.preset in ("temporal_ot", "otr") and cfg.solver == "sinkhorn_log"
                            and not {"max_iter", "tol"} & set(cfg.overrides))
            if self.non_converged == 1 and not as_published:
                error = float(info.marginal_error.max())
                if cfg.solver in GROMOV_SOLVERS:  # every iterate is a coupling: what did not settle is the energy
                    what = (f"before its energy settled to within tol (the plan is a coupling, marginal error "
                            f"{error:.3g}, but may not be a stationary point of the non-convex problem). Raise "
                            "max_iter or tol")
                else:
                    what = (f"with marginal error {error:.3g}: the plan does not match the trajectories' masses. "
                            "Raise max_iter or eps (or use eps_mode='relative' with unbounded costs)")
                warnings.warn(f"the {cfg.solver} solve stopped at its iteration cap ({info.iterations} iterations) "
                              f"{what}; later non-converged solves are counted in last_info['non_converged'], "
                              "not warned about", ConvergenceWarning, stacklevel=3)
        self.last_info = {
            "chosen": chosen,
            "costs": ot_costs.cpu().numpy(),
            "iterations": info.iterations,
            "marginal_error": float(info.marginal_error.max()),
            "converged": info.converged,
            "non_converged": self.non_converged,
            "reward_scale": reward_scale,
        }
        history = getattr(self.preprocessor, "std_history", None)
        if history:  # rolling agent statistics: Figure 2's sigma_min and sigma_max
            self.last_info["std_min"], self.last_info["std_max"] = history[-1][1], history[-1][2]
        return rewards.cpu().numpy().astype(np.float32)

    def batchable(self) -> bool:
        """Whether `rewards` solves several episodes in one batch (linear solvers, plain costs, absolute eps)."""
        c = self.config
        return c.solver in LINEAR_SOLVERS and c.context == 1 and c.eps_mode != "relative"

    @torch.no_grad()
    def rewards(self, episodes: list[Any]) -> list[np.ndarray]:
        """Pseudo-rewards of several agent trajectories: ``[rewarder(e) for e in episodes]``, with one solve.

        Each episode goes through the preprocessor in order (rolling agent statistics see them one
        after the other, as separate calls would), then the costs of every episode against every
        demo are solved as one batch, when the episodes have one length and `batchable`;
        otherwise one call per episode. A batched Sinkhorn runs until its slowest element converges,
        so results agree with separate calls to float32 rounding where the episodes converge alike,
        and to about the solver's tolerance where one of them needs many more iterations.
        ``last_info`` describes the last episode. What a batch saves is per-call overhead (on a CPU:
        PWIL's greedy matching about 4.7x for 8 cartpole episodes; Sinkhorn, bound by arithmetic,
        1.07x); on a GPU the batch fills the device.
        """
        obs = [self._check_agent(e) for e in episodes]
        if len(obs) < 2 or not self.batchable() or len({o.shape[0] for o in obs}) > 1:
            return [self(o) for o in obs]
        cfg, pre = self.config, self.preprocessor
        feats, experts = [], []
        for o in obs:  # in order: the rolling agent statistics (which also scale the demos) see each episode
            pre.observe(o)  # as a separate call would
            feats.append(pre.transform(o))
            experts.append(self._expert_features()[0])
        xa, XE = torch.stack(feats), torch.stack(experts)  # (E, n, k), (E, N, M, k)
        mask = self._expert_features()[1]  # (N, M)
        if xa.shape[-1] != XE.shape[-1]:
            raise RewarderInputError(f"agent embeddings have dimension {xa.shape[-1]}, demos {XE.shape[-1]}")
        E, n, N = xa.shape[0], xa.shape[1], XE.shape[1]
        xs = xa.unsqueeze(1).expand(E, N, *xa.shape[1:]).reshape(E * N, *xa.shape[1:])  # element (e, j): episode e
        ys = XE.reshape(E * N, *XE.shape[2:])  # against demo j
        cost = COSTS[cfg.cost]
        demo_of = torch.arange(E * N, device=xa.device) % N
        pseudo, info = self._pseudo(lambda sl, out: cost(xs[sl], ys[sl], out=out), mask.repeat(E, 1), n, ys.dtype,
                                    demo_of)
        pseudo = pseudo.reshape(E, N, n)
        out = []
        for e in range(E):
            ot_costs = -pseudo[e].sum(-1)
            squashed = squash(pseudo[e], kind=cfg.squash, scale=cfg.scale, beta=cfg.beta, T=n, d=xa.shape[-1])
            r, chosen = aggregate(squashed, ot_costs, kind=cfg.aggregate, top_k=cfg.top_k)
            r, reward_scale = self.normalizer(r)
            if not torch.isfinite(r).all():  # pragma: no cover - a bug, never an input
                raise FloatingPointError(f"rewarder produced non-finite rewards (solver {cfg.solver}); please report")
            out.append(r.cpu().numpy().astype(np.float32))
            self.episodes += 1
            self.last_info = {"chosen": chosen, "costs": ot_costs.cpu().numpy(), "iterations": info.iterations,
                              "marginal_error": float(info.marginal_error.max()), "converged": info.converged,
                              "non_converged": self.non_converged, "reward_scale": reward_scale}
        if not info.converged:
            self.non_converged += E
            self.last_info["non_converged"] = self.non_converged
        return out

    # -- hooks for the training loop --------------------------------------
    def sync(self, encoder: nn.Module) -> None:
        """Copy the agent's encoder into an encoder-based preprocessor (Eq. 10)."""
        self.preprocessor.sync(encoder)

    def fit_play(self, next_obs: np.ndarray, actions: np.ndarray, *, frame_channels: int, discrete: bool,
                 num_actions: int | None = None) -> dict[str, Any]:
        """Train a preprocessor that learns from the agent's own play (``motion_encoder``) on its transitions:
        ``next_obs[i]`` = o_t and ``actions[i]`` = a_{t-1} (pairs from any episodes, in any order); returns
        what the fit measured (held-out accuracy or R^2)."""
        fit = getattr(self.preprocessor, "fit_play", None)
        if fit is None:
            raise RewarderInputError(f"preprocessor {self.config.preprocessor!r} does not learn from the agent's play")
        obs = np.asarray(next_obs)
        check_traj(obs, "fit_play's observations")  # stacks of 2 or more frames: only the newest two are used
        info = fit(obs, np.asarray(actions), frame_channels=frame_channels, discrete=discrete, num_actions=num_actions)
        self._cache_version = -1
        return info

    def update(self, agent_obs: Any) -> dict[str, float]:
        """Train the rewarder's own networks on an agent trajectory (SIL's discriminator)."""
        return self.preprocessor.adversarial_update(self._check_agent(agent_obs), self.demos)

    def state_dict(self) -> dict[str, Any]:
        return {"config": self.config.to_dict(), "episodes": self.episodes, "non_converged": self.non_converged,
                "preprocessor": self.preprocessor.state_dict(), "normalizer": self.normalizer.state_dict(),
                "potentials": self._potentials, "cold_iterations": self._cold_iterations}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        saved = {**CONFIG_DEFAULTS, **state["config"]}  # a checkpoint from before a field existed has its default
        if saved != self.config.to_dict():
            raise RewarderInputError("rewarder state was saved with another configuration")
        self.episodes = int(state["episodes"])
        self.non_converged = int(state.get("non_converged", 0))
        self.preprocessor.load_state_dict(state["preprocessor"])
        self.normalizer.load_state_dict(state.get("normalizer", {}))
        pot = state.get("potentials")  # absent before 2026-12-24: the next solve starts cold
        self._potentials = pot.to(self.device) if isinstance(pot, Tensor) else None
        self._cold_iterations = int(state.get("cold_iterations", 0))
        self._cache_version = -1


__all__ = [
    "AGGREGATES",
    "COSTS",
    "GROMOV_SOLVERS",
    "PREPROCESSORS",
    "ConvergenceWarning",
    "EMBEDDINGS",
    "EPS_MODES",
    "MASKS",
    "MASK_SOLVERS",
    "REWARD_NORMS",
    "Rewarder",
    "RewarderConfig",
    "SOLVERS",
    "SQUASHES",
]
