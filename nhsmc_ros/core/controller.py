"""The tracking controller for any system of the class: e = z - z_d (8), z_r' = z_d' - Lambda e
(9), s = e' + Lambda e (10), then the law selected by `controller.law` (core/laws/: law (14),
super-twisting, PID, computed torque) gives u, and tau solves Ebar(q) tau = u within the
torque limits.

`BatchLaw` evaluates this for N runs at once (vectors as rows over the runs: core/laws/base.py);
`TrackingController` is one robot (N = 1) as the node, `simulate` and the analysis use it, with
the estimator of q and q' (core/estimator.py) and, for the Section IV robot under law (14) with
diagonal gains, a scalar kernel of the same mathematics (tested against `BatchLaw`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from . import laws
from .arrays import Array, Vector
from .errors import ParameterError
from .estimator import SPECS as ESTIMATOR_SPECS
from .estimator import EstimatorSettings, VelocityEstimator, settings_from
from .laws.base import GainMatrix, Law, LawInput, as_gain_matrix, rows
from .laws.smc import SWITCHING, SmcGains, SlidingMode
from .specs import ParamSpec
from .systems import NonholonomicSystem, WheeledMobileRobot


class ControlStep(NamedTuple):
    """One evaluation of the law: the torque and its diagnostics (numpy arrays, or tuples of
    floats on the scalar kernel)."""

    tau: Vector
    e: Vector
    e_dot: Vector
    s: Vector
    u: Vector
    eta: float
    saturated: bool
    internal: tuple[float, ...] = ()
    """The law's integral states after this step (`TrackingController.internal_names`)."""


class NonFiniteInput(ValueError):
    """Raised when a state or reference given to the controller is not finite."""


@dataclass(frozen=True)
class ControllerSettings:
    """What the controller is: a law's gains (their type names the law: core/laws/), the
    sliding surface's Lambda, the torque limits and the estimator. Defaults: the paper's
    Section IV law (14) with a decaying eps."""

    gains: Any = field(default_factory=SmcGains)
    lambda_: Any = (4.0, 4.0)
    torque_limit: Any = (math.inf,)
    gain_units: str = "force"
    """`force`: the law's u as it computes it (its gains in the units of u, the paper's);
    `acceleration`: mu u, mu the model's output inertia (`output_inertia`), so that its gains
    act on accelerations and carry over between robots and outputs (docs/control.md)."""
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    """What the law takes for q and q' (core/estimator.py; none: the measurements)."""

    @property
    def law(self) -> type[Law]:
        return laws.law_of(self.gains)

    def validated(self, p: int, r: int) -> "ControllerSettings":
        """Checked copy: Lambda as a p x p matrix, torque limits as r values, the law's gains
        by its own `validated(p)`."""
        laws.law_of(self.gains)  # gains of no registered law are refused here
        limit = np.asarray(self.torque_limit, dtype=float).ravel()
        if limit.size == 1:
            limit = np.full(r, limit[0])
        if limit.size != r:
            raise ParameterError("torque_limit", f"needs 1 or {r} values, got {limit.size}")
        if np.any(np.isnan(limit)) or np.any(limit <= 0.0):
            raise ParameterError("torque_limit", f"must be positive (inf = none), got "
                                 f"{limit.tolist()}")
        if self.gain_units not in GAIN_UNITS:
            raise ParameterError("gain_units", f"must be one of {list(GAIN_UNITS)}, got "
                                 f"{self.gain_units!r}")
        return dataclasses.replace(self, gains=self.gains.validated(p),
                                   lambda_=as_gain_matrix(self.lambda_, p, "lambda"),
                                   torque_limit=limit)


GAIN_UNITS = ("force", "acceleration")

_D = ControllerSettings()


def controller_specs() -> tuple[ParamSpec, ...]:
    """`controller.*`: the law, Lambda, every registered law's gains, the torque limits and
    the estimator (the laws' specs are their modules')."""
    return (
        ParamSpec("controller.law", SlidingMode.name, "the control law: "
                  + "; ".join(f"{name}: {laws.law(name).description}" for name in laws.names())
                  + " (docs/control.md)", laws.names()),
        ParamSpec("controller.lambda", list(_D.lambda_),
                  "Lambda of (9)-(10): p diagonal entries or p*p row-major, positive definite"),
        ParamSpec("controller.gain_units", _D.gain_units,
                  "units of the law's gains: force (those of u, the paper's) or acceleration "
                  "(u times the model's output inertia det(Mbar(0))^(1/p): one set carries "
                  "over between robots and outputs; computed_torque's are accelerations "
                  "either way)", GAIN_UNITS),
        *laws.specs(),
        ParamSpec("controller.torque_limit", list(_D.torque_limit),
                  "per-actuator |tau| limit in N m (inf = none); 1 value or one per actuator",
                  allow_inf=True),
        *ESTIMATOR_SPECS,
    )


def settings_of(values: Mapping[str, Any]) -> ControllerSettings:
    """The controller of resolved parameter values (checked by `validated` later)."""
    limit = values["controller.torque_limit"]
    return ControllerSettings(laws.law(values["controller.law"]).gains_from(values),
                              values["controller.lambda"], limit if limit else math.inf,
                              values["controller.gain_units"], settings_from(values))


class BatchStep(NamedTuple):
    """`BatchLaw.step`: vectors (k, N), eta and saturated (N,); tau NaN in the runs whose
    torque is not finite."""

    tau: Array
    e: Array
    e_dot: Array
    s: Array
    u: Array
    eta: Array | float
    saturated: Array
    finite: Array


class BatchLaw:
    """(8)-(10), the law's u and tau within the limits, with anti-windup, for N runs of one
    law: q of shape (n, N) on a model with a batch axis (core/systems.py `stack`), or one
    robot's q (n,) on any system (its matrices then 2-D). The law sees columns (k, N) either
    way."""

    def __init__(self, model: NonholonomicSystem, settings: Sequence[ControllerSettings]
                 ) -> None:
        self.model = model
        self.lam = GainMatrix([s.lambda_ for s in settings])
        self.law = settings[0].law([s.gains for s in settings], model.p)
        self.scale = gain_scale(model, settings, self.law)
        self.limit = rows([s.torque_limit for s in settings])
        self.limited = bool(np.isfinite(self.limit).any())
        self._none = np.zeros(len(settings), bool)
        self._all = ~self._none

    def sliding(self, q: Array, qd: Array, zd: Array, zd_dot: Array
                ) -> tuple[Array, Array, Array]:
        """e (8), e' and s (10) as columns (p, N); z_d, z_d' of q's shape, or (p, 1)."""
        e = self.model.z(q) - zd
        e_dot = self.model.z_dot(q, qd) - zd_dot
        if e.ndim == 1:
            e, e_dot = e[:, None], e_dot[:, None]
        return e, e_dot, e_dot + self.lam @ e

    def step(self, t: float, q: Array, qd: Array, zd: Array, zd_dot: Array, zd_ddot: Array
             ) -> BatchStep:
        """z_d, z_d', z_d'' of q's shape (one robot: (p,)), or (p, 1) shared by N runs."""
        model = self.model
        e, e_dot, s = self.sliding(q, qd, zd, zd_dot)
        one = q.ndim == 1
        if one:
            zd_dot, zd_ddot = zd_dot[:, None], zd_ddot[:, None]

        def dynamics(a: Array, w: Array) -> Array:
            if one:
                return model.reduced_dynamics(q, qd, a[:, 0], w[:, 0])[:, None]
            return model.reduced_dynamics(q, qd, a, w)

        u, eta = self.law.step(LawInput(t, e, e_dot, s, zd_dot, zd_ddot,
                                        qd[:, None] if one else qd, self.lam, dynamics))
        if self.scale is not None:
            u = self.scale * u
        tau = model.solve_input(q, u[:, 0])[:, None] if one else model.solve_input(q, u)
        finite = self._all if np.isfinite(tau).all() else np.isfinite(tau).all(axis=0)
        saturated = self._none
        if self.limited:
            over = (np.abs(tau) > self.limit).any(axis=0)
            if over.any():
                saturated = over
                tau = np.where(over, np.minimum(self.limit, np.maximum(-self.limit, tau)), tau)
                self.law.hold_deepening(u, over)
        if finite is not self._all:
            tau = np.where(finite, tau, np.nan)
        return BatchStep(tau, e, e_dot, s, u, eta, saturated, finite)


def gain_scale(model: NonholonomicSystem, settings: Sequence[ControllerSettings], law: Law
               ) -> Array | None:
    """What u is multiplied by, per run (1, N): the model's output inertia mu where the gains
    are accelerations (and the law's are not so already), else 1; None if 1 for every run."""
    scaled = [s.gain_units == "acceleration" and not law.acceleration_gains for s in settings]
    if not any(scaled):
        return None
    mu = np.broadcast_to(model.output_inertia(len(settings)), (len(settings),))
    return np.where(scaled, mu, 1.0)[None, :]


class TrackingController:
    """The law of `settings` on a model of one robot; `step` is one evaluation at time t. A
    law's integral states carry from one step to the next: `reset` clears them (on
    (re)activation)."""

    def __init__(self, system: NonholonomicSystem, settings: ControllerSettings | None = None
                 ) -> None:
        self.system = system
        self.settings = (settings or ControllerSettings()).validated(system.p, system.r)
        self.batch = BatchLaw(system, [self.settings])
        self.law = self.batch.law
        self._fast = _wmr_kernel(system, self.settings, self.gain_scale) if isinstance(
            system, WheeledMobileRobot) and _kernel_applies(system, self.settings) else None
        est = self.settings.estimator
        self.estimator = VelocityEstimator(est, system) if est.active else None
        self._tau: Array | None = None

    @property
    def gain_scale(self) -> float:
        """What u is multiplied by (`gain_scale`): mu with acceleration gains, else 1."""
        return 1.0 if self.batch.scale is None else float(self.batch.scale[0, 0])

    @property
    def internal_names(self) -> tuple[str, ...]:
        """Names of ControlStep.internal: v/i of super-twisting, beta_hat/1..4 of the adaptive
        bound, i_term/i of the PID."""
        return self.law.internal_names

    def reset(self) -> None:
        """Clear the integral states and the estimate."""
        self.law.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self._tau = None

    def continue_from(self, other: "TrackingController") -> None:
        """Take over the integral states and the estimate of `other` (new gains, same law:
        no bump)."""
        self.law.take(other.law)
        if self.estimator is not None and other.estimator is not None:
            self.estimator.take(other.estimator)
            self._tau = other._tau

    def epsilon(self, t: float) -> float:
        """eps(t) of (14) (0 for a law without the robust term)."""
        robust = getattr(self.law, "robust", None)
        return 0.0 if robust is None else float(np.ravel(robust.epsilon(t))[0])

    def sliding(self, q: Vector, qd: Vector, zd: Vector, zd_dot: Vector
                ) -> tuple[Array, Array, Array]:
        """e = z - z_d (8), e' and s = e' + Lambda e (10) at one state."""
        e, e_dot, s = self.batch.sliding(*_vectors(q, qd, zd, zd_dot))
        return e[:, 0], e_dot[:, 0], s[:, 0]

    def step(self, t: float, q: Vector, qd: Vector, zd: Vector, zd_dot: Vector,
             zd_ddot: Vector) -> ControlStep:
        """Evaluate (8)-(10) and the law on the measured state, or on its estimate
        (`estimator`); raise NonFiniteInput on NaN/Inf inputs."""
        law = self._fast or self.step_general
        if self.estimator is None:
            return law(t, q, qd, zd, zd_dot, zd_ddot)
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        _check_finite(t, q.ravel(), qd.ravel())
        step = law(t, *self.estimator.update(t, q, qd, self._tau), zd, zd_dot, zd_ddot)
        self._tau = np.asarray(step.tau, dtype=float)
        return step

    def step_general(self, t: float, q: Vector, qd: Vector, zd: Vector, zd_dot: Vector,
                     zd_ddot: Vector) -> ControlStep:
        """`BatchLaw.step` for this one robot (any system of the class)."""
        q, qd, zd, zd_dot, zd_ddot = _vectors(q, qd, zd, zd_dot, zd_ddot)
        _check_finite(t, q, qd, zd, zd_dot, zd_ddot)
        out = self.batch.step(t, q, qd, zd, zd_dot, zd_ddot)
        if not out.finite[0]:
            self.law.discard_rates()
            raise NonFiniteInput(f"torque not finite at q={q.tolist()} (singular input map or "
                                 "inputs too large)")
        law, eta = self.law, out.eta
        return ControlStep(out.tau[:, 0], out.e[:, 0], out.e_dot[:, 0], out.s[:, 0],
                           out.u[:, 0], float(eta if isinstance(eta, float) else eta[0]),
                           bool(out.saturated[0]),
                           tuple(law.internal()[:, 0].tolist()) if law.states else ())


def _vectors(*vectors: Vector) -> list[Array]:
    """One robot's vectors as float arrays (k,)."""
    return [np.asarray(v, dtype=float).ravel() for v in vectors]


def _check_finite(t: float, *arrays: Array) -> None:
    if math.isfinite(t) and np.isfinite(np.concatenate(arrays)).all():
        return
    if not math.isfinite(t):
        raise NonFiniteInput(f"time is not finite: {t!r}")
    for name, arr in zip(("q", "q'", "z_d", "z_d'", "z_d''"), arrays):
        values = np.asarray(arr, dtype=float).ravel().tolist()
        if not all(map(math.isfinite, values)):
            raise NonFiniteInput(f"{name} is not finite: {values}")


def _kernel_applies(system: NonholonomicSystem, settings: ControllerSettings) -> bool:
    """The one place the scalar kernel is chosen: the Section IV robot on its own outputs,
    law (14) with diagonal gains and a given (not learned) eta."""
    g = settings.gains
    return (type(system) is WheeledMobileRobot and isinstance(g, SmcGains)
            and g.eta_mode != "adaptive" and all(
                np.count_nonzero(x - np.diag(np.diag(x))) == 0
                for x in (settings.lambda_, g.k, g.k_d)))


def _wmr_kernel(system: WheeledMobileRobot, settings: ControllerSettings, scale: float):
    """Law (14) for the Section IV robot with diagonal gains in plain float arithmetic.

    The same mathematics as laws/smc.py through `BatchLaw` (a test checks agreement),
    several times faster; the constants are bound as closure variables so one step is a
    single Python frame.
    """
    g: SmcGains = settings.gains
    lam, k, k_d = (np.asarray(x, dtype=float) for x in (settings.lambda_, g.k, g.k_d))
    l1, l2 = float(lam[0, 0]), float(lam[1, 1])
    k1, k2 = float(k[0, 0]), float(k[1, 1])
    d1, d2 = float(k_d[0, 0]), float(k_d[1, 1])
    lemma1 = g.eta_mode == "lemma1"
    eta_c = g.eta
    b1, b2, b3, b4 = g.bbar
    mode = SWITCHING.index(g.switching)
    inv_phi = 1.0 / g.boundary_layer
    lim1, lim2 = (float(x) for x in settings.torque_limit)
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
            _check_finite(t, *(np.asarray(v, float).ravel() for v in (q, qd, zd, zd_dot,
                                                                      zd_ddot)))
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
        u1 = scale * (-k1 * s1 - gain * s1 - d1 * w1)
        u2 = scale * (-k2 * s2 - gain * s2 - d2 * w2)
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
