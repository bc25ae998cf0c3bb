"""What `nhsmc analyze` writes of a run as it is read (`analysis.Sink`): the CSV files at full
resolution, and the plot's samples, decimated to a bounded number."""

from __future__ import annotations

import csv
from typing import IO, Any

import numpy as np

from .analysis import Sink, joined_record
from .core.record import RunRecord

PLOT_SAMPLES = 20_000
"""Tracking samples a plot keeps at most: every k-th, k doubling as the run grows."""


class CsvSink(Sink):
    """The run's tracking and torque columns (`RunRecord.tracking_columns`,
    `torque_columns`), appended piece by piece to two open files."""

    def __init__(self, tracking: IO[str], torques: IO[str]) -> None:
        self.files = (tracking, torques)
        self.restart()

    def restart(self) -> None:
        for fh in self.files:
            fh.seek(0)
            fh.truncate()
        self.writers = [csv.writer(fh) for fh in self.files]
        self.started = [False, False]

    def add(self, piece: RunRecord) -> None:
        for i, cols in enumerate((piece.tracking_columns(), piece.torque_columns())):
            if not self.started[i]:
                self.writers[i].writerow(cols)
                self.started[i] = True
            self.writers[i].writerows(zip(*(np.asarray(c).tolist() for c in cols.values())))


class PlotSamples(Sink):
    """Every k-th tracking sample of the run (k a power of two, from 1), at most
    PLOT_SAMPLES of them: what the figures draw."""

    def __init__(self, limit: int = PLOT_SAMPLES) -> None:
        self.limit = limit
        self.restart()

    def restart(self) -> None:
        self.every, self.seen = 1, 0
        self.kept: list[tuple[np.ndarray, RunRecord]] = []

    def add(self, piece: RunRecord) -> None:
        index = self.seen + np.arange(len(piece.t))
        self.seen += len(piece.t)
        self._keep(index, piece)
        while sum(len(i) for i, _ in self.kept) > self.limit:
            self.every *= 2
            kept, self.kept = self.kept, []
            for index, rows in kept:
                self._keep(index, rows)

    def _keep(self, index: np.ndarray, piece: RunRecord) -> None:
        keep = index % self.every == 0
        if keep.any():
            self.kept.append((index[keep], _rows(piece, keep)))

    def series(self) -> dict[str, Any]:
        """RunRecord.plot_series of the kept samples."""
        pieces = [p for _, p in self.kept]
        return joined_record(pieces[0].system, pieces, pieces[0].slip is not None).plot_series()

    def label(self, label: str) -> str:
        """The run's label in the figures, saying when they are decimated."""
        if self.every == 1:
            return label
        return f"{label} (every {self.every}th of {self.seen} samples)"


def _rows(piece: RunRecord, keep: np.ndarray) -> RunRecord:
    def take(a: Any) -> Any:
        return None if a is None else a[keep]

    return RunRecord(piece.system, piece.t[keep], piece.q[keep], piece.qd[keep],
                     piece.zd[keep], piece.zd_dot[keep], piece.e[keep], piece.e_dot[keep],
                     piece.s[keep], np.zeros(0), np.zeros((0, piece.system.r)),
                     slip=take(piece.slip), slip_names=piece.slip_names,
                     q_odom=take(piece.q_odom))
