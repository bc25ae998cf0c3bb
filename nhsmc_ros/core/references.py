"""Desired output trajectories z_d(t) with z_d' and z_d'' (Assumption 3)."""

from __future__ import annotations

import bisect
import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from .systems import Array
from .errors import ConfigError
from .specs import ParamSpec

KINDS = ("paper", "constant", "sinusoid", "circle", "figure8", "spline", "csv", "navigation")
"""navigation: z_d from Path and velocity commands (core/navigation.py, built by config)."""


class ReferenceSample(NamedTuple):
    zd: Array
    zd_dot: Array
    zd_ddot: Array


class Reference:
    """z_d(t), z_d'(t), z_d''(t) of dimension `p`."""

    p: int = 2

    def __call__(self, t: float) -> ReferenceSample:
        raise NotImplementedError


@dataclass(frozen=True)
class PaperReference(Reference):
    """Section IV: z_d = [2 sin 2t, 2t]."""

    p: int = 2

    def __call__(self, t: float) -> ReferenceSample:
        s, c = math.sin(2.0 * t), math.cos(2.0 * t)
        return ReferenceSample(np.array([2.0 * s, 2.0 * t]), np.array([4.0 * c, 2.0]),
                               np.array([-8.0 * s, 0.0]))


@dataclass(frozen=True)
class ConstantReference(Reference):
    value: tuple[float, ...] = (0.0, 0.0)

    @property
    def p(self) -> int:  # type: ignore[override]
        return len(self.value)

    def __call__(self, t: float) -> ReferenceSample:
        z = np.array(self.value, dtype=float)
        return ReferenceSample(z, np.zeros_like(z), np.zeros_like(z))


@dataclass(frozen=True)
class SinusoidReference(Reference):
    """z_d = offset + amplitude sin(2 pi frequency t + phase), per output (frequency in Hz)."""

    amplitude: tuple[float, ...] = (1.0, 1.0)
    frequency: tuple[float, ...] = (0.1, 0.1)
    phase: tuple[float, ...] = (0.0, 0.0)
    offset: tuple[float, ...] = (0.0, 0.0)

    @property
    def p(self) -> int:  # type: ignore[override]
        return len(self.amplitude)

    def __call__(self, t: float) -> ReferenceSample:
        a = np.array(self.amplitude, float)
        w = 2.0 * math.pi * np.array(self.frequency, float)
        arg = w * t + np.array(self.phase, float)
        sn, cs = np.sin(arg), np.cos(arg)
        return ReferenceSample(np.array(self.offset, float) + a * sn, a * w * cs, -a * w * w * sn)


@dataclass(frozen=True)
class CircleReference(Reference):
    """Circle in the output plane: z_d = center + radius [cos wt, sin wt], w = 2 pi frequency."""

    radius: float = 1.0
    frequency: float = 0.1
    center: tuple[float, float] = (0.0, 0.0)

    def __call__(self, t: float) -> ReferenceSample:
        w = 2.0 * math.pi * self.frequency
        c, s = math.cos(w * t), math.sin(w * t)
        r = self.radius
        return ReferenceSample(np.array([self.center[0] + r * c, self.center[1] + r * s]),
                               np.array([-r * w * s, r * w * c]),
                               np.array([-r * w * w * c, -r * w * w * s]))


@dataclass(frozen=True)
class FigureEightReference(Reference):
    """Lemniscate of Gerono: z_d = center + radius [sin wt, sin wt cos wt]."""

    radius: float = 1.0
    frequency: float = 0.1
    center: tuple[float, float] = (0.0, 0.0)

    def __call__(self, t: float) -> ReferenceSample:
        w = 2.0 * math.pi * self.frequency
        a = self.radius
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        return ReferenceSample(
            np.array([self.center[0] + a * s1, self.center[1] + 0.5 * a * s2]),
            np.array([a * w * c1, a * w * c2]),
            np.array([-a * w * w * s1, -2.0 * a * w * w * s2]))


class SplineReference(Reference):
    """Interpolating spline through timed waypoints; held constant outside [t0, tN].

    degree 5 (C4) with zero end velocity and acceleration by default, or 3 (C2, clamped).
    """

    def __init__(self, times: Sequence[float], waypoints: Array | Sequence[Sequence[float]],
                 degree: int = 5) -> None:
        t = np.asarray(times, float)
        z = np.asarray(waypoints, float)
        if z.ndim == 1:
            z = z.reshape(len(t), -1) if len(t) and z.size % len(t) == 0 else z[:, None]
        if t.ndim != 1 or len(t) < 2 or z.shape[0] != len(t):
            raise ConfigError(f"spline needs >= 2 times and one waypoint row per time "
                             f"(got {len(t)} times, waypoints shape {z.shape})")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
            raise ConfigError("spline times and waypoints must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise ConfigError("spline times must be strictly increasing")
        from scipy.interpolate import CubicSpline, make_interp_spline  # 0.3 s: when needed

        if degree == 5:
            if len(t) < 2:
                raise ConfigError("degree-5 spline needs >= 2 waypoints")
            zeros = [(1, np.zeros(z.shape[1])), (2, np.zeros(z.shape[1]))]
            self._spline = make_interp_spline(t, z, k=5, bc_type=(zeros, zeros))
        elif degree == 3:
            self._spline = CubicSpline(t, z, bc_type="clamped")
        else:
            raise ConfigError(f"spline degree must be 3 or 5, got {degree}")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.p = z.shape[1]

    def __call__(self, t: float) -> ReferenceSample:
        if t <= self.t0 or t >= self.t1:
            tc = self.t0 if t <= self.t0 else self.t1
            zero = np.zeros(self.p)
            return ReferenceSample(np.asarray(self._spline(tc), float), zero, zero.copy())
        return ReferenceSample(np.asarray(self._spline(t), float), np.asarray(self._d1(t), float),
                               np.asarray(self._d2(t), float))


class TabulatedReference(Reference):
    """Samples (t, z_d[, z_d', z_d'']) interpolated by a C2 cubic spline; missing derivatives
    come from the spline of the level below. Outside the table the last value is held."""

    def __init__(self, t: Array, zd: Array, zd_dot: Array | None = None,
                 zd_ddot: Array | None = None) -> None:
        t = np.asarray(t, float)
        zd = np.asarray(zd, float).reshape(len(t), -1)
        if len(t) < 2 or np.any(np.diff(t) <= 0.0):
            raise ConfigError("reference table needs >= 2 rows with strictly increasing t")
        for arr in (t, zd, zd_dot, zd_ddot):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise ConfigError("reference table values must be finite")
        self.p = zd.shape[1]
        from scipy.interpolate import CubicSpline  # 0.3 s to import: only when needed

        self._z = CubicSpline(t, zd)
        self._dz = CubicSpline(t, np.asarray(zd_dot, float).reshape(len(t), -1)) \
            if zd_dot is not None else self._z.derivative(1)
        if zd_ddot is not None:
            self._ddz = CubicSpline(t, np.asarray(zd_ddot, float).reshape(len(t), -1))
        else:
            self._ddz = self._dz.derivative(1)
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.derived = (zd_dot is None, zd_ddot is None)

    def __call__(self, t: float) -> ReferenceSample:
        if t < self.t0 or t > self.t1:
            zero = np.zeros(self.p)
            return ReferenceSample(np.asarray(self._z(min(max(t, self.t0), self.t1)), float),
                                   zero, zero.copy())
        return ReferenceSample(np.asarray(self._z(t), float), np.asarray(self._dz(t), float),
                               np.asarray(self._ddz(t), float))


def load_csv_reference(path: str | Path, output_names: Sequence[str]) -> TabulatedReference:
    """Read a CSV with header `t, <z1>, <z2>, ...` and optional `<zi>_dot`, `<zi>_ddot`."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ConfigError(f"cannot read reference CSV {path}: {exc.strerror}") from None
    if len(rows) < 3:
        raise ConfigError(f"reference CSV {path} needs a header and >= 2 rows")
    header = [h.strip() for h in rows[0]]
    if header[0] != "t":
        raise ConfigError(f"reference CSV {path}: first column must be 't', got {header[0]!r}")
    missing = [n for n in output_names if n not in header]
    if missing:
        raise ConfigError(f"reference CSV {path}: missing column(s) {missing} "
                         f"(header {header})")
    try:
        data = np.array([[float(x) for x in row] for row in rows[1:] if row], dtype=float)
    except ValueError as exc:
        raise ConfigError(f"reference CSV {path}: {exc}") from None
    if data.shape[1] != len(header):
        raise ConfigError(f"reference CSV {path}: rows and header differ in length")
    col = {h: i for i, h in enumerate(header)}

    def cols(suffix: str) -> Array | None:
        names = [f"{n}{suffix}" for n in output_names]
        if all(n in col for n in names):
            return data[:, [col[n] for n in names]]
        return None

    return TabulatedReference(data[:, 0], cols(""), cols("_dot"), cols("_ddot"))  # type: ignore[arg-type]


def make_reference(kind: str, p: int, output_names: Sequence[str] = (), **kw) -> Reference:
    """Build a reference generator by name with its parameters (`SPECS` below)."""
    if kind == "paper":
        if p != 2:
            raise ConfigError("the paper reference has 2 outputs")
        return PaperReference()
    if kind == "constant":
        ref: Reference = ConstantReference(tuple(kw.get("value") or (0.0,) * p))
    elif kind == "sinusoid":
        def vec(name: str, default: float) -> tuple[float, ...]:
            v = kw.get(name)
            if v is None or len(v) == 0:
                return (default,) * p
            return tuple(v) * p if len(v) == 1 else tuple(v)
        ref = SinusoidReference(vec("amplitude", 1.0), vec("frequency", 0.1), vec("phase", 0.0),
                                vec("offset", 0.0))
    elif kind in ("circle", "figure8"):
        if p != 2:
            raise ConfigError(f"the {kind} reference needs 2 outputs, the system has {p}")
        cls = CircleReference if kind == "circle" else FigureEightReference
        center = list(kw.get("center") or (0.0, 0.0))
        if len(center) != 2:
            raise ConfigError(f"the {kind} reference's center is [x, y], not {center}")
        cx, cy = center
        ref = cls(float(kw.get("radius", 1.0)), float(kw.get("frequency", 0.1)),
                  (float(cx), float(cy)))
    elif kind == "spline":
        times = kw.get("times") or []
        pts = np.asarray(kw.get("waypoints") or [], float)
        if len(times) == 0 or pts.size != len(times) * p:
            raise ConfigError(f"spline needs times and {p} waypoint values per time "
                             f"(got {len(times)} times and {pts.size} values)")
        ref = SplineReference(times, pts.reshape(len(times), p), int(kw.get("degree", 5)))
    elif kind == "csv":
        if not kw.get("file"):
            raise ConfigError("csv reference needs a file")
        ref = load_csv_reference(kw["file"], output_names)
    else:
        raise ConfigError(f"unknown reference type {kind!r}; choose one of {KINDS}")
    if ref.p != p:
        raise ConfigError(f"reference has {ref.p} outputs, the system has {p}")
    values = ref(0.0)
    if not all(np.all(np.isfinite(v)) for v in values):
        raise ConfigError("reference parameters give non-finite values")
    return ref


class PointsTrajectory(Reference):
    """A trajectory given as timed points (a JointTrajectory), tracked by interpolation.

    One point is a setpoint (given derivatives, else zero). Several points: quintic Hermite with
    positions, velocities and accelerations; cubic Hermite with positions and velocities; a C2
    cubic spline with positions only. Before the first point the first segment is extrapolated
    for one segment length, then the first point is held; after the last point its positions are
    held with zero derivatives (as joint_trajectory_controller does).
    """

    def __init__(self, times: Array, positions: Array, velocities: Array | None = None,
                 accelerations: Array | None = None) -> None:
        t = np.asarray(times, float).ravel()
        pos = np.asarray(positions, float).reshape(len(t), -1)
        if len(t) == 0:
            raise ConfigError("trajectory has no points")
        if len(t) > 1 and (t[1:] <= t[:-1]).any():
            raise ConfigError("trajectory point times must be strictly increasing")
        self.p = pos.shape[1]
        vel = None if velocities is None else np.asarray(velocities, float).reshape(pos.shape)
        acc = None if accelerations is None else np.asarray(accelerations, float).reshape(
            pos.shape)
        for arr in (t, pos, vel, acc):
            if arr is not None and not np.isfinite(arr).all():
                raise ConfigError("trajectory values must be finite")
        self.t = t
        self.derived = (vel is None, acc is None)
        self._hold = (pos[-1].copy(), np.zeros(self.p))
        self._setpoint: ReferenceSample | None
        if len(t) == 1:
            self._setpoint = ReferenceSample(pos[0], vel[0] if vel is not None else
                                             np.zeros(self.p),
                                             acc[0] if acc is not None else np.zeros(self.p))
            return
        self._setpoint = None
        self._times = t.tolist()
        if vel is None:
            from scipy.interpolate import CubicSpline  # 0.3 s to import: only when needed

            c = CubicSpline(t, pos).c  # (4, N-1, p), highest power first, in (t - t_i)
            coef = np.zeros((len(t) - 1, 6, self.p))
            coef[:, :4] = c[::-1].transpose(1, 0, 2)
            self._coef: list[Any] = coef.transpose(0, 2, 1).tolist()
            self._points = None
        else:
            # Hermite segments are local: each is computed when first evaluated (the
            # controller uses one or two segments of a window before the next one arrives)
            self._coef = [None] * (len(t) - 1)
            self._points = (pos.tolist(), vel.tolist(),
                            None if acc is None else acc.tolist())

    def _segment(self, i: int) -> list[list[float]]:
        """Ascending coefficients in (t - t_i) of segment i, per output."""
        c = self._coef[i]
        if c is None:
            pos, vel, acc = self._points  # type: ignore[misc]
            h = self._times[i + 1] - self._times[i]
            c = self._coef[i] = [
                hermite_segment(h, pos[i][j], pos[i + 1][j], vel[i][j], vel[i + 1][j],
                                 None if acc is None else (acc[i][j], acc[i + 1][j]))
                for j in range(self.p)]
        return c

    def __call__(self, t: float) -> ReferenceSample:
        if self._setpoint is not None:
            return self._setpoint
        times = self._times
        if t >= times[-1]:
            return ReferenceSample(self._hold[0], self._hold[1], self._hold[1].copy())
        i = bisect.bisect_right(times, t) - 1
        if i < 0:
            if times[0] - t > times[1] - times[0]:
                start = np.array([c[0] for c in self._segment(0)])
                return ReferenceSample(start, np.zeros(self.p), np.zeros(self.p))
            i = 0
        return quintic_sample(self._segment(i), t - times[i])


    def samples(self, t: Array) -> tuple[Array, Array]:
        """z_d and z_d' (N, p) at the instants t (N,): `__call__` over an array, with the
        same operations per sample (`window_samples` of this one window)."""
        t = np.asarray(t, float)
        return window_samples([self], np.zeros(len(t), dtype=np.int64), t)


def window_samples(windows: Mapping[int, PointsTrajectory] | Sequence[PointsTrajectory],
                   which: Array, t: Array) -> tuple[Array, Array]:
    """z_d and z_d' (N, p) of sample k from windows[which[k]] at t[k] (KeyError for a window
    `windows` lacks), over many windows at once: `PointsTrajectory.__call__` with the same
    operations per sample."""
    t = np.asarray(t, float)
    used, at = np.unique(np.asarray(which), return_inverse=True)
    ws = [windows[int(u)] for u in used]
    p = ws[0].p if ws else 0
    zd, zd_dot = np.empty((len(t), p)), np.zeros((len(t), p))
    if not len(t):
        return zd, zd_dot
    width = max(len(w.t) for w in ws)
    knots = np.full((len(ws), width), np.inf)
    hold = np.empty((len(ws), p))
    for j, w in enumerate(ws):
        knots[j, :len(w.t)] = w.t
        hold[j] = w._hold[0]
    count = np.array([len(w.t) for w in ws])[at]
    mine = knots[at]
    i = (mine <= t[:, None]).sum(axis=1) - 1
    single = count == 1
    last = mine[np.arange(len(t)), count - 1]
    held = ~single & (t >= last)
    first, second = mine[:, 0], mine[:, 1] if width > 1 else mine[:, 0]
    early = ~single & ~held & (i < 0) & (first - t > second - first)
    inside = ~single & ~held & ~early
    for j in np.unique(at[single]).tolist():
        rows = single & (at == j)
        sp = ws[j]._setpoint
        assert sp is not None
        zd[rows], zd_dot[rows] = sp.zd, sp.zd_dot
    zd[held] = hold[at[held]]
    for j in np.unique(at[early]).tolist():
        zd[early & (at == j)] = [c[0] for c in ws[j]._segment(0)]
    if inside.any():
        seg = np.maximum(i[inside], 0)
        pairs, pair_at = np.unique(at[inside] * width + seg, return_inverse=True)
        coef = np.array([ws[int(k) // width]._segment(int(k) % width) for k in pairs])
        x = (t[inside] - mine[inside][np.arange(len(seg)), seg])[:, None]
        c0, c1, c2, c3, c4, c5 = np.moveaxis(coef[pair_at], 2, 0)
        zd[inside] = ((((c5 * x + c4) * x + c3) * x + c2) * x + c1) * x + c0
        zd_dot[inside] = (((5.0 * c5 * x + 4.0 * c4) * x + 3.0 * c3) * x + 2.0 * c2) * x + c1
    return zd, zd_dot


def quintic_sample(segment: Sequence[Sequence[float]], x: float) -> ReferenceSample:
    """Value, first and second derivative at x of one quintic per output (ascending
    coefficients, as `hermite_segment` gives them)."""
    z, dz, ddz = [], [], []
    for c0, c1, c2, c3, c4, c5 in segment:
        z.append(((((c5 * x + c4) * x + c3) * x + c2) * x + c1) * x + c0)
        dz.append((((5.0 * c5 * x + 4.0 * c4) * x + 3.0 * c3) * x + 2.0 * c2) * x + c1)
        ddz.append(((20.0 * c5 * x + 12.0 * c4) * x + 6.0 * c3) * x + 2.0 * c2)
    return ReferenceSample(np.array(z), np.array(dz), np.array(ddz))


def hermite_segment(h: float, p0: float, p1: float, v0: float, v1: float,
                     acc: tuple[float, float] | None) -> list[float]:
    """Ascending coefficients of the quintic Hermite interpolant on one segment of length h
    (the cubic one without accelerations)."""
    if acc is None:
        dp = p1 - p0
        return [p0, v0, (3.0 * dp - (2.0 * v0 + v1) * h) / h ** 2,
                (-2.0 * dp + (v0 + v1) * h) / h ** 3, 0.0, 0.0]
    a0, a1 = acc
    dp = p1 - p0 - v0 * h - 0.5 * a0 * h ** 2
    dv = v1 - v0 - a0 * h
    da = a1 - a0
    return [p0, v0, 0.5 * a0, (10.0 * dp - 4.0 * dv * h + 0.5 * da * h ** 2) / h ** 3,
            (-15.0 * dp + 7.0 * dv * h - da * h ** 2) / h ** 4,
            (6.0 * dp - 3.0 * dv * h + 0.5 * da * h ** 2) / h ** 5]


SPECS = (
    ParamSpec("reference.type", "paper", "z_d generator", KINDS),
    ParamSpec("reference.value", [], "constant: z_d (p values)"),
    ParamSpec("reference.amplitude", [], "sinusoid: amplitude per output (1 or p values)"),
    ParamSpec("reference.frequency", [0.1], "sinusoid/circle/figure8: frequency in Hz"),
    ParamSpec("reference.phase", [], "sinusoid: phase per output in rad"),
    ParamSpec("reference.offset", [], "sinusoid: offset per output"),
    ParamSpec("reference.radius", 1.0, "circle/figure8: radius"),
    ParamSpec("reference.center", [0.0, 0.0], "circle/figure8: center"),
    ParamSpec("reference.times", [], "spline: waypoint times in s"),
    ParamSpec("reference.waypoints", [], "spline: row-major waypoints (p per time)"),
    ParamSpec("reference.degree", 5, "spline degree: 5 (C4) or 3 (C2)"),
    ParamSpec("reference.file", "", "csv: file with columns t, z..., [z_dot...], [z_ddot...]"),
)
"""reference.*: z_d (the navigation ones: core/navigation.py)."""
