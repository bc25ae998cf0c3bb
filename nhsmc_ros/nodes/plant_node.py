"""plant_node: integrates (1)-(2) at a fixed rate and publishes the robot state.

Subscribes `wheel_torques` (sensor_msgs/JointState, effort); publishes `state`
(sensor_msgs/JointState: q, q'), `odom` (nav_msgs/Odometry, odom -> base_link) and, with
`publish_clock`, `/clock` (the plant then owns time: stamps are simulation time).
"""

from __future__ import annotations

import math
import struct
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ..core.config import (PLANT_PARAMS, SYSTEM_TYPE, build_disturbance,
                           build_system, initial_state, resolve, system_param_specs)
from ..core.metrics import LoopHealth
from ..core.plant import Plant
from ..mcap_io.cdr import CdrError, JointStateEncoder, decode_joint_state
from ..core.node_params import PLANT_NODE_PARAMS as NODE_PARAMS
from .common import (ERROR, OK, QOS_OVERRIDES, STREAM_QOS, WARN, DropCounter, WaitReport,
                     accept, all_finite, clock_ns, declare_specs, diagnostic_array, guarded,
                     match_names, ns_to_stamp, overridable, publisher_count, reject, run_node,
                     sim_clock_missing, steady_clock)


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
        q0, qd0 = initial_state(values, sysm)
        self.plant.reset(q0, qd0)
        names = {spec.name for spec in specs} | {SYSTEM_TYPE.name}
        self.add_on_set_parameters_callback(
            lambda params: reject("plant parameters are fixed at start-up; restart the node")
            if any(p.name in names for p in params) else accept())
        self.system = sysm
        self._coords = list(sysm.coordinate_names)
        self._actuators = tuple(sysm.actuator_names)
        self._now = clock_ns(self)
        self._index_cache: dict[tuple[str, ...], list[int] | None] = {}
        self.tau = np.zeros(sysm.r)
        self._dt_ns = int(round(1e9 / values["rate"]))
        self._dt = self._dt_ns * 1e-9
        self._t_ns = 0
        self._start_ns: int | None = None
        self._holding = bool(values["wait_for_command"])
        self._last_cmd_rx: int | None = None
        self.counts = {"steps": 0, "commands": 0, "skipped_periods": 0, "late_ticks": 0}
        self._awaiting: int | None = None  # stamp of the last state published on the timer
        self._answered = False  # ... and whether its torque has arrived
        self._ahead: tuple[Any, tuple] | None = None  # (torque, state one period on)
        self._health = LoopHealth(values["on_time_warn"], values["latency_warn"] or self._dt)
        self._degraded: list[str] = []
        self._degraded_said = 0.0

        opts = {"qos_overriding_options": QOS_OVERRIDES}
        self.pub_state = self.create_publisher(JointState, "state", overridable(STREAM_QOS),
                                               **opts)
        self.pub_odom = self.create_publisher(Odometry, "odom", overridable(STREAM_QOS), **opts)
        self.lockstep = bool(values["lockstep"])
        self.pub_clock = (self.create_publisher(Clock, "/clock", STREAM_QOS)
                          if values["publish_clock"] or self.lockstep else None)
        self._answers: dict[int, np.ndarray] = {}
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, "wheel_torques", self._on_torque,
                                 overridable(STREAM_QOS), raw=True, **opts)
        self.drops = DropCounter(self, "wheel_torques")
        self._state_cdr = JointStateEncoder(self._coords, sysm.n, sysm.n, 0)
        self._torque_cdr = JointStateEncoder(self._actuators, 0, 0, sysm.r)
        self._odom = Odometry()
        self._odom.header.frame_id = values["frame_id"]
        self._odom.child_frame_id = values["child_frame_id"]
        self._odom_period_ns = int(1e9 / values["odom_rate"])
        self._next_odom_ns = 0
        # a plant that publishes /clock owns time: its timers never wait for a /clock
        owns_time = self.pub_clock is not None
        timer_clock = steady_clock() if owns_time else None
        if not self.lockstep:
            self._timer = self.create_timer(self._dt, self._tick, clock=timer_clock)
            self.create_timer(values["diagnostics_period"], self._publish_diagnostics,
                              clock=timer_clock)
        self.counts["lockstep_timeouts"] = self.counts["lockstep_retries"] = 0
        self._torque_topic = self.resolve_topic_name("wheel_torques")
        WaitReport(self, self._waiting_for)
        follows = bool(self.get_parameter("use_sim_time").value)
        self.get_logger().info(
            f"plant {kind} at {values['rate']:g} Hz, method {self.plant.method}, disturbance "
            f"{self.plant.disturbance.kind}, "
            f"{'lockstep' if self.lockstep else 'sim time' if owns_time else 'wall time'}"
            f"{' (on /clock)' if follows and not owns_time else ''}"
            f"{', holding until the first torque' if self._holding else ''}")
        if follows and owns_time:
            self.get_logger().info("use_sim_time: this plant publishes /clock itself, so its "
                                   "timers run on steady time")

    def _waiting_for(self) -> str | None:
        if self.pub_clock is None and sim_clock_missing(self):
            return "/clock (use_sim_time is true and this plant does not publish it: set " \
                "publish_clock, or start the node that does)"
        if self._holding:
            return f"the first torque on {publisher_count(self, self._torque_topic)}"
        return None

    @guarded("drops")
    def _on_torque(self, data: bytes) -> None:
        """Raw CDR: the controller's own layout is unpacked in one step, anything else is
        decoded and checked field by field."""
        fast = self._torque_cdr.decode(data)
        if fast is not None:
            stamp, tau = fast[0], list(fast[1])
        else:
            try:
                stamp, names, _, _, effort = decode_joint_state(data)
            except (CdrError, UnicodeDecodeError, struct.error) as exc:
                self.drops.drop("malformed", str(exc))
                return
            idx = match_names(names, self._actuators, self._index_cache, self.drops)
            if idx is None:
                return
            if len(effort) != len(names):
                self.drops.drop("wrong_size", f"{len(effort)} efforts for {len(names)} names")
                return
            tau = [float(effort[i]) for i in idx]
        if not all_finite(tau):
            self.drops.drop("non_finite")
            return
        if max(map(abs, tau)) > self.values["max_torque"]:
            self.drops.drop("out_of_range", f"|tau| > max_torque {self.values['max_torque']:g}")
            return
        self.tau = np.array(tau)
        rx = self._now()
        if self.lockstep:
            self._answers[stamp] = self.tau
        elif stamp == self._awaiting and not self._answered:
            self._answered = True
            self._health.add_latency(rx - stamp)
            self._step_ahead()
        self._last_cmd_rx = rx
        self.counts["commands"] += 1
        if self._holding and not self.lockstep:  # lockstep starts on the answer to state 0
            self._holding = False
            self.get_logger().info("first torque received: integrating")

    def play(self, should_stop, spin_once) -> None:
        """Lockstep: the plant owns time (see `lockstep`); without it, the timers drive."""
        if not self.lockstep:
            while not should_stop():
                spin_once(0.1)
            return
        timeout, retry = self.values["lockstep_timeout"], self.values["lockstep_retry"]
        stop_ns = int(self.values["stop_after"] * 1e9)
        clock_ns = int(self.values["clock_period"] * 1e9)
        next_clock = 0
        next_diag = time.monotonic()
        warned = 0.0
        while not should_stop():
            stamp = self._t_ns
            self._publish_state(stamp)
            if stamp >= next_clock or self._holding:  # after the state: off the answer's path
                next_clock = stamp + clock_ns
                self.pub_clock.publish(Clock(clock=ns_to_stamp(stamp)))  # type: ignore[union-attr]
            now = time.monotonic()
            deadline, resend = now + timeout, now + retry
            while stamp not in self._answers and not should_stop():
                now = time.monotonic()
                if now >= deadline:
                    break
                if now >= resend and not self._holding:
                    resend = now + retry
                    self.counts["lockstep_retries"] += 1
                    self._publish_state(stamp)
                spin_once(min(deadline, resend) - now)
            if should_stop():
                return
            tau = self._answers.pop(stamp, None)
            if self._holding and tau is None:
                continue  # repeat the first state until a controller answers it
            if self._holding:
                self._holding = False
                self.get_logger().info("first torque received: integrating")
            if tau is None:
                tau = np.zeros(self.system.r)
                self.counts["lockstep_timeouts"] += 1
                if time.monotonic() - warned > 2.0:
                    warned = time.monotonic()
                    self.get_logger().warning(
                        f"no torque for the state at {stamp * 1e-9:.3f} s within {timeout} s: "
                        f"zero torque for this step ({self.counts['lockstep_timeouts']} so far)")
            if self._answers:
                self._answers = {k: v for k, v in self._answers.items() if k > stamp}
            self.tau = tau
            self.plant.step(self._t_ns * 1e-9, self._dt, tau)
            self._t_ns += self._dt_ns
            self.counts["steps"] += 1
            if stop_ns and self._t_ns >= stop_ns:
                c = self.counts
                self.get_logger().info(
                    f"simulated {self._t_ns * 1e-9:g} s: done ({c['steps']} steps, "
                    f"{c['lockstep_retries']} states sent again, {c['lockstep_timeouts']} "
                    "steps with zero torque)")
                return
            if time.monotonic() >= next_diag:
                next_diag = time.monotonic() + self.values["diagnostics_period"]
                self._publish_diagnostics()

    def _tick(self) -> None:
        now = self._now()
        if self.pub_clock is not None:
            if not self._holding:
                self._advance(1)
            self._publish_state(self._t_ns)
            self.pub_clock.publish(Clock(clock=ns_to_stamp(self._t_ns)))
            return
        if self._start_ns is None or self._holding:
            # the time grid of the states is the timer's own: a state is never published
            # before its stamp, and the stamp-to-torque latency includes the timer's lateness
            scheduled = now + (self._timer.time_until_next_call() or 0) - self._dt_ns
            self._start_ns = min(scheduled, now) - self._t_ns
            self._publish_state(self._start_ns + self._t_ns)
            return
        due = (now - self._start_ns - self._t_ns) // self._dt_ns
        limit = self.values["max_catch_up"]
        if due > limit:
            self.counts["skipped_periods"] += due - limit
            self._start_ns += (due - limit) * self._dt_ns
            due = limit
        if due > 1:
            self.counts["late_ticks"] += 1
        if due > 0:
            if self._awaiting is not None:  # a period ends: was its state answered before?
                self._health.add_periods(int(due), self._answered)
            self._advance(int(due))
            self._awaiting, self._answered = self._start_ns + self._t_ns, False
            self._publish_state(self._awaiting)

    def _advance(self, periods: int) -> None:
        timeout = self.values["command_timeout"]
        if timeout > 0.0 and self._last_cmd_rx is not None and (
                self._now() - self._last_cmd_rx > timeout * 1e9):
            self.tau = np.zeros(self.system.r)
        ahead, self._ahead = self._ahead, None
        for i in range(periods):
            if i == 0 and ahead is not None and ahead[0] is self.tau:
                self.plant.restore(ahead[1])
            else:
                self.plant.step(self._t_ns * 1e-9, self._dt, self.tau)
            self._t_ns += self._dt_ns
            self.counts["steps"] += 1

    def _step_ahead(self) -> None:
        """Integrate the coming period as soon as the torque answering the last state is in,
        so that the next tick only publishes; kept only if that torque is still the one held
        (the same zero-order hold as integrating at the tick)."""
        start = self.plant.snapshot()
        self.plant.step(self._t_ns * 1e-9, self._dt, self.tau)
        self._ahead = (self.tau, self.plant.snapshot())
        self.plant.restore(start)

    def _publish_state(self, stamp_ns: int) -> None:
        q, qd = self.plant.q, self.plant.qd
        self.pub_state.publish(self._state_cdr.encode(stamp_ns, q.tolist() + qd.tolist()))
        if stamp_ns < self._next_odom_ns:
            return
        stamp = ns_to_stamp(stamp_ns)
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
        degraded = self._health.close_window()
        values: dict[str, Any] = {**self.counts, "sim_time_s": f"{self._t_ns * 1e-9:.3f}",
                                  **self._health.summary(),
                                  "constraint_residual": f"{residual:.3g}",
                                  "torque_drops": self.drops.total,
                                  "holding": self._holding}
        values.update({f"torque_drop.{k}": v for k, v in sorted(self.drops.counts.items())})
        message = "holding for the first torque" if self._holding else "integrating"
        if degraded:
            level = max(level, WARN)
            message = "loop degraded: " + "; ".join(degraded)
            values["loop_degraded"] = "; ".join(degraded)
            now = time.monotonic()
            if not self._degraded or now - self._degraded_said >= 10.0:
                self._degraded_said = now
                self.get_logger().warning(
                    f"{message} over the last {self.values['diagnostics_period']:g} s: the "
                    "controller's answers come late (CPU load? see the README on the CPU a "
                    f"{self.values['rate']:g} Hz loop needs)")
        elif self._degraded:
            self.get_logger().info("loop healthy again")
        self._degraded = degraded
        self.pub_diag.publish(diagnostic_array(self, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
