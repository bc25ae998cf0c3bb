"""Tracking error and slip against the wheel-floor friction coefficient mu, on the MuJoCo plant:
the differential-drive robot's figure-eight (config/mujoco_diffdrive.yaml) and the paper's
Section IV scenario with |tau| <= 2 N m (and without a limit), next to the exact plant's
figures; and the traction the paper's torques need (from the exact plant's run: the force each
wheel must pass to the floor over its share of the weight). Prints the tables and rewrites the
generated part of docs/mujoco.md and docs/mujoco/friction_sweep.png.

    python benchmarks/friction_sweep.py            # about a minute on two cores
    python benchmarks/friction_sweep.py --no-write # print only
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from generated import rewrite

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.mujoco_plant import PlantUnstable
from nhsmc_ros.core.param_files import load_params_file

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "mujoco.md"
PLOT = ROOT / "docs" / "mujoco" / "friction_sweep.png"
BEGIN, END = "<!-- sweep:begin (benchmarks/friction_sweep.py) -->", "<!-- sweep:end -->"
G = 9.81

CASES: dict[str, tuple[dict[str, Any], list[float]]] = {
    "diffdrive figure-eight": (
        load_params_file(ROOT / "config" / "mujoco_diffdrive.yaml"),
        [0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5]),
    "diffdrive figure-eight, torque limit 1 N m": (
        {**load_params_file(ROOT / "config" / "mujoco_diffdrive.yaml"),
         "controller.torque_limit": [1.0]}, [0.05, 0.1, 0.2, 0.3, 0.5, 1.0]),
    "Section IV, torque limit 2 N m": (
        {"plant.engine": "mujoco", "controller.torque_limit": [2.0], "metrics.settle_s": 3.0},
        [0.5, 0.8, 1.0, 1.2, 1.3, 1.4, 1.5, 2.0, 5.0, 20.0]),
    "Section IV, no limit": (
        {"plant.engine": "mujoco", "metrics.settle_s": 3.0}, [1.0, 5.0, 20.0, 100.0]),
}


def worst(values: dict[str, float | None] | None) -> float | None:
    got = [v for v in (values or {}).values() if v is not None]
    return max(got) if got else None


def run(case: str, mu: float | None) -> dict[str, Any]:
    """One run: mu None is the exact plant."""
    params = dict(CASES[case][0])
    if mu is None:
        params["plant.engine"] = "exact"
    else:
        params["plant.friction"] = [mu, 0.0, 0.0]
    sc = scenario_from_params(params)
    t0 = time.perf_counter()
    try:
        record = sc.simulate()
    except PlantUnstable as exc:
        return {"case": case, "mu": mu, "unstable": str(exc).split(" under")[0]}
    m = sc.metrics(record)
    slip = m.get("slip") or {}
    return {"case": case, "mu": mu, "wall_s": time.perf_counter() - t0,
            "max_e": worst(m["max_abs_e_after_settle"]),
            "cross_track": m.get("max_cross_track_after_settle"),
            "max_tau": worst(m["max_abs_tau"]),
            "peak_slip": worst(slip.get("max_abs")),
            "slip_after": worst(slip.get("max_abs_after_settle")),
            "slipping_share": slip.get("slipping_share")}


def traction_needed() -> dict[str, float]:
    """The friction coefficient the paper's run asks of each wheel: sqrt(F_long^2 +
    (lambda/2)^2) / (m g / 2), F_long = tau_i / P, lambda the constraint force of (1)."""
    sc = scenario_from_params({})
    plant, controller = sc.plant(), sc.controller()
    controller.reset()
    sysm = sc.truth
    normal = sysm.mass * G / 2.0
    t = np.arange(int(sc.duration * sc.rate) + 1) / sc.rate
    need = np.empty(len(t))
    for k, tk in enumerate(t):
        ref = sc.reference(float(tk))
        step = controller.step(float(tk), plant.q, plant.qd, ref.zd, ref.zd_dot, ref.zd_ddot)
        lam = float(plant.constraint_force(float(tk), step.tau)[0])
        force = np.asarray(step.tau) / sysm.wheel_radius
        need[k] = float(np.hypot(force, 0.5 * lam).max()) / normal
        plant.step(float(tk), 1.0 / sc.rate, step.tau)
    spans = {"0-0.1 s": (0.0, 0.1), "0.1-1 s": (0.1, 1.0), "after 1 s": (1.0, np.inf)}
    out = {f"max {k}": float(need[(t >= a) & (t < b)].max()) for k, (a, b) in spans.items()}
    out["median after 1 s"] = float(np.median(need[t >= 1.0]))
    return out


def fmt(v: Any, spec: str = ".3g") -> str:
    return "-" if v is None else format(v, spec)


def table(rows: list[dict[str, Any]], exact: dict[str, dict[str, Any]]) -> list[str]:
    lines = ["| scenario | mu | max\\|e\\| after settling | / exact plant | max cross-track "
             "(m) | peak slip (m/s) | slip after settling (m/s) | slipping share | max\\|tau\\| |",
             "|---|---|---|---|---|---|---|---|---|"]
    for case in CASES:
        ref = exact[case]
        lines.append(f"| {case} | exact plant | {fmt(ref['max_e'])} | 1 | "
                     f"{fmt(ref['cross_track'])} | 0 | 0 | 0 | {fmt(ref['max_tau'])} |")
        for r in (r for r in rows if r["case"] == case):
            if "unstable" in r:
                lines.append(f"| {case} | {r['mu']:g} | {r['unstable']} | | | | | | |")
                continue
            ratio = r["max_e"] / ref["max_e"] if r["max_e"] is not None else None
            lines.append(f"| {case} | {r['mu']:g} | {fmt(r['max_e'])} | {fmt(ratio, '.2f')} | "
                         f"{fmt(r['cross_track'])} | {fmt(r['peak_slip'])} | "
                         f"{fmt(r['slip_after'])} | {fmt(r['slipping_share'], '.1%')} | "
                         f"{fmt(r['max_tau'])} |")
    return lines


def plot(rows: list[dict[str, Any]], exact: dict[str, dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in CASES
             if sum("unstable" not in r for r in rows if r["case"] == c) >= 2]
    fig, axes = plt.subplots(2, len(cases), figsize=(5.0 * len(cases), 7.0), squeeze=False)
    for col, case in enumerate(cases):
        got = [r for r in rows if r["case"] == case and "unstable" not in r]
        mu = [r["mu"] for r in got]
        top, bottom = axes[0][col], axes[1][col]
        top.loglog(mu, [r["max_e"] for r in got], "o-", label="MuJoCo")
        top.axhline(exact[case]["max_e"], color="k", ls="--", lw=0.8, label="exact plant")
        top.axhline(2 * exact[case]["max_e"], color="k", ls=":", lw=0.8, label="2x exact")
        top.set_title(f"{case}\nmax |e| after settling", fontsize=9)
        bottom.loglog(mu, [r["peak_slip"] for r in got], "o-", label="peak")
        bottom.loglog(mu, [max(r["slip_after"], 1e-6) for r in got], "s-",
                      label="after settling")
        bottom.set_title(f"{case}\nslip (m/s)", fontsize=9)
        for ax in (top, bottom):
            ax.set_xlabel("friction coefficient mu")
            ax.grid(True, which="both", lw=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    PLOT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(PLOT, dpi=100)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()
    jobs = [(case, mu) for case, (_, mus) in CASES.items() for mu in [None, *mus]]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(run, *zip(*jobs)))
    wall = time.perf_counter() - t0
    exact = {r["case"]: r for r in results if r["mu"] is None}
    rows = [r for r in results if r["mu"] is not None]
    need = traction_needed()
    lines = table(rows, exact)
    need_line = ("Traction the paper's torques need (Section IV on the exact plant, mu = "
                 "sqrt(F_long^2 + (lambda/2)^2) / (m g / 2) per wheel): " +
                 ", ".join(f"{k} {v:.3g}" for k, v in need.items()) + ".")
    print("\n".join(lines))
    print(need_line)
    print(f"\n{len(jobs)} runs in {wall:.1f} s on 2 processes")
    if args.no_write:
        return 0
    plot(rows, exact)
    rewrite(DOC, BEGIN, END, [need_line, "", *lines])
    print(f"wrote {DOC.relative_to(ROOT)} and {PLOT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
