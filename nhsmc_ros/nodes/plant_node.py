"""plant_node: integrates (1)-(2) at a fixed rate and publishes the robot state (a managed
node: it steps only while active).

Subscribes `wheel_torques` (sensor_msgs/JointState, effort); publishes `state`
(sensor_msgs/JointState: q, q'), `odom` (nav_msgs/Odometry, odom -> base_link). With
`interface: robot` it is a ros2_control robot instead (core/robot_sensors.py): it publishes
`joint_states` (the wheel joints' encoder angles, drive velocities and efforts), `odom`
dead-reckoned from them, `ground_truth` (nav_msgs/Odometry, for analysis only) and takes
std_msgs/Float64MultiArray effort commands on `command_topic`. With
`plant.engine: mujoco` `slip` (sensor_msgs/JointState: velocity = lateral slip and each wheel's
longitudinal slip in m/s, stamped as the state) and, with `publish_clock`, `/clock` (the
plant then owns time: stamps are simulation time). How time
advances is decided by the core's plant clocks (real time, own clock, lockstep).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Mapping

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..core import diagnostic_keys as keys
from ..core.config import build_plant, build_sensor_model, build_system, initial_state
from ..core.sensor import Sensor
from ..core.metrics import LoopHealth
from ..core.mujoco_plant import PlantUnstable
from ..core.plant_clock import Lockstep, Next, RealTimeSteps, SimTimeSteps, TorqueHold
from ..core.robot_sensors import RobotShaped
from ..core.robot_state import wheel_joints
from ..realtime import RealtimeSettings
from ..wire.cdr import JointStateEncoder
from ..wire.readers import Drop, JointStateReader
from .clocks import clock_ns, ns_to_stamp, sim_clock_missing, steady_clock
from .diagnostics import ERROR, OK, WARN, WaitReport, diagnostic_array, publisher_count
from .guard import DropCounter, guarded
from .main import run_node
from .qos import QOS_OVERRIDES, STREAM_QOS, overridable
from .lifecycle import ManagedNode

NODE = "plant_node"


class PlantNode(ManagedNode):
    role = keys.PLANT

    def __init__(self) -> None:
        super().__init__(NODE)
        self.declare_parameters_of(NODE)
        self._now = clock_ns(self)
        self.values: dict[str, Any] = {}
        self.lockstep = False
        self.exit_code = 0
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        WaitReport(self, self._waiting_for)

    def realtime_settings(self, values: Mapping[str, Any]) -> RealtimeSettings:
        """Normal priority in lockstep: its time is its own, and at real-time priority the
        loop would take the CPU from the recorder (which then loses samples)."""
        settings = RealtimeSettings.from_values(values)
        if settings.thread_priority and self.get_parameter("lockstep").value is True:
            self.get_logger().info("lockstep: thread_priority not applied (simulated time "
                                   "needs no real-time priority)")
            return dataclasses.replace(settings, thread_priority=0)
        return settings

    # -- lifecycle --------------------------------------------------------------------------
    def configure(self) -> None:
        values = self.read(self.specs)
        sysm = build_system(values, outputs=False)
        plant = build_plant(values, sysm)
        q0, qd0 = initial_state(values, sysm)
        plant.reset(q0, qd0)
        self.values, self.system, self.plant = values, sysm, plant
        self.robot = (RobotShaped(values, sysm, q0) if values["interface"] == "robot"
                      else None)
        self.sensor = Sensor(build_sensor_model(values), sysm.n, 1.0 / values["rate"])
        self.publish_configuration(values)
        self._coords = list(sysm.coordinate_names)
        dt_ns = int(round(1e9 / values["rate"]))
        self._dt_ns, self._dt = dt_ns, dt_ns * 1e-9
        self.hold = TorqueHold(sysm.r, values["max_torque"], values["command_timeout"],
                               bool(values["wait_for_command"]))
        self._health = LoopHealth(values["on_time_warn"], values["latency_warn"] or self._dt)
        self.lockstep = bool(values["lockstep"])
        self._ahead: tuple[Any, tuple] | None = None  # (torque, state one period on)
        self._degraded: list[str] = []
        self._silent = False
        self.failure: str | None = None
        """Why the plant stopped (MuJoCo became unstable): it integrates and publishes no more
        until it is configured again."""
        self._degraded_said = 0.0
        self.counts = {"commands": 0}
        opts = {"qos_overriding_options": QOS_OVERRIDES}
        self.pub_state = self.create_lifecycle_publisher(
            JointState, "state" if self.robot is None else "joint_states",
            overridable(STREAM_QOS), **opts)
        self.pub_odom = self.create_lifecycle_publisher(Odometry, "odom",
                                                        overridable(STREAM_QOS), **opts)
        self.pub_truth = (self.create_lifecycle_publisher(
            Odometry, "ground_truth", overridable(STREAM_QOS), **opts)
            if self.robot is not None else None)
        self.pub_clock = (self.create_lifecycle_publisher(Clock, "/clock", STREAM_QOS)
                          if values["publish_clock"] or self.lockstep else None)
        slip_names = plant.slip_names
        self.pub_slip = (self.create_lifecycle_publisher(JointState, "slip",
                                                         overridable(STREAM_QOS), **opts)
                         if slip_names else None)
        self._slip_cdr = JointStateEncoder(list(slip_names), 0, len(slip_names), 0)
        self._slip_peak = np.zeros(len(slip_names))
        for pub in (self.pub_state, self.pub_odom, self.pub_truth, self.pub_clock,
                    self.pub_slip):
            if pub is not None:
                self.keep(pub)
        self._torques = JointStateReader(wheel_joints(values, sysm), ("effort",))
        if self.robot is None:
            self._state_cdr = JointStateEncoder(self._coords, sysm.n, sysm.n, 0)
        else:
            self._state_cdr = JointStateEncoder(list(self.robot.wheel_joints), sysm.r, sysm.r,
                                                sysm.r)
        self._odom = Odometry()
        self._odom.header.frame_id = values["frame_id"]
        self._odom.child_frame_id = values["child_frame_id"]
        self._odom_period_ns = int(1e9 / values["odom_rate"])
        self._next_odom_ns = 0
        self._odom_ns = -1
        self.steps: RealTimeSteps | SimTimeSteps | Lockstep
        if self.lockstep:
            self.steps = Lockstep(dt_ns, values["lockstep_timeout"], values["lockstep_retry"],
                                  int(values["clock_period"] * 1e9),
                                  int(values["stop_after"] * 1e9))
        elif self.pub_clock is not None:
            self.steps = SimTimeSteps(dt_ns)
        else:
            self.steps = RealTimeSteps(dt_ns, values["max_catch_up"], self._health)
        if self.robot is None:
            self.drops = DropCounter(self, "wheel_torques")
            torques = self.keep(self.create_subscription(
                JointState, "wheel_torques", self._on_torque, overridable(STREAM_QOS),
                raw=True, qos_overriding_options=QOS_OVERRIDES))
        else:
            self.drops = DropCounter(self, values["command_topic"])
            torques = self.keep(self.create_subscription(
                Float64MultiArray, values["command_topic"], self._on_command,
                overridable(STREAM_QOS), qos_overriding_options=QOS_OVERRIDES))
        # a plant that publishes /clock owns time: its timers never wait for a /clock
        owns_time = self.pub_clock is not None
        self._timer_clock = steady_clock() if owns_time else None
        self._timer: Any = None
        self._torque_topic = torques.topic_name
        follows = bool(self.get_parameter("use_sim_time").value)
        self.get_logger().info(
            f"plant {self.kind} at {values['rate']:g} Hz, {plant.describe()}, disturbance "
            f"{plant.disturbance.kind}, "
            f"{'lockstep' if self.lockstep else 'sim time' if owns_time else 'wall time'}"
            f"{' (on /clock)' if follows and not owns_time else ''}"
            + (f", a ros2_control robot: joint_states {list(self.robot.wheel_joints)} "
               f"({values['encoder_ticks']} ticks per revolution), wheel odometry, efforts on "
               f"{self._torque_topic}" if self.robot is not None else "")
            + (", holding until the first torque" if self.hold.holding else ""))
        if follows and owns_time:
            self.get_logger().info("use_sim_time: this plant publishes /clock itself, so its "
                                   "timers run on steady time")

    def activate(self) -> None:
        if not self.lockstep:
            self._timer = self.keep(self.guard.timer(self._dt, self._tick,
                                                     clock=self._timer_clock), "deactivate")
            self.keep(self.guard.timer(self.values["diagnostics_period"],
                                       self._publish_diagnostics, clock=self._timer_clock),
                      "deactivate")
        self.get_logger().info("active: stepping")

    def deactivate(self) -> None:
        self._timer = None  # destroyed with what activate kept
        self.get_logger().info("inactive: the plant stands still")

    def _waiting_for(self) -> str | None:
        if self.state_label != "active":
            return None
        if self.pub_clock is None and sim_clock_missing(self):
            return "/clock (use_sim_time is true and this plant does not publish it: set " \
                "publish_clock, or start the node that does)"
        if self.hold.holding:
            return f"the first torque on {publisher_count(self, self._torque_topic)}"
        return None

    # -- input ------------------------------------------------------------------------------
    @guarded("drops")
    def _on_torque(self, data: bytes) -> None:
        got = self._torques.read(data)
        if isinstance(got, Drop):
            self.drops.drop(*got)
            return
        stamp, tau = got
        problem = self.hold.problem(tau)
        if problem is not None:
            self.drops.drop(*problem)
            if isinstance(self.steps, Lockstep):
                self.steps.refuse(stamp, problem[1])
            return
        rx = self._now()
        self.counts["commands"] += 1
        if isinstance(self.steps, Lockstep):  # lockstep starts on the answer to state 0
            self.steps.answer(stamp, np.array(tau))
            return
        if self.hold.accept(tau, rx):
            self.get_logger().info("first torque received: integrating")
        if isinstance(self.steps, RealTimeSteps) and self.steps.answers(stamp, rx):
            self._step_ahead()

    @guarded("drops")
    def _on_command(self, msg: Float64MultiArray) -> None:
        """An effort command (interface robot): unstamped, taken as the answer to the newest
        state, as an effort controller applies the newest command at its next update."""
        assert self.robot is not None
        tau = self.robot.command(msg.data)
        if isinstance(tau, tuple):
            self.drops.drop(*tau)
            return
        problem = self.hold.problem(tau)
        if problem is not None:
            self.drops.drop(*problem)
            return
        rx = self._now()
        self.counts["commands"] += 1
        if self.hold.accept(tau, rx):
            self.get_logger().info("first effort command received: integrating")
        steps = self.steps
        if isinstance(steps, RealTimeSteps) and steps.awaiting is not None and \
                steps.answers(steps.awaiting, rx):
            self._step_ahead()

    # -- time -------------------------------------------------------------------------------
    def play(self, should_stop, spin_once, spin_for) -> None:
        """Lockstep: the plant owns time (see `lockstep`); without it, the timers drive."""
        next_diag = time.monotonic()
        while not should_stop():
            steps = self.steps if self.lockstep and self.state_label == "active" else None
            if not isinstance(steps, Lockstep):
                spin_for(0.1)
                continue
            self._publish_state(steps.t_ns)
            if steps.begin(time.monotonic(), self.hold.holding):  # after the state
                self._publish_clock(steps.t_ns)
            decision = steps.poll(time.monotonic(), self.hold.holding)
            while decision.next is Next.WAIT or decision.next is Next.RESEND:
                if decision.next is Next.RESEND:
                    self._publish_state(steps.t_ns)
                else:
                    spin_once(decision.wait_s)
                if should_stop():
                    return
                decision = steps.poll(time.monotonic(), self.hold.holding)
            if decision.next is Next.REPEAT:
                continue  # repeat the first state until a controller answers it
            if decision.next is Next.GONE or decision.next is Next.REFUSED:
                at = f"the state at {steps.t_ns * 1e-9:.3f} s"
                self.failure = (
                    f"no torque for {at} within {steps.timeout_s:g} s (lockstep_timeout): the "
                    "controller is gone" if decision.next is Next.GONE else
                    f"the torque answering {at} is refused ({decision.reason}): a lockstep "
                    "step takes no other") + "; the run ends here, unfinished"
                self.get_logger().error(self.failure)
                self._publish_diagnostics()
                self.exit_code = 1
                return
            tau = decision.tau
            if self.hold.accept(list(tau), self._now()):
                self.get_logger().info("first torque received: integrating")
            self.hold.tau = tau
            if steps.done:  # the last state is answered: the record ends where simulate's does
                c = steps.counts
                self.get_logger().info(
                    f"simulated {steps.t_ns * 1e-9:g} s: done ({c['steps']} steps, "
                    f"{c['lockstep_retries']} states sent again)")
                self._publish_diagnostics()
                return
            if not self._integrate(steps.t_ns * 1e-9, tau):
                self.exit_code = 1
                return
            steps.stepped()
            if time.monotonic() >= next_diag:
                next_diag = time.monotonic() + self.values["diagnostics_period"]
                self._publish_diagnostics()

    def _integrate(self, t: float, tau: Any) -> bool:
        """One period; False once the plant has failed (logged once, ERROR in diagnostics)."""
        if self.failure is not None:
            return False
        try:
            self.plant.step(t, self._dt, tau)
            return True
        except PlantUnstable as exc:
            self.failure = str(exc)
            self.get_logger().error(f"the plant stopped: {exc} (configure again to restart it)")
            self._publish_diagnostics()
            return False

    def _publish_clock(self, t_ns: int) -> None:
        """/clock at the plant's time (the plant owns time: the publisher exists)."""
        assert self.pub_clock is not None, "the plant owns time"
        self.pub_clock.publish(Clock(clock=ns_to_stamp(t_ns)))

    def _tick(self) -> None:
        if self.failure is not None:
            return
        steps = self.steps
        if isinstance(steps, SimTimeSteps):
            tick = steps.tick(self.hold.holding)
            self._advance(tick.periods, tick.from_ns)
            self._publish_state(steps.t_ns)
            self._publish_clock(steps.t_ns)
            return
        assert isinstance(steps, RealTimeSteps)
        now = self._now()
        # the time grid of the states is the timer's own: a state is never published
        # before its stamp, and the stamp-to-torque latency includes the timer's lateness
        scheduled = now + (self._timer.time_until_next_call() or 0) - self._dt_ns
        tick = steps.tick(now, scheduled, self.hold.holding)
        self._advance(tick.periods, tick.from_ns)
        if tick.stamp is not None:
            self._publish_state(tick.stamp)

    def _advance(self, periods: int, from_ns: int) -> None:
        tau = self.hold.current(self._now())
        ahead, self._ahead = self._ahead, None
        for i in range(periods):
            if i == 0 and ahead is not None and ahead[0] is tau:
                self.plant.restore(ahead[1])
            elif not self._integrate((from_ns + i * self._dt_ns) * 1e-9, tau):
                return

    def _step_ahead(self) -> None:
        """Integrate the coming period as soon as the torque answering the last state is in,
        so that the next tick only publishes; kept only if that torque is still the one held
        (the same zero-order hold as integrating at the tick)."""
        start = self.plant.snapshot()
        if self._integrate(self.steps.t_ns * 1e-9, self.hold.tau):
            self._ahead = (self.hold.tau, self.plant.snapshot())
            self.plant.restore(start)

    # -- output -----------------------------------------------------------------------------
    def _publish_state(self, stamp_ns: int) -> None:
        """The state as measured (plant.noise.*, plant.delay_samples) on `state` and `odom`;
        as a robot measures it (interface robot) on `joint_states`, `odom` and
        `ground_truth`."""
        if self.pub_slip is not None:
            slip = self.plant.slip()
            self._slip_peak = np.fmax(self._slip_peak, np.abs(slip))
            self.pub_slip.publish(self._slip_cdr.encode(stamp_ns, slip.tolist()))
        if self.robot is not None:
            self._publish_robot(stamp_ns)
            return
        q, qd = self.sensor.measure(stamp_ns, self.plant.q, self.plant.qd)
        self.pub_state.publish(self._state_cdr.encode(stamp_ns, q.tolist() + qd.tolist()))
        if not self._odom_due(stamp_ns):
            return
        self._publish_odometry(self.pub_odom, stamp_ns, self.system.planar_pose(q),
                               self.system.body_twist(q, qd))

    def _publish_robot(self, stamp_ns: int) -> None:
        robot = self.robot
        assert robot is not None
        q, qd = self.plant.q, self.plant.qd
        pos, vel = robot.measure(stamp_ns, q, qd)
        self.pub_state.publish(self._state_cdr.encode(
            stamp_ns, [*pos.tolist(), *vel.tolist(), *map(float, self.hold.tau)]))
        if not self._odom_due(stamp_ns):
            return
        odo = robot.odometry
        self._publish_odometry(self.pub_odom, stamp_ns, (odo.x, odo.y, odo.heading),
                               (odo.v, odo.omega))
        self._publish_odometry(self.pub_truth, stamp_ns, self.system.planar_pose(q),
                               self.system.body_twist(q, qd))

    def _odom_due(self, stamp_ns: int) -> bool:
        """Odometry at odom_rate, and again with a state sent again (a lockstep plant repeats
        its state until answered: a controller that takes its pose from odom may have missed
        the first one)."""
        if stamp_ns == self._odom_ns:
            return True
        if stamp_ns < self._next_odom_ns:
            return False
        self._odom_ns, self._next_odom_ns = stamp_ns, stamp_ns + self._odom_period_ns
        return True

    def _publish_odometry(self, pub: Any, stamp_ns: int, pose: tuple[float, float, float],
                          twist: tuple[float, float]) -> None:
        odom = self._odom
        odom.header.stamp = ns_to_stamp(stamp_ns)
        odom.pose.pose.position.x, odom.pose.pose.position.y = pose[0], pose[1]
        odom.pose.pose.orientation.z = math.sin(0.5 * pose[2])
        odom.pose.pose.orientation.w = math.cos(0.5 * pose[2])
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = twist
        pub.publish(odom)

    def _publish_diagnostics(self) -> None:
        residual = self.plant.constraint_residual()
        can_slip = self.pub_slip is not None
        level = OK if (can_slip or residual < 1e-6) and not self.drops.total else WARN
        if not np.all(np.isfinite(self.plant.q)) or self.failure is not None:
            level = ERROR
        degraded = self._health.close_window()
        steps = self.steps
        counts = {"steps": steps.t_ns // self._dt_ns, **self.counts,
                  **getattr(steps, "counts", {})}
        values: dict[str, Any] = {keys.ROLE: keys.PLANT, keys.LIFECYCLE: self.state_label,
                                  **counts, "sim_time_s": f"{steps.t_ns * 1e-9:.3f}",
                                  **self._health.summary(),
                                  "constraint_residual": f"{residual:.3g}",
                                  "torque_drops": self.drops.total,
                                  "holding": self.hold.holding}
        if self.realtime is not None:
            values[keys.REALTIME] = self.realtime.said
        values.update({f"torque_drop.{k}": v for k, v in sorted(self.drops.counts.items())})
        if can_slip:
            values.update({f"slip_peak.{n}": f"{v:.3g}" for n, v in zip(
                self.plant.slip_names, self._slip_peak)})
            self._slip_peak[:] = 0.0
        values.update(self.health_values())
        message = "holding for the first torque" if self.hold.holding else "integrating"
        if self.failure is not None:
            message = values[keys.PLANT_FAILED] = f"stopped: {self.failure}"
        silent = self._health.unanswered
        if self._silent and not silent:  # before what its first window says of its timing
            self.get_logger().info("a controller answers again")
        if silent:
            level = max(level, WARN)
            message = values[keys.LOOP_UNANSWERED] = (
                f"no controller answers: {degraded[0]}, "
                + ("holding the last torque" if self.values["command_timeout"] <= 0.0
                   else "zero torque after command_timeout"))
            if not self._silent:
                self.get_logger().warning(f"{message} (the controller is inactive, stopped or "
                                          "gone: its torque topic has "
                                          f"{publisher_count(self, self._torque_topic)})")
        elif degraded:
            level = max(level, WARN)
            message = "loop degraded: " + "; ".join(degraded)
            values[keys.LOOP_DEGRADED] = "; ".join(degraded)
            now = time.monotonic()
            if not self._degraded or now - self._degraded_said >= 10.0:
                self._degraded_said = now
                self.get_logger().warning(
                    f"{message} over the last {self.values['diagnostics_period']:g} s: the "
                    "controller's answers come late (CPU load? see the README on the CPU a "
                    f"{self.values['rate']:g} Hz loop needs)")
        if self._degraded and not (degraded or silent):
            self.get_logger().info("loop healthy again")
        self._degraded, self._silent = ([] if silent else degraded), silent
        self.pub_diag.publish(diagnostic_array(self, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
