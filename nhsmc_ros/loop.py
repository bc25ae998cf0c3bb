"""The closed loop as processes: which nodes, with which arguments, in which order, and when
each is ready (by ROS: lifecycle states and the graph, never log text). `nhsmc demo`, the
tests, the benchmarks and the soak start it through `Loop`."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from .core.diagnostic_keys import PUBLISHING
from .launch_plan import NodePlan, launch_plan
from .launcher import NodeProcess, ProcessGroup, Readiness

LOOP_TOPICS = ["/state", "/odom", "/reference", "/wheel_torques", "/smc_state", "/diagnostics",
               "/configuration", "/rosout", "/slip"]
RECORDED_BEFORE_START = ("/state", "/wheel_torques", "/smc_state")
"""What the recorder must have subscribed before z_d starts (DDS discovery can show it a
publisher seconds late on a loaded machine)."""
BATCHES = (("recorder", "plant_node", "smc_node"), ("reference_node",))
STOP_ORDER = ("reference_node", "smc_node", "plant_node")


class LoopError(RuntimeError):
    """A node of the loop did not start or become ready; the message says which and why."""


class Loop:
    """The nodes of the launch plan for `params`, started in order in `group`.

    `extra` adds parameters per node, `extra_args` raw ROS arguments; `wait_subscribed`: the
    recorder's topics that must be subscribed before the reference starts; `realtime`: the
    plant and the SMC at their thread_priority (else normal priority). A lockstep loop runs at
    normal priority: its time is the plant's own, and at real-time priority the two would take
    the CPU from the recorder, which then loses samples (measured with 4 busy neighbours)."""

    def __init__(self, group: ProcessGroup, params: str, *, lockstep: bool = False,
                 record: bool = True, output: str = "", namespace: str = "",
                 extra: Mapping[str, Mapping[str, Any]] | None = None,
                 extra_args: Mapping[str, Sequence[str]] | None = None,
                 wait_subscribed: Sequence[str] = RECORDED_BEFORE_START,
                 timeout: float = 30.0, realtime: bool = True) -> None:
        self.group = group
        self.plans = {p.executable: p for p in launch_plan(
            params, use_sim_time=lockstep, record=record, output=output, namespace=namespace,
            realtime=realtime and not lockstep)}
        self.extra = {k: dict(v) for k, v in (extra or {}).items()}
        self.extra_args = {k: list(v) for k, v in (extra_args or {}).items()}
        self.wait_subscribed = tuple(wait_subscribed)
        self.timeout = timeout

    def node_name(self, executable: str) -> str:
        plan = self.plans[executable]
        return f"{plan.namespace}/{executable}"

    def start_node(self, executable: str, process: str | None = None) -> NodeProcess:
        """Start one node of the plan (as process `process`, default its executable's name:
        a restarted node needs a new one)."""
        plan: NodePlan = self.plans[executable]
        args = plan.ros_args(self.extra.get(executable)) + self.extra_args.get(executable, [])
        return self.group.start_module(process or executable, f"nhsmc_ros.nodes.{executable}",
                                       args)

    def start(self, reference: bool = True, tracking: bool = True) -> None:
        """Start the recorder, plant and SMC, wait until they are ready, then (`reference`)
        the reference node, and (`tracking`) wait until the SMC says it tracks; LoopError if
        one does not get ready."""
        first = [n for n in BATCHES[0] if n in self.plans]
        for name in first:
            self.start_node(name)
        subscribed = {self.node_name("recorder"): self.wait_subscribed} \
            if "recorder" in self.plans else {}
        self.wait({self.node_name(n): "active" for n in first if n != "recorder"}, subscribed)
        if reference:
            self.start_reference(tracking)

    def start_reference(self, tracking: bool = True, process: str | None = None) -> None:
        """Start the reference node; with `tracking`, return once it says z_d runs and then
        the SMC says it tracks. Not in lockstep: the plant holds until the SMC answers and may have
        run its whole simulation before a readiness answer comes; the run's end is the
        plant's exit. (No `get_state` of the reference either: a new service client is
        discovery traffic just when the SMC is discovering z_d.)"""
        self.start_node("reference_node", process)
        if tracking:  # in turn: the SMC may still say tracking on the windows of before
            self.wait({}, modes={self.node_name("reference_node"): PUBLISHING})
            self.wait({}, modes={self.node_name("smc_node"): "tracking"})

    def wait(self, states: Mapping[str, str], subscribed: Mapping[str, Sequence[str]]
             | None = None, modes: Mapping[str, str] | None = None) -> Readiness:
        ready = self.group.wait_ready(states, subscribed, modes, timeout=self.timeout)
        crashed = self.group.crashed()
        if crashed or not ready.ready:
            ended = ", ".join(f"{p.name} ended (exit {p.returncode})" for p in crashed)
            raise LoopError("; ".join(x for x in (ended, ready.describe() if not ready.ready
                                                  else "") if x))
        return ready

    def stop(self, timeout: float = 5.0) -> dict[str, int]:
        """The loop first (reference, SMC, plant), then the recorder (its file complete)."""
        import time

        running = [n for n in self.group.procs if n != "recorder"]
        running.sort(key=lambda n: next((i for i, s in enumerate(STOP_ORDER)
                                         if n.startswith(s)), len(STOP_ORDER)))
        codes = self.group.stop(running, timeout=timeout) if running else {}
        if "recorder" in self.group.procs:
            time.sleep(0.3)
            drain = float(self.extra.get("recorder", {}).get("stop_drain", 0.0))
            codes.update(self.group.stop(["recorder"], timeout=10.0 + drain))
        return codes
