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

Both work over a batch axis (arrays of shape (..., n)). The first sample, and the first after a
gap longer than MAX_DT (or a `reset`), starts the estimate at the measurement; a sample with the
time of the last one gives the last estimate again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .laws import MAX_DT, per_channel
from .systems import Array, NonholonomicSystem, ParameterError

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
        self._x: Array = np.zeros(0)
        self._P: Array = np.zeros(0)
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
        if last is None or not (0.0 < t - last <= MAX_DT) or self._x.shape[:-1] != q.shape:
            self._start(q, qd)
        elif self.settings.kind == "kalman":
            self._kalman(t - last, q, qd, tau)
        else:
            self._levant(t - last, q)
        self._t = t
        return self._out

    def _start(self, q: Array, qd: Array) -> None:
        rate = qd if self._uses_rate or self.settings.kind == "levant" else np.zeros_like(q)
        if self.settings.kind == "levant":
            self._x = np.stack([q, qd], axis=-1)
            self._out = (q, qd)
            return
        self._x = np.stack([q, rate, np.zeros_like(q)], axis=-1)
        var_rate = np.where(np.isfinite(self.r_qd), self.r_qd, 1.0)
        diag = np.stack(np.broadcast_arrays(self.r_q, var_rate, np.ones_like(q)), axis=-1)
        self._P = diag[..., :, None] * np.eye(3)
        self._out = (q, rate)

    def _kalman(self, dt: float, q: Array, qd: Array, tau: Array | None) -> None:
        x, P = self._x, self._P
        F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        Q = np.array([[dt ** 5 / 20.0, dt ** 4 / 8.0, dt ** 3 / 6.0],
                      [dt ** 4 / 8.0, dt ** 3 / 3.0, dt * dt / 2.0],
                      [dt ** 3 / 6.0, dt * dt / 2.0, dt]])
        if self.settings.model and tau is not None:
            a = self._acceleration(x[..., 0], x[..., 1], tau)
            x = x @ F.T + a[..., None] * np.array([0.5 * dt * dt, dt, 0.0])
        else:
            x = x @ F.T
        P = F @ P @ F.T + self.drift[..., None, None] * Q
        if self._uses_rate:
            z = np.stack([q, qd], axis=-1)
            R = np.stack([self.r_q, self.r_qd], axis=-1)
            S = P[..., :2, :2] + R[..., :, None] * np.eye(2)
            gain = P[..., :, :2] @ np.linalg.inv(S)
            x = x + (gain @ (z - x[..., :2])[..., None])[..., 0]
            P = P - gain @ P[..., :2, :]
        else:
            gain = P[..., :, 0] / (P[..., 0, 0] + self.r_q)[..., None]
            x = x + gain * (q - x[..., 0])[..., None]
            P = P - gain[..., :, None] * P[..., 0, None, :]
        self._x, self._P = x, 0.5 * (P + np.swapaxes(P, -1, -2))
        self._out = (x[..., 0], x[..., 1])

    def _acceleration(self, q: Array, qd: Array, tau: Array) -> Array:
        if q.ndim == 1:
            return self.system.acceleration(q, qd, np.asarray(tau, dtype=float))
        return np.stack([self.system.acceleration(qi, qdi, np.asarray(ti, dtype=float))
                         for qi, qdi, ti in zip(q, qd, np.broadcast_to(tau, (len(q),) + np.shape(
                             tau)[-1:]))])

    def _levant(self, dt: float, q: Array) -> None:
        l1, l0 = LEVANT_GAINS
        z0, z1 = self._x[..., 0], self._x[..., 1]
        err = z0 - q
        sign = np.sign(err)
        z0 = z0 + dt * (-l1 * np.sqrt(self.lipschitz * np.abs(err)) * sign + z1)
        z1 = z1 - dt * l0 * self.lipschitz * sign
        self._x = np.stack([z0, z1], axis=-1)
        self._out = (q, z1)

