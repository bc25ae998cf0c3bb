"""player: republishes recorded topics with their original timing (scaled by `rate`).

The exact recorded CDR bytes are published; each topic keeps the reliability and durability it
was recorded with. With `clock`, /clock follows the log times (for use_sim_time consumers).
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..mcap_io.bag import Bag
from ..mcap_io.errors import BagError
from ..wire.qos import matching_profile, profiles_from_metadata
from ..core.node_params import PLAYER_PARAMS as NODE_PARAMS
from .clocks import ns_to_stamp
from .main import run_node
from .parameters import declare_specs
from .qos import STREAM_QOS
from .recorder import message_class
from ..core.errors import ConfigError


class Player(Node):
    def __init__(self) -> None:
        super().__init__("player")
        self.values = declare_specs(self, NODE_PARAMS)
        wanted = {t if t.startswith("/") else "/" + t for t in self.values["topics"] if t}
        if not self.values["bag"]:
            raise ConfigError("parameter bag (the MCAP file) is required")
        self.bag = Bag(self.values["bag"])
        chosen = [t for t in self.bag.topics if not wanted or t in wanted]
        unknown = sorted(wanted - set(self.bag.topics))
        if unknown:
            raise ConfigError(f"{self.bag.path} has no topic(s) {unknown}; it has "
                             f"{sorted(self.bag.topics)}")
        self.pubs: dict[str, Any] = {}
        for channel in self.bag.channels.values():
            if channel.topic in chosen and channel.topic not in self.pubs:
                cls = message_class(self.bag.topics[channel.topic])
                self.pubs[channel.topic] = self.create_publisher(
                    cls, channel.topic, matching_profile(profiles_from_metadata(
                        dict(channel.metadata).get("offered_qos_profiles", "")), 100))
        with self.bag:  # what is played is copied out: the file's bytes go
            self.messages = [(m.log_time_ns, m.topic, m.data)
                             for m in self.bag.messages(chosen)]
        self.played: dict[str, int] = {}
        if not self.messages:
            raise BagError(f"{self.bag.path} holds no message to play on {chosen}")
        if not self.bag.integrity.whole:
            self.get_logger().warning(f"{self.bag.path} is damaged, playing what is intact: "
                                      f"{self.bag.integrity.describe()}")
        self.pub_clock = (self.create_publisher(Clock, "/clock", STREAM_QOS)
                          if self.values["clock"] else None)
        self.get_logger().info(f"playing {len(self.messages)} messages on {sorted(self.pubs)} "
                               f"from {self.bag.path} at x{self.values['rate']:g}")

    def play(self, should_stop, spin_once=None, spin_for=None) -> int:
        """Publish every message at its (scaled) time, then say what was played; returns the
        number published."""
        t_start = time.monotonic()
        count = self._play(should_stop)
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.played.items()))
        self.get_logger().info(
            f"{'stopped' if should_stop() else 'done'}: played {count} messages of "
            f"{self.bag.path} in {time.monotonic() - t_start:.1f} s ({per_topic})")
        return count

    def _play(self, should_stop) -> int:
        wait = self.values["wait_for_subscribers"]
        deadline = time.monotonic() + wait
        while wait and time.monotonic() < deadline and not should_stop() and any(
                p.get_subscription_count() == 0 for p in self.pubs.values()):
            time.sleep(0.01)
        rate, start_ns = self.values["rate"], int(self.values["start"] * 1e9)
        first = self.messages[0][0] + start_ns
        count = 0
        while True:
            t0 = time.monotonic()
            for log_ns, topic, data in self.messages:
                if log_ns < first:
                    continue
                due = t0 + (log_ns - first) * 1e-9 / rate
                while (delay := due - time.monotonic()) > 0:
                    if should_stop():
                        return count
                    time.sleep(min(delay, 0.05))
                if self.pub_clock is not None:
                    self.pub_clock.publish(Clock(clock=ns_to_stamp(log_ns)))
                self.pubs[topic].publish(data)
                self.played[topic] = self.played.get(topic, 0) + 1
                count += 1
            if not self.values["loop"] or should_stop():
                return count


def main(argv: list[str] | None = None) -> int:
    return run_node(Player, argv)


if __name__ == "__main__":
    raise SystemExit(main())
