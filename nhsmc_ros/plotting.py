"""The paper's Figures 1-6 (e, e', s per output against t, each with a zoomed inset) and the
top-down view of the run in the plane."""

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
    """Write Figures 1-6 to `path` (PNG, PDF or SVG) and, beside them, the top-down view;
    each run is RunRecord.plot_series() (t, e, e_dot, s, pose, and z, zd for planar
    outputs)."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.fonttype"] = "none"  # SVG text stays text (editable, searchable)
    import matplotlib.pyplot as plt

    p = len(output_names)
    slipping = [(label, data) for label, data in runs if "slip" in data]
    rows_n = 4 if slipping else 3
    fig = plt.figure(figsize=(6.0 * p + 7.0, 3.0 * rows_n))
    grid = fig.add_gridspec(rows_n, p + 1, width_ratios=[1.0] * p + [7.0 / 6.0])
    axes = [[fig.add_subplot(grid[row, i]) for i in range(p)] for row in range(3)]
    top_down(fig.add_subplot(grid[:, p]), runs)
    if slipping:
        slip_axes(fig.add_subplot(grid[3, :p]), slipping)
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


def slip_axes(ax, runs: Sequence[tuple[str, dict[str, np.ndarray]]]) -> None:
    """A MuJoCo plant's slip against t: lateral and each wheel's longitudinal, m/s."""
    for label, data in runs:
        for i, name in enumerate(data["slip_names"]):
            ax.plot(data["t"], data["slip"][:, i], lw=0.8,
                    label=f"{label}: {name}" if len(runs) > 1 else str(name))
    ax.set_title("Slip (MuJoCo plant): lateral, and each wheel's longitudinal")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("slip [m/s]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper right")


MAX_PATH_POINTS = 20_000
"""Points drawn per path (a long recording is thinned evenly)."""


def top_down(ax, runs: Sequence[tuple[str, dict[str, np.ndarray]]]) -> None:
    """The plane seen from above (odom frame, REP-103): the reference path z_d and the path of
    z for planar outputs, the axle midpoint's path (and, for a robot-shaped plant, the path its
    odometry gave), and the robot's pose every second."""
    colors = iter(("C0", "C1", "C2", "C3"))
    for label, data in runs:
        color = next(colors, "C4")
        t, pose = data["t"], data["pose"]
        step = max(1, len(t) // MAX_PATH_POINTS)
        if "zd" in data:
            ax.plot(data["z"][::step, 0], data["z"][::step, 1], color=color, lw=1.6,
                    label=f"{label}: look-ahead point z")
            ax.plot(data["zd"][::step, 0], data["zd"][::step, 1], "k--", lw=0.9,
                    label=f"{label}: reference path z_d")
        ax.plot(pose[::step, 0], pose[::step, 1], color=color, lw=0.8, alpha=0.6,
                ls=":" if "zd" in data else "-",
                label=f"{label}: axle midpoint" + (" (truth)" if "odom_pose" in data else ""))
        if "odom_pose" in data:
            odom = data["odom_pose"]
            ax.plot(odom[::step, 0], odom[::step, 1], color="C5", lw=0.8, ls="-.",
                    label=f"{label}: axle midpoint as the odometry said")
        if len(t):
            marks = np.searchsorted(t, np.arange(float(t[0]), float(t[-1]) + 1e-9, 1.0))
            marks = np.minimum(marks, len(t) - 1)
            x, y, yaw = pose[marks].T
            ax.quiver(x, y, np.cos(yaw), np.sin(yaw), color=color, angles="xy", width=0.006,
                      scale=25, label=f"{label}: pose every 1 s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Top-down view (odom frame)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")


def comparison_grid(folder: Path, cells) -> list[Path]:
    """`nhsmc compare --plot DIR`: errors.png (max_i |e_i| against t, log scale) and
    torques.png (tau_1 over the last second), one panel per scenario, one line per law."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .outputs import atomic_output

    folder.mkdir(parents=True, exist_ok=True)
    scenarios = list(dict.fromkeys(c.scenario for c in cells))
    cols = min(3, len(scenarios))
    rows = -(-len(scenarios) // cols)
    written = []
    for name, draw in (("errors", _draw_error), ("torques", _draw_torque)):
        fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.2 * rows), squeeze=False)
        for ax, scenario in zip(axes.ravel(), scenarios):
            for cell in (c for c in cells if c.scenario == scenario):
                draw(ax, cell)
            ax.set_title(scenario, fontsize=9)
            ax.grid(True, lw=0.3)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[len(scenarios):]:
            ax.set_visible(False)
        axes[0, 0].legend(fontsize=6, loc="upper right")
        fig.tight_layout()
        path = folder / f"{name}.png"
        with atomic_output(path) as tmp:
            fig.savefig(str(tmp), dpi=100, format="png")
        plt.close(fig)
        written.append(path)
    return written


def _draw_error(ax, cell) -> None:
    t, e = cell.series["t"], cell.series["e"]
    with np.errstate(all="ignore"):
        ax.semilogy(t, np.maximum(np.abs(e).max(axis=1), 1e-9), lw=0.6, label=cell.law)
    ax.set_xlabel("t [s]", fontsize=7)
    ax.set_ylabel("max |e_i| (m, rad)", fontsize=7)


def _draw_torque(ax, cell) -> None:
    ax.plot(cell.series["t_tail"], cell.series["tau_tail"][:, 0], lw=0.6, label=cell.law)
    ax.set_xlabel("t [s]", fontsize=7)
    ax.set_ylabel("tau_1 [N m]", fontsize=7)
