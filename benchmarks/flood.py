"""Publisher for bench_mcap.py: N JointState messages at a target rate, sequence in the stamp,
reliable or best effort (the QoS of the loop's streams)."""

import sys
import time

import rclpy
from sensor_msgs.msg import JointState

from nhsmc_ros.nodes.qos import CONTROL_QOS, STREAM_QOS


def main() -> None:
    count, rate = int(sys.argv[1]), float(sys.argv[2])
    qos = STREAM_QOS if sys.argv[3:] == ["best_effort"] else CONTROL_QOS
    rclpy.init()
    node = rclpy.create_node("flood")
    pub = node.create_publisher(JointState, "/bench", qos)
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.3)
    msg = JointState()
    msg.name = ["x", "y", "theta"]
    msg.position = [0.0, 1.0, 2.0]
    msg.velocity = [0.0, 1.0, 2.0]
    t0 = time.perf_counter()
    for k in range(count):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1_000_000_000)
        pub.publish(msg)
        due = t0 + (k + 1) / rate
        while time.perf_counter() < due:
            pass
    achieved = count / (time.perf_counter() - t0)
    time.sleep(0.5)
    print(f"{achieved:.0f}")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
