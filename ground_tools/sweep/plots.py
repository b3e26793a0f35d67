"""Figures of a Monte Carlo sweep: accuracy per method, and accuracy against control effort.

matplotlib is imported inside :func:`write_plots` (Agg backend), so importing this module, as
the sweep command line does on every call, costs nothing when no figure is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ground_tools.sweep.stats import Point, group_by_method, metric_value, pareto_front

__all__ = ["pareto_front", "write_plots"]

#: A panel goes to log scale when its positive values span more than this ratio (two decades):
#: a diverging baseline at tens of metres would otherwise flatten every other method to a line.
LOG_SPAN = 100.0
MAE_SCALE = 100.0  # Table 3's x 10^-2


def _wants_log(values: Sequence[float]) -> bool:
    x = np.asarray(values, dtype=float)
    if x.size == 0 or np.any(x <= 0.0):
        return False
    return bool(x.max() / x.min() > LOG_SPAN)


def _values(points: Sequence[Point], metric: str, scale: float = 1.0) -> list[float]:
    return [scale * v for p in points if (v := metric_value(p, metric)) is not None]


def write_plots(points: Sequence[Point], out_dir: str | Path) -> list[Path]:
    """Write the sweep's figures as PNG files in ``out_dir``; return their paths.

    * ``sweep_mae_boxplots.png``: per method, box plots of the steady total MAE and of the
      whole-run total MAE (x 10^-2; log scale when a panel spans more than two decades).
    * ``sweep_effort_pareto.png``: steady total MAE against the total variation of the rudder
      command delta_R [rad] and of the shifter command x_G [m], one colour per method, with
      each method's Pareto front (both minimised) as a step line.

    Failed runs and runs without the plotted metrics are left out; the sample sizes are in the
    tick labels and legends. Figures are written even with no data, with empty axes.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups = group_by_method(points)
    methods = list(groups)
    cmap = plt.get_cmap("tab10" if len(methods) <= 10 else "tab20")
    colour = {m: cmap(i % cmap.N) for i, m in enumerate(methods)}
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    panels = (
        ("mae_total_steady", "steady-state total MAE"),
        ("mae_total", "whole-run total MAE"),
    )
    for ax, (metric, title) in zip(axes, panels, strict=True):
        data = {m: _values(groups[m], metric, MAE_SCALE) for m in methods}
        filled = [i for i, m in enumerate(methods) if data[m]]
        if filled:
            boxes = ax.boxplot(
                [data[methods[i]] for i in filled],
                positions=filled,
                widths=0.6,
                patch_artist=True,
                medianprops={"color": "black"},
            )
            for box, i in zip(boxes["boxes"], filled, strict=True):
                box.set(facecolor=colour[methods[i]], alpha=0.6)
        ax.set_xticks(range(len(methods)), [f"{m}\n(n={len(data[m])})" for m in methods])
        ax.set_xlim(-0.5, len(methods) - 0.5)
        if _wants_log([v for m in methods for v in data[m]]):
            ax.set_yscale("log")
        ax.set(
            title=f"{title} per method",
            ylabel="total MAE [x 10^-2, mean of m and rad errors]",
        )
        ax.grid(axis="y", which="both", alpha=0.3)
    save(fig, "sweep_mae_boxplots.png")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    efforts = (
        ("chattering_delta_R", "rudder delta_R", "rad"),
        ("chattering_x_G", "mass shifter x_G", "m"),
    )
    all_y: list[float] = []
    for ax, (metric, name, unit) in zip(axes, efforts, strict=True):
        panel_x: list[float] = []
        for m in methods:
            pairs = [
                (e, MAE_SCALE * a)
                for p in groups[m]
                if (e := metric_value(p, metric)) is not None
                and (a := metric_value(p, "mae_total_steady")) is not None
            ]
            if not pairs:
                continue
            x, y = np.array(pairs, dtype=float).T
            panel_x += x.tolist()
            all_y += y.tolist()
            ax.scatter(x, y, s=14, alpha=0.6, color=colour[m], label=f"{m} (n={x.size})")
            front = pareto_front(x, y)
            ax.step(x[front], y[front], where="post", color=colour[m], lw=1.4)
        if _wants_log(panel_x):
            ax.set_xscale("log")
        ax.set(
            title=f"accuracy vs {name} effort (lines: Pareto fronts)",
            xlabel=f"total variation of {name} command [{unit}]",
        )
        ax.grid(which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    axes[0].set(ylabel="steady-state total MAE [x 10^-2]")
    if _wants_log(all_y):
        axes[0].set_yscale("log")
    save(fig, "sweep_effort_pareto.png")
    return written
