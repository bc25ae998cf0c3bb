"""player: republishes recorded topics with their original timing (scaled by `rate`).

The exact recorded CDR bytes are published; each topic keeps the reliability and durability it
was recorded with. With `clock`, /clock follows the log times (for use_sim_time consumers).
"""

from __future__ import annotations

import time
from typing import Any, Iterator

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..mcap_io.bag import TopicData
from ..mcap_io.errors import BagError
from ..mcap_io.recording import Streams, Whole, label, open_recording, recording_files
from ..mcap_io.stream import NotWhole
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
        files = recording_files(self.values["bag"])
        self.name = label(files)
        self.source = open_recording(files)
        topics = self.source.topics
        self.chosen = [t for t in topics if not wanted or t in wanted]
        unknown = sorted(wanted - set(topics))
        if unknown:
            raise ConfigError(f"{self.name} has no topic(s) {unknown}; it has {sorted(topics)}")
        self.pubs: dict[str, Any] = {}
        for channel in self.source.channels:
            if channel.topic in self.chosen and channel.topic not in self.pubs:
                cls = message_class(topics[channel.topic])
                self.pubs[channel.topic] = self.create_publisher(
                    cls, channel.topic, matching_profile(profiles_from_metadata(
                        dict(channel.metadata).get("offered_qos_profiles", "")), 100))
        self.whole: list[tuple[int, str, bytes]] | None = None
        if isinstance(self.source, Whole):
            self._read_whole()
        self.played: dict[str, int] = {}
        if not self._count():
            raise BagError(f"{self.name} holds no message to play on {self.chosen}")
        self.pub_clock = (self.create_publisher(Clock, "/clock", STREAM_QOS)
                          if self.values["clock"] else None)
        how = "chunk by chunk" if self.whole is None else "read whole"
        self.get_logger().info(f"playing {self._count()} messages on {sorted(self.pubs)} "
                               f"from {self.name} ({how}) at x{self.values['rate']:g}")

    def _read_whole(self) -> None:
        """Every message to play, in memory (a file not whole, or found not to be)."""
        if not isinstance(self.source, Whole):
            self.source.close()
            self.source = Whole(self.source.files)
        whole = self.source
        self.whole = merged(whole.read(self.chosen))
        whole.close()
        if not whole.integrity.whole:
            self.get_logger().warning(f"{self.name} is damaged, playing what is intact: "
                                      f"{whole.integrity.describe()}")

    def _count(self) -> int:
        if self.whole is not None:
            return len(self.whole)
        assert isinstance(self.source, Streams)
        return self.source.count(self.chosen)

    def _messages(self) -> Iterator[tuple[int, str, bytes]]:
        """The messages in log-time order: as the chunks are read, or from memory; a file
        found not to be whole while it is played is read whole and goes on after the last
        message played."""
        if self.whole is not None:
            yield from self.whole
            return
        assert isinstance(self.source, Streams)
        last = None
        try:
            for batch in self.source.batches(self.chosen):
                for message in merged(batch):
                    last = message[0]
                    yield message
        except NotWhole as exc:
            self.get_logger().warning(f"{self.name}: {exc}; read whole from here on")
            self._read_whole()
            assert self.whole is not None
            yield from (m for m in self.whole if last is None or m[0] > last)

    def play(self, should_stop, spin_once=None, spin_for=None) -> int:
        """Publish every message at its (scaled) time, then say what was played; returns the
        number published."""
        t_start = time.monotonic()
        count = self._play(should_stop)
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.played.items()))
        self.get_logger().info(
            f"{'stopped' if should_stop() else 'done'}: played {count} messages of "
            f"{self.name} in {time.monotonic() - t_start:.1f} s ({per_topic})")
        return count

    def _play(self, should_stop) -> int:
        wait = self.values["wait_for_subscribers"]
        deadline = time.monotonic() + wait
        while wait and time.monotonic() < deadline and not should_stop() and any(
                p.get_subscription_count() == 0 for p in self.pubs.values()):
            time.sleep(0.01)
        rate, start_ns = self.values["rate"], int(self.values["start"] * 1e9)
        count = 0
        while True:
            t0 = time.monotonic()
            first = None
            for log_ns, topic, data in self._messages():
                if first is None:
                    first = log_ns + start_ns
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


def merged(batch: dict[str, TopicData]) -> list[tuple[int, str, bytes]]:
    """A batch's messages of every topic as one list in log-time order."""
    out = [(int(t), topic, d) for topic, td in batch.items()
           for t, d in zip(td.log_ns.tolist(), td.data)]
    out.sort(key=lambda m: m[0])
    return out


def main(argv: list[str] | None = None) -> int:
    return run_node(Player, argv)


if __name__ == "__main__":
    raise SystemExit(main())
