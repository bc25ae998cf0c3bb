"""Reading recorded MCAP files, with one clear error for files that are not usable."""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from .errors import BagError

MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class TopicData:
    """The messages of one topic: log and publish times (ns) and the CDR buffers."""

    log_ns: np.ndarray
    publish_ns: np.ndarray
    data: list[bytes]

    def __len__(self) -> int:
        return len(self.data)


_U64 = struct.Struct("<Q")
_MSG_HEAD = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_OP_MESSAGE, _OP_CHUNK = 0x05, 0x06


def _chunk_records(fh, offset: int, length: int) -> bytes:
    """The decompressed, CRC-checked records of the chunk record at `offset`."""
    fh.seek(offset)
    raw = fh.read(length)
    if len(raw) < length or raw[0] != _OP_CHUNK:
        raise ValueError(f"no chunk record at offset {offset}")
    _start, _end, size, crc = _CHUNK_HEAD.unpack_from(raw, 9)
    p = 9 + _CHUNK_HEAD.size
    (clen,) = struct.unpack_from("<I", raw, p)
    compression = raw[p + 4:p + 4 + clen].decode()
    p += 4 + clen
    (rlen,) = _U64.unpack_from(raw, p)
    data = raw[p + 8:p + 8 + rlen]
    if compression == "zstd":
        records = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    elif compression == "lz4":
        import lz4.frame

        records = lz4.frame.decompress(data)
    elif compression == "":
        records = bytes(data)
    else:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    if len(records) != size or (crc and zlib.crc32(records) != crc):
        raise ValueError(f"chunk at offset {offset} fails its CRC")
    return records


def _chunk_messages(records: bytes, ids: dict[int, str]
                    ) -> dict[int, tuple[np.ndarray, np.ndarray, list[bytes]]]:
    """Message records of wanted channels in a chunk: one scan for the record boundaries, then
    channel ids and times gathered with numpy."""
    unpack = _U64.unpack_from
    starts = []
    pos, end = 0, len(records)
    while pos < end:
        starts.append(pos)
        pos += 9 + unpack(records, pos + 1)[0]
    if pos != end:
        raise ValueError("chunk records overrun the chunk")
    arr = np.frombuffer(records, np.uint8)
    start = np.asarray(starts, dtype=np.int64)
    nxt = np.append(start[1:], end)
    msg = arr[start] == _OP_MESSAGE
    body = start[msg] + 9
    stop = nxt[msg]
    cid = arr[body].astype(np.int64) | (arr[body + 1].astype(np.int64) << 8)
    times = arr[body[:, None] + np.arange(6, 22)].copy().view("<i8")
    out = {}
    for c in ids:
        sel = np.flatnonzero(cid == c)
        if sel.size:
            b, e = (body[sel] + 22).tolist(), stop[sel].tolist()
            out[c] = (times[sel, 0], times[sel, 1], [records[i:j] for i, j in zip(b, e)])
    return out


@dataclass(frozen=True)
class RawMessage:
    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def check_file(path: str | Path) -> Path:
    """The path of a complete MCAP file, or BagError saying why not (and pointing to recover)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as fh:
            head = fh.read(8)
            fh.seek(max(0, size - 8))
            tail = fh.read(8)
    except OSError as exc:
        raise BagError(f"{path}: {exc.strerror}") from None
    if head != MAGIC:
        raise BagError(f"{path} is not an MCAP file (no MCAP magic at the start)")
    if size < 16 or tail != MAGIC:
        raise BagError(f"{path} is truncated or was not closed (no MCAP footer); "
                       f"salvage it with: nhsmc recover {path} FIXED.mcap")
    return path


class Bag:
    """A complete MCAP recording: topics, types, and messages in log-time order."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_file(path)
        self.size = os.path.getsize(self.path)
        try:
            with self.path.open("rb") as fh:
                reader = make_reader(fh)
                self.summary = reader.get_summary()
                header = reader.get_header()
        except (McapError, struct.error, ValueError, EOFError) as exc:
            raise BagError(f"{self.path} is corrupt ({exc}); try: nhsmc recover {self.path} "
                           "FIXED.mcap") from None
        if self.summary is None:
            raise BagError(f"{self.path} has no summary section; salvage it with: "
                           f"nhsmc recover {self.path} FIXED.mcap")
        self.profile = header.profile
        self.channels = dict(self.summary.channels)
        self.schemas = dict(self.summary.schemas)
        self.topics = {c.topic: self.schemas[c.schema_id].name if c.schema_id in self.schemas
                       else "" for c in self.channels.values()}
        stats = self.summary.statistics
        self.message_count = stats.message_count if stats else 0

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[RawMessage]:
        """Messages (optionally of some topics) in log-time order."""
        try:
            with self.path.open("rb") as fh:
                reader = make_reader(fh, validate_crcs=True)
                for _, channel, msg in reader.iter_messages(
                        topics=None if topics is None else list(topics), log_time_order=True):
                    yield RawMessage(channel.topic, msg.log_time, msg.publish_time, msg.data)
        except (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError) as exc:
            raise BagError(f"{self.path} is corrupt while reading messages ({exc}); try: "
                           f"nhsmc recover {self.path} FIXED.mcap") from None

    def read(self, topics: Sequence[str], progress=None) -> dict[str, TopicData]:
        """All messages of `topics` in bulk, straight from the chunks (indexed, zstd/lz4/none),
        in log-time order per topic; `progress(done_fraction)` is called per chunk."""
        ids = {cid: c.topic for cid, c in self.channels.items() if c.topic in set(topics)}
        logs: dict[str, list[np.ndarray]] = {t: [] for t in topics}
        pubs: dict[str, list[np.ndarray]] = {t: [] for t in topics}
        datas: dict[str, list[bytes]] = {t: [] for t in topics}
        chunks = sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        try:
            with self.path.open("rb") as fh:
                for n, index in enumerate(chunks):
                    if not any(cid in ids for cid in index.message_index_offsets):
                        continue
                    records = _chunk_records(fh, index.chunk_start_offset, index.chunk_length)
                    for cid, (log, pub, data) in _chunk_messages(records, ids).items():
                        logs[ids[cid]].append(log)
                        pubs[ids[cid]].append(pub)
                        datas[ids[cid]].extend(data)
                    if progress is not None:
                        progress((n + 1) / len(chunks))
        except (struct.error, zstandard.ZstdError, ValueError, EOFError, IndexError) as exc:
            raise BagError(f"{self.path} is corrupt while reading chunks ({exc}); try: "
                           f"nhsmc recover {self.path} FIXED.mcap") from None
        out = {}
        for t in topics:
            log = np.concatenate(logs[t]) if logs[t] else np.zeros(0, np.int64)
            pub = np.concatenate(pubs[t]) if pubs[t] else np.zeros(0, np.int64)
            data = datas[t]
            if np.any(np.diff(log) < 0):
                order = np.argsort(log, kind="stable")
                log, pub, data = log[order], pub[order], [data[i] for i in order.tolist()]
            out[t] = TopicData(log, pub, data)
        return out


def stream_records(path: str | Path) -> Iterator[object]:
    """Every complete record of a possibly truncated MCAP file, chunks expanded, in file order;
    stops quietly at the first incomplete or corrupt record."""
    with Path(path).open("rb") as fh:
        reader = StreamReader(fh, skip_magic=False, validate_crcs=True)
        try:
            for record in reader.records:
                yield record
        except (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError):
            return


__all__ = ["Bag", "BagError", "RawMessage", "check_file", "stream_records"]
