"""Law (14) of the paper (`controller.law: smc`):

    u = Ebar tau = -K s - s eta^2 / (||s|| eta + eps(t)) - K_d sw(s)                    (14)

with eta the upper bound of Lemma 1 (a constant as in Section IV, Lemma 1's regressor with
given bbar, or bbar learned on-line as Remark 5 suggests), eps(t) constant (Remark 6) or
decaying, and sw the paper's sign or a boundary-layer saturation / tanh. Its parameters are
`controller.smc.*` (formerly `controller.*`: `ParamSpec.formerly`).

The robust term (`RobustTerm`, `RobustGains`) is shared with super-twisting (super_twisting.py).
The adaptive bound: eta = beta_hat . phi with phi = [||zr''||, ||zr'||, ||zr'|| ||q'||, 1]
(Lemma 1) and beta_hat' = gamma (phi ||s|| - sigma (beta_hat - beta0)), projected onto
[0, beta_max] (Ge's robust adaptive design with sigma-modification).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..arrays import Array
from ..errors import ParameterError
from ..specs import ParamSpec
from .base import (GainMatrix, Integrator, Law, LawInput, as_gain_matrix, finite_nonneg,
                   per_channel, rows)
from .registry import register

SWITCHING = ("sign", "saturation", "tanh")
ETA_MODES = ("constant", "lemma1", "adaptive")
EPS_MODES = ("constant", "exponential")


@dataclass(frozen=True)
class AdaptiveGains:
    """Remark 5: beta_hat(0) = beta0, rates gamma, leakage sigma (1/s), limits beta_max."""

    beta0: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    gamma: tuple[float, ...] = (0.05, 0.05, 0.05, 2.0)
    sigma: float = 0.05
    beta_max: tuple[float, ...] = (5.0, 5.0, 5.0, 50.0)

    def validated(self) -> "AdaptiveGains":
        beta0 = per_channel(self.beta0, 4, "smc.adaptive.beta0")
        beta_max = per_channel(self.beta_max, 4, "smc.adaptive.beta_max", True)
        if np.any(beta0 > beta_max):
            raise ParameterError("smc.adaptive.beta0", f"must be <= smc.adaptive.beta_max "
                                 f"{beta_max.tolist()}, got {beta0.tolist()}")
        sigma = float(self.sigma)
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise ParameterError("smc.adaptive.sigma", f"must be finite and >= 0, got {sigma!r}")
        return AdaptiveGains(tuple(beta0.tolist()),
                             tuple(per_channel(self.gamma, 4, "smc.adaptive.gamma").tolist()),
                             sigma, tuple(beta_max.tolist()))


K_DEFAULT = (10.0, 10.0)
"""K of (14), Section IV (shared by super-twisting's -K s)."""


@dataclass(frozen=True, kw_only=True)
class RobustGains:
    """eta (constant, Lemma 1 with bbar, or adaptive) and eps(t) of the robust term of (14)."""

    eta_mode: str = "constant"
    eta: float = 5.0
    bbar: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    eps_mode: str = "exponential"
    eps0: float = 0.5
    eps_decay: float = 0.1
    adaptive: AdaptiveGains = field(default_factory=AdaptiveGains)

    def robust_checked(self) -> dict[str, Any]:
        """The robust term's fields, checked."""
        if self.eta_mode not in ETA_MODES:
            raise ParameterError("smc.eta_mode", f"must be one of {ETA_MODES}, got "
                                 f"{self.eta_mode!r}")
        bbar = tuple(float(b) for b in self.bbar)
        if len(bbar) != 4:
            raise ParameterError("smc.bbar", f"needs 4 values (bbar1..bbar4 of Lemma 1), got "
                                 f"{len(bbar)}")
        for b in bbar:
            finite_nonneg("smc.bbar", b)
        if self.eps_mode not in EPS_MODES:
            raise ParameterError("smc.eps_mode", f"must be one of {EPS_MODES}, got "
                                 f"{self.eps_mode!r}")
        if not (math.isfinite(self.eps0) and self.eps0 > 0.0):
            raise ParameterError("smc.eps0", f"must be positive and finite (law (14)), got "
                                 f"{self.eps0!r}")
        decay = finite_nonneg("smc.eps_decay", self.eps_decay)
        if self.eps_mode == "exponential" and decay <= 0.0:
            raise ParameterError("smc.eps_decay", "must be > 0 for an exponential eps (finite "
                                 "integral)")
        return {"eta": finite_nonneg("smc.eta", self.eta), "bbar": bbar, "eps0": float(self.eps0),
                "eps_decay": decay, "adaptive": self.adaptive.validated()}


@dataclass(frozen=True, kw_only=True)
class SmcGains(RobustGains):
    """Law (14): K, K_d (p x p, positive definite: a scalar, p diagonal entries or p*p
    row-major), the switching function and its boundary layer, and the robust term."""

    k: Any = K_DEFAULT
    k_d: Any = (2.0, 2.0)
    switching: str = "sign"
    boundary_layer: float = 0.05

    def validated(self, p: int) -> "SmcGains":
        if self.switching not in SWITCHING:
            raise ParameterError("smc.switching", f"must be one of {SWITCHING}, got "
                                 f"{self.switching!r}")
        if self.switching != "sign" and not (math.isfinite(self.boundary_layer)
                                             and self.boundary_layer > 0.0):
            raise ParameterError("smc.boundary_layer", f"must be positive, got "
                                 f"{self.boundary_layer!r}")
        return dataclasses.replace(self, k=as_gain_matrix(self.k, p, "smc.k"),
                                   k_d=as_gain_matrix(self.k_d, p, "smc.k_d"),
                                   boundary_layer=float(self.boundary_layer),
                                   **self.robust_checked())


def _values(value: Any) -> list[float]:
    return np.atleast_1d(np.asarray(value, dtype=float)).tolist()


P = "controller.smc."
"""Law (14)'s parameters (super-twisting reads its K and robust term here too)."""


def _spec(name: str, *args: Any, **kwargs: Any) -> ParamSpec:
    """`controller.smc.<name>`, formerly `controller.<name>`."""
    return dataclasses.replace(ParamSpec(P + name, *args, **kwargs),
                               formerly="controller." + name)


_D, _A = SmcGains(), AdaptiveGains()

K_SPEC = _spec("k", _values(_D.k),
               "K of (14): p diagonal or p*p row-major, pos. def.")
ROBUST_SPECS = (
    _spec("eta_mode", _D.eta_mode, "upper bound eta: constant, Lemma 1 with "
          "bbar, or adaptive (Remark 5)", ETA_MODES),
    _spec("eta", _D.eta, "constant eta (Section IV: 5)", min_value=0.0),
    _spec("bbar", list(_D.bbar),
          "bbar1..bbar4 of Lemma 1: eta = b1|zr''| + b2|zr'| + b3|zr'||q'| + b4"),
    _spec("eps_mode", _D.eps_mode, "eps(t): constant or eps0 exp(-decay t)",
          EPS_MODES),
    _spec("eps0", _D.eps0, "eps(0) > 0 of (14)", min_value=1e-12),
    _spec("eps_decay", _D.eps_decay, "decay rate of eps(t) in 1/s",
          min_value=0.0),
)
ADAPTIVE_SPECS = (
    _spec("adaptive.beta0", list(_A.beta0),
          "eta_mode adaptive: initial estimates of bbar1..bbar4 (Remark 5)"),
    _spec("adaptive.gamma", list(_A.gamma),
          "eta_mode adaptive: adaptation rates of bbar1..bbar4"),
    _spec("adaptive.sigma", _A.sigma,
          "eta_mode adaptive: leakage towards beta0 in 1/s (sigma-modification)",
          min_value=0.0),
    _spec("adaptive.beta_max", list(_A.beta_max),
          "eta_mode adaptive: upper limits of the estimates (projection)"),
)
SPECS = (
    K_SPEC,
    _spec("k_d", _values(_D.k_d), "K_d of (14): p diagonal or p*p, pos. def."),
    *ROBUST_SPECS,
    _spec("switching", _D.switching, "switching function of the K_d term",
          SWITCHING),
    _spec("boundary_layer", _D.boundary_layer,
          "boundary-layer width for saturation/tanh (units of s)", min_value=1e-12),
    *ADAPTIVE_SPECS,
)


def robust_from(values: Mapping[str, Any]) -> dict[str, Any]:
    """The robust term's fields from resolved parameter values."""
    c, a = P, P + "adaptive."
    return {"eta_mode": values[c + "eta_mode"], "eta": values[c + "eta"],
            "bbar": tuple(values[c + "bbar"]), "eps_mode": values[c + "eps_mode"],
            "eps0": values[c + "eps0"], "eps_decay": values[c + "eps_decay"],
            "adaptive": AdaptiveGains(tuple(values[a + "beta0"]), tuple(values[a + "gamma"]),
                                      values[a + "sigma"], tuple(values[a + "beta_max"]))}


def robust_used(values: Mapping[str, Any]) -> tuple[str, ...]:
    """The robust term's parameters in use (the adaptive ones only with eta_mode adaptive)."""
    adaptive = values[P + "eta_mode"] == "adaptive"
    return tuple(s.name for s in (*ROBUST_SPECS, *(ADAPTIVE_SPECS if adaptive else ())))


def norms(v: Array) -> Array:
    """||v|| of each column (per run), without overflow."""
    return np.hypot.reduce(v, axis=0)


def regressor(x: LawInput) -> Array:
    """phi of Lemma 1 per run, (4, N): eta = bbar . phi."""
    nzr = norms(x.zr_dot)
    return np.array([norms(x.zr_ddot), nzr, nzr * norms(x.qd), np.ones_like(nzr)])


class RobustTerm:
    """s eta^2 / (||s|| eta + eps(t)) of (14) for N runs of one eta and eps mode, with the
    adaptive bound's state `beta_hat` when eta is learned."""

    def __init__(self, gains: Sequence[RobustGains]) -> None:
        g = gains[0]
        self.eta_mode, self.eps_mode = g.eta_mode, g.eps_mode
        self.eta = rows([x.eta for x in gains])[0]
        self.bbar = rows([x.bbar for x in gains])
        self.eps0, self.eps_decay = (rows([getattr(x, f) for x in gains])[0]
                                     for f in ("eps0", "eps_decay"))
        pairs = set(zip(self.eps0.tolist(), self.eps_decay.tolist()))
        self._eps_common = pairs.pop() if len(pairs) == 1 else None
        self.states: tuple[Integrator, ...] = ()
        if g.eta_mode == "adaptive":
            ad = [x.adaptive for x in gains]
            self.beta0, self.gamma = rows([a.beta0 for a in ad]), rows([a.gamma for a in ad])
            self.sigma = rows([a.sigma for a in ad])[0]
            self.beta = Integrator("beta_hat", self.beta0, np.zeros_like(self.beta0),
                                   rows([a.beta_max for a in ad]))
            self.states = (self.beta,)

    def epsilon(self, t: float) -> Array | float:
        """eps(t) of (14) per run; one float when every run has the same."""
        if self._eps_common is not None:
            eps0, decay = self._eps_common
            return eps0 if self.eps_mode == "constant" or t <= 0.0 else eps0 * math.exp(
                -decay * t)
        if self.eps_mode == "constant":
            return self.eps0
        return self.eps0 * np.exp(-self.eps_decay * max(t, 0.0))

    def __call__(self, x: LawInput) -> tuple[Array, Array]:
        """The robust term (p, N) and eta (N,)."""
        if self.eta_mode == "adaptive":  # a diverging state overflows the regressor: no warning
            with np.errstate(over="ignore", invalid="ignore"):
                return self._term(x)
        return self._term(x)

    def _term(self, x: LawInput) -> tuple[Array, Array]:
        if self.eta_mode == "adaptive":
            beta = self.beta.advance(x.t)
            phi = regressor(x)
            eta = (beta * phi).sum(axis=0)
            self.beta.rate(self.gamma * (phi * x.norm_s - self.sigma * (beta - self.beta0)))
        elif self.eta_mode == "constant":
            eta = self.eta
        else:
            b1, b2, b3, b4 = self.bbar
            nzr = norms(x.zr_dot)
            eta = b1 * norms(x.zr_ddot) + b2 * nzr + b3 * nzr * norms(x.qd) + b4
        denom = x.norm_s * eta + self.epsilon(x.t)
        return eta * eta / np.where(denom > 0.0, denom, math.inf) * x.s, eta


@register
class SlidingMode(Law):
    name = "smc"
    description = "law (14) of the paper"
    gains_type = SmcGains
    specs = SPECS

    def __init__(self, gains: Sequence[SmcGains], p: int) -> None:
        super().__init__(gains, p)
        g = gains[0]
        self.k, self.k_d = GainMatrix([x.k for x in gains]), GainMatrix([x.k_d for x in gains])
        self.switching = g.switching
        self.inv_phi = 1.0 / rows([x.boundary_layer for x in gains])[0]
        self.robust = RobustTerm(gains)
        self.states = self.robust.states

    @classmethod
    def gains_from(cls, values: Mapping[str, Any]) -> SmcGains:
        return SmcGains(k=values[P + "k"], k_d=values[P + "k_d"],
                        switching=values[P + "switching"],
                        boundary_layer=values[P + "boundary_layer"], **robust_from(values))

    @classmethod
    def used(cls, values: Mapping[str, Any]) -> tuple[str, ...]:
        own = tuple(P + n for n in ("k", "k_d", "switching", "boundary_layer"))
        return own + robust_used(values)

    def switch(self, s: Array) -> Array:
        if self.switching == "sign":
            return np.sign(s)
        if self.switching == "saturation":
            return np.minimum(1.0, np.maximum(-1.0, s * self.inv_phi))
        return np.tanh(s * self.inv_phi)

    def step(self, x: LawInput) -> tuple[Array, Array | float]:
        robust, eta = self.robust(x)
        return -(self.k @ x.s) - robust - self.k_d @ self.switch(x.s), eta
