"""State assembly from a robot's own topics (core/robot_state.py), without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.robot_state import (RobotInterface, RobotState, StateAssembly, unwrap,
                                        yaw_of)
from nhsmc_ros.core.systems import make_system, with_output

VALUES = {"state_source": "robot", "wheel_joints": ["right_wheel_joint", "left_wheel_joint"],
          "command_joints": ["left_wheel_joint", "right_wheel_joint"], "odom_frame": "odom",
          "base_frame": "base_link", "odom_max_lag": 0.1, "use_imu": False}
JOINTS = ("caster_joint", "left_wheel_joint", "right_wheel_joint")
MS = 1_000_000


def quaternion(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def assembly(system="diffdrive", **changes):
    sysm = make_system(system)
    return StateAssembly(sysm, RobotInterface.from_values({**VALUES, **changes}, sysm))


def odom(a, stamp, x=1.0, y=2.0, yaw=0.3, v=0.5, omega=0.2, frame="odom", child="base_link"):
    return a.on_odom(stamp, stamp, frame, child, (x, y, *quaternion(yaw)), (v, omega))


def test_a_diffdrive_state_is_the_odom_pose_carried_to_the_joint_stamp_and_the_wheels():
    """Wheels picked by name from a message with another joint, in any order; the pose moved by
    odom's twist over the 20 ms between the stamps; q' = S(q) times the wheel rates, so it
    satisfies the constraints A(q) q' = 0."""
    a = assembly()
    sysm = a.system
    assert odom(a, 100 * MS) is None  # odom alone completes nothing
    got = a.on_joint_states(120 * MS, 121 * MS, JOINTS, [9.0, 4.0, 3.0], [0.0, 7.0, 6.0])
    assert isinstance(got, RobotState) and got.stamp == 120 * MS
    dt, mid = 0.02, 0.3 + 0.5 * 0.2 * 0.02
    expected_q = [1.0 + 0.5 * dt * math.cos(mid), 2.0 + 0.5 * dt * math.sin(mid),
                  0.3 + 0.2 * dt, 3.0, 4.0]
    np.testing.assert_allclose(got.q, expected_q, rtol=0, atol=1e-15)
    r, b = sysm.wheel_radius, sysm.half_axle
    v, w = r * (6.0 + 7.0) / 2, r * (6.0 - 7.0) / (2 * b)
    np.testing.assert_allclose(got.qd, [v * math.cos(got.q[2]), v * math.sin(got.q[2]), w,
                                        6.0, 7.0], atol=1e-14)
    np.testing.assert_allclose(sysm.A(np.array(got.q)) @ got.qd, 0.0, atol=1e-14)


def test_the_wmr_heading_convention_and_its_states_come_with_odom():
    """The wmr drives along (-sin theta, cos theta): theta = yaw - pi/2, and its states are
    the odom's (it has no wheel coordinates), nu = (v, omega)."""
    a = assembly("wmr", wheel_joints=[], command_joints=[])
    assert a.on_joint_states(5, 5, ("wheel_1", "wheel_2"), [0, 0], [0, 0]) is None
    got = odom(a, 100 * MS, yaw=0.5 * math.pi + 0.1, v=2.0, omega=0.4)
    assert isinstance(got, RobotState)
    np.testing.assert_allclose(got.q, [1.0, 2.0, 0.1], atol=1e-15)
    sysm = a.system
    assert sysm.planar_pose(np.array(got.q))[2] == pytest.approx(0.5 * math.pi + 0.1)
    assert sysm.body_twist(np.array(got.q), np.array(got.qd)) == pytest.approx((2.0, 0.4))


def test_the_heading_is_unwrapped_across_the_quaternions_branch_cut():
    a = assembly()
    yaws = np.linspace(3.0, 3.0 + 4 * math.pi, 200)  # two turns
    for k, yaw in enumerate(yaws):
        odom(a, (k + 1) * MS, yaw=yaw)
        got = a.on_joint_states((k + 1) * MS, 0, JOINTS, [0, 0, 0], [0, 0, 0])
        assert got.q[2] == pytest.approx(yaw, abs=1e-9)
    assert unwrap(-3.1, 3.1) == pytest.approx(2 * math.pi - 3.1)
    assert yaw_of(*quaternion(-2.0)) == pytest.approx(-2.0)


def test_the_imu_yaw_rate_replaces_odoms_when_configured():
    a = assembly(use_imu=True)
    odom(a, 100 * MS, omega=0.2)
    assert a.on_joint_states(110 * MS, 0, JOINTS, [0, 0, 0], [0, 0, 0]) == (
        "imu_stale", "no IMU yaw rate within odom_max_lag")
    assert a.on_imu(105 * MS, 0, 1.0) is None
    got = a.on_joint_states(110 * MS, 0, JOINTS, [0, 0, 0], [0, 0, 0])
    assert got.q[2] == pytest.approx(0.3 + 1.0 * 0.01)


@pytest.mark.parametrize("case, reason", [
    ("missing", "missing_joint"), ("duplicate", "duplicate_joint"), ("size", "wrong_size"),
    ("nan", "non_finite"), ("inf_velocity", "non_finite"), ("no_odom", "no_odom"),
    ("stale", "odom_stale"), ("frame", "frame"), ("child", "frame"), ("quaternion",
                                                                      "orientation"),
    ("odom_nan", "non_finite"), ("odom_back", "out_of_order"), ("imu_nan", "non_finite")])
def test_each_bad_input_is_a_drop_with_its_reason(case, reason):
    a = assembly()
    if case != "no_odom":
        assert odom(a, 100 * MS) is None
    names, pos, vel, stamp = JOINTS, [0.0, 1.0, 2.0], [0.0, 1.0, 2.0], 110 * MS
    drop = None
    if case == "missing":
        names, pos, vel = JOINTS[:2], pos[:2], vel[:2]
    elif case == "duplicate":
        names = ("right_wheel_joint", "left_wheel_joint", "right_wheel_joint")
    elif case == "size":
        vel = vel[:2]
    elif case == "nan":
        pos = [0.0, math.nan, 2.0]
    elif case == "inf_velocity":
        vel = [0.0, 1.0, math.inf]
    elif case == "stale":
        stamp = 201 * MS
    elif case == "frame":
        drop = odom(a, 105 * MS, frame="map")
    elif case == "child":
        drop = odom(a, 105 * MS, child="base_footprint")
    elif case == "quaternion":
        drop = a.on_odom(105 * MS, 0, "odom", "base_link", (0, 0, 0, 0, 0, 2.0), (0, 0))
    elif case == "odom_nan":
        drop = odom(a, 105 * MS, v=math.nan)
    elif case == "odom_back":
        drop = odom(a, 99 * MS)
    elif case == "imu_nan":
        drop = a.on_imu(105 * MS, 0, math.nan)
    if drop is None:
        drop = a.on_joint_states(stamp, 0, names, pos, vel)
    assert isinstance(drop, tuple) and not isinstance(drop, RobotState), drop
    assert drop[0] == reason, drop
    assert isinstance(a.on_joint_states(110 * MS, 0, JOINTS, [0, 1, 2], [0, 1, 2]),
                      RobotState) or case == "no_odom"  # a bad input leaves nothing behind


def test_an_empty_frame_is_taken_as_the_configured_one_and_a_zero_stamp_as_receipt():
    a = assembly()
    assert a.on_odom(0, 50 * MS, "", "", (0, 0, *quaternion(0)), (0, 0)) is None
    got = a.on_joint_states(0, 60 * MS, JOINTS, [0, 0, 0], [0, 0, 0])
    assert got.stamp == 60 * MS


def test_the_interface_is_validated_and_orders_the_commands():
    sysm = make_system("diffdrive")
    i = RobotInterface.from_values(VALUES, sysm)
    assert i.command_order() == [1, 0]
    assert RobotInterface.from_values({**VALUES, "wheel_joints": [], "command_joints": []},
                                      sysm).wheel_joints == ("wheel_right", "wheel_left")
    for bad, says in (({"wheel_joints": ["a"]}, "1 names for the 2 actuators"),
                      ({"wheel_joints": ["a", "a"], "command_joints": []}, "distinct"),
                      ({"command_joints": ["left_wheel_joint"]}, "each once"),
                      ({"command_joints": ["left_wheel_joint", "x"]}, "each once")):
        with pytest.raises(ConfigError, match=says):
            RobotInterface.from_values({**VALUES, **bad}, sysm)


def test_the_lookahead_output_keeps_the_base_robots_state():
    a = assembly()
    b = StateAssembly(with_output(make_system("diffdrive"), "lookahead", 0.2), a.interface)
    for s in (a, b):
        odom(s, 100 * MS)
    got = [s.on_joint_states(110 * MS, 0, JOINTS, [0, 1, 2], [0, 1, 2]) for s in (a, b)]
    assert got[0] == got[1]
