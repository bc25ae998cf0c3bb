"""Offline closed loop: a digital controller (zero-order hold at the control period) on the
plant."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .controller import SlidingModeController
from .plant import Plant
from .references import Reference
from .systems import Array
from .errors import ConfigError


@dataclass
class SimulationResult:
    """Time series sampled at the control instants t_k = k / rate (tau[k] held on [t_k, t_k+1))."""

    system: str
    t: Array
    q: Array
    qd: Array
    z: Array
    zd: Array
    zd_dot: Array
    e: Array
    e_dot: Array
    s: Array
    u: Array
    tau: Array
    eta: Array
    saturated: Array
    constraint_residual: float

    def as_columns(self) -> dict[str, Array]:
        """Flat named columns for CSV output."""
        cols: dict[str, Array] = {"t": self.t}
        for name in ("q", "qd", "z", "zd", "zd_dot", "e", "e_dot", "s", "u", "tau"):
            arr = getattr(self, name)
            for i in range(arr.shape[1]):
                cols[f"{name}{i + 1}"] = arr[:, i]
        cols["eta"] = self.eta
        cols["saturated"] = self.saturated.astype(float)
        return cols


def simulate(controller: SlidingModeController, plant: Plant, reference: Reference,
             duration: float, rate: float = 1000.0, t0: float = 0.0) -> SimulationResult:
    """Run law (14) at `rate` Hz on `plant` for `duration` seconds from its current state."""
    if not (duration > 0.0 and np.isfinite(duration)):
        raise ConfigError(f"duration must be positive, got {duration!r}")
    if not (rate > 0.0 and np.isfinite(rate)):
        raise ConfigError(f"rate must be positive, got {rate!r}")
    dt = 1.0 / rate
    steps = int(round(duration * rate)) + 1
    sysm = controller.system
    n, p, r = sysm.n, sysm.p, sysm.r
    out = {k: np.empty((steps, w)) for k, w in
           (("q", n), ("qd", n), ("z", p), ("zd", p), ("zd_dot", p), ("e", p), ("e_dot", p),
            ("s", p), ("u", p), ("tau", r))}
    eta = np.empty(steps)
    saturated = np.zeros(steps, dtype=bool)
    t = t0 + dt * np.arange(steps)
    worst = 0.0
    for k in range(steps):
        tk = float(t[k])
        q, qd = plant.q, plant.qd
        ref = reference(tk)
        step = controller.step(tk, q, qd, ref.zd, ref.zd_dot, ref.zd_ddot)
        out["q"][k] = q
        out["qd"][k] = qd
        out["zd"][k] = ref.zd
        out["zd_dot"][k] = ref.zd_dot
        out["e"][k] = step.e
        out["e_dot"][k] = step.e_dot
        out["s"][k] = step.s
        out["u"][k] = step.u
        out["tau"][k] = step.tau
        eta[k] = step.eta
        saturated[k] = step.saturated
        if k + 1 < steps:
            plant.step(tk, dt, step.tau)
            if k % 100 == 0:
                worst = max(worst, plant.constraint_residual())
    worst = max(worst, plant.constraint_residual())
    out["z"] = out["e"] + out["zd"]
    return SimulationResult(sysm.name, t, out["q"], out["qd"], out["z"], out["zd"],
                            out["zd_dot"], out["e"], out["e_dot"], out["s"], out["u"],
                            out["tau"], eta, saturated, worst)
