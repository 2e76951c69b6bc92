"""Figures as PNG through matplotlib's object API (the Agg canvas, no display): learning curves with one
panel per task, and the robustness heatmap."""

import textwrap
from pathlib import Path
from typing import Optional

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter, MaxNLocator

from .curves import Band, bands_by_task
from .runs import Run
from .table import TASK_ORDER, method_label

PANEL_INCHES = (4.5, 3.2)  # one task's panel
LEGEND_LINE_INCHES = 0.2  # per legend line under the panels (plus one line of margin)
LEGEND_LINE_CHARS = 60  # a longer label (a variant's settings) wraps, so that it fits under its panel
DPI = 100
ROWS = (("train", "sampled policy"), ("eval", "mean policy"))
METRICS = {"success_rate": "success rate", "return": "return"}
AXES = {"iterations": "iteration", "env_steps": "env steps"}


def method_colors(methods: list[str]) -> dict[str, tuple]:
    """A distinct colour per method: tab10 up to 10 methods, tab20 up to 20 (beyond, they repeat)."""
    palette = colormaps["tab10" if len(methods) <= 10 else "tab20"]
    return {m: palette(i % palette.N) for i, m in enumerate(methods)}


def learning_curves(runs: list[Run], metric: str, x: str, path: Path) -> Optional[Path]:
    """curves_figure as a PNG at path; None if no run logged the metric."""
    fig = curves_figure(runs, metric, x)
    if fig is None:
        return None
    fig.savefig(path, dpi=DPI)
    return path


def _plot_mean(ax, b: Band, color) -> object:
    """The mean over seeds, solid where every seed has a value and dashed where fewer do; the solid line."""
    marker = {"marker": "o" if len(b.x) < 30 else None, "markersize": 3}
    (line,) = ax.plot(b.x, np.where(b.partial, np.nan, b.mean), color=color, **marker)
    if b.partial.any():  # with the points beside it, so that the dashed part joins the solid one
        joined = b.partial | np.r_[b.partial[1:], False] | np.r_[False, b.partial[:-1]]
        ax.plot(b.x, np.where(joined, b.mean, np.nan), color=color, linestyle="--", **marker)
    return line


def curves_figure(runs: list[Run], metric: str, x: str) -> Optional[Figure]:
    """metric ("success_rate" or "return") against x ("iterations" or "env_steps"): a row for the
    sampled (train/) and one for the mean policy (eval/), a column per task; the mean over seeds
    with their min–max shaded. None if no run logged it."""
    rows = [bands_by_task(runs, f"{prefix}/{metric}", x) for prefix, _ in ROWS]
    found = {t for bands in rows for t in bands}
    tasks = [t for t in TASK_ORDER if t in found] + sorted(found - set(TASK_ORDER))
    if not tasks:
        return None
    methods = sorted({m for bands in rows for by_method in bands.values() for m in by_method})
    colors = method_colors(methods)
    labels: dict[str, dict[tuple, str]] = {t: {} for t in tasks}  # task: {method: its legend label}
    for bands in rows:
        for task in tasks:
            for method, b in bands.get(task, {}).items():
                text = f"{method_label(*method)}, {b.label()}"
                labels[task].setdefault(method, "\n".join(textwrap.wrap(text, LEGEND_LINE_CHARS)))
    legend_lines = max(sum(label.count("\n") + 1 for label in labels[t].values()) for t in tasks)
    height = PANEL_INCHES[1] * len(ROWS) + LEGEND_LINE_INCHES * (legend_lines + 1)
    fig = Figure(figsize=(PANEL_INCHES[0] * len(tasks), height), dpi=DPI, layout="constrained")
    axes = fig.subplots(len(ROWS), len(tasks), squeeze=False)
    handles: dict[str, dict[tuple, object]] = {t: {} for t in tasks}  # task: {method: its line}
    for (_, policy), bands, row_axes in zip(ROWS, rows, axes):
        for task, ax in zip(tasks, row_axes):
            for method, b in bands.get(task, {}).items():
                handles[task].setdefault(method, _plot_mean(ax, b, colors[method]))
                ax.fill_between(b.x, b.low, b.high, color=colors[method], alpha=0.2, linewidth=0)
            ax.set_title(f"{task}: {policy}")
            ax.set_xlabel(AXES[x])
            if x == "env_steps":
                ax.xaxis.set_major_locator(MaxNLocator(5))
                ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 200k, 1.5M
            ax.set_ylabel(METRICS[metric])
            if metric == "success_rate":
                ax.set_ylim(-0.02, 1.02)
                ax.axhline(0.9, color="grey", linestyle=":", linewidth=0.8)
            if task not in bands:
                ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
    for task, ax in zip(tasks, axes[-1]):  # one legend per task, under its column, clear of the curves
        methods_here = list(handles[task])  # every task listed has a curve in some row
        ax.legend([handles[task][m] for m in methods_here], [labels[task][m] for m in methods_here],
                  fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.22), frameon=False)
    return fig


def heatmap(cells: list[dict], path: Path, title: str) -> Path:
    """Success rate over a mass_scale x size_scale grid, each cell annotated with its value."""
    masses = sorted({c["mass_scale"] for c in cells})
    sizes = sorted({c["size_scale"] for c in cells})
    grid = np.full((len(masses), len(sizes)), np.nan)
    for c in cells:
        grid[masses.index(c["mass_scale"]), sizes.index(c["size_scale"])] = c["success_rate"]
    fig = Figure(figsize=(2.6 + 1.1 * len(sizes), 1.6 + 0.9 * len(masses)), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    image = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="viridis", origin="lower", aspect="auto")
    ax.set_xticks(range(len(sizes)), [f"{s:g}" for s in sizes])
    ax.set_yticks(range(len(masses)), [f"{m:g}" for m in masses])
    ax.set_xlabel("object size scale")
    ax.set_ylabel("object mass scale")
    ax.set_title(title)
    for (i, j), v in np.ndenumerate(grid):
        ax.text(j, i, "–" if np.isnan(v) else f"{v:.2f}", ha="center", va="center",
                color="black" if v > 0.6 else "white")
    fig.colorbar(image, ax=ax, label="success rate")
    fig.savefig(path, dpi=DPI)
    return path
