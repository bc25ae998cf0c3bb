"""Integration of the constrained dynamics (1)-(2) with fixed-step RK4.

Two general forms for any system of the class:
- "reduced": q' = S(q) nu on a regular velocity basis S (A S = 0) and
  (S^T M S) nu' = S^T (E tau - G - d - (M S' + C S) nu); A q' = 0 holds to round-off.
- "constrained": q'' and lambda from [[M, -A^T], [A, 0]] [q''; lambda] = [E tau - C q' - G - d;
  -A' q'], with q' projected back onto A q' = 0 after each step.
The Section IV robot has a scalar fast path ("fast") for the reduced form.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Protocol

import numpy as np

from .disturbances import Disturbance
from .arrays import Vector
from .systems import Array, NonholonomicSystem, WheeledMobileRobot
from .errors import ConfigError

METHODS = ("auto", "reduced", "constrained", "fast")


class PlantProtocol(Protocol):
    """What `simulate` and plant_node use of a plant: `Plant` (the equations integrated) and
    `MujocoPlant` (MuJoCo physics) both are one."""

    system: NonholonomicSystem
    disturbance: Disturbance
    q: Array
    slip_names: tuple[str, ...]

    @property
    def qd(self) -> Array: ...

    def reset(self, q0: Array, qd0: Array) -> None: ...

    def step(self, t: float, dt: float, tau: Vector) -> None:
        """Advance from t to t + dt with tau held (zero-order hold)."""

    def slip(self) -> Array: ...

    def constraint_residual(self) -> float: ...

    def snapshot(self) -> tuple[Any, ...]: ...

    def restore(self, state: tuple[Any, ...]) -> None: ...

    def describe(self) -> str: ...


class Plant:
    """The true robot: state (q, q'), torque held constant over each `step` (zero-order hold)."""

    slip_names: tuple[str, ...] = ()
    """What `slip()` gives: nothing, the constraints are imposed (MujocoPlant's can slip)."""

    def __init__(self, system: NonholonomicSystem, disturbance: Disturbance | None = None,
                 method: str = "auto", substeps: int = 1) -> None:
        if method not in METHODS:
            raise ConfigError(f"plant method must be one of {METHODS}, got {method!r}")
        if method == "auto":
            method = "fast" if isinstance(system, WheeledMobileRobot) else "reduced"
        if method == "fast" and not isinstance(system, WheeledMobileRobot):
            raise ConfigError("the fast plant path exists only for the Section IV robot (wmr)")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ConfigError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.system = system
        self.disturbance = disturbance or Disturbance(system.n)
        if self.disturbance.n != system.n:
            raise ConfigError(f"disturbance has {self.disturbance.n} entries, system has "
                              f"{system.n}")
        self.method = method
        self.substeps = substeps
        self.reset(np.zeros(system.n), np.zeros(system.n))

    def reset(self, q0: Array, qd0: Array) -> None:
        """Set (q, q'); q' must satisfy A(q) q' = 0 (2)."""
        q0, qd0 = initial_vectors(self.system.n, q0, qd0)
        residual = float(np.abs(self.system.A(q0) @ qd0).max())
        if residual > 1e-9 * (1.0 + float(np.abs(qd0).max())):
            raise ConfigError(f"qd0 violates the constraint A(q0) qd0 = 0 (residual "
                              f"{residual:.3g})")
        self.q = q0
        self._nu = np.linalg.lstsq(self.system.S(q0), qd0, rcond=None)[0]
        self._qd = qd0

    def describe(self) -> str:
        """The plant in the log's words."""
        return f"method {self.method}"

    def snapshot(self) -> tuple[Array, Array, Array]:
        """The integrator's state (steps replace its arrays, never change them in place)."""
        return self.q, self._nu, self._qd

    def restore(self, state: tuple[Array, Array, Array]) -> None:
        self.q, self._nu, self._qd = state

    @property
    def qd(self) -> Array:
        if self.method in ("constrained", "fast"):
            return self._qd
        return self.system.S(self.q) @ self._nu

    @property
    def nu(self) -> Array:
        """Velocities in the regular basis S (for the Section IV robot: [v, omega])."""
        if self.method == "constrained":
            return np.linalg.lstsq(self.system.S(self.q), self._qd, rcond=None)[0]
        return self._nu

    def slip(self) -> Array:
        return np.zeros(0)

    def constraint_residual(self) -> float:
        """max |A(q) q'| (NaN once the state is not finite)."""
        with np.errstate(invalid="ignore", over="ignore"):
            return float(np.abs(self.system.A(self.q) @ self.qd).max())

    def step(self, t: float, dt: float, tau: Vector) -> None:
        """Advance from t to t + dt with `substeps` RK4 steps, tau held constant."""
        tau = np.asarray(tau, dtype=float)
        h = dt / self.substeps
        if self.method == "fast":
            self._step_fast(t, h, float(tau[0]), float(tau[1]))
            return
        f = self._reduced_rhs if self.method == "reduced" else self._constrained_rhs
        n = self.system.n
        x = np.concatenate([self.q, self._nu if self.method == "reduced" else self._qd])
        for i in range(self.substeps):
            x = _rk4(f, t + i * h, x, h, tau)
        self.q = x[:n]
        if self.method == "reduced":
            self._nu = x[n:]
        else:
            self._qd = self._project(self.q, x[n:])

    def _reduced_rhs(self, t: float, x: Array, tau: Array) -> Array:
        sysm = self.system
        n = sysm.n
        q, nu = x[:n], x[n:]
        nu_dot = sysm.nu_dot(q, nu, sysm.E(q) @ tau - sysm.G(q) - self.disturbance(t))
        return np.concatenate([sysm.S(q) @ nu, nu_dot])

    def _constrained_rhs(self, t: float, x: Array, tau: Array) -> Array:
        sysm = self.system
        n = sysm.n
        q, qd = x[:n], x[n:]
        M, A = sysm.M(q), sysm.A(q)
        m = A.shape[0]
        kkt = np.block([[M, -A.T], [A, np.zeros((m, m))]])
        rhs = np.concatenate([
            sysm.E(q) @ tau - sysm.C(q, qd) @ qd - sysm.G(q) - self.disturbance(t),
            -sysm.A_dot(q, qd) @ qd,
        ])
        qdd = np.linalg.solve(kkt, rhs)[:n]
        return np.concatenate([qd, qdd])

    def constraint_force(self, t: float, tau: Array) -> Array:
        """lambda of (1) at the current state (constrained form)."""
        sysm = self.system
        q, qd = self.q, self.qd
        M, A = sysm.M(q), sysm.A(q)
        m = A.shape[0]
        kkt = np.block([[M, -A.T], [A, np.zeros((m, m))]])
        rhs = np.concatenate([
            sysm.E(q) @ np.asarray(tau, float) - sysm.C(q, qd) @ qd - sysm.G(q)
            - self.disturbance(t), -sysm.A_dot(q, qd) @ qd])
        return np.linalg.solve(kkt, rhs)[sysm.n:]

    def _project(self, q: Array, qd: Array) -> Array:
        """M-orthogonal projection of q' onto A(q) q' = 0."""
        A = self.system.A(q)
        Minv_At = np.linalg.solve(self.system.M(q), A.T)
        return qd - Minv_At @ np.linalg.solve(A @ Minv_At, A @ qd)

    def _step_fast(self, t: float, h: float, tau1: float, tau2: float) -> None:
        sysm: WheeledMobileRobot = self.system  # type: ignore[assignment]
        inv_m, inv_i = 1.0 / sysm.mass, 1.0 / sysm.inertia
        f_v = (tau1 + tau2) / sysm.wheel_radius
        f_w = sysm.half_axle * (tau1 - tau2) / sysm.wheel_radius
        dist = self.disturbance.at
        no_d = self.disturbance.kind == "none"
        x, y, th = (float(v) for v in self.q)
        v, w = float(self._nu[0]), float(self._nu[1])

        def rhs(tt: float, th_: float, v_: float, w_: float) -> tuple[float, ...]:
            s, c = math.sin(th_), math.cos(th_)
            if no_d:
                dv = f_v * inv_m
                dw = f_w * inv_i
            else:
                d = dist(tt)
                dv = (f_v + s * d[0] - c * d[1]) * inv_m
                dw = (f_w - d[2]) * inv_i
            return -s * v_, c * v_, w_, dv, dw

        for i in range(self.substeps):
            t0 = t + i * h
            k1 = rhs(t0, th, v, w)
            k2 = rhs(t0 + 0.5 * h, th + 0.5 * h * k1[2], v + 0.5 * h * k1[3], w + 0.5 * h * k1[4])
            k3 = rhs(t0 + 0.5 * h, th + 0.5 * h * k2[2], v + 0.5 * h * k2[3], w + 0.5 * h * k2[4])
            k4 = rhs(t0 + h, th + h * k3[2], v + h * k3[3], w + h * k3[4])
            c6 = h / 6.0
            x += c6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            y += c6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            th += c6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
            v += c6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
            w += c6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        self.q = np.array((x, y, th))
        self._nu = np.array((v, w))
        self._qd = np.array((-math.sin(th) * v, math.cos(th) * v, w))


def initial_vectors(n: int, q0: Vector, qd0: Vector) -> tuple[Array, Array]:
    """(q0, q0') as float arrays of n finite values each (ConfigError otherwise)."""
    q, qd = np.array(q0, dtype=float).ravel(), np.array(qd0, dtype=float).ravel()
    if q.size != n or qd.size != n:
        raise ConfigError(f"q0 and qd0 need {n} values each, got {q.size} and {qd.size}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise ConfigError("q0 and qd0 must be finite")
    return q, qd


def _rk4(f: Callable[[float, Array, Array], Array], t: float, x: Array, h: float,
         tau: Array) -> Array:
    k1 = f(t, x, tau)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1, tau)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2, tau)
    k4 = f(t + h, x + h * k3, tau)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
