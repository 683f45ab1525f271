"""Plots a person would trust (issue 20): legends under the panels, never over a curve, and panels that a
long legend does not squash."""

import numpy as np

from otil.experiments.plots import curves_figure
from otil.experiments.runs import Run


def _runs(methods: int) -> list[Run]:
    frames = np.arange(0, 300_001, 10_000)
    return [Run(path=f"r{m}_{s}", env_id="dmc:walker_walk", method=f"method_with_a_long_name_{m} reward_norm=auto",
                seed=s, frames=frames, returns=np.linspace(0, 900, len(frames)) * (m + 1) / methods + s,
                expert_return=970.0, finished=True)
            for m in range(methods) for s in range(2)]


def test_a_long_legend_sits_under_the_panel_and_leaves_its_height():
    fig = curves_figure(_runs(10))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (ax,) = fig.axes
    legend = ax.get_legend()
    assert len(legend.get_texts()) == 11  # ten methods and the expert line
    panel = ax.get_tightbbox(renderer)  # the panel with its ticks and labels
    box = legend.get_window_extent(renderer)
    assert box.y1 <= panel.y0, "the legend overlaps the panel or its x label"
    assert ax.get_window_extent(renderer).height / fig.dpi >= 2.5, "the legend squashed the panel"
