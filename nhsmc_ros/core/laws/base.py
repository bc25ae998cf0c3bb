"""What every law shares: its entry in the registry (`Law`), its input over a batch axis
(`LawInput`), its gains' checks (`per_channel`, `GainMatrix`) and its integral states
(`Integrator`).

Vectors are rows over N runs: s of shape (p, N), one run (a node, `simulate`) is N = 1 and a
batch of scenarios (core/batch.py) is N > 1, through the same code. Integral states advance by
forward Euler with the time between two samples: the increment found at sample k is applied at
sample k + 1, with t_{k+1} - t_k (a repeated or refused state does not advance them; a gap
longer than MAX_DT counts as MAX_DT). While a torque limit clips the answer, an integrator does
not move in the direction that deepens the clipping (conditional integration, Astrom and
Hagglund).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np

from ..arrays import Array
from ..errors import ParameterError
from ..specs import ParamSpec
from ..systems import mv

MAX_DT = 0.1
"""Longest step in s of an integral state (a longer gap in the states is not integrated)."""


def per_channel(value: Any, p: int, name: str, positive: bool = False, allow_inf: bool = False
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


def as_gain_matrix(value: Any, p: int, name: str) -> Array:
    """A p x p symmetric positive-definite gain from a scalar, p diagonal entries or p*p
    entries."""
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


def finite_nonneg(name: str, value: float) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
        raise ParameterError(name, f"must be a finite number >= 0, got {value!r}")
    return float(value)


def rows(values: Sequence[Any]) -> Array:
    """The values of each run flattened, as rows over the runs: (k, N)."""
    return np.array([np.asarray(v, float).ravel() for v in values]).T.copy()


class GainMatrix:
    """A p x p gain per run (checked by `as_gain_matrix`): times a (p, N) vector as a matrix,
    or row by row when every run's is diagonal (the same products: the off-diagonal terms are
    exact zeros)."""

    def __init__(self, matrices: Sequence[Any]) -> None:
        mats = np.array([np.asarray(m, float) for m in matrices])
        p = mats.shape[1]
        self.diagonal = not np.any(mats * (1.0 - np.eye(p)))
        self.matrix = mats[0] if len(mats) == 1 else mats  # one run: a plain matrix product
        self.diag = mats[:, np.arange(p), np.arange(p)].T.copy()

    def __matmul__(self, vec: Array) -> Array:
        return self.diag * vec if self.diagonal else mv(self.matrix, vec)


class Integrator:
    """An integral state x of shape (k, N), forward-Euler increments applied at the next
    sample, reset to x0, kept in [lo, hi]. `name/i` names its entries; `sign` says how x
    enters u (for the anti-windup; None: it does not enter u directly)."""

    def __init__(self, name: str, x0: Array, lo: Array, hi: Array, sign: float | None = None
                 ) -> None:
        self.name, self.sign = name, sign
        self.x0, self.lo, self.hi = np.asarray(x0, float), lo, hi
        self.reset()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}/{i + 1}" for i in range(self.x0.shape[0]))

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
            self.x = np.minimum(self.hi, np.maximum(self.lo, self.x + dt * self._rate))
        self._t = t
        self._rate = None
        return self.x

    def rate(self, rate: Array | None) -> None:
        """x' until the next sample (None: no increment)."""
        self._rate = rate

    def hold_deepening(self, u: Array, clipping: Array) -> None:
        """While a torque limit clips (`clipping`: which runs, (N,)): no increment that grows
        |u|."""
        if self._rate is not None and self.sign is not None:
            self._rate = np.where(clipping & (self.sign * self._rate * u > 0.0), 0.0,
                                  self._rate)


Dynamics = Callable[[Array, Array], Array]
"""(a, w) -> Mbar a + Cbar w + R^T G of the controller's model, (p, N): the terms of the
reduced dynamics (11)-(12) that a model-based law needs."""


class LawInput:
    """One sample of N runs: e (8), e' and s (10), z_r' and z_r'' (9), z_d' and z_d'', the
    measured q', Lambda and the model's reduced dynamics."""

    def __init__(self, t: float, e: Array, e_dot: Array, s: Array, zd_dot: Array,
                 zd_ddot: Array, qd: Array, lam: GainMatrix, dynamics: Dynamics) -> None:
        self.t, self.e, self.e_dot, self.s = t, e, e_dot, s
        self.zd_dot, self.zd_ddot, self.qd, self.lam, self.dynamics = (zd_dot, zd_ddot, qd,
                                                                       lam, dynamics)
        self.norm_s = np.hypot.reduce(s, axis=0)
        """||s|| per run (no overflow for a diverging state)."""
        self._zr: tuple[Array, Array] | None = None

    @property
    def zr_dot(self) -> Array:
        return self._reference_rates()[0]

    @property
    def zr_ddot(self) -> Array:
        return self._reference_rates()[1]

    def _reference_rates(self) -> tuple[Array, Array]:
        """z_r' and z_r'' of (9), computed once when a law asks."""
        if self._zr is None:
            self._zr = (self.zd_dot - self.lam @ self.e, self.zd_ddot - self.lam @ self.e_dot)
        return self._zr


class Law(ABC):
    """A control law: u of Ebar tau = u for N runs (one gains object each). A law is one
    module under core/laws/ holding its gains (a frozen dataclass with `validated(p)`), its
    ParamSpecs, its integral states and this class, registered by name (`register`)."""

    name: ClassVar[str]
    """Its `controller.law` value."""
    description: ClassVar[str]
    gains_type: ClassVar[type]
    """The frozen dataclass of its gains; its default instance is the law's defaults."""
    specs: ClassVar[tuple[ParamSpec, ...]] = ()
    """Every parameter it reads (its own, and those it shares with another law)."""
    acceleration_gains: ClassVar[bool] = False
    """Its u is the model's inertia times its gains' terms already (computed torque):
    `controller.gain_units` does not scale it."""

    def __init__(self, gains: Sequence[Any], p: int) -> None:
        self.gains, self.p, self.runs = gains, p, len(gains)
        self.states: tuple[Integrator, ...] = ()

    @classmethod
    @abstractmethod
    def gains_from(cls, values: Mapping[str, Any]) -> Any:
        """Its gains from resolved parameter values (checked by `validated` later)."""

    @classmethod
    def used(cls, values: Mapping[str, Any]) -> tuple[str, ...]:
        """The parameters it reads with these values (nhsmc compare's recommended set)."""
        return tuple(s.name for s in cls.specs)

    @classmethod
    def batch_key(cls, gains: Any) -> tuple[Any, ...]:
        """What runs of one batch must share: the choices among the gains (their text and
        true/false fields); the numbers may differ from run to run."""
        return tuple((f.name, getattr(gains, f.name)) for f in dataclasses.fields(gains)
                     if isinstance(getattr(gains, f.name), (str, bool)))

    def column(self, field: str) -> Array:
        """A gain field of every run as rows: (k, N)."""
        return rows([getattr(g, field) for g in self.gains])

    @abstractmethod
    def step(self, x: LawInput) -> tuple[Array, Array | float]:
        """u (p, N) and eta (per run, or one float for all) at sample x; the integral states
        advanced to x.t and their next rates set."""

    @property
    def internal_names(self) -> tuple[str, ...]:
        return tuple(n for state in self.states for n in state.names)

    def reset(self) -> None:
        for state in self.states:
            state.reset()

    def take(self, other: "Law") -> None:
        """Continue from `other`'s integral states where they have the same names."""
        theirs = {s.name: s for s in other.states}
        for state in self.states:
            if state.name in theirs and theirs[state.name].x.shape == state.x.shape:
                state.take(theirs[state.name])

    def discard_rates(self) -> None:
        """No increment from the last step (its torque was not finite)."""
        for state in self.states:
            state.rate(None)

    def hold_deepening(self, u: Array, clipping: Array) -> None:
        for state in self.states:
            state.hold_deepening(u, clipping)

    def internal(self) -> Array:
        """The integral states stacked: (k, N)."""
        return np.concatenate([s.x for s in self.states]) if self.states else np.zeros(
            (0, self.runs))
