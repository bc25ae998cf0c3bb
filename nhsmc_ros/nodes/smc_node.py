"""smc_node: law (14) on each `state` message, torques on `wheel_torques`.

Subscribes `state` (sensor_msgs/JointState) and `reference` (trajectory_msgs/JointTrajectory);
publishes `wheel_torques` (sensor_msgs/JointState, effort = tau, stamp = the state's stamp),
optionally `effort_topic` (std_msgs/Float64MultiArray, for JointGroupEffortController),
`smc_state` (sensor_msgs/JointState, layout from `sliding_layout`) and `/diagnostics`.
"""

from __future__ import annotations

import struct
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from ..core.config import (CONTROLLER_PARAMS, SYSTEM_TYPE, build_controller_gains,
                           build_system, resolve, system_param_specs)
from ..core.controller import NonFiniteInput, SlidingModeController
from ..core.references import PointsTrajectory
from ..mcap_io.cdr import (CdrError, JointStateEncoder, JointTrajectoryEncoder,
                            decode_joint_state, decode_joint_trajectory)
from ..core.node_params import SMC_NODE_PARAMS as NODE_PARAMS
from .common import (CONTROL_QOS, ERROR, LATEST_QOS, OK, QOS_OVERRIDES, STREAM_QOS, WARN,
                     DropCounter, WaitReport, accept, all_finite, clock_ns, declare_specs,
                     diagnostic_array, guarded, match_names, overridable, parameter_updates,
                     publisher_count, reject, run_node, sim_clock_missing)


def sliding_layout(output_names: tuple[str, ...]) -> list[str]:
    """Names of the `smc_state` JointState entries (values in `position`)."""
    p = len(output_names)
    return ([f"e/{z}" for z in output_names] + [f"e_dot/{z}" for z in output_names]
            + [f"s/{i + 1}" for i in range(p)] + [f"u/{i + 1}" for i in range(p)]
            + ["eta", "eps", "saturated"])


class SmcNode(Node):
    def __init__(self) -> None:
        super().__init__("smc_node")
        kind_param = self.declare_parameter(SYSTEM_TYPE.name, SYSTEM_TYPE.default)
        kind = str(kind_param.value)
        resolve({}, kind)
        self._specs = {s.name: s for s in (*system_param_specs(kind), *CONTROLLER_PARAMS,
                                           *NODE_PARAMS)}
        self._values = declare_specs(self, self._specs.values())
        self._values["system.type"] = kind
        self.controller = self._build(self._values)
        sysm = self.controller.system
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._coord_names = tuple(sysm.coordinate_names)
        self._output_names = tuple(sysm.output_names)
        self._actuators = list(sysm.actuator_names)
        self._layout = sliding_layout(self._output_names)
        self._torque_cdr = JointStateEncoder(self._actuators, 0, 0, len(self._actuators))
        n = len(self._coord_names)
        self._state_cdr = JointStateEncoder(self._coord_names, n, n, 0)
        self._sliding_cdr = JointStateEncoder(self._layout, len(self._layout), 0, 0)
        self._now = clock_ns(self)
        self._index_cache: dict[tuple[str, ...], list[int] | None] = {}
        self._ref_index_cache: dict[tuple[str, ...], list[int] | None] = {}

        opts = {"qos_overriding_options": QOS_OVERRIDES}
        self.pub_torque = self.create_publisher(JointState, "wheel_torques",
                                                overridable(STREAM_QOS), **opts)
        self.pub_sliding = self.create_publisher(JointState, "smc_state",
                                                 overridable(STREAM_QOS), **opts)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_effort = None
        self._make_effort_publisher(self._values["effort_topic"])
        self._state_sub = self.create_subscription(
            JointState, "state", self._on_state, overridable(LATEST_QOS), raw=True, **opts)
        self._reference_sub = self.create_subscription(
            JointTrajectory, "reference", self._on_reference, overridable(CONTROL_QOS),
            raw=True, **opts)
        self._ref_cdr: JointTrajectoryEncoder | None = None
        self._valid_sizes: np.ndarray | None = None
        self.state_drops = DropCounter(self, "state")
        self.reference_drops = DropCounter(self, "reference")

        self._trajectory: PointsTrajectory | None = None
        self._pending: tuple[int, int, list[float], list[float]] | None = None
        self._origin_ns: int | None = None
        self._last_state_rx: int | None = None
        self._last_state_stamp: int | None = None
        self._last_state_values: tuple[list[float], list[float]] = ([], [])
        self._answer: tuple[int, bytes] = (-1, b"")
        self._last_ref_rx: int | None = None
        self._said_derived: set[tuple[bool, bool]] = set()
        self.mode = "waiting"
        self._started = False  # tracking has begun: the first torque of law (14) went out
        self.counts = {"states": 0, "references": 0, "torques": 0, "zero_torques": 0,
                       "saturated": 0, "repeated_answers": 0}
        self._compute_us = 0.0
        self._watchdog = self.create_timer(self._values["watchdog_period"], self._check_stale)
        self._diag_timer = self.create_timer(self._values["diagnostics_period"],
                                             self._publish_diagnostics)
        WaitReport(self, self._waiting_for)
        self.get_logger().info(
            f"SMC for {kind}: outputs {list(self._output_names)}, actuators {self._actuators}, "
            f"switching {self.controller.gains.switching}, eta {self.controller.gains.eta_mode}")

    def _waiting_for(self) -> str | None:
        if self.mode != "waiting":
            return None
        missing = []
        if sim_clock_missing(self):
            missing.append("/clock (use_sim_time is true)")
        if self._last_state_rx is None and not self.counts["states"]:
            missing.append("a state on " + publisher_count(self, self._state_sub.topic_name))
        if self._trajectory is None:
            missing.append("a reference on " + publisher_count(self,
                                                             self._reference_sub.topic_name))
        return " and ".join(missing) or None

    # -- parameters -------------------------------------------------------------------------
    def _build(self, values: dict[str, Any]) -> SlidingModeController:
        system = build_system(values)
        return SlidingModeController(system, build_controller_gains(values, system))

    def _on_set_parameters(self, params: list[Parameter]):
        try:
            if any(p.name == "system.type" for p in params):
                raise ValueError("system.type is fixed at start-up")
            changes = parameter_updates(params, self._specs)
            candidate = {**self._values, **changes}
            controller = self._build(candidate)
        except ValueError as exc:
            self.get_logger().warning(f"rejected parameter update: {exc}")
            return reject(str(exc))
        self._values = candidate
        self.controller = controller
        if "effort_topic" in changes:
            self._make_effort_publisher(changes["effort_topic"])
        if changes:
            self.get_logger().info(f"parameters updated: {sorted(changes)}")
        return accept()

    def _make_effort_publisher(self, topic: str) -> None:
        if self.pub_effort is not None:
            self.destroy_publisher(self.pub_effort)
            self.pub_effort = None
        if topic:
            self.pub_effort = self.create_publisher(Float64MultiArray, topic, CONTROL_QOS)

    # -- inputs -----------------------------------------------------------------------------
    @guarded("reference_drops")
    def _on_reference(self, data: bytes) -> None:
        """Raw CDR: a window of the last layout seen (the reference node's) is unpacked in one
        step, anything else is decoded and checked field by field."""
        drops = self.reference_drops
        tr = self._ref_cdr.decode(data) if self._ref_cdr is not None else None
        if tr is None:
            try:
                tr = decode_joint_trajectory(data)
            except (CdrError, UnicodeDecodeError, struct.error) as exc:
                drops.drop("malformed", str(exc))
                return
            self._ref_cdr = JointTrajectoryEncoder.layout_of(tr)
        names = tr.joint_names
        if names and not len(tr.sizes):
            drops.drop("empty")
            return
        idx = match_names(names, self._output_names, self._ref_index_cache, drops)
        if idx is None:
            return
        n, sizes = len(names), tr.sizes
        if sizes is not self._valid_sizes:  # a known layout's windows share one sizes array
            if ((sizes[:, 0] != n).any() or ((sizes[:, 1] != 0) & (sizes[:, 1] != n)).any()
                    or ((sizes[:, 2] != 0) & (sizes[:, 2] != n)).any()):
                drops.drop("wrong_size")
                return
            self._valid_sizes = sizes
        pos, vel = tr.positions, tr.velocities
        acc = tr.accelerations if vel is not None else None
        if idx != list(range(n)):
            pos, vel, acc = (None if a is None else a[:, idx] for a in (pos, vel, acc))
        if not all(a is None or np.isfinite(a).all() for a in (pos, vel, acc)):
            drops.drop("non_finite")
            return
        rx = self._now()
        base = tr.stamp_ns if tr.stamp_ns or self._values["reference_wait"] else rx
        if self._origin_ns is None:
            self._origin_ns = base
        try:
            trajectory = PointsTrajectory((base - self._origin_ns + tr.time_from_start_ns) * 1e-9,
                                          pos, vel, acc)
        except ValueError as exc:
            drops.drop("invalid", str(exc))
            return
        if len(sizes) > 1 and trajectory.derived not in self._said_derived and any(
                trajectory.derived):
            self._said_derived.add(trajectory.derived)
            missing = [k for k, d in zip(("velocities", "accelerations"), trajectory.derived) if d]
            self.get_logger().info(f"reference has no {' and '.join(missing)}: deriving them by "
                                   "spline interpolation")
        self._trajectory = trajectory
        self._last_ref_rx = rx
        self.counts["references"] += 1
        pending = self._pending
        if pending is not None and (pending[0] - self._origin_ns) * 1e-9 <= trajectory.t[-1]:
            self._pending = None
            self._control(*pending)

    @guarded("state_drops", lambda self: self._publish_zero(self._now(), answer=False))
    def _on_state(self, data: bytes) -> None:
        """Raw CDR: the plant's own layout is unpacked in one step, anything else is decoded
        and checked field by field."""
        drops = self.state_drops
        rx = self._now()
        n = len(self._coord_names)
        fast = self._state_cdr.decode(data)
        if fast is not None:
            stamp, values = fast
            q, qd = list(values[:n]), list(values[n:])
        else:
            try:
                stamp, names, position, velocity, _ = decode_joint_state(data)
            except (CdrError, UnicodeDecodeError, struct.error) as exc:
                drops.drop("malformed", str(exc))
                return
            idx = match_names(names, self._coord_names, self._index_cache, drops)
            if idx is None:
                return
            if len(position) != len(names) or len(velocity) != len(names):
                drops.drop("wrong_size", f"{len(position)} positions, {len(velocity)} "
                           f"velocities for {len(names)} names")
                return
            q = [float(position[i]) for i in idx]
            qd = [float(velocity[i]) for i in idx]
        if not (all_finite(q) and all_finite(qd)):
            drops.drop("non_finite")
            return
        ahead = self._values["max_future_stamp"]
        if rx > 0 and ahead > 0.0 and stamp - rx > ahead * 1e9:
            drops.drop("future", f"stamp {(stamp - rx) * 1e-9:.3f} s ahead of the clock")
            return
        if self._last_state_stamp is not None and stamp <= self._last_state_stamp:
            if (q, qd) == self._last_state_values:  # sent again: answer again unless pending
                if self._answer[0] == stamp:
                    self.pub_torque.publish(self._answer[1])
                    self.counts["repeated_answers"] += 1
                return
            drops.drop("out_of_order" if stamp < self._last_state_stamp else "duplicate")
            return
        max_age = self._values["max_state_age"]
        if max_age > 0.0 and rx - stamp > max_age * 1e9:
            drops.drop("stale", f"{(rx - stamp) * 1e-9:.3f} s old")
            return
        self._last_state_rx = rx
        self.counts["states"] += 1
        if self._control(stamp, rx, q, qd):
            self._last_state_stamp = stamp
            self._last_state_values = (q, qd)

    # -- output -----------------------------------------------------------------------------
    def _control(self, stamp: int, rx: int, q: list[float], qd: list[float]) -> bool:
        """Answer one state, or keep it pending (reference_wait) until a reference covers it;
        False if it was not answered (no reference yet), so that a repeat of it is answered."""
        if self._trajectory is None:
            self.mode = "waiting"
            if self._values["reference_wait"]:  # answered by the first reference
                self._pending = (stamp, rx, q, qd)
                return True
            return False
        t0 = time.perf_counter()
        t = (stamp - self._origin_ns) * 1e-9  # type: ignore[operator]
        trajectory = self._trajectory
        past_end = len(trajectory.t) > 1 and t > trajectory.t[-1]  # a setpoint never ends
        if past_end:
            ref_timeout = self._values["reference_timeout"]
            if ref_timeout > 0.0 and t > trajectory.t[-1] + ref_timeout:
                self._enter("stale_reference")  # a streamed trajectory ran out
                self._publish_zero(stamp)
                return True
            if self._values["reference_wait"]:
                self._pending = (stamp, rx, q, qd)
                return True
        ref = trajectory(t)
        try:
            step = self.controller.step(t, q, qd, ref.zd, ref.zd_dot, ref.zd_ddot)
        except NonFiniteInput as exc:
            self.state_drops.drop("non_finite_result", str(exc))
            self._publish_zero(stamp)
            return True
        self._compute_us = (time.perf_counter() - t0) * 1e6
        self._enter("tracking")
        self._started = True
        self._publish_torque(stamp, [float(v) for v in step.tau])
        if step.saturated:
            self.counts["saturated"] += 1
        self.pub_sliding.publish(self._sliding_cdr.encode(stamp, [
            *step.e, *step.e_dot, *step.s, *step.u, step.eta, self.controller.epsilon(t),
            float(step.saturated)]))
        return True

    def _enter(self, mode: str) -> None:
        if mode != self.mode:
            log = self.get_logger()
            if mode == "tracking":
                log.info("tracking")
            elif self._started:
                log.error(f"{mode.replace('_', ' ')}: publishing zero torque")
            else:
                log.warning(f"{mode.replace('_', ' ')} before tracking began: publishing "
                            "nothing (the plant keeps holding)")
            self.mode = mode

    def _publish_torque(self, stamp: int, tau: list[float], answer: bool = True) -> None:
        """`answer`: tau answers the state stamped `stamp` (kept to answer it again)."""
        data = self._torque_cdr.encode(stamp, tau)
        self.pub_torque.publish(data)
        if answer:
            self._answer = (stamp, data)
        self.counts["torques"] += 1
        if self.pub_effort is not None:
            self.pub_effort.publish(Float64MultiArray(data=tau))

    def _publish_zero(self, stamp: int, answer: bool = True) -> None:
        """Zero torque once tracking has begun; before, nothing (a torque would release a
        holding plant with nothing to track)."""
        if not self._started:
            return
        self.counts["zero_torques"] += 1
        self._publish_torque(stamp, [0.0] * len(self._actuators), answer)

    def _check_stale(self) -> None:
        timeout = self._values["state_timeout"]
        if timeout <= 0.0 or self._last_state_rx is None or not self._started:
            return
        now = self._now()
        if now - self._last_state_rx > timeout * 1e9:
            self._enter("stale_state")
            self._publish_zero(now, answer=False)

    def _publish_diagnostics(self) -> None:
        now = self._now()
        level = {"tracking": OK, "waiting": WARN}.get(self.mode, ERROR)
        values: dict[str, Any] = {"mode": self.mode, **self.counts,
                                  "compute_us_last": f"{self._compute_us:.1f}",
                                  "state_drops": self.state_drops.total,
                                  "reference_drops": self.reference_drops.total}
        for prefix, counter in (("state_drop.", self.state_drops),
                                ("reference_drop.", self.reference_drops)):
            values.update({prefix + k: v for k, v in sorted(counter.counts.items())})
        for name, last in (("state_age_s", self._last_state_rx),
                           ("reference_age_s", self._last_ref_rx)):
            values[name] = f"{(now - last) * 1e-9:.3f}" if last is not None else "never"
        message = {"tracking": "tracking", "waiting": "waiting for state and reference",
                   "stale_state": "state stale: zero torque",
                   "stale_reference": "reference stale: zero torque"}.get(self.mode, self.mode)
        self.pub_diag.publish(diagnostic_array(self, level, message, values))


def main(argv: list[str] | None = None) -> int:
    return run_node(SmcNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
