"""Figures of a sweep: per metric, heatmaps over the two plot axes (one panel per case and per
value of the other grid axes) with the contour where the metric crosses its tolerance, and
for a Monte Carlo sweep histograms per case."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .spec import Metric, Sweep

MAX_PANELS = 12


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _file_name(metric: Metric) -> str:
    return metric.name.replace("/", "_").replace(".", "_")


def _panels(sweep: Sweep) -> list[dict[str, Any]]:
    """The fixed values of each heatmap panel: the case and the grid axes not plotted."""
    others = [(n, v) for n, v in sweep.grid if n not in (sweep.plot_x, sweep.plot_y)]
    cases: list[str | None] = [c for c, _ in sweep.cases] or [None]
    out = []
    for case in cases:
        for point in itertools.product(*(v for _, v in others)):
            panel = {sweep.case_axis: case} if sweep.case_axis else {}
            panel.update((n, x) for (n, _), x in zip(others, point))
            out.append(panel)
    return out[:MAX_PANELS]


def heatmaps(folder: Path, sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """heatmap_<metric>.png per metric; the worst over the samples of a cell (Monte Carlo on
    a grid). Grey: no value (a failed run, or not finished)."""
    if sweep.plot_x is None or sweep.plot_y is None:
        return []
    plt = _pyplot()
    from matplotlib.colors import LogNorm, Normalize

    xs = list(dict(sweep.grid)[sweep.plot_x])
    ys = list(dict(sweep.grid)[sweep.plot_y])
    panels = _panels(sweep)
    written = []
    for metric in sweep.metrics:
        grids = []
        for panel in panels:
            z = np.full((len(ys), len(xs)), np.nan)
            for r in rows:
                if all(r.get(k) == v for k, v in panel.items()):
                    i, j = ys.index(r[sweep.plot_y]), xs.index(r[sweep.plot_x])
                    v = metric.value(r)
                    if not math.isnan(v):
                        z[i, j] = v if math.isnan(z[i, j]) else max(z[i, j], v)
            grids.append(z)
        values = np.concatenate([g[np.isfinite(g)] for g in grids])
        positive = values[values > 0]
        if len(positive) == len(values) and len(values) and positive.max() > 10 * positive.min():
            norm: Any = LogNorm(positive.min(), positive.max())
        else:
            norm = Normalize(*(values.min(), values.max()) if len(values) else (0.0, 1.0))
        cols = min(len(panels), 3)
        nrows = math.ceil(len(panels) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 4.2 * nrows), squeeze=False)
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
        mesh = None
        for ax, panel, z in zip(axes.flat, panels, grids):
            mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(z), cmap=cmap, norm=norm,
                                 shading="nearest")
            if metric.tolerance is not None and len(xs) > 1 and len(ys) > 1:
                beyond = np.where(np.isnan(z), np.inf, z)
                ax.contour(xs, ys, np.minimum(beyond, 1e300), levels=[metric.tolerance],
                           colors="white", linewidths=2.0)
                ax.contour(xs, ys, np.minimum(beyond, 1e300), levels=[metric.tolerance],
                           colors="black", linewidths=0.8)
            if _geometric(xs):
                ax.set_xscale("log")
            if _geometric(ys):
                ax.set_yscale("log")
            ax.set_xlabel(sweep.plot_x)
            ax.set_ylabel(sweep.plot_y)
            if panel:
                ax.set_title(", ".join(f"{k} {v}" for k, v in panel.items()), fontsize=10)
        for ax in list(axes.flat)[len(panels):]:
            ax.set_visible(False)
        label = metric.name + (f" (contour: {metric.tolerance:g})"
                               if metric.tolerance is not None else "")
        if mesh is not None:
            fig.colorbar(mesh, ax=axes.ravel().tolist(), label=label, shrink=0.9)
        fig.suptitle(f"{sweep.name}: {metric.name}", fontsize=11)
        path = folder / f"heatmap_{_file_name(metric)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _geometric(values: Sequence[float]) -> bool:
    """An axis of a log range (drawn on a log scale)."""
    v = np.asarray(values, float)
    if len(v) < 3 or np.any(v <= 0):
        return False
    ratios = v[1:] / v[:-1]
    return bool(np.allclose(ratios, ratios[0], rtol=1e-9) and abs(ratios[0] - 1.0) > 1e-9)


def histograms(folder: Path, sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """hist_<metric>.png per metric of a Monte Carlo sweep: one histogram per case, the
    tolerance as a line; failed runs are counted in the legend."""
    if not sweep.monte_carlo:
        return []
    plt = _pyplot()
    written = []
    cases: list[str | None] = [c for c, _ in sweep.cases] or [None]
    for metric in sweep.metrics:
        fig, ax = plt.subplots(figsize=(7.0, 4.2))
        groups = [(c, np.array([metric.value(r) for r in rows
                                if c is None or r.get(str(sweep.case_axis)) == c]))
                  for c in cases]
        finite = np.concatenate([v[np.isfinite(v)] for _, v in groups])
        log = len(finite) and finite.min() > 0 and finite.max() > 20 * finite.min()
        bins: Any = (np.geomspace(finite.min(), finite.max(), 41) if log else 40) \
            if len(finite) else 10
        for case, values in groups:
            ok = values[np.isfinite(values)]
            failed = len(values) - len(ok)
            label = (f"{case}" if case is not None else "runs") + f" ({len(ok)}" + (
                f", {failed} failed)" if failed else ")")
            ax.hist(ok, bins=bins, histtype="step", linewidth=1.5, label=label)
        if log:
            ax.set_xscale("log")
        if metric.tolerance is not None:
            ax.axvline(metric.tolerance, color="k", linestyle="--",
                       label=f"tolerance {metric.tolerance:g}")
        ax.set_xlabel(metric.name)
        ax.set_ylabel("runs")
        ax.set_title(f"{sweep.name}: {len(rows)} runs", fontsize=10)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = folder / f"hist_{_file_name(metric)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
