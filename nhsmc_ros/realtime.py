"""Real-time scheduling of a loop process, as ros2_control's controller_manager does it for its
control thread: a SCHED_FIFO priority (`thread_priority`), memory locking (`lock_memory`) and a
CPU affinity (`cpu_affinity`), applied to every thread of the process (the DDS participant's
included) before the node creates its publishers and subscriptions; threads started later
inherit them. And, as cyclictest does, a PM QoS request that idle CPUs wake within
`cpu_dma_latency` us (/dev/cpu_dma_latency, held while the process runs). What may not be set
is said in one warning each, naming the fix; the process goes on at normal priority.

A runaway thread at real-time priority could starve the machine: Linux's RT throttling
(`kernel.sched_rt_runtime_us`, 950000 of 1000000 us by default) keeps 5 % of each CPU for
normal tasks, and `RT_CPU_LIMIT_S` (RLIMIT_RTTIME) lets the kernel end a thread that runs that
long at real-time priority without ever sleeping (the loop sleeps every period).
"""

from __future__ import annotations

import ctypes
import errno
import os
import resource
import struct
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

RT_CPU_LIMIT_S = 3.0
"""RLIMIT_RTTIME: s of CPU a real-time thread may use without sleeping before SIGXCPU ends the
process (its start-up, configure included, stays far below)."""
MCL_CURRENT, MCL_FUTURE = 1, 2
THROTTLING = Path("/proc/sys/kernel/sched_rt_runtime_us")
DMA_LATENCY = Path("/dev/cpu_dma_latency")
_HELD: list[int] = []
"""Open PM QoS requests: the kernel keeps one while its file stays open (until exit)."""
HOW_TO_ALLOW = ("allow it with `ulimit -r 99` in the starting shell (as root), or a realtime "
                "group in /etc/security/limits.conf (`@realtime - rtprio 99`, `@realtime - "
                "memlock unlimited`; log in again), or in Docker `--cap-add=sys_nice --ulimit "
                "rtprio=99`")


@dataclass(frozen=True)
class RealtimeSettings:
    """The `thread_priority`, `lock_memory` and `cpu_affinity` parameters."""

    thread_priority: int = 0
    lock_memory: bool = False
    cpu_affinity: tuple[int, ...] = ()
    cpu_dma_latency: int = -1

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> RealtimeSettings:
        return cls(int(values["thread_priority"]), bool(values["lock_memory"]),
                   tuple(int(c) for c in values["cpu_affinity"]),
                   int(values["cpu_dma_latency"]))


@dataclass
class RealtimeReport:
    """What was applied (`said`: for the log and /diagnostics) and what was not (`warnings`,
    one line each)."""

    priority: int = 0
    locked: bool = False
    cpus: tuple[int, ...] = ()
    dma_latency_us: int = -1
    threads: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def said(self) -> str:
        parts = [f"SCHED_FIFO {self.priority}" if self.priority else "normal priority"]
        if self.locked:
            parts.append("memory locked")
        if self.cpus:
            parts.append("CPUs " + ",".join(map(str, self.cpus)))
        if self.dma_latency_us >= 0:
            parts.append(f"idle wake-up <= {self.dma_latency_us} us")
        return ", ".join(parts)


def threads() -> list[int]:
    """The ids of the calling process's threads."""
    try:
        return sorted(int(t) for t in os.listdir("/proc/self/task"))
    except OSError:
        return [threading_id()]


def threading_id() -> int:
    return int(getattr(os, "gettid", os.getpid)())


def rt_throttling_us() -> int | None:
    """kernel.sched_rt_runtime_us (-1: throttling off), None where it cannot be read."""
    try:
        return int(THROTTLING.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def apply(settings: RealtimeSettings) -> RealtimeReport:
    """Apply `settings` to every thread of this process (Linux); each refusal becomes one
    warning and the process goes on."""
    report = RealtimeReport()
    if not sys.platform.startswith("linux"):
        if settings != RealtimeSettings():
            report.warnings.append("real-time settings are applied on Linux only: ignored")
        return report
    tids = threads()
    report.threads = len(tids)
    if settings.cpu_affinity:
        _affinity(settings.cpu_affinity, tids, report)
    if settings.lock_memory:
        _lock_memory(report)
    if settings.cpu_dma_latency >= 0:
        hold_dma_latency(settings.cpu_dma_latency, report)
    if settings.thread_priority:
        _priority(settings.thread_priority, tids, report)
    return report


def _priority(priority: int, tids: list[int], report: RealtimeReport) -> None:
    try:
        os.sched_setscheduler(tids[0], os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        limit = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
        why = os.strerror(exc.errno or errno.EPERM)
        report.warnings.append(
            f"thread_priority {priority} (SCHED_FIFO) not applied: {why} (RLIMIT_RTPRIO "
            f"{'unlimited' if limit == resource.RLIM_INFINITY else limit}): the loop runs at "
            f"normal priority and keeps time only on a quiet computer; {HOW_TO_ALLOW}; "
            "thread_priority:=0 says this is wanted")
        return
    try:
        resource.setrlimit(resource.RLIMIT_RTTIME, (int(RT_CPU_LIMIT_S * 1e6),
                                                    int(RT_CPU_LIMIT_S * 1e6) + 500_000))
    except (OSError, ValueError) as exc:
        report.warnings.append(f"RLIMIT_RTTIME not set ({exc}): a runaway real-time thread "
                               "is bounded by RT throttling only")
    for tid in tids[1:]:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            pass  # the thread ended meanwhile
    report.priority = priority
    if rt_throttling_us() == -1:
        report.warnings.append(
            "RT throttling is off (kernel.sched_rt_runtime_us = -1): a runaway real-time "
            f"thread is ended only after {RT_CPU_LIMIT_S:g} s of CPU (RLIMIT_RTTIME); "
            "`sysctl kernel.sched_rt_runtime_us=950000` restores the default")


def _lock_memory(report: RealtimeReport) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
        report.locked = True
        return
    limit = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]
    report.warnings.append(
        f"lock_memory not applied: mlockall: {os.strerror(ctypes.get_errno())} (RLIMIT_MEMLOCK "
        f"{'unlimited' if limit == resource.RLIM_INFINITY else f'{limit} bytes'}): pages may "
        "be swapped out; `ulimit -l unlimited`, or `@realtime - memlock unlimited` in "
        "/etc/security/limits.conf")


def hold_dma_latency(us: int, report: RealtimeReport, device: Path = DMA_LATENCY) -> None:
    """Ask the kernel (PM QoS) that idle CPUs wake within `us` us while this process runs: 0
    makes them poll instead of halting (on a virtual machine a halted vCPU woke 1-5 ms late
    here), at the cost of idle CPUs that never sleep."""
    try:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
        try:
            os.write(fd, struct.pack("i", us))
        except OSError:
            os.close(fd)
            raise
    except OSError as exc:
        report.warnings.append(
            f"cpu_dma_latency {us} not applied: {device}: {os.strerror(exc.errno or 1)}: idle "
            "CPUs may sleep deeply and wake late; run the loop as root or give the realtime "
            "group the device (udev rule `KERNEL==\"cpu_dma_latency\", GROUP=\"realtime\", "
            "MODE=\"0660\"`)")
        return
    _HELD.append(fd)
    report.dma_latency_us = us


def _affinity(cpus: tuple[int, ...], tids: list[int], report: RealtimeReport) -> None:
    available = os.sched_getaffinity(0)
    missing = sorted(set(cpus) - available)
    if missing:
        report.warnings.append(f"cpu_affinity {list(cpus)} not applied: CPU(s) {missing} are "
                               f"not available to this process (it may use "
                               f"{sorted(available)})")
        return
    for tid in tids:
        try:
            os.sched_setaffinity(tid, set(cpus))
        except ProcessLookupError:
            pass
    report.cpus = tuple(sorted(set(cpus)))


def refusal(priority: int) -> str | None:
    """Why SCHED_FIFO `priority` may not be set here (None: it may), found by setting it on a
    thread of its own that then ends."""
    if not sys.platform.startswith("linux"):
        return "real-time scheduling is applied on Linux only"
    said: list[str] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            said.append(os.strerror(exc.errno or errno.EPERM))

    thread = threading.Thread(target=probe, daemon=True)
    thread.start()
    thread.join()
    return said[0] if said else None
