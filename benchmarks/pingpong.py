"""Bare rclpy ping-pong between two processes (the floor of bench_loop.py), with the QoS of
the loop's state and torque streams.

    python benchmarks/pingpong.py pong &  python benchmarks/pingpong.py ping 3000
"""

import statistics
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from nhsmc_ros.nodes.qos import STREAM_QOS


def main() -> None:
    role = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("bench_" + role)
    ex = EventsExecutor()
    ex.add_node(node)
    if role == "pong":
        pub = node.create_publisher(JointState, "bench_pong", STREAM_QOS)
        node.create_subscription(JointState, "bench_ping", pub.publish, STREAM_QOS)
        end = time.monotonic() + float(sys.argv[2]) if len(sys.argv) > 2 else float("inf")
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        return
    count = int(sys.argv[2])
    pub = node.create_publisher(JointState, "bench_ping", STREAM_QOS)
    got = []
    node.create_subscription(JointState, "bench_pong", got.append, STREAM_QOS)
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
    time.sleep(1.0)
    msg = JointState(name=["x", "y", "theta"], position=[1.0, 2.0, 3.0], velocity=[0.0] * 3)
    rtt = []
    lost = 0
    for _ in range(count):
        n = len(got)
        t0 = time.perf_counter()
        pub.publish(msg)
        while len(got) == n and time.perf_counter() - t0 < 1.0:
            ex.spin_once(timeout_sec=0.01)
        if len(got) == n:
            lost += 1  # best effort, as the loop's streams: a lost round is not a round trip
        else:
            rtt.append(time.perf_counter() - t0)
    if lost:
        print(f"{lost} of {count} rounds lost", file=sys.stderr)
    print(f"{statistics.median(rtt) * 1e3:.4f}")


if __name__ == "__main__":
    main()
