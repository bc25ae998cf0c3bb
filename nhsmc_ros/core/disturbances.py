"""External disturbances d(t) in R^n of (1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .systems import Array
from .errors import ConfigError

KINDS = ("none", "paper", "constant", "sinusoid", "random")


@dataclass(frozen=True)
class Disturbance:
    """d(t): none; the paper's d = [0, sin t, cos t, 0, ...] (docs/paper-notes.md); constant
    `value`; sinusoid `amplitude` * sin(2 pi `frequency` t + `phase`); or band-limited random noise
    (a seeded sum of `components` sinusoids below `cutoff` Hz with RMS `std` per coordinate);
    any of them times `scale`.
    """

    n: int
    kind: str = "none"
    value: tuple[float, ...] = ()
    amplitude: tuple[float, ...] = ()
    frequency: float = 1.0
    phase: float = 0.0
    std: float = 0.0
    cutoff: float = 5.0
    seed: int = 0
    components: int = 32
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"disturbance type must be one of {KINDS}, got {self.kind!r}")
        for name in ("value", "amplitude"):
            vec = getattr(self, name)
            if vec and len(vec) != self.n:
                raise ConfigError(f"disturbance {name} needs {self.n} values, got {len(vec)}")
            if not all(math.isfinite(v) for v in vec):
                raise ConfigError(f"disturbance {name} must be finite")
        for name in ("frequency", "phase", "std", "cutoff", "scale"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"disturbance {name} must be finite")
        if self.kind == "random" and (self.cutoff <= 0.0 or self.std < 0.0 or self.components < 1):
            raise ConfigError("random disturbance needs cutoff > 0, std >= 0 and components >= 1")
        if self.kind == "random":
            rng = np.random.default_rng(self.seed)
            freqs = rng.uniform(0.0, self.cutoff, size=(self.n, self.components))
            phases = rng.uniform(0.0, 2.0 * math.pi, size=(self.n, self.components))
            object.__setattr__(self, "_w", 2.0 * math.pi * freqs)
            object.__setattr__(self, "_ph", phases)
            object.__setattr__(self, "_gain", self.std * math.sqrt(2.0 / self.components))

    def at(self, t: float) -> tuple[float, ...]:
        """d(t) as floats (the plant's scalar fast path)."""
        if self.kind == "none":
            return (0.0,) * self.n
        if self.kind == "paper" and self.scale == 1.0:
            return ((0.0, math.sin(t), math.cos(t)) + (0.0,) * self.n)[:self.n]
        return tuple(self(t).tolist())

    def __call__(self, t: float) -> Array:
        d = self._unscaled(t)
        return d * self.scale if self.scale != 1.0 else d

    def _unscaled(self, t: float) -> Array:
        n = self.n
        if self.kind == "none":
            return np.zeros(n)
        if self.kind == "paper":
            out = np.zeros(n)
            out[1] = math.sin(t)
            if n > 2:
                out[2] = math.cos(t)
            return out
        if self.kind == "constant":
            return np.array(self.value, dtype=float) if self.value else np.zeros(n)
        if self.kind == "sinusoid":
            amp = np.array(self.amplitude, dtype=float) if self.amplitude else np.zeros(n)
            return amp * math.sin(2.0 * math.pi * self.frequency * t + self.phase)
        return self._gain * np.sin(self._w * t + self._ph).sum(axis=1)  # type: ignore[attr-defined]
