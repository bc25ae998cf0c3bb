"""Real-time loop figures: the 1 kHz closed loop in separate processes for `--duration` s (60 by
default), with the floor of a bare rclpy ping-pong between two processes measured in the same run.
On time and latency come from the recording (the recorder's receive time of each torque); the
plant also counts, in its /diagnostics, the periods whose torque arrived before its next tick
and the latency from each state's stamp to the arrival of its answer (10 us bins).

    ROS_DOMAIN_ID=45 python benchmarks/bench_loop.py [--duration 60] [--params FILE.yaml]
    ROS_DOMAIN_ID=45 python benchmarks/bench_loop.py --mujoco [--duration 60]
    ROS_DOMAIN_ID=45 python benchmarks/bench_loop.py --neighbours 0 1 2 [--duration 20]

--mujoco runs the loop of config/mujoco_paper.yaml (Section IV, |tau| <= 2 N m) on the exact
plant and then on MuJoCo, and prints both loops' figures.

--neighbours runs, for each count of busy neighbours (CPU-bound processes at normal priority,
started before the loop and ended after it), the loop at normal priority (`--no-realtime`) and
at real-time priority (thread_priority 50) in turn, `--pairs` times, and prints each run's
on-time share and latency (at the recorder and at the plant), its tracking against the quiet
real-time runs' and the CPU of each node as a share of one core.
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


def run_demo(env: dict, duration: float, params: str | None, *flags: str) -> dict:
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration",
                              str(duration), "--json", "--out", f"{d}/loop.mcap",
                              *(["--params", params] if params else []), *flags],
                             env=env, capture_output=True, text=True, timeout=duration * 3 + 120)
        if out.returncode != 0:
            sys.exit(f"demo failed: {out.stderr}")
        return json.loads(out.stdout)


def run_loop(env: dict, duration: float, params: str | None) -> dict:
    return run_demo(env, duration, params)["loop"]


def busy_neighbours(count: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"],
                             start_new_session=True) for _ in range(count)]


def neighbours(env: dict, counts: list[int], duration: float, pairs: int,
               params: str | None) -> None:
    """Plain against real-time, pair by pair, for each count of busy neighbours."""
    runs: dict[tuple[int, str], list[dict]] = {}
    for count in counts:
        for _ in range(pairs):
            for mode, flags in (("plain", ("--no-realtime",)), ("real-time", ())):
                procs = busy_neighbours(count)
                try:
                    runs.setdefault((count, mode), []).append(
                        run_demo(env, duration, params, *flags))
                finally:
                    for proc in procs:
                        proc.kill()
                        proc.wait()
    quiet = runs.get((0, "real-time"), [])
    ref = {z: min(m["max_abs_e_after_settle"][z] for m in quiet) for z in
           quiet[0]["max_abs_e_after_settle"]} if quiet else {}
    against = ("vs quiet real-time " + ", ".join(f"{v:.4f}" for v in ref.values()) if ref
               else "no quiet real-time run to compare with: add 0 to --neighbours")
    print(f"| neighbours | run | on time (recorder) | at the plant | p99 / max latency at the "
          f"plant (ms) | p99 / max at the recorder (ms) | interruptions | max abs e after "
          f"settle ({against}) | CPU "
          f"(share of a core) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (count, mode), got in runs.items():
        for m in got:
            loop = m["loop"]
            err = m["max_abs_e_after_settle"]
            worst = max(err[z] / ref[z] - 1.0 for z in ref) if ref else 0.0
            cpu = ", ".join(f"{n.split('_')[0]} {v:.0%}" for n, v in m["cpu_share"].items())
            print(f"| {count} | {mode} | {loop['on_time_share']:.4f} | "
                  f"{loop.get('plant_on_time_share') or float('nan'):.4f} | "
                  f"{loop.get('plant_latency_p99_ms') or float('nan'):.2f} / "
                  f"{loop.get('plant_latency_max_ms') or float('nan'):.2f} | "
                  f"{loop['latency_p99_ms']:.2f} / {loop['latency_max_ms']:.2f} | "
                  f"{loop['interruptions']} | {', '.join(f'{v:.4f}' for v in err.values())}"
                  f"{f' ({worst:+.0%})' if ref else ''} | {cpu} |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--params", help="the nodes' parameter file (default: the paper's)")
    parser.add_argument("--mujoco", action="store_true",
                        help="the figure-eight on the exact plant, then on MuJoCo")
    parser.add_argument("--neighbours", type=int, nargs="+", metavar="N",
                        help="plain against real-time with N busy neighbours")
    parser.add_argument("--pairs", type=int, default=2, help="runs of each (with --neighbours)")
    args = parser.parse_args()
    env = ros_environment()
    if args.neighbours:
        neighbours(env, args.neighbours, args.duration, args.pairs, args.params)
        return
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
