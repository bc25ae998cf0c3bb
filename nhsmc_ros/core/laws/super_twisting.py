"""Super-twisting on s (Levant 1993), `controller.law: super_twisting`:

    u = -K s (if `linear_term`) - k1 |s|^(1/2) sign(s) + v - s eta^2 / (||s|| eta + eps)
    v' = -k2 sign(s), |v| <= v_max

with the robust term of (14) if `robust_term` (smc.py's `RobustTerm`). K and the robust term
are law (14)'s parameters (`controller.smc.k`, `controller.smc.eta`, ...); its own are
`controller.super_twisting.*`; k1, k2 are Levant's lambda and alpha in the units of u.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..arrays import Array
from ..specs import ParamSpec
from .base import GainMatrix, Integrator, Law, LawInput, as_gain_matrix, per_channel
from .registry import register
from .smc import K_DEFAULT, K_SPEC, ROBUST_SPECS, ADAPTIVE_SPECS, RobustGains, RobustTerm
from .smc import P as SMC, robust_from, robust_used


@dataclass(frozen=True, kw_only=True)
class SuperTwistingGains(RobustGains):
    """k1, k2 per channel (1 or p values), |v| <= v_max (inf = only the anti-windup);
    `linear_term` keeps -K s and `robust_term` the eta^2 term of (14)."""

    k1: Any = (9.0,)
    k2: Any = (70.0,)
    linear_term: bool = True
    robust_term: bool = True
    v_max: Any = (math.inf,)
    k: Any = K_DEFAULT

    def validated(self, p: int) -> "SuperTwistingGains":
        p_ = "super_twisting."
        return dataclasses.replace(
            self, k1=per_channel(self.k1, p, p_ + "k1", True),
            k2=per_channel(self.k2, p, p_ + "k2", True),
            v_max=per_channel(self.v_max, p, p_ + "v_max", True, allow_inf=True),
            linear_term=bool(self.linear_term), robust_term=bool(self.robust_term),
            k=as_gain_matrix(self.k, p, "smc.k"), **self.robust_checked())


_D = SuperTwistingGains()
_P = "controller.super_twisting."
OWN_SPECS = (
    ParamSpec(_P + "k1", list(_D.k1), "super-twisting: gain of -k1 |s|^(1/2) sign(s), 1 or p "
              "values"),
    ParamSpec(_P + "k2", list(_D.k2), "super-twisting: gain of v' = -k2 sign(s), 1 or p values"),
    ParamSpec(_P + "linear_term", _D.linear_term, "super-twisting: keep -K s of (14)"),
    ParamSpec(_P + "robust_term", _D.robust_term, "super-twisting: keep the eta^2 term of (14)"),
    ParamSpec(_P + "v_max", list(_D.v_max), "super-twisting: |v| limit per channel (inf = "
              "only the anti-windup)", allow_inf=True),
)


@register
class SuperTwisting(Law):
    name = "super_twisting"
    description = "second-order sliding mode on s (Levant 1993) with the terms of (14)"
    gains_type = SuperTwistingGains
    specs = (*OWN_SPECS, K_SPEC, *ROBUST_SPECS, *ADAPTIVE_SPECS)

    def __init__(self, gains: Sequence[SuperTwistingGains], p: int) -> None:
        super().__init__(gains, p)
        g = gains[0]
        self.linear_term, self.robust_term = g.linear_term, g.robust_term
        self.k = GainMatrix([x.k for x in gains])
        self.k1, self.k2, v_max = (self.column(f) for f in ("k1", "k2", "v_max"))
        self.v = Integrator("v", np.zeros((p, self.runs)), -v_max, v_max, sign=1.0)
        self.robust = RobustTerm(gains) if g.robust_term else None
        self.states = (self.v, *(self.robust.states if self.robust else ()))

    @classmethod
    def gains_from(cls, values: Mapping[str, Any]) -> SuperTwistingGains:
        own = {f: values[_P + f] for f in ("k1", "k2", "linear_term", "robust_term", "v_max")}
        return SuperTwistingGains(**own, k=values[SMC + "k"], **robust_from(values))

    @classmethod
    def used(cls, values: Mapping[str, Any]) -> tuple[str, ...]:
        return tuple(s.name for s in OWN_SPECS) + (SMC + "k",) + robust_used(values)

    def step(self, x: LawInput) -> tuple[Array, Array | float]:
        v = self.v.advance(x.t)
        sign = np.sign(x.s)
        u = -self.k1 * np.sqrt(np.abs(x.s)) * sign + v
        if self.linear_term:
            u = u - self.k @ x.s
        self.v.rate(-self.k2 * sign)
        if self.robust is None:
            return u, 0.0
        robust, eta = self.robust(x)
        return u - robust, eta
