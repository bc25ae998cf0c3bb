"""Shared plumbing of the rclpy nodes: parameters from the core's specs, QoS, drop counters,
time conversion and a main() with clean shutdown on SIGINT/SIGTERM."""

from __future__ import annotations

import copy
import faulthandler
import gc
import math
import os
import signal
import sys
import threading
import time
from collections import Counter
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

from ..core.config import ParamSpec, check_value
from ..core.qos_overrides import PREFIX as QOS_PREFIX
from ..launcher import PR_SET_TIMERSLACK, prctl
from ..exit_codes import USAGE, classify

def reliable_qos(depth: int, latched: bool = False) -> QoSProfile:
    """Reliable, keep-last `depth`; transient-local when `latched`, else volatile."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def stream_qos(depth: int) -> QoSProfile:
    """Best effort, keep-last `depth`, volatile (REP-2003's sensor-data choice)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


STREAM_QOS = stream_qos(10)
"""state, wheel_torques, smc_state, odom and /clock (as rclcpp's ClockQoS): 1 kHz streams where
only the newest sample counts, so a late resend is worth nothing; a reliable writer costs about
60 us more per message here. A best-effort subscription also matches reliable publishers."""

LATEST_QOS = stream_qos(1)
"""The controller's state input: only the newest sample."""

CONTROL_QOS = reliable_qos(10)
"""The reference subscription (matches any reliable publisher, e.g. `ros2 topic pub`), the
optional effort_topic (JointGroupEffortController subscribes reliable) and test publishers."""

REFERENCE_QOS = reliable_qos(1, latched=True)
"""reference publisher: latched, so a late transient-local subscriber (the recorder) gets the
current window."""

QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()
"""Lets users change history, depth and reliability per topic with ROS's standard read-only
parameters, e.g. `qos_overrides./state.publisher.reliability: reliable`."""


def overridable(profile: QoSProfile) -> QoSProfile:
    """A copy of `profile` to create an entity with QOS_OVERRIDES: rclpy writes the overrides
    into the profile object it is given."""
    return copy.copy(profile)


def clock_ns(node: Node) -> Callable[[], int]:
    """A fast reader of the node's clock in ns (simulation time under use_sim_time): rclpy's
    Clock.now() builds a Time object and costs several microseconds at 1 kHz."""
    handle = node.get_clock().handle
    return lambda: handle.get_now().nanoseconds


def ns_to_stamp(ns: int) -> TimeMsg:
    msg = TimeMsg()
    msg.sec, msg.nanosec = divmod(int(ns), 1_000_000_000)
    return msg


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """A ParameterDescriptor with the spec's description, choices, range and read-only flag."""
    desc = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.choices:
        desc.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.min_value is not None or spec.max_value is not None:
        lo = spec.min_value if spec.min_value is not None else -sys.float_info.max
        hi = spec.max_value if spec.max_value is not None else sys.float_info.max
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(min(hi, 2**62)),
                                               step=1)]
        elif isinstance(spec.default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi), step=0.0)]
        desc.additional_constraints = (desc.additional_constraints + " " if
                                       desc.additional_constraints else "") + (
            f"range [{spec.min_value}, {spec.max_value if spec.max_value is not None else 'inf'}]")
    return desc


def declare_specs(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare ROS parameters from core specs; return their checked values (ValueError naming
    the parameter if one is bad)."""
    return {spec.name: read_value(spec, declare_spec(node, spec).value) for spec in specs}


def declare_spec(node: Node, spec: ParamSpec) -> Parameter:
    """One ROS parameter from a core spec. An empty list is declared with its value and
    dynamic typing (the core checks the items): rclpy cannot type an empty list, and a typed
    parameter without a value fails every get_parameters request that names it, so that
    `ros2 param dump` of the node gave nothing."""
    desc = descriptor(spec)
    if spec.default == []:
        desc.dynamic_typing = True
    else:
        _as_float(node, spec)
    return node.declare_parameter(spec.name, spec.default, desc)


def _as_float(node: Node, spec: ParamSpec) -> None:
    """A float parameter (or list of floats) given integers in a file or by -p (`k: [10,
    10]`) takes them as floats: it keeps its type, so that a later `ros2 param set` of
    integers is refused rather than turning it into an integer array."""
    given = getattr(node, "_parameter_overrides", {}).get(spec.name)
    value = given.value if given is not None else None
    if isinstance(spec.default, float) and isinstance(value, int) and \
            not isinstance(value, bool):
        node._parameter_overrides[spec.name] = Parameter(
            spec.name, Parameter.Type.DOUBLE, float(value))
    elif isinstance(spec.default, list) and spec.item is float and \
            isinstance(value, (list, tuple)) and value and \
            all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        node._parameter_overrides[spec.name] = Parameter(
            spec.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value])


def read_value(spec: ParamSpec, value: Any) -> Any:
    """A declared parameter's value, checked (None: unset, the default)."""
    return spec.default if value is None else check_value(spec, _plain(value))


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    return value


def parameter_updates(params: list[Parameter], specs: Mapping[str, ParamSpec]) -> dict[str, Any]:
    """Checked values of changed parameters among `specs` (ValueError naming the bad one)."""
    out: dict[str, Any] = {}
    for p in params:
        if p.name in specs:
            out[p.name] = check_value(specs[p.name], _plain(p.value))
    return out


def accept(reason: str = "") -> SetParametersResult:
    return SetParametersResult(successful=True, reason=reason)


def reject(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


class DropCounter:
    """Counts dropped messages by reason and logs each reason at most once per `period_s`."""

    def __init__(self, node: Node, topic: str, period_s: float = 2.0) -> None:
        self.node = node
        self._now = clock_ns(node)
        self.topic = topic
        self.counts: Counter[str] = Counter()
        self._period = period_s
        self._last_log: dict[str, float] = {}

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def drop(self, reason: str, detail: str = "") -> None:
        self.counts[reason] += 1
        now = self._now() * 1e-9
        last = self._last_log.get(reason)
        if last is None or now - last >= self._period or now < last:
            self._last_log[reason] = now
            self.node.get_logger().warning(
                f"dropped {self.topic} message ({reason}{': ' + detail if detail else ''}); "
                f"{self.counts[reason]} dropped for this reason so far")


def guarded(counter_attr: str, on_error: Callable[[Any], None] | None = None):
    """Decorator for subscription callbacks: an unexpected exception is counted as
    `internal_error` on the node's DropCounter `counter_attr` and logged; it never reaches
    the executor (which would stop the node)."""
    def wrap(callback):
        def run(self, msg):
            try:
                return callback(self, msg)
            except Exception as exc:  # noqa: BLE001 - the node must survive any message
                getattr(self, counter_attr).drop("internal_error", f"{type(exc).__name__}: {exc}")
                if on_error is not None:
                    try:
                        on_error(self)
                    except Exception:  # noqa: BLE001 - best effort (e.g. zero torque)
                        pass
                return None
        run.__name__ = callback.__name__
        run.__doc__ = callback.__doc__
        return run
    return wrap


class CallbackGuard:
    """Timer and service callbacks that never stop the node: an unexpected exception is
    counted, logged (at most once per `period_s` for each callback) and swallowed."""

    def __init__(self, node: Node, period_s: float = 10.0) -> None:
        self.node = node
        self.errors: Counter[str] = Counter()
        self._period = period_s
        self._said: dict[str, float] = {}
        self._live: dict[Any, list[bool]] = {}

    def __call__(self, callback: Callable[..., Any], fallback: Callable[..., Any] | None = None
                 ) -> Callable[..., Any]:
        """`callback` guarded; on an exception, `fallback(*args)` is returned (a service's
        response, a transition's failure) if given, else None."""
        label = getattr(callback, "__name__", "callback").lstrip("_")

        def run(*args: Any) -> Any:
            try:
                return callback(*args)
            except Exception as exc:  # noqa: BLE001 - no callback may stop the node
                self.errors[label] += 1
                now = time.monotonic()
                if now - self._said.get(label, -math.inf) >= self._period:
                    self._said[label] = now
                    self.node.get_logger().error(
                        f"{label} failed ({type(exc).__name__}: {exc}); the node goes on "
                        f"({self.errors[label]} failure(s) so far)")
                return fallback(*args) if fallback is not None else None
        run.__name__ = label
        return run

    @property
    def total(self) -> int:
        return sum(self.errors.values())

    def timer(self, period_s: float, callback: Callable[[], None], clock: Clock | None = None
              ) -> Any:
        """node.create_timer with the callback guarded. End it with `destroy`: a call the
        executor had already queued then does nothing (a plant's tick ran after its
        deactivation had destroyed its timer, 3 times in 9)."""
        live = [True]
        guarded = self(callback)

        def run() -> None:
            if live[0]:
                guarded()

        timer = self.node.create_timer(period_s, run, clock=clock)
        self._live[timer] = live
        return timer

    def destroy(self, timer: Any) -> None:
        """Destroy a timer made by `timer`; its callback never runs again."""
        self._live.pop(timer, [False])[0] = False
        self.node.destroy_timer(timer)


def diagnostic_array(node: Node, level: int, message: str, values: Mapping[str, Any]
                     ) -> DiagnosticArray:
    status = DiagnosticStatus(level=bytes([level]), name=f"{node.get_name()}: status",
                              message=message, hardware_id=node.get_fully_qualified_name())
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = node.get_clock().now().to_msg()
    arr.status = [status]
    return arr


OK, WARN, ERROR = 0, 1, 2


def steady_clock() -> Clock:
    """For timers that must run also while a simulation clock stands still."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def sim_clock_missing(node: Node) -> bool:
    """Under use_sim_time: no /clock message has arrived yet (the node's time is still 0)."""
    return bool(node.get_parameter("use_sim_time").value) and (
        node.get_clock().now().nanoseconds == 0)


def publisher_count(node: Node, topic: str) -> str:
    n = node.count_publishers(topic)
    return f"{topic} ({n} publisher{'' if n == 1 else 's'})"


class WaitReport:
    """Says in the log what a node is waiting for: `what()` gives it (None: not waiting);
    first after `first_s` of waiting, then every `every_s` (steady time)."""

    def __init__(self, node: Node, what: Callable[[], str | None], first_s: float = 2.0,
                 every_s: float = 10.0) -> None:
        self._node, self._what = node, what
        self._first, self._every = first_s, every_s
        self._since: float | None = None
        self._next = 0.0
        node.create_timer(0.5, self._check, clock=steady_clock())

    def _check(self) -> None:
        try:
            what = self._what()
        except Exception as exc:  # noqa: BLE001 - a report must never stop the node
            what = f"(cannot tell: {type(exc).__name__}: {exc})"
        now = time.monotonic()
        if what is None:
            self._since = None
            return
        if self._since is None:
            self._since, self._next = now, now + self._first
        if now >= self._next:
            self._next = now + self._every
            self._node.get_logger().info(f"waiting {now - self._since:.0f} s for {what}")


def make_executor() -> rclpy.executors.Executor:
    """rclpy's EventsExecutor (far less overhead per callback at 1 kHz; it cannot pass message
    info to callbacks, so none here takes it) unless NHSMC_EXECUTOR=single."""
    if os.environ.get("NHSMC_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except ImportError:
            pass
    return rclpy.executors.SingleThreadedExecutor()


def tighten_timer_slack(slack_ns: int = 1000) -> bool:
    """Linux delays a thread's timed wake-ups by up to its timer slack (50 us by default):
    at 1 kHz that is most of a timer's lateness here (81 -> 32 us median with 1 us). Set
    before rclpy starts its threads, which inherit it. False where prctl is not available."""
    return prctl(PR_SET_TIMERSLACK, slack_ns)


def warn_undeclared(node: Node, qos: bool = False) -> None:
    """A warning for every parameter given to `node` (parameter file, -p) that it does not
    declare: rclpy ignores those silently, and a typo in a gain must never pass unnoticed.
    QoS overrides (`qos_overrides.*`) are declared with their entities: `qos` checks only
    those (a managed node, once configured), else all others (and those too in a node that
    is not managed)."""
    given = getattr(node, "_parameter_overrides", {})  # rclpy keeps no public list of these
    if qos or isinstance(node, LifecycleNode):
        given = [n for n in given if n.startswith(QOS_PREFIX) == qos]
    for name in sorted(n for n in given if not node.has_parameter(n)):
        node.get_logger().warning(f"parameter {name!r} is not a parameter of "
                                  f"{node.get_name()}: ignored (a typo?)")


def run_node(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """`_run_node`, then leave with its exit code at once: the node and the DDS participant
    are gone and the log is closed by then (rclpy.shutdown), and the interpreter's
    finalization and the C++ static destructors after it crashed the process 1 run in 30
    (SIGSEGV or heap corruption, no Python frame, after a clean stop). A bug still raises."""
    code = _run_node(factory, argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _run_node(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """rclpy main loop: build the node, spin until SIGINT/SIGTERM, shut down cleanly.

    A node that cannot start (bad parameters) logs the reason and exits with code 2, one whose
    input file is unusable with code 1. A node with a `play(should_stop, spin_once, spin_for)`
    method runs it instead of spinning (the player, the lockstep plant): `spin_once(s)` handles
    one event, `spin_for(s)` all that come for up to s seconds (in C++, until a signal); its
    `exit_code` after play is the process's.
    """
    from .lifecycle import ManagedNode, start_managed

    tighten_timer_slack()
    args = list(argv if argv is not None else sys.argv)
    own = args[1:args.index("--ros-args")] if "--ros-args" in args else args[1:]
    if "--help" in own or "-h" in own:
        from ..core.node_params import usage

        spec = getattr(sys.modules.get(factory.__module__), "__spec__", None)
        try:
            print(usage((spec.name if spec else factory.__module__).rsplit(".", 1)[-1]),
                  flush=True)
        except BrokenPipeError:  # `--help | head`
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    problem = ros_args_problem(args)
    if problem is not None:
        print(f"[FATAL] {problem}", file=sys.stderr, flush=True)
        return 2
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's RCLError: bad ROS arguments or file
        print(f"[FATAL] invalid ROS arguments {args[1:]}: {exc}", file=sys.stderr, flush=True)
        return 2
    stop = {"flag": False}
    stopped = rclpy.task.Future()

    def on_signal(signum: int, _frame: Any) -> None:
        if not stop["flag"]:
            # a SIGTERM after this stop (the escalation of a stop that hangs) makes the node
            # say where it hangs, from C: a hung call may hold the GIL
            faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)
        stop["flag"] = True
        if not stopped.done():
            stopped.set_result(signum)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    node: Node | None = None
    executor = None
    code = 0
    try:
        try:
            node = factory()
        except Exception as exc:  # noqa: BLE001 - classified: a bug keeps its traceback
            known = classify(exc)
            if known is None:
                raise
            code, message = known
            label = "invalid configuration: " if code == USAGE else ""
            print(f"[FATAL] {label}{message}", file=sys.stderr, flush=True)
            return code
        warn_undeclared(node)
        if isinstance(node, ManagedNode):
            node.apply_realtime()
        executor = make_executor()
        executor.add_node(node)
        if isinstance(node, ManagedNode) and node.autostart:
            reason = start_managed(node)
            if reason is not None:
                print(f"[FATAL] invalid configuration: {reason}", file=sys.stderr, flush=True)
                code = USAGE
                return code
        gc.freeze()  # start-up objects leave the collector: a full collection took 20-30 ms here
        play = getattr(node, "play", None)
        if play is not None:
            play(lambda: stop["flag"] or not rclpy.ok(),
                 lambda timeout: executor.spin_once(timeout_sec=timeout),
                 lambda timeout: executor.spin_until_future_complete(stopped,
                                                                     timeout_sec=timeout))
            code = getattr(node, "exit_code", 0)  # a play that failed (the lockstep plant)
        while play is None and not stop["flag"] and rclpy.ok():
            # in C++ until a signal's handler completes `stopped` (it runs in the next callback,
            # or when the wait times out): no Python loop and no rclpy.ok() per message
            executor.spin_until_future_complete(stopped, timeout_sec=0.5)
        drain(node, executor)
        deliver(node, DELIVERY_LIMIT_S)
        finish = getattr(node, "finish", None)
        if finish is not None:
            finish()
    except rclpy.executors.ExternalShutdownException:
        pass
    except Exception:
        code = 1  # a crash stays a crash, also if the teardown then hangs
        raise
    finally:
        stage = ["the executor's shutdown"]
        _exit_if_teardown_hangs(TEARDOWN_LIMIT_S, code, stage)
        if executor is not None:  # first: entities are destroyed below, none while it runs
            if node is not None:
                try:  # the EventsExecutor clears its callbacks on the node's entities
                    executor.remove_node(node)
                except Exception:  # noqa: BLE001 - the shutdown goes on
                    pass
            executor.shutdown(timeout_sec=1.0)
        if isinstance(node, ManagedNode) and node.state_label in ("unconfigured", "inactive",
                                                                  "active"):
            stage[0] = "the lifecycle shutdown transition"
            try:
                node.trigger_shutdown()  # an active node's deactivate: one zero torque
            except Exception:  # noqa: BLE001 - the shutdown goes on (rclpy's own errors)
                pass
        if node is not None:
            stage[0] = "destroy_node (the DDS entities)"
            node.destroy_node()
        if rclpy.ok():
            stage[0] = "rclpy.shutdown (the DDS participant)"
            rclpy.shutdown()
        # Ctrl-C reaches a node twice under `ros2 launch` (the terminal's and launch's own):
        # Python's finalization would restore the default action and turn that second signal
        # into a death by SIGINT (exit -2) after a clean stop. SIGTERM keeps its default, so
        # launch's escalation still ends a process whose DDS teardown hangs.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


def ros_args_problem(args: Sequence[str]) -> str | None:
    """A `--params-file` that is not a readable file (rcl would fail without naming it)."""
    for flag, value in zip(args, args[1:]):
        if flag == "--params-file":
            if not os.path.isfile(value):
                return f"parameter file {value}: no such file"
            if not os.access(value, os.R_OK):
                return f"parameter file {value}: not readable"
    return None


TEARDOWN_LIMIT_S = 3.0
DELIVERY_LIMIT_S = 3.0
"""Wall s a stopping node waits for its reliable readers to acknowledge what it published."""


def drain(node: Node, executor: rclpy.executors.Executor) -> None:
    """Handle what is still queued for `node` until nothing has come for its `drain_s` (its
    `progress()` has not changed), for at most its `drain_limit_s`: a recorder held up by a
    loaded machine may be seconds behind its reliable writers."""
    quiet_s = getattr(node, "drain_s", 0.0)
    progress = getattr(node, "progress", None)
    if quiet_s <= 0.0:
        return
    limit = time.monotonic() + max(quiet_s, getattr(node, "drain_limit_s", quiet_s))
    last, quiet_until = None, time.monotonic() + quiet_s
    while rclpy.ok() and (now := time.monotonic()) < min(quiet_until, limit):
        executor.spin_once(timeout_sec=0.01)
        seen = progress() if progress is not None else None
        if seen != last:
            last, quiet_until = seen, now + quiet_s


def deliver(node: Node, limit_s: float) -> bool:
    """Wait, at most `limit_s` in all, until every reliable reader has acknowledged all that
    `node`'s publishers sent (rmw's wait_for_all_acked; best-effort publishers return at
    once): a stopping writer takes its unacknowledged samples with it. False if it timed out."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + limit_s
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        try:
            if left <= 0.0 or not pub.wait_for_all_acked(Duration(seconds=left)):
                return False
        except Exception:  # noqa: BLE001 - a publisher rmw cannot wait on: the stop goes on
            continue
    return True


def _exit_if_teardown_hangs(limit_s: float, code: int, stage: list[str]) -> None:
    """Fast DDS can rarely hang while a node is destroyed. The node's work is done by then
    (the recorder has closed its file), so after `limit_s` the process exits with `code` and
    says so, naming the step it hung in (`stage[0]`) with every thread's stack, instead of
    waiting for a SIGKILL."""
    def leave() -> None:
        print(f"[WARN] DDS teardown took more than {limit_s:g} s (in {stage[0]}): exiting; "
              "the threads were at:", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        os._exit(code)

    timer = threading.Timer(limit_s, leave)
    timer.daemon = True
    timer.start()
