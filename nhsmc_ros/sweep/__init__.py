"""Parameter sweeps and Monte Carlo studies of the closed loop (`nhsmc sweep`): the sweep file
(spec), its tasks on Dask (runner), its rows and summary (table) and figures (plots).

Imports go one way: core <- sweep; nothing in core or the nodes imports it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ..core.errors import ConfigError
from ..outputs import same_file
from .runner import Execution, Progress, SweepError, execute, pending_runs
from .spec import Sweep, load_sweep
from .table import (CSV, JOURNAL, PARQUET, SUMMARY, Journal, journal_header, own_files,
                    summarize, write_summary, write_tables)

__all__ = ["Result", "Sweep", "SweepError", "load_sweep", "run_sweep"]


@dataclass
class Result:
    """What a sweep left in its folder."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: list[Path] = field(default_factory=list)
    resumed: int = 0
    """Runs found done in the folder (a rerun resumes)."""
    interrupted: KeyboardInterrupt | None = None
    """What stopped the sweep early (Ctrl-C, or the command line's SIGTERM)."""
    execution: Execution | None = None
    warnings: list[str] = field(default_factory=list)
    """Rows of the journal that were not the sweep's, dropped."""

    @property
    def complete(self) -> bool:
        return self.summary["finished"] == self.summary["runs"]


def run_sweep(sweep: Sweep, out: Path, workers: int, scheduler: str | None = None,
              plot: bool = False, overwrite: bool = False, stream: IO[str] | None = None
              ) -> Result:
    """Run what `out` does not hold yet, write the tables and the summary (and the figures);
    Ctrl-C stops it with what finished written (Result.interrupted)."""
    prepare_folder(sweep, out, overwrite)
    journal = Journal(out, sweep)
    resumed = len(journal.rows)
    pending = pending_runs(sweep, journal.rows)
    progress = Progress(len(sweep.runs()), resumed, stream)
    if stream is not None and resumed:
        stream.write(f"nhsmc sweep: resuming {out}: {resumed} of {len(sweep.runs())} runs "
                     "already done\n")

    def on_rows(rows: list[dict[str, Any]]) -> None:
        journal.add(rows)
        progress.add(len(rows))

    interrupted: KeyboardInterrupt | None = None
    execution = None
    try:
        if pending:
            execution = execute(sweep, pending, on_rows, workers, scheduler)
    except KeyboardInterrupt as exc:
        interrupted = exc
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
                  execution, [f"{journal.path}: {d}" for d in journal.dropped])


def prepare_folder(sweep: Sweep, out: Path, overwrite: bool) -> None:
    """Make `out` ready: a new or empty folder, or a sweep's (it holds a sweep journal). Only
    the files a sweep writes are ever replaced, and `overwrite` removes only those, only in a
    sweep's folder; anything else in the folder is never touched. ConfigError otherwise."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    ours = own_files(out) if out.is_dir() else []
    for path in [out / n for n in (JOURNAL, CSV, PARQUET, SUMMARY)] + ours:
        for what, given in (("the sweep file", sweep.path), *(("the base file", b)
                                                             for b in sweep.inputs)):
            if same_file(path, given):
                raise ConfigError(f"--out {out}: the sweep writes {path.name}, which is "
                                  f"{what} {given}: give another --out")
    if ours and journal_header(out) is None:
        raise ConfigError(f"--out {out} is not a sweep's folder (no sweep journal {JOURNAL}) "
                          f"but holds {', '.join(p.name for p in ours)}: refusing to replace "
                          "them; give another --out")
    if overwrite:
        for path in ours:
            path.unlink()
    out.mkdir(parents=True, exist_ok=True)
