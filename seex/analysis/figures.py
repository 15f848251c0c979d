"""The report's figures (matplotlib's object API on the Agg canvas; no pyplot state).

Every figure has labelled axes with units, a legend where colours carry meaning, and a title
that names the statistic it shows. Each function writes one PNG and returns its path.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

SCORE_LABEL = "normalised score (return / expert)"
#: Row labels of reconstruction strips by number of rows (``seex.run.media.ROWS`` order).
STRIP_ROWS = {2: ("$o$", r"$\hat{o}$"),
              5: ("$o$", r"$\hat{o}$", r"$\hat{o}^+$", r"$\hat{o}^-$", "$m$"),
              6: ("$o$", r"$\hat{o}$", r"$\hat{o}^+$", r"$\hat{o}^-$", "Exo-Rec", "$m$")}
DPI = 110


def _figure(width: float, height: float):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    return fig


def save(fig, path: Path) -> Path:
    """Write ``fig`` as PNG (folders created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path


def method_colors(methods: Sequence[str]) -> dict[str, tuple]:
    """A fixed colour per method (tab10, then tab20), the same in every figure."""
    from matplotlib import colormaps

    palette = list(colormaps["tab10"].colors) + list(colormaps["tab20"].colors[1::2])
    return {m: palette[i % len(palette)] for i, m in enumerate(methods)}


def bar_chart(title: str, groups: Sequence[str], methods: Sequence[str],
              stats: Mapping[str, Mapping[str, tuple[float, float]]],
              colors: Mapping[str, tuple], path: Path) -> Path:
    """Grouped bars (Figs. 11–14 style): one group per task, one bar per method.

    Args:
        title: the figure title (names the statistic).
        groups: the x groups (tasks, then e.g. the domain mean).
        methods: bar order.
        stats: ``stats[group][method] = (mean, stderr)``; missing entries leave a gap; a ``nan``
            error draws no error bar.
        colors: per method.
        path: where to write.
    """
    fig = _figure(max(6.0, 1.1 * len(groups) * max(1, len(methods)) ** 0.5 + 3), 4.2)
    ax = fig.add_subplot()
    width = 0.8 / max(1, len(methods))
    x = np.arange(len(groups))
    for i, method in enumerate(methods):
        means = [stats.get(g, {}).get(method, (np.nan, np.nan))[0] for g in groups]
        errors = [stats.get(g, {}).get(method, (np.nan, np.nan))[1] for g in groups]
        errors = [0.0 if not np.isfinite(e) else e for e in errors]
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, means, width, yerr=errors,
               capsize=3, color=colors[method], label=method, edgecolor="black", linewidth=0.4)
    ax.axhline(1.0, color="grey", linestyle="--", linewidth=1, label="expert (1.0)")
    ax.set_xticks(x, [g.replace("_", " ") for g in groups], rotation=15 if len(groups) > 4 else 0)
    ax.set_ylabel(SCORE_LABEL)
    ax.set_xlabel("task")
    ax.set_ylim(bottom=0)
    ax.set_title(textwrap.fill(title, 80), fontsize=11)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(axis="y", alpha=0.3)
    return save(fig, path)


def panel_curves(title: str, tasks: Sequence[str], methods: Sequence[str],
                 curves: Mapping[str, Mapping[str, Mapping[str, list]]],
                 colors: Mapping[str, tuple], path: Path,
                 xlabel: str = "fine-tuning frames (thousands)", spread: str = "std",
                 log_x: bool = False, reference: float | None = None,
                 ylabel: str = SCORE_LABEL, share_y: bool = True) -> Path:
    """Lines with a shaded spread, one panel per task: learning curves (Fig. 3 style),
    score vs pre-training frames (Fig. 4b style), or one panel per metric.

    Args:
        title: figure title (names the statistic and what the shading is).
        tasks: one panel each.
        methods: line order.
        curves: ``curves[task][method]`` with ``frames``, ``mean`` and ``spread`` lists.
        colors: per method.
        path: where to write.
        xlabel: the x axis (frames are shown in thousands).
        spread: the key of the shaded half-width (``std`` or ``stderr``).
        log_x: logarithmic x axis.
        reference: a dotted horizontal line (e.g. 0.9 of expert).
        ylabel: the y axis of the first column.
        share_y: one y scale for all panels (scores), or one per panel (metrics).
    """
    columns = 2 if len(tasks) == 4 else min(3, len(tasks))
    rows = math.ceil(len(tasks) / columns)
    fig = _figure(max(8.0, 3.3 * columns + 2.4), 2.9 * rows + 0.6)
    axes = fig.subplots(rows, columns, squeeze=False, sharey=share_y)
    for ax, task in zip(axes.flat, tasks, strict=False):
        for method in methods:
            curve = curves.get(task, {}).get(method)
            if not curve:
                continue
            frames = np.asarray(curve["frames"], np.float64) / 1000.0
            mean = np.asarray(curve["mean"], np.float64)
            half = np.nan_to_num(np.asarray(curve[spread], np.float64))
            ax.plot(frames, mean, marker="o", markersize=3, color=colors[method], label=method)
            ax.fill_between(frames, mean - half, mean + half, color=colors[method], alpha=0.2)
        if reference is not None:
            ax.axhline(reference, color="red", linestyle=":", linewidth=1)
        if log_x:
            ax.set_xscale("log")
        ax.set_title(textwrap.fill(task.replace("_", " "), 44), fontsize=10)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    for ax in list(axes.flat)[len(tasks):]:
        ax.set_visible(False)
    legend = {label: handle for ax in axes.flat
              for handle, label in zip(*ax.get_legend_handles_labels(), strict=True)}
    handles, labels = list(legend.values()), list(legend)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4),
               fontsize=8)
    fig.suptitle(textwrap.fill(title, 90), fontsize=11)
    return save(fig, path)


def interval_chart(title: str, xlabel: str, rows: Sequence[tuple[str, float, float, float]],
                   colors: Mapping[str, tuple], path: Path,
                   reference: float | None = None) -> Path:
    """Points with horizontal confidence intervals, one row each (rliable style).

    Args:
        title: figure title.
        xlabel: what the x axis shows.
        rows: ``(label, point, low, high)``, drawn top to bottom; the colour is looked up by
            the label's method (the text before " > ", if any).
        colors: per method.
        path: where to write.
        reference: a dashed vertical line (e.g. 0.5 for probabilities of improvement).
    """
    fig = _figure(7.5, 0.45 * len(rows) + 1.3)
    ax = fig.add_subplot()
    y = np.arange(len(rows))[::-1]
    for (label, point, low, high), yy in zip(rows, y, strict=True):
        color = colors.get(label.split(" > ")[0], "black")
        ax.plot([low, high], [yy, yy], color=color, linewidth=6, alpha=0.45,
                solid_capstyle="butt")
        ax.plot([point], [yy], marker="|", markersize=16, color="black")
    if reference is not None:
        ax.axvline(reference, color="grey", linestyle="--", linewidth=1)
    ax.set_yticks(y, [r[0] for r in rows], fontsize=9)
    ax.set_xlabel(xlabel)
    ax.set_title(textwrap.fill(title, 80), fontsize=11)
    ax.grid(axis="x", alpha=0.3)
    return save(fig, path)


def strip_figure(source: Path, title: str, path: Path, tile: int = 64, gap: int = 2) -> Path:
    """A reconstruction strip PNG (``seex.run.media``) with its rows labelled."""
    from PIL import Image

    with Image.open(source) as image:
        pixels = np.asarray(image.convert("RGB"))
    rows = (pixels.shape[0] + gap) // (tile + gap)
    labels = STRIP_ROWS.get(rows, tuple(f"row {i + 1}" for i in range(rows)))
    height = pixels.shape[0] / pixels.shape[1] * 7.0
    fig = _figure(7.6, height + 1.0)
    ax = fig.add_subplot()
    ax.imshow(pixels, interpolation="nearest")
    ax.set_yticks([(tile + gap) * i + tile / 2 for i in range(rows)], labels, fontsize=11)
    columns = (pixels.shape[1] + gap) // (tile + gap)
    ax.set_xticks([(tile + gap) * i + tile / 2 for i in range(columns)],
                  [str(i) for i in range(columns)], fontsize=8)
    ax.set_xlabel("time step in the replayed sequence")
    ax.set_title(title, fontsize=9, pad=10)
    for side in ("top", "right", "bottom", "left"):
        ax.spines[side].set_visible(False)
    return save(fig, path)
