"""Offline learner speed: otil's IQL and TD3+BC updates (TorchRL's losses) against a plain-torch IQL update of
the same networks, side by side in one process.

Run:  python benchmarks/offline.py [--obs-dim 24] [--action-dim 6] [--updates 200] [--threads 1]

Prints milliseconds per update and the ratio to the plain-torch IQL update (the same maths as
tests/offline/test_learners.py's transcription: three optimiser steps' worth of losses in one backward), and
the hours a 100k- and a 1M-update run would take at that rate. Rows are interleaved (A B C A B C ...) so that
a machine whose speed drifts penalises each alike.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def plain_iql(obs_dim: int, action_dim: int, hidden: int):  # noqa: ANN201 - a closure
    """IQL's update written directly in torch (no TensorDict), for the ratio."""
    import copy

    import torch

    from otil.offline.learners import Critic, GaussianActor, _mlp

    actor, q1, q2, v = GaussianActor(obs_dim, action_dim, hidden), *(Critic(obs_dim, action_dim, hidden) for _ in range(2)), \
        _mlp(obs_dim, 1, hidden)
    t1, t2 = copy.deepcopy(q1), copy.deepcopy(q2)
    opt = torch.optim.Adam([*actor.parameters(), *q1.parameters(), *q2.parameters(), *v.parameters()], lr=3e-4)

    def update(b: dict) -> None:
        o, a, r, no, d = b["obs"], b["action"], b["reward"], b["next_obs"], b["terminated"]
        with torch.no_grad():
            tq = torch.minimum(t1(o, a), t2(o, a)).squeeze(-1)
            y = r + 0.99 * (1 - d) * v(no).squeeze(-1)
        vs = v(o).squeeze(-1)
        u = tq - vs
        lv = (torch.where(u > 0, 0.7, 0.3) * u ** 2).mean()
        lq = ((q1(o, a).squeeze(-1) - y) ** 2).mean() + ((q2(o, a).squeeze(-1) - y) ** 2).mean()
        loc, scale = actor(o)
        logp = torch.distributions.Normal(loc, scale).log_prob(a).sum(-1)
        la = -(torch.exp(3.0 * u.detach()).clamp(max=100.0) * logp).mean()
        opt.zero_grad(set_to_none=True)
        (lv + lq + la).backward()
        opt.step()
        with torch.no_grad():
            for t, s in ((t1, q1), (t2, q2)):
                for pt, ps in zip(t.parameters(), s.parameters()):
                    pt.lerp_(ps, 0.005)

    return update


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--obs-dim", type=int, default=24, help="default 24 (walker_walk)")
    ap.add_argument("--action-dim", type=int, default=6)
    ap.add_argument("--hidden", type=int, default=256)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--updates", type=int, default=200, help="timed updates per method and round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import numpy as np
    import torch

    from otil.offline.learners import IQLConfig, OfflineLearner, TD3BCConfig

    torch.set_num_threads(args.threads)
    g = torch.Generator().manual_seed(0)
    batches = [{"obs": torch.randn(args.batch, args.obs_dim, generator=g),
                "action": torch.rand(args.batch, args.action_dim, generator=g) * 2 - 1,
                "reward": torch.randn(args.batch, generator=g), "next_obs": torch.randn(args.batch, args.obs_dim, generator=g),
                "terminated": torch.zeros(args.batch)} for _ in range(8)]
    kw = dict(obs_dim=args.obs_dim, action_dim=args.action_dim, total_updates=10**6)
    methods = {
        "plain torch IQL (reference)": plain_iql(args.obs_dim, args.action_dim, args.hidden),
        "otil iql (TorchRL IQLLoss)": OfflineLearner(algo="iql", config=IQLConfig(hidden_dim=args.hidden), **kw).update,
        "otil td3bc (TorchRL TD3BCLoss)": OfflineLearner(algo="td3bc", config=TD3BCConfig(hidden_dim=args.hidden),
                                                         **kw).update,
    }
    times: dict[str, list[float]] = {k: [] for k in methods}
    for name, fn in methods.items():  # warm-up
        for b in batches[:4]:
            fn(b)
    for _ in range(args.rounds):
        for name, fn in methods.items():
            t = time.perf_counter()
            for i in range(args.updates):
                fn(batches[i % len(batches)])
            times[name].append((time.perf_counter() - t) / args.updates)
    ref = float(np.median(times["plain torch IQL (reference)"]))
    print(f"obs {args.obs_dim}, actions {args.action_dim}, hidden {args.hidden}, batch {args.batch}, "
          f"{args.threads} thread(s), median of {args.rounds} rounds of {args.updates} updates")
    print(f"{'method':34s} {'ms/update':>10s} {'x reference':>12s} {'100k updates':>13s} {'1M updates':>11s}")
    for name, ts in times.items():
        m = float(np.median(ts))
        print(f"{name:34s} {1000 * m:10.2f} {m / ref:12.2f} {m * 1e5 / 3600:12.2f}h {m * 1e6 / 3600:10.1f}h")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
