"""Figures of a sweep (PNG and PDF): success against factors, metric spreads.

* :func:`plot_success_rate`: the success rate at each level of a factor
  with its 95 % Wilson interval (:mod:`.sweep_summary`);
* :func:`plot_success_heatmap`: the success rate over the levels of two
  factors, each cell annotated with successes / runs;
* :func:`plot_metric_distribution`: a metric's histogram over the
  completed runs, with its mean and t interval.

:func:`plot_sweep` draws them all for a sweep: one success figure a factor,
one heat map of the first two factors, one distribution a numeric metric
of the spec.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from kinrefine.analysis.sweep_summary import factor_levels, mean_interval
from kinrefine.diagrams.style import (
    OKABE_ITO,
    SINGLE_COLUMN_WIDTH,
    paper_style,
    save_figure,
)


def _file_name(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def plot_success_rate(
    levels: list[dict], factor: str, path_without_suffix
) -> list[Path]:
    """Success rate against ``factor``'s levels (the summary's entries)."""
    rates = np.array([entry["rate"] for entry in levels])
    intervals = np.array([entry["interval"] for entry in levels], dtype=float)
    positions = np.arange(len(levels))
    with paper_style():
        figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.4))
        axes.errorbar(
            positions,
            rates,
            yerr=[rates - intervals[:, 0], intervals[:, 1] - rates],
            fmt="o",
            capsize=3,
            color=OKABE_ITO[0],
        )
        axes.set_xticks(positions, [entry["level"] for entry in levels])
        axes.tick_params(axis="x", labelrotation=30 if len(levels) > 4 else 0)
        axes.set_xlabel(factor)
        axes.set_ylabel("success rate (95 % Wilson)")
        axes.set_ylim(-0.03, 1.12)
        for x, entry in zip(positions, levels):
            axes.annotate(
                f"{entry['successes']}/{entry['runs']}",
                (x, 1.05),
                ha="center",
                va="bottom",
                fontsize=6,
            )
        return save_figure(figure, path_without_suffix)


def plot_success_heatmap(table, factor_x, factor_y, path_without_suffix) -> list[Path]:
    """Success rate over the levels of two factors (:class:`Factor` s)."""
    columns = factor_levels(table, factor_x)
    rows = factor_levels(table, factor_y)
    success = table["success"].to_numpy(dtype=bool)
    rate = np.full((len(rows), len(columns)), np.nan)
    with paper_style():
        figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.8))
        for i, (_, row_mask) in enumerate(rows):
            for j, (_, column_mask) in enumerate(columns):
                mask = row_mask & column_mask
                if mask.any():
                    rate[i, j] = success[mask].mean()
                    axes.text(
                        j,
                        i,
                        f"{int(success[mask].sum())}/{int(mask.sum())}",
                        ha="center",
                        va="center",
                        fontsize=6,
                        color="white" if rate[i, j] < 0.5 else "black",
                    )
        image = axes.imshow(
            rate, origin="lower", vmin=0.0, vmax=1.0, cmap="cividis", aspect="auto"
        )
        axes.grid(False)
        axes.set_xticks(range(len(columns)), [label for label, _ in columns])
        axes.set_yticks(range(len(rows)), [label for label, _ in rows])
        axes.set_xlabel(factor_x.name)
        axes.set_ylabel(factor_y.name)
        figure.colorbar(image, ax=axes, label="success rate")
        return save_figure(figure, path_without_suffix)


def plot_metric_distribution(values, metric: str, path_without_suffix) -> list[Path]:
    """Histogram of ``values`` of ``metric``, its mean and 95 % t interval."""
    values = np.asarray(values, dtype=float)
    mean, low, high = mean_interval(values)
    with paper_style():
        figure, axes = plt.subplots(figsize=(SINGLE_COLUMN_WIDTH, 2.4))
        axes.hist(values, bins=min(30, max(5, values.size // 3)), color=OKABE_ITO[0])
        axes.axvline(mean, color=OKABE_ITO[1], label=f"mean {mean:.4g}")
        if not math.isnan(low):
            axes.axvspan(low, high, color=OKABE_ITO[1], alpha=0.2, label="95 % t")
        axes.set_xlabel(metric)
        axes.set_ylabel("runs")
        axes.legend()
        return save_figure(figure, path_without_suffix)


def plot_sweep(spec, table, summary, folder) -> list[Path]:
    """All figures of a sweep under ``folder`` (module docstring)."""
    folder = Path(folder)
    written = []
    for name, levels in summary["factors"].items():
        if len(levels) > 1:
            written += plot_success_rate(
                levels, name, folder / f"success_{_file_name(name)}"
            )
    varied = [
        factor
        for factor in spec.factors
        if factor.name in summary["factors"]
        and len(summary["factors"][factor.name]) > 1
    ]
    if len(varied) >= 2:
        x, y = varied[:2]
        written += plot_success_heatmap(
            table,
            x,
            y,
            folder / f"success_{_file_name(x.name)}_{_file_name(y.name)}",
        )
    completed = table["status"] == "ok"
    for name in summary["metrics"]:
        values = table.loc[completed, f"metrics.{name}"].dropna()
        if values.size:
            written += plot_metric_distribution(
                values, name, folder / f"distribution_{_file_name(name)}"
            )
    return written


__all__ = [
    "plot_metric_distribution",
    "plot_success_heatmap",
    "plot_success_rate",
    "plot_sweep",
]
