"""An MCAP writer laid out like rosbag2's MCAP storage plugin (profile `ros2`).

Records are encoded here directly (MCAP spec v0): one `write` appends a message record to the
open chunk for about a microsecond; `flush` closes the chunk (zstd, CRC, message indexes) and
hands it to the OS; `close` writes the rosbag2 metadata, the summary section and the footer.
"""

from __future__ import annotations

import struct
import time
import zlib
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import yaml
import zstandard

from . import records
from .errors import BagError
from .records import MAGIC
from ..wire.msgdefs import message_definition, type_hash
from ..wire.qos import metadata_yaml
from ..core.errors import ConfigError

_OP = {"header": records.OP_HEADER, "footer": records.OP_FOOTER, "schema": records.OP_SCHEMA,
       "channel": records.OP_CHANNEL, "message": records.OP_MESSAGE, "chunk": records.OP_CHUNK,
       "message_index": records.OP_MESSAGE_INDEX, "chunk_index": records.OP_CHUNK_INDEX,
       "statistics": records.OP_STATISTICS, "metadata": records.OP_METADATA,
       "metadata_index": records.OP_METADATA_INDEX, "summary_offset": records.OP_SUMMARY_OFFSET,
       "data_end": records.OP_DATA_END}
_MSG = struct.Struct("<BQHIQQ")
_REC = struct.Struct("<BQ")


def _str(s: str) -> bytes:
    raw = s.encode()
    return struct.pack("<I", len(raw)) + raw


def _map(items: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in items.items())
    return struct.pack("<I", len(body)) + body


def _record(op: str, body: bytes) -> bytes:
    return _REC.pack(_OP[op], len(body)) + body


@dataclass(frozen=True)
class SchemaDef:
    """A schema as written: its name, encoding (ros2msg, ros2idl, jsonschema, ...) and data."""

    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type_name: str
    channel_id: int


class BagWriter:
    """Writes CDR messages with `ros2msg` schemas, `cdr` channels, QoS and type-hash metadata,
    zstd chunks with CRCs and message indexes, a `rosbag2` metadata record and the data-section
    and summary CRCs on close. Whatever was
    flushed is readable after a crash by a streaming reader (`nhsmc recover`)."""

    def __init__(self, path: str | Path, compression: str = "zstd",
                 chunk_size: int = 4 * 1024 * 1024, overwrite: bool = False,
                 file_name: str | None = None, message_compression: tuple[str, str] = ("", "")
                 ) -> None:
        """BagError if `path` exists and not `overwrite` (checked and created atomically);
        `file_name` is the name the rosbag2 metadata gives the file (default: its own);
        `message_compression`: the rosbag2 compression format and mode of the messages'
        bytes as they are given (a copy of a file whose messages are compressed one by one)."""
        if compression not in ("zstd", "none"):
            raise ConfigError(f"compression must be zstd or none, got {compression!r}")
        self.path = Path(path)
        self.file_name = file_name or self.path.name
        self.message_compression = message_compression
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "wb" if overwrite else "xb")
        except FileExistsError:
            raise BagError(f"{self.path} exists: refusing to overwrite it (set overwrite, or "
                           "choose another output)") from None
        self._compression = "" if compression == "none" else "zstd"
        self._zstd = zstandard.ZstdCompressor(level=3) if self._compression else None
        self._chunk_size = chunk_size
        self._offset = 0
        self._summary_schemas: list[bytes] = []
        self._summary_channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._schemas: dict[SchemaDef, int] = {}
        self._channels: dict[int, TopicInfo] = {}
        self.topics: dict[str, TopicInfo] = {}
        """The topics of `add_topic`, by name."""
        self._channel_counts: dict[int, int] = defaultdict(int)
        self._pending: list[bytes] = []
        self._pending_size = 0
        self._index: dict[int, list[tuple[int, int]]] = defaultdict(list)
        self._chunk_start: int | None = None
        self._chunk_end = 0
        self._first_ns: int | None = None
        self._last_ns = 0
        self._chunks = 0
        self._closed = False
        self._data_crc = 0
        self._emit(MAGIC + _record("header", _str("ros2") + _str("nhsmc_ros")))

    def _emit(self, data: bytes) -> int:
        start = self._offset
        self._file.write(data)
        self._offset += len(data)
        if not self._closed:
            self._data_crc = zlib.crc32(data, self._data_crc)
        return start

    def add_topic(self, topic: str, type_name: str,
                  qos_profiles: Iterable[dict[str, Any]] = (), definition: bytes | None = None,
                  metadata: dict[str, str] | None = None) -> int:
        """Register a topic of `pkg/msg/Type` and return its channel id (the definition and
        channel metadata are built from the installed interfaces unless given)."""
        if topic in self.topics:
            return self.topics[topic].channel_id
        meta = metadata if metadata is not None else {
            "offered_qos_profiles": metadata_yaml(list(qos_profiles)),
            "topic_type_hash": type_hash(type_name)}
        data = definition if definition is not None else message_definition(type_name).encode()
        channel_id = self.add_channel(topic, SchemaDef(type_name, "ros2msg", data), "cdr", meta)
        self.topics[topic] = self._channels[channel_id]
        return channel_id

    def add_channel(self, topic: str, schema: SchemaDef | None, message_encoding: str,
                    metadata: dict[str, str]) -> int:
        """A new channel of `topic` with `schema` as given (None: a channel without one, as
        JSON channels are) and its encoding and metadata as given; its id. `write_channel`
        writes to it (a topic may have several, of one type or of different ones)."""
        schema_id = 0
        if schema is not None:
            schema_id = self._schemas.get(schema, 0)
            if not schema_id:
                schema_id = len(self._schemas) + 1
                rec = _record("schema", struct.pack("<H", schema_id) + _str(schema.name)
                              + _str(schema.encoding) + struct.pack("<I", len(schema.data))
                              + schema.data)
                self._schemas[schema] = schema_id
                self._summary_schemas.append(rec)
                self._emit(rec)
        channel_id = len(self._channels) + 1
        rec = _record("channel", struct.pack("<HH", channel_id, schema_id) + _str(topic)
                      + _str(message_encoding) + _map(metadata))
        self._summary_channels.append(rec)
        self._emit(rec)
        self._channels[channel_id] = TopicInfo(topic, schema.name if schema else "", channel_id)
        return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one message to the open chunk."""
        self.write_channel(self.topics[topic].channel_id, data, log_time_ns, publish_time_ns)

    def write_channel(self, cid: int, data: bytes, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """Append one message of channel `cid` to the open chunk."""
        seq = self._channel_counts[cid]
        self._channel_counts[cid] = seq + 1
        self._index[cid].append((log_time_ns, self._pending_size))
        pub = log_time_ns if publish_time_ns is None or publish_time_ns < 0 else publish_time_ns
        rec = _MSG.pack(records.OP_MESSAGE, 22 + len(data), cid, seq & 0xFFFFFFFF, log_time_ns,
                         pub)
        self._pending.append(rec)
        self._pending.append(data)
        self._pending_size += len(rec) + len(data)
        if self._chunk_start is None or log_time_ns < self._chunk_start:
            self._chunk_start = log_time_ns
        if log_time_ns > self._chunk_end:
            self._chunk_end = log_time_ns
        if self._pending_size >= self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if not self._pending:
            return
        records = b"".join(self._pending)
        compressed = self._zstd.compress(records) if self._zstd else records
        start, end = self._chunk_start or 0, self._chunk_end
        body = (struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                + _str(self._compression) + struct.pack("<Q", len(compressed)) + compressed)
        chunk = _record("chunk", body)
        chunk_offset = self._emit(chunk)
        index_start = self._offset
        offsets = {}
        for cid, entries in self._index.items():
            payload = b"".join(struct.pack("<QQ", t, off) for t, off in entries)
            offsets[cid] = self._emit(_record("message_index", struct.pack(
                "<HI", cid, len(payload)) + payload))
        offset_map = b"".join(struct.pack("<HQ", cid, off) for cid, off in offsets.items())
        self._chunk_indexes.append(_record("chunk_index", struct.pack(
            "<QQQQ", start, end, chunk_offset, len(chunk)) + struct.pack(
            "<I", len(offset_map)) + offset_map + struct.pack(
            "<Q", self._offset - index_start) + _str(self._compression) + struct.pack(
            "<QQ", len(compressed), len(records))))
        self._chunks += 1
        if self._first_ns is None or start < self._first_ns:
            self._first_ns = start
        self._last_ns = max(self._last_ns, end)
        self._pending, self._pending_size = [], 0
        self._index = defaultdict(list)
        self._chunk_start, self._chunk_end = None, 0

    def flush(self) -> None:
        """Close the open chunk and push it to the OS (bounded loss on a crash)."""
        self._finish_chunk()
        self._file.flush()

    @property
    def message_count(self) -> int:
        return sum(self._channel_counts.values())

    @property
    def size(self) -> int:
        """Bytes written to the file so far, and the open chunk's records uncompressed (what
        it will take at most)."""
        return self._offset + self._pending_size

    @property
    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for (name, _), n in self._topic_counts().items():
            out[name] = out.get(name, 0) + n
        return out

    def _topic_counts(self) -> dict[tuple[str, str], int]:
        """Messages per topic and type (a topic's channels of one type counted together)."""
        out: dict[tuple[str, str], int] = {}
        for t in self._channels.values():
            key = (t.name, t.type_name)
            out[key] = out.get(key, 0) + self._channel_counts[t.channel_id]
        return out

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._finish_chunk()
        rec = _record("metadata", _str(name) + _map(data))
        offset = self._emit(rec)
        self._metadata_indexes.append(_record("metadata_index", struct.pack(
            "<QQ", offset, len(rec)) + _str(name)))

    def close(self, bag_metadata: bool = True) -> None:
        """Write the rosbag2 metadata record, the summary and the footer."""
        if self._closed:
            return
        self._finish_chunk()
        if bag_metadata:
            self.add_metadata("rosbag2", {"serialized_metadata": self._bag_metadata()})
        self._closed = True
        self._emit(_record("data_end", struct.pack("<I", self._data_crc)))
        summary_start = self._offset
        parts, groups, pos = [], [], summary_start
        for op, recs in (("schema", self._summary_schemas), ("channel", self._summary_channels),
                         ("statistics", [self._statistics()]),
                         ("chunk_index", self._chunk_indexes),
                         ("metadata_index", self._metadata_indexes)):
            if recs:
                block = b"".join(recs)
                parts.append(block)
                groups.append((op, pos, len(block)))
                pos += len(block)
        summary_offset_start = pos
        parts.extend(_record("summary_offset", struct.pack("<BQQ", _OP[op], start, length))
                     for op, start, length in groups)
        parts.append(_REC.pack(_OP["footer"], 20)
                     + struct.pack("<QQ", summary_start, summary_offset_start))
        summary = b"".join(parts)
        self._emit(summary + struct.pack("<I", zlib.crc32(summary)) + MAGIC)
        self._file.close()

    def _statistics(self) -> bytes:
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in self._channel_counts.items())
        return _record("statistics", struct.pack(
            "<QHIIIIQQ", self.message_count, len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), self._chunks, self._first_ns or 0, self._last_ns)
            + struct.pack("<I", len(counts)) + counts)

    def _bag_metadata(self) -> str:
        start = self._first_ns or time.time_ns()
        duration = {"nanoseconds": max(0, self._last_ns - start)}
        info = {"rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": duration,
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": name, "type": type_name,
                                    "serialization_format": "cdr",
                                    "type_description_hash": type_hash(type_name)},
                 "message_count": n} for (name, type_name), n in self._topic_counts().items()],
            "compression_format": self.message_compression[0],
            "compression_mode": self.message_compression[1],
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": duration, "message_count": self.message_count}],
            "custom_data": {"recorded_by": "nhsmc_ros"},
            "ros_distro": "jazzy",
        }}
        return yaml.safe_dump(info, sort_keys=False)

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
