"""The generalised state q, q' from a robot's own topics, without ROS: `joint_states` (the
wheel joints, picked by name, as joint_state_broadcaster publishes them) plus `odom`
(nav_msgs/Odometry, `odom` -> `base_link`, REP-105) and, if configured, `imu` (its yaw rate).

Which message completes a state: a joint_states message for a system whose coordinates include
its wheel angles (diffdrive); an odom message for one whose do not (wmr). The pose of the
newest odom is carried to the joint-state stamp with the odom's twist (the IMU's yaw rate in
its place when configured), if the two stamps are within `odom_max_lag`; its yaw is unwrapped
to a continuous heading. q' = S(q) nu, nu from the wheel rates or from the body twist
(`NonholonomicSystem.from_robot`). Each refused input is a drop (reason, detail) for the
node's counters; a source that stops leaves the states to the session's stale-input policy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from .errors import ConfigError
from .systems import NonholonomicSystem

SOURCES = ("state", "robot")

Drop = tuple[str, str]
"""(reason, detail) of a refused input."""


class RobotState(NamedTuple):
    stamp: int
    q: list[float]
    qd: list[float]


def wheel_joints(values: Mapping[str, Any], system: NonholonomicSystem) -> tuple[str, ...]:
    """The joint names of the actuators (parameter wheel_joints; empty: the system's
    actuator names), checked: the names wheel_torques carries, for every node."""
    actuators = tuple(system.actuator_names)
    wheels = tuple(values["wheel_joints"]) or actuators
    if len(wheels) != len(actuators):
        raise ConfigError(f"wheel_joints: {len(wheels)} names for the {len(actuators)} "
                          f"actuators {list(actuators)} of system {system.name!r}")
    if len(set(wheels)) != len(wheels) or not all(wheels):
        raise ConfigError(f"wheel_joints: {list(wheels)} must be distinct, non-empty joint "
                          "names")
    return wheels


def command_joints(values: Mapping[str, Any], wheels: tuple[str, ...]) -> tuple[str, ...]:
    """The effort commands' joint order (parameter command_joints; empty: `wheels`),
    checked: each wheel joint once."""
    commands = tuple(values.get("command_joints", ())) or wheels
    if sorted(commands) != sorted(wheels):
        raise ConfigError(f"command_joints: {list(commands)} must order the wheel joints "
                          f"{list(wheels)}, each once (the effort controller's `joints`)")
    return commands


@dataclass(frozen=True)
class RobotInterface:
    """How a node meets the robot (state_source, wheel_joints, command_joints, odom_frame,
    base_frame, odom_max_lag, use_imu; the reference node has no command_joints or use_imu)."""

    source: str
    wheel_joints: tuple[str, ...]
    """The robot's joint of each actuator, in the system's actuator order."""
    command_joints: tuple[str, ...]
    """The effort controller's `joints`: the order of effort_topic's values."""
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    odom_max_lag: float = 0.1
    use_imu: bool = False

    @classmethod
    def from_values(cls, values: Mapping[str, Any], system: NonholonomicSystem
                    ) -> RobotInterface:
        wheels = wheel_joints(values, system)
        commands = command_joints(values, wheels)
        source = values["state_source"]
        if source == "robot" and system.twist_map() is None:
            raise ConfigError(f"state_source 'robot': system {system.name!r} is not a planar "
                              "robot with odometry")
        return cls(source, wheels, commands, values["odom_frame"], values["base_frame"],
                   float(values["odom_max_lag"]), bool(values.get("use_imu", False)))

    def command_order(self) -> list[int]:
        """Index into tau (actuator order) of each command joint."""
        return [self.wheel_joints.index(j) for j in self.command_joints]


class Odom(NamedTuple):
    stamp: int
    x: float
    y: float
    yaw: float
    """Unwrapped."""
    v: float
    omega: float


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """The rotation's yaw about z (REP-103), in (-pi, pi]."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def unwrap(angle: float, previous: float | None) -> float:
    """`angle` shifted by whole turns to within pi of `previous`."""
    if previous is None:
        return angle
    return previous + math.remainder(angle - previous, 2.0 * math.pi)


class StateAssembly:
    """Builds RobotStates from odom, imu and joint_states messages (already decoded)."""

    def __init__(self, system: NonholonomicSystem, interface: RobotInterface) -> None:
        self.system = system
        self.interface = interface
        self.joint_coordinates = system.n > 3
        """Wheel angles are coordinates: joint_states completes a state, else odom does."""
        self.odom: Odom | None = None
        self.imu: tuple[int, float] | None = None
        self._index: dict[tuple[str, ...], list[int] | Drop] = {}

    def on_odom(self, stamp: int, rx_ns: int, frame: str, child: str,
                pose: Sequence[float] | np.ndarray, twist: Sequence[float] | np.ndarray
                ) -> RobotState | Drop | None:
        """pose = (x, y, qx, qy, qz, qw), twist = (v, omega) in the child frame. Returns the
        state it completes (a system without wheel coordinates), a drop, or None."""
        i = self.interface
        if (frame or i.odom_frame) != i.odom_frame or (child or i.base_frame) != i.base_frame:
            return ("frame", f"{frame!r} -> {child!r}, expected {i.odom_frame!r} -> "
                    f"{i.base_frame!r} (odom_frame, base_frame)")
        if not all(map(math.isfinite, (*pose, *twist))):
            return ("non_finite", "odom")
        norm = math.sqrt(sum(c * c for c in pose[2:6]))
        if abs(norm - 1.0) > 1e-3:
            return ("orientation", f"quaternion of norm {norm:.4g}")
        stamp = stamp or rx_ns
        previous = self.odom
        if previous is not None and stamp <= previous.stamp:
            return ("out_of_order", "odom")
        yaw = unwrap(yaw_of(*pose[2:6]), previous.yaw if previous else None)
        self.odom = Odom(stamp, float(pose[0]), float(pose[1]), yaw, float(twist[0]),
                         float(twist[1]))
        if self.joint_coordinates:
            return None
        return self._state(stamp, (), ())

    def on_imu(self, stamp: int, rx_ns: int, yaw_rate: float) -> Drop | None:
        if not math.isfinite(yaw_rate):
            return ("non_finite", "imu")
        self.imu = (stamp or rx_ns, float(yaw_rate))
        return None

    def on_joint_states(self, stamp: int, rx_ns: int, names: tuple[str, ...],
                        positions: Sequence[float] | np.ndarray,
                        velocities: Sequence[float] | np.ndarray) -> RobotState | Drop | None:
        """A state at this message's stamp (zero: its receipt), or a drop; None for a system
        without wheel coordinates (its states come with odom)."""
        if not self.joint_coordinates:
            return None
        idx = self._wheels(names)
        if isinstance(idx, tuple):
            return idx
        if len(positions) != len(names) or len(velocities) != len(names):
            return ("wrong_size", f"{len(positions)} positions, {len(velocities)} velocities "
                    f"for {len(names)} names")
        pos = [float(positions[k]) for k in idx]
        vel = [float(velocities[k]) for k in idx]
        if not all(map(math.isfinite, pos + vel)):
            return ("non_finite", "joint_states")
        return self._state(stamp or rx_ns, pos, vel)

    def _wheels(self, names: tuple[str, ...]) -> list[int] | Drop:
        if names not in self._index:
            if len(self._index) >= 64:
                self._index.clear()
            wheels = self.interface.wheel_joints
            dup = sorted({n for n in wheels if names.count(n) > 1})
            missing = [n for n in wheels if n not in names]
            self._index[names] = (("duplicate_joint", ", ".join(dup)) if dup else
                                  ("missing_joint", f"{', '.join(missing)} not in "
                                   f"{list(names)}") if missing else
                                  [names.index(n) for n in wheels])
        return self._index[names]

    def _state(self, stamp: int, wheel_pos: Sequence[float], wheel_vel: Sequence[float]
               ) -> RobotState | Drop:
        odom = self.odom
        if odom is None:
            return ("no_odom", "no odometry yet")
        lag = self.interface.odom_max_lag
        dt = (stamp - odom.stamp) * 1e-9
        if abs(dt) > lag:
            return ("odom_stale", f"odom {dt:.3f} s before the joint states (odom_max_lag "
                    f"{lag:g} s)")
        omega = odom.omega
        if self.interface.use_imu:
            imu = self.imu
            if imu is None or abs(stamp - imu[0]) * 1e-9 > lag:
                return ("imu_stale", "no IMU yaw rate within odom_max_lag")
            omega = imu[1]
        mid = odom.yaw + 0.5 * omega * dt
        x = odom.x + odom.v * dt * math.cos(mid)
        y = odom.y + odom.v * dt * math.sin(mid)
        q, qd = self.system.from_robot((x, y, odom.yaw + omega * dt), (odom.v, omega),
                                       wheel_pos, wheel_vel)
        return RobotState(stamp, q, qd)
