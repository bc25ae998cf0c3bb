"""Issue 30's table rerun: the differential-drive robot's look-ahead point on its figure-eight
(config/diffdrive_figure8.yaml, 20 s, settled from 3 s), as shipped and with the plant's mass
and inertia 30 % above the model, its wheel radius 4 % above and the disturbance x3: the
file's law (14) with sign switching and as shipped (saturation), the former recommended
diffdrive set (force units, the wheel outputs' k1 = 0.37, k2 = 2.9), and the recommended
config/super_twisting.yaml (acceleration units). Offline and deterministic.

    PYTHONPATH=. python benchmarks/carry_over.py     # about a minute
"""

from __future__ import annotations

import time
from pathlib import Path

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.param_files import load_params_file
from nhsmc_ros.suite import table_row

ROOT = Path(__file__).resolve().parent.parent
ERRORS = {"plant.system.mass": 13.0, "plant.system.inertia": 0.65,
          "plant.system.wheel_mass": 0.65, "plant.system.wheel_inertia": 0.0065,
          "plant.system.wheel_inertia_diameter": 0.00325, "plant.system.wheel_radius": 0.052,
          "plant.disturbance.scale": 3.0}
FORMER = {"controller.law": "super_twisting", "controller.smc.k": [5.0, 5.0],
          "controller.smc.eta": 5.0, "controller.smc.eps_mode": "constant",
          "controller.smc.eps0": 2.0, "controller.super_twisting.k1": [0.37],
          "controller.super_twisting.k2": [2.9]}
LAWS = {
    "the file's gains, sign switching": {"controller.law": "smc",
                                         "controller.smc.switching": "sign"},
    "the file's law (saturation)": {},
    "the former recommended diffdrive set": FORMER,
    "config/super_twisting.yaml": load_params_file(ROOT / "config" / "super_twisting.yaml"),
}


def main() -> None:
    base = {**load_params_file(ROOT / "config" / "diffdrive_figure8.yaml"),
            "simulation.duration": 20.0, "metrics.settle_s": 3.0}
    print("| case | law | max cross-track after settling (m) | RMS (m) | torque TV (N m/s) |\n"
          "|---|---|---|---|---|")
    started = time.perf_counter()
    for case, extra in (("as shipped", {}), ("+30 % mass and inertia, +4 % wheel radius, "
                                             "disturbance x3", ERRORS)):
        for label, law in LAWS.items():
            sc = scenario_from_params({**base, **extra, **law})
            m = sc.metrics(sc.simulate())
            print(f"| {case} | {label} | {m['max_cross_track_after_settle']:.3g} | "
                  f"{m['rms_cross_track_after_settle']:.3g} | "
                  f"{table_row(m)['tv_per_s']:.3g} |", flush=True)
    print(f"\n{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
