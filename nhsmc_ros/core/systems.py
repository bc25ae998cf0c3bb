"""Nonholonomic mechanical systems of the class (1)-(2) of the paper.

A system supplies M(q), C(q, q'), G(q), E(q), A(q), a null-space basis R(q) with A R = 0 (4)
and its derivative, the outputs z(q) with q' = R(q) z' (5), and a *regular* velocity basis
S(q) (A S = 0, full rank everywhere) in which the plant is integrated.

The built-in robots compute each of these once for one state or for N at once: q of shape (n,)
gives vectors (k,) and matrices (a, b); q of shape (n, N) gives rows (k, N) and a leading batch
axis (N, a, b), with parameters that are floats or (N,) arrays (`stack`). A node is N = 1, a
batch of scenarios (core/batch.py) N > 1; a system of a user's own that handles only (n,)
runs one robot at a time (its `batch_axis` false: the batch runs it alone).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Sequence, cast

import numpy as np

from .arrays import Array
from .errors import ConfigError, ParameterError
from .metrics import BlockSum, PlanarMetrics
from .specs import ParamSpec


def _zeros(q: Array, a: int, b: int) -> Array:
    """An (a, b) matrix of zeros for one state q (n,), (N, a, b) for N states (n, N)."""
    return np.zeros(np.shape(q)[1:] + (a, b))


def _matrix(q: Array, rows: Sequence[Sequence[Any]]) -> Array:
    """The matrix of `rows` (entries floats, or (N,) rows over the runs) for one state q (n,),
    or (N, a, b) for N states (n, N)."""
    if np.ndim(q) == 1:
        return np.array(rows, dtype=float)
    out = np.empty((np.shape(q)[1], len(rows), len(rows[0])))
    for i, row in enumerate(rows):
        for j, value in enumerate(row):
            out[:, i, j] = value
    return out


def tr(m: Array) -> Array:
    """The transpose of a matrix or of each matrix of a batch."""
    return np.swapaxes(m, -1, -2)


def mv(m: Array, v: Array) -> Array:
    """Matrix times vector: (a, b) @ (b,), or per run (N, a, b) @ (b, N) -> (a, N) (the
    vectors made contiguous first, so that every N gives the same products)."""
    if np.ndim(v) == 1 or np.ndim(m) == 2:
        return m @ v
    return np.matmul(m, np.ascontiguousarray(v.T)[:, :, None])[:, :, 0].T


def solve(a: Array, b: Array) -> Array:
    """x with a x = b, for one system or per run ((N, k, k), (k, N)). A regular 2 x 2 (the
    diffdrive's reduced mass matrix, its Ebar) in closed form, the same operations for one
    run and for N: numpy's solve costs about 25 us a call, four calls per plant step."""
    if a.shape[-2:] == (2, 2):
        x = _solve_2x2(a, b)
        if x is not None:
            return x
    if np.ndim(b) == 1 or np.ndim(a) == 2:
        return np.linalg.solve(a, b)
    return np.linalg.solve(a, b.T[:, :, None])[:, :, 0].T


def _solve_2x2(a: Array, b: Array) -> Array | None:
    """Cramer's rule for a 2 x 2 system (one, or N stacked); None if a determinant is zero
    or not finite (LAPACK then says what it says). One system in Python floats: numpy's 0-d
    arithmetic cost 70 us more per plant step."""
    if np.ndim(a) == 2 and np.ndim(b) == 1:
        (a00, a01), (a10, a11) = a.tolist()
        det = a00 * a11 - a01 * a10
        if det == 0.0 or not math.isfinite(det):
            return None
        b0, b1 = b.tolist()
        return np.array([(a11 * b0 - a01 * b1) / det, (a00 * b1 - a10 * b0) / det])
    a00, a01, a10, a11 = a[..., 0, 0], a[..., 0, 1], a[..., 1, 0], a[..., 1, 1]
    det = a00 * a11 - a01 * a10
    if not np.all(np.isfinite(det) & (det != 0.0)):
        return None
    return np.array([(a11 * b[0] - a01 * b[1]) / det, (a00 * b[1] - a10 * b[0]) / det])


class NonholonomicSystem(ABC):
    """Interface of the general class: M q'' + C q' + G + d = E tau + A^T lambda, A q' = 0."""

    name: str = "system"
    coordinate_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    actuator_names: tuple[str, ...] = ()
    output: str = "native"
    """Which outputs z this system tracks (`system.output`)."""
    outputs: ClassVar[tuple[str, ...]] = ("native",)
    """The choices of `system.output` (the first is the system's own z)."""
    lookahead_default: ClassVar[float] = 0.1
    """Default look-ahead distance b in m (`system.lookahead_distance`)."""
    planar_outputs: bool = False
    """z is a point [x, y] in the plane (odom frame): paths, cross-track errors."""
    run_metrics_path: ClassVar[bool] = False
    """`run_metrics` needs every row of q (else only its first and last: core/batch.py keeps
    no path then)."""
    batch_axis: bool = False
    """Its methods take q of shape (n, N) too (the built-in robots do; `stack` needs it)."""
    parameter_presets: ClassVar[dict[str, Any]] = {}
    """Defaults of other parameters that differ for this system (its reference, its gains)."""

    @property
    def n(self) -> int:
        return len(self.coordinate_names)

    @property
    def p(self) -> int:
        """Number of outputs n - m."""
        return len(self.output_names)

    @property
    def m(self) -> int:
        return self.n - self.p

    @property
    def r(self) -> int:
        return len(self.actuator_names)

    @abstractmethod
    def M(self, q: Array) -> Array: ...

    @abstractmethod
    def C(self, q: Array, qd: Array) -> Array:
        """Coriolis matrix chosen so that M' - 2C is skew-symmetric (Property 2)."""

    def G(self, q: Array) -> Array:
        return np.zeros(np.shape(q))

    @abstractmethod
    def E(self, q: Array) -> Array: ...

    @abstractmethod
    def A(self, q: Array) -> Array: ...

    def A_dot(self, q: Array, qd: Array) -> Array:
        """Time derivative of A(q) along q' (central difference unless overridden)."""
        return _directional_derivative(self.A, q, qd)

    @abstractmethod
    def R(self, q: Array) -> Array:
        """Null-space basis of (4) matching the outputs: q' = R(q) z'."""

    def R_dot(self, q: Array, qd: Array) -> Array:
        return _directional_derivative(self.R, q, qd)

    @abstractmethod
    def z(self, q: Array) -> Array:
        """Outputs z(q) of (7)."""

    @abstractmethod
    def z_dot(self, q: Array, qd: Array) -> Array: ...

    def S(self, q: Array) -> Array:
        """Regular velocity basis for integration (A S = 0, rank n - m for all q)."""
        return self.R(q)

    def S_dot(self, q: Array, qd: Array) -> Array:
        return _directional_derivative(self.S, q, qd)

    def nu_dot(self, q: Array, nu: Array, force: Array) -> Array:
        """nu' of the reduced form of (1)-(2), q' = S nu: (S^T M S) nu' = S^T (force -
        (M S' + C S) nu), with `force` = E tau - G - d."""
        S = self.S(q)
        return self.reduced_nu_dot(q, S, self.S_dot(q, mv(S, nu)), nu, force)

    def reduced_nu_dot(self, q: Array, S: Array, S_dot: Array, nu: Array, force: Array
                       ) -> Array:
        """nu' with S(q) and S'(q, q') given (the plant has them already)."""
        M = self.M(q)
        St = tr(S)
        return solve(St @ M @ S, mv(St, force - mv(M @ S_dot + self.C(q, mv(S, nu)) @ S, nu)))

    def acceleration(self, q: Array, qd: Array, tau: Array) -> Array:
        """q'' = S nu' + S' nu of (1)-(2) under tau without disturbance, q' first projected
        onto A q' = 0 (least squares in S); one state."""
        S = self.S(q)
        nu = solve(S.T @ S, S.T @ qd)
        S_dot = self.S_dot(q, S @ nu)
        return S @ self.reduced_nu_dot(q, S, S_dot, nu, self.E(q) @ tau - self.G(q)) \
            + S_dot @ nu

    def Ebar(self, q: Array) -> Array:
        """Ebar = R^T E of (12)."""
        return tr(self.R(q)) @ self.E(q)

    def solve_input(self, q: Array, u: Array) -> Array:
        """tau with Ebar(q) tau = u: exact solve when r = n - m, minimum-norm for r > n - m."""
        ebar = self.Ebar(q)
        if ebar.shape[-2] == ebar.shape[-1]:
            return solve(ebar, u)
        if np.ndim(u) == 1:
            return np.linalg.lstsq(ebar, u, rcond=None)[0]
        return mv(np.linalg.pinv(ebar), u)

    def Mbar(self, q: Array) -> Array:
        R = self.R(q)
        return tr(R) @ self.M(q) @ R

    def output_inertia(self, runs: int = 1) -> float | Array:
        """mu = det(Mbar(0))^(1/p), the geometric mean of the output inertia's eigenvalues at
        q = 0 (one per stacked system, (N,), when `runs` > 1): what `controller.gain_units:
        acceleration` multiplies u by. The shipped robots' Mbar keeps its eigenvalues at every
        heading and wheel angle, except the wmr's paper outputs (y's grows as 1 / cos^2
        theta): there mu is the least over q."""
        mbar = self.Mbar(np.zeros((self.n, runs)) if runs > 1 else np.zeros(self.n))
        eig = np.linalg.eigvalsh(mbar)
        mu = np.exp(np.log(eig).mean(axis=-1))
        return float(mu) if runs == 1 else mu

    def Cbar(self, q: Array, qd: Array) -> Array:
        """Cbar = R^T C1 with C1 = M R' + C R (6), (12)."""
        R = self.R(q)
        return tr(R) @ (self.M(q) @ self.R_dot(q, qd) + self.C(q, qd) @ R)

    def reduced_dynamics(self, q: Array, qd: Array, a: Array, w: Array) -> Array:
        """Mbar a + Cbar w + R^T G: the terms of the reduced dynamics (11)-(12) a model-based
        law needs."""
        return mv(self.Mbar(q), a) + mv(self.Cbar(q, qd), w) + mv(tr(self.R(q)), self.G(q))

    def singular(self, q: Array) -> bool:
        """True where R(q) (hence Assumption 1 in these coordinates) is not defined."""
        return False

    def pose_rows(self, q: Array) -> tuple[Array, Array, Array]:
        """(x, y, yaw) of the body frame (REP-103, x forward), of one state or per run."""
        return q[0], q[1], q[2]

    def planar_pose(self, q: Array) -> tuple[float, float, float]:
        """(x, y, yaw) of the body frame, REP-103 (x forward), for odometry."""
        x, y, yaw = self.pose_rows(q)
        return float(x), float(y), float(yaw)

    def run_metrics(self, t: Array, q: Array, zd: Array, zd_dot: Array, settle_s: float
                    ) -> dict[str, Any]:
        """Metrics particular to this system of a run (the per-system hook of the metrics):
        one chunk of `run_metrics_stream`."""
        acc = self.run_metrics_stream(settle_s)
        acc.add(t, q, zd, zd_dot)
        return acc.result()

    def run_metrics_stream(self, settle_s: float) -> "RunMetricsStream":
        """`run_metrics` accumulated chunk by chunk (t, q (C, n), z_d, z_d' (C, p))."""
        return RunMetricsStream()

    def twist_rows(self, q: Array, qd: Array) -> tuple[Array, Array]:
        """(forward speed, yaw rate) in the body frame, of one state or per run."""
        return np.cos(q[2]) * qd[0] + np.sin(q[2]) * qd[1], qd[2]

    def body_twist(self, q: Array, qd: Array) -> tuple[float, float]:
        """(forward speed, yaw rate) in the body frame."""
        v, w = self.twist_rows(q, qd)
        return float(v), float(w)

    def twist_map(self) -> Array | None:
        """W with (forward speed, yaw rate) = W nu for q' = S(q) nu, constant; None when the
        system is not a planar robot whose planar_pose (x, y) moves only along its heading
        (then it has no look-ahead output)."""
        return None

    def pose_coordinates(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """The first three coordinates of q at the planar pose (x, y, yaw): planar_pose's
        inverse."""
        return x, y, yaw

    def from_robot(self, pose: tuple[float, float, float], twist: tuple[float, float],
                   wheel_angles: Sequence[float], wheel_rates: Sequence[float]
                   ) -> tuple[list[float], list[float]]:
        """q and q' = S(q) nu of a planar robot (twist_map not None) from its pose (REP-103),
        its body twist (v, omega) and the angles and rates of the wheel coordinates after the
        pose (if it has them: then nu are the wheel rates, else W^-1 (v, omega)); q' then
        satisfies the constraints (2) by construction."""
        q = np.array([*self.pose_coordinates(*pose), *wheel_angles], dtype=float)
        if len(q) != self.n:
            raise ValueError(f"{len(q)} coordinates for system {self.name!r} ({self.n})")
        w = self.twist_map()
        assert w is not None, "from_robot: not a planar robot"
        nu = (np.asarray(wheel_rates, dtype=float) if len(wheel_angles)
              else np.linalg.solve(w, np.asarray(twist, dtype=float)))
        return q.tolist(), (self.S(q) @ nu).tolist()


def _directional_derivative(f, q: Array, qd: Array, h: float = 1e-6) -> Array:
    return (f(q + h * qd) - f(q - h * qd)) / (2.0 * h)


@dataclass(frozen=True)
class WheeledMobileRobot(NonholonomicSystem):
    """The simplified wheeled mobile robot of Section IV, q = [x, y, theta], z = [y, theta].

    m x'' = lambda cos(theta) - (tau1 + tau2) sin(theta) / P, m y'' = lambda sin(theta) +
    (tau1 + tau2) cos(theta) / P, I theta'' = L (tau1 - tau2) / P; constraint
    x' cos(theta) + y' sin(theta) = 0. R(q) is singular at theta = +-pi/2
    (docs/paper-notes.md), so the plant integrates in S = [[-sin, 0], [cos, 0], [0, 1]] and tau
    uses the closed form of Ebar^-1, finite everywhere.
    """

    mass: float = 0.5
    inertia: float = 0.5
    half_axle: float = 1.0
    wheel_radius: float = 1.0

    name = "wmr"
    batch_axis = True
    coordinate_names = ("x", "y", "theta")
    output_names = ("y", "theta")
    actuator_names = ("wheel_1", "wheel_2")
    output = "paper"
    outputs = ("paper", "lookahead")
    lookahead_default = 0.5

    def __post_init__(self) -> None:
        _require_positive(self, ("mass", "inertia", "half_axle", "wheel_radius"))

    def M(self, q: Array) -> Array:
        m, i = self.mass, self.inertia
        return _matrix(q, [[m, 0.0, 0.0], [0.0, m, 0.0], [0.0, 0.0, i]])

    def C(self, q: Array, qd: Array) -> Array:
        return _zeros(q, 3, 3)

    def E(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        P, L = self.wheel_radius, self.half_axle
        return _matrix(q, [[-s / P, -s / P], [c / P, c / P], [L / P, -L / P]])

    def A(self, q: Array) -> Array:
        return _matrix(q, [[np.cos(q[2]), np.sin(q[2]), 0.0]])

    def A_dot(self, q: Array, qd: Array) -> Array:
        return _matrix(q, [[-np.sin(q[2]) * qd[2], np.cos(q[2]) * qd[2], 0.0]])

    def R(self, q: Array) -> Array:
        return _matrix(q, [[-np.tan(q[2]), 0.0], [1.0, 0.0], [0.0, 1.0]])

    def R_dot(self, q: Array, qd: Array) -> Array:
        c = np.cos(q[2])
        return _matrix(q, [[-qd[2] / (c * c), 0.0], [0.0, 0.0], [0.0, 0.0]])

    def z(self, q: Array) -> Array:
        return np.array(q[1:3], dtype=float)

    def z_dot(self, q: Array, qd: Array) -> Array:
        return np.array(qd[1:3], dtype=float)

    def S(self, q: Array) -> Array:
        return _matrix(q, [[-np.sin(q[2]), 0.0], [np.cos(q[2]), 0.0], [0.0, 1.0]])

    def S_dot(self, q: Array, qd: Array) -> Array:
        w = qd[2]
        return _matrix(q, [[-np.cos(q[2]) * w, 0.0], [-np.sin(q[2]) * w, 0.0], [0.0, 0.0]])

    def Ebar(self, q: Array) -> Array:
        c = np.cos(q[2])
        P, L = self.wheel_radius, self.half_axle
        return _matrix(q, [[1.0 / (P * c), 1.0 / (P * c)], [L / P, -L / P]])

    def solve_input(self, q: Array, u: Array) -> Array:
        """Closed form of Ebar^-1 u, finite at theta = +-pi/2 (docs/paper-notes.md)."""
        a = 0.5 * self.wheel_radius * np.cos(q[2]) * u[0]
        b = 0.5 * self.wheel_radius / self.half_axle * u[1]
        return np.array([a + b, a - b])

    def singular(self, q: Array) -> bool:
        return abs(math.cos(q[2])) < 1e-9

    def pose_rows(self, q: Array) -> tuple[Array, Array, Array]:
        """The robot drives along (-sin theta, cos theta): body yaw = theta + pi/2 (REP-103)."""
        return q[0], q[1], q[2] + 0.5 * math.pi

    def pose_coordinates(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        return x, y, yaw - 0.5 * math.pi

    def twist_rows(self, q: Array, qd: Array) -> tuple[Array, Array]:
        return -np.sin(q[2]) * qd[0] + np.cos(q[2]) * qd[1], qd[2]

    def twist_map(self) -> Array:
        return np.eye(2)  # S's coordinates are (forward speed, theta')

    def run_metrics_stream(self, settle_s: float) -> "RunMetricsStream":
        return _XDrift()


@dataclass(frozen=True)
class DifferentialDriveRobot(NonholonomicSystem):
    """Differential-drive robot with wheel angles (Sarkar, Yun and Kumar 1994).

    q = [x, y, theta, phi_r, phi_l]: (x, y) the axle midpoint, theta the heading (REP-103: x
    forward), phi the wheel angles. Three constraints: no side slip
    -x' sin + y' cos = 0 and rolling x' cos + y' sin +- b theta' - r phi' = 0. The centre of mass
    lies `com_offset` ahead of the axle, which gives the Coriolis terms. As in that literature the
    outputs are the wheel angles, z = [phi_r, phi_l], so R(q) = S(q) is regular everywhere and
    Ebar = I (Assumption 1 holds for every q).
    """

    mass: float = 10.0
    inertia: float = 0.5
    wheel_mass: float = 0.5
    wheel_inertia: float = 0.005
    wheel_inertia_diameter: float = 0.0025
    half_axle: float = 0.2
    wheel_radius: float = 0.05
    com_offset: float = 0.05

    name = "diffdrive"
    batch_axis = True
    parameter_presets: ClassVar[dict[str, Any]] = {
        "reference.type": "sinusoid",
        "reference.amplitude": [6.0, 3.0],
        "reference.frequency": [0.25, 0.25],
        "controller.smc.k": [5.0, 5.0],
        "controller.smc.switching": "saturation",
        "controller.smc.boundary_layer": 0.5,
        "controller.smc.eps_mode": "constant",
        "controller.smc.eps0": 2.0,
        "controller.torque_limit": [20.0, 20.0],
        "controller.super_twisting.k1": [0.37, 0.37],
        "controller.super_twisting.k2": [2.9, 2.9],
    }
    """Its defaults that differ from the spec defaults (the Section IV values)."""
    parameter_docs: ClassVar[dict[str, str]] = {
        "mass": "chassis mass in kg, without the wheels (the robot's is mass + 2 wheel_mass)",
        "inertia": "chassis yaw inertia in kg m^2 about its own centre of mass, without the "
                   "wheels",
        "com_offset": "m from the axle midpoint forward to the chassis's centre of mass",
        "wheel_mass": "mass of one wheel in kg",
        "wheel_inertia": "inertia of one wheel about its axle in kg m^2",
        "wheel_inertia_diameter": "inertia of one wheel about a diameter in kg m^2",
        "half_axle": "half the distance between the wheels in m",
        "wheel_radius": "wheel radius in m",
    }
    coordinate_names = ("x", "y", "theta", "phi_r", "phi_l")
    output_names = ("phi_r", "phi_l")
    actuator_names = ("wheel_right", "wheel_left")
    output = "wheels"
    outputs = ("wheels", "lookahead")
    lookahead_default = 0.1

    def __post_init__(self) -> None:
        _require_positive(
            self,
            ("mass", "inertia", "wheel_mass", "wheel_inertia", "wheel_inertia_diameter",
             "half_axle", "wheel_radius"),
        )
        if not math.isfinite(self.com_offset):
            raise ParameterError("com_offset", "must be finite")

    @property
    def total_mass(self) -> float:
        return self.mass + 2.0 * self.wheel_mass

    @property
    def total_inertia(self) -> float:
        b, d = self.half_axle, self.com_offset
        return (self.inertia + self.mass * d * d + 2.0 * self.wheel_mass * b * b
                + 2.0 * self.wheel_inertia_diameter)

    def M(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        md = self.mass * self.com_offset
        mt, it, iw = self.total_mass, self.total_inertia, self.wheel_inertia
        return _matrix(q, [
            [mt, 0.0, -md * s, 0.0, 0.0],
            [0.0, mt, md * c, 0.0, 0.0],
            [-md * s, md * c, it, 0.0, 0.0],
            [0.0, 0.0, 0.0, iw, 0.0],
            [0.0, 0.0, 0.0, 0.0, iw],
        ])

    def C(self, q: Array, qd: Array) -> Array:
        md_w = self.mass * self.com_offset * qd[2]
        out = _zeros(q, 5, 5)
        out[..., 0, 2] = -md_w * np.cos(q[2])
        out[..., 1, 2] = -md_w * np.sin(q[2])
        return out

    def E(self, q: Array) -> Array:
        out = _zeros(q, 5, 2)
        out[..., 3, 0] = out[..., 4, 1] = 1.0
        return out

    def A(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        b, r = self.half_axle, self.wheel_radius
        return _matrix(q, [
            [-s, c, 0.0, 0.0, 0.0],
            [c, s, b, -r, 0.0],
            [c, s, -b, 0.0, -r],
        ])

    def A_dot(self, q: Array, qd: Array) -> Array:
        s, c, w = np.sin(q[2]), np.cos(q[2]), qd[2]
        return _matrix(q, [[-c * w, -s * w, 0.0, 0.0, 0.0], [-s * w, c * w, 0.0, 0.0, 0.0],
                           [-s * w, c * w, 0.0, 0.0, 0.0]])

    def R(self, q: Array) -> Array:
        s, c = np.sin(q[2]), np.cos(q[2])
        h = 0.5 * self.wheel_radius
        k = h / self.half_axle
        return _matrix(q, [[h * c, h * c], [h * s, h * s], [k, -k], [1.0, 0.0], [0.0, 1.0]])

    def R_dot(self, q: Array, qd: Array) -> Array:
        s, c, w = np.sin(q[2]), np.cos(q[2]), qd[2]
        h = 0.5 * self.wheel_radius
        return _matrix(q, [[-h * s * w, -h * s * w], [h * c * w, h * c * w], [0.0, 0.0],
                           [0.0, 0.0], [0.0, 0.0]])

    def S_dot(self, q: Array, qd: Array) -> Array:
        return self.R_dot(q, qd)

    def z(self, q: Array) -> Array:
        return np.array(q[3:5], dtype=float)

    def z_dot(self, q: Array, qd: Array) -> Array:
        return np.array(qd[3:5], dtype=float)

    def Ebar(self, q: Array) -> Array:
        return _zeros(q, 2, 2) + np.eye(2)

    def solve_input(self, q: Array, u: Array) -> Array:
        return np.array(u, dtype=float)

    def twist_map(self) -> Array:
        h = 0.5 * self.wheel_radius  # S = R: the wheel rates
        k = h / self.half_axle
        w = np.array([[h, h], [k, -k]], dtype=float)
        return np.moveaxis(w, -1, 0) if w.ndim == 3 else w  # stacked: (N, 2, 2)


class LookaheadPoint(NonholonomicSystem):
    """A planar robot of the class with the look-ahead output: z = [x, y] of the point at
    distance b ahead of the axle midpoint along the driving direction,
    z = p + b [cos psi, sin psi] with (p, psi) the planar pose.

    With (v, omega) the body twist, z' = J(psi) [v, omega], J = [[c, -b s], [s, b c]],
    det J = b, so q' = S W^-1 J^-1 z' = R(q) z' (5) with R regular for every q and
    Assumption 1 holds everywhere. Both x and y are regulated; the heading is the internal
    dynamics: driving forward it aligns with the path (stable), driving backwards it is not
    (the robot turns about until it drives forward, a half-turn transient).
    The dynamics are the base system's; only the outputs change.
    """

    output = "lookahead"
    output_names = ("x", "y")
    planar_outputs = True
    run_metrics_path = True

    def __init__(self, base: NonholonomicSystem, distance: float) -> None:
        if not (isinstance(distance, (int, float)) and math.isfinite(distance)
                and distance > 0.0):
            raise ParameterError("lookahead_distance", f"must be a positive finite distance "
                                 f"in m, got {distance!r}")
        w = base.twist_map()
        if w is None or base.p != 2:
            raise ConfigError(f"system {base.name!r} has no look-ahead output")
        self.base, self.b = base, float(distance)
        self.name = base.name
        self.coordinate_names, self.actuator_names = base.coordinate_names, base.actuator_names
        self.batch_axis = base.batch_axis
        self._w_inv = np.linalg.inv(w)

    def __repr__(self) -> str:
        return f"LookaheadPoint({self.base!r}, {self.b!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LookaheadPoint) and (self.base, self.b) == (other.base, other.b)

    def __hash__(self) -> int:
        return hash((self.base, self.b))

    def M(self, q: Array) -> Array:
        return self.base.M(q)

    def C(self, q: Array, qd: Array) -> Array:
        return self.base.C(q, qd)

    def G(self, q: Array) -> Array:
        return self.base.G(q)

    def E(self, q: Array) -> Array:
        return self.base.E(q)

    def A(self, q: Array) -> Array:
        return self.base.A(q)

    def A_dot(self, q: Array, qd: Array) -> Array:
        return self.base.A_dot(q, qd)

    def S(self, q: Array) -> Array:
        return self.base.S(q)

    def S_dot(self, q: Array, qd: Array) -> Array:
        return self.base.S_dot(q, qd)

    def pose_rows(self, q: Array) -> tuple[Array, Array, Array]:
        return self.base.pose_rows(q)

    def pose_coordinates(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        return self.base.pose_coordinates(x, y, yaw)

    def twist_rows(self, q: Array, qd: Array) -> tuple[Array, Array]:
        return self.base.twist_rows(q, qd)

    def twist_map(self) -> Array | None:
        return self.base.twist_map()

    def _j_inv(self, q: Array, yaw: Array) -> Array:
        c, s, b = np.cos(yaw), np.sin(yaw), self.b
        return _matrix(q, [[c, s], [-s / b, c / b]])

    def R(self, q: Array) -> Array:
        return self.base.S(q) @ self._w_inv @ self._j_inv(q, self.pose_rows(q)[2])

    def R_dot(self, q: Array, qd: Array) -> Array:
        yaw = self.pose_rows(q)[2]
        c, s, b = np.cos(yaw), np.sin(yaw), self.b
        omega = self.twist_rows(q, qd)[1]
        j_inv_dot = _matrix(q, [[omega * -s, omega * c], [omega * (-c / b), omega * (-s / b)]])
        return (self.base.S_dot(q, qd) @ self._w_inv @ self._j_inv(q, yaw)
                + self.base.S(q) @ self._w_inv @ j_inv_dot)

    def z(self, q: Array) -> Array:
        x, y, yaw = self.pose_rows(q)
        return np.array([x + self.b * np.cos(yaw), y + self.b * np.sin(yaw)])

    def z_dot(self, q: Array, qd: Array) -> Array:
        yaw = self.pose_rows(q)[2]
        v, omega = self.twist_rows(q, qd)
        c, s, b = np.cos(yaw), np.sin(yaw), self.b
        return np.array([v * c - b * omega * s, v * s + b * omega * c])

    def run_metrics_stream(self, settle_s: float) -> "RunMetricsStream":
        """The planar metrics of the point (metrics.planar_metrics)."""
        return _PointMetrics(self, settle_s)


class RunMetricsStream:
    """A system's own run metrics (`NonholonomicSystem.run_metrics`), chunk by chunk: none."""

    def add(self, t: Array, q: Array, zd: Array, zd_dot: Array) -> None:
        pass

    def result(self) -> dict[str, Any]:
        return {}


class _XDrift(RunMetricsStream):
    """x_drift_end: x(T) - x_d(T), the coordinate z does not track, with x_d' =
    -tan(theta_d) y_d' from the reference kinematics q_d' = R(q_d) z_d' (trapezoidal),
    x_d(0) = x(0)."""

    def __init__(self) -> None:
        self.x0: float | None = None
        self.x_end = 0.0
        self.integral = BlockSum()
        self._prev: tuple[float, float] | None = None

    def add(self, t: Array, q: Array, zd: Array, zd_dot: Array) -> None:
        if not len(t):
            return
        theta_d, y_d_dot = zd[:, 1], zd_dot[:, 0]
        c = np.cos(theta_d)
        c = np.where(np.abs(c) < 1e-12, np.copysign(1e-12, c), c)
        xd_dot = -np.sin(theta_d) / c * y_d_dot
        t = np.asarray(t, float)
        if self._prev is not None:
            t, xd_dot = np.append(self._prev[0], t), np.append(self._prev[1], xd_dot)
        self.integral.add(np.diff(t) * (xd_dot[1:] + xd_dot[:-1]) / 2.0)  # np.trapezoid's
        if self.x0 is None:
            self.x0 = float(q[0, 0])
        self.x_end = float(q[-1, 0])
        self._prev = (float(t[-1]), float(xd_dot[-1]))

    def result(self) -> dict[str, Any]:
        if self.x0 is None:
            return {}
        return {"x_drift_end": self.x_end - (self.x0 + self.integral.value())}


class _PointMetrics(RunMetricsStream):
    def __init__(self, system: "LookaheadPoint", settle_s: float) -> None:
        self.system, self.acc = system, PlanarMetrics(settle_s)

    def add(self, t: Array, q: Array, zd: Array, zd_dot: Array) -> None:
        if not len(t):
            return
        x, y, yaw = (np.asarray(v, float) for v in self.system.base.pose_rows(q.T))
        b = self.system.b
        z = np.column_stack([x + b * np.cos(yaw), y + b * np.sin(yaw)])
        self.acc.add(t, z, zd, zd_dot, yaw)

    def result(self) -> dict[str, Any]:
        return self.acc.result()


def _require_positive(obj: object, fields: tuple[str, ...]) -> None:
    for field in fields:
        value = getattr(obj, field)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ParameterError(field, f"must be a positive finite number, got {value!r}")


def stack(systems: Sequence[NonholonomicSystem]) -> NonholonomicSystem:
    """N systems of one kind (each checked on its own) as one whose parameters are (N,)
    arrays: its methods then take q of shape (n, N), one column per system."""
    first = systems[0]
    if len(systems) == 1:
        return first
    if isinstance(first, LookaheadPoint):
        out = object.__new__(LookaheadPoint)
        base = stack([cast(LookaheadPoint, s).base for s in systems])
        w = base.twist_map()
        assert w is not None, "a look-ahead base is planar"
        out.__dict__.update(first.__dict__, base=base, _w_inv=np.linalg.inv(w),
                            b=np.array([cast(LookaheadPoint, s).b for s in systems]))
        return out
    if not (first.batch_axis and all(type(s) is type(first) for s in systems)):
        raise ConfigError(f"{type(first).__name__} has no batch axis")
    stacked = object.__new__(type(first))
    for f in dataclasses.fields(cast(Any, first)):
        object.__setattr__(stacked, f.name, np.array([getattr(s, f.name) for s in systems],
                                                     float))
    return stacked


SYSTEMS: dict[str, type[NonholonomicSystem]] = {
    "wmr": WheeledMobileRobot,
    "diffdrive": DifferentialDriveRobot,
}


def system_param_specs(kind: str, prefix: str = "system.") -> tuple[ParamSpec, ...]:
    """Physical parameters of a built-in system, with that system's defaults (SI units)."""
    cls = SYSTEMS.get(kind)
    if cls is None:
        raise ConfigError(f"unknown system {kind!r}; choose one of {sorted(SYSTEMS)}")
    units = {"mass": "kg", "inertia": "kg m^2", "wheel_mass": "kg", "wheel_inertia": "kg m^2",
             "wheel_inertia_diameter": "kg m^2", "half_axle": "m", "wheel_radius": "m",
             "com_offset": "m"}
    docs = getattr(cls, "parameter_docs", {})
    fields: tuple[dataclasses.Field, ...] = dataclasses.fields(cast(Any, cls))
    return tuple(ParamSpec(prefix + f.name, float(cast(float, f.default)),
                           f"{kind}: {docs.get(f.name, f'{f.name} in {units[f.name]}')}")
                 for f in fields)


def output_param_specs(kind: str) -> tuple[ParamSpec, ...]:
    """`system.output` (which z the controller tracks) and the look-ahead distance."""
    cls = SYSTEMS[kind]
    return (
        ParamSpec("system.output", cls.outputs[0],
                  f"outputs z: {cls.outputs[0]} (the system's own, {list(cls.output_names)}) or "
                  "lookahead ([x, y] of the point lookahead_distance ahead of the axle)",
                  cls.outputs, read_only=True),
        ParamSpec("system.lookahead_distance", cls.lookahead_default,
                  "look-ahead output: distance b > 0 in m ahead of the axle midpoint",
                  min_value=1e-6, read_only=True),
    )


SYSTEM_TYPE = ParamSpec("system.type", "wmr", "system of the class (fixed at start-up)",
                        tuple(SYSTEMS), read_only=True)


SYSTEM_TYPE = ParamSpec("system.type", "wmr", "system of the class (fixed at start-up)",
                        tuple(SYSTEMS), read_only=True)


def with_output(system: NonholonomicSystem, output: str, lookahead_distance: float
                ) -> NonholonomicSystem:
    """`system` tracking the outputs `output` (one of system.outputs)."""
    if output not in system.outputs:
        raise ParameterError("output", f"must be one of {system.outputs} for {system.name!r}, "
                             f"got {output!r}")
    if output == "lookahead":
        return LookaheadPoint(system, lookahead_distance)
    return system


def make_system(kind: str, **params: float) -> NonholonomicSystem:
    """Build a built-in system by name ('wmr' or 'diffdrive') with physical parameters."""
    try:
        cls = SYSTEMS[kind]
    except KeyError:
        raise ConfigError(f"unknown system {kind!r}; choose one of {sorted(SYSTEMS)}") from None
    known = {f.name for f in dataclasses.fields(cast(Any, cls))}
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"system {kind!r} has no parameter(s) {unknown}; known: {sorted(known)}")
    return cls(**{k: float(v) for k, v in params.items()})
