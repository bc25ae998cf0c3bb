"""QoS of the nodes' topics (REP-2003) and the overridable profiles."""

from __future__ import annotations

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions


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
