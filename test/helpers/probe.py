"""A test probe process: publishes malformed messages, or sets a parameter, and prints JSON."""

from __future__ import annotations

import json
import math
import sys
import time

import rclpy
from rclpy.parameter import Parameter
from rcl_interfaces.srv import GetParameters, SetParameters
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from nhsmc_ros.nodes.common import CONTROL_QOS, ns_to_stamp

NAN, INF = math.nan, math.inf


def bad_states(now_ns: int) -> list[JointState]:
    def js(names, pos, vel, stamp=now_ns):
        m = JointState()
        m.header.stamp = ns_to_stamp(stamp)
        m.name, m.position, m.velocity = names, pos, vel
        return m

    good = ["x", "y", "theta"]
    return [
        js(good, [0.0, NAN, 0.0], [0.0, 0.0, 0.0]),
        js(good, [0.0, 0.0, INF], [0.0, 0.0, 0.0]),
        js(good, [0.0, 0.0, 0.0], [-INF, 0.0, 0.0]),
        js(good, [0.0, 0.0], [0.0, 0.0]),
        js(good, [0.0, 0.0, 0.0], [0.0]),
        js(["a", "b", "c"], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        js(["x", "x", "theta"], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        js([], [], []),
        js(good, [1e308, 1e308, 1e308], [1e308, 1e308, 1e308]),
        js(good, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], stamp=1),
        js(good, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], stamp=now_ns + 5_000_000_000),
    ]


def bad_torques() -> list[JointState]:
    def js(names, effort):
        m = JointState()
        m.name, m.effort = names, effort
        return m

    wheels = ["wheel_1", "wheel_2"]
    return [js(wheels, [NAN, 0.0]), js(wheels, [0.0, INF]), js(wheels, [1.0]),
            js(["left", "right"], [0.0, 0.0]), js([], []), js(["wheel_1", "wheel_1"], [0.0, 0.0])]


def bad_references() -> list[JointTrajectory]:
    def traj(names, points):
        m = JointTrajectory()
        m.joint_names = names
        out = []
        for k, (pos, vel) in enumerate(points):
            pt = JointTrajectoryPoint()
            pt.positions, pt.velocities = pos, vel
            pt.time_from_start.nanosec = 10_000_000 * k
            out.append(pt)
        m.points = out
        return m

    return [
        traj(["y", "theta"], [([NAN, 0.0], [])]),
        traj(["y", "theta"], [([INF, 0.0], [0.0, 0.0])]),
        traj(["y"], [([0.0], [])]),
        traj(["y", "theta"], [([0.0], [])]),
        traj(["y", "theta"], [([0.0, 0.0], [1.0])]),
        traj(["a", "b"], [([0.0, 0.0], [])]),
        traj([], []),
        traj(["y", "theta"], []),
    ]


def main() -> int:
    rclpy.init()
    node = rclpy.create_node("probe")
    cmd = sys.argv[1]
    try:
        if cmd == "malformed":
            repeat = int(sys.argv[2])
            states = node.create_publisher(JointState, "state", CONTROL_QOS)
            refs = node.create_publisher(JointTrajectory, "reference", 10)
            torques = node.create_publisher(JointState, "wheel_torques", CONTROL_QOS)
            deadline = time.monotonic() + 10.0
            while (states.get_subscription_count() < 1 or refs.get_subscription_count() < 1) \
                    and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            sent = 0
            for _ in range(repeat):  # paced: the controller keeps only the newest state
                for pub, msgs in ((states, bad_states(node.get_clock().now().nanoseconds)),
                                  (refs, bad_references()), (torques, bad_torques())):
                    for m in msgs:
                        pub.publish(m)
                        sent += 1
                        time.sleep(0.003)
            time.sleep(0.5)
            print(json.dumps({"sent": sent}))
        elif cmd == "fuzz":  # publish the messages a hypothesis strategy drew (a JSON file)
            specs = json.loads(open(sys.argv[2]).read())
            pubs = {"state": node.create_publisher(JointState, "state", CONTROL_QOS),
                    "torque": node.create_publisher(JointState, "wheel_torques", CONTROL_QOS),
                    "reference": node.create_publisher(JointTrajectory, "reference", 10)}
            deadline = time.monotonic() + 10.0
            while any(p.get_subscription_count() < 1 for p in pubs.values()) \
                    and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            last = node.get_clock().now().nanoseconds
            for spec in specs:
                now = node.get_clock().now().nanoseconds
                stamp = {"now": now, "zero": 0, "repeat": last, "old": now - 50_000_000,
                         "stale": now - 10_000_000_000, "future": now + 5_000_000_000}[
                    spec["stamp"]]
                last = stamp
                values = [float(v) for v in spec["values"]]
                if spec["kind"] == "reference":
                    m = JointTrajectory(joint_names=spec["names"])
                    m.header.stamp = ns_to_stamp(max(stamp, 0))
                    for k in range(spec["points"]):
                        pt = JointTrajectoryPoint(positions=values,
                                                  velocities=values[:spec["vel"]])
                        pt.time_from_start.nanosec = 10_000_000 * k
                        m.points.append(pt)
                else:
                    m = JointState(name=spec["names"])
                    m.header.stamp = ns_to_stamp(max(stamp, 0))
                    if spec["kind"] == "state":
                        m.position, m.velocity = values, values[:spec["vel"]]
                    else:
                        m.effort = values
                pubs[spec["kind"]].publish(m)
                time.sleep(0.002)
            time.sleep(0.5)
            print(json.dumps({"sent": len(specs)}))
        elif cmd == "setpoint":  # what the README's `ros2 topic pub --rate 2` line sends
            seconds = float(sys.argv[2])
            pub = node.create_publisher(JointTrajectory, "reference", 10)
            msg = JointTrajectory(joint_names=["y", "theta"])
            msg.points = [JointTrajectoryPoint(positions=[1.0, 0.5])]
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                pub.publish(msg)
                time.sleep(0.5)
            print(json.dumps({"sent": True}))
        elif cmd == "set":
            target, name, value = sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
            cli = node.create_client(SetParameters, f"/{target}/set_parameters")
            get = node.create_client(GetParameters, f"/{target}/get_parameters")
            if not cli.wait_for_service(timeout_sec=10.0):
                print(json.dumps({"error": "no service"}))
                return 1
            req = SetParameters.Request()
            req.parameters = [Parameter(name, value=value).to_parameter_msg()]
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
            result = fut.result().results[0]
            g = GetParameters.Request(names=[name])
            fut2 = get.call_async(g)
            rclpy.spin_until_future_complete(node, fut2, timeout_sec=10.0)
            pv = fut2.result().values[0]
            current = Parameter.from_parameter_msg(
                __import__("rcl_interfaces.msg", fromlist=["Parameter"]).Parameter(
                    name=name, value=pv)).value
            if hasattr(current, "tolist"):
                current = current.tolist()
            print(json.dumps({"successful": result.successful, "reason": result.reason,
                              "value": list(current) if isinstance(current, (list, tuple))
                              else current}))
    finally:
        node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
