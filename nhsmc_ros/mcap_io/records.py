"""MCAP records (spec v0) parsed from a buffer with every length and offset checked against
it: a lying field is a `RecordError`, never an allocation, a seek past the end or a traceback.

`frames` walks records strictly; `resync` finds the next plausible record after damage;
`decompress` bounds the output by the size the chunk declares before anything is allocated.
"""

from __future__ import annotations

import re
import struct
import zlib
from dataclasses import dataclass, field
from typing import Iterator

import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, \
    0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET = 0x0B, 0x0C, 0x0D, 0x0E
OP_DATA_END = 0x0F
OPCODES = frozenset(range(0x01, 0x10))
MAX_CHUNK_BYTES = 1 << 31
"""Largest uncompressed chunk accepted (2 GiB); rosbag2 writes 768 KiB to 4 MiB chunks."""

ONE_SHOT_BYTES = 1 << 24
"""Output allocated at once at most (16 MiB): beyond it, or beyond 64x its compressed size, a
chunk is decompressed piece by piece, so a lying size costs only the bytes really produced."""

FOOTER_SIZE = 1 + 8 + 20
_HEAD = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_FOOTER = struct.Struct("<QQI")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQI")


class RecordError(ValueError):
    """A record whose fields contradict its length, the file or each other."""


@dataclass(frozen=True)
class Frame:
    """One record's framing: opcode and the body's [start, end) offsets in the buffer."""

    offset: int
    op: int
    start: int
    end: int


class _Body:
    """A cursor over one record body that refuses to read past it."""

    def __init__(self, buf, start: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, start, end

    def _take(self, n: int) -> int:
        p = self.pos
        if n < 0 or p + n > self.end:
            raise RecordError(f"field of {n} bytes overruns its record at offset {p}")
        self.pos = p + n
        return p

    def u16(self) -> int:
        return _U16.unpack_from(self.buf, self._take(2))[0]

    def u32(self) -> int:
        return _U32.unpack_from(self.buf, self._take(4))[0]

    def u64(self) -> int:
        return _U64.unpack_from(self.buf, self._take(8))[0]

    def raw(self, n: int) -> bytes:
        p = self._take(n)
        return bytes(self.buf[p:p + n])

    def skip(self, n: int) -> None:
        self._take(n)

    def view(self, n: int) -> memoryview:
        p = self._take(n)
        return memoryview(self.buf)[p:p + n]

    def string(self) -> str:
        try:
            return self.raw(self.u32()).decode()
        except UnicodeDecodeError:
            raise RecordError(f"a string before offset {self.pos} is not UTF-8") from None

    def bytes_u32(self) -> bytes:
        return self.raw(self.u32())

    def string_map(self) -> dict[str, str]:
        size = self.u32()
        stop = self._take(size) + size
        self.pos -= size
        out = {}
        while self.pos < stop:
            key = self.string()
            out[key] = self.string()
        if self.pos != stop:
            raise RecordError("a string map overruns its length")
        return out

    def done(self) -> None:
        if self.pos > self.end:
            raise RecordError("record body overrun")


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class ChunkHeader:
    start_ns: int
    end_ns: int
    size: int
    crc: int
    compression: str
    data: memoryview


@dataclass(frozen=True)
class ChunkIndex:
    start_ns: int
    end_ns: int
    offset: int
    length: int
    message_index_offsets: dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    size: int


@dataclass(frozen=True)
class Statistics:
    message_count: int
    channel_count: int
    chunk_count: int
    start_ns: int
    end_ns: int
    channel_message_counts: dict[int, int] = field(default_factory=dict)


def parse_header(f: Frame, buf) -> str:
    """The profile of a header record."""
    b = _Body(buf, f.start, f.end)
    profile = b.string()
    b.string()
    return profile


def parse_schema(f: Frame, buf) -> Schema:
    b = _Body(buf, f.start, f.end)
    sid = b.u16()
    name, encoding = b.string(), b.string()
    data = b.bytes_u32()
    if sid == 0:
        raise RecordError("schema id 0 is reserved")
    return Schema(sid, name, encoding, data)


def parse_channel(f: Frame, buf) -> Channel:
    b = _Body(buf, f.start, f.end)
    cid, sid = b.u16(), b.u16()
    topic, encoding = b.string(), b.string()
    return Channel(cid, sid, topic, encoding, b.string_map())


def parse_chunk(f: Frame, buf) -> ChunkHeader:
    b = _Body(buf, f.start, f.end)
    start, end, size, crc = b.u64(), b.u64(), b.u64(), b.u32()
    compression = b.string()
    data = b.view(b.u64())
    if end < start:
        raise RecordError(f"chunk at offset {f.offset} ends ({end}) before it starts ({start})")
    return ChunkHeader(start, end, size, crc, compression, data)


def parse_chunk_index(f: Frame, buf) -> ChunkIndex:
    b = _Body(buf, f.start, f.end)
    start, end, offset, length = b.u64(), b.u64(), b.u64(), b.u64()
    offsets = _channel_map(b, "a chunk index's message-index map")
    mi_length = b.u64()
    compression = b.string()
    return ChunkIndex(start, end, offset, length, offsets, mi_length, compression, b.u64(),
                      b.u64())


def parse_message_index(f: Frame, buf) -> tuple[int, int]:
    """(channel id, number of entries) of a message index record."""
    b = _Body(buf, f.start, f.end)
    cid, size = b.u16(), b.u32()
    if size % 16 or f.start + 6 + size != f.end:
        raise RecordError(f"message index at offset {f.offset} has a bad length")
    return cid, size // 16


def parse_statistics(f: Frame, buf) -> Statistics:
    b = _Body(buf, f.start, f.end)
    count = b.u64()
    b.u16()
    channels = b.u32()
    b.u32()
    b.u32()
    chunks = b.u32()
    start, end = b.u64(), b.u64()
    return Statistics(count, channels, chunks, start, end,
                      _channel_map(b, "the statistics' channel count map"))


def _channel_map(b: _Body, what: str) -> dict[int, int]:
    """A map<uint16 channel id, uint64> field."""
    size = b.u32()
    if size % 10:
        raise RecordError(f"{what} is not a whole number of entries")
    out = {}
    for _ in range(size // 10):
        cid = b.u16()
        out[cid] = b.u64()
    return out


def message_header(f: Frame, buf) -> tuple[int, int, int, int, int]:
    """(channel id, sequence, log ns, publish ns, data start) of a message record."""
    if f.end - f.start < _MESSAGE.size:
        raise RecordError(f"message record at offset {f.offset} is too short")
    cid, seq, log, pub = _MESSAGE.unpack_from(buf, f.start)
    return cid, seq, log, pub, f.start + _MESSAGE.size


def parse_metadata(f: Frame, buf) -> tuple[str, dict[str, str]]:
    b = _Body(buf, f.start, f.end)
    return b.string(), b.string_map()


def parse_metadata_index(f: Frame, buf) -> tuple[int, int]:
    """(offset, length) of the metadata record a metadata index entry points to."""
    b = _Body(buf, f.start, f.end)
    return b.u64(), b.u64()


def parse_data_end(f: Frame, buf) -> int:
    b = _Body(buf, f.start, f.end)
    return b.u32()


def frame_at(buf, pos: int, end: int) -> Frame:
    """The record framed at `pos` (opcode known, body inside [pos, end)) or RecordError."""
    if pos + 9 > end:
        raise RecordError(f"{end - pos} stray bytes at offset {pos}")
    op, length = _HEAD.unpack_from(buf, pos)
    if op not in OPCODES:
        raise RecordError(f"unknown opcode 0x{op:02x} at offset {pos}")
    if length > end - pos - 9:
        raise RecordError(f"record at offset {pos} claims {length} bytes, {end - pos - 9} remain")
    return Frame(pos, op, pos + 9, pos + 9 + length)


def implied_end(buf, pos: int, stop: int) -> int | None:
    """Where the record at `pos` ends by its own fields (None for kinds that do not say)."""
    op = buf[pos]
    b = _Body(buf, pos + 9, stop)
    try:
        if op == OP_HEADER:
            b.skip(b.u32())
            b.skip(b.u32())
        elif op == OP_SCHEMA:
            b.u16()
            for _ in range(3):
                b.skip(b.u32())
        elif op == OP_CHANNEL:
            b.u16()
            b.u16()
            for _ in range(3):
                b.skip(b.u32())
        elif op == OP_CHUNK:
            b.skip(28)
            b.skip(b.u32())
            b.skip(b.u64())
        elif op == OP_MESSAGE_INDEX:
            b.u16()
            b.skip(b.u32())
        elif op == OP_METADATA:
            b.skip(b.u32())
            b.skip(b.u32())
        elif op == OP_DATA_END:
            b.u32()
        else:
            return None
    except (RecordError, struct.error):
        return None
    return b.pos


def starts_record(buf, pos: int, stop: int) -> bool:
    """Whether `pos` is the end of the region or the start of a record that fits in it."""
    if pos == stop:
        return True
    try:
        frame_at(buf, pos, stop)
    except RecordError:
        return False
    return True


def frame_checked(buf, pos: int, stop: int) -> tuple[Frame, str]:
    """The record at `pos`, its length checked against its own fields and its successor (a
    contradicted length field is repaired where the fields agree with the file: the second
    item then says so); RecordError where neither can be trusted."""
    try:
        f: Frame | None = frame_at(buf, pos, stop)
        err = ""
    except RecordError as exc:
        f, err = None, str(exc)
    ie = implied_end(buf, pos, stop) if pos + 9 <= stop and buf[pos] in OPCODES else None
    if f is not None and (ie == f.end or (ie is None and starts_record(buf, f.end, stop))):
        return f, ""
    if ie is not None and starts_record(buf, ie, stop):
        note = f"the length field of the record at offset {pos} was repaired from its fields"
        return Frame(pos, buf[pos], pos + 9, ie), note
    if f is not None and starts_record(buf, f.end, stop):
        return f, ""
    if f is not None and f.op == OP_MESSAGE:
        # the damage may be the next record's: this one stands if no record starts inside it
        nxt = resync(buf, pos, stop)
        if nxt is None or nxt.offset >= f.end:
            return f, ""
    raise RecordError(err or f"the record at offset {pos} is not followed by a record")


def frames(buf, start: int, end: int) -> Iterator[Frame]:
    """Every record in [start, end) in order; RecordError at the first one that does not fit."""
    pos = start
    while pos < end:
        f = frame_at(buf, pos, end)
        yield f
        pos = f.end


CANDIDATE = re.compile(rb"[\x01-\x0f][\x00-\xff]{4}\x00\x00\x00\x00", re.DOTALL)
"""Where a record header may start."""


def plausible(buf, pos: int, end: int) -> Frame | None:
    """The frame at `pos` if it fits and is followed by the end or another frame that fits, or
    its own fields end it where its length does (a chunk followed by damage)."""
    try:
        f = frame_at(buf, pos, end)
    except (RecordError, struct.error):
        return None
    if f.end == end or starts_record(buf, f.end, end) or implied_end(buf, pos, end) == f.end:
        return f
    return None


def resync(buf, pos: int, end: int) -> Frame | None:
    """The first plausible frame after `pos` (a record shorter than 4 GiB, its successor framing
    too), found by a compiled scan: linear in the bytes skipped."""
    at = pos + 1
    while (m := CANDIDATE.search(buf, at, end)) is not None:
        f = plausible(buf, m.start(), end)
        if f is not None:
            return f
        at = m.start() + 1  # candidates may overlap
    return None


def decompress(compression: str, data, size: int) -> bytes:
    """A chunk's records, never more than the `size` it declares (RecordError otherwise)."""
    if size > MAX_CHUNK_BYTES:
        raise RecordError(f"a chunk claims {size} uncompressed bytes (limit {MAX_CHUNK_BYTES})")
    try:
        if compression == "zstd":
            data = bytes(data)
            try:
                declared = zstandard.frame_content_size(data)
            except zstandard.ZstdError:
                declared = -2
            if declared == size and size <= max(ONE_SHOT_BYTES, 64 * len(data)):
                out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
            else:
                out = _bounded_zstd(data, size)
        elif compression == "lz4":
            out = _bounded_lz4(bytes(data), size)
        elif compression == "":
            out = bytes(data)
        else:
            raise RecordError(f"unsupported chunk compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError, OverflowError, MemoryError, ValueError) as exc:
        if isinstance(exc, RecordError):
            raise
        raise RecordError(f"{compression} data does not decompress ({exc})") from None
    if len(out) != size:
        raise RecordError(f"chunk decompresses to {len(out)}{'+' if len(out) > size else ''} "
                          f"bytes, not the {size} it declares")
    return out


def decompress_frame(data: bytes, limit: int) -> bytes:
    """A zstd frame of its own (a message compressed alone), at most `limit` bytes."""
    try:
        out = _bounded_zstd(bytes(data), limit)
    except (zstandard.ZstdError, MemoryError) as exc:
        raise RecordError(f"a zstd-compressed message does not decompress ({exc})") from None
    if len(out) > limit:
        raise RecordError(f"a zstd-compressed message is over {limit} bytes")
    return out


def _bounded_zstd(data: bytes, size: int) -> bytes:
    """At most size + 1 bytes of a zstd stream whose header does not state `size`."""
    reader = zstandard.ZstdDecompressor().stream_reader(data)
    parts, got = [], 0
    while got <= size:
        part = reader.read(min(size + 1 - got, ONE_SHOT_BYTES))
        if not part:
            break
        parts.append(part)
        got += len(part)
    return b"".join(parts)


def _bounded_lz4(data: bytes, size: int) -> bytes:
    """At most size + 1 bytes of an lz4 frame, produced piece by piece."""
    import lz4.frame

    d = lz4.frame.LZ4FrameDecompressor()
    parts, got, pending = [], 0, data
    while got <= size and not d.eof:
        part = d.decompress(pending, max_length=min(size + 1 - got, ONE_SHOT_BYTES))
        pending = b""
        if not part and d.needs_input:
            break
        parts.append(part)
        got += len(part)
    return b"".join(parts)


def chunk_records(header: ChunkHeader, offset: int) -> bytes:
    """The decompressed, CRC-checked records of a chunk."""
    records = decompress(header.compression, header.data, header.size)
    if header.crc and zlib.crc32(records) != header.crc:
        raise RecordError(f"chunk at offset {offset} fails its CRC")
    return records


def parse_footer(buf, size: int) -> tuple[int, int, int]:
    """(summary start, summary-offset start, summary CRC) of the footer before the end magic."""
    pos = size - len(MAGIC) - FOOTER_SIZE
    if pos < len(MAGIC):
        raise RecordError("no room for a footer")
    op, length = _HEAD.unpack_from(buf, pos)
    if op != OP_FOOTER or length != 20:
        raise RecordError(f"no footer record at offset {pos}")
    return _FOOTER.unpack_from(buf, pos + 9)
