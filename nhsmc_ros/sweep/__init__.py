"""Parameter sweeps and Monte Carlo studies of the closed loop (`nhsmc sweep`): the sweep file
(spec), its tasks on Dask (runner), its rows and summary (table) and figures (plots).

Imports go one way: core <- sweep; nothing in core or the nodes imports it."""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ..core.errors import ConfigError
from .runner import Execution, Progress, SweepError, execute, pending_runs
from .spec import Sweep, load_sweep
from .table import Journal, summarize, write_summary, write_tables

__all__ = ["Result", "Sweep", "SweepError", "load_sweep", "run_sweep"]


@dataclass
class Result:
    """What a sweep left in its folder."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: list[Path] = field(default_factory=list)
    resumed: int = 0
    """Runs found done in the folder (a rerun resumes)."""
    interrupted: bool = False
    execution: Execution | None = None

    @property
    def complete(self) -> bool:
        return self.summary["finished"] == self.summary["runs"]


def run_sweep(sweep: Sweep, out: Path, workers: int, scheduler: str | None = None,
              plot: bool = False, overwrite: bool = False, stream: IO[str] | None = None
              ) -> Result:
    """Run what `out` does not hold yet, write the tables and the summary (and the figures);
    Ctrl-C stops it with what finished written (Result.interrupted)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    if overwrite and out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    journal = Journal(out, sweep, resume=True)
    resumed = len(journal.rows)
    pending = pending_runs(sweep, journal.rows)
    progress = Progress(len(sweep.runs()), resumed, stream)
    if stream is not None and resumed:
        stream.write(f"nhsmc sweep: resuming {out}: {resumed} of {len(sweep.runs())} runs "
                     "already done\n")

    def on_rows(rows: list[dict[str, Any]]) -> None:
        journal.add(rows)
        progress.add(len(rows))

    interrupted, execution = False, None
    try:
        if pending:
            execution = execute(sweep, pending, on_rows, workers, scheduler)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        progress.close()
        journal.close()
        rows = list(journal.rows.values())
        summary = summarize(sweep, rows)
        files = write_tables(out, sweep, rows) + [write_summary(out, summary)]
    if plot and not interrupted:
        from .plots import heatmaps, histograms

        files += heatmaps(out, sweep, rows) + histograms(out, sweep, rows)
    return Result(sorted(rows, key=lambda r: r["run"]), summary, files, resumed, interrupted,
                  execution)
