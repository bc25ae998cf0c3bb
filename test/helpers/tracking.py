"""Tracking checks that hold under every condition: a recorded run's metrics computed on its
samples outside the interruptions the analysis found (each followed by `recovery_s` in which
the law re-converges), with the share of the run so left out bounded."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


def metrics_outside_interruptions(path: str, recovery_s: float = 1.0,
                                  max_left_out: float = 0.3) -> dict[str, Any]:
    """The run's metrics without the samples of its interruptions (and `recovery_s` after
    each); AssertionError if more than `max_left_out` of the run is so left out."""
    from nhsmc_ros.analysis import load_run

    run = load_run(path)
    record = run.record
    spans = run.health["interruption_spans_s"]

    def keep(t: np.ndarray) -> np.ndarray:
        out = np.ones(len(t), dtype=bool)
        for a, b in spans:
            out &= ~((t >= a) & (t <= b + recovery_s))
        return out

    rows, torques = keep(record.t), keep(record.t_tau)
    left_out = 1.0 - rows.mean()
    assert left_out <= max_left_out, (
        f"{path}: interruptions {spans} leave out {left_out:.0%} of the run (at most "
        f"{max_left_out:.0%} may be)")
    cut = {f.name: getattr(record, f.name)[rows] for f in dataclasses.fields(record)
           if f.name in ("t", "q", "qd", "zd", "zd_dot", "e", "e_dot", "s")
           or (f.name == "slip" and record.slip is not None)}
    sub = dataclasses.replace(record, **cut, t_tau=record.t_tau[torques],
                              tau=record.tau[torques])
    values = run.values
    out = sub.metrics(values["metrics.threshold"], values["metrics.settle_s"],
                      values["metrics.slip_tolerance"])
    out["left_out"] = left_out
    out["interruptions"] = len(spans)
    return out
