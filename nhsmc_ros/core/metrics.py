"""Tracking metrics of a closed-loop run (offline or rebuilt from a recording)."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from . import diagnostic_keys as keys
from .arrays import Array
from .specs import ParamSpec


BLOCK = 8192
"""Samples a run's sums add up at a time (`record.RunMetrics`, `BlockSum`): the same blocks
however a run arrives, so its figures do not depend on how it was read (in one piece or chunk
by chunk), to the last bit."""


class BlockSum:
    """A sum of terms in arrival order, added up in blocks of BLOCK terms."""

    def __init__(self) -> None:
        self.total = 0.0
        self._parts: list[Array] = []
        self._n = 0

    def add(self, terms: Array) -> None:
        self._parts.append(np.asarray(terms, float))
        self._n += len(terms)
        if self._n >= BLOCK:
            self._sum(whole_blocks=True)

    def _sum(self, whole_blocks: bool) -> None:
        terms = np.concatenate(self._parts) if self._parts else np.zeros(0)
        end = len(terms) - len(terms) % BLOCK if whole_blocks else len(terms)
        for a in range(0, end, BLOCK):
            self.total += float(terms[a:a + BLOCK].sum())
        self._parts, self._n = [terms[end:]], len(terms) - end

    def value(self) -> float:
        self._sum(whole_blocks=False)
        return self.total


def compute_metrics(t: Array, e: Array, e_dot: Array, s: Array, tau: Array, *,
                    threshold: float = 0.05, settle_s: float = 1.0,
                    output_names: Sequence[str] = (), actuator_names: Sequence[str] = (),
                    t_tau: Array | None = None
                    ) -> dict[str, Any]:
    """The metric object of `nhsmc simulate --json` and `nhsmc analyze --json`; a metric that
    cannot be computed (or is not finite) is None, its reason in `unavailable`.

    reaching_time_s: first t with ||s|| < threshold (None if never); rms_e,
    max_abs_e_after_settle, max_abs_edot_after_settle: per output over t >= t0 + settle_s;
    max_abs_tau: per actuator; chattering_tv_per_s: total variation of tau per second;
    control_energy: integral of tau^2 dt per actuator (tau held between its samples).
    tau may have its own time axis `t_tau` (a recording); by default it is sampled at t.
    One run of `TrackingMetrics`, which computes them.
    """
    t = np.asarray(t, float)
    e, e_dot, s = (np.asarray(a, float).reshape(len(t), -1, 1) for a in (e, e_dot, s))
    t_tau = t if t_tau is None else np.asarray(t_tau, float)
    tau = np.asarray(tau, float).reshape(len(t_tau), -1, 1)
    acc = TrackingMetrics(1, threshold, settle_s, output_names, actuator_names)
    acc.add_tracking(t, e, e_dot, s)
    acc.add_torque(t_tau, tau)
    return acc.result(0)


class TrackingMetrics:
    """The metrics of `compute_metrics` for a batch of N runs, accumulated chunk by chunk:
    tracking samples with `add_tracking` (t of shape (C,), e, e' and s of shape (C, p, N):
    sample, entry, run), torques with `add_torque` (on their own axis), then `result(i)` per
    run. threshold and settle_s may differ per run."""

    def __init__(self, runs: int, threshold: Array | float = 0.05, settle_s: Array | float = 1.0,
                 output_names: Sequence[str] = (), actuator_names: Sequence[str] = ()) -> None:
        self.runs = runs
        self.threshold = np.broadcast_to(np.asarray(threshold, float), (runs,))
        self.settle_s = np.broadcast_to(np.asarray(settle_s, float), (runs,))
        self.output_names, self.actuator_names = list(output_names), list(actuator_names)
        self.t_first: float | None = None
        self.t_last = 0.0
        self.samples = 0
        self.reached = np.full(runs, np.nan)
        self.diverged = np.full(runs, np.nan)
        self._e2 = self._e_max = self._edot_max = np.zeros((0, runs))
        self._after = np.zeros(runs, dtype=np.int64)
        self.tau_first: float | None = None
        self._tau_prev: Array | None = None
        self._t_tau_prev = 0.0
        self._tau_max = self._tv = self._energy = np.zeros((0, runs))

    @np.errstate(all="ignore")
    def add_tracking(self, t: Array, e: Array, e_dot: Array, s: Array) -> None:
        t = np.asarray(t, float)
        if not len(t):
            return
        if self.t_first is None:
            self.t_first = float(t[0])
            p = e.shape[1]
            self._e2 = np.zeros((p, self.runs))
            self._e_max = np.zeros((p, self.runs))
            self._edot_max = np.zeros((p, self.runs))
        t_rel = t - self.t_first
        pending = np.isnan(self.reached)
        if pending.any():
            below = np.sqrt((s * s).sum(axis=1)) < self.threshold
            hit = below.any(axis=0) & pending
            self.reached[hit] = t_rel[np.argmax(below[:, hit], axis=0)]
        if not np.isfinite(e.sum() + e_dot.sum()):
            bad = ~(np.isfinite(e).all(axis=1) & np.isfinite(e_dot).all(axis=1))
            new = bad.any(axis=0) & np.isnan(self.diverged)
            self.diverged[new] = t_rel[np.argmax(bad[:, new], axis=0)]
        for settle in np.unique(self.settle_s):
            after = t_rel >= settle
            if not after.any():
                continue
            runs = self.settle_s == settle
            ea, eda = (x[after] if runs.all() else x[after][:, :, runs] for x in (e, e_dot))
            self._e2[:, runs] += (ea * ea).sum(axis=0)
            self._e_max[:, runs] = np.maximum(self._e_max[:, runs], np.abs(ea).max(axis=0))
            self._edot_max[:, runs] = np.maximum(self._edot_max[:, runs],
                                                 np.abs(eda).max(axis=0))
            self._after[runs] += int(after.sum())
        self.samples += len(t)
        self.t_last = float(t[-1])

    @np.errstate(all="ignore")
    def add_torque(self, t_tau: Array, tau: Array) -> None:
        """tau of shape (C, r, N) at the instants t_tau (held until the next one)."""
        t_tau = np.asarray(t_tau, float)
        if not len(t_tau):
            return
        if self._tau_prev is None:
            self.tau_first = float(t_tau[0])
            r = tau.shape[1]
            self._tau_max = np.zeros((r, self.runs))
            self._tv = np.zeros((r, self.runs))
            self._energy = np.zeros((r, self.runs))
        else:
            prev = self._tau_prev
            self._tv += np.abs(tau[0] - prev)
            self._energy += prev ** 2 * (float(t_tau[0]) - self._t_tau_prev)
        self._tau_max = np.maximum(self._tau_max, np.abs(tau).max(axis=0))
        if len(t_tau) > 1:
            self._tv += np.abs(np.diff(tau, axis=0)).sum(axis=0)
            self._energy += np.einsum("crn,c->rn", tau[:-1] ** 2, np.diff(t_tau))
        self._tau_prev = tau[-1].copy()
        self._t_tau_prev = float(t_tau[-1])

    @np.errstate(all="ignore")
    def result(self, i: int) -> dict[str, Any]:
        """The metric object of run i (as `compute_metrics` gives it)."""
        if self.t_first is None:
            raise ValueError("no tracking sample: nothing to compute metrics from")
        if self.tau_first is None:
            raise ValueError("no torque sample: nothing to compute metrics from")
        threshold, settle_s = float(self.threshold[i]), float(self.settle_s[i])
        p = self._e2.shape[0]
        count = int(self._after[i])
        settled = count > 0
        span = self.t_last - self.t_first if self.samples > 1 else 0.0
        tau_span = self._t_tau_prev - self.tau_first
        tv = self._tv[:, i] / tau_span if tau_span > 0 else np.zeros(self._tv.shape[0])
        reached = float(self.reached[i])
        metrics: dict[str, Any] = {
            "reaching_time_s": None if np.isnan(reached) else reached,
            "rms_e": _per(np.sqrt(self._e2[:, i] / count) if settled else None,
                          self.output_names, p),
            "max_abs_e_after_settle": _per(self._e_max[:, i] if settled else None,
                                           self.output_names, p),
            "max_abs_edot_after_settle": _per(self._edot_max[:, i] if settled else None,
                                              self.output_names, p),
            "max_abs_tau": _per(self._tau_max[:, i], self.actuator_names),
            "chattering_tv_per_s": _per(tv, self.actuator_names),
            "control_energy": _per(self._energy[:, i], self.actuator_names),
            "threshold": threshold,
            "settle_s": settle_s,
            "duration_s": span,
            "samples": self.samples,
        }
        unavailable = {}
        if not settled:
            why = f"the run ({span:g} s) is not longer than settle_s ({settle_s:g} s)"
            unavailable = {k: why for k in ("rms_e", "max_abs_e_after_settle",
                                            "max_abs_edot_after_settle")}
        if np.isnan(reached):
            unavailable["reaching_time_s"] = f"||s|| never fell below threshold {threshold:g}"
        diverged = not np.isnan(self.diverged[i])
        if diverged:
            metrics["diverged_at_s"] = float(self.diverged[i])
        for key, value in metrics.items():
            if isinstance(value, dict) and None in value.values() and key not in unavailable:
                unavailable[key] = "not finite: the run diverged" + (
                    f" (the state at t = {metrics['diverged_at_s']:g} s)" if diverged else "")
        metrics["unavailable"] = unavailable or None
        return metrics


@np.errstate(all="ignore")
def planar_metrics(t: Array, z: Array, zd: Array, zd_dot: Array, yaw: Array, settle_s: float
                   ) -> dict[str, float | None]:
    """Errors of a point z tracking a path z_d in the plane, in m and rad:
    cross-track (distance from z to the polyline of the z_d samples), along-track (e along
    the path's tangent z_d'/|z_d'|), heading (yaw - the tangent's direction, where the path
    moves), each as max |.| over t >= t0 + settle_s and RMS there, and the final position
    error |z(T) - z_d(T)|. None where there is no sample (or the run diverged). One run of
    `PlanarMetrics`."""
    acc = PlanarMetrics(settle_s)
    acc.add(t, z, zd, zd_dot, yaw)
    return acc.result()


class PlanarMetrics:
    """`planar_metrics` accumulated chunk by chunk. The cross-track needs the whole path: it
    keeps the z_d samples, and z after settling (32 bytes a sample)."""

    def __init__(self, settle_s: float) -> None:
        self.settle_s = settle_s
        self.t0: float | None = None
        self._path: list[Array] = []
        self._z_after: list[Array] = []
        self._max = {"along": 0.0, "heading": 0.0}
        self._seen = {"along": 0, "heading": 0}
        self._finite = {"along": True, "heading": True}
        self._last: tuple[Array, Array] | None = None

    @np.errstate(all="ignore")
    def add(self, t: Array, z: Array, zd: Array, zd_dot: Array, yaw: Array) -> None:
        t = np.asarray(t, float)
        if not len(t):
            return
        z, zd, zd_dot = (np.asarray(a, float).reshape(len(t), 2) for a in (z, zd, zd_dot))
        if self.t0 is None:
            self.t0 = float(t[0])
        after = (t - self.t0) >= self.settle_s
        self._path.append(zd)
        self._z_after.append(z[after])
        speed = np.linalg.norm(zd_dot, axis=1)
        moving = speed > 1e-6
        tangent = zd_dot / np.where(moving, speed, 1.0)[:, None]
        along = np.einsum("ij,ij->i", z - zd, tangent)
        heading = np.angle(np.exp(1j * (np.asarray(yaw, float)
                                        - np.arctan2(zd_dot[:, 1], zd_dot[:, 0]))))
        for key, values in (("along", along), ("heading", heading)):
            v = values[after & moving]
            if len(v):
                self._seen[key] += len(v)
                self._finite[key] &= bool(np.isfinite(v).all())
                self._max[key] = max(self._max[key], float(np.abs(v).max()))
        self._last = (z[-1], zd[-1])

    @np.errstate(all="ignore")
    def result(self) -> dict[str, float | None]:
        if self._last is None:
            return {}
        after = np.concatenate(self._z_after)
        cross = cross_track(after, np.concatenate(self._path))

        def stat(key: str) -> float | None:
            return self._max[key] if self._seen[key] and self._finite[key] else None

        finite = len(cross) and np.isfinite(cross).all()
        final = float(np.linalg.norm(self._last[0] - self._last[1]))
        return {
            "max_cross_track_after_settle": float(np.abs(cross).max()) if finite else None,
            "rms_cross_track_after_settle": float(np.sqrt(np.mean(cross * cross)))
            if finite else None,
            "max_along_track_after_settle": stat("along"),
            "max_heading_error_after_settle": stat("heading"),
            "final_position_error": final if np.isfinite(final) else None,
        }


def cross_track(z: Array, path: Array) -> Array:
    """Distance of each point z to the polyline through the points of `path` (nearest vertex
    by a k-d tree, then the two segments at it)."""
    from scipy.spatial import cKDTree  # 0.2 s to import: only when needed

    path = np.asarray(path, float)
    ok = np.isfinite(path).all(axis=1)
    if not ok.any():
        return np.full(len(z), np.nan)
    path = path[ok]
    keep = np.ones(len(path), bool)
    keep[1:] = np.any(path[1:] != path[:-1], axis=1)  # a held point is one vertex
    path = path[keep]
    if len(path) == 1:
        return np.linalg.norm(z - path[0], axis=1)
    finite = np.isfinite(z).all(axis=1)
    out = np.full(len(z), np.nan)
    pts = z[finite]
    _, j = cKDTree(path).query(pts)
    j = np.minimum(j, len(path) - 1)  # a point too far for any distance: index len(path)
    best = np.linalg.norm(pts - path[j], axis=1)
    for lo in (np.maximum(j - 1, 0), np.minimum(j, len(path) - 2)):
        a, b = path[lo], path[lo + 1]
        ab = b - a
        u = np.clip(np.einsum("ij,ij->i", pts - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        best = np.minimum(best, np.linalg.norm(pts - (a + u[:, None] * ab), axis=1))
    out[finite] = best
    return out


def _per(values: Array | None, names: Sequence[str], count: int | None = None
         ) -> dict[str, float | None]:
    """Per name; None where a value is missing or not finite (no NaN/inf in a metric)."""
    n = len(values) if values is not None else count or 0
    names = list(names) or [str(i + 1) for i in range(n)]
    if values is None:
        return {name: None for name in names}
    return {name: float(v) if np.isfinite(v) else None for name, v in zip(names, values)}


class LatencyHistogram:
    """State stamp -> arrival of the torque answering it, in 10 us bins up to 10 ms: exact
    enough percentiles at any run length in constant memory."""

    BIN_NS = 10_000

    def __init__(self, bins: int = 1000) -> None:
        self.counts = [0] * (bins + 1)
        self.max_ns = 0

    def add(self, latency_ns: int) -> None:
        self.counts[min(max(latency_ns, 0) // self.BIN_NS, len(self.counts) - 1)] += 1
        self.max_ns = max(self.max_ns, latency_ns)

    def merge(self, other: "LatencyHistogram") -> None:
        self.counts = [a + b for a, b in zip(self.counts, other.counts)]
        self.max_ns = max(self.max_ns, other.max_ns)

    def percentile_ms(self, q: float) -> float | None:
        total = sum(self.counts)
        if not total:
            return None
        seen = 0
        for i, n in enumerate(self.counts):
            seen += n
            if seen >= q / 100.0 * total:
                return (i + 0.5) * self.BIN_NS * 1e-6
        return None

    def summary(self) -> dict[str, str]:
        if not sum(self.counts):
            return {}
        p50, p99, top = keys.LATENCY_KEYS
        return {p50: f"{self.percentile_ms(50):.3f}", p99: f"{self.percentile_ms(99):.3f}",
                top: f"{self.max_ns * 1e-6:.3f}"}


class LoopHealth:
    """The real-time loop's timing, recorded once per event: the periods that ended and whether
    each was answered before the next tick, and the stamp-to-torque latency of the answers.
    Each window (one per diagnostics period) is judged against `min_on_time_share` (0 = not
    judged) and `max_latency_p99_s`, then added to the run's totals. The first window with
    periods holds the loop's start (discovery, first allocations) and is not judged.

    A window without a single torque says that no controller answers (`unanswered`: it is
    inactive, stopped or gone), not that it is late. So that a controller's deactivation or
    return is not judged as lateness either, the periods after a window's last torque are
    judged with the next window (if that one has torques), and those before the first torque
    that follows an unanswered window are not judged."""

    def __init__(self, min_on_time_share: float, max_latency_p99_s: float) -> None:
        self.min_share, self.max_p99_s = min_on_time_share, max_latency_p99_s
        self.latency = LatencyHistogram()  # the run's, up to the last closed window
        self.periods = self.answered = 0
        self._window = LatencyHistogram()
        self._periods = self._answered = 0
        self._started = False
        self.unanswered = False
        """The last closed window had periods and no torque at all."""
        self._quiet = 0  # periods since the last torque
        self._torques = False  # a torque in this window
        self._excluded = self._carried = 0

    def add_periods(self, periods: int, answered: bool) -> None:
        """`periods` ended; the first was answered in time or not (the others were not)."""
        self._periods += periods
        self._answered += int(answered)
        if answered:  # the others passed without a tick: the plant's lateness, judged
            self._torque()
        else:
            self._quiet += periods

    def add_latency(self, latency_ns: int) -> None:
        self._window.add(latency_ns)
        self._torque()

    def _torque(self) -> None:
        if not self._torques and self.unanswered:  # no controller until now
            self._excluded += min(self._quiet, self._periods)
        self._torques = True
        self._quiet = 0

    def close_window(self) -> list[str]:
        """What was degraded in the window now closed (empty: healthy or nothing to judge)."""
        problems: list[str] = []
        self.unanswered = bool(self._started and self._periods and not self._torques)
        tail = min(self._quiet, self._periods) if self._torques else 0
        if self.unanswered:
            problems.append(f"no torque for {self._periods} periods")
        elif self._started:
            judged = self._periods + self._carried - self._excluded - tail
            if judged > 0 and self.min_share > 0.0:
                share = min(self._answered / judged, 1.0)
                if share < self.min_share:
                    problems.append(f"{share:.1%} of {judged} periods answered in time "
                                    f"(< {self.min_share:.0%})")
            p99 = self._window.percentile_ms(99)
            if p99 is not None and p99 * 1e-3 > self.max_p99_s:
                problems.append(f"p99 latency {p99:.3f} ms (> {self.max_p99_s * 1e3:.3g} ms)")
        self._started = self._started or self._periods > 0
        self.latency.merge(self._window)
        self.periods += self._periods
        self.answered += self._answered
        self._window = LatencyHistogram()
        self._periods = self._answered = self._excluded = 0
        self._carried = tail
        self._torques = False
        return problems

    def summary(self) -> dict[str, Any]:
        """The run's totals up to the last closed window (the plant's diagnostics keys)."""
        return {keys.PERIODS: self.periods, keys.ANSWERED_IN_TIME: self.answered,
                "on_time_share": f"{self.answered / self.periods:.5f}" if self.periods
                else "n/a", **self.latency.summary()}


SLIP_TOLERANCE = 0.1
"""m/s of slip above which a sample counts as slipping (`metrics.slip_tolerance`): above the
contacts' compliance (their creep under load, up to 0.07 m/s in these scenarios)."""


@np.errstate(all="ignore")
def slip_metrics(t: Array, slip: Array, names: Sequence[str], settle_s: float,
                 tolerance: float = SLIP_TOLERANCE) -> dict[str, Any]:
    """A MuJoCo plant's slip (m/s; lateral, then each wheel's longitudinal): max_abs over the
    run and after settle_s, rms after settle_s, and the share of samples in which any slip
    exceeds `tolerance` (the constraints broken, not only the contacts' compliance). One run
    of `SlipMetrics`."""
    acc = SlipMetrics(names, settle_s, tolerance)
    acc.add(t, slip)
    return acc.result()


class SlipMetrics:
    """`slip_metrics` accumulated chunk by chunk (the samples' t, from the run's first)."""

    def __init__(self, names: Sequence[str], settle_s: float,
                 tolerance: float = SLIP_TOLERANCE) -> None:
        self.names, self.settle_s, self.tolerance = list(names), settle_s, tolerance
        self.t0: float | None = None
        k = len(self.names)
        self._max, self._max_after = np.zeros(k), np.zeros(k)
        self._sq_after = np.zeros(k)
        self._known = self._after = self._slipping = 0

    @np.errstate(all="ignore")
    def add(self, t: Array, slip: Array) -> None:
        t = np.asarray(t, float)
        if not len(t):
            return
        if self.t0 is None:
            self.t0 = float(t[0])
        mag = np.abs(np.asarray(slip, float).reshape(len(t), -1))
        known = np.isfinite(mag).all(axis=1)
        after = known & ((t - self.t0) >= self.settle_s)
        if known.any():
            self._max = np.maximum(self._max, mag[known].max(axis=0))
            self._known += int(known.sum())
            self._slipping += int((mag[known].max(axis=1) > self.tolerance).sum())
        if after.any():
            self._max_after = np.maximum(self._max_after, mag[after].max(axis=0))
            self._sq_after += (mag[after] ** 2).sum(axis=0)
            self._after += int(after.sum())

    def result(self) -> dict[str, Any]:
        def per(values: Array, count: int) -> dict[str, float | None] | None:
            return {n: float(v) for n, v in zip(self.names, values)} if count else None

        return {
            "max_abs": per(self._max, self._known),
            "max_abs_after_settle": per(self._max_after, self._after),
            "rms_after_settle": per(np.sqrt(self._sq_after / max(self._after, 1)), self._after),
            "slipping_share": self._slipping / self._known if self._known else None,
            "tolerance": self.tolerance,
            "samples": self._known,
        }


SPECS = (
    ParamSpec("metrics.threshold", 0.05, "||s|| threshold of reaching_time_s", min_value=0.0),
    ParamSpec("metrics.settle_s", 1.0, "start of the after-settle window in s", min_value=0.0),
    ParamSpec("metrics.slip_tolerance", SLIP_TOLERANCE, "mujoco: m/s of slip above which a "
              "sample counts as slipping (slip.slipping_share)", min_value=0.0),
)
"""metrics.*: how a run is measured."""
