"""Offline closed loop: a digital controller (zero-order hold at the control period) on the
plant."""

from __future__ import annotations

import numpy as np

from .controller import TrackingController
from .plant import PlantProtocol
from .record import RunRecord
from .references import Reference
from .sensor import Sensor
from .errors import ConfigError
from .specs import ParamSpec


def simulate(controller: TrackingController, plant: PlantProtocol, reference: Reference,
             duration: float, rate: float = 1000.0, t0: float = 0.0,
             sensor: Sensor | None = None) -> RunRecord:
    """Run law (14) at `rate` Hz on `plant` for `duration` seconds from its current state.

    The controller sees what `sensor` measures (by default the exact state), through its
    estimator if it has one; the record holds the true state and its errors, and the slip of a
    MuJoCo plant."""
    if not (duration > 0.0 and np.isfinite(duration)):
        raise ConfigError(f"duration must be positive, got {duration!r}")
    if not (rate > 0.0 and np.isfinite(rate)):
        raise ConfigError(f"rate must be positive, got {rate!r}")
    dt = 1.0 / rate
    steps = int(round(duration * rate)) + 1
    sysm = controller.system
    n, p, r = sysm.n, sysm.p, sysm.r
    out = {k: np.empty((steps, w)) for k, w in
           (("q", n), ("qd", n), ("zd", p), ("zd_dot", p), ("e", p), ("e_dot", p),
            ("s", p), ("u", p), ("tau", r))}
    eta = np.empty(steps)
    internal = np.empty((steps, len(controller.internal_names)))
    saturated = np.zeros(steps, dtype=bool)
    slip = np.empty((steps, len(plant.slip_names))) if plant.slip_names else None
    t = t0 + dt * np.arange(steps)
    worst = 0.0
    measured = sensor is not None and not sensor.model.exact
    exact = not measured and controller.estimator is None
    controller.reset()
    for k in range(steps):
        tk = float(t[k])
        q, qd = plant.q, plant.qd
        ref = reference(tk)
        mq, mqd = sensor.measure(k, q, qd) if sensor is not None and measured else (q, qd)
        step = controller.step(tk, mq, mqd, ref.zd, ref.zd_dot, ref.zd_ddot)
        out["q"][k] = q
        out["qd"][k] = qd
        out["zd"][k] = ref.zd
        out["zd_dot"][k] = ref.zd_dot
        if exact:
            out["e"][k], out["e_dot"][k], out["s"][k] = step.e, step.e_dot, step.s
        else:
            out["e"][k], out["e_dot"][k], out["s"][k] = controller.sliding(q, qd, ref.zd,
                                                                           ref.zd_dot)
        out["u"][k] = step.u
        out["tau"][k] = step.tau
        eta[k] = step.eta
        internal[k] = step.internal
        saturated[k] = step.saturated
        if slip is not None:
            slip[k] = plant.slip()
        if k + 1 < steps:
            plant.step(tk, dt, step.tau)
            if k % 100 == 0:
                worst = max(worst, plant.constraint_residual())
    worst = max(worst, plant.constraint_residual())
    return RunRecord(sysm, t, out["q"], out["qd"], out["zd"], out["zd_dot"], out["e"],
                     out["e_dot"], out["s"], t, out["tau"], out["u"], eta, saturated, worst,
                     internal, controller.internal_names, slip, plant.slip_names)


SPECS = (
    ParamSpec("simulation.duration", 10.0, "run length in s", min_value=1e-6),
    ParamSpec("simulation.rate", 1000.0, "control rate in Hz (zero-order hold)", min_value=1e-3,
              max_value=1e6),
)
"""simulation.*: an offline run."""
