"""What a recording holds, as `ros2 bag info` and `mcap info` say it: from the summary section
alone (the footer and the summary, read from the end of the file: fast at any length), or from
the data, checked record by record against the summary (`verify`). A file whose summary is
missing or damaged is read from its data; a truncated one from its intact part, as `recover`
keeps it."""

from __future__ import annotations

import os
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Callable

from . import records as rec
from .bag import Summary, check_file
from .errors import BagError
from .integrity import Integrity
from .records import RecordError
from .recover import open_salvaged
from .stream import NO_SUMMARY, pread, read_tail

MAX_METADATA_BYTES = 1 << 24
"""Metadata records read from the summary's index at most (16 MiB in all)."""


@dataclass
class TopicInfo:
    topic: str
    types: list[str]
    messages: int
    bytes: int | None = None
    """The stored size of its messages' data (from the data only)."""
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class BagInfo:
    """One file: `checked` says what the figures come from ("summary", "data": the summary was
    unusable, "verified": the data checked against the summary)."""

    path: str
    size: int
    profile: str
    checked: str
    start_ns: int | None
    end_ns: int | None
    messages: int
    chunks: int
    compression: dict[str, int]
    compressed_bytes: int | None
    uncompressed_bytes: int | None
    topics: list[TopicInfo]
    metadata: list[tuple[str, dict[str, str]]]
    integrity: Integrity = field(default_factory=Integrity)
    note: str = ""
    """Why the data was read without the summary's figures, where it was."""

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9

    def rate_hz(self, topic: TopicInfo) -> float | None:
        """Messages per second over the recording's duration (as `mcap info` gives it)."""
        return topic.messages / self.duration_s if self.duration_s > 0 else None

    def as_dict(self) -> dict[str, Any]:
        return {
            "path": self.path, "size_bytes": self.size, "profile": self.profile,
            "checked": self.checked, "note": self.note or None,
            "whole": self.integrity.whole,
            "start_ns": self.start_ns, "end_ns": self.end_ns, "duration_s": self.duration_s,
            "messages": self.messages, "chunks": self.chunks, "compression": self.compression,
            "compressed_bytes": self.compressed_bytes,
            "uncompressed_bytes": self.uncompressed_bytes,
            "topics": [{"topic": t.topic, "type": ", ".join(t.types) or None,
                        "messages": t.messages, "rate_hz": self.rate_hz(t), "bytes": t.bytes,
                        "first_ns": t.first_ns, "last_ns": t.last_ns} for t in self.topics],
            "damage": self.integrity.as_dict(),
        }


def bag_info(path: str | Path, verify: bool = False,
             progress: Callable[[float], None] | None = None) -> BagInfo:
    """The file's info from its summary; from its data when `verify`, or when the summary is
    missing or damaged (BagError: not a recording that can be read at all)."""
    try:
        path = check_file(path)
        summary = _from_summary(path)
    except BagError:  # a truncated file: its intact part, below (or the error)
        summary = _Unusable("", damage=False)
    if isinstance(summary, BagInfo) and not verify:
        return summary
    found = _from_data(path, progress)
    if isinstance(summary, BagInfo):
        _compare(summary, found)
    else:
        found.note = summary.why
        if summary.damage:
            found.integrity.problem(summary.why)
    return found


@dataclass(frozen=True)
class _Unusable:
    """Why the summary's figures cannot be used: a valid file may lack them (`damage` False);
    a summary that fails its CRC is damage."""

    why: str
    damage: bool = True


def _from_summary(path: Path) -> BagInfo | _Unusable:
    """The info the summary section gives, or why it cannot be used."""
    with path.open("rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        tail = read_tail(fh, size)
        if isinstance(tail, str):
            return _Unusable(tail, damage=tail != NO_SUMMARY)
        summary, data_start, start, profile = (tail.summary, tail.data_start,
                                               tail.summary_start, tail.profile)
        try:
            metadata = _metadata(fh, summary, data_start, start)
        except (RecordError, struct.error) as exc:
            return _Unusable(f"summary section unreadable ({exc})")
    stats = summary.statistics
    if stats is None:
        return _Unusable("the summary holds no statistics", damage=False)
    if set(stats.channel_message_counts) - set(summary.channels):
        return _Unusable("the summary lacks channels the statistics count (a writer may keep "
                         "them in the chunks)", damage=False)
    integrity = Integrity()
    _check_summary(summary, data_start, start, integrity)
    ix = summary.chunk_indexes
    return BagInfo(
        str(path), size, profile, "summary",
        stats.start_ns if stats.message_count else None,
        stats.end_ns if stats.message_count else None,
        stats.message_count, stats.chunk_count, dict(Counter(i.compression or "none"
                                                             for i in ix)),
        sum(i.compressed_size for i in ix) if ix else None,
        sum(i.size for i in ix) if ix else None,
        _topics(summary, stats),
        metadata, integrity)


def _topics(summary: Summary, stats: rec.Statistics) -> list[TopicInfo]:
    by_topic: dict[str, TopicInfo] = {}
    for cid, channel in sorted(summary.channels.items()):
        t = by_topic.setdefault(channel.topic, TopicInfo(channel.topic, [], 0))
        schema = summary.schemas.get(channel.schema_id)
        name = schema.name if schema is not None else ""
        if name and name not in t.types:
            t.types.append(name)
        t.messages += stats.channel_message_counts.get(cid, 0)
    return sorted(by_topic.values(), key=lambda t: t.topic)


def _metadata(fh: BinaryIO, summary: Summary, data_start: int, data_stop: int
              ) -> list[tuple[str, dict[str, str]]]:
    out, total = [], 0
    for offset, length in summary.metadata_indexes:
        total += length
        if not data_start <= offset <= offset + length <= data_stop or total > MAX_METADATA_BYTES:
            raise RecordError(f"a metadata index entry points outside the data (offset {offset})")
        buf = pread(fh, offset, length)
        f = rec.frame_at(buf, 0, len(buf))
        if f.op != rec.OP_METADATA:
            raise RecordError(f"no metadata record at offset {offset}")
        out.append(rec.parse_metadata(f, buf))
    return out


def _check_summary(summary: Summary, data_start: int, data_stop: int,
                   integrity: Integrity) -> None:
    """What the summary says of itself that cannot be true (the data is not read)."""
    stats = summary.statistics
    assert stats is not None
    say = integrity.problem
    if sum(stats.channel_message_counts.values()) != stats.message_count \
            and stats.channel_message_counts:
        say(f"the statistics count {stats.message_count} messages, their channels "
            f"{sum(stats.channel_message_counts.values())}")
    if summary.chunk_indexes and len(summary.chunk_indexes) != stats.chunk_count:
        say(f"the statistics count {stats.chunk_count} chunks, the chunk index "
            f"{len(summary.chunk_indexes)}")
    end = data_start
    for ix in sorted(summary.chunk_indexes, key=lambda i: i.offset):
        if ix.offset < end or ix.offset + ix.length > data_stop:
            say(f"the chunk index entry at offset {ix.offset} overlaps another or lies outside "
                "the data section")
            break
        end = ix.offset + ix.length


def _from_data(path: str | Path, progress: Callable[[float], None] | None) -> BagInfo:
    with open_salvaged(path) as bag:
        data = bag.read(None, progress)
        compression, compressed, uncompressed = bag.chunk_sizes()
        metadata = list(bag.section.metadata)
    topics, first, last = [], None, None
    for topic in sorted(data):
        td = data[topic]
        info = TopicInfo(topic, [bag.topics[topic]] if bag.topics.get(topic) else [], len(td),
                         sum(len(d) for d in td.data))
        if len(td):
            info.first_ns, info.last_ns = int(td.log_ns[0]), int(td.log_ns[-1])
            first = info.first_ns if first is None else min(first, info.first_ns)
            last = info.last_ns if last is None else max(last, info.last_ns)
        topics.append(info)
    return BagInfo(str(bag.path), os.stat(path).st_size, bag.profile, "data", first, last,
                   sum(t.messages for t in topics), sum(compression.values()), compression,
                   compressed, uncompressed, topics, metadata, bag.integrity)


def _compare(summary: BagInfo, found: BagInfo) -> None:
    """The data's figures against the summary's: each difference is a problem of the file."""
    found.checked = "verified"
    say = found.integrity.problem
    for problem in summary.integrity.problems:
        say(problem)
    said = {t.topic: t.messages for t in summary.topics}
    held = {t.topic: t.messages for t in found.topics}
    for topic in sorted(said.keys() | held.keys()):
        if said.get(topic, 0) != held.get(topic, 0):
            say(f"{topic}: the summary counts {said.get(topic, 0)} messages, the data holds "
                f"{held.get(topic, 0)}")
    if found.messages and (summary.start_ns, summary.end_ns) != (found.start_ns, found.end_ns):
        say(f"the summary's time range [{summary.start_ns}, {summary.end_ns}] is not the "
            f"data's [{found.start_ns}, {found.end_ns}]")
    if summary.chunks != found.chunks:
        say(f"the summary counts {summary.chunks} chunks, the data holds {found.chunks}")


__all__ = ["BagInfo", "TopicInfo", "bag_info"]
