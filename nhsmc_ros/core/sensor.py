"""What the controller measures of the plant: q and q' with seeded Gaussian noise, q quantised
as an encoder does (`q_step`), q' as a drive reports it from the quantised q (its change over
the last `qd_difference` samples), and a delay of a whole number of samples (the values of
`delay` samples before, under the current stamp)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ConfigError
from .specs import SEED_MAX, ParamSpec
from .arrays import Array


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
        """Quantised or differenced."""
        return bool(any(self.q_step) or self.qd_difference)


NOISE_SPECS = (
    ParamSpec("plant.noise.q_std", [], "measurement noise: std of q per coordinate (1 or n "
              "values; empty = none), in the units of q"),
    ParamSpec("plant.noise.qd_std", [], "measurement noise: std of q' (1 or n values)"),
    ParamSpec("plant.noise.seed", 0, "measurement noise: seed", min_value=0,
              max_value=SEED_MAX),
    ParamSpec("plant.noise.q_step", [], "encoders: quantum of each measured coordinate (1 or "
              "n values, 0 = none; a 4096-tick wheel: 2 pi / 4096 rad)"),
    ParamSpec("plant.noise.qd_difference", 0, "encoders: q' measured as the change of the "
              "measured q over this many samples, as a drive reports it (0: q' measured "
              "itself)", min_value=0, max_value=1000),
)
"""plant.noise.*: what the controller measures of the plant."""
DELAY_SPEC = ParamSpec(
    "plant.delay_samples", 0, "measurement delay: the state published (and used) is that of "
    "this many samples before", min_value=0, max_value=1000)


CHUNK = 256
"""Samples per block of noise draws (each run's generator draws (CHUNK, 2 n) at once: the
same numbers as one sample at a time)."""


class Sensors:
    """Measurements of N plants sampled every `period` s, one call of `measure(q, q')` ((n, N)
    each) per sample: the one form of the noise, the encoders and the delay. The runs share
    `qd_difference`; the rest may differ per run."""

    def __init__(self, models: Sequence[SensorModel], n: int, period: float) -> None:
        first = models[0]
        if any(m.qd_difference != first.qd_difference for m in models):
            raise ConfigError("plant.noise.qd_difference must be the same in every run of a "
                              "batch")
        for m in models:
            if m.delay < 0:
                raise ConfigError(f"plant.delay_samples must be >= 0, got {m.delay}")
            if m.qd_difference < 0:
                raise ConfigError(f"plant.noise.qd_difference must be >= 0, got "
                                  f"{m.qd_difference}")
        self.models, self.n, self.period = tuple(models), n, period
        self.exact = all(m.exact for m in models)
        self.encoders = any(m.encoders for m in models)
        self.q_std, self.qd_std, self.q_step = (np.array([_stds(getattr(m, f), n, name)
                                                          for m in models]).T
                                                for f, name in (
            ("q_std", "plant.noise.q_std"), ("qd_std", "plant.noise.qd_std"),
            ("q_step", "plant.noise.q_step")))
        self.delay = np.array([m.delay for m in models], dtype=np.int64)
        self.difference = first.qd_difference
        self.reset()

    def reset(self) -> None:
        runs = len(self.models)
        self._rngs = [np.random.default_rng(m.seed) for m in self.models]
        self._k = 0
        self._draws = np.zeros((0, 2 * self.n, runs))
        self._line = np.zeros((int(self.delay.max()) + 1, 2 * self.n, runs))
        self._past = np.zeros((self.difference + 1, self.n, runs))

    def measure(self, q: Array, qd: Array) -> tuple[Array, Array]:
        k, n = self._k, self.n
        self._k += 1
        j = k % CHUNK
        if j == 0:  # (CHUNK, 2n, N): each run's generator draws its own block
            self._draws = np.stack([rng.standard_normal((CHUNK, 2 * n))
                                    for rng in self._rngs], axis=2)
        z = self._draws[j]
        mq, mqd = q + self.q_std * z[:n], qd + self.qd_std * z[n:]
        if self.encoders:
            mq, mqd = self._encoders(k, mq, mqd)
        depth = len(self._line)
        self._line[k % depth] = np.concatenate([mq, mqd])
        out = self._line[np.maximum(k - self.delay, 0) % depth, :, np.arange(len(self.delay))].T
        return out[:n], out[n:]

    def _encoders(self, k: int, q: Array, qd: Array) -> tuple[Array, Array]:
        step = self.q_step
        q = np.where(step > 0.0, np.round(q / np.where(step > 0.0, step, 1.0)) * step, q)
        if not self.difference:
            return q, qd
        depth = len(self._past)
        self._past[k % depth] = q
        if k == 0:
            return q, qd
        back = min(k, self.difference)
        return q, (q - self._past[(k - back) % depth]) / (back * self.period)


class Sensor:
    """Measurements of one plant sampled every `period` s: `measure(stamp, q, q')` once per
    sample; the same stamp again gives the same measurement (a repeated state)."""

    def __init__(self, model: SensorModel, n: int, period: float) -> None:
        self.model = model
        self._one = Sensors([model], n, period)
        self.reset()

    def reset(self) -> None:
        self._one.reset()
        self._last: tuple[int, Array, Array] | None = None

    def measure(self, stamp: int, q: Array, qd: Array) -> tuple[Array, Array]:
        if self.model.exact:
            return q, qd
        if self._last is not None and self._last[0] == stamp:
            return self._last[1], self._last[2]
        mq, mqd = self._one.measure(np.asarray(q, float)[:, None], np.asarray(qd, float)[:, None])
        self._last = (stamp, mq[:, 0], mqd[:, 0])
        return self._last[1], self._last[2]


def _stds(values: tuple[float, ...], n: int, name: str) -> Array:
    arr = np.asarray(values or [0.0], float)
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.size != n or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ConfigError(f"{name} needs 1 or {n} finite values >= 0, got {list(values)}")
    return arr
