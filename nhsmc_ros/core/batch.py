"""Batched offline closed loop: N scenarios of one system type, law and duration as one array
program (states, gains, plant parameters, disturbances, measurement noise as arrays with a
leading batch axis), stepped together. Each run equals `Scenario.simulate` of its scenario to
round-off: the same operations in the same order as `simulation.simulate`, `Plant.step` and
`SlidingModeController.step_general` (tests check 1e-9 on random scenarios).

Metrics are accumulated as the runs go (`metrics.TrackingMetrics`), so a batch keeps no time
series unless `records` is asked for. Scenarios the batch does not cover (the MuJoCo plant, the
plant's non-default integration forms, navigation references, encoders and estimators) run one
by one with `simulate`: `run_scenarios` takes any list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Hashable, Sequence

import numpy as np

from .batch_systems import batch_system, batchable
from .config import Scenario
from .controller import BatchLaw, NonFiniteInput
from .errors import ConfigError
from .laws.base import mv as _mv
from .laws.base import rows as _rows
from .metrics import TrackingMetrics
from .mujoco_plant import PlantUnstable
from .navigation import NavigationReference
from .record import RunRecord
from .systems import Array, WheeledMobileRobot

CHUNK = 256
"""Control periods per metrics update and per block of noise draws."""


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
            or sc.sensor.encoders or g.estimator.active
            or not batchable(sc.model) or plant_form(sc) is None):
        return None
    return (type(sc.model), sc.model.output, type(sc.truth), plant_form(sc), sc.substeps,
            sc.reference, sc.duration, sc.rate, g.law.name, g.law.batch_key(g.gains), d.kind,
            d.components if d.kind == "random" else 0, sc.sensor.exact)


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


class _Disturbance:
    """d(t) of N runs of one kind, (n, N)."""

    def __init__(self, scenarios: Sequence[Scenario], n: int) -> None:
        ds = [sc.disturbance for sc in scenarios]
        self.kind, self.n, runs = ds[0].kind, n, len(ds)
        self.scale = np.array([d.scale for d in ds], float)
        if self.kind == "constant":
            self.value = _rows([d.value or (0.0,) * n for d in ds]) * self.scale
        elif self.kind == "sinusoid":
            self.amp = _rows([d.amplitude or (0.0,) * n for d in ds])
            self.w = 2.0 * math.pi * np.array([d.frequency for d in ds], float)
            self.phase = np.array([d.phase for d in ds], float)
        elif self.kind == "random":
            # (N, n, components): the sum over the components is the scalar path's
            self.rw = np.array([d._w for d in ds])  # type: ignore[attr-defined]
            self.rph = np.array([d._ph for d in ds])  # type: ignore[attr-defined]
            self.gain = np.array([d._gain for d in ds])  # type: ignore[attr-defined]
            self._phase = np.empty_like(self.rw)  # reused: no large temporary per call
        self.zero = np.zeros((n, runs))
        self._t_last, self._d_last = math.nan, self.zero
        scales = np.unique(self.scale)
        self.common_scale = float(scales[0]) if len(scales) == 1 else None

    def columns(self, t: float) -> list[Any]:
        """d(t) per coordinate: an (N,) row, a float shared by every run, or None for an
        exact zero (the fast plant's terms then drop out, as its scalar path does)."""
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


class _Plant:
    """Plant.step for N runs: the Section IV fast path or the reduced form; q (n, N), the
    velocities in the basis S nu (2, N)."""

    def __init__(self, scenarios: Sequence[Scenario], form: str) -> None:
        self.truth = batch_system([sc.truth for sc in scenarios])
        self.form, self.substeps = form, scenarios[0].substeps
        self.dist = _Disturbance(scenarios, self.truth.n)
        self.q = _rows([sc.q0 for sc in scenarios])
        self._qd = _rows([sc.qd0 for sc in scenarios])
        self.nu = _rows([np.linalg.lstsq(sc.truth.S(sc.q0), sc.qd0, rcond=None)[0]
                         for sc in scenarios])
        self._trig: tuple[Array, Array] | None = None

    @property
    def qd(self) -> Array:
        return self._qd if self.form == "fast" else _mv(self.truth.S(self.q), self.nu)

    def residual(self) -> Array:
        return np.abs(_mv(self.truth.A(self.q), self.qd)).max(axis=0)

    def reset_runs(self, runs: Array, q0: Array, qd0: Array, nu0: Array) -> None:
        self.q, self._qd, self.nu = (np.where(runs, a0, a) for a, a0 in (
            (self.q, q0), (self._qd, qd0), (self.nu, nu0)))
        self._trig = None

    def step(self, t: float, dt: float, tau: Array) -> None:
        h = dt / self.substeps
        if self.form == "fast":
            self._step_fast(t, h, tau[0], tau[1])
            return
        n = self.truth.n
        x = np.concatenate([self.q, self.nu])
        for i in range(self.substeps):
            t0 = t + i * h
            k1 = self._rhs(t0, x, tau)
            k2 = self._rhs(t0 + 0.5 * h, x + 0.5 * h * k1, tau)
            k3 = self._rhs(t0 + 0.5 * h, x + 0.5 * h * k2, tau)
            k4 = self._rhs(t0 + h, x + h * k3, tau)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.q, self.nu = x[:n], x[n:]

    def _rhs(self, t: float, x: Array, tau: Array) -> Array:
        sysm = self.truth
        n = sysm.n
        q, nu = x[:n], x[n:]
        S = sysm.S(q)
        qd = _mv(S, nu)
        M = sysm.M(q)
        force = _mv(sysm.E(q), tau) - sysm.G(q) - self.dist(t) - _mv(
            np.matmul(M, sysm.S_dot(q, qd)) + np.matmul(sysm.C(q, qd), S), nu)
        St = S.transpose(0, 2, 1)
        nu_dot = np.linalg.solve(np.matmul(np.matmul(St, M), S),
                                 _mv(St, force).T[:, :, None])[:, :, 0].T
        return np.concatenate([qd, nu_dot])

    def _step_fast(self, t: float, h: float, tau1: Array, tau2: Array) -> None:
        """Plant._step_fast per run, the state stacked as rows x, y, theta, v, omega (one
        operation per stage for all five); sin and cos of theta are kept from one step to the
        next."""
        sysm = self.truth
        inv_m, inv_i = 1.0 / sysm.mass, 1.0 / sysm.inertia  # type: ignore[attr-defined]
        P, L = sysm.wheel_radius, sysm.half_axle  # type: ignore[attr-defined]
        f_v = (tau1 + tau2) / P
        f_w = L * (tau1 - tau2) / P
        dist = self.dist
        X = np.concatenate([self.q, self.nu])
        if self._trig is None:
            self._trig = np.sin(X[2]), np.cos(X[2])
        s1, c1 = self._trig

        def rhs(tt: float, s: Array, c: Array, V: Array) -> Array:
            """X' at the stage state V = (theta, v, omega) with sin, cos of its theta."""
            d0, d1, d2 = dist.columns(tt)
            dv = f_v if d0 is None else f_v + s * d0
            if d1 is not None:
                dv = dv - c * d1
            dw = f_w if d2 is None else f_w - d2
            K = np.empty_like(X)
            np.multiply(-s, V[1], out=K[0])
            np.multiply(c, V[1], out=K[1])
            K[2] = V[2]
            np.multiply(dv, inv_m, out=K[3])
            np.multiply(dw, inv_i, out=K[4])
            return K

        half, c6 = 0.5 * h, h / 6.0
        for i in range(self.substeps):
            t0 = t + i * h
            k1 = rhs(t0, s1, c1, X[2:])
            V = X[2:] + half * k1[2:]
            k2 = rhs(t0 + half, np.sin(V[0]), np.cos(V[0]), V)
            V = X[2:] + half * k2[2:]
            k3 = rhs(t0 + half, np.sin(V[0]), np.cos(V[0]), V)
            V = X[2:] + h * k3[2:]
            k4 = rhs(t0 + h, np.sin(V[0]), np.cos(V[0]), V)
            X = X + c6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            s1, c1 = np.sin(X[2]), np.cos(X[2])
        self._trig = s1, c1
        self.q, self.nu = X[:3], X[3:]
        qd = np.empty((3, X.shape[1]))
        np.multiply(-s1, X[3], out=qd[0])
        np.multiply(c1, X[3], out=qd[1])
        qd[2] = X[4]
        self._qd = qd


class _Sensor:
    """sensor.Sensor for N runs: the same seeded draws (in blocks of CHUNK samples) and
    delays."""

    def __init__(self, scenarios: Sequence[Scenario], n: int) -> None:
        from .sensor import Sensor

        sensors = [Sensor(sc.sensor, n, 1.0 / sc.rate) for sc in scenarios]
        self.n = n
        self.q_std = _rows([s._std[0] for s in sensors])
        self.qd_std = _rows([s._std[1] for s in sensors])
        self.rngs = [np.random.default_rng(sc.sensor.seed) for sc in scenarios]
        self.delay = np.array([sc.sensor.delay for sc in scenarios], dtype=np.int64)
        self.line = np.zeros((int(self.delay.max()) + 1, 2 * n, len(scenarios)))
        self.runs = np.arange(len(scenarios))
        self._draws = np.zeros((0, 2 * n, len(scenarios)))

    def measure(self, k: int, q: Array, qd: Array) -> tuple[Array, Array]:
        j = k % CHUNK
        if j == 0:  # (CHUNK, 2n, N): each run's generator draws its own block
            self._draws = np.stack([rng.standard_normal((CHUNK, 2 * self.n))
                                    for rng in self.rngs], axis=2)
        z = self._draws[j]
        n, depth = self.n, len(self.line)
        self.line[k % depth] = np.concatenate([q + self.q_std * z[:n],
                                               qd + self.qd_std * z[n:]])
        out = self.line[np.maximum(k - self.delay, 0) % depth, :, self.runs].T
        return out[:n], out[n:]


class _Batch:
    def __init__(self, scenarios: Sequence[Scenario], records: bool) -> None:
        self.scenarios, self.records = scenarios, records
        first = scenarios[0]
        self.model = batch_system([sc.model for sc in scenarios])
        self.law = BatchLaw(self.model, [sc.gains for sc in scenarios])
        self.plant = _Plant(scenarios, plant_form(first))  # type: ignore[arg-type]
        self.sensor = None if first.sensor.exact else _Sensor(scenarios, first.truth.n)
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
                mq, mqd = (q, qd) if self.sensor is None else self.sensor.measure(k, q, qd)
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
