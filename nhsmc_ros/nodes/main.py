"""The process main of every node: build it, spin until SIGINT/SIGTERM, shut down cleanly
within hard limits (Fast DDS can hang in shutdown)."""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..exit_codes import USAGE, classify
from ..launcher import PR_SET_TIMERSLACK, prctl
from .lifecycle import ManagedNode, start_managed
from .parameters import renamed_given, warn_undeclared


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
        renamed = renamed_given(node)
        if renamed is not None:
            print(f"[FATAL] invalid configuration: {renamed}", file=sys.stderr, flush=True)
            return USAGE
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
