"""Running a sweep: its runs cut into tasks (batches of `core.batch`), sent to Dask workers (a
local cluster of processes, one per core, or an existing scheduler), their rows written to the
journal as each task finishes. The rows of a run do not depend on the task that ran it, so a
sweep gives the same rows whatever the number of workers."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import time
from dataclasses import dataclass
from typing import IO, Any, Callable, Iterable, Mapping, Sequence

from ..core.batch import batch_key, run_scenarios
from ..core.config import scenario_from_params
from ..core.param_table import resolve
from ..core.errors import ConfigError
from ..core.navigation import NavigationReference
from .spec import Run, Sweep, flat_row

STEP_S = 80e-6
"""Cost model of a batched task (measured, benchmarks/bench_sweep.py: 5.5 ms per 10 s run at
256 runs, 3.3 ms at 1,000): seconds per control period of the batch, plus RUN_STEP_S per run
and period."""
RUN_STEP_S = 0.25e-6
SCALAR_STEP_S = 30e-6
"""Seconds per control period of a run without a batched form (the MuJoCo plant)."""
MIN_BATCH, MAX_BATCH = 256, 4000
"""Runs of a batched task: at 256 the per-period cost is within about 2x of its least; at
4000 a batch holds about 100 MB of state and accumulators."""
RETRIES = 2
"""Times a task is run again after it raised (a worker that dies is Dask's to replace)."""
CONNECT_TIMEOUT_S = 10.0


class SweepError(Exception):
    """A sweep that could not go on: the scheduler cannot be reached, a task kept failing."""


def run_batch(base: Mapping[str, Any], runs: Sequence[tuple[int, Mapping[str, Any],
                                                        Mapping[str, Any]]]
              ) -> list[dict[str, Any]]:
    """One task, on a worker: the rows of runs (index, labels, parameters on top of base).
    A run whose parameters are refused or whose loop failed is a row with its error."""
    rows: dict[int, dict[str, Any]] = {}
    scenarios, order = [], []
    references: dict[str, Any] = {}
    for index, labels, params in runs:
        row = {"run": index, **labels}
        try:
            sc = scenario_from_params({**base, **params})
        except ConfigError as exc:
            row["error"] = f"invalid parameters: {exc}"
        else:
            if not isinstance(sc.reference, NavigationReference):  # that one has a state
                # one object per distinct reference: runs share a batch only if they share it
                key = json.dumps(sorted((k, v) for k, v in {**base, **params}.items()
                                        if k.startswith(("reference.", "system."))), default=str)
                sc = dataclasses.replace(sc, reference=references.setdefault(key, sc.reference))
            scenarios.append(sc)
            order.append(index)
        rows[index] = row
    for index, outcome in zip(order, run_scenarios(scenarios)):
        rows[index].update(flat_row(outcome.metrics))
        if outcome.error:
            rows[index]["error"] = outcome.error
    return [rows[i] for i, _, _ in runs]


def _steps(params: Mapping[str, Any], kind: str) -> int:
    values = resolve({k: v for k, v in params.items()
                      if k in ("simulation.duration", "simulation.rate")}, kind)
    return int(round(values["simulation.duration"] * values["simulation.rate"])) + 1


def plan(sweep: Sweep, pending: Sequence[Run], workers: int) -> list[list[Run]]:
    """Tasks of about `task_seconds` each (a batched task at least MIN_BATCH runs, and no
    more than an equal share per worker), in run order."""
    if not pending:
        return []
    probe = scenario_from_params(pending[0].params)
    batched = batch_key(probe) is not None
    steps = max(_steps(r.params, sweep.kind) for r in pending[:: max(1, len(pending) // 64)])
    target = sweep.task_seconds / steps
    if batched:
        size = min(max(int((target - STEP_S) / RUN_STEP_S), MIN_BATCH), MAX_BATCH)
    else:
        size = max(int(target / SCALAR_STEP_S), 1)
    size = max(1, min(size, math.ceil(len(pending) / max(workers, 1))))
    return [list(pending[i:i + size]) for i in range(0, len(pending), size)]


def _payload(sweep: Sweep, task: Sequence[Run]) -> list[tuple[int, dict, dict]]:
    base = sweep.base
    return [(r.index, r.labels, {k: v for k, v in r.params.items()
                                 if k not in base or base[k] != v}) for r in task]


class Progress:
    """A progress line on `stream`: runs done, runs per second, time left. On a terminal it
    is redrawn in place; otherwise a line every 10 % of the runs (or 30 s)."""

    def __init__(self, total: int, done: int, stream: IO[str] | None) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.stream = stream
        self.tty = bool(stream is not None and stream.isatty())
        self.t0 = self._last = time.monotonic()
        self._last_share = -1

    def add(self, runs: int) -> None:
        self.done += runs
        if self.stream is None:
            return
        now = time.monotonic()
        share = int(10 * self.done / self.total)
        if not self.tty and share == self._last_share and now - self._last < 30.0 \
                and self.done < self.total:
            return
        self._last, self._last_share = now, share
        rate = (self.done - self.start_done) / max(now - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        filled = int(width * self.done / self.total)
        text = (f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} runs, "
                f"{rate:.1f} runs/s" + (f", {left:.0f} s left" if math.isfinite(left) and
                                        self.done < self.total else ""))
        self.stream.write(("\r" + text) if self.tty else text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class Execution:
    tasks: int
    workers: int
    where: str


def execute(sweep: Sweep, pending: Sequence[Run], on_rows: Callable[[list], None],
            workers: int, scheduler: str | None) -> Execution:
    """Run the pending runs in tasks (`plan`): in this process (workers 0), on a local
    cluster of `workers` processes, or on the cluster of `scheduler`; `on_rows` gets each
    task's rows as it finishes. KeyboardInterrupt stops it (the finished rows were given)."""
    if scheduler is None and workers == 0:
        tasks = plan(sweep, pending, 1)
        for task in tasks:
            on_rows(run_batch(sweep.base, _payload(sweep, task)))
        return Execution(len(tasks), 0, "in this process")
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ConfigError("nhsmc sweep on Dask needs dask.distributed (pip install "
                          "'dask[distributed]'); --workers 0 runs it in this process") from None
    cluster = None
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise SweepError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
            where = f"on the cluster of {scheduler}"
        else:
            cluster = _local_cluster(workers)
            client = Client(cluster)
            where = f"on a local cluster of {workers} worker processes"
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        if n_workers == 0:
            raise SweepError(f"the Dask scheduler {scheduler} has no worker")
        tasks = plan(sweep, pending, n_workers)
        tag = f"nhsmc-sweep-{sweep.fingerprint()}-{os.getpid()}-{time.time_ns()}"
        futures = [client.submit(run_batch, sweep.base, _payload(sweep, task),
                                 retries=RETRIES, pure=False, key=f"{tag}-{i}")
                   for i, task in enumerate(tasks)]
        try:
            for future in as_completed(futures):
                try:
                    on_rows(future.result())
                except Exception as exc:  # noqa: BLE001 - the task's own error, reported
                    raise SweepError(f"a task failed {RETRIES + 1} times: "
                                     f"{type(exc).__name__}: {exc}") from None
        finally:
            client.cancel(futures)
            client.close(timeout=CONNECT_TIMEOUT_S)
        return Execution(len(tasks), n_workers, where)
    finally:
        if cluster is not None:
            cluster.close(timeout=CONNECT_TIMEOUT_S)


def _local_cluster(workers: int) -> Any:
    """A LocalCluster of worker processes on 127.0.0.1 without a dashboard; its processes
    ignore Ctrl-C (this process stops them)."""
    import logging

    from dask.distributed import LocalCluster

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=None,
                            silence_logs=logging.ERROR)
    finally:
        signal.signal(signal.SIGINT, previous)


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def pending_runs(sweep: Sweep, done: Iterable[int]) -> list[Run]:
    finished = set(done)
    return [r for r in sweep.runs() if r.index not in finished]
