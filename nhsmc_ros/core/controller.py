"""The sliding-mode law (14) for any system of the class.

    Ebar(q) tau = -K s - s eta^2 / (||s|| eta + eps(t)) - K_d sw(s)                    (14)

with e = z - z_d (8), z_r' = z_d' - Lambda e (9), s = e' + Lambda e (10), eta the upper bound of
Lemma 1 (a constant, as in Section IV, or learned on-line as Remark 5 suggests) and sw the
switching function (the paper's sign, or a boundary-layer saturation / tanh). `controller.law`
selects instead super-twisting on s, or a baseline (core/laws.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .estimator import EstimatorSettings, VelocityEstimator
from .laws import (LAWS, AdaptiveGains, ComputedTorqueGains, Integrator, PidGains,
                   SuperTwistingGains, lemma1_regressor)
from .arrays import Vector
from .systems import Array, NonholonomicSystem, ParameterError, WheeledMobileRobot

SWITCHING = ("sign", "saturation", "tanh")
ETA_MODES = ("constant", "lemma1", "adaptive")
EPS_MODES = ("constant", "exponential")


class ControlStep(NamedTuple):
    """One evaluation of law (14): the torque and its diagnostics (numpy arrays on the general
    path, tuples of floats on the scalar fast path)."""

    tau: Vector
    e: Vector
    e_dot: Vector
    s: Vector
    u: Vector
    eta: float
    saturated: bool
    internal: tuple[float, ...] = ()
    """The law's integral states after this step (`SlidingModeController.internal_names`)."""


class NonFiniteInput(ValueError):
    """Raised when a state or reference given to the controller is not finite."""


def as_gain_matrix(value, p: int, name: str) -> Array:
    """A p x p symmetric positive-definite gain from a scalar, p diagonal entries or p*p entries."""
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size == 1:
        mat = np.eye(p) * arr[0]
    elif arr.size == p:
        mat = np.diag(arr)
    elif arr.size == p * p:
        mat = arr.reshape(p, p)
    else:
        raise ParameterError(name, f"needs 1 (times the identity), {p} (diagonal) or {p * p} "
                             f"(row-major) values, got {arr.size}")
    if not np.all(np.isfinite(mat)):
        raise ParameterError(name, f"must be finite, got {arr.tolist()}")
    if not np.allclose(mat, mat.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(mat).max())):
        raise ParameterError(name, f"must be symmetric, got {mat.tolist()}")
    eig = np.linalg.eigvalsh(mat)
    if eig.min() <= 0.0:
        raise ParameterError(name, f"must be positive definite (eigenvalues {eig.tolist()})")
    return mat


@dataclass(frozen=True)
class ControllerGains:
    """Tuning of law (14) and of the other laws. Defaults: the paper's Section IV values with
    a decaying eps."""

    law: str = "smc"

    lambda_: Array | list[float] | float = field(default_factory=lambda: [4.0, 4.0])
    k: Array | list[float] | float = field(default_factory=lambda: [10.0, 10.0])
    k_d: Array | list[float] | float = field(default_factory=lambda: [2.0, 2.0])
    eta_mode: str = "constant"
    eta: float = 5.0
    bbar: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    eps_mode: str = "exponential"
    eps0: float = 0.5
    eps_decay: float = 0.1
    switching: str = "sign"
    boundary_layer: float = 0.05
    torque_limit: Array | list[float] | float = field(default_factory=lambda: [math.inf])
    super_twisting: SuperTwistingGains = field(default_factory=SuperTwistingGains)
    adaptive: AdaptiveGains = field(default_factory=AdaptiveGains)
    pid: PidGains = field(default_factory=PidGains)
    computed_torque: ComputedTorqueGains = field(default_factory=ComputedTorqueGains)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    """What the law takes for q and q' (core/estimator.py; none: the measurements)."""

    def validated(self, p: int, r: int) -> "ControllerGains":
        """Checked copy with gains as p x p matrices and torque limits as r values."""
        if self.law not in LAWS:
            raise ParameterError("law", f"must be one of {LAWS}, got {self.law!r}")
        lam = as_gain_matrix(self.lambda_, p, "lambda")
        k = as_gain_matrix(self.k, p, "k")
        k_d = as_gain_matrix(self.k_d, p, "k_d")
        if self.eta_mode not in ETA_MODES:
            raise ParameterError("eta_mode", f"must be one of {ETA_MODES}, got {self.eta_mode!r}")
        _finite_nonneg("eta", self.eta)
        bbar = tuple(float(b) for b in self.bbar)
        if len(bbar) != 4:
            raise ParameterError("bbar", f"needs 4 values (bbar1..bbar4 of Lemma 1), got "
                                 f"{len(bbar)}")
        for b in bbar:
            _finite_nonneg("bbar", b)
        if self.eps_mode not in EPS_MODES:
            raise ParameterError("eps_mode", f"must be one of {EPS_MODES}, got {self.eps_mode!r}")
        if not (math.isfinite(self.eps0) and self.eps0 > 0.0):
            raise ParameterError("eps0", f"must be positive and finite (law (14)), got "
                                 f"{self.eps0!r}")
        _finite_nonneg("eps_decay", self.eps_decay)
        if self.eps_mode == "exponential" and self.eps_decay <= 0.0:
            raise ParameterError("eps_decay", "must be > 0 for an exponential eps (finite "
                                 "integral)")
        if self.switching not in SWITCHING:
            raise ParameterError("switching", f"must be one of {SWITCHING}, got "
                                 f"{self.switching!r}")
        if self.switching != "sign" and not (math.isfinite(self.boundary_layer)
                                             and self.boundary_layer > 0.0):
            raise ParameterError("boundary_layer", f"must be positive, got "
                                 f"{self.boundary_layer!r}")
        limit = np.asarray(self.torque_limit, dtype=float).ravel()
        if limit.size == 1:
            limit = np.full(r, limit[0])
        if limit.size != r:
            raise ParameterError("torque_limit", f"needs 1 or {r} values, got {limit.size}")
        if np.any(np.isnan(limit)) or np.any(limit <= 0.0):
            raise ParameterError("torque_limit", f"must be positive (inf = none), got "
                                 f"{limit.tolist()}")
        return ControllerGains(self.law, lam, k, k_d, self.eta_mode, float(self.eta), bbar,
                               self.eps_mode, float(self.eps0), float(self.eps_decay),
                               self.switching, float(self.boundary_layer), limit,
                               self.super_twisting.validated(p), self.adaptive.validated(),
                               self.pid.validated(p), self.computed_torque.validated(p),
                               self.estimator)


def _finite_nonneg(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
        raise ParameterError(name, f"must be a finite number >= 0, got {value!r}")


class SlidingModeController:
    """Law (14) (or `gains.law`) on a model of the system; `step` is one evaluation at time t.

    The super-twisting, adaptive and PID laws carry integral states from one step to the next:
    `reset` clears them (on (re)activation)."""

    def __init__(self, system: NonholonomicSystem, gains: ControllerGains | None = None) -> None:
        self.system = system
        self.gains = (gains or ControllerGains()).validated(system.p, system.r)
        g = self.gains
        self._diag = all(np.count_nonzero(x - np.diag(np.diag(x))) == 0
                         for x in (g.lambda_, g.k, g.k_d))
        self._fast = _wmr_kernel(system, g) if (
            isinstance(system, WheeledMobileRobot) and self._diag and g.law == "smc"
            and g.eta_mode != "adaptive") else None
        p = system.p
        st, ad, pid, ct = g.super_twisting, g.adaptive, g.pid, g.computed_torque
        self._uses_eta = g.law == "smc" or (g.law == "super_twisting" and st.robust_term)
        arrays = (np.asarray(x, float) for x in (  # converted once, not at every step
            st.k1, st.k2, st.v_max, ad.gamma, ad.beta0, ad.beta_max, pid.ff_velocity_scale,
            pid.kp, pid.ki, pid.kd, pid.i_clamp, ct.kp, ct.kd))
        (self._k1, self._k2, v_max, self._gamma, self._beta0, beta_max, self._ff, self._pid_kp,
         self._pid_ki, self._pid_kd, i_clamp, self._ct_kp, self._ct_kd) = arrays
        self._v = Integrator(np.zeros(p), -v_max, v_max) if g.law == "super_twisting" else None
        self._beta = Integrator(self._beta0, np.zeros(4), beta_max) \
            if self._uses_eta and g.eta_mode == "adaptive" else None
        self._i_term = Integrator(np.zeros(p), -i_clamp, i_clamp) if g.law == "pid" else None
        self.estimator = VelocityEstimator(g.estimator, system) if g.estimator.active else None
        self._tau: Array | None = None

    @property
    def internal_names(self) -> tuple[str, ...]:
        """Names of ControlStep.internal: v/i of super-twisting, beta_hat/1..4 of the adaptive
        bound, i_term/i of the PID."""
        p = self.system.p
        return ((tuple(f"v/{i + 1}" for i in range(p)) if self._v else ())
                + (tuple(f"beta_hat/{i + 1}" for i in range(4)) if self._beta else ())
                + (tuple(f"i_term/{i + 1}" for i in range(p)) if self._i_term else ()))

    def reset(self) -> None:
        """Clear the integral states (v = 0, beta_hat = beta0, PID integral = 0)."""
        for integrator in self._integrators:
            if integrator is not None:
                integrator.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self._tau = None

    def continue_from(self, other: "SlidingModeController") -> None:
        """Take over the integral states of `other` (new gains, same law: no bump)."""
        for mine, theirs in zip(self._integrators, other._integrators):
            if mine is not None and theirs is not None:
                mine.take(theirs)
        if self.estimator is not None and other.estimator is not None:
            self.estimator.take(other.estimator)
            self._tau = other._tau

    @property
    def _integrators(self) -> tuple[Integrator | None, ...]:
        return self._v, self._beta, self._i_term

    def epsilon(self, t: float) -> float:
        """eps(t) of (14): constant (Remark 6) or eps0 exp(-decay t) (finite integral)."""
        g = self.gains
        if g.eps_mode == "constant":
            return g.eps0
        return g.eps0 * math.exp(-g.eps_decay * max(t, 0.0))

    def upper_bound(self, zr_dot: Array, zr_ddot: Array, qd: Array) -> float:
        """eta of Lemma 1: b1 ||zr''|| + b2 ||zr'|| + b3 ||zr'|| ||q'|| + b4 (or constant)."""
        g = self.gains
        if g.eta_mode == "constant":
            return g.eta
        b1, b2, b3, b4 = g.bbar
        nzr = float(np.linalg.norm(zr_dot))
        return b1 * float(np.linalg.norm(zr_ddot)) + b2 * nzr + b3 * nzr * float(
            np.linalg.norm(qd)) + b4

    def switch(self, s: Array) -> Array:
        g = self.gains
        if g.switching == "sign":
            return np.sign(s)
        if g.switching == "saturation":
            return np.clip(s / g.boundary_layer, -1.0, 1.0)
        return np.tanh(s / g.boundary_layer)

    def sliding(self, q: Vector, qd: Vector, zd: Vector, zd_dot: Vector
                ) -> tuple[Array, Array, Array]:
        """e = z - z_d (8), e' and s = e' + Lambda e (10) at one state."""
        q = np.asarray(q, dtype=float)
        e = self.system.z(q) - np.asarray(zd, dtype=float)
        e_dot = self.system.z_dot(q, np.asarray(qd, dtype=float)) - np.asarray(zd_dot, float)
        return e, e_dot, e_dot + self.gains.lambda_ @ e

    def step(self, t: float, q: Vector, qd: Vector, zd: Vector, zd_dot: Vector,
             zd_ddot: Vector) -> ControlStep:
        """Evaluate (8)-(10) and (14) on the measured state, or on its estimate (`estimator`);
        raise NonFiniteInput on NaN/Inf inputs."""
        law = self._fast or self.step_general
        if self.estimator is None:
            return law(t, q, qd, zd, zd_dot, zd_ddot)
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        _check_finite(t, q, qd)
        step = law(t, *self.estimator.update(t, q, qd, self._tau), zd, zd_dot, zd_ddot)
        self._tau = np.asarray(step.tau, dtype=float)
        return step

    def step_general(self, t: float, q: Vector, qd: Vector, zd: Vector, zd_dot: Vector,
                     zd_ddot: Vector) -> ControlStep:
        """Law (14) (or `gains.law`) with numpy for any system of the class."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        zd, zd_dot, zd_ddot = (np.asarray(v, dtype=float) for v in (zd, zd_dot, zd_ddot))
        _check_finite(t, q, qd, zd, zd_dot, zd_ddot)
        sysm, g = self.system, self.gains
        e, e_dot, s = self.sliding(q, qd, zd, zd_dot)
        norm_s = math.hypot(*s.tolist())  # no overflow for a diverging state
        eta, robust = 0.0, np.zeros_like(s)
        rates: list[tuple[Integrator, Array]] = []  # applied once the torque is known finite
        if self._uses_eta:
            zr_dot, zr_ddot = zd_dot - (s - e_dot), zd_ddot - g.lambda_ @ e_dot
            if self._beta is not None:
                beta = self._beta.advance(t)
                phi = lemma1_regressor(zr_dot, zr_ddot, qd)
                eta = float(beta @ phi)
                rates.append((self._beta, self._gamma * (phi * norm_s - g.adaptive.sigma * (
                    beta - self._beta0))))
            elif g.eta_mode == "constant":
                eta = g.eta
            else:
                eta = self.upper_bound(zr_dot, zr_ddot, qd)
            denom = norm_s * eta + self.epsilon(t)
            robust = (eta * eta / denom if denom > 0.0 else 0.0) * s
        if g.law == "smc":
            u = -(g.k @ s) - robust - g.k_d @ self.switch(s)
        elif g.law == "super_twisting":
            u_st, v_rate = self._super_twisting(t, s)
            u = u_st - robust
            rates.append((self._v, v_rate))  # type: ignore[arg-type]
        elif g.law == "pid":
            i_term = self._i_term.advance(t)  # type: ignore[union-attr]
            u = self._ff * zd_dot - self._pid_kp * e - i_term - self._pid_kd * e_dot
            rates.append((self._i_term, self._pid_ki * e))  # type: ignore[arg-type]
        else:
            u = sysm.Mbar(q) @ (zd_ddot - self._ct_kd * e_dot - self._ct_kp * e) + sysm.Cbar(
                q, qd) @ (e_dot + zd_dot) + sysm.R(q).T @ sysm.G(q)
        tau = np.asarray(sysm.solve_input(q, u), dtype=float)
        values = tau.tolist()
        if not all(map(math.isfinite, values)):
            raise NonFiniteInput(f"torque not finite at q={q.tolist()} (singular input map or "
                                 "inputs too large)")
        limit = g.torque_limit
        saturated = any(abs(v) > lim for v, lim in zip(values, limit))  # type: ignore[arg-type]
        if saturated:
            tau = np.clip(tau, -limit, limit)  # type: ignore[operator]
        for state, rate in rates:
            state.rate(rate)
        for integrator, sign in ((self._v, 1.0), (self._i_term, -1.0)):  # anti-windup
            if integrator is not None and saturated:
                integrator.hold_deepening(u, sign)
        return ControlStep(tau, e, e_dot, s, u, float(eta), saturated, self._internal())

    def _super_twisting(self, t: float, s: Array) -> tuple[Array, Array]:
        """-K s (if kept) - k1 |s|^(1/2) sign(s) + v and v' = -k2 sign(s) (Levant 1993)."""
        g = self.gains
        v = self._v.advance(t)  # type: ignore[union-attr]
        sign = np.sign(s)
        u = -self._k1 * np.sqrt(np.abs(s)) * sign + v
        return (u - g.k @ s if g.super_twisting.linear_term else u), -self._k2 * sign

    def _internal(self) -> tuple[float, ...]:
        return tuple(float(x) for integrator in self._integrators
                     if integrator is not None for x in integrator.x)


def _check_finite(t: float, *arrays: Array) -> None:
    if math.isfinite(t) and all(map(math.isfinite, np.concatenate(arrays).tolist())):
        return
    if not math.isfinite(t):
        raise NonFiniteInput(f"time is not finite: {t!r}")
    for name, arr in zip(("q", "q'", "z_d", "z_d'", "z_d''"), arrays):
        values = np.asarray(arr, dtype=float).ravel().tolist()
        if not all(map(math.isfinite, values)):
            raise NonFiniteInput(f"{name} is not finite: {values}")


def _wmr_kernel(system: WheeledMobileRobot, g: ControllerGains):
    """Law (14) for the Section IV robot with diagonal gains in plain float arithmetic.

    Same mathematics as `step_general` (a test checks agreement), several times faster; the
    constants are bound as closure variables so one step is a single Python frame.
    """
    lam, k, k_d = (np.asarray(x, dtype=float) for x in (g.lambda_, g.k, g.k_d))
    l1, l2 = float(lam[0, 0]), float(lam[1, 1])
    k1, k2 = float(k[0, 0]), float(k[1, 1])
    d1, d2 = float(k_d[0, 0]), float(k_d[1, 1])
    lemma1 = g.eta_mode == "lemma1"
    eta_c = g.eta
    b1, b2, b3, b4 = g.bbar
    mode = SWITCHING.index(g.switching)
    inv_phi = 1.0 / g.boundary_layer
    lim1, lim2 = float(g.torque_limit[0]), float(g.torque_limit[1])  # type: ignore[index]
    half_p = 0.5 * system.wheel_radius
    half_p_over_l = 0.5 * system.wheel_radius / system.half_axle
    eps0, decay, decaying = g.eps0, g.eps_decay, g.eps_mode == "exponential"
    sqrt, cos, exp, tanh, isfinite = math.sqrt, math.cos, math.exp, math.tanh, math.isfinite

    def kernel(t, q, qd, zd, zd_dot, zd_ddot) -> ControlStep:
        x, y, th = q.tolist() if type(q) is np.ndarray else map(float, q)
        vx, vy, w = qd.tolist() if type(qd) is np.ndarray else map(float, qd)
        yd, thd = zd.tolist() if type(zd) is np.ndarray else map(float, zd)
        vyd, wd = zd_dot.tolist() if type(zd_dot) is np.ndarray else map(float, zd_dot)
        ayd, awd = zd_ddot.tolist() if type(zd_ddot) is np.ndarray else map(float, zd_ddot)
        total = t + x + y + th + vx + vy + w + yd + thd + vyd + wd + ayd + awd
        if not isfinite(total):
            _check_finite(t, np.asarray(q, float), np.asarray(qd, float), np.asarray(zd, float),
                          np.asarray(zd_dot, float), np.asarray(zd_ddot, float))
        e1 = y - yd
        e2 = th - thd
        ed1 = vy - vyd
        ed2 = w - wd
        s1 = ed1 + l1 * e1
        s2 = ed2 + l2 * e2
        if lemma1:
            zr1 = vyd - l1 * e1
            zr2 = wd - l2 * e2
            a1 = ayd - l1 * ed1
            a2 = awd - l2 * ed2
            nzr = sqrt(zr1 * zr1 + zr2 * zr2)
            eta = (b1 * sqrt(a1 * a1 + a2 * a2) + b2 * nzr
                   + b3 * nzr * sqrt(vx * vx + vy * vy + w * w) + b4)
        else:
            eta = eta_c
        eps = eps0 * exp(-decay * t) if decaying and t > 0.0 else eps0
        denom = sqrt(s1 * s1 + s2 * s2) * eta + eps
        gain = eta * eta / denom if denom > 0.0 else 0.0
        if mode == 0:
            w1 = (s1 > 0.0) - (s1 < 0.0)
            w2 = (s2 > 0.0) - (s2 < 0.0)
        elif mode == 1:
            w1 = min(1.0, max(-1.0, s1 * inv_phi))
            w2 = min(1.0, max(-1.0, s2 * inv_phi))
        else:
            w1 = tanh(s1 * inv_phi)
            w2 = tanh(s2 * inv_phi)
        u1 = -k1 * s1 - gain * s1 - d1 * w1
        u2 = -k2 * s2 - gain * s2 - d2 * w2
        a = half_p * cos(th) * u1
        b = half_p_over_l * u2
        t1 = a + b
        t2 = a - b
        if not isfinite(t1 + t2):
            raise NonFiniteInput(f"torque not finite (inputs too large): {t1}, {t2}")
        saturated = False
        if t1 > lim1 or t1 < -lim1:
            t1, saturated = (lim1 if t1 > 0.0 else -lim1), True
        if t2 > lim2 or t2 < -lim2:
            t2, saturated = (lim2 if t2 > 0.0 else -lim2), True
        return ControlStep((t1, t2), (e1, e2), (ed1, ed2), (s1, s2), (u1, u2), eta, saturated)

    return kernel
