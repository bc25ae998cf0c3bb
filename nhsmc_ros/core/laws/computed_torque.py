"""Computed-torque PD on the controller's model (`controller.law: computed_torque`), no
robust term:

    u = Mbar (z_d'' - kd e' - kp e) + Cbar z' + R^T G      (the reduced dynamics (11)-(12))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from ..arrays import Array
from ..specs import ParamSpec
from .base import Law, LawInput, per_channel
from .registry import register


@dataclass(frozen=True)
class ComputedTorqueGains:
    """kp, kd per output (1 or p values), > 0."""

    kp: Any = (40.0,)
    kd: Any = (14.0,)

    def validated(self, p: int) -> "ComputedTorqueGains":
        return dataclasses.replace(
            self, kp=per_channel(self.kp, p, "computed_torque.kp", True),
            kd=per_channel(self.kd, p, "computed_torque.kd", True))


_D = ComputedTorqueGains()
SPECS = (
    ParamSpec("controller.computed_torque.kp", list(_D.kp),
              "computed_torque: proportional gain per output"),
    ParamSpec("controller.computed_torque.kd", list(_D.kd),
              "computed_torque: derivative gain per output"),
)


@register
class ComputedTorque(Law):
    name = "computed_torque"
    description = "computed-torque PD on the controller's model (baseline)"
    gains_type = ComputedTorqueGains
    specs = SPECS
    acceleration_gains = True

    def __init__(self, gains: Sequence[ComputedTorqueGains], p: int) -> None:
        super().__init__(gains, p)
        self.kp, self.kd = self.column("kp"), self.column("kd")

    @classmethod
    def gains_from(cls, values: Mapping[str, Any]) -> ComputedTorqueGains:
        c = "controller.computed_torque."
        return ComputedTorqueGains(values[c + "kp"], values[c + "kd"])

    def step(self, x: LawInput) -> tuple[Array, Array | float]:
        return x.dynamics(x.zd_ddot - self.kd * x.e_dot - self.kp * x.e, x.e_dot + x.zd_dot), 0.0
