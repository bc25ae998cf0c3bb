"""recorder: records topics to MCAP the way rosbag2's MCAP storage does (one file, or split
after max_bag_duration or max_bag_size).

Raw subscriptions keep the exact CDR bytes; log_time is the receive time on the node's clock
(simulation time under use_sim_time), publish_time the source time: the header stamp of
stamped messages, else the receive time.
Data reaches the disk every `flush_period` s; SIGINT/SIGTERM finish the file.
"""

from __future__ import annotations

import importlib
import struct
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from ..wire.msgdefs import message_definition
from ..wire.configuration import METADATA_NAME, parse_configuration
from ..wire.qos import matching_profile, plain_profile
from ..mcap_io.split import SplitWriter
from ..core.node_params import RECORDER_PARAMS as NODE_PARAMS
from .clocks import clock_ns
from .guard import CallbackGuard
from .main import run_node
from .parameters import declare_specs
from .lifecycle import CONFIGURATION_READER_QOS


_STAMP = struct.Struct("<iI")
GLOBAL_TOPICS = frozenset(("/diagnostics", "/rosout", "/tf", "/tf_static", "/clock"))
"""Recorded with a namespace's own topics (`own_namespace`)."""


def starts_with_stamp(type_name: str) -> bool:
    """True if the message begins with a std_msgs/Header or a builtin_interfaces/Time, whose
    stamp is then the source time (publish_time) of the sample."""
    for line in message_definition(type_name).splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            return line.split()[0] in ("std_msgs/Header", "Header", "builtin_interfaces/Time")
    return False


def message_class(type_name: str) -> type:
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def default_output_name(now: float | None = None) -> str:
    """nhsmc_YYYY_MM_DD-HH_MM_SS.mcap in local time (rosbag2: rosbag2_YYYY_MM_DD-HH_MM_SS)."""
    return time.strftime("nhsmc_%Y_%m_%d-%H_%M_%S.mcap", time.localtime(now))


def _absolute(topics: list[str]) -> set[str]:
    return {t if t.startswith("/") else "/" + t for t in topics if t}


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.values = declare_specs(self, NODE_PARAMS)
        self._wanted = _absolute(self.values["topics"])
        self._exclude = _absolute(self.values["exclude"])
        ns = self.get_namespace().rstrip("/")
        self._under = (ns + "/") if ns and self.values["own_namespace"] else ""
        output = self.values["output"] or default_output_name()
        self._configuration: dict[str, str] = {}
        self.bag = SplitWriter(output, self.values["compression"],
                               overwrite=self.values["overwrite"],
                               max_duration_s=self.values["max_bag_duration"],
                               max_bytes=self.values["max_bag_size"],
                               metadata=self._metadata)
        self._subs: dict[str, Any] = {}
        self._failed: set[str] = set()
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # also under use_sim_time
        self.guard = CallbackGuard(self)
        self.guard.timer(self.values["discovery_period"], self._discover, clock=wall)
        self.guard.timer(self.values["flush_period"], self.bag.flush, clock=wall)
        if self.values["configuration_topic"]:
            self.create_subscription(String, self.values["configuration_topic"],
                                     self._on_configuration, CONFIGURATION_READER_QOS)
        self._discover()
        what = (sorted(self._wanted) if self._wanted else f"the topics under {self._under}"
                if self._under else "all topics")
        limits = [f"{self.values['max_bag_duration']:g} s" if self.values["max_bag_duration"]
                  else "", f"{self.values['max_bag_size']} bytes"
                  if self.values["max_bag_size"] else ""]
        split = (f" (a new file after {' or '.join(x for x in limits if x)})"
                 if self.bag.split else "")
        self.get_logger().info(f"recording {what} to {self.bag.path}{split}")

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._failed or topic in self._exclude:
                continue
            if self._wanted and topic not in self._wanted:
                continue
            if self._under and not (topic.startswith(self._under) or topic in GLOBAL_TOPICS):
                continue
            type_name = types[0]
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            try:
                cls = message_class(type_name)
                offered = [plain_profile(i.qos_profile) for i in infos]
                self.bag.add_topic(topic, type_name, offered)
            except (ImportError, AttributeError, LookupError, ValueError) as exc:
                self._failed.add(topic)
                self.get_logger().error(f"cannot record {topic} ({type_name}): {exc}")
                continue
            qos = matching_profile(offered, self.values["queue_depth"])
            self._subs[topic] = self.create_subscription(
                cls, topic, self._callback(topic, starts_with_stamp(type_name)), qos, raw=True)
            self.get_logger().info(f"subscribed {topic} [{type_name}]")

    def _on_configuration(self, msg: String) -> None:
        config = parse_configuration(msg.data)
        if config is not None:
            self._configuration[config["node"]] = msg.data

    def _callback(self, topic: str, stamped: bool):
        write = self.bag.write
        now_ns = clock_ns(self) if self.get_parameter("use_sim_time").value else time.time_ns
        unpack = _STAMP.unpack_from

        def on_message(data: bytes) -> None:
            now = now_ns()
            if stamped and len(data) >= 12:
                sec, nsec = unpack(data, 4)
                write(topic, data, now, sec * 1_000_000_000 + nsec)
            else:
                write(topic, data, now)

        return on_message

    drain_s = 0.3

    @property
    def drain_limit_s(self) -> float:
        return float(self.values["stop_drain"])

    def progress(self) -> int:
        """Messages written so far: run_node drains until it stays the same for `drain_s`."""
        return self.bag.message_count

    def _metadata(self) -> dict[str, dict[str, str]]:
        """What each file is closed with: the configuration of each node in the
        `nhsmc_ros.configuration` metadata."""
        return {METADATA_NAME: dict(self._configuration)} if self._configuration else {}

    def finish(self) -> None:
        """Complete the file (run_node has drained the queues)."""
        self.bag.close()
        files = self.bag.files
        where = (f"{len(files)} files, {files[0].name} to {files[-1].name}" if len(files) > 1
                 else str(files[0]))
        self.get_logger().info(f"wrote {self.bag.message_count} messages to {where}")


def main(argv: list[str] | None = None) -> int:
    return run_node(Recorder, argv)


if __name__ == "__main__":
    raise SystemExit(main())
