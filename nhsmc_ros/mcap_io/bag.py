"""Reading recorded MCAP files: every CRC the file carries is checked, the summary is
cross-checked against the records it points at, and whatever cannot be used is reported in
`Bag.integrity` (never silently skipped). A file that is not usable at all is a BagError."""

from __future__ import annotations

import copy
import mmap
import stat
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from . import records as rec
from .errors import BagError
from .integrity import Integrity
from .records import MAGIC, Channel, Frame, RecordError, Schema

_U64 = struct.Struct("<Q")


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


@dataclass(frozen=True)
class ChunkMessages:
    """The message records of one chunk: channel ids, times and the data's [start, stop)."""

    cid: np.ndarray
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
    times = arr[body[:, None] + np.arange(6, 22)].copy().view("<u8")
    others = [Frame(int(a), int(ops[i]), int(a) + 9, int(b)) for i, (a, b) in
              enumerate(zip(start.tolist(), nxt.tolist())) if not msg[i]] if not msg.all() else []
    return ChunkMessages(cid, times[:, 0].astype(np.int64), times[:, 1].astype(np.int64),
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
        raise BagError(f"{path} is truncated, was not closed or is damaged at its end (no "
                       f"MCAP magic after a footer); salvage it with: nhsmc recover {path} "
                       "FIXED.mcap")
    return path


def map_file(path: Path):
    """The file's bytes, memory-mapped read-only."""
    try:
        with path.open("rb") as fh:
            return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError) as exc:
        raise BagError(f"{path}: {getattr(exc, 'strerror', None) or exc}") from None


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


def sort_chunks(buf, sec: Section, integrity: Integrity
                ) -> tuple[list[Frame], list[tuple[Frame, str]]]:
    """The chunks of `sec` that decompress to their declared size and pass their CRC, and the
    others with the reason; schemas and channels written inside chunks (as mcap's C++ writer,
    so rosbag2's, writes them) are added to `sec`."""
    good, bad = [], []
    for f in sec.chunks:
        try:
            records = rec.chunk_records(rec.parse_chunk(f, buf), f.offset)
            others = chunk_messages(records).others
        except (RecordError, struct.error) as exc:
            bad.append((f, str(exc)))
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
    leaves the rest usable is described in `integrity`."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_file(path)
        self.integrity = Integrity()
        self._buf = map_file(self.path)
        self.size = len(self._buf)
        self.profile = self._header()
        summary = self._summary()
        self.section = walk(self._buf, self._data_start, self._data_stop, self.integrity,
                            "data section")
        if summary is None:  # the schemas and channels may be only inside the chunks
            sort_chunks(self._buf, self.section, self.integrity)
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
        self._data_stop = start
        if crc and zlib.crc32(memoryview(self._buf)[start:footer_pos + 9 + 16]) != crc:
            self.integrity.problem("the summary section fails its CRC; read from the data "
                                   "section")
            return None
        try:
            return Summary.parse(self._buf, start, footer_pos)
        except (RecordError, struct.error) as exc:
            self.integrity.problem(f"summary section unreadable ({exc}); read from the data "
                                   "section")
            return None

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
            for key in ours.keys() - theirs.keys():
                say(f"the summary lacks {kind} {key}")
        found = {f.offset: f for f in self.section.chunks}
        indexed = {ix.offset: ix for ix in summary.chunk_indexes}
        if missing := sorted(found.keys() - indexed.keys()):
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
        self.integrity = copy.deepcopy(self._opened)  # what this read finds, once
        wanted = set(self.topics) if topics is None else set(topics)
        topic_of = {cid: c.topic for cid, c in self.channels.items()}
        parts: dict[str, list[tuple[np.ndarray, np.ndarray, list[bytes]]]] = {
            t: [] for t in wanted}
        counted: dict[int, int] = {}
        dropped: dict[int, int] | None = {}
        chunks = self.section.chunks
        for n, f in enumerate(chunks):
            got = self._read_chunk(f)
            if isinstance(got, tuple):
                self._take(*got, topic_of, wanted, parts, counted, f)
            else:
                lost = got
                dropped = None if lost is None or dropped is None else {
                    c: dropped.get(c, 0) + lost.get(c, 0) for c in dropped.keys() | lost.keys()}
            if progress is not None:
                progress((n + 1) / len(chunks))
        for f in self.section.messages:
            self._loose_message(f, topic_of, wanted, parts, counted)
        if dropped is not None:
            self._check_counts({c: counted.get(c, 0) + dropped.get(c, 0)
                                for c in counted.keys() | dropped.keys()})
        out = {}
        for t in wanted:
            got_parts = parts[t]
            log = np.concatenate([p[0] for p in got_parts]) if got_parts else np.zeros(0, np.int64)
            pub = np.concatenate([p[1] for p in got_parts]) if got_parts else np.zeros(0, np.int64)
            data = [d for p in got_parts for d in p[2]]
            if np.any(np.diff(log) < 0):
                order = np.argsort(log, kind="stable")
                log, pub, data = log[order], pub[order], [data[i] for i in order.tolist()]
            out[t] = TopicData(log, pub, data)
        return out

    def _read_chunk(self, f: Frame
                    ) -> tuple[rec.ChunkHeader, bytes, ChunkMessages] | dict[int, int] | None:
        """The chunk's header, records and messages; for a dropped chunk, what it held per
        channel (None if unknown)."""
        try:
            header = rec.parse_chunk(f, self._buf)
            records = rec.chunk_records(header, f.offset)
            return header, records, chunk_messages(records)
        except (RecordError, struct.error) as exc:
            self.integrity.problem(f"chunk at offset {f.offset} dropped: {exc}")
            return lose_chunk(self._buf, f, self.section.message_indexes.get(f.offset, []),
                              self._topic_name, self.integrity)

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
            parts[topic].append((msgs.log_ns[sel], msgs.publish_ns[sel],
                                 [records[i:j] for i, j in zip(b, e)]))

    def _loose_message(self, f: Frame, topic_of, wanted, parts, counted) -> None:
        try:
            cid, log, pub, data = rec.message_header(f, self._buf)
        except RecordError as exc:
            self.integrity.problem(str(exc))
            return
        counted[cid] = counted.get(cid, 0) + 1
        topic = topic_of.get(cid)
        if topic is None:
            self.integrity.problem(f"message on channel {cid}, which the file does not define")
            self.integrity.lose(f"(channel {cid})", 1, log, log)
        elif topic in wanted:
            parts[topic].append((np.array([log], np.int64), np.array([pub], np.int64),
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

    @classmethod
    def parse(cls, buf, start: int, stop: int) -> "Summary":
        out = cls({}, {}, None, [])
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
            elif f.op not in (rec.OP_METADATA_INDEX, rec.OP_SUMMARY_OFFSET,
                              rec.OP_ATTACHMENT_INDEX):
                raise RecordError(f"unexpected record 0x{f.op:02x} in the summary")
        return out


__all__ = ["Bag", "BagError", "RawMessage", "TopicData", "check_file", "chunk_messages",
           "walk"]
