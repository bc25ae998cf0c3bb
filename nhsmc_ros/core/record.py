"""One record of a run, simulated (core.simulation) or recorded (analysis.load_run): its time
series on the controller's time axis, its metrics, its CSV columns and its plot input."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .metrics import BLOCK, SLIP_TOLERANCE, SlipMetrics, TrackingMetrics
from .systems import Array, NonholonomicSystem


class _Blocks:
    """Rows of several arrays regrouped into blocks of BLOCK."""

    def __init__(self, take: Any) -> None:
        self.take, self.rows = take, 0
        self.parts: list[tuple[Any, ...]] = []

    def add(self, *arrays: Any) -> None:
        self.parts.append(arrays)
        self.rows += len(arrays[0])
        if self.rows >= BLOCK:
            self.flush(whole_blocks=True)

    def flush(self, whole_blocks: bool = False) -> None:
        if not self.parts:
            return
        cols = [None if parts[0] is None else np.concatenate(parts)
                for parts in zip(*self.parts)]
        n = self.rows
        end = n - n % BLOCK if whole_blocks else n
        for a in range(0, end, BLOCK):
            self.take(*(None if c is None else c[a:min(a + BLOCK, end)] for c in cols))
        rest = [None if c is None else c[end:] for c in cols]
        self.parts = [tuple(rest)] if end < n else []
        self.rows = n - end


class RunMetrics:
    """A run's metric object accumulated chunk by chunk (tracking samples and torques, each
    in time order, added up in blocks of BLOCK): the core's (`TrackingMetrics`), the
    system's own (`run_metrics_stream`), the slip and, for a robot-shaped recording, the
    odometry's (which keeps its series)."""

    def __init__(self, system: NonholonomicSystem, threshold: float, settle_s: float,
                 slip_tolerance: float = SLIP_TOLERANCE, slip_names: Sequence[str] = (),
                 odometry: bool = False) -> None:
        self.system, self.settle_s = system, settle_s
        self.tracking = TrackingMetrics(1, threshold, settle_s, system.output_names,
                                        system.actuator_names)
        self.own = system.run_metrics_stream(settle_s)
        self.slip = SlipMetrics(slip_names, settle_s, slip_tolerance) if slip_names else None
        self._odometry: list[tuple[Array, ...]] | None = [] if odometry else None
        self._tracking, self._torques = _Blocks(self._add_tracking), _Blocks(self._add_torque)

    def add_tracking(self, t: Array, q: Array, zd: Array, zd_dot: Array, e: Array,
                     e_dot: Array, s: Array, slip: Array | None = None,
                     q_odom: Array | None = None) -> None:
        t = np.asarray(t, float)
        if len(t):
            self._tracking.add(t, q, zd, zd_dot, e, e_dot, s, slip, q_odom)

    def add_torque(self, t_tau: Array, tau: Array) -> None:
        t_tau = np.asarray(t_tau, float)
        if len(t_tau):
            self._torques.add(t_tau, np.asarray(tau, float))

    def _add_tracking(self, t: Array, q: Array, zd: Array, zd_dot: Array, e: Array,
                      e_dot: Array, s: Array, slip: Array | None, q_odom: Array | None
                      ) -> None:
        e, e_dot, s = (np.asarray(a, float).reshape(len(t), -1, 1) for a in (e, e_dot, s))
        self.tracking.add_tracking(t, e, e_dot, s)
        self.own.add(t, q, zd, zd_dot)
        if self.slip is not None and slip is not None:
            self.slip.add(t, slip)
        if self._odometry is not None and q_odom is not None:
            self._odometry.append((t, q, q_odom, zd, zd_dot))

    def _add_torque(self, t_tau: Array, tau: Array) -> None:
        self.tracking.add_torque(t_tau, tau.reshape(len(t_tau), -1, 1))

    def result(self, constraint_residual: float | None = None,
               saturated: Array | None = None) -> dict[str, Any]:
        self._tracking.flush()
        self._torques.flush()
        out = self.tracking.result(0)
        out.update(self.own.result())
        if constraint_residual is not None:
            out["constraint_residual_max"] = constraint_residual
        if saturated is not None:
            out["torque_limit_hit"] = bool(np.any(saturated))
        if self.slip is not None:
            out["slip"] = self.slip.result()
        if self._odometry is not None:
            n, p = self.system.n, self.system.p
            t, q, q_odom, zd, zd_dot = (np.concatenate(parts) for parts in zip(*self._odometry)) \
                if self._odometry else (np.zeros(0), np.zeros((0, n)), np.zeros((0, n)),
                                        np.zeros((0, p)), np.zeros((0, p)))
            out["odometry"] = odometry_metrics(self.system, t, q, q_odom, zd, zd_dot,
                                               self.settle_s)
        out["system"] = self.system.name
        return out


def odometry_metrics(sysm: NonholonomicSystem, t: Array, q: Array, q_odom: Array, zd: Array,
                     zd_dot: Array, settle_s: float) -> dict[str, Any]:
    """The error the controller believed (the system's run metrics on the odometry's
    state), the odometry's drift from the truth (position in m, heading in rad), and its
    calibration: the factors on its wheel radius and separation multipliers that make its
    path as long as the truth's and its turns as large (distance and total heading change
    over the run)."""
    ok = np.isfinite(q_odom).all(axis=1)
    q_odom = q_odom[ok]
    truth = np.array([sysm.planar_pose(row) for row in q[ok]]).reshape(-1, 3)
    odom = np.array([sysm.planar_pose(row) for row in q_odom]).reshape(-1, 3)
    position = np.hypot(*(odom[:, :2] - truth[:, :2]).T)
    heading = np.abs(np.remainder(odom[:, 2] - truth[:, 2] + np.pi, 2 * np.pi) - np.pi)
    believed = sysm.run_metrics(t[ok], q_odom, zd[ok], zd_dot[ok], settle_s)

    def travel(pose: Array) -> tuple[float, float]:
        step = np.diff(pose, axis=0)
        return float(np.hypot(*step[:, :2].T).sum()), float(np.abs(step[:, 2]).sum())

    (length, turn), (odom_length, odom_turn) = travel(truth), travel(odom)
    radius = length / odom_length if odom_length > 0 else None
    separation = (radius * odom_turn / turn if radius is not None and turn > 0 else None)
    return {"samples": int(ok.sum()), "believed": believed,
            "drift_max_m": float(position.max(initial=0.0)),
            "drift_final_m": float(position[-1]) if len(position) else None,
            "heading_drift_max_rad": float(heading.max(initial=0.0)),
            "calibration": {"wheel_radius_factor": radius,
                            "wheel_separation_factor": separation}}


@dataclass
class RunRecord:
    """Signals at the instants t (s): q, q', z_d, z_d', e (8), e' and s (10); tau on its own
    axis t_tau (the control instants offline, the torque stamps of a recording). u, eta and
    saturated are known offline only, as are the law's integral states `internal` (columns
    `internal_names`)."""

    system: NonholonomicSystem
    t: Array
    q: Array
    qd: Array
    zd: Array
    zd_dot: Array
    e: Array
    e_dot: Array
    s: Array
    t_tau: Array
    tau: Array
    u: Array | None = None
    eta: Array | None = None
    saturated: Array | None = None
    constraint_residual: float | None = None
    internal: Array | None = None
    internal_names: tuple[str, ...] = ()
    slip: Array | None = None
    """A MuJoCo plant's slip in m/s on the axis t (columns `slip_names`: lateral, then each
    wheel's longitudinal slip)."""
    slip_names: tuple[str, ...] = ()
    q_odom: Array | None = None
    """A robot-shaped plant's recording: the state as its odometry gave it (what the
    controller believed) at the instants t, beside the truth q."""

    @property
    def z(self) -> Array:
        return self.e + self.zd

    def metrics(self, threshold: float = 0.05, settle_s: float = 1.0,
                slip_tolerance: float = SLIP_TOLERANCE) -> dict[str, Any]:
        """The metric object of `nhsmc simulate --json` and `nhsmc analyze --json`: one chunk
        of `RunMetrics`."""
        acc = RunMetrics(self.system, threshold, settle_s, slip_tolerance, self.slip_names,
                         self.q_odom is not None)
        acc.add_tracking(self.t, self.q, self.zd, self.zd_dot, self.e, self.e_dot, self.s,
                         self.slip, self.q_odom)
        acc.add_torque(self.t_tau, self.tau)
        return acc.result(self.constraint_residual, self.saturated)

    def plot_series(self) -> dict[str, Array]:
        """The input of plotting.plot_figures: e, e', s against t, the planar pose (x, y, yaw)
        of the robot and, for planar outputs, the paths of z and z_d."""
        sysm = self.system
        series = {"t": self.t, "e": self.e, "e_dot": self.e_dot, "s": self.s,
                  "pose": np.array([sysm.planar_pose(q) for q in self.q]).reshape(-1, 3)}
        if self.slip is not None:
            series.update(slip=self.slip, slip_names=np.array(self.slip_names))
        if self.q_odom is not None:
            ok = np.isfinite(self.q_odom).all(axis=1)
            series["odom_pose"] = np.array([sysm.planar_pose(q) for q in self.q_odom[ok]]
                                           ).reshape(-1, 3)
        if sysm.planar_outputs:
            series.update(z=self.z, zd=self.zd)
        return series

    def tracking_columns(self) -> dict[str, Array]:
        """CSV columns named by the system: t, q_<coord>, qd_<coord>, zd_<z>, zd_dot_<z>,
        e_<z>, e_dot_<z>, s<i> (and u<i>, eta, saturated when known)."""
        sysm = self.system
        cols: dict[str, Array] = {"t": self.t}
        for key, names in (("q", sysm.coordinate_names), ("qd", sysm.coordinate_names),
                           ("zd", sysm.output_names), ("zd_dot", sysm.output_names),
                           ("e", sysm.output_names), ("e_dot", sysm.output_names)):
            arr = getattr(self, key)
            cols.update({f"{key}_{name}": arr[:, i] for i, name in enumerate(names)})
        cols.update({f"s{i + 1}": self.s[:, i] for i in range(self.s.shape[1])})
        if self.u is not None:
            cols.update({f"u{i + 1}": self.u[:, i] for i in range(self.u.shape[1])})
        if self.eta is not None:
            cols["eta"] = self.eta
        if self.saturated is not None:
            cols["saturated"] = np.asarray(self.saturated, float)
        if self.internal is not None:
            cols.update({name.replace("/", "_"): self.internal[:, i]
                         for i, name in enumerate(self.internal_names)})
        if self.slip is not None:
            cols.update({f"slip_{name}": self.slip[:, i]
                         for i, name in enumerate(self.slip_names)})
        return cols

    def torque_columns(self) -> dict[str, Array]:
        """CSV columns: t (the torques' own axis) and tau_<actuator>."""
        return {"t": self.t_tau, **{f"tau_{a}": self.tau[:, i]
                                     for i, a in enumerate(self.system.actuator_names)}}

    def columns(self) -> dict[str, Array]:
        """All columns in one table when tau shares the time axis (offline runs)."""
        cols = self.tracking_columns()
        if len(self.t_tau) == len(self.t) and np.array_equal(self.t_tau, self.t):
            cols.update({k: v for k, v in self.torque_columns().items() if k != "t"})
        return cols
