"""Soak run (not in CI): the 1 kHz loop for `--duration` s (600 by default) in separate
processes; prints each process's memory growth and, per minute, the states, the on-time share
(torque received within one period of the state's stamp) and the tracking error.

    ROS_DOMAIN_ID=46 python benchmarks/soak.py [--duration 600]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from nhsmc_ros.analysis import answer_latency, load_run
from nhsmc_ros.launcher import ProcessGroup, ros_environment
from nhsmc_ros.loop import Loop
from nhsmc_ros.mcap_io.bag import Bag
from nhsmc_ros.resources import package_file
from nhsmc_ros.wire.cdr import decode_joint_states


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=600.0)
    args = parser.parse_args()
    params = package_file("config/paper.yaml")
    with tempfile.TemporaryDirectory() as d, ProcessGroup(Path(d) / "logs",
                                                          ros_environment()) as group:
        out = Path(d) / "soak.mcap"
        loop = Loop(group, str(params), output=str(out), extra={"recorder": {"topics": [
            "/state", "/reference", "/wheel_torques", "/configuration"]}},
            wait_subscribed=["/state", "/wheel_torques"])
        loop.start()  # as nhsmc demo does: see BENCHMARKS.md
        time.sleep(5.0)  # warm-up before the first memory sample
        first = {n: rss_kb(p.popen.pid) for n, p in group.procs.items()}
        end = time.monotonic() + args.duration
        while time.monotonic() < end:
            crashed = group.crashed()
            if crashed:
                raise SystemExit(f"crashed: {[p.name for p in crashed]}")
            time.sleep(1.0)
        last = {n: rss_kb(p.popen.pid) for n, p in group.procs.items()}
        loop.stop()
        for name in first:
            print(f"{name:15s} RSS {first[name] / 1024:7.1f} MB -> {last[name] / 1024:7.1f} MB "
                  f"(growth {(last[name] - first[name]) / 1024:+.1f} MB; target <= 5 MB)")
        run = load_run(str(out))
        raw = Bag(out).read(["/state", "/wheel_torques"])
        states = decode_joint_states(raw["/state"].data).stamp_ns
        torques = decode_joint_states(raw["/wheel_torques"].data).stamp_ns
        states = states[(states >= torques.min()) & (states <= torques.max())]
        late = ~(answer_latency(states, torques, raw["/wheel_torques"].log_ns) <= 1e-3)
        state_minute = (states - states[0]) // (60 * 1_000_000_000)
        record = run.record
        minute = np.floor(record.t / 60.0).astype(int)
        for m in np.unique(minute):
            sel = (minute == m) & (record.t >= 1.0)
            in_minute = state_minute == m
            print(f"minute {m}: {in_minute.sum()} states, on time "
                  f"{100 * (1 - late[in_minute].mean()):.2f}%, max |e| (t >= 1 s) "
                  f"{np.abs(record.e[sel]).max():.4f}")
        print(f"on time overall: {100 * run.health['on_time_share']:.2f}%, answered "
              f"{100 * run.health['answered_share']:.2f}%")


if __name__ == "__main__":
    main()
