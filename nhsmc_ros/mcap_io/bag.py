"""Reading recorded MCAP files, with one clear error for files that are not usable."""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

MAGIC = b"\x89MCAP0\r\n"


class BagError(Exception):
    """A recording that cannot be read; the message names the file and what is wrong."""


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

    def by_topic(self, topics: Sequence[str], progress=None) -> dict[str, list[RawMessage]]:
        """All messages of `topics`, grouped by topic; `progress(count)` is called as it goes."""
        out: dict[str, list[RawMessage]] = {t: [] for t in topics}
        for i, m in enumerate(self.messages(topics)):
            out[m.topic].append(m)
            if progress is not None and i % 4096 == 0:
                progress(i)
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
