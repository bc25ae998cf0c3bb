"""Bare rclpy ping-pong between two processes (the floor of bench_loop.py).

    python benchmarks/pingpong.py pong &  python benchmarks/pingpong.py ping 3000
"""

import statistics
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from nhsmc_ros.nodes.common import CONTROL_QOS


def main() -> None:
    role = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("bench_" + role)
    ex = EventsExecutor()
    ex.add_node(node)
    if role == "pong":
        pub = node.create_publisher(JointState, "bench_pong", CONTROL_QOS)
        node.create_subscription(JointState, "bench_ping", pub.publish, CONTROL_QOS)
        end = time.monotonic() + float(sys.argv[2]) if len(sys.argv) > 2 else float("inf")
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        return
    count = int(sys.argv[2])
    pub = node.create_publisher(JointState, "bench_ping", CONTROL_QOS)
    got = []
    node.create_subscription(JointState, "bench_pong", got.append, CONTROL_QOS)
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
    time.sleep(1.0)
    msg = JointState(name=["x", "y", "theta"], position=[1.0, 2.0, 3.0], velocity=[0.0] * 3)
    rtt = []
    for _ in range(count):
        n = len(got)
        t0 = time.perf_counter()
        pub.publish(msg)
        while len(got) == n:
            ex.spin_once(timeout_sec=0.01)
        rtt.append(time.perf_counter() - t0)
    print(f"{statistics.median(rtt) * 1e3:.4f}")


if __name__ == "__main__":
    main()
