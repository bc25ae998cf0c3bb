"""What a ros2_control robot measures, without ROS: its wheel encoders as
joint_state_broadcaster reports them, and the odometry diff_drive_controller dead-reckons from
them (plant_node's `interface: robot`).

- `Encoders`: angles quantised to `ticks` per revolution (0: exact); the velocity a drive
  reports, the quantised angle's change over the last `velocity_window` s (0: the exact rate).
- `WheelOdometry`: diff_drive_controller's Odometry (odometry.cpp) as a plain class: the wheel
  increments give a linear and an angular increment, integrated exactly along the arc
  (second-order Runge-Kutta below 1e-6 rad); the twist is the rolling mean of the increments
  over the last `window` updates (velocity_rolling_window_size, 10 by default); the wheel
  radii and the separation are calibrated by its multipliers (wheel_separation_multiplier,
  right_/left_wheel_radius_multiplier), as a real robot's odometry is.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import ConfigError
from .systems import NonholonomicSystem


class Encoders:
    def __init__(self, ticks: int, velocity_window_s: float, n: int) -> None:
        self.step = 2.0 * math.pi / ticks if ticks > 0 else 0.0
        self.window_ns = int(round(velocity_window_s * 1e9))
        self._history: deque[tuple[int, np.ndarray]] = deque()
        self.n = n

    def measure(self, t_ns: int, angles: np.ndarray, rates: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """(angles, velocities) as reported at `t_ns`."""
        pos = np.asarray(angles, dtype=float)
        if self.step:
            pos = np.round(pos / self.step) * self.step
        if not self.window_ns:
            return pos, np.asarray(rates, dtype=float)
        history = self._history
        if history and t_ns <= history[-1][0]:  # a state published again: the same answer
            history.clear()
        history.append((t_ns, pos))
        while len(history) > 1 and t_ns - history[1][0] >= self.window_ns:
            history.popleft()
        t0, p0 = history[0]
        if t0 == t_ns:
            return pos, np.zeros(self.n)
        return pos, (pos - p0) / ((t_ns - t0) * 1e-9)


class WheelOdometry:
    """Dead reckoning from the wheel angles (right, left), started at `pose`."""

    def __init__(self, wheel_radius: float, half_axle: float,
                 pose: tuple[float, float, float] = (0.0, 0.0, 0.0), window: int = 10,
                 radius_multipliers: tuple[float, float] = (1.0, 1.0),
                 separation_multiplier: float = 1.0) -> None:
        self.r_right, self.r_left = (wheel_radius * m for m in radius_multipliers)
        self.b = half_axle * separation_multiplier
        self.x, self.y, self.heading = pose
        self._last: tuple[int, float, float] | None = None
        self._linear: deque[float] = deque(maxlen=window)
        self._angular: deque[float] = deque(maxlen=window)
        self.v = self.omega = 0.0

    def update(self, t_ns: int, right: float, left: float) -> None:
        last, self._last = self._last, (t_ns, right, left)
        if last is None:
            return
        dt = (t_ns - last[0]) * 1e-9
        if dt < 1e-4:  # as diff_drive_controller: too short to tell a speed
            self._last = last
            return
        d_r, d_l = (right - last[1]) * self.r_right, (left - last[2]) * self.r_left
        linear, angular = 0.5 * (d_r + d_l), (d_r - d_l) / (2.0 * self.b)
        self._integrate(linear, angular)
        self._linear.append(linear / dt)
        self._angular.append(angular / dt)
        self.v = sum(self._linear) / len(self._linear)
        self.omega = sum(self._angular) / len(self._angular)

    def _integrate(self, linear: float, angular: float) -> None:
        if abs(angular) < 1e-6:
            direction = self.heading + 0.5 * angular
            self.x += linear * math.cos(direction)
            self.y += linear * math.sin(direction)
            self.heading += angular
            return
        old, radius = self.heading, linear / angular
        self.heading += angular
        self.x += radius * (math.sin(self.heading) - math.sin(old))
        self.y -= radius * (math.cos(self.heading) - math.cos(old))


class RobotShaped:
    """plant_node's `interface: robot`: the joint_states, odom and ground truth it publishes
    in place of `state`, and the effort commands it takes (values of the node parameters
    interface, wheel_joints, command_joints, encoder_ticks, velocity_window and the
    odometry's velocity_rolling_window_size and multipliers)."""

    def __init__(self, values: Mapping[str, Any], system: NonholonomicSystem,
                 q0: np.ndarray) -> None:
        from .robot_state import command_joints, wheel_joints

        if system.n <= 3 or system.twist_map() is None:
            raise ConfigError(f"interface 'robot': system {system.name!r} has no wheel "
                              "angles for encoders to measure")
        if values["lockstep"]:
            raise ConfigError("interface 'robot' takes unstamped effort commands, as a "
                              "JointGroupEffortController does: no lockstep (its steps are "
                              "matched to torques by stamp)")
        self.system = system
        self.wheel_joints = wheel_joints(values, system)
        commands = command_joints(values, self.wheel_joints)
        self.command_index = [commands.index(j) for j in self.wheel_joints]
        """For each actuator, its place in a command."""
        self.encoders = Encoders(values["encoder_ticks"], values["velocity_window"],
                                 system.n - 3)
        wheel = getattr(system, "wheel_radius"), getattr(system, "half_axle")
        self.odometry = WheelOdometry(
            *wheel, system.planar_pose(np.asarray(q0)), values["velocity_rolling_window_size"],
            (values["right_wheel_radius_multiplier"], values["left_wheel_radius_multiplier"]),
            values["wheel_separation_multiplier"])

    def command(self, data: Sequence[float]) -> list[float] | tuple[str, str]:
        """The torques (actuator order) of one effort command, or a drop."""
        if len(data) != len(self.command_index):
            return ("wrong_size", f"{len(data)} values for the joints "
                    f"{[self.wheel_joints[i] for i in np.argsort(self.command_index)]}")
        tau = [float(data[k]) for k in self.command_index]
        if not all(map(math.isfinite, tau)):
            return ("non_finite", "")
        return tau

    def measure(self, t_ns: int, q: np.ndarray, qd: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The wheel joints' reported (angles, velocities) at `t_ns`; the odometry updated."""
        pos, vel = self.encoders.measure(t_ns, q[3:], qd[3:])
        self.odometry.update(t_ns, float(pos[0]), float(pos[1]))
        return pos, vel
