"""What the controller takes for q and q' when the measurements are not the state: encoder
angles, noisy positions and rates (`controller.estimator.*`, docs/control.md).

- `kalman`: per coordinate a Kalman filter of (q, q', b) with q'' = a + b, where a is the
  acceleration the controller's model gives for the torque it applied last (`model`, the
  reduced form of (1)-(2); without it a = 0) and b, what the model does not know (disturbance,
  model error), a random walk of intensity `bias_drift`. It measures q (std `q_std`) and, when
  `qd_std` is finite, q' too. Discretised exactly for the time between two samples.
- `levant`: the first-order robust exact differentiator (Levant 1998, 2003) of each measured
  coordinate, z0' = -1.5 L^(1/2) |z0 - q|^(1/2) sign(z0 - q) + z1, z1' = -1.1 L sign(z0 - q),
  with |q''| <= L (`lipschitz`), advanced by forward Euler; q is used as measured, q' = z1.

One estimator follows one robot (q of shape (n,)). The first sample, and the first after a gap
longer than MAX_DT (or a `reset`), starts the estimate at the measurement; a sample with the
time of the last one gives the last estimate again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .laws.base import MAX_DT, per_channel
from .arrays import Array
from .errors import ParameterError
from .specs import ParamSpec
from .systems import NonholonomicSystem

KINDS = ("none", "kalman", "levant")

LEVANT_GAINS = (1.5, 1.1)
"""lambda1, lambda0 of the first-order differentiator (Levant 2003)."""


@dataclass(frozen=True)
class EstimatorSettings:
    """`controller.estimator.*`: the kind and, per coordinate (1 or n values), its noise and
    bounds."""

    kind: str = "none"
    q_std: tuple[float, ...] = (1e-3,)
    qd_std: tuple[float, ...] = (math.inf,)
    bias_drift: tuple[float, ...] = (1.0,)
    model: bool = True
    lipschitz: tuple[float, ...] = (10.0,)

    @property
    def active(self) -> bool:
        return self.kind != "none"


_D = EstimatorSettings()
_P = "controller.estimator."
SPECS = (
    ParamSpec(_P + "type", _D.kind, "what the law takes for q and q': none (the measurements), "
              "kalman (model-aided Kalman filter per coordinate) or levant (robust exact "
              "differentiator of q) (docs/control.md)", KINDS),
    ParamSpec(_P + "q_std", list(_D.q_std),
              "estimator: std of the measured q, 1 or n values (encoders: step / sqrt(12))"),
    ParamSpec(_P + "qd_std", list(_D.qd_std),
              "kalman: std of the measured q', 1 or n values (inf: q' not used, positions "
              "only)", allow_inf=True),
    ParamSpec(_P + "bias_drift", list(_D.bias_drift),
              "kalman: intensity of what the model does not know, a random walk of q'' in "
              "units/s^2 per s^(1/2), 1 or n values"),
    ParamSpec(_P + "model", _D.model,
              "kalman: predict with the model's acceleration at the last torque"),
    ParamSpec(_P + "lipschitz", list(_D.lipschitz),
              "levant: the bound L of |q''|, 1 or n values"),
)


def settings_from(values: Mapping[str, Any]) -> EstimatorSettings:
    """`controller.estimator.*` of resolved parameter values."""
    return EstimatorSettings(values[_P + "type"], tuple(values[_P + "q_std"]),
                             tuple(values[_P + "qd_std"]), tuple(values[_P + "bias_drift"]),
                             values[_P + "model"], tuple(values[_P + "lipschitz"]))


class VelocityEstimator:
    """`update(t, q, q', tau)` once per sample: the estimate of (q, q') at t, where tau is the
    torque applied since the last sample."""

    def __init__(self, settings: EstimatorSettings, system: NonholonomicSystem) -> None:
        if settings.kind not in KINDS:
            raise ParameterError("estimator.type", f"must be one of {KINDS}, got "
                                 f"{settings.kind!r}")
        n = system.n
        self.settings = settings
        self.system = system
        self.r_q = per_channel(settings.q_std, n, "estimator.q_std", positive=True) ** 2
        self.r_qd = per_channel(settings.qd_std, n, "estimator.qd_std", positive=True,
                                allow_inf=True) ** 2
        self.drift = per_channel(settings.bias_drift, n, "estimator.bias_drift") ** 2
        self.lipschitz = per_channel(settings.lipschitz, n, "estimator.lipschitz",
                                     positive=True)
        self._uses_rate = bool(np.all(np.isfinite(self.r_qd)))
        if np.any(np.isfinite(self.r_qd)) and not self._uses_rate:
            raise ParameterError("estimator.qd_std", "must be finite for every coordinate or "
                                 f"inf for every one, got {list(settings.qd_std)}")
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next sample starts it again."""
        self._t: float | None = None
        self._x: tuple[Array, ...] = ()
        self._P: tuple[Array, ...] = ()
        self._out: tuple[Array, Array] = (np.zeros(0), np.zeros(0))

    def take(self, other: "VelocityEstimator") -> None:
        """Continue from the estimate of `other` (new gains, same estimator)."""
        if other.settings.kind == self.settings.kind:
            self._t, self._x, self._P, self._out = other._t, other._x, other._P, other._out

    def update(self, t: float, q: Array, qd: Array, tau: Array | None) -> tuple[Array, Array]:
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        last = self._t
        if last is not None and t == last:
            return self._out
        if last is None or not (0.0 < t - last <= MAX_DT):
            self._start(q, qd)
        elif self.settings.kind == "kalman":
            self._kalman(t - last, q, qd, tau)
        else:
            self._levant(t - last, q)
        self._t = t
        return self._out

    def _start(self, q: Array, qd: Array) -> None:
        if self.settings.kind == "levant":
            self._x = (q, qd)
            self._out = (q, qd)
            return
        rate = qd if self._uses_rate else np.zeros_like(q)
        zero = np.zeros_like(q)
        self._x = (q, rate, zero)
        var_rate = np.where(np.isfinite(self.r_qd), self.r_qd, 1.0)
        self._P = (self.r_q + zero, zero, zero, var_rate + zero, zero, 1.0 + zero)
        self._out = (q, rate)

    def _kalman(self, dt: float, q: Array, qd: Array, tau: Array | None) -> None:
        xq, xv, xb = self._x
        acc = xb
        if self.settings.model and tau is not None:
            acc = xb + self.system.acceleration(xq, xv, np.asarray(tau, dtype=float))
        columns = (self.drift, self.r_q, self.r_qd, *self._x, *self._P, acc, q, qd)
        # per coordinate in floats: on n values numpy's cost per call would dominate
        rows = np.array([_kalman_step(dt, self._uses_rate, *c)
                         for c in zip(*(v.tolist() for v in columns))]).T
        self._x, self._P = tuple(rows[:3]), tuple(rows[3:])
        self._out = (rows[0], rows[1])

    def _levant(self, dt: float, q: Array) -> None:
        l1, l0 = LEVANT_GAINS
        z0, z1 = self._x
        err = z0 - q
        sign = np.sign(err)
        z0 = z0 + dt * (-l1 * np.sqrt(self.lipschitz * np.abs(err)) * sign + z1)
        z1 = z1 - dt * l0 * self.lipschitz * sign
        self._x = (z0, z1)
        self._out = (q, z1)


def _kalman_step(dt, rate, w, r_q, r_qd, xq, xv, xb, p00, p01, p02, p11, p12, p22, acc, q, qd):
    """One step of the filter of (q, q', b) for one coordinate, written out per entry of
    the symmetric covariance: F = [[1, dt, dt^2/2], [0, 1, dt],
    [0, 0, 1]], q'' = acc (the model's, plus b), white noise of intensity w on b', measured q
    (variance r_q) and, if `rate`, q' (r_qd). Returns (q, q', b) and the covariance."""
    h = 0.5 * dt * dt
    xq, xv = xq + dt * xv + h * acc, xv + dt * acc
    u00, u01, u02 = p00 + dt * p01 + h * p02, p01 + dt * p11 + h * p12, p02 + dt * p12 + h * p22
    u10, u11, u12 = p01 + dt * p02, p11 + dt * p12, p12 + dt * p22
    n00 = u00 + dt * u01 + h * u02 + w * dt ** 5 / 20.0
    n01 = u10 + dt * u11 + h * u12 + w * dt ** 4 / 8.0
    n02 = u02 + w * dt ** 3 / 6.0
    n11 = u11 + dt * u12 + w * dt ** 3 / 3.0
    n12 = u12 + w * h
    n22 = p22 + w * dt
    r0 = q - xq
    if not rate:
        s00 = n00 + r_q
        k0, k1, k2 = n00 / s00, n01 / s00, n02 / s00
        return (xq + k0 * r0, xv + k1 * r0, xb + k2 * r0, n00 - k0 * n00, n01 - k0 * n01,
                n02 - k0 * n02, n11 - k1 * n01, n12 - k1 * n02, n22 - k2 * n02)
    s00, s11 = n00 + r_q, n11 + r_qd
    det = s00 * s11 - n01 * n01
    r1 = qd - xv
    a0, a1, a2 = (n00 * s11 - n01 * n01) / det, (n01 * s11 - n11 * n01) / det, \
        (n02 * s11 - n12 * n01) / det
    b0, b1, b2 = (n01 * s00 - n00 * n01) / det, (n11 * s00 - n01 * n01) / det, \
        (n12 * s00 - n02 * n01) / det
    return (xq + a0 * r0 + b0 * r1, xv + a1 * r0 + b1 * r1, xb + a2 * r0 + b2 * r1,
            n00 - a0 * n00 - b0 * n01, n01 - a0 * n01 - b0 * n11, n02 - a0 * n02 - b0 * n12,
            n11 - a1 * n01 - b1 * n11, n12 - a1 * n02 - b1 * n12, n22 - a2 * n02 - b2 * n12)
