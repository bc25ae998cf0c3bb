"""Reading recorded MCAP files: every CRC the file carries is checked, the summary is
cross-checked against the records it points at, and whatever cannot be used is reported in
`Bag.integrity` (never silently skipped). A file that is not usable at all is a BagError.

A summary may leave out any of its optional parts (schemas and channels, statistics, chunk
indexes): that is not damage. A message stored twice (the same channel, log time, publish time
and bytes, as `cat a.mcap a.mcap` or a chunk written twice makes) is damage: it is used once."""

from __future__ import annotations

import copy
import os
import stat
import struct
import zlib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from . import records as rec
from .errors import BagError, TruncatedBag
from .integrity import Integrity
from .records import MAGIC, Channel, Frame, RecordError, Schema

_U64 = struct.Struct("<Q")
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
"""The start of a zstd frame: a message compressed on its own (rosbag2's and rosbags'
compression mode `message`); a CDR message starts with its encapsulation, 0x00 first."""
MAX_MESSAGE_BYTES = 1 << 28


@dataclass(frozen=True)
class TopicData:
    """The messages of one topic: log and publish times (ns) and the CDR buffers."""

    log_ns: np.ndarray
    publish_ns: np.ndarray
    data: list[bytes]

    def __len__(self) -> int:
        return len(self.data)


@dataclass(frozen=True)
class RawMessage:
    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


_Part = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[bytes]]
"""Messages of one topic from one chunk: channel ids, sequence numbers, log and publish times,
data."""


@dataclass(frozen=True)
class _Dropped:
    """A chunk that could not be used: its messages per channel by its message index (None if
    unknown), and the whole chunks found inside its span."""

    counts: dict[int, int] | None
    inner: list[Frame]


@dataclass(frozen=True)
class ChunkMessages:
    """The message records of one chunk: channel ids, sequence numbers, times and the data's
    [start, stop)."""

    cid: np.ndarray
    sequence: np.ndarray
    log_ns: np.ndarray
    publish_ns: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    others: list[Frame]
    """The chunk's records that are not messages (schemas, channels)."""


def chunk_messages(records: bytes) -> ChunkMessages:
    """One scan for the record boundaries of a chunk, then channel ids and times gathered with
    numpy; RecordError unless the records tile the chunk exactly."""
    unpack = _U64.unpack_from
    starts = []
    pos, end = 0, len(records)
    try:
        while pos < end:
            starts.append(pos)
            pos += 9 + unpack(records, pos + 1)[0]
    except struct.error:
        raise RecordError("a record header is cut off at the end of the chunk") from None
    if pos != end:
        raise RecordError("the chunk's records overrun the chunk")
    arr = np.frombuffer(records, np.uint8)
    start = np.asarray(starts, dtype=np.int64)
    nxt = np.append(start[1:], end)
    ops = arr[start] if len(start) else np.zeros(0, np.uint8)
    if np.any((ops == 0) | (ops > 0x0F)):
        raise RecordError("the chunk holds a record with an unknown opcode")
    msg = ops == rec.OP_MESSAGE
    body, stop = start[msg] + 9, nxt[msg]
    if np.any(stop - body < 22):
        raise RecordError("the chunk holds a message record too short for its header")
    cid = arr[body].astype(np.int64) | (arr[body + 1].astype(np.int64) << 8)
    seq = arr[body[:, None] + np.arange(2, 6)].copy().view("<u4")[:, 0].astype(np.int64)
    times = arr[body[:, None] + np.arange(6, 22)].copy().view("<u8")
    others = [Frame(int(a), int(ops[i]), int(a) + 9, int(b)) for i, (a, b) in
              enumerate(zip(start.tolist(), nxt.tolist())) if not msg[i]] if not msg.all() else []
    return ChunkMessages(cid, seq, times[:, 0].astype(np.int64), times[:, 1].astype(np.int64),
                         body + 22, stop, others)


def check_file(path: str | Path) -> Path:
    """The path of a complete MCAP file, or BagError saying why not (and pointing to recover)."""
    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise BagError(f"{path} is not a regular file")
        with path.open("rb") as fh:
            head = fh.read(8)
            fh.seek(max(0, st.st_size - 8))
            tail = fh.read(8)
    except OSError as exc:
        raise BagError(f"{path}: {exc.strerror}") from None
    if head != MAGIC:
        hint = (f"; if it is a damaged one, salvage it with: nhsmc recover {path} FIXED.mcap"
                if tail == MAGIC else "")
        raise BagError(f"{path} is not an MCAP file (no MCAP magic at the start){hint}")
    if st.st_size < 16 + 9 + rec.FOOTER_SIZE or tail != MAGIC:
        raise TruncatedBag(f"{path} is truncated, was not closed or is damaged at its end (no "
                       f"MCAP magic after a footer); salvage it with: nhsmc recover {path} "
                       "FIXED.mcap")
    return path


def read_file(path: Path) -> bytes:
    """The file's bytes, read into memory (not mapped: a file that shrinks under a mapping
    kills the reader with SIGBUS); BagError if it shrinks while it is read."""
    try:
        with path.open("rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            data = fh.read(size)
    except OSError as exc:
        raise BagError(f"{path}: {exc.strerror}") from None
    except MemoryError:
        raise BagError(f"{path}: {size} bytes do not fit in memory") from None
    if len(data) != size:
        raise BagError(f"{path} shrank from {size} to {len(data)} bytes while it was read "
                       "(is it being written or truncated?)")
    return data


def inflate(data: bytes) -> bytes:
    """A message's CDR bytes: as stored, or decompressed where the message is a zstd frame
    of its own; RecordError if such a frame does not decompress."""
    if data[:4] != ZSTD_MAGIC:
        return data
    return rec.decompress_frame(data, MAX_MESSAGE_BYTES)


def duplicates(cid: np.ndarray, seq: np.ndarray, log: np.ndarray, pub: np.ndarray,
               data: Sequence[bytes]) -> np.ndarray:
    """Which messages repeat an earlier one: the same channel, sequence number, log time,
    publish time and bytes (a boolean mask; the first of each stays False). A message sent
    again (a lockstep plant's state, under simulated time) has the same bytes and times, but
    the writer gave it the next sequence number."""
    out = np.zeros(len(log), dtype=bool)
    if len(log) < 2:
        return out
    order = np.lexsort((seq, pub, log, cid))
    key = np.stack([cid[order], log[order], pub[order], seq[order]])
    same = np.flatnonzero((key[:, 1:] == key[:, :-1]).all(axis=0))
    seen: dict[tuple[int, int, int, int], list[bytes]] = {}
    for j in np.unique(np.concatenate([same, same + 1])).tolist():
        i = int(order[j])
        k = (int(cid[i]), int(log[i]), int(pub[i]), int(seq[i]))
        earlier = seen.setdefault(k, [])
        if data[i] in earlier:
            out[i] = True
        else:
            earlier.append(data[i])
    return out


@dataclass
class Section:
    """What a walk of the data section found, record by record."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    chunks: list[Frame]
    message_indexes: dict[int, list[Frame]]
    messages: list[Frame]
    metadata: list[tuple[str, dict[str, str]]]
    data_end: Frame | None


def _adopt(sec: Section, f: Frame, buf) -> bool:
    """Whether `f` is a schema or channel record; if so it is added to `sec` (the first record
    of an id wins)."""
    if f.op == rec.OP_SCHEMA:
        schema = rec.parse_schema(f, buf)
        sec.schemas.setdefault(schema.id, schema)
    elif f.op == rec.OP_CHANNEL:
        channel = rec.parse_channel(f, buf)
        sec.channels.setdefault(channel.id, channel)
    else:
        return False
    return True


def walk(buf, start: int, stop: int, integrity: Integrity, where: str) -> Section:
    """Every record in [start, stop); after damage, on from the next plausible record (the
    skipped bytes are a problem)."""
    sec = Section({}, {}, [], {}, [], [], None)
    pos, last_chunk = start, None
    while pos < stop:
        try:
            f, note = rec.frame_checked(buf, pos, stop)
            if note:
                integrity.problem(f"{where}: {note}")
        except RecordError as exc:
            nxt = rec.resync(buf, pos, stop)
            to = nxt.offset if nxt is not None else stop
            integrity.problem(f"{where}: bytes {pos}-{to} skipped ({exc})")
            if nxt is None:
                break
            f = nxt
        pos = f.end
        try:
            if _adopt(sec, f, buf):
                pass
            elif f.op == rec.OP_CHUNK:
                sec.chunks.append(f)
                last_chunk = f.offset
            elif f.op == rec.OP_MESSAGE_INDEX and last_chunk is not None:
                sec.message_indexes.setdefault(last_chunk, []).append(f)
            elif f.op == rec.OP_MESSAGE:
                sec.messages.append(f)
            elif f.op == rec.OP_METADATA:
                sec.metadata.append(rec.parse_metadata(f, buf))
            elif f.op == rec.OP_DATA_END:
                sec.data_end = f
        except (RecordError, struct.error) as exc:
            integrity.problem(f"{where}: record 0x{f.op:02x} at offset {f.offset} is "
                              f"unreadable ({exc})")
    return sec


def embedded_chunks(buf, f: Frame, stop: int, sec: Section, integrity: Integrity,
                    known: set[int]) -> list[Frame]:
    """Whole chunks that start inside the span of the damaged chunk `f` (pages of a file moved
    by damage; they may end past it) and decompress and pass their CRC, other than those at
    the offsets `known`. The message index records after such a span are not `f`'s."""
    out: list[Frame] = []
    at = f.start
    while (m := rec.CANDIDATE.search(buf, at, min(f.end + 9, stop))) is not None:
        if m.start() >= f.end:
            break
        at = m.start() + 1
        if buf[m.start()] != rec.OP_CHUNK or m.start() in known:
            continue
        try:
            inner = rec.frame_at(buf, m.start(), stop)
            rec.chunk_records(rec.parse_chunk(inner, buf), inner.offset)
        except (RecordError, struct.error):
            continue
        out.append(inner)
        at = inner.end
    if out:
        sec.message_indexes.pop(f.offset, None)
        integrity.problem(f"{len(out)} whole chunk(s) found inside the damaged chunk at offset "
                          f"{f.offset} (first at {out[0].offset}): used")
    return out


def sort_chunks(buf, sec: Section, integrity: Integrity, stop: int
                ) -> tuple[list[Frame], list[tuple[Frame, str]]]:
    """The chunks of `sec` that decompress to their declared size and pass their CRC, and the
    others with the reason (whole chunks found inside a damaged one's span are added to
    `sec.chunks` and are good); schemas and channels written inside chunks (as mcap's C++
    writer, so rosbag2's, writes them) are added to `sec`."""
    good, bad = [], []
    pending = list(sec.chunks)
    while pending:
        f = pending.pop(0)
        try:
            records = rec.chunk_records(rec.parse_chunk(f, buf), f.offset)
            others = chunk_messages(records).others
        except (RecordError, struct.error) as exc:
            bad.append((f, str(exc)))
            inner = embedded_chunks(buf, f, stop, sec, integrity, {g.offset for g in sec.chunks})
            sec.chunks.extend(inner)
            pending.extend(inner)
            continue
        good.append(f)
        for o in others:
            try:
                _adopt(sec, o, records)
            except RecordError as exc:
                integrity.problem(f"chunk at offset {f.offset}: a record is unreadable ({exc})")
    return good, bad


def index_counts(buf, frames: list[Frame]) -> dict[int, int] | None:
    """Messages per channel by a chunk's message index records (None if they are unusable)."""
    if not frames:
        return None
    try:
        return dict(rec.parse_message_index(m, buf) for m in frames)
    except (RecordError, struct.error):
        return None


def lose_chunk(buf, f: Frame, index_frames: list[Frame], topic_name: Callable[[int], str],
               integrity: Integrity) -> dict[int, int] | None:
    """Count a dropped chunk's messages per topic from its message index records (else as an
    unknown number), over the time range its header states where it is readable; returns the
    counts per channel (None if unknown)."""
    t0: int | None = None
    t1: int | None = None
    try:
        h = rec.parse_chunk(f, buf)
        t0, t1 = h.start_ns, h.end_ns
    except (RecordError, struct.error):
        pass
    counts = index_counts(buf, index_frames)
    if not counts:
        integrity.lose("(unknown topics)", None, t0, t1)
        return None
    for cid, n in counts.items():
        integrity.lose(topic_name(cid), n, t0, t1)
    return counts


class Bag:
    """A complete MCAP recording: topics, types, and messages in log-time order. Damage that
    leaves the rest usable is described in `integrity`. A context manager: leaving it (or
    `close`) lets go of the file's bytes, after which reading its messages is a BagError."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_file(path)
        self.integrity = Integrity()
        self._buf = read_file(self.path)
        self.size = len(self._buf)
        if self._buf[:8] != MAGIC or self._buf[-8:] != MAGIC:
            check_file(self.path)  # it changed since: say how it is now
            raise BagError(f"{self.path} changed while it was read")
        self.profile = self._header()
        summary = self._summary()
        self.section = walk(self._buf, self._data_start, self._data_stop, self.integrity,
                            "data section")
        if summary is None or not summary.channels:  # they may be only inside the chunks
            sort_chunks(self._buf, self.section, self.integrity, self._data_stop)
        self._check_data_crc()
        self.schemas = {**self.section.schemas, **(summary.schemas if summary else {})}
        self.channels = {**self.section.channels, **(summary.channels if summary else {})}
        if summary is not None:
            self._cross_check(summary)
        self.statistics = summary.statistics if summary else None
        for c in self.channels.values():
            if c.schema_id and c.schema_id not in self.schemas:
                self.integrity.problem(f"topic {c.topic} refers to schema {c.schema_id}, which "
                                       "the file lacks")
        self.topics = {c.topic: self.schemas[c.schema_id].name if c.schema_id in self.schemas
                       else "" for c in self.channels.values()}
        self.message_count = self.statistics.message_count if self.statistics else 0
        self._opened = copy.deepcopy(self.integrity)
        self.closed = False

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Let go of the file's bytes (topics, channels and integrity stay readable)."""
        self._buf = b""
        self.closed = True

    def keep_integrity(self, found: Integrity) -> None:
        """Take `found` as what opening the file found (a salvaged copy's damage)."""
        self.integrity = found
        self._opened = copy.deepcopy(found)

    def _header(self) -> str:
        try:
            f = rec.frame_at(self._buf, 8, self.size)
            if f.op != rec.OP_HEADER:
                raise RecordError("no header record after the magic")
            self._data_start = f.end
            return rec.parse_header(f, self._buf)
        except RecordError as exc:
            self.integrity.problem(f"header: {exc}")
            self._data_start = 8
            return ""

    def _summary(self) -> "Summary | None":
        footer_pos = self.size - len(MAGIC) - rec.FOOTER_SIZE
        self._data_stop = footer_pos
        try:
            start, _offsets, crc = rec.parse_footer(self._buf, self.size)
        except RecordError as exc:
            self.integrity.problem(f"footer: {exc}; read from the data section")
            return None
        if start == 0:
            return None
        if not self._data_start <= start <= footer_pos:
            self.integrity.problem(f"footer: summary offset {start} is outside the file; read "
                                   "from the data section")
            return None
        if crc and zlib.crc32(memoryview(self._buf)[start:footer_pos + 9 + 16]) != crc:
            self.integrity.problem("the summary section fails its CRC; read from the data "
                                   "section")
            return None  # and the data section is read to the footer
        try:
            summary = Summary.parse(self._buf, start, footer_pos)
        except (RecordError, struct.error) as exc:
            self.integrity.problem(f"summary section unreadable ({exc}); read from the data "
                                   "section")
            return None
        self._data_stop = start
        return summary

    def _check_data_crc(self) -> None:
        end = self.section.data_end
        if end is None:
            self.integrity.problem("the data section has no data-end record")
            return
        try:
            crc = rec.parse_data_end(end, self._buf)
        except RecordError as exc:
            self.integrity.problem(f"data-end record unreadable ({exc})")
            return
        if crc and zlib.crc32(memoryview(self._buf)[:end.offset]) != crc:
            self.integrity.problem("the data section fails its CRC")

    def _cross_check(self, summary: "Summary") -> None:
        say = self.integrity.problem
        for kind, ours, theirs in (("schema", self.section.schemas, summary.schemas),
                                   ("channel", self.section.channels, summary.channels)):
            for key in ours.keys() & theirs.keys():
                if ours[key] != theirs[key]:
                    say(f"{kind} {key} differs between the data section and the summary")
            for key in ours.keys() - theirs.keys() if theirs else ():  # none: left out
                say(f"the summary lacks {kind} {key}")
        found = {f.offset: f for f in self.section.chunks}
        indexed = {ix.offset: ix for ix in summary.chunk_indexes}
        if (missing := sorted(found.keys() - indexed.keys())) and indexed:
            say(f"the summary's chunk index lacks {len(missing)} of {len(found)} chunk(s) "
                f"(first at offset {missing[0]}); they were read from the data section")
        if stray := sorted(indexed.keys() - found.keys()):
            say(f"{len(stray)} chunk index entr(y/ies) point where no chunk starts "
                f"(first: offset {stray[0]})")
        for offset in found.keys() & indexed.keys():
            ix, f = indexed[offset], found[offset]
            try:
                h = rec.parse_chunk(f, self._buf)
            except RecordError:
                continue
            if (ix.length != f.end - f.offset or ix.start_ns != h.start_ns
                    or ix.end_ns != h.end_ns or ix.compression != h.compression
                    or ix.compressed_size != len(h.data) or ix.size != h.size):
                say(f"the chunk index entry of the chunk at offset {offset} disagrees with it")

    def read(self, topics: Sequence[str] | None = None,
             progress: Callable[[float], None] | None = None) -> dict[str, TopicData]:
        """All messages of `topics` (default all) in bulk, from every chunk the data section
        holds, in log-time order per topic; `progress(done_fraction)` is called per chunk."""
        if self.closed:
            raise BagError(f"{self.path} is closed: its messages are no longer read")
        self.integrity = copy.deepcopy(self._opened)  # what this read finds, once
        wanted = set(self.topics) if topics is None else set(topics)
        topic_of = {cid: c.topic for cid, c in self.channels.items()}
        parts: dict[str, list[_Part]] = {t: [] for t in wanted}
        counted: dict[int, int] = {}
        dropped: dict[int, int] | None = {}
        chunks = list(self.section.chunks)
        known = {f.offset for f in chunks}
        n = 0
        while n < len(chunks):
            f = chunks[n]
            got = self._read_chunk(f, known)
            if not isinstance(got, _Dropped):
                self._take(*got, topic_of, wanted, parts, counted, f)
            else:
                lost, inner = got.counts, got.inner
                dropped = None if lost is None or dropped is None else {
                    c: dropped.get(c, 0) + lost.get(c, 0) for c in dropped.keys() | lost.keys()}
                chunks += inner
                known.update(g.offset for g in inner)
            n += 1
            if progress is not None:
                progress(n / len(chunks))
        for f in self.section.messages:
            self._loose_message(f, topic_of, wanted, parts, counted)
        if dropped is not None:
            self._check_counts({c: counted.get(c, 0) + dropped.get(c, 0)
                                for c in counted.keys() | dropped.keys()})
        return {t: self._topic_data(t, parts[t]) for t in wanted}

    def _topic_data(self, topic: str, got: list["_Part"]) -> TopicData:
        """One topic's messages in log-time order, each stored message used once, each
        compressed one decompressed."""
        empty = np.zeros(0, np.int64)
        cid, seq, log, pub = (np.concatenate([p[k] for p in got]) if got else empty
                              for k in range(4))
        data = [d for p in got for d in p[4]]
        twice = duplicates(cid, seq, log, pub, data)
        if twice.any():
            self.integrity.problem(f"{int(twice.sum())} {topic} message(s) are stored twice "
                                   "(the same channel, sequence, times and bytes): each is "
                                   "used once")
            keep = np.flatnonzero(~twice)
            log, pub, data = log[keep], pub[keep], [data[i] for i in keep.tolist()]
        if np.any(np.diff(log) < 0):
            order = np.argsort(log, kind="stable")
            log, pub, data = log[order], pub[order], [data[i] for i in order.tolist()]
        if any(d[:4] == ZSTD_MAGIC for d in data):
            data, log, pub = self._inflate(topic, data, log, pub)
        return TopicData(log, pub, data)

    def _inflate(self, topic: str, data: list[bytes], log: np.ndarray, pub: np.ndarray
                 ) -> tuple[list[bytes], np.ndarray, np.ndarray]:
        out, keep = [], []
        for i, d in enumerate(data):
            try:
                out.append(inflate(d))
                keep.append(i)
            except RecordError as exc:
                self.integrity.problem(f"{topic}: {exc}")
                self.integrity.lose(topic, 1, int(log[i]), int(log[i]))
        return out, log[keep], pub[keep]

    def _read_chunk(self, f: Frame, known: set[int]
                    ) -> tuple[rec.ChunkHeader, bytes, ChunkMessages] | "_Dropped":
        """The chunk's header, records and messages; for a dropped chunk, what it held per
        channel (None if unknown) and the whole chunks found inside its span."""
        try:
            header = rec.parse_chunk(f, self._buf)
            records = rec.chunk_records(header, f.offset)
            return header, records, chunk_messages(records)
        except (RecordError, struct.error) as exc:
            self.integrity.problem(f"chunk at offset {f.offset} dropped: {exc}")
            inner = embedded_chunks(self._buf, f, self._data_stop, self.section,
                                    self.integrity, known)
            return _Dropped(lose_chunk(self._buf, f, self.section.message_indexes.get(
                f.offset, []), self._topic_name, self.integrity), inner)

    def _index_counts(self, f: Frame) -> dict[int, int] | None:
        return index_counts(self._buf, self.section.message_indexes.get(f.offset, []))

    def _topic_name(self, cid: int) -> str:
        ch = self.channels.get(cid)
        return ch.topic if ch else f"(channel {cid})"

    def _take(self, header: rec.ChunkHeader, records: bytes, msgs: ChunkMessages,
              topic_of: dict[int, str], wanted: set[str], parts, counted: dict[int, int],
              f: Frame) -> None:
        cids, counts = np.unique(msgs.cid, return_counts=True)
        index = self._index_counts(f)
        if len(msgs.log_ns) and (msgs.log_ns.min() < header.start_ns
                                 or msgs.log_ns.max() > header.end_ns):
            self.integrity.problem(f"chunk at offset {f.offset}: its message times lie outside "
                                   "the range its header states")
        if index is not None and index != {c: n for c, n in zip(cids.tolist(), counts.tolist())
                                           if n}:
            self.integrity.problem(f"chunk at offset {f.offset}: its message index disagrees "
                                   "with its records")
        for cid, n in zip(cids.tolist(), counts.tolist()):
            counted[cid] = counted.get(cid, 0) + n
            sel = np.flatnonzero(msgs.cid == cid)
            if cid not in topic_of:
                self.integrity.problem(f"{n} message(s) on channel {cid}, which the file does "
                                       "not define")
                self.integrity.lose(f"(channel {cid})", n, int(msgs.log_ns[sel].min()),
                                    int(msgs.log_ns[sel].max()))
                continue
            topic = topic_of[cid]
            if topic not in wanted:
                continue
            b, e = msgs.start[sel].tolist(), msgs.stop[sel].tolist()
            parts[topic].append((msgs.cid[sel], msgs.sequence[sel], msgs.log_ns[sel],
                                 msgs.publish_ns[sel],
                                 [records[i:j] for i, j in zip(b, e)]))

    def _loose_message(self, f: Frame, topic_of, wanted, parts, counted) -> None:
        try:
            cid, seq, log, pub, data = rec.message_header(f, self._buf)
        except RecordError as exc:
            self.integrity.problem(str(exc))
            return
        counted[cid] = counted.get(cid, 0) + 1
        topic = topic_of.get(cid)
        if topic is None:
            self.integrity.problem(f"message on channel {cid}, which the file does not define")
            self.integrity.lose(f"(channel {cid})", 1, log, log)
        elif topic in wanted:
            parts[topic].append((np.array([cid], np.int64), np.array([seq], np.int64),
                                 np.array([log], np.int64), np.array([pub], np.int64),
                                 [bytes(self._buf[data:f.end])]))

    def _check_counts(self, counted: dict[int, int]) -> None:
        """The statistics against the messages found (and counted in dropped chunks)."""
        st = self.statistics
        if st is None:
            return
        if st.message_count != sum(counted.values()):
            self.integrity.problem(f"the statistics count {st.message_count} messages, the "
                                   f"chunks {sum(counted.values())}")
        for cid, n in st.channel_message_counts.items():
            if counted.get(cid, 0) != n:
                self.integrity.problem(f"the statistics count {n} messages on "
                                       f"{self._topic_name(cid)}, the chunks "
                                       f"{counted.get(cid, 0)}")

    def chunk_sizes(self) -> tuple[dict[str, int], int, int]:
        """Chunks per compression, and their compressed and uncompressed bytes, of the chunks
        whose header reads."""
        compression: Counter[str] = Counter()
        compressed = uncompressed = 0
        for f in self.section.chunks:
            try:
                h = rec.parse_chunk(f, self._buf)
            except RecordError:
                continue
            compression[h.compression or "none"] += 1
            compressed, uncompressed = compressed + len(h.data), uncompressed + h.size
        return dict(compression), compressed, uncompressed

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[RawMessage]:
        """Messages (optionally of some topics) in log-time order."""
        data = self.read(topics)
        merged = [(int(t), int(p), topic, d) for topic, td in data.items()
                  for t, p, d in zip(td.log_ns, td.publish_ns, td.data)]
        merged.sort(key=lambda m: m[0])
        for log, pub, topic, d in merged:
            yield RawMessage(topic, log, pub, d)


@dataclass
class Summary:
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    statistics: rec.Statistics | None
    chunk_indexes: list[rec.ChunkIndex]
    metadata_indexes: list[tuple[int, int]]

    @classmethod
    def parse(cls, buf, start: int, stop: int) -> "Summary":
        out = cls({}, {}, None, [], [])
        for f in rec.frames(buf, start, stop):
            if f.op == rec.OP_SCHEMA:
                s = rec.parse_schema(f, buf)
                out.schemas[s.id] = s
            elif f.op == rec.OP_CHANNEL:
                c = rec.parse_channel(f, buf)
                out.channels[c.id] = c
            elif f.op == rec.OP_STATISTICS:
                out.statistics = rec.parse_statistics(f, buf)
            elif f.op == rec.OP_CHUNK_INDEX:
                out.chunk_indexes.append(rec.parse_chunk_index(f, buf))
            elif f.op == rec.OP_METADATA_INDEX:
                out.metadata_indexes.append(rec.parse_metadata_index(f, buf))
            elif f.op not in (rec.OP_SUMMARY_OFFSET, rec.OP_ATTACHMENT_INDEX):
                raise RecordError(f"unexpected record 0x{f.op:02x} in the summary")
        return out


__all__ = ["Bag", "BagError", "RawMessage", "TopicData", "check_file", "chunk_messages",
           "walk"]
