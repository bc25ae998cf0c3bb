"""Throughput of sweeps, measured in one run (nothing else should run on the machine):

1. the batched closed loop (core/batch.py) against the scalar `simulate`, per run, on one core,
   for the same N paper runs (10 s each, the plant mass spread over +-40 %); the batch's
   metrics are checked equal to the scalar ones on the way;
2. a local Dask cluster of 2 worker processes against 1 on the same sweep (the paper map's
   first runs; the cluster's start-up is counted and also reported apart);
3. the 2,500-run paper map from its one command (`nhsmc sweep
   config/sweeps/paper_mass_disturbance.yaml --plot`), wall time.

    python benchmarks/bench_sweep.py                 # about 5 minutes on two cores
    python benchmarks/bench_sweep.py --runs 200 --skip-map
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAP = ROOT / "config" / "sweeps" / "paper_mass_disturbance.yaml"


def one_core() -> int:
    """Pin this process to one core (the batched-vs-scalar figures are per core)."""
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def batched_vs_scalar(runs: int, scalar_runs: int) -> dict:
    import numpy as np

    from nhsmc_ros.core.batch import run_one, run_scenarios
    from nhsmc_ros.core.config import scenario_from_params

    masses = np.linspace(0.3, 0.7, runs)
    params = [{"plant.system.mass": float(m)} for m in masses]
    t0 = time.perf_counter()
    scenarios = [scenario_from_params(p) for p in params]
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    batched = run_scenarios(scenarios)
    t_batch = time.perf_counter() - t0
    pick = np.linspace(0, runs - 1, scalar_runs).round().astype(int)
    t0 = time.perf_counter()
    scalar = [run_one(scenarios[i]) for i in pick]
    t_scalar = time.perf_counter() - t0
    worst = 0.0
    for i, s in zip(pick, scalar):
        b = batched[i].metrics["max_abs_e_after_settle"]
        for k, v in s.metrics["max_abs_e_after_settle"].items():
            worst = max(worst, abs(b[k] - v))
    per_batch, per_scalar = t_batch / runs, t_scalar / scalar_runs
    return {"runs": runs, "scalar_runs": scalar_runs, "build_ms_per_run": 1e3 * build / runs,
            "batched_ms_per_run": 1e3 * per_batch, "scalar_ms_per_run": 1e3 * per_scalar,
            "ratio": per_scalar / per_batch, "max_metric_difference": worst}


def only(path: str, runs: int) -> None:
    """`runs` paper runs (masses over +-40 %) on one path: what farm-bench times from outside."""
    import numpy as np

    from nhsmc_ros.core.batch import run_one, run_scenarios
    from nhsmc_ros.core.config import scenario_from_params

    scenarios = [scenario_from_params({"plant.system.mass": float(m)})
                 for m in np.linspace(0.3, 0.7, runs)]
    if path == "batched":
        run_scenarios(scenarios)
    else:
        for sc in scenarios:
            run_one(sc)


def workers_speedup(runs: int) -> dict:
    """The paper map's first `runs` runs on 1 then 2 local workers (fresh output folders)."""
    from nhsmc_ros.sweep import load_sweep, run_sweep
    from nhsmc_ros.sweep.spec import Sweep

    full = load_sweep(MAP)
    out: dict = {"runs": runs}
    for workers in (1, 2):
        sweep = Sweep(**{**full.__dict__, "_runs": full.runs()[:runs]})
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = run_sweep(sweep, Path(tmp) / "out", workers)
            wall = time.perf_counter() - t0
        assert result.complete
        out[f"{workers}_worker_s"] = wall
        out[f"{workers}_worker_tasks"] = result.execution.tasks if result.execution else 0
    out["speedup"] = out["1_worker_s"] / out["2_worker_s"]
    t0 = time.perf_counter()
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None):
        out["cluster_start_s"] = time.perf_counter() - t0
    return out


def paper_map() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        done = subprocess.run([str(Path(sys.executable).parent / "nhsmc"), "sweep", str(MAP),
                               "--out", tmp, "--plot", "--quiet"], capture_output=True,
                              text=True, timeout=600)
        wall = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr
    return {"runs": 2500, "wall_s": wall, "last_line": done.stdout.strip().splitlines()[-1][:120]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--scalar-runs", type=int, default=None,
                        help="scalar runs to time (default: all of --runs)")
    parser.add_argument("--speedup-runs", type=int, default=2000)
    parser.add_argument("--skip-map", action="store_true")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--only", choices=("batched", "scalar"),
                        help="run --runs paper runs on one path only, for farm-bench pairs: "
                        "farm-bench --pin 0 --vs '... --only scalar --runs 32' -- ... --only "
                        "batched --runs 1000")
    args = parser.parse_args()
    if args.only:
        only(args.only, args.runs)
        return
    results: dict = {}
    if not args.skip_map:  # before pinning: the cluster has both cores
        results["paper_map"] = paper_map()
    allowed = os.sched_getaffinity(0)
    results["workers"] = workers_speedup(args.speedup_runs)
    core = one_core()
    results["one_core"] = {"core": core, **batched_vs_scalar(
        args.runs, args.scalar_runs or args.runs)}
    os.sched_setaffinity(0, allowed)
    if args.json:
        print(json.dumps(results, indent=1))
        return
    b = results["one_core"]
    print(f"batched vs scalar, {b['runs']} paper runs of 10 s on core {b['core']}: "
          f"{b['batched_ms_per_run']:.2f} ms per run batched, {b['scalar_ms_per_run']:.1f} "
          f"ms scalar ({b['scalar_runs']} runs): {b['ratio']:.1f}x (target 30x, moonshot "
          f"100x); scenario set-up {b['build_ms_per_run']:.2f} ms per run; metrics equal to "
          f"{b['max_metric_difference']:.1e}")
    w = results["workers"]
    print(f"local cluster, {w['runs']} runs of the paper map: 1 worker {w['1_worker_s']:.1f} s "
          f"({w['1_worker_tasks']} tasks), 2 workers {w['2_worker_s']:.1f} s "
          f"({w['2_worker_tasks']} tasks): {w['speedup']:.2f}x (target 1.7x); a 2-worker "
          f"cluster starts in {w['cluster_start_s']:.1f} s")
    if "paper_map" in results:
        m = results["paper_map"]
        print(f"paper map, {m['runs']} runs with --plot from one command: {m['wall_s']:.1f} s "
              f"wall (target < 60 s): {m['last_line']}")


if __name__ == "__main__":
    main()
