"""Rewarder benchmark: otil's batched Sinkhorn against ROT's per-demo POT loop, and scaling.

Run:  python benchmarks/rewarder.py [--quick] [--headline-only] [--threads 1] [--out FILE]

1. Headline (side by side, one process): the ``otil`` preset (agent
   standard-scaling, cosine cost, Sinkhorn at eps = 0.01, top-3) on
   N = 10 demos x T = 500 steps x d = 24, against what ROT does: per demo,
   the same cosine cost, then POT's ``ot.sinkhorn`` at reg = 0.01 for 100
   iterations (float64), then -(C * P).sum(1). Both report the marginal error
   |P1 - a|_1 + |P^T 1 - b|_1 of their plans, so speed is compared at equal or
   better accuracy. Then POT's batched solver (``ot.batch.solve_batch``, log domain,
   all N problems in one float32 torch call), with otil's tolerance set to
   the marginal error POT reaches.
2. ROT's loop against the otil preset, side by side, on the headline's
   trajectories and on the shipped demo sets (demo 0 against the others).
3. Scaling: T in {250, 500, 1000, 2000} x N in {1, 10, 50} for the sinkhorn,
   emd and greedy solvers through the rewarder: wall time and the peak memory
   the call adds, in units of one N x T x T float32 cost tensor. Each cell runs
   in a fresh subprocess; after one warm-up call (thread pools, BLAS buffers)
   and malloc_trim, the peak RSS is reset and the second call is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from datetime import date

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def trajectory(T: int, d: int, seed: int) -> np.ndarray:
    """A smooth, DMC-like state trajectory: sines of random frequency and phase plus noise."""
    r = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)[:, None]
    x = np.sin(2 * np.pi * t * r.uniform(0.5, 3, size=(1, d)) + r.uniform(0, 6, size=(1, d)))
    return (x * r.uniform(0.1, 5, size=(1, d)) + 0.05 * r.normal(size=(T, d))).astype(np.float32)


def rot_loop(agent: np.ndarray, demos: list[np.ndarray], iters: int = 100) -> tuple[np.ndarray, float]:
    """ROT's rewarder: per-demo cosine cost + POT Sinkhorn (reg 0.01, 100 iterations), top-3 mean."""
    import ot as pot
    import torch

    from otil.rewards.costs import cosine

    m, s = agent.mean(0), agent.std(0)
    s = np.where(s < 1e-6, 1.0, s)
    xa = torch.tensor((agent - m) / s)
    rewards, costs, errs = [], [], []
    for d in demos:
        C = cosine(xa, torch.tensor((d - m) / s)).double().numpy()
        a, b = np.ones(C.shape[0]) / C.shape[0], np.ones(C.shape[1]) / C.shape[1]
        P = pot.sinkhorn(a, b, C, 0.01, numItermax=iters, stopThr=1e-9, warn=False)
        rewards.append(-10.0 * (C * P).sum(1))
        costs.append((C * P).sum())
        errs.append(np.abs(P.sum(1) - a).sum() + np.abs(P.sum(0) - b).sum())
    best = np.argsort(costs)[:3]
    return np.mean([rewards[i] for i in best], 0), float(max(errs))


def pot_batch(agent: np.ndarray, demos: list[np.ndarray], *, method: str, tol: float) -> tuple[np.ndarray, float, int]:
    """The otil preset's rewards through POT's batched solver (``ot.batch.solve_batch``, POT >= 0.9.6): the same
    standardisation and cosine cost, all N problems in one (N, T, T) float32 torch call, reg 0.01, top-3.

    Returns (rewards, largest marginal error over the demos, POT's iteration count).
    """
    import torch
    from ot.batch import solve_batch

    from otil.rewards.costs import cosine

    m, s = agent.mean(0), agent.std(0)
    s = np.where(s < 1e-6, 1.0, s)
    xa = torch.tensor((agent - m) / s)
    C = torch.stack([cosine(xa, torch.tensor((d - m) / s)) for d in demos]).float()
    res = solve_batch(C, reg=0.01, max_iter=10_000, tol=tol, method=method, grad="detach")
    P = res.plan
    T, Tp = C.shape[1], C.shape[2]
    err = ((P.sum(2) - 1 / T).abs().sum(1) + (P.sum(1) - 1 / Tp).abs().sum(1)).max()
    rewards = -10.0 * (C * P).sum(2)
    best = torch.argsort((C * P).sum((1, 2)))[:3]
    return rewards[best].mean(0).numpy(), float(err), int((res.log or {}).get("n_iter", -1))


def timed(fn, repeats: int) -> tuple[float, object]:
    out = fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def headline(repeats: int) -> dict:
    from otil.rewards import make_rewarder

    N, T, d = 10, 500, 24
    demos = [trajectory(T, d, i) for i in range(N)]
    agent = trajectory(T, d, 1000)
    t_rot, (r_rot, err_rot) = timed(lambda: rot_loop(agent, demos), repeats)
    rows = []
    # the default tolerance (1e-3), and the tolerance set to the error ROT's loop reaches
    for label, tol in (("default tol 1e-3", 1e-3), ("tol = ROT's error", err_rot)):
        rewarder = make_rewarder("otil", demos, eps=0.01, tol=tol, warm_start=False)
        t, r = timed(lambda: rewarder(agent), repeats)
        rows.append({
            "label": label, "t": t, "err": rewarder.last_info["marginal_error"], "iters": rewarder.last_info["iterations"],
            "gap": float(np.abs(np.asarray(r) - r_rot).max() / np.abs(r_rot).max()),
        })
    # POT's batched solver (the stronger anchor than a POT loop), and otil at the marginal error POT reaches
    pot_rows = []
    try:
        import ot.batch  # noqa: F401
    except ImportError:
        ot_batch = False
    else:
        ot_batch = True
    # only the log domain: POT's plain batched Sinkhorn underflows at eps 0.01 (NaN plan after 10k iterations)
    for method in ("log_sinkhorn",) if ot_batch else ():
        t, (r, err, iters) = timed(lambda: pot_batch(agent, demos, method=method, tol=1e-3), repeats)
        rewarder = make_rewarder("otil", demos, eps=0.01, tol=max(err, 1e-7), warm_start=False)
        t_otil, r_otil = timed(lambda: rewarder(agent), repeats)
        pot_rows.append({"method": method, "t": t, "err": err, "iters": iters, "t_otil": t_otil,
                         "err_otil": rewarder.last_info["marginal_error"], "iters_otil": rewarder.last_info["iterations"],
                         "gap": float(np.abs(np.asarray(r_otil) - r).max() / np.abs(r).max())})
    return {"N": N, "T": T, "d": d, "t_rot": t_rot, "err_rot": err_rot, "rows": rows, "agent": agent, "demos": demos,
            "pot": pot_rows}


def shipped_cases(h: dict, repeats: int) -> list[dict]:
    """ROT's loop against the otil preset, side by side, on the headline's trajectories and on each shipped
    demo set (demo 0 scored against the others, plans close to a permutation: the hard case)."""
    from otil.data import load_demos
    from otil.rewards import make_rewarder

    cases = [("synthetic (the headline's)", h["agent"], h["demos"])]
    for task in ("cartpole_swingup", "walker_walk", "cheetah_run"):
        path = os.path.join(HERE, "..", "data", "demos", f"{task}.npz")
        if os.path.exists(path):
            obs = [np.asarray(o, np.float32) for o in load_demos(path, obs="states").observations]
            cases.append((f"{task} demos: demo 0 against the other {len(obs) - 1}", obs[0], obs[1:]))
    rows = []
    for label, agent, demos in cases:
        t_rot, (r_rot, _) = timed(lambda: rot_loop(agent, demos), repeats)
        rewarder = make_rewarder("otil", demos, eps=0.01, warm_start=False)
        t, r = timed(lambda: rewarder(agent), repeats)
        rows.append({"label": label, "t_rot": t_rot, "t": t, "iters": rewarder.last_info["iterations"],
                     "gap": float(np.abs(np.asarray(r) - r_rot).max() / np.abs(r_rot).max())})
    return rows


CELL = r"""
import json, sys, time
sys.path.insert(0, {src!r}); sys.path.insert(0, {here!r})
from rewarder import trajectory
from otil.rewards import make_rewarder
N, T, solver = {N}, {T}, {solver!r}
demos = [trajectory(T, 24, i) for i in range(N)]
agent = trajectory(T, 24, 1000)
r = make_rewarder("otil", demos, solver=solver, aggregate="mean", warm_start=False)  # cold: as one episode
def status(key):
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) * 1024 for l in f if l.startswith(key))
r(agent[:64])  # warm-up (short): thread pools and BLAS buffers are allocated once per process
import ctypes
ctypes.CDLL("libc.so.6").malloc_trim(0)  # hand freed memory back, so the peak below is this call's
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # reset the peak RSS (VmHWM) to the current RSS
base = status("VmRSS:")
t0 = time.perf_counter(); out = r(agent); t = time.perf_counter() - t0
peak = status("VmHWM:")
print(json.dumps(dict(t=t, extra=peak - base, err=r.last_info["marginal_error"], iters=r.last_info["iterations"])))
"""


def scaling_cell(N: int, T: int, solver: str) -> dict:
    code = CELL.format(src=os.path.join(HERE, "..", "src"), here=HERE, N=N, T=T, solver=solver)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr else f"exit {proc.returncode}"}
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    res["tensors"] = res["extra"] / (N * T * T * 4)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and a smaller scaling grid")
    ap.add_argument("--out", help="also write the Markdown tables to this file")
    ap.add_argument("--headline-only", action="store_true", help="the side-by-side tables only, no scaling grid")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = ap.parse_args()
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)

    lines = [
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"torch {torch.__version__} ({torch.get_num_threads()} threads), date {date.today()}",
        "",
    ]
    h = headline(3 if args.quick else 7)
    lines += [
        f"### Headline: N = {h['N']} demos x T = {h['T']} x d = {h['d']}, eps = 0.01",
        "",
        "| rewarder | time (ms) | marginal error | iterations |",
        "|---|---:|---:|---:|",
        f"| ROT loop: POT `ot.sinkhorn` per demo, 100 it., float64 | {h['t_rot'] * 1e3:.1f} | {h['err_rot']:.1e} | 100 |",
    ]
    for row in h["rows"]:
        lines.append(f"| otil preset (batched, float32), {row['label']} | {row['t'] * 1e3:.1f} | {row['err']:.1e} | {row['iters']} |")
    lines.append("")
    for row in h["rows"]:
        lines.append(
            f"- {row['label']}: speed-up **{h['t_rot'] / row['t']:.2f}x** (goal >= 3x) at "
            f"{h['err_rot'] / max(row['err'], 1e-12):.1f}x smaller marginal error; largest reward "
            f"difference to ROT's {row['gap']:.1%} of the largest reward."
        )
    if h["pot"]:
        import ot

        lines += ["", f"Against POT {ot.__version__}'s batched solver `ot.batch.solve_batch` (all N problems in one "
                  "(N, T, T) float32 torch call, tol 1e-3), and otil with its tolerance set to the error POT reaches:", "",
                  "| POT method | POT (ms) | POT marginal error | otil (ms) | otil marginal error | otil / POT speed | "
                  "largest reward difference |", "|---|---:|---:|---:|---:|---:|---:|"]
        for row in h["pot"]:
            lines.append(f"| {row['method']} | {row['t'] * 1e3:.1f} | {row['err']:.1e} | {row['t_otil'] * 1e3:.1f} | "
                         f"{row['err_otil']:.1e} | **{row['t'] / row['t_otil']:.2f}x** | {row['gap']:.1%} |")
    lines += [
        "",
        "### ROT's loop against the otil preset on the shipped demo sets",
        "",
        "| trajectories | ROT loop (ms) | otil (ms) | otil iterations | speed-up | largest reward difference |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for row in shipped_cases(h, 3 if args.quick else 5):
        lines.append(f"| {row['label']} | {row['t_rot'] * 1e3:.1f} | {row['t'] * 1e3:.1f} | {row['iters']} | "
                     f"**{row['t_rot'] / row['t']:.2f}x** | {row['gap']:.1%} |")
    lines.append("")
    print("\n".join(lines), flush=True)
    if args.headline_only:
        if args.out:
            with open(args.out, "w") as f:
                f.write("\n".join(lines) + "\n")
        return
    Ts = [250, 500, 1000] if args.quick else [250, 500, 1000, 2000]
    Ns = [1, 10] if args.quick else [1, 10, 50]
    table = [
        "### Scaling (mean aggregate, d = 24); memory = peak added by the call / one N x T x T float32 tensor",
        "",
        "| solver | N | T | time (s) | peak memory (MB) | in cost tensors | marginal error |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    print("\n".join(table), flush=True)
    for solver in ("sinkhorn", "emd", "greedy"):
        for N in Ns:
            for T in Ts:
                r = scaling_cell(N, T, solver)
                if "error" in r:
                    row = f"| {solver} | {N} | {T} | failed: {r['error']} | | | |"
                else:
                    row = (f"| {solver} | {N} | {T} | {r['t']:.3f} | {r['extra'] / 2**20:.0f} | "
                           f"{r['tensors']:.2f} | {r['err']:.1e} |")
                table.append(row)
                print(row, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines + table) + "\n")


if __name__ == "__main__":
    main()
