"""Exact OT between two equal-length uniform trajectories: scipy's Jonker-Volgenant assignment against POT's
network simplex (`ot.emd`), on the cost matrices otil's rewarders build.

Run:  python benchmarks/emd_solvers.py [--reps 3] [--tasks cartpole_swingup walker_walk cheetah_run]

For each task's shipped demos, the agent is demo 0 (an expert-like episode) or a uniformly random policy's
episode (seed 0), the demo is demo 1. The matrices: the cosine and the euclidean cost between their standardised
states (the `emd` solver's rows of the ablations), and Gromov-Wasserstein's conditional-gradient direction 2 L(G)
(`otil.ot.gromov`) at its start G = a b^T and at its solution, for the euclidean intra-episode costs (GWIL). Both
solvers are exact: the script checks that their plans have the same value, and prints the median of ``--reps``
calls of each after a warm-up call (benchmarks/rewarder.py's `timed`) and their ratio.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))
sys.path.insert(0, HERE)

from rewarder import timed  # noqa: E402


def random_episode(task: str, steps: int) -> np.ndarray:
    from otil.envs import make

    env = make(f"dmc:{task}", obs="states", seed=0)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    out = [obs]
    while len(out) < steps:
        obs, _, term, trunc, _ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    return np.asarray(out[:steps], dtype=np.float64)


def matrices(agent: np.ndarray, demo: np.ndarray) -> dict[str, np.ndarray]:
    import torch

    from otil.ot.dtw import quadratic_tensor
    from otil.ot.gromov import gw
    from otil.rewards.costs import cosine, euclidean

    mu, sd = demo.mean(0), demo.std(0) + 1e-8
    x, y = torch.from_numpy((agent - mu) / sd), torch.from_numpy((demo - mu) / sd)
    C1, C2 = euclidean(x, x), euclidean(y, y)
    n = x.shape[0]
    G0 = torch.full((n, n), 1.0 / n**2, dtype=torch.float64)
    P = gw(C1, C2)
    return {"cosine": cosine(x, y).numpy(), "euclidean": euclidean(x, y).numpy(),
            "GW direction, start": (2 * quadratic_tensor(C1, C2, G0)).numpy(),
            "GW direction, solution": (2 * quadratic_tensor(C1, C2, P)).numpy()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--tasks", nargs="+", default=["cartpole_swingup", "walker_walk", "cheetah_run"])
    args = p.parse_args()
    import ot
    import torch
    from scipy.optimize import linear_sum_assignment

    from otil.data import load_demos

    torch.set_num_threads(1)
    episodes = {}
    for task in args.tasks:
        demos = load_demos(os.path.join(HERE, "..", "data", "demos", f"{task}.npz"))
        obs = [np.asarray(o, dtype=np.float64) for o in demos.observations]
        T = min(len(obs[0]), len(obs[1]))
        episodes[task] = (obs[1][:T], {"demo 0": obs[0][:T], "random policy": random_episode(task, T)})
    print("| task | agent | T | POT (s) | otil, assignment (s; POT / otil) | otil, network simplex (s; POT / otil) "
          "| GW value: POT / assignment / simplex |")
    print("|---|---|---:|---:|---:|---:|---|")
    for task, (demo, agents) in episodes.items():
        for agent_name, agent in agents.items():
            gw_rows(task, agent_name, agent, demo, args.reps)
    print()
    print("| task | agent | matrix | T | assignment (s) | network simplex (s) | assignment / simplex |")
    print("|---|---|---|---:|---:|---:|---:|")
    for task, (demo, agents) in episodes.items():
        T = len(demo)
        for agent_name, agent in agents.items():
            for name, M in matrices(agent, demo).items():
                M = np.ascontiguousarray(M)
                w = np.full(T, 1.0 / T)
                t_lsa, (r, c) = timed(lambda: linear_sum_assignment(M), args.reps)
                t_ns, P = timed(lambda: ot.emd(w, w, M, numItermax=10_000_000), args.reps)
                v_lsa, v_ns = M[r, c].sum() / T, float((P * M).sum())
                if not np.isclose(v_lsa, v_ns, rtol=1e-9, atol=1e-12):
                    raise SystemExit(f"{task} {agent_name} {name}: the two optima differ ({v_lsa} against {v_ns})")
                print(f"| {task} | {agent_name} | {name} | {T} | {t_lsa:.3f} | {t_ns:.3f} | {t_lsa / t_ns:.2f}x |",
                      flush=True)


def gw_rows(task: str, agent_name: str, agent: np.ndarray, demo: np.ndarray, reps: int) -> None:
    """Whole Gromov-Wasserstein solves (GWIL's, euclidean intra-episode costs): otil's `gw` with each exact
    solver for its direction (the network simplex is its default), and POT's `ot.gromov.gromov_wasserstein`
    (the same conditional gradient)."""
    import ot
    import torch

    import otil.ot.gromov as gromov
    from otil.ot.emd import emd
    from otil.rewards.costs import euclidean

    x, y = torch.from_numpy(agent), torch.from_numpy(demo)
    C1, C2 = euclidean(x, x), euclidean(y, y)
    w = np.full(len(y), 1.0 / len(y))
    t_pot, (_, log) = timed(lambda: ot.gromov.gromov_wasserstein(C1.numpy(), C2.numpy(), w, w, "square_loss",
                                                                   log=True), reps)
    times, values = {}, {}
    # otil's gw asks emd for the network simplex; the first variant overrides that
    for name, solver in (("assignment", lambda C, a, b, **_: emd(C, a, b, assignment=True)), ("network simplex", emd)):
        saved, gromov.emd = gromov.emd, solver
        try:
            times[name], (_, info) = timed(lambda: gromov.gw(C1, C2, return_info=True), reps)
        finally:
            gromov.emd = saved
        values[name] = float(info.value)
    print(f"| {task} | {agent_name} | {len(y)} | {t_pot:.2f} | {times['assignment']:.2f} "
          f"({t_pot / times['assignment']:.2f}x) | {times['network simplex']:.2f} "
          f"({t_pot / times['network simplex']:.2f}x) | {log['gw_dist']:.6g} / {values['assignment']:.6g} / "
          f"{values['network simplex']:.6g} |", flush=True)


if __name__ == "__main__":
    main()
