"""The control laws, one module each, and their registry (`controller.law`): law (14) (smc.py),
super-twisting on s (super_twisting.py), and the baselines PID (pid.py) and computed torque
(computed_torque.py). A new law is a new module with a `Law` subclass under `@register`
(docs/architecture.md)."""

from . import smc, super_twisting, pid, computed_torque  # registered in this order
from .base import Integrator, Law, LawInput
from .registry import law, law_of, names, register, specs, unregister

__all__ = ["Integrator", "Law", "LawInput", "computed_torque", "law", "law_of", "names", "pid",
           "register", "smc", "specs", "super_twisting", "unregister"]
