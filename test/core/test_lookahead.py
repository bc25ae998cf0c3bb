"""The look-ahead output (systems.LookaheadPoint) and the planar metrics, without ROS."""

import math

import numpy as np
import pytest

from nhsmc_ros.core.config import scenario_from_params
from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.metrics import cross_track, planar_metrics
from nhsmc_ros.core.systems import LookaheadPoint, make_system, with_output

KINDS = ("wmr", "diffdrive")


def states(system, rng, count=20):
    """Random (q, q') on the constraints, including the WMR's singular headings +-pi/2."""
    for i in range(count):
        q = rng.normal(size=system.n) * 2.0
        if i < 2:
            q[2] = (-1) ** i * math.pi / 2  # where the paper's R(q) is not defined
        yield q, system.S(q) @ rng.normal(size=2)


@pytest.mark.parametrize("kind", KINDS)
def test_r_maps_point_velocities_to_q_dot_and_is_regular_everywhere(kind):
    rng = np.random.default_rng(1)
    b = 0.3
    system = with_output(make_system(kind), "lookahead", b)
    assert isinstance(system, LookaheadPoint) and system.output_names == ("x", "y")
    dets = []
    for q, qd in states(system, rng):
        z_dot = system.z_dot(q, qd)
        np.testing.assert_allclose(system.R(q) @ z_dot, qd, atol=1e-12)  # (5)
        np.testing.assert_allclose(system.A(q) @ system.R(q), 0.0, atol=1e-12)  # (4)
        h = 1e-6
        np.testing.assert_allclose((system.z(q + h * qd) - system.z(q - h * qd)) / (2 * h),
                                   z_dot, atol=1e-6)
        np.testing.assert_allclose((system.R(q + h * qd) - system.R(q - h * qd)) / (2 * h),
                                   system.R_dot(q, qd), atol=1e-6)
        x, y, yaw = system.planar_pose(q)
        np.testing.assert_allclose(system.z(q), [x + b * math.cos(yaw), y + b * math.sin(yaw)])
        assert not system.singular(q)
        dets.append(np.linalg.det(system.Ebar(q)))
    np.testing.assert_allclose(dets, dets[0])  # Assumption 1 with one constant |det Ebar| > 0
    assert abs(dets[0]) > 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_law_14_on_the_point_gives_the_torque_that_makes_the_commanded_acceleration(kind):
    """Ebar tau = u: the closed form of solve_input is exact (square Ebar)."""
    rng = np.random.default_rng(2)
    system = with_output(make_system(kind), "lookahead", 0.2)
    for q, _ in states(system, rng, 5):
        u = rng.normal(size=2)
        np.testing.assert_allclose(system.Ebar(q) @ system.solve_input(q, u), u, atol=1e-9)


def test_bad_outputs_are_refused_naming_the_parameter():
    with pytest.raises(ConfigError, match="output must be one of"):
        with_output(make_system("wmr"), "wheels", 0.5)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConfigError, match="lookahead_distance must be a positive"):
            with_output(make_system("diffdrive"), "lookahead", bad)
    with pytest.raises(ConfigError, match="system.lookahead_distance must be >="):
        scenario_from_params({"system.output": "lookahead", "system.lookahead_distance": 0.0})
    assert with_output(make_system("wmr"), "paper", 0.5) == make_system("wmr")


def test_cross_track_is_the_distance_to_the_polyline():
    path = np.column_stack([np.linspace(0.0, 10.0, 11), np.zeros(11)])
    pts = np.array([[0.5, 0.3], [5.25, -0.2], [-1.0, 0.0], [12.0, 1.0], [np.nan, 0.0]])
    d = cross_track(pts, path)
    np.testing.assert_allclose(d[:4], [0.3, 0.2, 1.0, math.hypot(2.0, 1.0)])
    assert math.isnan(d[4])
    held = np.repeat([[1.0, 1.0]], 5, axis=0)
    np.testing.assert_allclose(cross_track(np.array([[1.0, 2.0]]), held), [1.0])


def test_planar_metrics_of_a_point_behind_and_beside_a_straight_path():
    t = np.linspace(0.0, 4.0, 401)
    zd = np.column_stack([t, np.zeros_like(t)])  # 1 m/s along x
    zd_dot = np.tile([1.0, 0.0], (len(t), 1))
    z = zd + [-0.05, 0.02]  # 5 cm behind, 2 cm to the left
    yaw = np.full(len(t), 0.1)
    m = planar_metrics(t, z, zd, zd_dot, yaw, settle_s=1.0)
    assert m["max_cross_track_after_settle"] == pytest.approx(0.02)
    assert m["rms_cross_track_after_settle"] == pytest.approx(0.02)
    assert m["max_along_track_after_settle"] == pytest.approx(0.05)
    assert m["max_heading_error_after_settle"] == pytest.approx(0.1)
    assert m["final_position_error"] == pytest.approx(math.hypot(0.05, 0.02))
    yaw_wrapped = yaw + 2.0 * math.pi
    assert planar_metrics(t, z, zd, zd_dot, yaw_wrapped, 1.0)[
        "max_heading_error_after_settle"] == pytest.approx(0.1)
    standing = planar_metrics(t, z, zd, np.zeros_like(zd_dot), yaw, 1.0)
    assert standing["max_heading_error_after_settle"] is None  # no direction to compare with
    assert planar_metrics(t, z, zd, zd_dot, yaw, 10.0)["max_cross_track_after_settle"] is None


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_a_spline_through_waypoints_ends_in_a_hold_at_the_last_one(kind):
    """x-y waypoints of the point (timed, degree 5: it starts and stops at rest), the robot
    facing +x at the first; it stops at the last and stays, with the paper disturbance
    acting."""
    q0 = [0.0, 0.0, -math.pi / 2] if kind == "wmr" else [0.0] * 5  # wmr: yaw = theta + pi/2
    sc = scenario_from_params({"plant.q0": q0,
        "system.type": kind, "system.output": "lookahead", "reference.type": "spline",
        "reference.times": [0.0, 3.0, 6.0], "reference.waypoints": [0.3, 0.0, 1.5, 1.0, 2.0,
                                                                    0.0],
        "simulation.duration": 8.0,
        "controller.smc.k": [100.0, 100.0] if kind == "diffdrive" else [10.0, 10.0],
        "controller.smc.k_d": [10.0, 10.0] if kind == "diffdrive" else [2.0, 2.0],
        "controller.smc.switching": "saturation", "controller.smc.boundary_layer": 0.02,
        "system.lookahead_distance": 0.3})
    record = sc.simulate()
    m = sc.metrics(record)
    assert m["final_position_error"] < 0.01, m
    assert m["max_cross_track_after_settle"] < 0.01, m
    end = record.t >= 7.0
    speed = np.linalg.norm(record.qd[end][:, :2], axis=1)
    assert speed.max() < 1e-2, speed.max()
