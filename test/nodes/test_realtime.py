"""Real-time scheduling of the loop's processes (thread_priority, lock_memory, cpu_affinity):
applied to every thread when permitted; without the permission, one warning naming the fix and
the node goes on at normal priority; the recorder and the reference stay at normal priority."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys

from conftest import HELPERS, probe_cmd
from test_loop import paper_params

from nhsmc_ros.realtime import DMA_LATENCY, refusal

PERMITTED = refusal(50) is None
DMA_WRITABLE = os.access(DMA_LATENCY, os.W_OK)


def dma_latency_us() -> int:
    """The PM QoS target in force: the smallest request held."""
    return struct.unpack("i", DMA_LATENCY.read_bytes()[:4])[0]


def threads_of(pid: int) -> dict[int, tuple[int, int, set[int]]]:
    """Per thread of `pid`: (policy, priority, CPUs)."""
    out = {}
    for tid in map(int, os.listdir(f"/proc/{pid}/task")):
        try:
            out[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority,
                        os.sched_getaffinity(tid))
        except ProcessLookupError:
            pass
    return out


def statuses(ros_env, *names: str) -> dict[str, dict[str, str]]:
    out = subprocess.run(probe_cmd("statuses", *names), env=ros_env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def start(group, name: str, extra: list[str], wrapper: list[str] | None = None):
    args = ["--ros-args", "--params-file", paper_params(), *extra]
    return group.start(name, [*(wrapper or []), sys.executable, "-m",
                              f"nhsmc_ros.nodes.{name}", *args])


def test_the_loop_nodes_run_every_thread_at_the_priority_the_others_stay_normal(group, ros_env):
    """... and idle CPUs wake within cpu_dma_latency while the node runs, as before after."""
    before = dma_latency_us() if DMA_WRITABLE else None
    plant = start(group, "plant_node", ["-p", "cpu_affinity:=[0]", "-p", "cpu_dma_latency:=0"])
    smc = start(group, "smc_node", [])
    ref = start(group, "reference_node", [])
    assert group.wait_ready({"/plant_node": "active", "/smc_node": "active",
                             "/reference_node": "active"}).ready, plant.log() + smc.log()
    said = statuses(ros_env, "plant_node", "smc_node")
    if PERMITTED:
        for proc in (plant, smc):
            got = threads_of(proc.popen.pid)
            assert len(got) > 3  # the DDS participant's threads too
            assert {(pol, prio) for pol, prio, _ in got.values()} == {(os.SCHED_FIFO, 50)}, got
        assert all(cpus == {0} for *_, cpus in threads_of(plant.popen.pid).values())
        dma = ", idle wake-up <= 0 us" if DMA_WRITABLE else ""
        assert said["plant_node"]["realtime"] == "SCHED_FIFO 50, CPUs 0" + dma
        assert said["smc_node"]["realtime"] == "SCHED_FIFO 50"
        assert "not applied" not in plant.log() + smc.log()
    else:
        assert said["smc_node"]["realtime"] == "normal priority"
        assert smc.log().count("thread_priority 50 (SCHED_FIFO) not applied") == 1
    assert {pol for pol, *_ in threads_of(ref.popen.pid).values()} == {os.SCHED_OTHER}
    assert "real-time" not in ref.log()
    if DMA_WRITABLE:
        assert dma_latency_us() == 0
    codes = group.stop([ref.name, smc.name, plant.name])
    assert all(c == 0 for c in codes.values()), codes
    if DMA_WRITABLE:
        assert dma_latency_us() == before  # the request ends with the process


def test_without_the_permission_one_warning_each_and_the_loop_still_tracks(group, ros_env):
    """As a user without a realtime group: RLIMIT_RTPRIO and RLIMIT_MEMLOCK 0 (and, for root,
    the capabilities dropped)."""
    unprivileged = [sys.executable, str(HELPERS / "unprivileged.py")]
    plant = start(group, "plant_node", [], unprivileged)
    smc = start(group, "smc_node", ["-p", "lock_memory:=true", "-p", "cpu_affinity:=[999]"],
                unprivileged)
    assert group.wait_ready({"/plant_node": "active", "/smc_node": "active"}).ready, \
        plant.log() + smc.log()
    ref = start(group, "reference_node", [])
    ready = group.wait_ready({"/reference_node": "active"}, modes={"/smc_node": "tracking"})
    assert ready.ready, ready.describe() + smc.log()
    for proc in (plant, smc):
        assert {pol for pol, *_ in threads_of(proc.popen.pid).values()} == {os.SCHED_OTHER}
    log = smc.log()
    warnings = [line for line in log.splitlines() if "[WARN]" in line]
    assert sum("thread_priority 50 (SCHED_FIFO) not applied: Operation not permitted "
               "(RLIMIT_RTPRIO 0)" in w and "ulimit -r 99" in w and "limits.conf" in w
               for w in warnings) == 1, log
    assert sum("lock_memory not applied: mlockall" in w for w in warnings) == 1, log
    assert sum("cpu_affinity [999] not applied" in w for w in warnings) == 1, log
    assert plant.log().count("not applied") == 1
    said = statuses(ros_env, "plant_node", "smc_node")
    assert said["plant_node"]["realtime"] == said["smc_node"]["realtime"] == "normal priority"
    codes = group.stop([ref.name, smc.name, plant.name])
    assert all(c == 0 for c in codes.values()), codes


def test_thread_priority_zero_and_a_lockstep_plant_stay_at_normal_priority(group):
    smc = start(group, "smc_node", ["-p", "thread_priority:=0", "-p", "use_sim_time:=true"])
    plant = start(group, "plant_node", ["-p", "lockstep:=true"])
    assert group.wait_ready({"/plant_node": "active", "/smc_node": "active"}).ready
    for proc in (plant, smc):
        assert {pol for pol, *_ in threads_of(proc.popen.pid).values()} == {os.SCHED_OTHER}
        assert "[WARN]" not in proc.log()
    assert "lockstep: thread_priority not applied" in plant.log()
    codes = group.stop([smc.name, plant.name])
    assert all(c == 0 for c in codes.values()), codes
