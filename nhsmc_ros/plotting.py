"""The paper's Figures 1-6 (e, e', s per output against t, each with a zoomed inset)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def _inset_window(t: np.ndarray, width: float = 0.2) -> tuple[float, float]:
    """A late window where the chattering is visible (the paper's local magnifying graphs)."""
    t_end = float(t[-1])
    start = max(float(t[0]), t_end - max(width, 2.5 * (t[1] - t[0]) if len(t) > 1 else width)
                - 0.3 * (t_end - float(t[0])))
    return start, start + width


def plot_figures(path: str | Path, runs: Sequence[tuple[str, dict[str, np.ndarray]]],
                 output_names: Sequence[str]) -> None:
    """Write Figures 1-6 to `path` (PNG); each run is (label, {t, e, e_dot, s})."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = len(output_names)
    fig, axes = plt.subplots(3, p, figsize=(6.0 * p, 9.0), squeeze=False)
    rows = (("e", "position error", "Fig. {n} Position error of {z}"),
            ("e_dot", "velocity error", "Fig. {n} Velocity error of {z}'"),
            ("s", "sliding variable", "Fig. {n} Sliding surface s{i}"))
    number = 1
    for row, (key, ylabel, title) in enumerate(rows):
        for i, z in enumerate(output_names):
            ax = axes[row][i]
            inset = ax.inset_axes((0.5, 0.52, 0.46, 0.42))
            for label, data in runs:
                t = data["t"]
                y = data[key][:, i]
                ax.plot(t, y, lw=0.8, label=label)
                lo, hi = _inset_window(t)
                sel = (t >= lo) & (t <= hi)
                inset.plot(t[sel], y[sel], lw=0.8)
            ax.set_title(title.format(n=number, z=z, i=i + 1))
            ax.set_xlabel("t [s]")
            ax.set_ylabel(ylabel)
            ax.grid(True, lw=0.3)
            inset.tick_params(labelsize=6)
            inset.grid(True, lw=0.3)
            inset.set_title("zoom", fontsize=7)
            if len(runs) > 1:
                ax.legend(fontsize=7, loc="lower right")
            number += 1
    fig.tight_layout()
    fig.savefig(str(path), dpi=110, format=Path(path).suffix.lstrip(".").lower() or "png")
    plt.close(fig)
