"""An MCAP writer laid out like rosbag2's MCAP storage plugin (profile `ros2`)."""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import yaml
from mcap.writer import CompressionType, Writer

from .msgdefs import message_definition, qos_yaml, type_hash


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type_name: str
    channel_id: int


class BagWriter:
    """Writes CDR messages with `ros2msg` schemas, `cdr` channels, QoS and type-hash metadata,
    zstd chunks, and a `rosbag2` metadata record on close. `flush()` puts every message received
    so far on disk as complete chunks (a killed writer loses only what came after)."""

    def __init__(self, path: str | Path, compression: str = "zstd",
                 chunk_size: int = 4 * 1024 * 1024) -> None:
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}.get(compression)
        if comp is None:
            raise ValueError(f"compression must be zstd, lz4 or none, got {compression!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile="ros2", library="nhsmc_ros")
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, TopicInfo] = {}
        self.counts: Counter[str] = Counter()
        self._first_ns: int | None = None
        self._last_ns = 0
        self._closed = False

    def add_topic(self, topic: str, type_name: str,
                  qos_profiles: Iterable[dict[str, Any]] = (), definition: bytes | None = None,
                  metadata: dict[str, str] | None = None) -> int:
        """Register a topic of `pkg/msg/Type` and return its channel id (the definition and
        channel metadata are built from the installed interfaces unless given)."""
        if topic in self.topics:
            return self.topics[topic].channel_id
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=type_name, encoding="ros2msg",
                data=definition if definition is not None
                else message_definition(type_name).encode())
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema_id,
            metadata=metadata if metadata is not None else {
                "offered_qos_profiles": qos_yaml(list(qos_profiles)),
                "topic_type_hash": type_hash(type_name)})
        self.topics[topic] = TopicInfo(topic, type_name, channel_id)
        return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        info = self.topics[topic]
        seq = self.counts[topic]
        self._writer.add_message(channel_id=info.channel_id, log_time=log_time_ns, data=data,
                                 publish_time=log_time_ns if publish_time_ns is None
                                 else publish_time_ns, sequence=seq & 0xFFFFFFFF)
        self.counts[topic] = seq + 1
        if self._first_ns is None or log_time_ns < self._first_ns:
            self._first_ns = log_time_ns
        self._last_ns = max(self._last_ns, log_time_ns)

    def flush(self) -> None:
        """Close the chunk in progress and push it to the OS (bounded loss on a crash)."""
        self._writer.flush()

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def close(self, bag_metadata: bool = True) -> None:
        """Write the rosbag2 metadata record and the summary; the file is then complete."""
        if self._closed:
            return
        self._closed = True
        if bag_metadata:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": self._bag_metadata()})
        self._writer.finish()
        self._file.close()

    def _bag_metadata(self) -> str:
        start = self._first_ns or time.time_ns()
        info = {"rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": max(0, self._last_ns - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type_name,
                                    "serialization_format": "cdr",
                                    "type_description_hash": type_hash(t.type_name)},
                 "message_count": self.counts[t.name]} for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": max(0, self._last_ns - start)},
                       "message_count": self.message_count}],
            "custom_data": {"recorded_by": "nhsmc_ros"},
            "ros_distro": "jazzy",
        }}
        return yaml.safe_dump(info, sort_keys=False)

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
