"""A PID per output with velocity feed-forward, as joint_trajectory_controller's effort
interface (`controller.law: pid`):

    u = ff_velocity_scale z_d' - kp e - i_term - kd e',   i_term' = ki e,  |i_term| <= i_clamp
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..arrays import Array
from ..specs import ParamSpec
from .base import Integrator, Law, LawInput, per_channel
from .registry import register

FIELDS = ("kp", "ki", "kd", "ff_velocity_scale", "i_clamp")


@dataclass(frozen=True)
class PidGains:
    """Per output (1 or p values); i_clamp as control_toolbox's (inf = none)."""

    kp: Any = (40.0,)
    ki: Any = (20.0,)
    kd: Any = (10.0,)
    ff_velocity_scale: Any = (0.0,)
    i_clamp: Any = (math.inf,)

    def validated(self, p: int) -> "PidGains":
        return dataclasses.replace(self, **{
            f: per_channel(getattr(self, f), p, f"pid.{f}", allow_inf=f == "i_clamp")
            for f in FIELDS})


_D = PidGains()
SPECS = (
    ParamSpec("controller.pid.kp", list(_D.kp), "pid: proportional gain per output"),
    ParamSpec("controller.pid.ki", list(_D.ki), "pid: integral gain per output"),
    ParamSpec("controller.pid.kd", list(_D.kd), "pid: derivative gain per output"),
    ParamSpec("controller.pid.ff_velocity_scale", list(_D.ff_velocity_scale),
              "pid: feed-forward of z_d' (joint_trajectory_controller's ff_velocity_scale)"),
    ParamSpec("controller.pid.i_clamp", list(_D.i_clamp),
              "pid: |integral term| limit per output (inf = none)", allow_inf=True),
)


@register
class Pid(Law):
    name = "pid"
    description = "per-output PID with velocity feed-forward (baseline)"
    gains_type = PidGains
    specs = SPECS

    def __init__(self, gains: Sequence[PidGains], p: int) -> None:
        super().__init__(gains, p)
        self.kp, self.ki, self.kd, self.ff, i_clamp = (self.column(f) for f in FIELDS)
        self.i_term = Integrator("i_term", np.zeros((p, self.runs)), -i_clamp, i_clamp,
                                 sign=-1.0)
        self.states = (self.i_term,)

    @classmethod
    def gains_from(cls, values: Mapping[str, Any]) -> PidGains:
        return PidGains(*(values[f"controller.pid.{f}"] for f in FIELDS))

    def step(self, x: LawInput) -> tuple[Array, Array | float]:
        i_term = self.i_term.advance(x.t)
        self.i_term.rate(self.ki * x.e)
        return self.ff * x.zd_dot - self.kp * x.e - i_term - self.kd * x.e_dot, 0.0
