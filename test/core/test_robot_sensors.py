"""What a ros2_control robot measures (core/robot_sensors.py): encoders, drive velocities,
diff_drive_controller's odometry, the effort commands' order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.robot_sensors import Encoders, RobotShaped, WheelOdometry
from nhsmc_ros.core.systems import make_system

MS = 1_000_000
VALUES = {"interface": "robot", "lockstep": False, "wheel_joints": ["r", "l"],
          "command_joints": ["l", "r"], "encoder_ticks": 4096, "velocity_window": 0.01,
          "velocity_rolling_window_size": 10, "wheel_separation_multiplier": 1.0,
          "right_wheel_radius_multiplier": 1.0, "left_wheel_radius_multiplier": 1.0}


def test_encoders_quantise_angles_and_report_the_windowed_rate():
    enc = Encoders(4096, 0.01, 1)
    step = 2 * math.pi / 4096
    rate = 3.0
    for k in range(100):
        t = k * MS
        pos, vel = enc.measure(t, np.array([rate * k * 1e-3]), np.array([rate]))
        assert abs(pos[0] - rate * k * 1e-3) <= step / 2 + 1e-15
        assert pos[0] / step == pytest.approx(round(pos[0] / step), abs=1e-9)
    assert abs(vel[0] - rate) <= step / 0.01  # one count over the 10 ms window
    assert vel[0] != rate
    exact = Encoders(0, 0.0, 1)
    pos, vel = exact.measure(5, np.array([0.1234]), np.array([1.5]))
    assert (pos[0], vel[0]) == (0.1234, 1.5)


def test_a_4096_count_encoder_differenced_over_one_period_resolves_1_5_rad_s():
    """The issue's figure: 2 pi / 4096 per ms is 1.53 rad/s."""
    enc = Encoders(4096, 0.001, 1)
    speeds = {round(float(enc.measure(k * MS, np.array([0.7 * k * 1e-3]),
                                      np.array([0.7]))[1][0]), 6) for k in range(200)}
    assert speeds <= {0.0, round(2 * math.pi / 4096 / 1e-3, 6)}


def test_wheel_odometry_integrates_an_arc_exactly_and_its_twist_is_the_rolling_mean():
    r, b = 0.05, 0.2
    v, w = 0.5, 0.25
    rate_r, rate_l = (v + b * w) / r, (v - b * w) / r
    odo = WheelOdometry(r, b, (1.0, -1.0, 0.3))
    for k in range(10001):
        t = k * 1e-3
        odo.update(k * MS, rate_r * t, rate_l * t)
    heading = 0.3 + w * 10.0
    x = 1.0 + v / w * (math.sin(heading) - math.sin(0.3))
    y = -1.0 - v / w * (math.cos(heading) - math.cos(0.3))
    assert (odo.x, odo.y, odo.heading) == pytest.approx((x, y, heading), abs=1e-9)
    assert (odo.v, odo.omega) == pytest.approx((v, w), abs=1e-9)
    calibrated = WheelOdometry(r, b, radius_multipliers=(1.01, 1.01), separation_multiplier=2.0)
    for k in range(1001):
        calibrated.update(k * MS, rate_r * k * 1e-3, rate_l * k * 1e-3)
    assert (calibrated.v, calibrated.omega) == pytest.approx((1.01 * v, 1.01 * w / 2.0))
    straight = WheelOdometry(r, b)
    for k in range(11):
        straight.update(k * MS, k * 0.01, k * 0.01)
    assert (straight.x, straight.y, straight.heading) == pytest.approx((0.005, 0.0, 0.0))


def test_the_robot_shaped_plant_orders_commands_and_refuses_what_it_cannot_be():
    dd = make_system("diffdrive")
    robot = RobotShaped(VALUES, dd, np.zeros(5))
    assert robot.command([1.0, 2.0]) == [2.0, 1.0]  # [l, r] -> actuators (r, l)
    assert robot.command([1.0])[0] == "wrong_size"
    assert robot.command([math.nan, 0.0]) == ("non_finite", "")
    pos, vel = robot.measure(0, np.array([0, 0, 0, 1e-4, 0.5]), np.zeros(5))
    assert pos[0] == 0.0 and pos[1] == pytest.approx(round(0.5 / (2 * math.pi / 4096))
                                                     * 2 * math.pi / 4096)
    for values, system, says in (({}, make_system("wmr"), "no wheel angles"),
                                 ({"lockstep": True}, dd, "no lockstep"),
                                 ({"command_joints": ["l"]}, dd, "each once")):
        with pytest.raises(ConfigError, match=says):
            RobotShaped({**VALUES, **values}, system, np.zeros(system.n))
