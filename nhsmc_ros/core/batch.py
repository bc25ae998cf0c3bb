"""Batched offline closed loop: N scenarios of one system type, law and duration as one array
program (states, gains, plant parameters, disturbances, measurement noise as arrays with a
leading batch axis), stepped together. Each run equals `Scenario.simulate` of its scenario to
round-off: the same operations in the same order as `simulation.simulate`, `Plant.step` and
`TrackingController.step_general` (tests check 1e-9 on random scenarios).

Metrics are accumulated as the runs go (`metrics.TrackingMetrics`), so a batch keeps no time
series unless `records` is asked for. Scenarios the batch does not cover (the MuJoCo plant, the
plant's non-default integration forms, navigation references and estimators) run one
by one with `simulate`: `run_scenarios` takes any list.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Hashable, Sequence

import numpy as np

from .config import Scenario
from .controller import BatchLaw, NonFiniteInput
from .errors import ConfigError
from .laws.base import rows as _rows
from .plant import BatchPlant
from .sensor import CHUNK, Sensors
from .metrics import TrackingMetrics
from .mujoco_plant import PlantUnstable
from .navigation import NavigationReference
from .record import RunRecord
from .systems import Array, WheeledMobileRobot, stack



@dataclass
class Outcome:
    """One run: its metrics (as `Scenario.metrics`), or the error that stopped it."""

    metrics: dict[str, Any] | None
    error: str | None = None
    record: RunRecord | None = None


def plant_form(sc: Scenario) -> str | None:
    """The exact plant's integration form the batch runs, None if it has no batched form."""
    method = sc.plant_method
    if isinstance(sc.truth, WheeledMobileRobot):
        return "fast" if method in ("auto", "fast") else None
    return "reduced" if method in ("auto", "reduced") else None


def batch_key(sc: Scenario) -> Hashable | None:
    """Scenarios with equal keys run as one batch; None: this one runs alone with `simulate`."""
    g, d = sc.gains, sc.disturbance
    if (sc.engine != "exact" or isinstance(sc.reference, NavigationReference)
            or g.estimator.active
            or not sc.model.batch_axis or plant_form(sc) is None):
        return None
    return (type(sc.model), sc.model.output, type(sc.truth), plant_form(sc), sc.substeps,
            sc.reference, sc.duration, sc.rate, g.law.name, g.law.batch_key(g.gains), d.kind,
            d.components if d.kind == "random" else 0, sc.sensor.exact, sc.sensor.qd_difference)


def run_one(sc: Scenario, record: bool = False) -> Outcome:
    """One scenario with `Scenario.simulate`; a run the controller or plant cannot continue
    (non-finite state or torque, an unstable MuJoCo step) is an Outcome with its error."""
    try:
        rec = sc.simulate()
    except (NonFiniteInput, PlantUnstable) as exc:
        return Outcome(None, str(exc))
    return Outcome(sc.metrics(rec), None, rec if record else None)


def run_scenarios(scenarios: Sequence[Scenario], records: bool = False) -> list[Outcome]:
    """Every scenario, in batches where they share a key (`batch_key`), the others alone."""
    out: list[Outcome | None] = [None] * len(scenarios)
    groups: dict[Hashable, list[int]] = {}
    for i, sc in enumerate(scenarios):
        key = batch_key(sc)
        if key is None:
            out[i] = run_one(sc, records)
        else:
            groups.setdefault(key, []).append(i)
    for members in groups.values():
        for i, res in zip(members, simulate_batch([scenarios[i] for i in members], records)):
            out[i] = res
    return out  # type: ignore[return-value]


def simulate_batch(scenarios: Sequence[Scenario], records: bool = False) -> list[Outcome]:
    """The closed loops of scenarios sharing one `batch_key`, stepped together."""
    keys = {batch_key(sc) for sc in scenarios}
    if len(keys) != 1 or None in keys:
        raise ConfigError("simulate_batch needs scenarios of one batch key (run_scenarios "
                          "groups them)")
    return _Batch(scenarios, records).run()


def _finite_runs(a: Array) -> Array:
    """Runs (columns of (k, N)) whose values are all finite."""
    return np.isfinite(a).all(axis=0)


class _Batch:
    def __init__(self, scenarios: Sequence[Scenario], records: bool) -> None:
        self.scenarios, self.records = scenarios, records
        first = scenarios[0]
        self.model = stack([sc.model for sc in scenarios])
        self.law = BatchLaw(self.model, [sc.gains for sc in scenarios])
        form = plant_form(first)
        assert form is not None, "a batch key has a plant form"
        self.plant = BatchPlant([sc.truth for sc in scenarios],
                                [sc.disturbance for sc in scenarios], form, first.substeps,
                                _rows([sc.q0 for sc in scenarios]),
                                _rows([sc.qd0 for sc in scenarios]))
        self.sensor = None if all(sc.sensor.exact for sc in scenarios) else Sensors(
            [sc.sensor for sc in scenarios], first.truth.n, 1.0 / first.rate)
        self.rate, self.duration = first.rate, first.duration

    def run(self) -> list[Outcome]:
        scs, law, plant = self.scenarios, self.law, self.plant
        runs = len(scs)
        first = scs[0]
        dt = 1.0 / self.rate
        steps = int(round(self.duration * self.rate)) + 1
        t = dt * np.arange(steps)
        ref = [first.reference(float(tk)) for tk in t]
        zd_all, zd_dot_all, zd_ddot_all = (np.array([r[i] for r in ref], float) for i in range(3))
        columns = [a[:, :, None] for a in (zd_all, zd_dot_all, zd_ddot_all)]  # (steps, p, 1)
        p, r, n = self.model.p, self.model.r, self.plant.truth.n
        acc = TrackingMetrics(runs, np.array([sc.threshold for sc in scs]),
                              np.array([sc.settle_s for sc in scs]),
                              first.model.output_names, first.model.actuator_names)
        buf = {k: np.empty((CHUNK, w, runs)) for k, w in (("e", p), ("e_dot", p), ("s", p),
                                                           ("tau", r))}
        keep_path = self.records or first.model.run_metrics_path
        path = np.empty((steps, n, runs)) if keep_path else None
        series = {k: np.empty((steps, w, runs)) for k, w in (
            ("qd", n), ("e", p), ("e_dot", p), ("s", p), ("tau", r), ("u", p), ("eta", 1),
            ("saturated", 1),
            ("internal", len(law.law.internal_names)))} if self.records else {}
        q0, qd0, nu0 = plant.q.copy(), plant.qd.copy(), plant.nu.copy()
        failed: list[str | None] = [None] * runs
        alive, all_alive = np.ones(runs, bool), True
        saturated_any = np.zeros(runs, bool)
        worst = np.zeros(runs)
        with np.errstate(all="ignore"):
            for k in range(steps):
                tk = float(t[k])
                q, qd = plant.q, plant.qd
                zd, zd_dot, zd_ddot = (c[k] for c in columns)
                mq, mqd = (q, qd) if self.sensor is None else self.sensor.measure(q, qd)
                tau, e, e_dot, s, u, eta, sat, _ = law.step(tk, mq, mqd, zd, zd_dot, zd_ddot)
                if not all_alive:
                    tau = np.where(alive, tau, 0.0)
                if not np.isfinite(mq.sum() + mqd.sum() + tau.sum()):
                    bad_in = ~(_finite_runs(mq) & _finite_runs(mqd))
                    bad = alive & (bad_in | ~_finite_runs(tau))
                    for run in np.flatnonzero(bad):
                        failed[run] = (f"state not finite at t = {tk:g} s" if bad_in[run] else
                                       f"torque not finite at t = {tk:g} s (inputs too large)")
                    alive &= ~bad
                    all_alive = False
                    tau = np.where(alive, tau, 0.0)
                if self.sensor is not None:
                    e, e_dot, s = law.sliding(q, qd, zd, zd_dot)
                j = k % CHUNK
                buf["e"][j], buf["e_dot"][j], buf["s"][j], buf["tau"][j] = e, e_dot, s, tau
                if law.limited:
                    saturated_any |= sat & alive
                if path is not None:
                    path[k] = q
                if self.records:
                    for key, value in (("qd", qd), ("e", e), ("e_dot", e_dot), ("s", s),
                                       ("tau", tau), ("u", u)):
                        series[key][k] = value
                    series["eta"][k, 0], series["saturated"][k, 0] = eta, sat
                    if law.law.states:
                        series["internal"][k] = law.law.internal()
                if j == CHUNK - 1 or k == steps - 1:
                    lo = k - j
                    chunk = {key: b[:j + 1] for key, b in buf.items()}
                    acc.add_tracking(t[lo:k + 1], chunk["e"], chunk["e_dot"], chunk["s"])
                    acc.add_torque(t[lo:k + 1], chunk["tau"])
                if k + 1 < steps:
                    if not all_alive:
                        plant.reset_runs(~alive, q0, qd0, nu0)
                    plant.step(tk, dt, tau)
                    if k % 100 == 0:
                        worst = np.maximum(worst, plant.residual())
            worst = np.maximum(worst, plant.residual())
        q_end = plant.q
        out = []
        for i, sc in enumerate(scs):
            if failed[i] is not None:
                out.append(Outcome(None, failed[i]))
                continue
            m = acc.result(i)
            q_rows = path[:, :, i] if path is not None else np.stack([q0[:, i], q_end[:, i]])
            m.update(sc.model.run_metrics(t, q_rows, zd_all, zd_dot_all, sc.settle_s))
            m["constraint_residual_max"] = float(worst[i])
            m["torque_limit_hit"] = bool(saturated_any[i])
            m["system"] = sc.model.name
            rec = None
            if self.records:
                at = {key: value[:, :, i] for key, value in series.items()}
                rec = RunRecord(sc.model, t, path[:, :, i], at["qd"],  # type: ignore[index]
                                zd_all, zd_dot_all, at["e"], at["e_dot"], at["s"], t, at["tau"],
                                at["u"], at["eta"][:, 0], at["saturated"][:, 0] > 0.5,
                                float(worst[i]), at["internal"], law.law.internal_names)
            out.append(Outcome(m, None, rec))
        return out
