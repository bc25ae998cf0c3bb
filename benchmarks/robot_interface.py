"""The controller on a robot's own interfaces (issue 25): config/robot/diffbot.yaml's loop with
plant_node as a ros2_control robot (4096-count encoders, wheel odometry, effort commands) and
smc_node on joint_states and odom, against the same loop on the full state (`state`,
`wheel_torques`), run in turn, `--pairs` times, on the exact plant and on MuJoCo (mu 1).

For each run: the plant's stamp-to-answer latency (p50, p99 of its last diagnostics window) and
on-time share, the cross-track error after settling against the truth, and for the robot runs
the error the controller believed and the odometry's drift. On MuJoCo the robot runs are made
uncalibrated, then with the odometry calibrated from the first one's analysis (as a robot's
wheel_radius_multiplier and wheel_separation_multiplier are). The offline full-state figure
(`nhsmc simulate` of the same file) is printed beside.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=47 PYTHONPATH=. \\
        python benchmarks/robot_interface.py [--duration 20] [--pairs 2] [--engines exact mujoco]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from nhsmc_ros.analysis import load_run, run_metrics
from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.param_files import load_params_file
from nhsmc_ros.launcher import ProcessGroup, ros_environment
from nhsmc_ros.loop import Loop
from nhsmc_ros.resources import package_file

PARAMS = str(package_file("config/robot/diffbot.yaml"))
FULL_STATE = {"plant_node": {"interface": "state"}, "smc_node": {"state_source": "state"}}
NO_EFFORT = ["-p", "effort_topic:=''"]
"""The full-state loop publishes no effort commands (nobody takes them)."""
TOPICS = {"robot": ["/joint_states", "/odom", "/ground_truth", "/reference", "/wheel_torques",
                    "/configuration", "/diagnostics"],
          "state": ["/state", "/odom", "/reference", "/wheel_torques", "/configuration",
                    "/diagnostics"]}


def one_run(kind: str, engine: str, duration: float, plant: dict, folder: Path) -> dict:
    env = ros_environment(log_dir=folder / "ros_log",
                          domain_id=int(os.environ.get("ROS_DOMAIN_ID", "47")))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    out = folder / f"{kind}_{engine}_{time.monotonic_ns()}.mcap"
    extra = {"plant_node": {"plant.engine": engine, **plant}, "recorder": {"topics": TOPICS[kind]}}
    if kind == "state":
        extra["plant_node"].update(FULL_STATE["plant_node"])
        extra["smc_node"] = dict(FULL_STATE["smc_node"])
    first = "/joint_states" if kind == "robot" else "/state"
    with ProcessGroup(folder / "logs", env) as group:
        loop = Loop(group, PARAMS, output=str(out), extra=extra,
                    extra_args={"smc_node": NO_EFFORT} if kind == "state" else None,
                    wait_subscribed=[first, "/wheel_torques"], timeout=60.0)
        loop.start()
        time.sleep(duration)
        codes = loop.stop()
    if any(c != 0 for c in codes.values()):
        raise SystemExit(f"{kind} {engine}: a node failed: {codes}")
    m = run_metrics(load_run(str(out)))
    loop_m = m["loop"]
    row = {"kind": kind, "engine": engine,
           "latency_p50_ms": loop_m.get("plant_latency_p50_ms"),
           "latency_p99_ms": loop_m.get("plant_latency_p99_ms"),
           "on_time": loop_m.get("plant_on_time_share"),
           "cross_track_max": m["max_cross_track_after_settle"],
           "cross_track_rms": m["rms_cross_track_after_settle"]}
    if "odometry" in m:
        o = m["odometry"]
        row.update(believed_max=o["believed"]["max_cross_track_after_settle"],
                   drift_max=o["drift_max_m"], calibration=o["calibration"])
    out.unlink()
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--engines", nargs="+", default=["exact", "mujoco"])
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        for engine in args.engines:
            offline = scenario_from_params({**load_params_file(PARAMS), "plant.engine": engine,
                                            "simulation.duration": args.duration}
                                           ).simulate().metrics()
            print(f"{engine}: offline full state, max cross-track after settling "
                  f"{offline['max_cross_track_after_settle']:.4f} m, rms "
                  f"{offline['rms_cross_track_after_settle']:.4f} m", flush=True)
            plant: dict = {}
            if engine == "mujoco":
                first = one_run("robot", engine, args.duration, {}, folder)
                first["kind"] = "robot, uncalibrated"
                rows.append(first)
                print(json.dumps(first), flush=True)
                c = first["calibration"]
                plant = {"right_wheel_radius_multiplier": c["wheel_radius_factor"],
                         "left_wheel_radius_multiplier": c["wheel_radius_factor"],
                         "wheel_separation_multiplier": c["wheel_separation_factor"]}
            for _ in range(args.pairs):
                for kind in ("state", "robot"):
                    row = one_run(kind, engine, args.duration, plant, folder)
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    for engine in args.engines:
        for key in ("latency_p50_ms", "latency_p99_ms", "cross_track_max"):
            robot = [r[key] for r in rows if r["engine"] == engine and r["kind"] == "robot"
                     and r[key] is not None]
            state = [r[key] for r in rows if r["engine"] == engine and r["kind"] == "state"
                     and r[key] is not None]
            if robot and state:
                print(f"{engine} {key}: state median {statistics.median(state):.4g}, robot "
                      f"median {statistics.median(robot):.4g}, robot/state "
                      f"{statistics.median(robot) / statistics.median(state):.3f}")


if __name__ == "__main__":
    main()
