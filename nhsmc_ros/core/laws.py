"""The laws beside (14): their gains and the states they carry from one sample to the next.

- super-twisting on s (Levant 1993): u_st = -k1 |s|^(1/2) sign(s) + v, v' = -k2 sign(s);
- the adaptive bound of Remark 5: eta = beta_hat . phi with phi = [||zr''||, ||zr'||,
  ||zr'|| ||q'||, 1] (Lemma 1) and beta_hat' = gamma (phi ||s|| - sigma (beta_hat - beta0)),
  projected onto [0, beta_max] (Ge's robust adaptive design with sigma-modification);
- a per-output PID with velocity feed-forward (joint_trajectory_controller, effort interface);
- computed-torque PD on the controller's model: u = Mbar (z_d'' - kd e' - kp e) + Cbar z'.

Integral states advance by forward Euler with the time between two samples: the increment
found at sample k is applied at sample k + 1, with t_{k+1} - t_k (a repeated or refused state
does not advance them; a gap longer than MAX_DT counts as MAX_DT). While a torque limit clips
the answer, an integrator does not move in the direction that deepens the clipping
(conditional integration, Astrom and Hagglund).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .systems import Array, ParameterError

LAWS = ("smc", "super_twisting", "pid", "computed_torque")
"""`controller.law`: law (14) (`smc`), super-twisting on s, or one of the two baselines."""

MAX_DT = 0.1
"""Longest step in s of an integral state (a longer gap in the states is not integrated)."""


def per_channel(value, p: int, name: str, positive: bool = False, allow_inf: bool = False
                ) -> Array:
    """p values from 1 or p; finite (or inf where allowed) and >= 0 (> 0 if `positive`)."""
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size == 1:
        arr = np.full(p, arr[0])
    if arr.size != p:
        raise ParameterError(name, f"needs 1 or {p} values, got {arr.size}")
    if np.any(np.isnan(arr)) or (not allow_inf and not np.all(np.isfinite(arr))):
        raise ParameterError(name, f"must be finite, got {arr.tolist()}")
    if np.any(arr <= 0.0) if positive else np.any(arr < 0.0):
        raise ParameterError(name, f"must be {'>' if positive else '>='} 0, got "
                             f"{arr.tolist()}")
    return arr


@dataclass(frozen=True)
class SuperTwistingGains:
    """k1, k2 per channel (Levant's lambda, alpha in u units); `linear_term` keeps -K s and
    `robust_term` the eta^2 term of (14); |v| <= v_max (inf = only the anti-windup)."""

    k1: Array | list[float] | float = field(default_factory=lambda: [9.0])
    k2: Array | list[float] | float = field(default_factory=lambda: [70.0])
    linear_term: bool = True
    robust_term: bool = True
    v_max: Array | list[float] | float = field(default_factory=lambda: [math.inf])

    def validated(self, p: int) -> "SuperTwistingGains":
        return SuperTwistingGains(per_channel(self.k1, p, "super_twisting.k1", True),
                                  per_channel(self.k2, p, "super_twisting.k2", True),
                                  bool(self.linear_term), bool(self.robust_term),
                                  per_channel(self.v_max, p, "super_twisting.v_max", True,
                                              allow_inf=True))


@dataclass(frozen=True)
class AdaptiveGains:
    """Remark 5: beta_hat(0) = beta0, rates gamma, leakage sigma (1/s), limits beta_max."""

    beta0: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    gamma: tuple[float, ...] = (0.05, 0.05, 0.05, 2.0)
    sigma: float = 0.05
    beta_max: tuple[float, ...] = (5.0, 5.0, 5.0, 50.0)

    def validated(self) -> "AdaptiveGains":
        beta0 = per_channel(self.beta0, 4, "adaptive.beta0")
        beta_max = per_channel(self.beta_max, 4, "adaptive.beta_max", True)
        if np.any(beta0 > beta_max):
            raise ParameterError("adaptive.beta0", f"must be <= adaptive.beta_max "
                                 f"{beta_max.tolist()}, got {beta0.tolist()}")
        sigma = float(self.sigma)
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise ParameterError("adaptive.sigma", f"must be finite and >= 0, got {sigma!r}")
        return AdaptiveGains(tuple(beta0.tolist()),
                             tuple(per_channel(self.gamma, 4, "adaptive.gamma").tolist()),
                             sigma, tuple(beta_max.tolist()))


@dataclass(frozen=True)
class PidGains:
    """u = ff_velocity_scale z_d' - kp e - ki integral(e) - kd e' per output, |ki integral|
    <= i_clamp (control_toolbox's i_clamp)."""

    kp: Array | list[float] | float = field(default_factory=lambda: [40.0])
    ki: Array | list[float] | float = field(default_factory=lambda: [20.0])
    kd: Array | list[float] | float = field(default_factory=lambda: [10.0])
    ff_velocity_scale: Array | list[float] | float = field(default_factory=lambda: [0.0])
    i_clamp: Array | list[float] | float = field(default_factory=lambda: [math.inf])

    def validated(self, p: int) -> "PidGains":
        return PidGains(*(per_channel(getattr(self, f), p, f"pid.{f}", allow_inf=f == "i_clamp")
                          for f in ("kp", "ki", "kd", "ff_velocity_scale", "i_clamp")))


@dataclass(frozen=True)
class ComputedTorqueGains:
    """Computed-torque PD on the model: z'' = z_d'' - kd e' - kp e, no robust term."""

    kp: Array | list[float] | float = field(default_factory=lambda: [40.0])
    kd: Array | list[float] | float = field(default_factory=lambda: [14.0])

    def validated(self, p: int) -> "ComputedTorqueGains":
        return ComputedTorqueGains(per_channel(self.kp, p, "computed_torque.kp", True),
                                   per_channel(self.kd, p, "computed_torque.kd", True))


class Integrator:
    """An integral state x with forward-Euler increments applied at the next sample, reset to
    x0, kept in [lo, hi]."""

    def __init__(self, x0: Array, lo: Array, hi: Array) -> None:
        self.x0, self.lo, self.hi = np.asarray(x0, float), lo, hi
        self.reset()

    def reset(self) -> None:
        self.x = self.x0.copy()
        self._rate: Array | None = None
        self._t: float | None = None

    def take(self, other: "Integrator") -> None:
        """Continue from `other`'s state, within this one's limits."""
        self.x = np.clip(other.x, self.lo, self.hi)
        self._rate, self._t = other._rate, other._t

    def advance(self, t: float) -> Array:
        """x at sample time t: the last increment rate applied over t - t_last."""
        if self._t is not None and self._rate is not None:
            dt = min(max(t - self._t, 0.0), MAX_DT)
            self.x = np.clip(self.x + dt * self._rate, self.lo, self.hi)
        self._t = t
        self._rate = None
        return self.x

    def rate(self, rate: Array) -> None:
        """x' until the next sample."""
        self._rate = rate

    def hold_deepening(self, u: Array, sign: float, clipping: Array | bool = True) -> None:
        """While a torque limit clips: no increment that grows |u| (x enters u with `sign`).
        `clipping`: which of a batch's runs (core/batch.py: x of shape (k, N)) are clipped."""
        if self._rate is not None:
            self._rate = np.where(clipping & (sign * self._rate * u > 0.0), 0.0, self._rate)


def lemma1_regressor(zr_dot: Array, zr_ddot: Array, qd: Array) -> Array:
    """phi of Lemma 1: eta = bbar . phi."""
    nzr = float(np.linalg.norm(zr_dot))
    return np.array([float(np.linalg.norm(zr_ddot)), nzr, nzr * float(np.linalg.norm(qd)),
                     1.0])
