"""Navigation inputs as z_d (core/navigation.py), without ROS: the speed limiter, velocity
commands, paths timed and untimed, splices, and what is refused."""

import math

import numpy as np
import pytest

from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.navigation import (InputError, Limits, NavigationReference,
                                       NavigationSettings, SpeedLimiter)
from nhsmc_ros.core.systems import make_system, with_output

LIMITS = Limits((0.5, 1.0), (0.5, 2.0), (5.0, 20.0))


def point(kind="diffdrive", b=0.2):
    return with_output(make_system(kind), "lookahead", b)


def started(system=None, q=None, **settings):
    system = system or point()
    nav = NavigationReference(system, NavigationSettings(LIMITS, **settings))
    nav.start(0.0, np.zeros(system.n) if q is None else q)
    return nav


def sampled(nav, t0, t1, events=(), dt=1e-3):
    """z_d every dt from t0 to t1, each event (time, method, args) applied at its time, as
    the reference node does (each window starts up to a point before the latest input)."""
    pending = sorted(events, key=lambda e: e[0])
    t = np.arange(t0, t1, dt)
    z = []
    for x in t:
        while pending and pending[0][0] <= x:
            at, method, args = pending.pop(0)
            getattr(nav, method)(at, *args)
        z.append(nav(float(x)))
    return t, np.array([s.zd for s in z]), np.array([s.zd_dot for s in z]), np.array(
        [s.zd_ddot for s in z])


def teleop(t0, t1, v, omega, rate=20.0):
    return [(float(t), "on_twist", (v, omega)) for t in np.arange(t0, t1, 1.0 / rate)]


def assert_smooth_and_consistent(t, zd, zd_dot, zd_ddot, tol=2e-3):
    """No jump in z_d, z_d', z_d'' (steps of O(dt)) and z_d' = d z_d / dt, z_d'' = d z_d'/dt."""
    dt = t[1] - t[0]
    assert np.abs(np.diff(zd, axis=0)).max() <= np.abs(zd_dot).max() * dt * 1.01 + 1e-9
    assert np.abs(np.diff(zd_dot, axis=0)).max() < 25.0 * dt
    np.testing.assert_allclose(np.gradient(zd, dt, axis=0)[1:-1], zd_dot[1:-1], atol=tol)
    np.testing.assert_allclose(np.gradient(zd_dot, dt, axis=0)[2:-2], zd_ddot[2:-2], atol=0.1)


def test_the_speed_limiter_respects_every_limit_and_does_not_overshoot():
    lim = SpeedLimiter(0.5, 0.5, 5.0)  # passes a target by at most a_max h = 5e-4
    v = a = 0.0
    vs, as_ = [], []
    for k in range(5000):
        target = 2.0 if k < 2000 else -0.2  # beyond the velocity limit, then reverse
        j = lim.jerk(v, a, target, 1e-3)
        assert abs(j) <= 5.0 + 1e-12
        v, a = v + a * 1e-3 + 0.5 * j * 1e-6, a + j * 1e-3
        vs.append(v)
        as_.append(a)
    vs, as_ = np.array(vs), np.array(as_)
    assert np.abs(as_).max() <= 0.5 + 1e-9 and vs.max() <= 0.5 + 5e-4 + 1e-12
    assert abs(vs[1999] - 0.5) < 1e-9 and abs(vs[-1] + 0.2) < 1e-9  # settled exactly
    assert vs[2000:].min() >= -0.2 - 5e-4 - 1e-12
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConfigError, match="must be positive and finite"):
            SpeedLimiter(bad, 1.0, 1.0)


def test_a_velocity_command_is_followed_within_the_limits_then_times_out_to_a_hold():
    nav = started(cmd_vel_timeout=0.5)
    events = teleop(0.1, 3.0, 0.4, 0.5)  # a teleop at 20 Hz: forward and turning
    t, zd, zd_dot, zd_ddot = sampled(nav, 0.0, 2.9, events)
    u = nav._segment.at(2.9)
    assert abs(u.v - 0.4) < 1e-9 and abs(u.omega - 0.5) < 1e-9
    t2, *rest = sampled(nav, 2.9, 6.0, [e for e in events if e[0] > 2.9])
    t = np.concatenate([t, t2])
    zd, zd_dot, zd_ddot = (np.vstack([a, b]) for a, b in zip((zd, zd_dot, zd_ddot), rest))
    assert_smooth_and_consistent(t, zd, zd_dot, zd_ddot)
    speed = np.linalg.norm(zd_dot, axis=1)
    b = 0.2
    assert speed.max() <= math.hypot(0.5, b * 1.0) + 1e-6
    # the last command came at 2.95 s: at rest within the timeout and the deceleration time
    stop = 2.95 + 0.5 + 0.4 / 0.5 + 0.5 / 20.0 + 2.0 / 5.0 + 0.1
    assert speed[t >= stop].max() < 1e-9, speed[t >= stop].max()
    np.testing.assert_array_equal(nav(100.0).zd, zd[-1])  # holds


def test_wheel_outputs_take_the_wheel_speeds_of_the_command():
    system = make_system("diffdrive")
    q0 = np.array([1.0, 2.0, 0.3, 5.0, -1.0])
    nav = started(system, q0, cmd_vel_timeout=0.0)
    np.testing.assert_allclose(nav(0.0).zd, [5.0, -1.0])  # starts at the robot's wheels
    t, zd, zd_dot, zd_ddot = sampled(nav, 0.0, 3.0, [(0.0, "on_twist", (0.3, -0.4))])
    assert_smooth_and_consistent(t, zd, zd_dot, zd_ddot, tol=2e-2)
    r, half = system.wheel_radius, system.half_axle
    np.testing.assert_allclose(nav(5.0).zd_dot, [(0.3 - half * 0.4) / r,
                                                 (0.3 + half * 0.4) / r], atol=1e-9)


@pytest.mark.parametrize("timed", [False, True])
def test_a_path_is_driven_to_its_end_and_held_there(timed):
    """The axle midpoint drives the path (as Nav2 means a path of base_link); the look-ahead
    point is b ahead of it. Timed: it is at each pose at its time."""
    nav = started()
    pts = [[1.0, 0.5], [2.0, 0.0], [1.0, -1.0]]
    times = [4.0, 9.0, 15.0] if timed else None
    segment = nav.on_path(0.5, pts, times)
    end = segment.end_time
    if timed:
        assert end == 15.0
        for (x, y), ti in zip(pts, times):
            u = segment.at(ti)
            assert math.hypot(u.x - x, u.y - y) < 1e-6
    u = segment.at(end + 1.0)
    assert math.hypot(u.x - 1.0, u.y + 1.0) < 1e-6 and u.v == 0.0 and u.omega == 0.0
    t, zd, zd_dot, zd_ddot = sampled(nav, 0.5, end + 2.0)
    assert np.linalg.norm(zd_dot[t > end], axis=1).max() < 1e-9
    jumps = 25.0 if not timed else 1e9  # a timed path is C1 in time: z_d'' steps at a pose
    assert np.abs(np.diff(zd, axis=0)).max() < 1e-3
    assert np.abs(np.diff(zd_dot, axis=0)).max() < jumps * 1e-3
    if not timed:
        moving = np.linalg.norm(zd_dot, axis=1)
        assert moving.max() <= math.hypot(0.3, 0.2 * 1.0) + 0.05  # path_speed, omega limit


def test_a_path_to_where_the_robot_already_is_holds_it():
    nav = started()
    here = nav(1.0).zd
    for times in (None, [2.0]):
        segment = nav.on_path(1.0, [[0.0, 0.0]], times)  # the axle's own position
        assert segment.length < 1e-6
        np.testing.assert_allclose(nav(5.0).zd, here, atol=1e-6)


def test_a_new_path_mid_run_is_spliced_without_a_jump():
    nav = started()
    events = [(0.2, "on_path", ([[2.0, 0.0], [3.0, 1.0]],)),
              (3.0, "on_path", ([[0.0, 1.0], [-1.0, 0.0]],)),  # behind it: a turn
              *teleop(3.5, 5.0, 0.2, 0.3)]  # and a teleop takes over
    t, zd, zd_dot, zd_ddot = sampled(nav, 0.0, 6.0, events)
    assert np.abs(np.diff(zd, axis=0)).max() < 1e-3
    assert np.abs(np.diff(zd_dot, axis=0)).max() < 25e-3
    assert np.abs(np.diff(zd_ddot, axis=0)).max() < 0.5  # bounded jerk
    assert nav.inputs == {"paths": 2, "twists": 30}


@pytest.mark.parametrize("points,times,match", [
    ([], None, "no pose"),
    ([[1.0, math.nan]], None, "not finite"),
    ([[1.0, 0.0], [2.0, 0.0]], [3.0, 2.0], "must increase"),
    ([[1.0, 0.0], [2.0, 0.0]], [0.5, 0.8], "in the past"),
    ([[1.0, 0.0], [2.0, 0.0]], [1.1, 1.2], "more than reference.max_velocity"),
    ([[1e9, 0.0]], None, "1000 km"),
])
def test_a_malformed_path_is_refused_and_the_reference_is_unchanged(points, times, match):
    nav = started()
    nav.on_path(0.0, [[1.0, 0.0]])
    before = nav(1.5)
    with pytest.raises(InputError, match=match):
        nav.on_path(1.0, points, times)
    np.testing.assert_array_equal(nav(1.5).zd, before.zd)


def test_a_malformed_command_is_refused():
    nav = started()
    for v, w, match in ((math.nan, 0.0, "not finite"), (0.0, math.inf, "not finite"),
                        (6.0, 0.0, "beyond 10x"), (0.0, -11.0, "beyond 10x")):
        with pytest.raises(InputError, match=match):
            nav.on_twist(0.1, v, w)
    assert nav.inputs["twists"] == 0
    with pytest.raises(InputError, match="no robot state yet"):
        NavigationReference(point(), NavigationSettings(LIMITS)).on_twist(0.0, 0.1, 0.0)


def test_the_papers_outputs_cannot_follow_a_pose():
    with pytest.raises(ConfigError, match="needs planar outputs"):
        NavigationReference(make_system("wmr"), NavigationSettings(LIMITS))
