"""Real-time loop figures: the 1 kHz closed loop in separate processes for `--duration` s (60 by
default), with the floor of a bare rclpy ping-pong between two processes measured in the same run.
On time and latency come from the recording (the recorder's receive time of each torque); the
plant also counts, in its /diagnostics, the periods whose torque arrived before its next tick
and the latency from each state's stamp to the arrival of its answer (10 us bins).

    ROS_DOMAIN_ID=45 python benchmarks/bench_loop.py [--duration 60] [--params FILE.yaml]
    ROS_DOMAIN_ID=45 python benchmarks/bench_loop.py --mujoco [--duration 60]

--mujoco runs the loop of config/mujoco_paper.yaml (Section IV, |tau| <= 2 N m) on the exact
plant and then on MuJoCo, and prints both loops' figures.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from nhsmc_ros.launcher import ros_environment

HERE = Path(__file__).resolve().parent


def ping_pong_floor_ms(env: dict, count: int = 3000) -> float:
    pong = subprocess.Popen([sys.executable, str(HERE / "pingpong.py"), "pong", "120"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        out = subprocess.run([sys.executable, str(HERE / "pingpong.py"), "ping", str(count)],
                             env=env, capture_output=True, text=True, timeout=120)
        return float(out.stdout.strip().splitlines()[-1])
    finally:
        pong.kill()
        pong.wait()


def run_loop(env: dict, duration: float, params: str | None) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration",
                              str(duration), "--json", "--out", f"{d}/loop.mcap",
                              *(["--params", params] if params else [])],
                             env=env, capture_output=True, text=True, timeout=duration * 3 + 120)
        if out.returncode != 0:
            sys.exit(f"demo failed: {out.stderr}")
        return json.loads(out.stdout)["loop"]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--params", help="the nodes' parameter file (default: the paper's)")
    parser.add_argument("--mujoco", action="store_true",
                        help="the figure-eight on the exact plant, then on MuJoCo")
    args = parser.parse_args()
    env = ros_environment()
    floor_before = ping_pong_floor_ms(env)
    mujoco = HERE.parent / "config" / "mujoco_paper.yaml"
    with tempfile.TemporaryDirectory() as d:
        exact = Path(d) / "exact.yaml"
        exact.write_text(mujoco.read_text().replace("engine: mujoco", "engine: exact"))
        runs = ([("exact plant", str(exact)), ("MuJoCo plant", str(mujoco))] if args.mujoco
                else [("", args.params)])
        loops = [(label, run_loop(env, args.duration, params)) for label, params in runs]
    floor_after = ping_pong_floor_ms(env)
    floor = 0.5 * (floor_before + floor_after)
    print(f"ping-pong floor (median round trip, two processes): {floor:.3f} ms "
          f"(before {floor_before:.3f}, after {floor_after:.3f})")
    for label, loop in loops:
        report(label, loop, args.duration, floor)


def report(label: str, loop: dict, duration: float, floor: float) -> None:
    if label:
        print(f"-- {label}")
    print(f"loop {duration:g} s at 1 kHz: {loop['states']} states, answered "
          f"{100 * loop['answered_share']:.2f}%, on time (before the next state) "
          f"{100 * loop['on_time_share']:.2f}% (target >= 99%)")
    print(f"state -> torque latency: p50 {loop['latency_p50_ms']:.3f} ms "
          f"({loop['latency_p50_ms'] / floor:.2f}x the floor; target <= 1.5x), "
          f"p99 {loop['latency_p99_ms']:.3f} ms, max {loop['latency_max_ms']:.3f} ms")
    if loop.get("plant_on_time_share") is not None:
        print(f"at the plant: {loop['plant_periods']} periods, answered before the next tick "
              f"{100 * loop['plant_on_time_share']:.2f}%")
    if loop.get("plant_latency_p50_ms") is not None:
        print(f"at the plant: state -> torque latency p50 {loop['plant_latency_p50_ms']:.3f} ms "
              f"({loop['plant_latency_p50_ms'] / floor:.2f}x the floor), "
              f"p99 {loop['plant_latency_p99_ms']:.3f} ms, "
              f"max {loop['plant_latency_max_ms']:.3f} ms")


if __name__ == "__main__":
    main()
