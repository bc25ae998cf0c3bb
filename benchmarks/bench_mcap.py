"""MCAP benchmarks: the recorder's highest sustained rate with zero loss, and `analyze`'s read and
decode rate on the sample bag.

    ROS_DOMAIN_ID=43 python benchmarks/bench_mcap.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from nhsmc_ros.launcher import ProcessGroup, ros_environment
from nhsmc_ros.mcap_io.bag import Bag
from nhsmc_ros.wire.cdr import decode_joint_states

HERE = Path(__file__).resolve().parent


def recorder_run(rate: float, seconds: float, tmp: Path, env: dict,
                 qos: str) -> tuple[float, int, int]:
    out = tmp / f"bench_{qos}_{int(rate)}.mcap"
    count = int(rate * seconds)
    with ProcessGroup(tmp / f"logs_{qos}_{int(rate)}", env) as group:
        rec = group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                                 ["--ros-args", "-p", f"output:={out}", "-p",
                                  "topics:=['/bench']", "-p", "queue_depth:=10000"])
        assert group.wait_ready(exists=["/recorder"]).ready, rec.log()
        flood = subprocess.run([sys.executable, str(HERE / "flood.py"), str(count), str(rate),
                                qos],
                               capture_output=True, text=True, timeout=seconds * 10 + 60,
                               env=env)
        achieved = float(flood.stdout.strip().splitlines()[-1])
        time.sleep(0.5)
        group.stop(["recorder"], timeout=20)
    got = len(Bag(out).read(["/bench"])["/bench"])
    return achieved, count, got


def main() -> None:
    env = ros_environment()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for qos in ("reliable", "best_effort"):
            best = 0.0
            for rate in (5_000, 10_000, 20_000, 30_000, 40_000, 60_000):
                achieved, sent, got = recorder_run(rate, 3.0, tmp, env, qos)
                lossless = got == sent
                print(f"recorder ({qos}): offered {rate:>6} msgs/s (publisher achieved "
                      f"{achieved:>6.0f}), recorded {got}/{sent} "
                      f"{'(no loss)' if lossless else '(LOSS)'}")
                if not lossless:
                    break
                best = achieved
            print(f"recorder ({qos}): highest sustained rate with zero loss: {best:.0f} msgs/s "
                  "(target >= 20000)")
    bag_path = HERE.parent / "bags" / "paper_demo.mcap"
    rates = []
    for _ in range(5):
        bag = Bag(bag_path)
        t0 = time.perf_counter()
        topics = bag.read(["/state", "/wheel_torques", "/smc_state"])
        n = 0
        for data in topics.values():
            decode_joint_states(data.data)
            n += len(data)
        rates.append(n / (time.perf_counter() - t0))
    rates.sort()
    print(f"analyze: read + decode {n} JointState messages of the sample bag: "
          f"{rates[2]:.0f} msgs/s median of 5 (target >= 500000)")


if __name__ == "__main__":
    main()
