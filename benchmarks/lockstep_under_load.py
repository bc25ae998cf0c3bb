"""Lockstep runs beside busy neighbours (CPU-bound processes at normal priority): each run's
recorded states and torques against `simulate` (1e-9) and against the first run, bit for bit.
Each run is `nhsmc demo --lockstep` on its own domain; the recordings are read with the tests'
independent reader (mcap-ros2-support) by test/nodes/test_lockstep.py's `recorded_series`.

    python benchmarks/lockstep_under_load.py [--runs 4] [--neighbours 4] [--duration 3]
        [--params config/super_twisting.yaml]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test" / "nodes"))

from test_lockstep import recorded_series  # noqa: E402

from nhsmc_ros.core.config import scenario_from_params  # noqa: E402
from nhsmc_ros.core.param_files import load_params_file  # noqa: E402
from nhsmc_ros.launcher import ros_environment  # noqa: E402
from nhsmc_ros.resources import package_file  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--neighbours", type=int, default=4)
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--params", default=str(package_file("config/paper.yaml")))
    parser.add_argument("--first-domain", type=int, default=60)
    args = parser.parse_args()
    offline = scenario_from_params({**load_params_file(args.params),
                                    "simulation.duration": args.duration}).simulate()
    n = offline.q.shape[1]
    steps = int(round(args.duration * 1000))
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(args.neighbours)]
    runs = []
    failed = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.runs):
                out = Path(tmp) / f"run{i}.mcap"
                env = ros_environment(log_dir=Path(tmp) / f"ros{i}",
                                      domain_id=args.first_domain + i)
                env["PYTHONPATH"] = str(ROOT)
                proc = subprocess.run(
                    [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--lockstep", "--duration",
                     str(args.duration), "--json", "--out", str(out), "--params", args.params],
                    capture_output=True, text=True, timeout=600, env=env)
                if proc.returncode != 0:
                    print(f"run {i}: demo failed: {proc.stderr[-2000:]}")
                    failed += 1
                    continue
                got = recorded_series(out)
                worst = 0.0
                for k in range(steps + 1):
                    s = got["/state"].get(k * 1_000_000)
                    t = got["/wheel_torques"].get(k * 1_000_000)
                    if s is not None:
                        worst = max(worst, np.abs(np.array(s[:n]) - offline.q[k]).max(),
                                    np.abs(np.array(s[n:]) - offline.qd[k]).max())
                    if t is not None:
                        worst = max(worst, (np.abs(np.array(t) - offline.tau[k]).max()
                                            / (1.0 + np.abs(offline.tau[k]).max())))
                recorded = [len(got[topic]) for topic in got]
                print(f"run {i}: {recorded[0]} states and {recorded[1]} torques recorded of "
                      f"{steps + 1}; worst difference from simulate {worst:.2e}"
                      f"{'' if worst < 1e-9 else ' DIFFERS'}")
                failed += worst >= 1e-9
                runs.append(got)
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    for j, other in enumerate(runs[1:], 1):
        for topic in ("/state", "/wheel_torques"):
            common = sorted(runs[0][topic].keys() & other[topic].keys())
            same = all(runs[0][topic][k] == other[topic][k] for k in common)
            print(f"{topic}: run 0 against run {j}: {len(common)} common stamps, "
                  f"{'bit-identical' if same else 'DIFFERENT'}")
            failed += not same
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
