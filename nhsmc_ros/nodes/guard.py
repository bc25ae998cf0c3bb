"""What a node does with a bad message or a failing callback: a counted drop, never a dead node."""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any, Callable

from rclpy.clock import Clock
from rclpy.node import Node
from .clocks import clock_ns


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


class CallbackGuard:
    """The one guard of a node's callbacks (subscriptions, timers, services, parameter
    updates): an unexpected exception never stops the node. It is counted, on the callback's
    DropCounter as `internal_error` (a subscription: `guarded`) or among the guard's own
    errors, logged at most once per `period_s` for each callback, and swallowed; a fallback
    gives the answer instead (a zero torque, a service's response)."""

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
                return self.failed(label, exc, None,
                                   None if fallback is None else lambda: fallback(*args))
        run.__name__ = label
        return run

    def failed(self, label: str, exc: Exception, drops: DropCounter | None = None,
               fallback: Callable[[], Any] | None = None) -> Any:
        """What a guarded callback does on an exception: count it (on `drops` as
        `internal_error`, or among the guard's errors, logged), then `fallback()` (best
        effort)."""
        what = f"{type(exc).__name__}: {exc}"
        if drops is not None:
            drops.drop("internal_error", what)
        else:
            self.errors[label] += 1
            now = time.monotonic()
            if now - self._said.get(label, -math.inf) >= self._period:
                self._said[label] = now
                self.node.get_logger().error(
                    f"{label} failed ({what}); the node goes on ({self.errors[label]} "
                    "failure(s) so far)")
        if fallback is None:
            return None
        try:
            return fallback()
        except Exception:  # noqa: BLE001 - best effort (e.g. zero torque)
            return None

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


def guarded(counter_attr: str, on_error: Callable[[Any], None] | None = None):
    """A subscription callback (a method) under its node's guard: an unexpected exception is
    counted as `internal_error` on the node's DropCounter `counter_attr`, then
    `on_error(node)` runs (best effort)."""
    def wrap(callback):
        def run(self, msg):
            try:
                return callback(self, msg)
            except Exception as exc:  # noqa: BLE001 - the node must survive any message
                return self.guard.failed(callback.__name__, exc, getattr(self, counter_attr),
                                         None if on_error is None else lambda: on_error(self))
        run.__name__ = callback.__name__
        run.__doc__ = callback.__doc__
        return run
    return wrap
