"""Navigation inputs as z_d of law (14), without ROS: velocity commands (cmd_vel) through a
jerk-limited speed limiter, and paths (nav_msgs/Path) time-parameterised along their arc length
or by their stamps.

Both drive a unicycle reference (the axle midpoint's pose, its distance driven and its twist
with their derivatives), mapped to the system's outputs: the look-ahead point, or the wheel
angles. A velocity command continues the unicycle's state, so z_d stays smooth; a new path
starts where the reference is, and the difference in z_d, z_d' and z_d'' between the old and
the new reference at that instant decays over `splice_time` (a quintic; longer when the new
path's heading is a turn the angular velocity limit needs longer for), so nothing jumps.
A path's end and a command's timeout mean: stop within the limits and hold there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from .errors import ConfigError
from .specs import ParamSpec
from .references import Reference, ReferenceSample, hermite_segment, quintic_sample
from .systems import Array, LookaheadPoint, NonholonomicSystem

H = 2e-3
"""Integration step of a velocity command's reference (s)."""
H_PATH = 1e-2
"""Step of a path's speed profile (s); the jerk is constant over each, so s(t) is exact
between."""
KEEP_S = 1.0
"""How far back (s) z_d of before an input is kept."""
HISTORY = 1000
"""Steps of a command's reference kept behind the newest (queries do not go further back)."""


class InputError(ValueError):
    """A Path or a velocity command that cannot be used; the message says why."""


@dataclass(frozen=True)
class Limits:
    """Per axis (linear m/s..., angular rad/s...): |v| <= max_velocity, |v'| <= max_acceleration,
    |v''| <= max_jerk, as diff_drive_controller's speed limiter."""

    max_velocity: tuple[float, float] = (0.5, 1.0)
    max_acceleration: tuple[float, float] = (0.5, 2.0)
    max_jerk: tuple[float, float] = (5.0, 20.0)

    def axis(self, i: int) -> "SpeedLimiter":
        return SpeedLimiter(self.max_velocity[i], self.max_acceleration[i], self.max_jerk[i])


class SpeedLimiter:
    """One axis: v follows a target under |v| <= v_max, |a| <= a_max, |jerk| <= j_max. The
    acceleration wanted is the braking curve a = sign(dv) sqrt(2 j_max |dv|) (capped at a_max,
    and at what closes dv in one step): on it, a reaches 0 just as v reaches the target, so v
    settles on it exactly, passing it by at most a_max h on the way."""

    def __init__(self, v_max: float, a_max: float, j_max: float) -> None:
        for name, value in (("max_velocity", v_max), ("max_acceleration", a_max),
                            ("max_jerk", j_max)):
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"reference.{name} must be positive and finite, got {value!r}")
        self.v_max, self.a_max, self.j_max = v_max, a_max, j_max

    def jerk(self, v: float, a: float, target: float, h: float = H) -> float:
        """The jerk to hold over the next step of length h."""
        dv = min(max(target, -self.v_max), self.v_max) - v
        wanted = math.copysign(min(math.sqrt(2.0 * self.j_max * abs(dv)), self.a_max,
                                   abs(dv) / h), dv)
        return min(max((wanted - a) / h, -self.j_max), self.j_max)


class Unicycle(NamedTuple):
    """The reference's axle midpoint at time t: pose, distance driven, twist and derivatives."""

    t: float
    x: float
    y: float
    yaw: float
    dist: float
    v: float
    a: float
    omega: float
    alpha: float


def drive(s: Unicycle, jv: float, jw: float, tau: float) -> Unicycle:
    """s after tau with constant jerks (exact twist, yaw and distance; Simpson for x, y)."""
    def at(dt: float) -> tuple[float, float]:
        v = s.v + s.a * dt + 0.5 * jv * dt * dt
        yaw = s.yaw + s.omega * dt + 0.5 * s.alpha * dt * dt + jw * dt ** 3 / 6.0
        return v, yaw

    (v0, y0), (v1, y1), (v2, y2) = at(0.0), at(0.5 * tau), at(tau)
    k = tau / 6.0
    x = s.x + k * (v0 * math.cos(y0) + 4.0 * v1 * math.cos(y1) + v2 * math.cos(y2))
    y = s.y + k * (v0 * math.sin(y0) + 4.0 * v1 * math.sin(y1) + v2 * math.sin(y2))
    dist = s.dist + s.v * tau + 0.5 * s.a * tau * tau + jv * tau ** 3 / 6.0
    return Unicycle(s.t + tau, x, y, y2, dist, v2, s.a + jv * tau,
                    s.omega + s.alpha * tau + 0.5 * jw * tau * tau, s.alpha + jw * tau)


class TwistSegment:
    """From `start`: the limiters follow the command (v, omega) until `stop_at`, then (0, 0):
    decelerate within the limits and hold. Integrated lazily on the grid of H."""

    def __init__(self, start: Unicycle, command: tuple[float, float], stop_at: float,
                 limits: Limits) -> None:
        self.command, self.stop_at = command, stop_at
        self._axes = (limits.axis(0), limits.axis(1))
        self._grid = [start]
        self._jerks: list[tuple[float, float]] = []

    def _jerk(self, s: Unicycle) -> tuple[float, float]:
        v, w = self.command if s.t < self.stop_at else (0.0, 0.0)
        return self._axes[0].jerk(s.v, s.a, v), self._axes[1].jerk(s.omega, s.alpha, w)

    def at(self, t: float) -> Unicycle:
        grid = self._grid
        k = max(0, int((t - grid[0].t) / H))
        if k >= len(grid) - 1 and grid[-1].t >= self.stop_at and _at_rest(grid[-1]):
            return grid[-1]._replace(t=t)  # stopped: hold
        while len(grid) <= k + 1:
            jerk = self._jerk(grid[-1])
            self._jerks.append(jerk)
            grid.append(_settle(drive(grid[-1], *jerk, H)))
        if k > 2 * HISTORY:
            del grid[:k - HISTORY], self._jerks[:k - HISTORY]
            k = HISTORY
        base = grid[k]
        return drive(base, *self._jerks[k], t - base.t)


def _at_rest(s: Unicycle) -> bool:
    return s.v == 0.0 and s.a == 0.0 and s.omega == 0.0 and s.alpha == 0.0


def _settle(s: Unicycle, eps: float = 1e-9) -> Unicycle:
    """Exactly at rest once the twist is within round-off of zero (a hold stays a hold)."""
    if max(abs(s.v), abs(s.a), abs(s.omega), abs(s.alpha)) < eps:
        return s._replace(v=0.0, a=0.0, omega=0.0, alpha=0.0)
    return s


class PathSegment:
    """The unicycle driving forward along a smooth curve through `points` (a C2 cubic spline
    in chord length, its tangent the heading): untimed, along the arc length at up to
    `speed` within the limits (and omega = curvature x speed within max_velocity[1]), to a
    stop at the end; timed (`times`), by a monotone cubic of the arc length through the poses'
    times (C1: z_d'' may step at a pose), at rest at the last. Holds at the end."""

    def __init__(self, start: Unicycle, points: Array, times: Array | None, speed: float,
                 limits: Limits) -> None:
        self.t0 = start.t
        self.dist0 = start.dist
        self._geometry(np.vstack([[start.x, start.y], points]))
        self._yaw += 2.0 * math.pi * round((start.yaw - self._yaw[0]) / (2.0 * math.pi))
        if times is None:
            self._untimed(max(start.v, 0.0), speed, limits)
        else:
            self._timed(np.concatenate([[start.t], times]), max(start.v, 0.0), limits)

    def _geometry(self, pts: Array) -> None:
        keep = np.ones(len(pts), bool)
        keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
        self._keep = keep
        pts = pts[keep]
        if len(pts) < 2:
            pts = np.vstack([pts[0], pts[0] + [1e-9, 0.0]])  # a path to where it already is
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        samples = int(min(max(200, chord[-1] / 0.002), 200_000))
        u = np.linspace(0.0, chord[-1], samples)
        if len(pts) == 2:
            direction = (pts[1] - pts[0]) / chord[-1]
            p = pts[0] + u[:, None] * direction
            d1 = np.tile(direction, (samples, 1))
            d2 = np.zeros_like(d1)
        else:
            from scipy.interpolate import CubicSpline  # 0.3 s to import: only when needed

            spline = CubicSpline(chord, pts, bc_type="natural")
            p, d1, d2 = spline(u), spline(u, 1), spline(u, 2)
        speed_u = np.linalg.norm(d1, axis=1)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(u))])
        self.length = float(s[-1])
        self._s, self._p = s, p
        self._yaw = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
        self._kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(speed_u, 1e-12) ** 3
        self._dkappa = np.gradient(self._kappa, s) if samples > 2 else np.zeros(samples)
        self._knot_s = np.interp(chord, u, s)

    def _untimed(self, v0: float, speed: float, limits: Limits) -> None:
        lin = limits.axis(0)
        v_lim = np.minimum(min(speed, lin.v_max),
                           limits.max_velocity[1] / np.maximum(np.abs(self._kappa), 1e-12))
        a_dec = 0.5 * lin.a_max  # braking with margin for the jerk limit
        back = v_lim.copy()
        back[-1] = 0.0
        ds = np.diff(self._s)
        for i in range(len(back) - 2, -1, -1):
            back[i] = min(back[i], math.sqrt(back[i + 1] ** 2 + 2.0 * a_dec * ds[i]))
        lead = lin.a_max / lin.j_max  # the time the jerk limit needs to change the acceleration
        s, v, a = 0.0, v0, 0.0
        ts, ss, vs, as_, js = [0.0], [s], [v], [a], []
        end = self.length
        h = H_PATH
        for _ in range(int(3600.0 / h)):
            ahead = min(s + v * lead, end)
            target = float(np.interp(ahead, self._s, back))
            if end - s < 1e-6 or (target == 0.0 and v <= 0.0):
                break
            j = lin.jerk(v, a, target, h)
            s_new = s + v * h + 0.5 * a * h * h + j * h ** 3 / 6.0
            v_new = v + a * h + 0.5 * j * h * h
            a_new = a + j * h
            if v_new <= 0.0 and s_new > s:  # stopped short of the end: the remaining creep
                j = -a / h  # ends here (braking margin)
                v_new, a_new = 0.0, 0.0
                s_new = s + 0.5 * v * h
            js.append(j)
            s, v, a = min(s_new, end), max(v_new, 0.0), a_new
            ts.append(ts[-1] + h)
            ss.append(s)
            vs.append(v)
            as_.append(a)
        js.append(0.0)
        self._profile = (np.array(ts), np.array(ss), np.array(vs), np.array(as_), np.array(js))
        self._timed_s: Any = None

    def _timed(self, times: Array, v0: float, limits: Limits) -> None:
        rel = times[self._keep] - times[0]  # the times of the distinct points
        if len(rel) < 2:  # every pose is where the reference already is: hold there
            self._untimed(0.0, 0.0, limits)
            return
        if (np.diff(rel) <= 0.0).any():
            raise InputError("pose stamps must increase")
        s_knots = self._knot_s
        speed = np.diff(s_knots) / np.diff(rel)
        if speed.max() > limits.max_velocity[0] * (1.0 + 1e-9):
            raise InputError(f"the poses' stamps ask for {speed.max():.3g} m/s, more than "
                             f"reference.max_velocity {limits.max_velocity[0]:g}")
        from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

        slopes = PchipInterpolator(rel, s_knots).derivative()(rel)
        slopes[0] = min(v0, 3.0 * speed[0])  # continues the current speed (monotone still)
        slopes[-1] = 0.0  # at rest at the last pose
        self._timed_s = CubicHermiteSpline(rel, s_knots, slopes, extrapolate=False)
        self._timed_end = float(rel[-1])

    def _arc(self, t: float) -> tuple[float, float, float]:
        """(s, s', s'') at t."""
        tau = t - self.t0
        if self._timed_s is not None:
            if tau >= self._timed_end:
                return self.length, 0.0, 0.0
            tau = max(tau, 0.0)
            f = self._timed_s
            return float(f(tau)), float(f(tau, 1)), float(f(tau, 2))
        ts, ss, vs, as_, js = self._profile
        k = min(max(int(tau / H_PATH), 0), len(ts) - 1)
        if k == len(ts) - 1:
            return float(ss[-1]), 0.0, 0.0
        d = tau - ts[k]
        j = js[k]
        return (float(ss[k] + vs[k] * d + 0.5 * as_[k] * d * d + j * d ** 3 / 6.0),
                float(vs[k] + as_[k] * d + 0.5 * j * d * d), float(as_[k] + j * d))

    def at(self, t: float) -> Unicycle:
        s, v, a = self._arc(t)
        sv = self._s
        x = float(np.interp(s, sv, self._p[:, 0]))
        y = float(np.interp(s, sv, self._p[:, 1]))
        kappa = float(np.interp(s, sv, self._kappa))
        dkappa = float(np.interp(s, sv, self._dkappa))
        return Unicycle(t, x, y, float(np.interp(s, sv, self._yaw)), self.dist0 + s, v, a,
                        kappa * v, dkappa * v * v + kappa * a)

    @property
    def end_time(self) -> float:
        if self._timed_s is not None:
            return self.t0 + self._timed_end
        return self.t0 + float(self._profile[0][-1])


OutputMap = Callable[[Unicycle], ReferenceSample]


def output_map(system: NonholonomicSystem, start_q: Array) -> OutputMap:
    """z_d, z_d', z_d'' of the unicycle for `system`'s outputs: the look-ahead point
    p + b [cos yaw, sin yaw], or the wheel angles (z(q0) + W^-1 [dist, yaw - yaw0]);
    ConfigError for outputs a pose cannot give (the paper's [y, theta])."""
    if isinstance(system, LookaheadPoint):
        b = system.b

        def lookahead(u: Unicycle) -> ReferenceSample:
            c, s = math.cos(u.yaw), math.sin(u.yaw)
            w2 = u.omega * u.omega
            return ReferenceSample(
                np.array([u.x + b * c, u.y + b * s]),
                np.array([u.v * c - b * u.omega * s, u.v * s + b * u.omega * c]),
                np.array([u.a * c - u.v * u.omega * s - b * u.alpha * s - b * w2 * c,
                          u.a * s + u.v * u.omega * c + b * u.alpha * c - b * w2 * s]))
        return lookahead
    w = system.twist_map()
    if w is not None and system.output == "wheels":
        w_inv = np.linalg.inv(w)
        z0 = np.asarray(system.z(start_q), float)
        yaw0 = system.planar_pose(start_q)[2]

        def wheels(u: Unicycle) -> ReferenceSample:
            return ReferenceSample(z0 + w_inv @ [u.dist, u.yaw - yaw0], w_inv @ [u.v, u.omega],
                                   w_inv @ [u.a, u.alpha])
        return wheels
    raise ConfigError(f"reference.type navigation (Path and cmd_vel) needs planar outputs "
                      f"(system.output: lookahead) or wheel outputs; {system.name!r} with "
                      f"outputs {list(system.output_names)} cannot follow a pose")


class Blend(NamedTuple):
    """z_d's correction after a splice: per output the quintic Hermite segment from
    (dz, dz', dz'') at t0 to (0, 0, 0) at t1."""

    t0: float
    t1: float
    segment: list[list[float]]

    @classmethod
    def between(cls, old: ReferenceSample, new: ReferenceSample, t0: float, duration: float
                ) -> "Blend":
        p0, v0, a0 = (np.asarray(o, float) - np.asarray(n, float) for o, n in zip(old, new))
        return cls(t0, t0 + duration, [hermite_segment(duration, p, 0.0, v, 0.0, (a, 0.0))
                                       for p, v, a in zip(p0, v0, a0)])

    def __call__(self, t: float) -> ReferenceSample:
        return quintic_sample(self.segment, t - self.t0)


@dataclass(frozen=True)
class NavigationSettings:
    """The reference.* parameters of navigation (`SPECS` below)."""

    limits: Limits = Limits()
    path_speed: float = 0.3
    splice_time: float = 1.0
    cmd_vel_timeout: float = 0.5

    @classmethod
    def from_values(cls, values: Mapping[str, Any], cmd_vel_timeout: float = 0.5
                    ) -> "NavigationSettings":
        r = "reference."
        names = ("max_velocity", "max_acceleration", "max_jerk")
        for name in names:
            if len(values[r + name]) != 2:
                raise ConfigError(f"reference.{name} needs 2 values (linear, angular), got "
                                  f"{values[r + name]}")
        limits = Limits(*(tuple(values[r + k]) for k in names))
        for axis in (0, 1):
            limits.axis(axis)  # checks them
        return cls(limits, values[r + "path_speed"], values[r + "splice_time"],
                   cmd_vel_timeout)


class NavigationReference(Reference):
    """z_d(t) from navigation inputs for `system` (times in s on the reference's clock): holds
    the pose of the robot's state q at `start` until `on_path` or `on_twist`; the latest input
    wins from its time on. Queries may go back up to KEEP_S before the latest input."""

    def __init__(self, system: NonholonomicSystem, settings: NavigationSettings) -> None:
        output_map(system, np.zeros(system.n))  # refuses outputs a pose cannot give, now
        import scipy.interpolate  # noqa: F401 - now (0.3 s), not when the first path arrives
        self.system, self.settings = system, settings
        self.p = system.p
        self._map: OutputMap | None = None
        self._segment: Any = None
        self._blend: Blend | None = None
        self._since = 0.0
        self._before: list[tuple[float, Any, Blend | None]] = []
        """(input time, segment, blend) of the last inputs: z_d before an input's time is
        the reference of before (a window may start a point before the input arrived)."""
        self.inputs = {"paths": 0, "twists": 0}

    @property
    def started(self) -> bool:
        return self._segment is not None

    def start(self, t: float, q: Sequence[float] | Array) -> None:
        """Hold the robot's pose of state q from time t."""
        state = np.asarray(q, float)
        self._map = output_map(self.system, state)
        x, y, yaw = self.system.planar_pose(state)
        self._segment = TwistSegment(Unicycle(t, x, y, yaw, 0.0, 0.0, 0.0, 0.0, 0.0),
                                     (0.0, 0.0), t, self.settings.limits)
        self._blend = None
        self._before = []
        self._since = t

    def _replace(self, t: float, segment: Any, blend: Blend | None) -> None:
        self._before = [b for b in self._before if b[0] > t - KEEP_S]
        self._before.append((self._since, self._segment, self._blend))
        self._segment, self._blend, self._since = segment, blend, t

    def __call__(self, t: float) -> ReferenceSample:
        if self._map is None:
            raise RuntimeError("NavigationReference.start was not called")
        segment, blend = self._segment, self._blend
        if t < self._since:
            for since, old_segment, old_blend in reversed(self._before):
                segment, blend = old_segment, old_blend
                if t >= since:
                    break
        z = self._map(segment.at(t))
        if blend is not None and t < blend.t1:
            dz = blend(max(t, blend.t0))
            z = ReferenceSample(z.zd + dz[0], z.zd_dot + dz[1], z.zd_ddot + dz[2])
        return z

    def on_twist(self, t: float, v: float, omega: float) -> None:
        """A velocity command (body frame, m/s and rad/s) at t: followed within the limits
        until t + cmd_vel_timeout. InputError if not finite or absurd (10x the limit)."""
        lim = self.settings.limits.max_velocity
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise InputError(f"velocity command not finite: ({v}, {omega})")
        if abs(v) > 10.0 * lim[0] or abs(omega) > 10.0 * lim[1]:
            raise InputError(f"velocity command ({v:g} m/s, {omega:g} rad/s) is beyond 10x "
                             f"reference.max_velocity {list(lim)}")
        self._require_started()
        state = self._segment.at(t)
        timeout = self.settings.cmd_vel_timeout
        self._replace(t, TwistSegment(state, (v, omega), t + timeout if timeout > 0
                                      else math.inf, self.settings.limits), self._blend)
        self.inputs["twists"] += 1

    def on_path(self, t: float, points: Sequence[Sequence[float]],
                times: Sequence[float] | None = None) -> PathSegment:
        """A path of positions [x, y] (the axle midpoint's) at t, with the poses' times (None:
        untimed, at path_speed). Spliced: z_d, z_d', z_d'' stay continuous. InputError if
        empty, not finite, timed with times not increasing, all past, or too fast."""
        pts = np.asarray(points, float).reshape(-1, 2) if len(points) else np.zeros((0, 2))
        if not len(pts):
            raise InputError("the path has no pose")
        if not np.isfinite(pts).all():
            raise InputError("a pose of the path is not finite")
        if np.abs(pts).max() > 1e6:
            raise InputError("a pose of the path is more than 1000 km away")
        ts = None
        if times is not None:
            ts = np.asarray(times, float)
            if len(ts) != len(pts) or not np.isfinite(ts).all():
                raise InputError("pose times are not finite")
            if (np.diff(ts) <= 0.0).any():
                raise InputError("pose stamps must increase")
            future = ts > t
            if not future.any():
                raise InputError("every pose of the timed path is in the past")
            pts, ts = pts[future], ts[future]
        self._require_started()
        before = self(t)
        state = self._segment.at(t)
        s = self.settings
        segment = PathSegment(state, pts, ts, s.path_speed, s.limits)
        new = segment.at(t)
        turn = abs(new.yaw - state.yaw)  # the heading the robot must turn through
        duration = max(s.splice_time, 1.875 * turn / s.limits.max_velocity[1])
        self._replace(t, segment, Blend.between(before, self._map(new), t,  # type: ignore[misc]
                                                duration))
        self.inputs["paths"] += 1
        return segment

    def _require_started(self) -> None:
        if self._segment is None:
            raise InputError("no robot state yet: the reference starts at the robot's pose")


_NAV = NavigationSettings()
SPECS = (
    ParamSpec("reference.max_velocity", list(_NAV.limits.max_velocity),
              "navigation: [linear m/s, angular rad/s] limits of the reference's twist"),
    ParamSpec("reference.max_acceleration", list(_NAV.limits.max_acceleration),
              "navigation: [m/s^2, rad/s^2] limits"),
    ParamSpec("reference.max_jerk", list(_NAV.limits.max_jerk),
              "navigation: [m/s^3, rad/s^3] limits"),
    ParamSpec("reference.path_speed", _NAV.path_speed,
              "navigation: speed in m/s along a path without times", min_value=1e-3),
    ParamSpec("reference.splice_time", _NAV.splice_time,
              "navigation: s over which a new path takes over from the old reference",
              min_value=1e-3),
)
"""The navigation reference's limits and splice."""
