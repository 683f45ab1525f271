"""The paper's analysis figures as commands (``otil figure 2``, ``otil figure 3``).

- Figure 2: sigma_min and sigma_max, the extremes of the per-dimension
  standard deviation of the agent's rollouts that the rolling preprocessor
  (agent standard-scaling, Eq. (9)) divides by, over training. Prop. 1 bounds
  the reward of a trajectory by -moved / sigma_max and -moved / sigma_min, so
  these act as the reward scale's modulators. Any ``otil train`` run with
  ``agent_standardize`` (OTIL from states, the quickstart) logs them to
  TensorBoard as ``rewarder/std_min`` and ``rewarder/std_max``.
- Figure 3: the barycenter of four linear trajectories from the origin in
  four directions. By Prop. 3 it maximises the mean-aggregated OT reward
  (identity squashing, squared Euclidean cost), yet it has the shape of none
  of them: it stays near the origin.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch


def std_history(run_dir: str) -> dict[str, np.ndarray]:
    """Frames and sigma_min / sigma_max of a run's rolling agent statistics, from its TensorBoard log."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb = os.path.join(run_dir, "tb")
    if not os.path.isdir(tb):
        raise FileNotFoundError(f"{run_dir} has no TensorBoard log (tb/); give a run directory of 'otil train'")
    acc = EventAccumulator(tb, size_guidance={"scalars": 0})
    acc.Reload()
    tags = acc.Tags().get("scalars", [])
    if "rewarder/std_min" not in tags:
        raise ValueError(f"{run_dir} logged no rolling agent statistics (rewarder/std_min): Figure 2 needs a run "
                         "whose preprocessor is agent_standardize, e.g. 'otil quickstart' or 'otil train' from states")
    lo, hi = acc.Scalars("rewarder/std_min"), acc.Scalars("rewarder/std_max")
    return {"frames": np.array([e.step for e in lo]), "std_min": np.array([e.value for e in lo]),
            "std_max": np.array([e.value for e in hi])}


def figure2(run_dir: str, out: str) -> dict[str, Any]:
    """Plot Figure 2 for ``run_dir`` into the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = std_history(run_dir)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    for ax, key, name in zip(axes, ("std_min", "std_max"), ("$\\sigma_{\\min}$", "$\\sigma_{\\max}$")):
        ax.plot(h["frames"], h[key])
        ax.set_xlabel("frames")
        ax.set_title(name + " of agent rollouts")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return {"plot": out, "points": len(h["frames"]), **{k: (float(v.min()), float(v.max())) for k, v in h.items()
                                                          if k != "frames"}}


def linear_trajectories(T: int = 20, angles_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)) -> list[np.ndarray]:
    """Figure 3's demos: unit-speed lines from the origin, one per angle, T steps each."""
    t = np.linspace(0.0, 1.0, T)[:, None]
    return [np.hstack([t * np.cos(a), t * np.sin(a)]).astype(np.float64) for a in np.deg2rad(angles_deg)]


def barycenter(demos: list[np.ndarray], *, iters: int = 50, seed: int = 0, tol: float = 1e-10) -> np.ndarray:
    """Free-support 2-Wasserstein barycenter of equal-length uniform trajectories (Cuturi & Doucet 2014).

    Fixed point: with P_n the exact optimal plan between x and demo n (squared
    Euclidean cost), x <- (1/N) sum_n T P_n y_n. Each step does not increase
    sum_n W_2^2(x, y_n); it stops when x moves less than ``tol``.
    """
    from otil import ot

    T = len(demos[0])
    if any(len(d) != T for d in demos):
        raise ValueError("barycenter: the trajectories must have the same length")
    Y = torch.tensor(np.stack(demos))
    x = torch.tensor(np.random.default_rng(seed).normal(scale=0.1, size=demos[0].shape))
    for _ in range(iters):
        P = ot.emd(torch.cdist(x.expand(len(demos), -1, -1), Y) ** 2)
        new = (T * P @ Y).mean(0)
        if float((new - x).abs().max()) < tol:
            x = new
            break
        x = new
    return x.numpy()


def figure3(out: str, *, T: int = 20) -> dict[str, Any]:
    """Plot Figure 3 into the PNG ``out``; returns the mean-aggregated rewards of the barycenter and each demo."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from otil.rewards import make_rewarder

    demos = linear_trajectories(T)
    x = barycenter(demos)
    r = make_rewarder("otil", [d.astype(np.float32) for d in demos], preprocessor="identity", cost="sqeuclidean",
                      solver="emd", aggregate="mean", scale=1.0)
    scores = {"barycenter": float(r(x.astype(np.float32)).sum())}
    scores.update({f"demo {i}": float(r(d.astype(np.float32)).sum()) for i, d in enumerate(demos)})
    fig, ax = plt.subplots(figsize=(4, 4))
    for i, d in enumerate(demos):
        ax.plot(d[:, 0], d[:, 1], "-o", ms=3, alpha=0.6, label="demos" if i == 0 else None, color="tab:blue")
    ax.plot(x[:, 0], x[:, 1], "o", ms=4, color="tab:red", label="barycenter")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("Barycenter of 4 linear trajectories", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return {"plot": out, "rewards": scores, "barycenter_radius": float(np.linalg.norm(x, axis=1).max())}
