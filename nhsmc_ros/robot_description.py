"""The URDF a running robot offers: the latched std_msgs/String robot_state_publisher
publishes on `robot_description` (transient local, reliable)."""

from __future__ import annotations

import time
from typing import Any

from .core.errors import ConfigError

WAIT_S = 10.0


class NoRobotDescription(ConfigError):
    """No publisher gave the description in time."""


def read_robot_description(topic: str, timeout_s: float = WAIT_S) -> str:
    """The text on `topic`, waited for up to `timeout_s` (NoRobotDescription after)."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("nhsmc_model")
        got: list[str] = []
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
        def on_description(msg: Any) -> None:
            got.append(str(msg.data))

        sub = node.create_subscription(String, topic, on_description, qos)
        end = time.monotonic() + timeout_s
        while not got and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
        if not got:
            publishers = node.count_publishers(sub.topic_name)
            raise NoRobotDescription(
                f"nothing on {sub.topic_name} within {timeout_s:g} s ({publishers} "
                "publishers): is robot_state_publisher running, in this ROS_DOMAIN_ID?")
        node.destroy_node()
        return got[0]
    finally:
        rclpy.try_shutdown()
