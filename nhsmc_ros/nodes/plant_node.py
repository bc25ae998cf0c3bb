"""plant_node: integrates (1)-(2) at a fixed rate and publishes the robot state.

Subscribes `wheel_torques` (sensor_msgs/JointState, effort); publishes `state`
(sensor_msgs/JointState: q, q'), `odom` (nav_msgs/Odometry, odom -> base_link) and, with
`publish_clock`, `/clock` (the plant then owns time: stamps are simulation time).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ..core.config import (PLANT_PARAMS, SYSTEM_TYPE, ParamSpec, build_disturbance,
                           build_system, initial_state, resolve, system_param_specs)
from ..core.plant import Plant
from .common import (CLOCK_QOS, CONTROL_QOS, ERROR, OK, WARN, DropCounter, all_finite,
                     declare_specs, diagnostic_array, ns_to_stamp, reject, run_node)

NODE_PARAMS = (
    ParamSpec("rate", 1000.0, "integration and publishing rate in Hz", min_value=1.0,
              max_value=100000.0),
    ParamSpec("publish_clock", False, "publish /clock; stamps become simulation time"),
    ParamSpec("wait_for_command", True, "hold the initial state until the first torque"),
    ParamSpec("command_timeout", 0.0, "s without a torque before zero torque (0 = hold)",
              min_value=0.0),
    ParamSpec("max_catch_up", 50, "most integration periods made up in one tick", min_value=1),
    ParamSpec("odom_rate", 50.0, "odom messages per second (<= rate)", min_value=0.1),
    ParamSpec("frame_id", "odom", "odometry frame (REP-105)"),
    ParamSpec("child_frame_id", "base_link", "body frame (REP-105)"),
    ParamSpec("diagnostics_period", 1.0, "s between /diagnostics messages", min_value=0.01),
)


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__("plant_node")
        kind = str(self.declare_parameter(SYSTEM_TYPE.name, SYSTEM_TYPE.default).value)
        resolve({}, kind)
        specs = (*system_param_specs(kind), *PLANT_PARAMS, *NODE_PARAMS)
        values = declare_specs(self, specs)
        values["system.type"] = kind
        self.values = values
        sysm = build_system(values)
        self.plant = Plant(sysm, build_disturbance(values, sysm.n), values["plant.method"],
                           values["plant.substeps"])
        q0, qd0 = initial_state(values, sysm.n)
        self.plant.reset(q0, qd0)
        self.add_on_set_parameters_callback(
            lambda params: reject("plant parameters are fixed at start-up; restart the node"))
        self.system = sysm
        self._coords = list(sysm.coordinate_names)
        self._actuators = tuple(sysm.actuator_names)
        self._index_cache: dict[tuple[str, ...], list[int] | None] = {}
        self.tau = np.zeros(sysm.r)
        self._dt_ns = int(round(1e9 / values["rate"]))
        self._dt = self._dt_ns * 1e-9
        self._t_ns = 0
        self._start_ns: int | None = None
        self._holding = bool(values["wait_for_command"])
        self._last_cmd_rx: int | None = None
        self.counts = {"steps": 0, "commands": 0, "skipped_periods": 0, "late_ticks": 0}

        self.pub_state = self.create_publisher(JointState, "state", CONTROL_QOS)
        self.pub_odom = self.create_publisher(Odometry, "odom", CONTROL_QOS)
        self.pub_clock = (self.create_publisher(Clock, "/clock", CLOCK_QOS)
                          if values["publish_clock"] else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, "wheel_torques", self._on_torque, CONTROL_QOS)
        self.drops = DropCounter(self, "wheel_torques")
        self._state_msg = JointState()
        self._state_msg.name = self._coords
        self._odom = Odometry()
        self._odom.header.frame_id = values["frame_id"]
        self._odom.child_frame_id = values["child_frame_id"]
        self._odom_period_ns = int(1e9 / values["odom_rate"])
        self._next_odom_ns = 0
        self.create_timer(self._dt, self._tick)
        self.create_timer(values["diagnostics_period"], self._publish_diagnostics)
        self.get_logger().info(
            f"plant {kind} at {values['rate']:g} Hz, method {self.plant.method}, disturbance "
            f"{self.plant.disturbance.kind}, {'sim time (/clock)' if self.pub_clock else 'wall time'}"
            f"{', holding until the first torque' if self._holding else ''}")

    def _on_torque(self, msg: JointState) -> None:
        names = tuple(msg.name)
        if not names:
            self.drops.drop("empty")
            return
        if names not in self._index_cache:
            pos = {n: i for i, n in enumerate(names)}
            self._index_cache[names] = ([pos[n] for n in self._actuators]
                                        if len(pos) == len(names) and
                                        all(n in pos for n in self._actuators) else None)
        idx = self._index_cache[names]
        if idx is None:
            self.drops.drop("wrong_names", f"got {list(names)}, need {list(self._actuators)}")
            return
        if len(msg.effort) != len(names):
            self.drops.drop("wrong_size", f"{len(msg.effort)} efforts for {len(names)} names")
            return
        tau = [msg.effort[i] for i in idx]
        if not all_finite(tau):
            self.drops.drop("non_finite")
            return
        self.tau = np.array(tau)
        self._last_cmd_rx = self.get_clock().now().nanoseconds
        self.counts["commands"] += 1
        if self._holding:
            self._holding = False
            self.get_logger().info("first torque received: integrating")

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.pub_clock is not None:
            if not self._holding:
                self._advance(1)
            self._publish_state(self._t_ns)
            self.pub_clock.publish(Clock(clock=ns_to_stamp(self._t_ns)))
            return
        if self._start_ns is None or self._holding:
            self._start_ns = now - self._t_ns
            self._publish_state(now)
            return
        due = (now - self._start_ns - self._t_ns + self._dt_ns // 2) // self._dt_ns
        limit = self.values["max_catch_up"]
        if due > limit:
            self.counts["skipped_periods"] += due - limit
            self._start_ns += (due - limit) * self._dt_ns
            due = limit
        if due > 1:
            self.counts["late_ticks"] += 1
        if due > 0:
            self._advance(int(due))
            self._publish_state(self._start_ns + self._t_ns)

    def _advance(self, periods: int) -> None:
        timeout = self.values["command_timeout"]
        if timeout > 0.0 and self._last_cmd_rx is not None and (
                self.get_clock().now().nanoseconds - self._last_cmd_rx > timeout * 1e9):
            self.tau = np.zeros(self.system.r)
        for _ in range(periods):
            self.plant.step(self._t_ns * 1e-9, self._dt, self.tau)
            self._t_ns += self._dt_ns
            self.counts["steps"] += 1

    def _publish_state(self, stamp_ns: int) -> None:
        q, qd = self.plant.q, self.plant.qd
        stamp = ns_to_stamp(stamp_ns)
        msg = self._state_msg
        msg.header.stamp = stamp
        msg.position = q.tolist()
        msg.velocity = qd.tolist()
        self.pub_state.publish(msg)
        if stamp_ns < self._next_odom_ns:
            return
        self._next_odom_ns = stamp_ns + self._odom_period_ns
        x, y, yaw = self.system.planar_pose(q)
        v, w = self.system.body_twist(q, qd)
        odom = self._odom
        odom.header.stamp = stamp
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.pose.pose.orientation.z = math.sin(0.5 * yaw)
        odom.pose.pose.orientation.w = math.cos(0.5 * yaw)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = v, w
        self.pub_odom.publish(odom)

    def _publish_diagnostics(self) -> None:
        residual = self.plant.constraint_residual()
        level = OK if residual < 1e-6 and not self.drops.total else WARN
        if not np.all(np.isfinite(self.plant.q)):
            level = ERROR
        values: dict[str, Any] = {**self.counts, "sim_time_s": f"{self._t_ns * 1e-9:.3f}",
                                  "constraint_residual": f"{residual:.3g}",
                                  "torque_drops": self.drops.total,
                                  "holding": self._holding}
        values.update({f"torque_drop.{k}": v for k, v in sorted(self.drops.counts.items())})
        message = "holding for the first torque" if self._holding else "integrating"
        self.pub_diag.publish(diagnostic_array(self, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
