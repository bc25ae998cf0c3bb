"""The figures of docs/sweeps.md: runs the three example sweeps of config/sweeps/ with --plot
(about 2 minutes on two cores) and copies their plots into docs/sweeps/; prints each summary.

    python benchmarks/sweep_figures.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = ROOT / "config" / "sweeps"
DOCS = ROOT / "docs" / "sweeps"
FIGURES = {
    "paper_mass_disturbance": {"heatmap_max_abs_e_after_settle.png": "paper_mass_disturbance"},
    "paper_gain_map": {"heatmap_max_abs_e_after_settle.png": "paper_gain_map_error",
                       "heatmap_chattering_tv_per_s.png": "paper_gain_map_tv"},
    "paper_monte_carlo": {"hist_max_abs_e_after_settle.png": "paper_monte_carlo_error",
                          "hist_chattering_tv_per_s.png": "paper_monte_carlo_tv"},
}


def main() -> None:
    DOCS.mkdir(parents=True, exist_ok=True)
    nhsmc = Path(sys.executable).parent / "nhsmc"
    for name, figures in FIGURES.items():
        with tempfile.TemporaryDirectory() as tmp:
            done = subprocess.run([str(nhsmc), "sweep", str(SWEEPS / f"{name}.yaml"), "--out",
                                   tmp, "--plot", "--quiet"], capture_output=True, text=True)
            if done.returncode != 0:
                sys.exit(f"{name}: {done.stderr}")
            print(done.stdout)
            for source, target in figures.items():
                shutil.copyfile(Path(tmp) / source, DOCS / f"{target}.png")


if __name__ == "__main__":
    main()
