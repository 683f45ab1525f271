"""The report's figures: learning curves (Figures 4-6), normalised final returns (Figures 7-12), IQM intervals.

Every band and bar is the interval of [`otil.experiments.stats`][otil.experiments.stats] and says so on its axis;
legends sit beside or under the data, never over it.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from otil.experiments.runs import Run, group, natural
from otil.experiments.stats import CI_NOTE, mean_ci, summarize


def _frames_tick(x: float, _pos: int) -> str:
    """Frames on an axis: 300k, 1.5M."""
    return f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1e3:g}k" if abs(x) >= 1e3 else f"{x:g}"


def plot_curves(runs: list[Run], path: str, *, title: str | None = None) -> str:
    """Figure 4-6 style: one panel per task, mean return with a 90% band per method, expert as a dashed line."""
    import matplotlib.pyplot as plt

    fig = curves_figure(runs, title=title)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    fig.savefig(path, dpi=120, bbox_inches="tight", bbox_extra_artists=legends)  # the canvas grows to hold them
    plt.close(fig)
    return path


def curves_figure(runs: list[Run], *, title: str | None = None) -> Any:
    """The figure of `plot_curves`. Each panel's legend sits under its x label and is left out of
    the layout, so a long legend (ten methods) neither covers a curve nor squashes the panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    groups = group(runs)
    tasks = sorted({env for env, _ in groups})
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        expert = None
        units = set()
        for (env_id, method), rs in groups.items():
            if env_id != task:
                continue
            units.update(r.x_unit for r in rs)
            n = min(len(r.frames) for r in rs)
            x = rs[0].frames[:n]
            mean, lo, hi = mean_ci(np.stack([r.returns[:n] for r in rs]))
            ax.plot(x, mean, label=f"{method} ({len(rs)} seed{'s' if len(rs) > 1 else ''})")
            ax.fill_between(x, lo, hi, alpha=0.25)
            expert = expert or rs[0].expert_return
        if expert:
            ax.axhline(expert, color="k", ls="--", lw=1, label="expert")
        ax.set_title(task)
        ax.set_xlabel(" / ".join(sorted(units)) or "frames")  # otil offline's runs count gradient updates
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(_frames_tick))
        ax.set_ylabel(f"episode return (true)\nband: {CI_NOTE}", fontsize=9)
        long = max(len(label) for label in ax.get_legend_handles_labels()[1]) > 28
        legend = ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=1 if long else 2,
                           frameon=False)  # under the panel and its x label: a legend never covers a curve
        legend.set_in_layout(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_normalized(runs: list[Run], path: str) -> str:
    """Figure 7-12 style: normalised final return per method and task, with 90% bootstrap intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in summarize(runs) if "normalized" in r]
    if not rows:
        raise ValueError("no run has demos with an expert return to normalise by")
    tasks = sorted({r["env_id"] for r in rows})
    methods = sorted({r["method"] for r in rows}, key=natural)
    width = 0.8 / len(methods)
    fig, ax = plt.subplots(figsize=(max(4, 1.6 * len(tasks) * len(methods) ** 0.5), 3.6))
    for j, m in enumerate(methods):
        xs, ys, lo, hi = [], [], [], []
        for i, t in enumerate(tasks):
            for r in rows:
                if r["env_id"] == t and r["method"] == m:
                    xs.append(i + j * width)
                    ys.append(r["normalized"])
                    lo.append(r["normalized"] - r["normalized_ci"][0])
                    hi.append(r["normalized_ci"][1] - r["normalized"])
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=m)
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set_xticks([i + width * (len(methods) - 1) / 2 for i in range(len(tasks))], tasks)
    ax.set_ylabel(f"normalised final return\n(R - random) / (expert - random)\nbars: {CI_NOTE}", fontsize=8)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))  # beside the bars, never over them
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_aggregate(rows: list[dict[str, Any]], path: str, *, title: str | None = None) -> str:
    """rliable-style interval plot: the IQM of each method with its 95% stratified bootstrap interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 0.5 + 0.45 * len(rows)))
    for i, r in enumerate(rows):
        lo, hi = r["iqm_ci"]
        ax.plot([lo, hi], [i, i], lw=6, alpha=0.5, solid_capstyle="butt")
        ax.plot([r["iqm"]], [i], "k|", ms=14)
    ax.set_yticks(range(len(rows)), [r["method"] for r in rows])
    ax.axvline(1.0, color="k", ls="--", lw=1)
    ax.set_xlabel("IQM of the normalised final return (95% CI)")
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
