"""reference_node: publishes z_d from the core's generators on `reference`.

Each message is a trajectory_msgs/JointTrajectory window: header.stamp = the time of z_d's first
point, joint_names = the outputs z, and points every `point_spacing` s over `horizon` s with
positions z_d, velocities z_d' and accelerations z_d''. horizon 0 sends one point (a setpoint).
The generator's time 0 is the first publication.

`reference.type: navigation` takes z_d from navigation inputs (core/navigation.py): a
nav_msgs/Path on `plan` and velocity commands on `cmd_vel` (TwistStamped, or Twist with
`cmd_vel_stamped: false`); it starts at the robot's pose from its first `state` (with
`state_source: robot`, from the robot's `joint_states` and `odom`, as smc_node reads them).
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..core import diagnostic_keys as keys
from ..core.config import build_reference, build_system
from ..core.param_table import resolve
from ..core.errors import ConfigError
from ..core.navigation import InputError, NavigationReference
from ..core.robot_state import RobotInterface, RobotState, StateAssembly
from ..wire.cdr import JointTrajectoryEncoder, decode_joint_state, decode_odometry
from ..wire.readers import DECODE_ERRORS, Drop, JointStateReader
from .clocks import steady_clock
from .diagnostics import ERROR, OK, WARN, WaitReport, diagnostic_array
from .guard import DropCounter, guarded
from .main import run_node
from .qos import CONTROL_QOS, LATEST_QOS, QOS_OVERRIDES, REFERENCE_QOS, overridable
from .lifecycle import ManagedNode

NODE = "reference_node"


class ReferenceNode(ManagedNode):
    role = keys.REFERENCE
    type_hints = {"cmd_vel": "cmd_vel_stamped"}

    def __init__(self) -> None:
        super().__init__(NODE)
        self.declare_parameters_of(NODE)
        self.values: dict[str, Any] = {}
        self.reference: Any = None
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.plan_drops = DropCounter(self, "plan")
        self.cmd_vel_drops = DropCounter(self, "cmd_vel")
        self.pose_drops = DropCounter(self, "start pose")
        """Navigation's start pose: a state, joint_states or odom that does not decode."""
        WaitReport(self, self._waiting_for)

    def configure(self) -> None:
        self.values = {**resolve({}, self.kind), **self.read(self.specs)}
        self.system = build_system(self.values)
        self.reference = build_reference(self.values, self.system,
                                         self.values["cmd_vel_timeout"])
        self.publish_configuration({k: v for k, v in self.values.items() if k in self.specs})
        self.pub = self.keep(self.create_lifecycle_publisher(
            JointTrajectory, "reference", overridable(REFERENCE_QOS),
            qos_overriding_options=QOS_OVERRIDES))
        self._t0_ns: int | None = None
        self._encoder: JointTrajectoryEncoder | None = None
        self._samples: dict[tuple[int, int], tuple[list[float], list[float], list[float]]] = {}
        # under use_sim_time a stalled clock (a lockstep plant waiting for its first torque)
        # must not keep late subscribers without a window: repeat it on the wall clock
        self._last_tick_ns: int | None = None
        self._start_q: list[float] | None = None
        self._pending: list[tuple[str, Any]] = []
        if isinstance(self.reference, NavigationReference):
            self._subscribe_navigation()
        self.get_logger().info(f"reference {self.values['reference.type']} for outputs "
                               f"{list(self.system.output_names)} at {self.values['rate']:g} Hz")

    def _subscribe_navigation(self) -> None:
        twist = TwistStamped if self.values["cmd_vel_stamped"] else Twist
        self._states = JointStateReader(self.system.coordinate_names, ("position",))
        interface = RobotInterface.from_values(self.values, self.system)
        state_subs: list[Any]
        if interface.source == "robot":  # the start pose from the robot's own topics
            self._assembly = StateAssembly(self.system, interface)
            state_subs = [self.create_subscription(
                JointState, "joint_states", self._on_joint_states, overridable(LATEST_QOS),
                raw=True, qos_overriding_options=QOS_OVERRIDES), self.create_subscription(
                Odometry, "odom", self._on_odom, overridable(LATEST_QOS), raw=True,
                qos_overriding_options=QOS_OVERRIDES)]
        else:
            state_subs = [self.create_subscription(
                JointState, "state", self._on_state, overridable(LATEST_QOS), raw=True,
                qos_overriding_options=QOS_OVERRIDES)]
        self._state_sub = state_subs[0]
        for sub in (*state_subs,
                    self.create_subscription(Path, "plan", self._on_plan,
                                             overridable(CONTROL_QOS),
                                             qos_overriding_options=QOS_OVERRIDES),
                    self.create_subscription(twist, "cmd_vel", self._on_cmd_vel,
                                             overridable(CONTROL_QOS),
                                             qos_overriding_options=QOS_OVERRIDES)):
            self.keep(sub)

    def activate(self) -> None:
        for timer in (self.guard.timer(1.0 / self.values["rate"], self._tick),
                      self.guard.timer(0.05, self._keepalive, clock=steady_clock()),
                      self.guard.timer(self.values["diagnostics_period"],
                                       self._publish_diagnostics, steady_clock())):
            self.keep(timer, "deactivate")
        self.get_logger().info("active: z_d starts once its subscribers are matched")

    def deactivate(self) -> None:
        self.get_logger().info("inactive: no reference is published")

    def release(self) -> None:
        self.pub = None  # destroyed with what configure kept
        self.reference = None

    def _waiting_for(self) -> str | None:
        """What keeps z_d's time 0 from starting (None: nothing)."""
        if self.state_label != "active" or self._t0_ns is not None:
            return None
        if self._sim_time and not self.count_publishers("/clock"):  # time 0 on the sim clock
            return "a /clock publisher (use_sim_time is true): z_d starts with simulation time"
        if isinstance(self.reference, NavigationReference) and self._start_q is None:
            where = ("joint_states and odom" if self.values["state_source"] == "robot"
                     else self._state_sub.topic_name)
            return f"a state on {where} (navigation starts at the robot's pose)"
        wanted = self.values["wait_for_subscribers"]
        have = self.pub.get_subscription_count()
        return f"{wanted} subscribers of {self.pub.topic_name} ({have} matched)" \
            if have < wanted else None

    def apply_parameters(self, changes: dict[str, Any]) -> None:
        """The reference's own parameters, at once (not rate, reference.type, navigation)."""
        if "rate" in changes or "reference.type" in changes:
            raise ConfigError("rate and reference.type are read at configure")
        if isinstance(self.reference, NavigationReference):
            raise ConfigError("a navigation reference's parameters are read at configure")
        candidate = {**self.values, **changes}
        self.reference = build_reference(candidate, self.system)
        self.values = candidate
        self._samples.clear()

    # -- navigation inputs ------------------------------------------------------------------
    @guarded("pose_drops")
    def _on_state(self, data: bytes) -> None:
        state = self._states.read(data)
        if isinstance(state, Drop):
            self.pose_drops.drop(state.reason, state.detail)
        else:
            self._start_q = state[1]

    @guarded("pose_drops")
    def _on_joint_states(self, data: bytes) -> None:
        if self._start_q is not None:
            return
        try:
            stamp, names, pos, vel, _ = decode_joint_state(data)
        except DECODE_ERRORS as exc:
            self.pose_drops.drop("malformed", f"joint_states: {exc}")
            return
        got = self._assembly.on_joint_states(stamp, self.get_clock().now().nanoseconds, names,
                                             pos, vel)
        if isinstance(got, RobotState):
            self._start_q = got.q

    @guarded("pose_drops")
    def _on_odom(self, data: bytes) -> None:
        if self._start_q is not None:
            return
        try:
            stamp, frame, child, v = decode_odometry(data)
        except DECODE_ERRORS as exc:
            self.pose_drops.drop("malformed", f"odom: {exc}")
            return
        got = self._assembly.on_odom(stamp, self.get_clock().now().nanoseconds, frame, child,
                                     v[:6], v[6:])
        if isinstance(got, RobotState):
            self._start_q = got.q

    def _now_s(self) -> float:
        """Reference time: s since z_d started (it has)."""
        assert self._t0_ns is not None, "z_d started"
        return (self.get_clock().now().nanoseconds - self._t0_ns) * 1e-9

    @guarded("plan_drops")
    def _on_plan(self, msg: Path) -> None:
        frame = msg.header.frame_id
        if frame not in ("", self.values["frame_id"]):
            self.plan_drops.drop("frame", f"frame {frame!r}, not {self.values['frame_id']!r} "
                                 "(no transform here: send the path in the odom frame)")
            return
        self._input("plan", msg)

    @guarded("cmd_vel_drops")
    def _on_cmd_vel(self, msg: Any) -> None:
        self._input("cmd_vel", msg)

    def _input(self, topic: str, msg: Any) -> None:
        drops = self.plan_drops if topic == "plan" else self.cmd_vel_drops
        if self.state_label != "active":
            drops.drop("inactive")
            return
        if self._t0_ns is None:  # applied when z_d starts, at the robot's pose
            self._pending = [p for p in self._pending if p[0] != topic] + [(topic, msg)]
            return
        try:
            self._apply(topic, msg, self._now_s())
        except InputError as exc:
            drops.drop("invalid", str(exc))
            return
        self._samples.clear()
        self._tick()  # the new z_d at once: the controller switches while the two still agree

    def _apply(self, topic: str, msg: Any, t: float) -> None:
        nav: NavigationReference = self.reference
        if topic == "cmd_vel":
            twist = msg.twist if isinstance(msg, TwistStamped) else msg
            nav.on_twist(t, twist.linear.x, twist.angular.z)
            return
        points = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        stamps = [p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec
                  for p in msg.poses]
        times = None
        if any(stamps):
            if not all(stamps):
                raise InputError("some poses have stamps and some not (all zero: untimed)")
            times = [(s - self._t0_ns) * 1e-9 for s in stamps]
        segment = nav.on_path(t, points, times)
        self.get_logger().info(f"path of {len(points)} poses ({'timed' if times else 'untimed'}"
                               f", {segment.length:.2f} m): at its end by t = "
                               f"{segment.end_time:.1f} s")

    def say_configure_error(self) -> None:
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        started = getattr(self, "_t0_ns", None) is not None and self.state_label == "active"
        values: dict[str, Any] = {keys.ROLE: keys.REFERENCE, keys.LIFECYCLE: self.state_label,
                                  keys.MODE: keys.PUBLISHING if started else keys.WAITING,
                                  "reference_type": self.values.get("reference.type", "")}
        nav = self.reference if isinstance(self.reference, NavigationReference) else None
        if nav is not None:
            values.update(nav.inputs)
            for prefix, counter in (("plan_drop.", self.plan_drops),
                                    ("cmd_vel_drop.", self.cmd_vel_drops),
                                    ("start_pose_drop.", self.pose_drops)):
                values.update({prefix + k: v for k, v in sorted(counter.counts.items())})
        values.update(self.health_values())
        waiting = self._waiting_for()
        level = ERROR if self.configure_error else WARN if (
            self.plan_drops.total or self.cmd_vel_drops.total or self.pose_drops.total) else OK
        message = (f"{self.state_label}" + (f": {self.configure_error}" if self.configure_error
                                            else "") + (f": waiting for {waiting}" if waiting
                                                        else ""))
        self.pub_diag.publish(diagnostic_array(self, level, message, values))

    # -- publishing -------------------------------------------------------------------------
    def _keepalive(self) -> None:
        if self._t0_ns is None or self.get_clock().now().nanoseconds == self._last_tick_ns:
            self._tick()

    def _start(self, now: int) -> None:
        self._t0_ns = now
        if isinstance(self.reference, NavigationReference):
            assert self._start_q is not None  # _waiting_for waits for it
            self.reference.start(0.0, self._start_q)
            self.discard(self._state_sub)
            for topic, msg in self._pending:
                try:
                    self._apply(topic, msg, 0.0)
                except InputError as exc:
                    (self.plan_drops if topic == "plan" else self.cmd_vel_drops).drop(
                        "invalid", str(exc))
            self._pending = []
        self.get_logger().info("publishing from t = 0")
        self.guard(self._publish_diagnostics)()  # said at once: readiness waits for it

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        self._last_tick_ns = now
        if self._t0_ns is None:
            if self._waiting_for() is not None:
                return
            self._start(now)
        assert self._t0_ns is not None
        spacing_ns = int(round(self.values["point_spacing"] * 1e9))
        elapsed = now - self._t0_ns
        duration = self.values["duration"]
        if duration > 0.0 and elapsed > duration * 1e9:
            return
        first = (elapsed // spacing_ns) * spacing_ns  # windows on one grid: bit-identical z_d
        count = int(self.values["horizon"] * 1e9) // spacing_ns + 1
        times = [k * spacing_ns for k in range(count)]
        cache = self._samples
        samples = []
        for t in times:
            key = (spacing_ns, first + t)
            if key not in cache:
                z = self.reference((first + t) * 1e-9)
                cache[key] = (z.zd.tolist(), z.zd_dot.tolist(), z.zd_ddot.tolist())
            samples.append(cache[key])
        for key in [k for k in cache if k[1] < first or k[0] != spacing_ns]:
            del cache[key]  # consecutive windows share all but their newest points
        if self._encoder is None or self._encoder.n_points != count:
            self._encoder = JointTrajectoryEncoder(self.system.output_names, count)
        self.pub.publish(self._encoder.encode(self._t0_ns + first, times, *zip(*samples)))


def main(argv: list[str] | None = None) -> int:
    return run_node(ReferenceNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
