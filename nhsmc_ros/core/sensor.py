"""What the controller measures of the plant: q and q' with seeded Gaussian noise, q quantised
as an encoder does (`q_step`), q' as a drive reports it from the quantised q (its change over
the last `qd_difference` samples), and a delay of a whole number of samples (the values of
`delay` samples before, under the current stamp)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .systems import Array


@dataclass(frozen=True)
class SensorModel:
    """Standard deviations of the noise on q and q' (1 or n values each; empty = none), its
    seed, and the measurement delay in samples."""

    q_std: tuple[float, ...] = ()
    qd_std: tuple[float, ...] = ()
    seed: int = 0
    delay: int = 0
    q_step: tuple[float, ...] = ()
    """Quantum of each coordinate (1 or n values; 0 or empty: none)."""
    qd_difference: int = 0
    """Samples over which q' is the measured q's change (0: q' is measured itself)."""

    @property
    def exact(self) -> bool:
        return not (any(self.q_std) or any(self.qd_std) or self.delay or self.encoders)

    @property
    def encoders(self) -> bool:
        """Quantised or differenced (the batch has no form for it)."""
        return bool(any(self.q_step) or self.qd_difference)


class Sensor:
    """Measurements of one plant sampled every `period` s: `measure(stamp, q, q')` once per
    sample; the same stamp again gives the same measurement (a repeated state)."""

    def __init__(self, model: SensorModel, n: int, period: float) -> None:
        self.model = model
        self._std = [_stds(v, n, name) for v, name in ((model.q_std, "plant.noise.q_std"),
                                                         (model.qd_std, "plant.noise.qd_std"))]
        self._step = _stds(model.q_step, n, "plant.noise.q_step")
        if model.delay < 0:
            raise ConfigError(f"plant.delay_samples must be >= 0, got {model.delay}")
        if model.qd_difference < 0:
            raise ConfigError(f"plant.noise.qd_difference must be >= 0, got "
                              f"{model.qd_difference}")
        self.period = period
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.model.seed)
        self._line: deque[tuple[Array, Array]] = deque(maxlen=self.model.delay + 1)
        self._past: deque[Array] = deque(maxlen=self.model.qd_difference + 1)
        self._last: tuple[int, Array, Array] | None = None

    def measure(self, stamp: int, q: Array, qd: Array) -> tuple[Array, Array]:
        if self.model.exact:
            return q, qd
        if self._last is not None and self._last[0] == stamp:
            return self._last[1], self._last[2]
        q_std, qd_std = self._std
        noisy = (np.asarray(q, float) + q_std * self._rng.standard_normal(len(q_std)),
                 np.asarray(qd, float) + qd_std * self._rng.standard_normal(len(qd_std)))
        if self.model.encoders:
            noisy = self._encoders(*noisy)
        self._line.append(noisy)
        out = self._line[0]
        self._last = (stamp, *out)
        return out

    def _encoders(self, q: Array, qd: Array) -> tuple[Array, Array]:
        step = self._step
        q = np.where(step > 0.0, np.round(q / np.where(step > 0.0, step, 1.0)) * step, q)
        if not self.model.qd_difference:
            return q, qd
        past = self._past
        past.append(q)
        if len(past) == 1:
            return q, qd
        return q, (q - past[0]) / ((len(past) - 1) * self.period)


def _stds(values: tuple[float, ...], n: int, name: str) -> Array:
    arr = np.asarray(values or [0.0], float)
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.size != n or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ConfigError(f"{name} needs 1 or {n} finite values >= 0, got {list(values)}")
    return arr
