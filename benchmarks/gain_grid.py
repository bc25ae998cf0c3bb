"""A grid of super-twisting gain sets in acceleration units (`controller.gain_units:
acceleration`) on scenarios of the suite, each against that scenario's sign law: per set, the
scenarios where it meets the goal of `nhsmc compare` and, where it misses, its worst error
ratio and its share of the sign law's torque variation. The grid behind the recommended set
of config/super_twisting.yaml (docs/control.md, "Where the goal is missed").

    PYTHONPATH=. python benchmarks/gain_grid.py        # 36 sets x 12 scenarios: ~10 min on 2 cores
    PYTHONPATH=. python benchmarks/gain_grid.py --k 6 --k1 6 --k2 30 --eta 10:0.5
"""

from __future__ import annotations

import argparse
import itertools
import time

from nhsmc_ros.suite import Entry, goal, load_laws, load_scenarios, run_suite, select
from nhsmc_ros.sweep.runner import default_workers

HARD = ("wmr_paper/nominal,wmr_paper/random_disturbance,wmr_paper/noise,wmr_lookahead/noise,"
        "wmr_lookahead/delay,diffdrive_wheels/nominal,diffdrive_wheels/delay,"
        "diffdrive_wheels/encoders,diffdrive_lookahead/model_error,diffdrive_lookahead/noise,"
        "diffdrive_lookahead/delay,diffdrive_lookahead/rate_250")


def gain_set(k: float, k1: float, k2: float, eta: float, eps: float) -> Entry:
    """Super-twisting with K, k1, k2 and the eta^2 term (off when eta is 0), constant eps."""
    params = {"controller.law": "super_twisting", "controller.gain_units": "acceleration",
              "controller.smc.k": [k], "controller.smc.eps_mode": "constant",
              "controller.super_twisting.k1": [k1], "controller.super_twisting.k2": [k2]}
    if eta:
        params.update({"controller.smc.eta": eta, "controller.smc.eps0": eps})
    else:
        params["controller.super_twisting.robust_term"] = False
    name = f"K {k:g}, k1 {k1:g}, k2 {k2:g}, " + (f"eta {eta:g}, eps {eps:g}" if eta else
                                                  "no eta^2 term")
    return Entry(name, name, params)


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=floats, default=[6.0, 20.0])
    parser.add_argument("--k1", type=floats, default=[3.0, 6.0, 12.0])
    parser.add_argument("--k2", type=floats, default=[30.0, 60.0])
    parser.add_argument("--eta", default="0:0,10:2,10:0.5",
                        help="eta:eps pairs (eta 0: without the eta^2 term)")
    parser.add_argument("--scenarios", default=HARD, help="scenarios, robots or conditions")
    parser.add_argument("--duration", type=float, default=None)
    args = parser.parse_args()
    pairs = [tuple(float(x) for x in p.split(":")) for p in args.eta.split(",")]
    sets = [gain_set(k, k1, k2, eta, eps) for k, k1, k2, (eta, eps) in
            itertools.product(args.k, args.k1, args.k2, pairs)]
    scenarios = select(load_scenarios(), args.scenarios.split(","), "scenario(s)")
    baseline = load_laws().laws["sign"]
    started = time.perf_counter()
    cells = run_suite([baseline, *sets], scenarios, args.duration, jobs=default_workers())
    for law in sets:
        result = goal(cells, law.name, baseline.name)
        misses = [f"{name} {max(max(g['max_abs_e'].values()), max(g['rms_e'].values())):.3g}"
                  f"/{g['tv_share']:.1%}" for name, g in result.items() if not g["met"]]
        print(f"{law.name}: met {len(result) - len(misses)} of {len(result)}"
              + (f"; missed (error ratio/TV share): {', '.join(misses)}" if misses else ""),
              flush=True)
    print(f"\n{len(cells)} runs in {time.perf_counter() - started:.0f} s on "
          f"{default_workers()} processes")


if __name__ == "__main__":
    main()
