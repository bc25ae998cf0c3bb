"""Starting and stopping node processes: each in its own process group, logs to files, clean
stop by SIGINT with a timeout, then SIGTERM and SIGKILL to the whole group."""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence


def ros_environment(base: Mapping[str, str] | None = None, log_dir: str | Path | None = None,
                    domain_id: int | None = None) -> dict[str, str]:
    """Environment for ROS processes: loopback-only discovery unless set, a log directory,
    HOME, and an optional domain id."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("HOME", "/tmp")
    if log_dir is not None:
        env["ROS_LOG_DIR"] = str(log_dir)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@dataclass
class NodeProcess:
    name: str
    popen: subprocess.Popen
    log_path: Path
    stopped: bool = False

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system, all threads) the process has used so far, from
        /proc (None where it cannot be read: ended, not Linux)."""
        try:
            fields = Path(f"/proc/{self.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            return None

    def wait_for_log(self, needle: str, timeout: float) -> bool:
        """True once `needle` appears in the log; False on timeout or if the process ended."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if needle in self.log():
                return True
            if self.popen.poll() is not None:
                return needle in self.log()
            time.sleep(0.02)
        return False

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()


class ProcessGroup:
    """A set of node processes stopped together (also on exceptions, as a context manager)."""

    def __init__(self, log_dir: str | Path, env: Mapping[str, str]) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(env)
        self.procs: dict[str, NodeProcess] = {}
        self._readiness: ReadinessChecker | None = None

    def wait_ready(self, states: Mapping[str, str] | None = None,
                   subscribed: Mapping[str, Sequence[str]] | None = None,
                   modes: Mapping[str, str] | None = None, exists: Sequence[str] = (),
                   timeout: float = 30.0,
                   reached: Mapping[str, Mapping[str, float]] | None = None) -> Readiness:
        """ReadinessChecker.wait with the group's own checker, stopped if one of the group's
        nodes ends by itself meanwhile."""
        if self._readiness is None:
            self._readiness = ReadinessChecker(self.env)
        ended = {p.name for p in self.crashed()}  # ended earlier: not this wait's concern
        return self._readiness.wait(states, subscribed, modes, exists, timeout, abort=lambda: any(
            p.name not in ended for p in self.crashed()), reached=reached)

    def start_module(self, name: str, module: str, args: Sequence[str] = (),
                     cwd: str | Path | None = None) -> NodeProcess:
        return self.start(name, [sys.executable, "-m", module, *args], cwd)

    def start(self, name: str, argv: Sequence[str], cwd: str | Path | None = None
              ) -> NodeProcess:
        log_path = self.log_dir / f"{name}.log"
        fh = open(log_path, "ab")
        popen = subprocess.Popen(list(argv), stdout=fh, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=self.env, cwd=cwd,
                                 start_new_session=True, preexec_fn=_end_with_parent)
        fh.close()
        proc = NodeProcess(name, popen, log_path)
        self.procs[name] = proc
        return proc

    def crashed(self) -> list[NodeProcess]:
        """Processes that ended on their own (not stopped by us)."""
        return [p for p in self.procs.values() if not p.stopped and p.returncode is not None]

    def stop(self, names: Sequence[str] | None = None, timeout: float = 5.0,
             sig: int = signal.SIGINT) -> dict[str, int]:
        """Signal the process groups, wait up to `timeout`, then SIGTERM, then SIGKILL."""
        chosen = [self.procs[n] for n in (names or list(self.procs))]
        for p in chosen:
            p.stopped = True
            _signal_group(p.popen, sig)
        deadline = time.monotonic() + timeout
        for p in chosen:
            _wait(p.popen, deadline)
        for escalate in (signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in chosen if p.popen.poll() is None]
            if not alive:
                break
            for p in alive:
                _signal_group(p.popen, escalate)
            deadline = time.monotonic() + 2.0
            for p in alive:
                _wait(p.popen, deadline)
        for p in chosen:  # children of the group that outlived their leader
            _signal_group(p.popen, signal.SIGKILL)
        return {p.name: p.popen.returncode for p in chosen}

    def kill(self, name: str) -> None:
        """SIGKILL one node (fault injection); it stays in the group for later restart."""
        p = self.procs[name]
        p.stopped = True
        _signal_group(p.popen, signal.SIGKILL)
        p.popen.wait(timeout=5.0)

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc: object) -> None:
        if self._readiness is not None:
            self._readiness.close()
        alive = [n for n, p in self.procs.items() if p.popen.poll() is None]
        if alive:
            self.stop(alive, timeout=3.0)


PR_SET_PDEATHSIG, PR_SET_TIMERSLACK = 1, 29  # <linux/prctl.h>


def prctl(option: int, value: int) -> bool:
    """Linux prctl(2) on the calling thread; False where it is not available or fails."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _end_with_parent() -> None:
    """In the child before exec: SIGTERM (a clean stop) when the starting process dies, however
    it dies (SIGKILL included), so no node outlives the demo or the test session; and SIGINT
    as a terminal gives it, whatever the starting process had: a background job of a
    non-interactive shell ignores SIGINT, the ignoring is inherited, and a program that leaves
    SIGINT to Python (the README's rclpy snippet) then never sees its Ctrl-C."""
    prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(popen.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _wait(popen: subprocess.Popen, deadline: float) -> None:
    try:
        popen.wait(timeout=max(0.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        pass


@dataclass
class Readiness:
    ready: bool
    states: dict[str, str]
    missing: list[str]

    def describe(self) -> str:
        return "; ".join(self.missing) or "ready"


class ReadinessChecker:
    """A readiness process (`python -m nhsmc_ros.readiness --serve`) on the ROS domain of
    `env`: one participant answers every wait of a process group, its graph already warm."""

    answer_slack_s = 30.0
    """s past a request's timeout after which the process is taken as hung."""

    def __init__(self, env: Mapping[str, str]) -> None:
        self.env = dict(env)
        self._proc: subprocess.Popen | None = None

    def _start(self) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-m", "nhsmc_ros.readiness", "--serve"],
                                env=self.env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True, start_new_session=True,
                                preexec_fn=_end_with_parent)
        self._proc = proc
        return proc

    def wait(self, states: Mapping[str, str] | None = None,
             subscribed: Mapping[str, Sequence[str]] | None = None,
             modes: Mapping[str, str] | None = None, exists: Sequence[str] = (),
             timeout: float = 30.0, abort: Callable[[], bool] | None = None,
             reached: Mapping[str, Mapping[str, float]] | None = None) -> Readiness:
        """Until each node of `states` is in its lifecycle state, each node of `subscribed`
        has subscribed its topics, each node of `modes` says that mode on /diagnostics (after
        this call began), each number of `reached` (node -> key -> least value) is said at
        least so on /diagnostics and the nodes `exists` are in the graph; `abort()` True (a node
        ended) stops the wait. A readiness process that does not answer by its own deadline
        (its DDS participant hung: it happened once on a loaded machine) is replaced, once,
        and asked again."""
        from .readiness import request

        req = request(dict(states or {}), {k: list(v) for k, v in (subscribed or {}).items()},
                      dict(modes or {}), list(exists), timeout,
                      {n: dict(kv) for n, kv in (reached or {}).items()})
        result = self._ask(req, timeout, abort)
        if result is None:
            self.close(busy=True)
            result = self._ask(req, timeout, abort)
        if result is None:
            self.close(busy=True)
            return Readiness(False, {}, ["the readiness check did not answer (twice)"])
        return result

    def _ask(self, req: dict[str, Any], timeout: float, abort: Callable[[], bool] | None
             ) -> Readiness | None:
        """One request to the readiness process; None if it did not answer in time."""
        import selectors

        proc = self._proc if self._proc is not None and self._proc.poll() is None \
            else self._start()
        assert proc.stdin is not None and proc.stdout is not None
        try:
            proc.stdin.write(json.dumps(req) + "\n")
            proc.stdin.flush()
        except OSError as exc:
            self.close()
            return Readiness(False, {}, [f"the readiness check failed: {exc}"])
        deadline = time.monotonic() + timeout + self.answer_slack_s
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            while True:
                if abort is not None and abort():
                    self.close(busy=True)  # a new one for the next wait
                    return Readiness(False, {}, ["the readiness check was stopped"])
                if time.monotonic() > deadline:
                    return None
                if not sel.select(0.05):
                    continue
                line = proc.stdout.readline()
                if not line:
                    self.close()
                    return Readiness(False, {}, ["the readiness check ended"])
                result = json.loads(line)
                if "ready" in result:
                    return Readiness(bool(result["ready"]), result["states"],
                                     result["missing"])

    def close(self, busy: bool = False) -> None:
        """End the readiness process: at the end of its input when idle, by SIGTERM (it then
        leaves DDS cleanly) when `busy` with a wait."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            if busy:
                proc.terminate()
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
        finally:
            if proc.stdout is not None:
                proc.stdout.close()


def wait_until_ready(env: Mapping[str, str], states: Mapping[str, str] | None = None,
                     subscribed: Mapping[str, Sequence[str]] | None = None,
                     timeout: float = 30.0, abort: Callable[[], bool] | None = None,
                     modes: Mapping[str, str] | None = None,
                     exists: Sequence[str] = ()) -> Readiness:
    """ReadinessChecker.wait in a readiness process of its own (see ProcessGroup.wait_ready
    for the group's)."""
    checker = ReadinessChecker(env)
    try:
        return checker.wait(states, subscribed, modes, exists, timeout, abort)
    finally:
        checker.close()
