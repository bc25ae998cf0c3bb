"""The velocity estimators of core/estimator.py on the suite's `wmr_paper/noise` and
`diffdrive_wheels/encoders` scenarios: for each estimator setting, the recommended law and the
baseline both read through it, and the goal's figures (the recommended law's max |e| and RMS e
after settling over the baseline's, per output, and its share of the baseline's torque total
variation), as `nhsmc compare` computes them. Offline and deterministic (seeded noise); the
table is in docs/control.md.

    PYTHONPATH=. python benchmarks/estimators.py [--duration 10]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from nhsmc_ros.suite import Entry, goal, load_laws, load_scenarios, run_cell

KALMAN = "controller.estimator."

SETTINGS: dict[str, list[tuple[str, dict[str, Any]]]] = {
    "wmr_paper/noise": [
        ("none (the measurements)", {KALMAN + "type": "none"}),
        *((f"kalman, bias_drift {d}", {KALMAN + "bias_drift": [d]})
          for d in (0.1, 1.0, 1.73, 3.16, 10.0)),
        ("kalman without the model, bias_drift 1.73", {KALMAN + "model": False}),
        ("kalman on q only, bias_drift 1.73", {KALMAN + "qd_std": [float("inf")]}),
    ],
    "diffdrive_wheels/encoders": [
        ("none (the differenced speeds)", {KALMAN + "type": "none"}),
        *((f"kalman, bias_drift {d}", {KALMAN + "bias_drift": [d]}) for d in (1.0, 10.0, 100.0)),
        ("kalman without the model, bias_drift 10", {KALMAN + "model": False}),
        *((f"levant, L {L}", {KALMAN + "type": "levant", KALMAN + "lipschitz": [L]})
          for L in (10.0, 100.0)),
    ],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None,
                        help="seconds per run (default: the scenario's own)")
    args = parser.parse_args()
    laws, scenarios = load_laws(), load_scenarios()
    picked = [laws.laws[laws.baseline], laws.laws[laws.recommended]]
    print(f"| scenario | estimator | max\\|e\\| / {laws.baseline} | rms e / {laws.baseline} | "
          f"TV / {laws.baseline} | goal met |\n|---|---|---|---|---|---|")
    started = time.perf_counter()
    for name, settings in SETTINGS.items():
        base = scenarios[name]
        for label, extra in settings:
            scenario = Entry(name, label, {**base.params, **extra})
            cells = [run_cell(scenario, law, args.duration) for law in picked]
            g = goal(cells, laws.recommended, laws.baseline)[name]
            ratios = [" / ".join(f"{v:.3g}" for v in g[k].values()) for k in ("max_abs_e",
                                                                             "rms_e")]
            print(f"| {name} | {label} | {ratios[0]} | {ratios[1]} | {g['tv_share']:.1%} | "
                  f"{'yes' if g['met'] else '**no**'} |", flush=True)
    print(f"\n{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
