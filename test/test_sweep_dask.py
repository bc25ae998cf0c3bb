"""`nhsmc sweep` on real Dask clusters on 127.0.0.1: an existing `dask scheduler` with two
`dask worker` processes (--scheduler), the default local cluster, a worker killed mid-sweep,
and Ctrl-C followed by a resuming rerun. Every way gives the same rows as the sweep run in one
process."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import default_sigint

pytest.importorskip("dask.distributed")

BIN = Path(sys.executable).parent
SMALL = {"name": "small", "params": {"simulation.duration": 2.0, "metrics.settle_s": 1.0},
         "laws": ["sign", "super_twisting"],
         "grid": {"plant.system.mass": {"start": 0.3, "stop": 0.9, "num": 4},
                  "plant.disturbance.scale": [0.0, 3.0, 6.0]},
         "metrics": [{"name": "max_abs_e_after_settle", "tolerance": 0.01}]}
SLOW = {"name": "scalar runs in many tasks",
        "params": {"simulation.duration": 1.0, "plant.method": "constrained"},
        "grid": {"plant.system.mass": {"start": 0.3, "stop": 0.9, "num": 24}},
        "task_seconds": 0.1}
"""Runs without a batched form (the constrained plant), three to a task: many tasks."""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT"] = "10s"
    return env


def _sweep_file(tmp_path: Path, data: dict, name: str) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _nhsmc(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "nhsmc"), *args], capture_output=True, text=True,
                          timeout=timeout, env=_env())


def _reference(tmp_path: Path, sweep: Path) -> bytes:
    done = _nhsmc("sweep", str(sweep), "--workers", "0", "--out", str(tmp_path / "ref"),
                  "--quiet")
    assert done.returncode == 0, done.stderr
    return (tmp_path / "ref" / "runs.csv").read_bytes()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_until_rows(cmd: list[str], out: Path, rows: int = 3) -> subprocess.Popen:
    """`nhsmc sweep` started in its own process group, returned once its journal holds
    `rows` rows (a task or more has finished, others run)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=_env(), preexec_fn=default_sigint)
    journal = out / "runs.jsonl"
    deadline = time.monotonic() + 120.0
    try:
        while not (journal.exists() and journal.read_text().count("\n") > rows):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no row arrived"
            time.sleep(0.05)
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    return proc


def _running_in_group(pgid: int) -> list[int]:
    """Processes of the group that are not zombies (an exited child not yet reaped)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                out.append(int(entry))
    return out


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 10.0
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)


@pytest.fixture
def cluster(tmp_path):
    """A `dask scheduler` and two `dask worker` processes, each in its own process group, all
    listening on 127.0.0.1 only; yields (address, [worker processes])."""
    from dask.distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "dask_logs"
    logs.mkdir()
    procs: list[subprocess.Popen] = []

    def start(name: str, *args: str) -> subprocess.Popen:
        log = open(logs / f"{name}.log", "w")
        p = subprocess.Popen([str(BIN / "dask"), *args], stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True, env=_env())
        procs.append(p)
        return p

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(port),
              "--no-dashboard")
        workers = [start(f"worker{i}", "worker", address, "--host", "127.0.0.1",
                         "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                         "--name", f"w{i}") for i in range(2)]
        deadline = time.monotonic() + 60.0
        while True:
            try:
                with Client(address, timeout=5) as client:
                    if len(client.scheduler_info(n_workers=-1)["workers"]) == 2:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError("the Dask cluster did not come up: " + " | ".join(
                    (logs / f).read_text()[-500:] for f in os.listdir(logs)))
            time.sleep(0.5)
        yield address, workers
    finally:
        _stop(procs)


def test_an_existing_scheduler_gives_the_rows_of_a_local_cluster(tmp_path, cluster):
    address, _ = cluster
    sweep = _sweep_file(tmp_path, SMALL, "small.yaml")
    remote = _nhsmc("sweep", str(sweep), "--scheduler", address, "--out",
                    str(tmp_path / "remote"), "--quiet")
    assert remote.returncode == 0, remote.stderr
    assert f"on the cluster of {address}" in remote.stdout
    local = _nhsmc("sweep", str(sweep), "--out", str(tmp_path / "local"), "--workers", "2",
                   "--quiet")
    assert local.returncode == 0, local.stderr
    assert "on a local cluster of 2 worker processes" in local.stdout
    rows = (tmp_path / "remote" / "runs.csv").read_bytes()
    assert rows == (tmp_path / "local" / "runs.csv").read_bytes()
    assert rows == _reference(tmp_path, sweep)
    assert rows.count(b"\n") == 1 + 24


def test_a_killed_worker_s_tasks_run_again(tmp_path, cluster):
    """One of the two workers is killed (SIGKILL, with its nanny) once rows arrive: the
    scheduler gives its tasks to the other and the sweep ends complete, with the same rows."""
    address, workers = cluster
    sweep = _sweep_file(tmp_path, SLOW, "slow.yaml")
    out = tmp_path / "out"
    proc = _start_until_rows([str(BIN / "nhsmc"), "sweep", str(sweep), "--scheduler",
                              address, "--out", str(out), "--quiet"], out)
    try:
        for worker in workers:  # stopped, no task ends between the count and the kill
            os.killpg(worker.pid, signal.SIGSTOP)
        rows_at_kill = (out / "runs.jsonl").read_text().count("\n") - 1
        os.killpg(workers[0].pid, signal.SIGKILL)
        os.killpg(workers[1].pid, signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stderr
    assert rows_at_kill < 24, "the sweep ended before the kill: nothing was retried"
    assert (out / "runs.csv").read_bytes() == _reference(tmp_path, sweep)


def test_ctrl_c_keeps_the_finished_rows_and_a_rerun_resumes(tmp_path):
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it, while a local
    cluster runs: exit 130, the finished runs in runs.csv, no process left; the same command
    then runs the rest and the table equals an uninterrupted sweep's."""
    sweep = _sweep_file(tmp_path, SLOW, "slow.yaml")
    out = tmp_path / "out"
    cmd = [str(BIN / "nhsmc"), "sweep", str(sweep), "--out", str(out), "--workers", "2"]
    proc = _start_until_rows(cmd, out)
    try:
        os.killpg(proc.pid, signal.SIGSTOP)  # the sweep cannot end before the Ctrl-C
        assert (out / "runs.jsonl").read_text().count("\n") - 1 < 24, "it ended first"
        os.killpg(proc.pid, signal.SIGINT)
        os.killpg(proc.pid, signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=60)
        deadline = time.monotonic() + 15.0
        while _running_in_group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _running_in_group(proc.pid)  # the cluster's processes ended with it
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "the same command resumes" in stderr
    kept = (out / "runs.csv").read_text().splitlines()
    assert 1 + 3 <= len(kept) < 1 + 24
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished"] == len(kept) - 1 and summary["runs"] == 24
    again = subprocess.run(cmd + ["--quiet"], capture_output=True, text=True, timeout=240,
                           env=_env())
    assert again.returncode == 0, again.stderr
    assert f"{len(kept) - 1} were done in {out}" in again.stdout
    assert (out / "runs.csv").read_bytes() == _reference(tmp_path, sweep)


def test_an_unreachable_scheduler_is_one_line_and_exit_1(tmp_path):
    sweep = _sweep_file(tmp_path, SMALL, "small.yaml")
    done = _nhsmc("sweep", str(sweep), "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
                  "--out", str(tmp_path / "out"), "--quiet", timeout=60)
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1 and "cannot reach the Dask scheduler" in done.stderr
    bad = _nhsmc("sweep", str(sweep), "--scheduler", "127.0.0.1:8786", "--quiet")
    assert bad.returncode == 2 and "tcp://HOST:PORT" in bad.stderr
    both = _nhsmc("sweep", str(sweep), "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2")
    assert both.returncode == 2 and "--workers starts a local cluster" in both.stderr
