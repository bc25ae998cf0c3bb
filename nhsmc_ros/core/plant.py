"""Integration of the constrained dynamics (1)-(2) with fixed-step RK4.

Two general forms for any system of the class:
- "reduced": q' = S(q) nu on a regular velocity basis S (A S = 0) and
  (S^T M S) nu' = S^T (E tau - G - d - (M S' + C S) nu); A q' = 0 holds to round-off.
- "constrained": q'' and lambda from [[M, -A^T], [A, 0]] [q''; lambda] = [E tau - C q' - G - d;
  -A' q'], with q' projected back onto A q' = 0 after each step.
The Section IV robot has its own form of the reduced one on (x, y, theta, v, omega) ("fast").
`BatchPlant` steps N plants as one array program (the reduced and the fast form); `Plant` is
one robot, its reduced form BatchPlant's with N = 1, its fast form the same mathematics in
float arithmetic (several times faster for one robot; core/batch.py's tests compare the two).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Protocol, Sequence, cast

import numpy as np

from .arrays import Array, Vector
from .disturbances import Disturbance, Disturbances
from .errors import ConfigError
from .specs import ParamSpec
from .systems import NonholonomicSystem, WheeledMobileRobot, mv, stack

METHODS = ("auto", "reduced", "constrained", "fast")

SPECS = (
    ParamSpec("plant.method", "auto", "integration form (auto = fast path for wmr)", METHODS),
    ParamSpec("plant.substeps", 1, "RK4 substeps per integration period", min_value=1,
              max_value=1000),
    ParamSpec("plant.q0", [], "initial generalized coordinates q(0) (empty = zeros)"),
    ParamSpec("plant.qd0", [], "initial velocities q'(0) with A q' = 0 (empty = zeros)"),
)
"""plant.*: the integration of the equations (1)-(2)."""

ENGINES = ("exact", "mujoco")
ENGINE_SPEC = ParamSpec(
    "plant.engine", "exact", "exact: the model's equations (1)-(2) integrated, the "
    "constraints imposed; mujoco: MuJoCo physics, the constraints held by wheel-floor "
    "friction (needs the mujoco package)", ENGINES)
"""Which plant: this module's (exact) or core/mujoco_plant.py's."""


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
        zero = np.zeros(system.n)
        self._one = BatchPlant([system], [self.disturbance], "reduced", substeps, zero, zero)
        """The reduced form is BatchPlant's, for one plant."""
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
        if self.method == "reduced":
            one = self._one
            one.q, one.nu = self.q, self._nu
            one.step(t, dt, tau)
            self.q, self._nu = one.q, one.nu
            return
        n = self.system.n
        x = np.concatenate([self.q, self._qd])
        for i in range(self.substeps):
            x = _rk4(self._constrained_rhs, t + i * h, x, h, tau)
        self.q = x[:n]
        self._qd = self._project(self.q, x[n:])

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
        sysm = cast(WheeledMobileRobot, self.system)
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


class BatchPlant:
    """N plants of one system kind stepped as one: the reduced form (any system with a batch
    axis) or, for the Section IV robot, its form on (x, y, theta, v, omega) ("fast"); q of
    shape (n, N), the velocities nu (k, N) in the basis S. The reduced form also steps one
    plant with q of shape (n,): `Plant`'s."""

    def __init__(self, truth: Sequence[NonholonomicSystem], disturbances: Sequence[Disturbance],
                 form: str, substeps: int, q0: Array, qd0: Array) -> None:
        """`q0`, `qd0`: (n, N), one column per plant (or (n,) for one, reduced form)."""
        self.truth = stack(truth)
        self.form, self.substeps = form, substeps
        self.dist = Disturbances(disturbances)
        self._column = 0 if np.ndim(q0) == 1 else slice(None)
        """d(t) of one plant (n,) or of every run (n, N)."""
        self.q, self._qd = np.array(q0, float), np.array(qd0, float)
        q0, qd0 = np.atleast_2d(self.q.T).T, np.atleast_2d(self._qd.T).T
        nu = np.array([np.linalg.lstsq(s.S(q0[:, i]), qd0[:, i], rcond=None)[0]
                       for i, s in enumerate(truth)]).T
        self.nu = nu[:, 0] if np.ndim(self.q) == 1 else nu.copy()
        self._trig: tuple[Array, Array] | None = None

    @property
    def qd(self) -> Array:
        return self._qd if self.form == "fast" else mv(self.truth.S(self.q), self.nu)

    def residual(self) -> Array:
        """max |A(q) q'| per run."""
        return np.abs(mv(self.truth.A(self.q), self.qd)).max(axis=0)

    def reset_runs(self, runs: Array, q0: Array, qd0: Array, nu0: Array) -> None:
        """The runs `runs` (N,) back at (q0, q0', nu0)."""
        self.q, self._qd, self.nu = (np.where(runs, a0, a) for a, a0 in (
            (self.q, q0), (self._qd, qd0), (self.nu, nu0)))
        self._trig = None

    def step(self, t: float, dt: float, tau: Array) -> None:
        """Advance from t to t + dt with `substeps` RK4 steps, tau (r, N) held constant."""
        h = dt / self.substeps
        if self.form == "fast":
            self._step_fast(t, h, tau[0], tau[1])
            return
        n = self.truth.n
        x = np.concatenate([self.q, self.nu])
        for i in range(self.substeps):
            t0 = t + i * h
            k1 = self._rhs(t0, x, tau)
            k2 = self._rhs(t0 + 0.5 * h, x + 0.5 * h * k1, tau)
            k3 = self._rhs(t0 + 0.5 * h, x + 0.5 * h * k2, tau)
            k4 = self._rhs(t0 + h, x + h * k3, tau)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.q, self.nu = x[:n], x[n:]

    def _rhs(self, t: float, x: Array, tau: Array) -> Array:
        """(q', nu') of the reduced form."""
        sysm = self.truth
        n = sysm.n
        q, nu = x[:n], x[n:]
        force = mv(sysm.E(q), tau) - sysm.G(q) - self.dist(t)[:, self._column]
        S = sysm.S(q)
        qd = mv(S, nu)
        return np.concatenate([qd, sysm.reduced_nu_dot(q, S, sysm.S_dot(q, qd), nu, force)])

    def _step_fast(self, t: float, h: float, tau1: Array, tau2: Array) -> None:
        """The Section IV robot's RK4 per run, the state stacked as rows x, y, theta, v, omega
        (one operation per stage for all five); sin and cos of theta are kept from one step
        to the next."""
        sysm = cast(WheeledMobileRobot, self.truth)
        inv_m, inv_i = 1.0 / sysm.mass, 1.0 / sysm.inertia
        P, L = sysm.wheel_radius, sysm.half_axle
        f_v = (tau1 + tau2) / P
        f_w = L * (tau1 - tau2) / P
        dist = self.dist
        X = np.concatenate([self.q, self.nu])
        if self._trig is None:
            self._trig = np.sin(X[2]), np.cos(X[2])
        s1, c1 = self._trig

        def rhs(tt: float, s: Array, c: Array, V: Array) -> Array:
            """X' at the stage state V = (theta, v, omega) with sin, cos of its theta."""
            d0, d1, d2 = dist.columns(tt)
            dv = f_v if d0 is None else f_v + s * d0
            if d1 is not None:
                dv = dv - c * d1
            dw = f_w if d2 is None else f_w - d2
            K = np.empty_like(X)
            np.multiply(-s, V[1], out=K[0])
            np.multiply(c, V[1], out=K[1])
            K[2] = V[2]
            np.multiply(dv, inv_m, out=K[3])
            np.multiply(dw, inv_i, out=K[4])
            return K

        half, c6 = 0.5 * h, h / 6.0
        for i in range(self.substeps):
            t0 = t + i * h
            k1 = rhs(t0, s1, c1, X[2:])
            V = X[2:] + half * k1[2:]
            k2 = rhs(t0 + half, np.sin(V[0]), np.cos(V[0]), V)
            V = X[2:] + half * k2[2:]
            k3 = rhs(t0 + half, np.sin(V[0]), np.cos(V[0]), V)
            V = X[2:] + h * k3[2:]
            k4 = rhs(t0 + h, np.sin(V[0]), np.cos(V[0]), V)
            X = X + c6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            s1, c1 = np.sin(X[2]), np.cos(X[2])
        self._trig = s1, c1
        self.q, self.nu = X[:3], X[3:]
        qd = np.empty((3, X.shape[1]))
        np.multiply(-s1, X[3], out=qd[0])
        np.multiply(c1, X[3], out=qd[1])
        qd[2] = X[4]
        self._qd = qd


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
