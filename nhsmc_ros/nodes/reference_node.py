"""reference_node: publishes z_d from the core's generators on `reference`.

Each message is a trajectory_msgs/JointTrajectory window: header.stamp = the time of z_d's first
point, joint_names = the outputs z, and points every `point_spacing` s over `horizon` s with
positions z_d, velocities z_d' and accelerations z_d''. horizon 0 sends one point (a setpoint).
The generator's time 0 is the first publication.
"""

from __future__ import annotations

from typing import Any

from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory

from ..core import diagnostic_keys as keys
from ..core.config import build_reference, build_system, resolve
from ..core.errors import ConfigError
from ..wire.cdr import JointTrajectoryEncoder
from .common import (REFERENCE_QOS, WaitReport, accept, parameter_updates, reject, run_node,
                     steady_clock)
from .lifecycle import ManagedNode

NODE = "reference_node"


class ReferenceNode(ManagedNode):
    role = keys.REFERENCE

    def __init__(self) -> None:
        super().__init__(NODE)
        self.declare_parameters_of(NODE)
        self.add_on_set_parameters_callback(self.guard(
            self._on_set_parameters, lambda _params: reject("internal error: see the log")))
        self.values: dict[str, Any] = {}
        self.reference: Any = None
        self._entities: list[Any] = []
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        WaitReport(self, self._waiting_for)

    def configure(self) -> None:
        self.values = {**resolve({}, self.kind), **self.read(self.specs)}
        self.system = build_system(self.values)
        self.reference = build_reference(self.values, self.system)
        self.publish_configuration({k: v for k, v in self.values.items() if k in self.specs})
        self.pub = self.create_lifecycle_publisher(JointTrajectory, "reference",
                                                   REFERENCE_QOS)
        self._t0_ns: int | None = None
        self._encoder: JointTrajectoryEncoder | None = None
        self._samples: dict[tuple[int, int], tuple[list[float], list[float], list[float]]] = {}
        # under use_sim_time a stalled clock (a lockstep plant waiting for its first torque)
        # must not keep late subscribers without a window: repeat it on the wall clock
        self._last_tick_ns: int | None = None
        self.get_logger().info(f"reference {self.values['reference.type']} for outputs "
                               f"{list(self.system.output_names)} at {self.values['rate']:g} Hz")

    def activate(self) -> None:
        self._entities = [self.guard.timer(1.0 / self.values["rate"], self._tick),
                          self.guard.timer(0.05, self._keepalive, clock=steady_clock())]
        self.get_logger().info("active: z_d starts once its subscribers are matched")

    def deactivate(self) -> None:
        self._stop()
        self.get_logger().info("inactive: no reference is published")

    def _stop(self) -> None:
        for timer in self._entities:
            self.destroy_timer(timer)
        self._entities = []

    def release(self) -> None:
        self._stop()
        if getattr(self, "pub", None) is not None:
            self.destroy_lifecycle_publisher(self.pub)
            self.pub = None
        self.reference = None

    def _waiting_for(self) -> str | None:
        """What keeps z_d's time 0 from starting (None: nothing)."""
        if self.state_label != "active" or self._t0_ns is not None:
            return None
        if self._sim_time and not self.count_publishers("/clock"):  # time 0 on the sim clock
            return "a /clock publisher (use_sim_time is true): z_d starts with simulation time"
        wanted = self.values["wait_for_subscribers"]
        have = self.pub.get_subscription_count()
        return f"{wanted} subscribers of {self.pub.topic_name} ({have} matched)" \
            if have < wanted else None

    def _on_set_parameters(self, params: list[Parameter]):
        try:
            changes = parameter_updates(params, self.specs)
            if self.reference is None:
                return accept()  # applied at configure
            if "rate" in changes:
                raise ConfigError("rate is read at configure")
            candidate = {**self.values, **changes}
            reference = build_reference(candidate, self.system)
        except ConfigError as exc:
            return reject(str(exc))
        self.values, self.reference = candidate, reference
        self._samples.clear()
        return accept()

    def _keepalive(self) -> None:
        if self._t0_ns is None or self.get_clock().now().nanoseconds == self._last_tick_ns:
            self._tick()

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        self._last_tick_ns = now
        if self._t0_ns is None:
            if self._waiting_for() is not None:
                return
            self._t0_ns = now
            self.get_logger().info("publishing from t = 0")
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
