"""/diagnostics: levels, the status array, publisher counts and the waiting reports."""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from .clocks import steady_clock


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
