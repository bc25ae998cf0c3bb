"""smc_node: law (14) on each state, torques on `wheel_torques` (a managed node).

Subscribes `reference` (trajectory_msgs/JointTrajectory) and `state` (sensor_msgs/JointState,
every coordinate) or, with state_source robot, the robot's own `joint_states`
(sensor_msgs/JointState), `odom` (nav_msgs/Odometry) and, with use_imu, `imu`
(sensor_msgs/Imu), assembled into states by core/robot_state.py. Publishes `wheel_torques`
(sensor_msgs/JointState named by wheel_joints, effort = tau, stamp = the state's stamp),
optionally `effort_topic` (std_msgs/Float64MultiArray in command_joints order, for a
JointGroupEffortController), `smc_state` (sensor_msgs/JointState, layout from
`sliding_layout`) and `/diagnostics`. What each input is answered with is decided by the
core's TrackingSession.
"""

from __future__ import annotations

import dataclasses

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from ..core import diagnostic_keys as keys
from ..core.config import build_controller_settings, build_system
from ..core.controller import TrackingController
from ..core.errors import ConfigError
from ..core.robot_state import RobotInterface, RobotState, StateAssembly
from ..core.session import Answer, Kind, Mode, SessionPolicy, TrackingSession
from ..wire.cdr import JointStateEncoder, decode_joint_state, decode_odometry
from ..wire.readers import DECODE_ERRORS, Drop, JointStateReader, WindowReader
from .clocks import clock_ns, sim_clock_missing, steady_clock
from .diagnostics import ERROR, OK, WARN, WaitReport, diagnostic_array, publisher_count
from .guard import DropCounter, guarded
from .main import run_node
from .qos import CONTROL_QOS, LATEST_QOS, QOS_OVERRIDES, STREAM_QOS, overridable
from .lifecycle import ManagedNode

NODE = "smc_node"


def sliding_layout(output_names: tuple[str, ...], internal_names: tuple[str, ...] = ()
                   ) -> list[str]:
    """Names of the `smc_state` JointState entries (values in `position`): e, e', s, u, eta,
    eps, saturated and the law's integral states (v/i, beta_hat/i, i_term/i)."""
    p = len(output_names)
    return ([f"e/{z}" for z in output_names] + [f"e_dot/{z}" for z in output_names]
            + [f"s/{i + 1}" for i in range(p)] + [f"u/{i + 1}" for i in range(p)]
            + ["eta", "eps", "saturated", *internal_names])


def build_controller(values: dict[str, Any]) -> TrackingController:
    system = build_system(values)
    return TrackingController(system, build_controller_settings(values, system))


MESSAGES = {Mode.TRACKING: "tracking", Mode.WAITING: "waiting for state and reference",
            Mode.STALE_STATE: "state stale: zero torque",
            Mode.STALE_REFERENCE: "reference stale: zero torque",
            Mode.INACTIVE: "inactive: no torque"}
LEVELS = {Mode.TRACKING: OK, Mode.WAITING: WARN, Mode.INACTIVE: WARN}


def _law_choices(gains: Any) -> str:
    """The law's choices (its text-valued gains) for the start-up log line."""
    return ", ".join(f"{f.name} {getattr(gains, f.name)}" for f in dataclasses.fields(gains)
                     if isinstance(getattr(gains, f.name), str))


class SmcNode(ManagedNode):
    role = keys.CONTROLLER

    def __init__(self) -> None:
        super().__init__(NODE)
        self.declare_parameters_of(NODE)
        self._now = clock_ns(self)
        self.session: TrackingSession | None = None
        self._values: dict[str, Any] = {}
        self.pub_torque: Any = None
        self.pub_sliding: Any = None
        self.pub_effort: Any = None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        WaitReport(self, self._waiting_for)

    # -- lifecycle --------------------------------------------------------------------------
    def configure(self) -> None:
        values = self.read(self.specs)
        controller = build_controller(values)
        self._values = values
        sysm = controller.system
        self.publish_configuration(values)
        self.session = TrackingSession(controller, SessionPolicy.from_values(values),
                                       self._on_mode)
        self._coords = tuple(sysm.coordinate_names)
        self._outputs = tuple(sysm.output_names)
        self.interface = RobotInterface.from_values(values, sysm)
        self._actuators = list(self.interface.wheel_joints)
        self._command_order = self.interface.command_order()
        self._states = JointStateReader(self._coords, ("position", "velocity"))
        self._assembly = StateAssembly(sysm, self.interface)
        self._windows = WindowReader(self._outputs)
        layout = sliding_layout(self._outputs, controller.internal_names)
        self._torque_cdr = JointStateEncoder(self._actuators, 0, 0, len(self._actuators))
        self._sliding_cdr = JointStateEncoder(layout, len(layout), 0, 0)
        opts = {"qos_overriding_options": QOS_OVERRIDES}
        self.pub_torque = self.keep(self.create_lifecycle_publisher(
            JointState, "wheel_torques", overridable(STREAM_QOS), **opts))
        self.pub_sliding = self.keep(self.create_lifecycle_publisher(
            JointState, "smc_state", overridable(STREAM_QOS), **opts))
        self._make_effort_publisher(values["effort_topic"])
        self.reference_drops = DropCounter(self, "reference")
        self._state_subs = [self.keep(s) for s in self._subscribe_states(self.interface)]
        self._reference_sub = self.keep(self.create_subscription(
            JointTrajectory, "reference", self._on_reference, overridable(CONTROL_QOS),
            raw=True, qos_overriding_options=QOS_OVERRIDES))
        self.keep(self.guard.timer(values["watchdog_period"], self._check_stale))
        # diagnostics on steady time: a stalled simulation clock is when they are needed most
        self.keep(self.guard.timer(values["diagnostics_period"], self._publish_diagnostics,
                                   steady_clock()))
        source = ("state" if self.interface.source == "state" else
                  f"joint_states {list(self.interface.wheel_joints)} and odom"
                  + (" and imu" if self.interface.use_imu else ""))
        self.get_logger().info(
            f"SMC for {self.kind}: states from {source}, outputs {list(self._outputs)}, "
            f"actuators {self._actuators}, "
            f"law {controller.law.name} {_law_choices(controller.settings.gains)}"
            + (f", gains in acceleration units (u times the output inertia "
               f"{controller.gain_scale:.4g})" if controller.batch.scale is not None else ""))

    def _subscribe_states(self, interface: RobotInterface) -> list[Any]:
        """`state`, or the robot's joint_states, odom (and imu); one drop counter each, the
        one of the topic that completes a state is `state_drops`."""
        opts = QOS_OVERRIDES
        qos = overridable(LATEST_QOS)
        if interface.source == "state":
            self.input_drops = {"state": DropCounter(self, "state")}
            self.state_drops = self.input_drops["state"]
            return [self.create_subscription(JointState, "state", self._on_state, qos,
                                             raw=True, qos_overriding_options=opts)]
        self.input_drops = {t: DropCounter(self, t) for t in
                            ("joint_states", "odom", *(("imu",) if interface.use_imu else ()))}
        self.state_drops = self.input_drops[
            "joint_states" if self._assembly.joint_coordinates else "odom"]
        subs = [self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                         qos, raw=True, qos_overriding_options=opts),
                self.create_subscription(Odometry, "odom", self._on_odom, qos, raw=True,
                                         qos_overriding_options=opts)]
        if interface.use_imu:
            subs.append(self.create_subscription(Imu, "imu", self._on_imu, qos,
                                                 qos_overriding_options=opts))
        return subs

    def activate(self) -> None:
        assert self.session is not None
        self.session.activate()
        self.get_logger().info("active: answering states")

    def deactivate(self) -> None:
        if self.session is not None:
            self._publish(self.session.deactivate(self._now()))
            self.get_logger().info("inactive: no torque is published")

    def release(self) -> None:
        self.pub_torque = self.pub_sliding = None  # destroyed with what configure kept
        self._make_effort_publisher("")
        self.session = None

    def _waiting_for(self) -> str | None:
        session = self.session
        if session is None or session.mode is not Mode.WAITING:
            return None
        missing = []
        if sim_clock_missing(self):
            missing.append("/clock (use_sim_time is true)")
        if session.last_state_rx is None and not session.counts["states"]:
            missing.extend(f"a {'state' if self.interface.source == 'state' else 'message'} "
                           f"on {publisher_count(self, sub.topic_name)}"
                           for sub in self._state_subs)
        if session.trajectory is None:
            missing.append("a reference on " + publisher_count(
                self, self._reference_sub.topic_name))
        return " and ".join(missing) or None

    # -- parameters -------------------------------------------------------------------------
    def apply_parameters(self, changes: dict[str, Any]) -> None:
        """New gains, policy or interface at once, the law's integral states and the estimate
        carried over (a change of what they are is refused)."""
        session = self.session
        assert session is not None, "configured"
        candidate = {**self._values, **changes}
        controller = build_controller(candidate)
        policy = SessionPolicy.from_values(candidate)
        interface = RobotInterface.from_values(candidate, controller.system)
        old = session.controller
        if controller.internal_names != old.internal_names or (
                controller.settings.gain_units != old.settings.gain_units and old.law.states):
            raise ConfigError("this changes the law's integral states (and the smc_state "
                              "layout, or their units): set it while the node is "
                              "unconfigured")
        controller.continue_from(old)
        self._values = candidate
        session.controller, session.policy = controller, policy
        self._assembly.interface = interface
        if "effort_topic" in changes:
            self._make_effort_publisher(changes["effort_topic"])
        self.publish_configuration(candidate)

    def _make_effort_publisher(self, topic: str) -> None:
        if self.pub_effort is not None:
            self.destroy_lifecycle_publisher(self.pub_effort)
            self.pub_effort = None
        if topic:
            self.pub_effort = self.create_lifecycle_publisher(Float64MultiArray, topic,
                                                              CONTROL_QOS)
            if self.state_label == "active":
                self.pub_effort.on_activate(None)

    @property
    def configured(self) -> TrackingSession:
        """The session (the inputs' callbacks exist only while the node is configured)."""
        assert self.session is not None, "configured"
        return self.session

    # -- inputs -----------------------------------------------------------------------------
    @guarded("reference_drops")
    def _on_reference(self, data: bytes) -> None:
        window = self._windows.read(data)
        if isinstance(window, Drop):
            self.reference_drops.drop(*window)
            return
        result = self.configured.on_reference(window, self._now())
        if result.drop is not None:
            self.reference_drops.drop(*result.drop)
            return
        if result.derived:
            self.get_logger().info(f"reference has no {' and '.join(result.derived)}: "
                                   "deriving them by spline interpolation")
        if result.answer is not None:
            self._publish(result.answer)

    @guarded("state_drops", lambda self: self._publish(self.session.fail_safe(self._now())))
    def _on_state(self, data: bytes) -> None:
        rx = self._now()
        state = self._states.read(data)
        if isinstance(state, Drop):
            self.state_drops.drop(*state)
            return
        stamp, values = state
        n = len(self._coords)
        session = self.configured
        self._publish(session.on_state(stamp, rx, values[:n], values[n:]))
        if stamp == 0 and session.counts["unstamped_states"] == 1:
            self.get_logger().warning(
                "a state with a zero stamp: states without one are taken as measured when they "
                "arrive (counted as unstamped_states); stamp them with the time of measurement")

    @guarded("state_drops", lambda self: self._publish(self.session.fail_safe(self._now())))
    def _on_joint_states(self, data: bytes) -> None:
        rx = self._now()
        try:
            stamp, names, pos, vel, _ = decode_joint_state(data)
        except DECODE_ERRORS as exc:
            self.input_drops["joint_states"].drop("malformed", str(exc))
            return
        self._use(self._assembly.on_joint_states(stamp, rx, names, pos, vel), rx,
                  "joint_states")

    @guarded("state_drops", lambda self: self._publish(self.session.fail_safe(self._now())))
    def _on_odom(self, data: bytes) -> None:
        rx = self._now()
        try:
            stamp, frame, child, v = decode_odometry(data)
        except DECODE_ERRORS as exc:
            self.input_drops["odom"].drop("malformed", str(exc))
            return
        self._use(self._assembly.on_odom(stamp, rx, frame, child, v[:6], v[6:]), rx, "odom")

    @guarded("state_drops")
    def _on_imu(self, msg: Imu) -> None:
        rx = self._now()
        self._use(self._assembly.on_imu(
            msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, rx,
            msg.angular_velocity.z), rx, "imu")

    def _use(self, got: RobotState | tuple[str, str] | None, rx: int, topic: str) -> None:
        """Answer an assembled state; count a drop on `topic`'s counter."""
        if got is None:
            return
        if not isinstance(got, RobotState):
            self.input_drops[topic].drop(*got)
            return
        self._publish(self.configured.on_state(got.stamp, rx, got.q, got.qd))

    def _check_stale(self) -> None:
        if self.session is not None:
            answer = self.session.check_stale(self._now())
            if answer is not None:
                self._publish(answer)

    # -- output -----------------------------------------------------------------------------
    def _publish(self, answer: Answer) -> None:
        if answer.drop is not None:
            self.state_drops.drop(*answer.drop)
        if answer.kind is Kind.NOTHING or self.pub_torque is None:
            return
        self.pub_torque.publish(self._torque_cdr.encode(answer.stamp, answer.tau))
        if self.pub_effort is not None:
            tau = answer.tau
            self.pub_effort.publish(Float64MultiArray(data=[tau[i] for i in self._command_order]))
        step, session = answer.step, self.session
        if step is not None and self.pub_sliding is not None and session is not None:
            self.pub_sliding.publish(self._sliding_cdr.encode(answer.stamp, [
                *step.e, *step.e_dot, *step.s, *step.u, step.eta,
                session.controller.epsilon(answer.t),
                float(step.saturated), *step.internal]))

    def _on_mode(self, old: Mode, new: Mode, started: bool) -> None:
        self.guard(self._publish_diagnostics)()  # a mode change is said at once
        if new in (Mode.WAITING, Mode.INACTIVE):
            return
        log = self.get_logger()
        what = new.value.replace("_", " ")
        if new is Mode.TRACKING:
            log.info("tracking")
        elif started:
            log.error(f"{what}: publishing zero torque")
        else:
            log.warning(f"{what} before tracking began: publishing nothing (the plant keeps "
                        "holding)")

    def say_configure_error(self) -> None:
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        session = self.session
        mode = session.mode if session is not None else Mode.INACTIVE
        values: dict[str, Any] = {keys.ROLE: keys.CONTROLLER, keys.LIFECYCLE: self.state_label,
                                  keys.MODE: mode.value}
        if self.realtime is not None:
            values[keys.REALTIME] = self.realtime.said
        if session is not None:
            now = self._now()
            values.update(session.counts)
            values.update({"compute_us_last": f"{session.compute_us:.1f}",
                           "state_drops": self.state_drops.total,
                           "reference_drops": self.reference_drops.total})
            counters = {**self.input_drops, "reference": self.reference_drops}
            for topic, counter in counters.items():
                if topic not in ("state", "reference"):
                    values[f"{topic}_drops"] = counter.total
                values.update({f"{topic}_drop.{k}": v
                               for k, v in sorted(counter.counts.items())})
            for name, last in (("state_age_s", session.last_state_rx),
                               ("reference_age_s", session.last_reference_rx)):
                values[name] = f"{(now - last) * 1e-9:.3f}" if last is not None else "never"
        values.update(self.health_values())
        message = MESSAGES[mode] if session is not None else \
            f"{self.state_label}: no torque" + (f" ({self.configure_error})"
                                                if self.configure_error else "")
        self.pub_diag.publish(diagnostic_array(self, LEVELS.get(mode, ERROR), message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(SmcNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
