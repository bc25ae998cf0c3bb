"""The rows of a sweep in its output folder: a journal written as batches finish
(runs.jsonl: a header line with the sweep's fingerprint, then one JSON object per run), the
table runs.csv (and runs.parquet with pyarrow) in run order, and the summary."""

from __future__ import annotations

import csv
import json
import os
import stat
from pathlib import Path
from typing import IO, Any, Iterable, Mapping, Sequence

import numpy as np

from ..core.errors import ConfigError
from ..outputs import atomic_output, dumps
from .spec import Metric, Sweep

JOURNAL, CSV, PARQUET, SUMMARY = "runs.jsonl", "runs.csv", "runs.parquet", "summary.json"
PLOTS = ("heatmap_*.png", "hist_*.png")
"""The figures `plots` writes: with the files above, everything a sweep puts in its folder."""
HEADER_BYTES = 1 << 16
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95, 0.99)


def own_files(folder: Path) -> list[Path]:
    """The files of `folder` that have the names a sweep writes."""
    fixed = [folder / n for n in (JOURNAL, CSV, PARQUET, SUMMARY)]
    return [p for p in fixed if os.path.lexists(p)] + sorted(
        p for pattern in PLOTS for p in folder.glob(pattern))


def journal_header(folder: Path) -> dict[str, Any] | None:
    """The header of the sweep journal in `folder`, None if there is none; ConfigError for a
    journal that is not a regular file (a link, a FIFO, a device)."""
    path = folder / JOURNAL
    try:
        mode = path.lstat().st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        raise ConfigError(f"{path} is not a regular file (a link, a FIFO or a device): a sweep "
                          "journal is a file the sweep wrote; give another --out")
    try:
        with path.open("rb") as fh:
            first = fh.readline(HEADER_BYTES)
        found = json.loads(first)
    except (OSError, ValueError):
        return None
    return found if isinstance(found, dict) and isinstance(found.get("fingerprint"), str) \
        else None


class Journal:
    """runs.jsonl of one sweep: the rows already there, each checked against the sweep (a
    torn last line from an interrupted write, or a row that is not one of the sweep's runs,
    is dropped: `dropped` says why), and appends that reach the disk batch by batch."""

    def __init__(self, folder: Path, sweep: Sweep) -> None:
        self.path = folder / JOURNAL
        self.rows: dict[int, dict[str, Any]] = {}
        self.dropped: list[str] = []
        header = {"sweep": sweep.name, "fingerprint": sweep.fingerprint(),
                  "runs": len(sweep.runs())}
        found = journal_header(folder)
        if os.path.lexists(self.path):
            if found is None or found.get("fingerprint") != header["fingerprint"]:
                raise ConfigError(f"{folder} holds the results of another sweep (or of this "
                                  "file before it changed): give another --out or --overwrite")
            self._read(sweep)
        else:
            self.path.write_text(json.dumps(header) + "\n")
        self._fh: IO[str] = self.path.open("a")

    def _read(self, sweep: Sweep) -> None:
        lines = self.path.read_text().split("\n")
        runs = sweep.runs()
        good = [lines[0]]
        for n, line in enumerate(lines[1:], 2):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except ValueError:
                self.dropped.append(f"line {n} is not JSON (an interrupted write?)")
                continue
            why = _foreign(row, runs, self.rows)
            if why:
                self.dropped.append(f"line {n} dropped: {why}")
                continue
            self.rows[row["run"]] = row
            good.append(line)
        with atomic_output(self.path) as tmp:
            Path(tmp).write_text("\n".join(good) + "\n")

    def add(self, rows: Iterable[Mapping[str, Any]]) -> None:
        rows = list(rows)
        self._fh.write("".join(json.dumps(r, allow_nan=False, default=_json) + "\n"
                               for r in rows))
        self._fh.flush()
        for r in rows:
            self.rows[int(r["run"])] = dict(r)

    def close(self) -> None:
        self._fh.close()


def _foreign(row: Any, runs: Sequence[Any], rows: Mapping[int, Any]) -> str:
    """Why a journal row is not a row of this sweep ('' if it is)."""
    if not isinstance(row, dict):
        return "not an object"
    index = row.get("run")
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(runs):
        return f"run {index!r} is not a run of this sweep (0 to {len(runs) - 1})"
    if index in rows:
        return f"run {index} is there twice"
    labels = runs[index].labels
    wrong = sorted(k for k, v in labels.items() if k not in row or row[k] != v)
    if wrong:
        return f"run {index}'s {wrong} differ from the sweep's"
    return ""


def _json(value: Any) -> Any:
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    raise TypeError(f"not JSON: {value!r}")


def columns(sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """run, the axes, every metric column that any row has (sorted), error."""
    head = ["run", *sweep.axes]
    seen = sorted({k for r in rows for k in r} - set(head) - {"error"})
    return head + seen + ["error"]


def write_tables(folder: Path, sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """runs.csv (and runs.parquet when pyarrow is installed) in run order."""
    rows = sorted(rows, key=lambda r: r["run"])
    cols = columns(sweep, rows)
    with atomic_output(folder / CSV) as tmp:
        with open(tmp, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(cols)
            writer.writerows([[_cell(r.get(c)) for c in cols] for r in rows])
    written = [folder / CSV]
    try:
        import pyarrow as pa  # optional
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.table({c: [_parquet(r.get(c)) for r in rows] for c in cols})
    with atomic_output(folder / PARQUET) as tmp:
        pq.write_table(table, tmp)
    return written + [folder / PARQUET]


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return value


def _parquet(value: Any) -> Any:
    return json.dumps(list(value)) if isinstance(value, (list, tuple)) else value


def summarize(sweep: Sweep, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per metric: worst case (its run and axes), quantiles, the share within tolerance;
    overall and per case of the case axis."""
    rows = sorted(rows, key=lambda r: r["run"])
    out: dict[str, Any] = {
        "sweep": sweep.name, "runs": len(sweep.runs()), "finished": len(rows),
        "failed": sum(1 for r in rows if r.get("error")),
        "metrics": {m.name: _stats(m, rows, sweep) for m in sweep.metrics},
    }
    if sweep.case_axis:
        out["by_" + sweep.case_axis] = {
            case: {m.name: _stats(m, [r for r in rows if r.get(sweep.case_axis) == case], sweep)
                   for m in sweep.metrics} for case, _ in sweep.cases}
    return out


def _stats(metric: Metric, rows: Sequence[Mapping[str, Any]], sweep: Sweep) -> dict[str, Any]:
    values = np.array([metric.value(r) for r in rows], float)
    ok = ~np.isnan(values)
    stats: dict[str, Any] = {"runs": len(rows), "not_computed": int((~ok).sum()),
                             "tolerance": metric.tolerance}
    if metric.tolerance is not None:
        stats["within_tolerance"] = int(sum(metric.within(v) for v in values))
        stats["within_tolerance_share"] = stats["within_tolerance"] / len(rows) if rows \
            else None
    if ok.any():
        good = values[ok]
        worst = int(np.flatnonzero(ok)[np.argmax(good)])
        stats.update(min=float(good.min()), max=float(good.max()), mean=float(good.mean()),
                     quantiles={f"p{round(q * 100)}": float(np.quantile(good, q))
                                for q in QUANTILES},
                     worst={"run": rows[worst]["run"], "value": float(values[worst]),
                            **{a: rows[worst].get(a) for a in sweep.axes}})
    return stats


def summary_text(summary: Mapping[str, Any], sweep: Sweep) -> str:
    """The summary in a few lines for the terminal."""
    lines = [f"{summary['sweep']}: {summary['finished']} of {summary['runs']} runs"
             + (f", {summary['failed']} failed" if summary["failed"] else "")]
    groups = [("", summary["metrics"])]
    if sweep.case_axis:
        groups += [(f"{sweep.case_axis} {case}: ", stats)
                   for case, stats in summary["by_" + sweep.case_axis].items()]
    for label, metrics in groups:
        for name, s in metrics.items():
            text = f"  {label}{name}:"
            if "max" in s:
                q = s["quantiles"]
                text += f" median {q['p50']:.4g}, p95 {q['p95']:.4g}, worst {s['max']:.4g}" \
                        f" (run {s['worst']['run']})"
            if s.get("within_tolerance_share") is not None:
                text += f"; {s['within_tolerance_share']:.1%} within {s['tolerance']:g}"
            if s["not_computed"]:
                text += f"; {s['not_computed']} not computed"
            lines.append(text)
    return "\n".join(lines)


def write_summary(folder: Path, summary: Mapping[str, Any]) -> Path:
    with atomic_output(folder / SUMMARY) as tmp:
        Path(tmp).write_text(dumps(summary) + "\n")
    return folder / SUMMARY
