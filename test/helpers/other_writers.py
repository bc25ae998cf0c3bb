"""The sample recording rewritten by other MCAP writers, with the options a valid file may use
(the `mcap` library's Writer: compression, chunking, which summary parts, channels only inside
chunks; rosbags' per-message zstd; big-endian CDR), and the duplicates a careless copy makes.
Each rewrite holds the same messages as the original (used by the tests and the campaign)."""

from __future__ import annotations

import io
import random
import struct
from pathlib import Path
from typing import Callable

from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, IndexType, Writer

Message = tuple[str, str, str, bytes, str, dict, int, int, bytes]
"""topic, schema name, schema encoding, schema data, message encoding, channel metadata, log
ns, publish ns, data."""


def messages_of(buf: bytes) -> list[Message]:
    reader = NonSeekingReader(io.BytesIO(buf), validate_crcs=True)
    out = []
    for schema, channel, msg in reader.iter_messages(log_time_order=False):
        out.append((channel.topic, schema.name if schema else "",
                    schema.encoding if schema else "", schema.data if schema else b"",
                    channel.message_encoding, dict(channel.metadata), msg.log_time,
                    msg.publish_time, msg.data))
    return out


def write(msgs: list[Message], **options) -> bytes:
    """The messages by the `mcap` Writer with `options`; two_channels: each topic on two
    channels, alternately."""
    two = options.pop("two_channels", False)
    fh = io.BytesIO()
    w = Writer(fh, **options)
    w.start(profile="ros2", library="other")
    schemas: dict[tuple[str, str], int] = {}
    channels: dict[tuple[str, str, int], int] = {}
    for n, (topic, sname, senc, sdata, menc, meta, log, pub, data) in enumerate(msgs):
        sid = schemas.get((sname, senc))
        if sid is None:
            sid = schemas[(sname, senc)] = w.register_schema(sname, senc, sdata) if sname else 0
        key = (topic, sname, n % 2 if two else 0)
        cid = channels.get(key)
        if cid is None:
            cid = channels[key] = w.register_channel(topic, menc, sid, meta)
        w.add_message(cid, log, data, pub)
    w.finish()
    return fh.getvalue()


VARIANTS: dict[str, Callable[[list[Message]], bytes]] = {
    "lz4": lambda m: write(m, compression=CompressionType.LZ4),
    "uncompressed": lambda m: write(m, compression=CompressionType.NONE),
    "unchunked": lambda m: write(m, use_chunking=False),
    "no summary": lambda m: write(m, use_summary_offsets=False, use_statistics=False,
                                  repeat_channels=False, repeat_schemas=False,
                                  index_types=IndexType.NONE),
    "no statistics": lambda m: write(m, use_statistics=False),
    "channels only in chunks": lambda m: write(m, repeat_channels=False, repeat_schemas=False),
    "no chunk index": lambda m: write(m, index_types=IndexType.MESSAGE),
    "no message index": lambda m: write(m, index_types=IndexType.CHUNK),
    "small chunks": lambda m: write(m, chunk_size=600),
    "shuffled": lambda m: write(random.Random(5).sample(m, len(m))),
    "two channels per topic": lambda m: write(m, two_channels=True),
}


def rosbags_zstd(msgs: list[Message], folder: Path) -> bytes:
    """The messages written by rosbags with per-message zstd (rosbag2's compression mode
    `message`): every message's bytes a zstd frame of their own."""
    import rosbags.rosbag2 as r2
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    writer = r2.Writer(folder / "bag", version=9, storage_plugin=r2.StoragePlugin.MCAP)
    writer.set_compression(r2.CompressionMode.MESSAGE, r2.CompressionFormat.ZSTD)
    writer.open()
    connections: dict[str, object] = {}
    for topic, sname, _, _, _, _, log, _, data in msgs:
        if topic not in connections:
            connections[topic] = writer.add_connection(topic, sname, typestore=store)
        writer.write(connections[topic], log, data)
    writer.close()
    return next((folder / "bag").glob("*.mcap")).read_bytes()


IDL = b"""module std_msgs { module msg { struct String { string data; }; }; };"""


def with_extras(msgs: list[Message]) -> list[Message]:
    """The messages plus channels a recording may also hold: a ros2idl schema, a schema of
    an encoding nobody here decodes, a JSON channel without a schema (schema id 0), and one
    topic on two channels of different types."""
    string = b"\x00\x01\x00\x00\x06\x00\x00\x00hello\x00"
    diag = next(m for m in msgs if m[0] == "/diagnostics")
    t0 = msgs[0][6]
    out = list(msgs)
    for i in range(5):
        t = t0 + i * 1_000_000
        out.append(("/idl", "std_msgs/msg/String", "ros2idl", IDL, "cdr", {}, t, t, string))
        out.append(("/proto", "pkg.Thing", "protobuf", b"\x0a\x03abc", "protobuf", {}, t, t,
                    b"\x08\x01"))
        out.append(("/json", "", "", b"", "json", {}, t, t, b'{"i": %d}' % i))
        out.append(("/mixed", "std_msgs/msg/String", "ros2msg", b"string data", "cdr", {},
                    t, t, string))
        out.append(("/mixed", diag[1], diag[2], diag[3], "cdr", diag[5], t + 1, t + 1,
                    diag[8]))
    return out


def channels_of(buf: bytes) -> list[tuple]:
    """Every channel as written, in the summary or only inside the chunks: topic, message
    encoding, metadata, and its schema's name, encoding and data (empty for none), sorted
    (read record by record by the mcap library)."""
    from mcap.records import Channel, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels = {}, {}
    for r in StreamReader(io.BytesIO(buf)).records:
        if isinstance(r, Schema):
            schemas.setdefault(r.id, r)
        elif isinstance(r, Channel):
            channels.setdefault(r.id, r)
    out = []
    for c in channels.values():
        s = schemas.get(c.schema_id)
        out.append((c.topic, c.message_encoding, tuple(sorted(c.metadata.items())),
                    s.name if s else "", s.encoding if s else "", bytes(s.data) if s else b""))
    return sorted(out)


def big_endian(data: bytes) -> bytes:
    """A CDR buffer's encapsulation header set to big-endian (the body left as it is)."""
    return b"\x00\x00" + data[2:]


def duplicated(buf: bytes) -> bytes:
    """The file written twice in a row (cat a a > b): every message twice."""
    return buf + buf


def chunk_after_itself(buf: bytes) -> bytes:
    """The file with its largest chunk (and its message indexes) repeated right after itself:
    a chunk of the 1 kHz streams (the first may hold only the configuration)."""
    pos, chunks = 8, []
    while pos < len(buf) - 8:
        op, length = struct.unpack_from("<BQ", buf, pos)
        if op == 0x06:
            chunks.append((length, pos))
        if op in (0x0F, 0x02):  # data end, footer
            break
        pos += 9 + length
    length, pos = max(chunks)
    end = pos + 9 + length
    while buf[end] == 0x07:
        end += 9 + struct.unpack_from("<Q", buf, end + 1)[0]
    return buf[:end] + buf[pos:end] + buf[end:]
