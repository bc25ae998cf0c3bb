"""External disturbances d(t) in R^n of (1)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .arrays import Array
from .errors import ConfigError
from .specs import SEED_MAX, ParamSpec

KINDS = ("none", "paper", "constant", "sinusoid", "random")


SPECS = (
    ParamSpec("plant.disturbance.type", "paper", "d(t) of (1)", KINDS),
    ParamSpec("plant.disturbance.value", [], "constant d (n values)"),
    ParamSpec("plant.disturbance.amplitude", [], "sinusoid amplitude (n values)"),
    ParamSpec("plant.disturbance.frequency", 1.0, "sinusoid frequency in Hz"),
    ParamSpec("plant.disturbance.phase", 0.0, "sinusoid phase in rad"),
    ParamSpec("plant.disturbance.std", 0.1, "random: RMS per coordinate", min_value=0.0),
    ParamSpec("plant.disturbance.cutoff", 5.0, "random: band limit in Hz", min_value=1e-9),
    ParamSpec("plant.disturbance.seed", 0, "random: seed", min_value=0, max_value=SEED_MAX),
    ParamSpec("plant.disturbance.scale", 1.0, "factor on d(t) of any type (the paper's too)"),
)
"""plant.disturbance.*: d(t) of (1)."""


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
    random_w: Array = field(init=False, repr=False, compare=False)
    """random: angular frequencies (n, components), drawn from `seed`."""
    random_phase: Array = field(init=False, repr=False, compare=False)
    random_gain: float = field(init=False, repr=False, compare=False)
    _one: "Disturbances" = field(init=False, repr=False, compare=False)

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
            object.__setattr__(self, "random_w", 2.0 * math.pi * freqs)
            object.__setattr__(self, "random_phase", phases)
            object.__setattr__(self, "random_gain", self.std * math.sqrt(2.0 / self.components))
        object.__setattr__(self, "_one", Disturbances([self]))

    def at(self, t: float) -> tuple[float, ...]:
        """d(t) as floats (the plants' scalar fast paths; the paper's d in closed form)."""
        if self.kind == "none":
            return (0.0,) * self.n
        if self.kind == "paper" and self.scale == 1.0:
            return ((0.0, math.sin(t), math.cos(t)) + (0.0,) * self.n)[:self.n]
        return tuple(self(t).tolist())

    def __call__(self, t: float) -> Array:
        return self._one(t)[:, 0]


class Disturbances:
    """d(t) of N runs of one kind, (n, N): the one evaluation of every kind (`Disturbance`
    is N = 1)."""

    def __init__(self, ds: Sequence[Disturbance]) -> None:
        self.kind, self.n, runs = ds[0].kind, ds[0].n, len(ds)
        n = self.n
        self.scale = np.array([d.scale for d in ds], float)
        if self.kind == "constant":
            self.value = np.array([d.value or (0.0,) * n for d in ds], float).T * self.scale
        elif self.kind == "sinusoid":
            self.amp = np.array([d.amplitude or (0.0,) * n for d in ds], float).T
            self.w = 2.0 * math.pi * np.array([d.frequency for d in ds], float)
            self.phase = np.array([d.phase for d in ds], float)
        elif self.kind == "random":  # (N, n, components): summed over the components
            self.rw = np.array([d.random_w for d in ds])
            self.rph = np.array([d.random_phase for d in ds])
            self.gain = np.array([d.random_gain for d in ds])
            self._phase = np.empty_like(self.rw)  # reused: no large temporary per call
        self.zero = np.zeros((n, runs))
        self._t_last, self._d_last = math.nan, self.zero
        scales = np.unique(self.scale)
        self.common_scale = float(scales[0]) if len(scales) == 1 else None

    def columns(self, t: float) -> list[Any]:
        """d(t) per coordinate: an (N,) row, a float shared by every run, or None for an
        exact zero (the fast plant's terms then drop out)."""
        if self.kind == "none":
            return [None] * self.n
        if self.kind == "paper" and self.common_scale is not None:
            scale = self.common_scale
            return ([None, math.sin(t) * scale, math.cos(t) * scale] + [None] * self.n)[:self.n]
        return list(self(t))

    def __call__(self, t: float) -> Array:
        """d(t); the last value is kept (RK4's two middle stages share their time)."""
        if t == self._t_last:
            return self._d_last
        self._t_last, self._d_last = t, self._evaluate(t)
        return self._d_last

    def _evaluate(self, t: float) -> Array:
        if self.kind == "none":
            return self.zero
        if self.kind == "paper":
            d = self.zero.copy()
            d[1] = math.sin(t)
            if self.n > 2:
                d[2] = math.cos(t)
        elif self.kind == "constant":
            return self.value
        elif self.kind == "sinusoid":
            d = self.amp * np.sin(self.w * t + self.phase)
        else:
            arg = np.multiply(self.rw, t, out=self._phase)
            arg += self.rph
            d = (self.gain[:, None] * np.sin(arg, out=arg).sum(axis=2)).T
        return d * self.scale
