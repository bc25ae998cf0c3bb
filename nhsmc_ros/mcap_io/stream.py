"""A whole recording read chunk by chunk from the file, in bounded memory: messages in
log-time order in batches, as `Bag.read` gives them (per topic, ties in file order, each
message once).

It streams only a file it can show to be whole as it goes: every record framed as its fields
say, the summary readable and equal to the data section's records (schemas, channels, the
chunk index, the statistics), every chunk passing its CRC and holding its message index's
messages within its stated times, no message stored twice, the data section's CRC. Anything
else, at any point, is `NotWhole`: the caller then reads the file with `Bag`, which says what
is wrong and uses what is intact (in memory)."""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, Iterator, Sequence

import numpy as np

from . import records as rec
from .bag import (ZSTD_MAGIC, Summary, TopicData, check_file, chunk_messages, duplicates,
                  inflate)
from .errors import BagError
from .records import MAGIC, Channel, RecordError, Schema

_HEAD = struct.Struct("<BQ")
_CHUNK_FIXED = struct.Struct("<QQQI")
LAST = (1 << 63) - 1
NO_SUMMARY = "the file has no summary section"


class NotWhole(Exception):
    """The file cannot be shown to be whole by streaming it: read it with `Bag`."""


def pread(fh: BinaryIO, offset: int, n: int) -> bytes:
    """`n` bytes at `offset`; BagError if the file is shorter now."""
    data = os.pread(fh.fileno(), n, offset)
    if len(data) != n:
        raise BagError(f"{fh.name} shrank while it was read (is it being written or truncated?)")
    return data


@dataclass(frozen=True)
class Tail:
    """The header's profile and the summary section, read from the two ends of the file."""

    profile: str
    data_start: int
    summary_start: int
    summary: Summary


def read_tail(fh: BinaryIO, size: int) -> Tail | str:
    """The file's header and summary, or why they cannot be used."""
    foot = pread(fh, size - 2 * len(MAGIC) - rec.FOOTER_SIZE,
                 2 * len(MAGIC) + rec.FOOTER_SIZE)
    try:
        start, _offsets, crc = rec.parse_footer(foot, len(foot))
        op, length = _HEAD.unpack(pread(fh, len(MAGIC), 9))
        if op != rec.OP_HEADER or length > size - 2 * len(MAGIC) - 9:
            raise RecordError("no header record after the magic")
        header = pread(fh, len(MAGIC), 9 + length)
        profile = rec.parse_header(rec.frame_at(header, 0, len(header)), header)
    except RecordError as exc:
        return f"no usable header or footer ({exc})"
    footer_pos = size - len(MAGIC) - rec.FOOTER_SIZE
    data_start = len(MAGIC) + 9 + length
    if start == 0:
        return NO_SUMMARY
    if not data_start <= start <= footer_pos:
        return f"footer: summary offset {start} is outside the file"
    tail = pread(fh, start, size - start)
    if crc and zlib.crc32(tail[:footer_pos - start + 9 + 16]) != crc:
        return "the summary section fails its CRC"
    try:
        summary = Summary.parse(tail, 0, footer_pos - start)
    except (RecordError, struct.error) as exc:
        return f"summary section unreadable ({exc})"
    return Tail(profile, data_start, start, summary)


@dataclass(frozen=True)
class _Record:
    offset: int
    op: int
    length: int
    start_ns: int = 0
    """A chunk's stated start."""


class ChunkStream:
    """The whole file at `path`, its records framed (no chunk read yet); NotWhole if it
    cannot be streamed, BagError if it is no recording."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_file(path)
        self._fh = self.path.open("rb")
        try:
            self._open()
        except BaseException:
            self._fh.close()
            raise

    def _open(self) -> None:
        fh = self._fh
        self.size = os.fstat(fh.fileno()).st_size
        tail = read_tail(fh, self.size)
        if isinstance(tail, str):
            raise NotWhole(tail)
        summary = tail.summary
        if summary.statistics is None or not summary.channels or not summary.chunk_indexes:
            raise NotWhole("the summary lacks statistics, channels or a chunk index")
        self.profile, self.statistics = tail.profile, summary.statistics
        self.schemas: dict[int, Schema] = dict(summary.schemas)
        self.channels: dict[int, Channel] = dict(summary.channels)
        self.metadata: list[tuple[str, dict[str, str]]] = []
        self._records: list[_Record] = []
        self._data_end: int | None = None
        self._walk(tail.data_start, tail.summary_start)
        self._indexes = summary.chunk_indexes
        indexed = {(i.offset, i.length, i.start_ns, i.end_ns, i.compression, i.compressed_size,
                    i.size)
                   for i in summary.chunk_indexes}
        if indexed != self._chunk_keys or len(indexed) != len(summary.chunk_indexes):
            raise NotWhole("the chunk index is not the data section's chunks")
        for c in self.channels.values():
            if c.schema_id and c.schema_id not in self.schemas:
                raise NotWhole(f"topic {c.topic} refers to a schema the file lacks")
        self.topics = {c.topic: self.schemas[c.schema_id].name if c.schema_id in self.schemas
                       else "" for c in self.channels.values()}

    def _walk(self, pos: int, stop: int) -> None:
        """Frame every record of the data section strictly, reading all but chunk bodies."""
        fh, keys = self._fh, set()
        while pos < stop:
            if stop - pos < 9:
                raise NotWhole(f"{stop - pos} stray bytes at offset {pos}")
            op, length = _HEAD.unpack(pread(fh, pos, 9))
            end = pos + 9 + length
            if op not in rec.OPCODES or end > stop:
                raise NotWhole(f"no record at offset {pos}")
            if op == rec.OP_CHUNK:
                fixed = pread(fh, pos + 9, min(length, _CHUNK_FIXED.size + 4))
                start_ns, end_ns, size, _crc = _CHUNK_FIXED.unpack_from(fixed)
                (n,) = struct.unpack_from("<I", fixed, _CHUNK_FIXED.size)
                head = pread(fh, pos + 9, min(length, _CHUNK_FIXED.size + 4 + n + 8))
                body = _CHUNK_FIXED.size + 4 + n
                if len(head) < body + 8:
                    raise NotWhole(f"chunk at offset {pos} is cut off")
                (stored,) = struct.unpack_from("<Q", head, body)
                if body + 8 + stored != length:
                    raise NotWhole(f"the chunk at offset {pos} is not as long as its fields say")
                compression = head[_CHUNK_FIXED.size + 4:body].decode(errors="replace")
                keys.add((pos, 9 + length, start_ns, end_ns, compression, stored, size))
                self._records.append(_Record(pos, op, length, start_ns))
            else:
                buf = pread(fh, pos, 9 + length)
                implied = rec.implied_end(buf, 0, len(buf))
                if implied is not None and implied != len(buf):
                    raise NotWhole(f"the record at offset {pos} is not as long as its fields say")
                try:
                    f = rec.frame_at(buf, 0, len(buf))
                    if op == rec.OP_SCHEMA:
                        s = rec.parse_schema(f, buf)
                        if self.schemas.get(s.id, s) != s:
                            raise NotWhole(f"schema {s.id} differs from the summary's")
                    elif op == rec.OP_CHANNEL:
                        c = rec.parse_channel(f, buf)
                        if self.channels.get(c.id, c) != c:
                            raise NotWhole(f"channel {c.id} differs from the summary's")
                        if c.id not in self.channels:
                            raise NotWhole(f"the summary lacks channel {c.id}")
                    elif op == rec.OP_METADATA:
                        self.metadata.append(rec.parse_metadata(f, buf))
                    elif op == rec.OP_MESSAGE:
                        raise NotWhole("a message outside the chunks")
                    elif op == rec.OP_DATA_END:
                        self._data_end = pos
                        self._data_crc = rec.parse_data_end(f, buf)
                except (RecordError, struct.error) as exc:
                    raise NotWhole(f"record at offset {pos} is unreadable ({exc})") from None
                self._records.append(_Record(pos, op, length))
            pos = end
        if self._data_end is None:
            raise NotWhole("the data section has no data-end record")
        self._chunk_keys = keys

    def topic_messages(self, topics: Sequence[str]) -> dict[str, TopicData]:
        """All messages of a few small `topics` (a configuration), from the chunks the chunk
        index says hold them; NotWhole as `batches` would say it."""
        cids = {cid for cid, c in self.channels.items() if c.topic in topics}
        held = {i.offset for i in self._indexes if cids & set(i.message_index_offsets)
                or not i.message_index_offsets}
        topic_of = {cid: c.topic for cid, c in self.channels.items()}
        pending: dict[str, list] = {t: [] for t in topics}
        for r in self._records:
            if r.op == rec.OP_CHUNK and r.offset in held:
                self._take(pread(self._fh, r.offset, 9 + r.length), r, topic_of, set(topics),
                           pending, {})
        return self._emit(pending, LAST)

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> "ChunkStream":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def first_chunk_ns(self) -> int:
        """The earliest log time a chunk of this file states (LAST: none)."""
        return min((r.start_ns for r in self._records if r.op == rec.OP_CHUNK), default=LAST)

    def batches(self, topics: Sequence[str] | None = None,
                progress: Callable[[float], None] | None = None, after: int = LAST,
                pending: dict[str, list] | None = None) -> Iterator[dict[str, TopicData]]:
        """The messages of `topics` (default all) in log-time order, in batches, each after
        its chunk (a message waits until no chunk still to be read can hold an earlier one);
        NotWhole as soon as the file is found not to be whole (at the latest after the last
        batch). A file followed by others of one recording: `after`, the earliest log time
        of those, and `pending`, the messages still waiting, carried from file to file."""
        wanted = set(self.topics) if topics is None else set(topics)
        topic_of = {cid: c.topic for cid, c in self.channels.items()}
        chunks = [r for r in self._records if r.op == rec.OP_CHUNK]
        bounds, first = [0] * len(chunks), after
        for k in range(len(chunks) - 1, -1, -1):
            bounds[k], first = first, min(first, chunks[k].start_ns)
        if pending is None:
            pending = {}
        for t in wanted:
            pending.setdefault(t, [])
        counted: dict[int, int] = {}
        crc = zlib.crc32(pread(self._fh, 0, self._records[0].offset if self._records else 0))
        done = 0
        for r in self._records:
            raw = pread(self._fh, r.offset, 9 + r.length)
            if r.offset < (self._data_end or 0):
                crc = zlib.crc32(raw, crc)
            if r.op != rec.OP_CHUNK:
                continue
            self._take(raw, r, topic_of, wanted, pending, counted)
            done += 1
            yield self._emit(pending, bounds[done - 1])
            if progress is not None:
                progress(done / len(chunks))
        if self._data_crc and crc != self._data_crc:
            raise NotWhole("the data section fails its CRC")
        st = self.statistics
        if st.message_count != sum(counted.values()) or any(
                counted.get(c, 0) != n for c, n in st.channel_message_counts.items()):
            raise NotWhole("the statistics do not count the messages the chunks hold")

    def _take(self, raw: bytes, r: _Record, topic_of: dict[int, str], wanted: set[str],
              pending: dict[str, list], counted: dict[int, int]) -> None:
        try:
            f = rec.frame_at(raw, 0, len(raw))
            header = rec.parse_chunk(f, raw)
            records = rec.chunk_records(header, r.offset)
            msgs = chunk_messages(records)
        except (RecordError, struct.error) as exc:
            raise NotWhole(f"chunk at offset {r.offset}: {exc}") from None
        if len(msgs.log_ns) and (msgs.log_ns.min() < header.start_ns
                                 or msgs.log_ns.max() > header.end_ns):
            raise NotWhole(f"chunk at offset {r.offset}: message times outside its range")
        cids, counts = np.unique(msgs.cid, return_counts=True)
        for cid, n in zip(cids.tolist(), counts.tolist()):
            counted[cid] = counted.get(cid, 0) + n
            topic = topic_of.get(cid)
            if topic is None:
                raise NotWhole(f"messages on channel {cid}, which the file does not define")
            if topic not in wanted:
                continue
            sel = np.flatnonzero(msgs.cid == cid)
            b, e = msgs.start[sel].tolist(), msgs.stop[sel].tolist()
            pending[topic].append((msgs.cid[sel], msgs.sequence[sel], msgs.log_ns[sel],
                                   msgs.publish_ns[sel], [records[i:j] for i, j in zip(b, e)]))

    @staticmethod
    def _emit(pending: dict[str, list], bound: int) -> dict[str, TopicData]:
        """Per topic, the pending messages logged before `bound` in log-time order (ties in
        file order); the rest stay pending, in that order."""
        out = {}
        for topic, parts in pending.items():
            if not parts:
                out[topic] = TopicData(np.zeros(0, np.int64), np.zeros(0, np.int64), [])
                continue
            cid, seq, log, pub = (np.concatenate([p[k] for p in parts]) for k in range(4))
            data = [d for p in parts for d in p[4]]
            order = np.argsort(log, kind="stable")
            ready = int(np.searchsorted(log[order], bound, side="left"))
            now, rest = order[:ready], order[ready:]
            if len(rest):
                pending[topic] = [(cid[rest], seq[rest], log[rest], pub[rest],
                                   [data[i] for i in rest.tolist()])]
            else:
                pending[topic] = []
            c, lg = cid[now], log[now]
            batch = [data[i] for i in now.tolist()]
            if duplicates(c, seq[now], lg, pub[now], batch).any():
                raise NotWhole(f"{topic}: a message is stored twice")
            if any(d[:4] == ZSTD_MAGIC for d in batch):
                try:
                    batch = [inflate(d) for d in batch]
                except RecordError as exc:
                    raise NotWhole(f"{topic}: {exc}") from None
            out[topic] = TopicData(lg, pub[now], batch)
        return out


__all__ = ["LAST", "ChunkStream", "NotWhole", "Tail", "pread", "read_tail"]
