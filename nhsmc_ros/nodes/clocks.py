"""Clocks and stamps: the node clock in ns, stamps from ns, the steady clock, a missing /clock."""

from __future__ import annotations

from typing import Callable

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.clock import Clock, ClockType
from rclpy.node import Node


def clock_ns(node: Node) -> Callable[[], int]:
    """A fast reader of the node's clock in ns (simulation time under use_sim_time): rclpy's
    Clock.now() builds a Time object and costs several microseconds at 1 kHz."""
    handle = node.get_clock().handle
    return lambda: handle.get_now().nanoseconds


def ns_to_stamp(ns: int) -> TimeMsg:
    msg = TimeMsg()
    msg.sec, msg.nanosec = divmod(int(ns), 1_000_000_000)
    return msg


def steady_clock() -> Clock:
    """For timers that must run also while a simulation clock stands still."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def sim_clock_missing(node: Node) -> bool:
    """Under use_sim_time: no /clock message has arrived yet (the node's time is still 0)."""
    return bool(node.get_parameter("use_sim_time").value) and (
        node.get_clock().now().nanoseconds == 0)
