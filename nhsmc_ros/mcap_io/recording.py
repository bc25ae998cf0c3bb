"""One recording in several files (a split recording, or files given together): which files,
in which order, and their messages as one stream, chunk by chunk when every file is whole,
else read whole."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from .bag import TopicData, check_file
from .errors import BagError, TruncatedBag
from .integrity import Integrity
from .recover import open_salvaged
from .stream import LAST, ChunkStream, NotWhole, read_tail


def recording_files(given: str | Path | Sequence[str | Path]) -> list[Path]:
    """The files of a recording: each given file, and every .mcap file of each given folder,
    in the order of their first message (by their summaries; files without one after, by
    name with numbers compared as numbers). BagError for a folder without one or a file
    given twice."""
    items = [given] if isinstance(given, (str, Path)) else list(given)
    files: list[Path] = []
    for item in map(Path, items):
        if item.is_dir():
            found = sorted(item.glob("*.mcap"))
            if not found:
                raise BagError(f"{item} holds no .mcap file")
            files += found
        else:
            files.append(item)
    seen: dict[tuple[int, int], Path] = {}
    for f in files:
        try:
            st = f.stat()
        except OSError:
            continue  # said when it is opened
        key = (st.st_dev, st.st_ino)
        if key in seen:
            raise BagError(f"{f} is given twice (also as {seen[key]})")
        seen[key] = f
    return sorted(files, key=_order) if len(files) > 1 else files


def _order(path: Path) -> tuple[int, list]:
    natural = [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name)]
    try:
        check_file(path)
        with path.open("rb") as fh:
            tail = read_tail(fh, os.fstat(fh.fileno()).st_size)
        stats = None if isinstance(tail, str) else tail.summary.statistics
        if stats is not None and stats.message_count:
            return stats.start_ns, natural
    except (BagError, OSError):
        pass
    return LAST, natural


def label(files: Sequence[Path]) -> str:
    return str(files[0]) if len(files) == 1 else f"{files[0]} (+{len(files) - 1} more)"


class Streams:
    """The whole files of one recording read chunk by chunk as one stream (NotWhole as
    `ChunkStream` says it; a topic of two types across the files is not whole either)."""

    def __init__(self, files: Sequence[Path]) -> None:
        self.files = list(files)
        self.streams: list[ChunkStream] = []
        try:
            for f in self.files:
                self.streams.append(ChunkStream(f))
        except BaseException:
            self.close()
            raise
        self.topics: dict[str, str] = {}
        for s in self.streams:
            for topic, type_name in s.topics.items():
                if self.topics.setdefault(topic, type_name) != type_name:
                    raise NotWhole(f"{topic} has two types across the files")
        self.metadata = [m for s in self.streams for m in s.metadata]
        self.channels = [c for s in self.streams for c in s.channels.values()]

    def count(self, topics: Sequence[str]) -> int:
        """Messages of `topics` by the files' statistics."""
        return sum(n for s in self.streams for cid, n in
                   s.statistics.channel_message_counts.items()
                   if cid in s.channels and s.channels[cid].topic in topics)

    def topic_messages(self, topics: Sequence[str]) -> dict[str, TopicData]:
        return concatenated([s.topic_messages(topics) for s in self.streams], topics)

    def batches(self, topics: Sequence[str], progress: Callable[[float], None] | None = None
                ) -> Iterator[dict[str, TopicData]]:
        firsts = [s.first_chunk_ns for s in self.streams] + [LAST]
        after = [min(firsts[k + 1:]) for k in range(len(self.streams))]
        pending: dict[str, list] = {t: [] for t in topics}
        for k, s in enumerate(self.streams):
            def part(frac: float, k: int = k) -> None:
                if progress is not None:
                    progress((k + frac) / len(self.streams))
            yield from s.batches(topics, part, after=after[k], pending=pending)

    def close(self) -> None:
        for s in self.streams:
            s.close()

    def __enter__(self) -> "Streams":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def concatenated(parts: Sequence[dict[str, TopicData]], topics: Sequence[str]
                 ) -> dict[str, TopicData]:
    """Per topic, the messages of several files in log-time order (ties in file order)."""
    out = {}
    for topic in topics:
        got = [p[topic] for p in parts if topic in p]
        log = np.concatenate([g.log_ns for g in got]) if got else np.zeros(0, np.int64)
        pub = np.concatenate([g.publish_ns for g in got]) if got else np.zeros(0, np.int64)
        data = [d for g in got for d in g.data]
        order = np.argsort(log, kind="stable")
        out[topic] = TopicData(log[order], pub[order], [data[i] for i in order.tolist()])
    return out


class Whole:
    """The files of one recording read whole (`open_salvaged` each: damage is said, with
    the file's name when there are several)."""

    def __init__(self, files: Sequence[Path]) -> None:
        self.files = list(files)
        self.bags = [open_salvaged(f) for f in self.files]
        self.topics: dict[str, str] = {}
        for bag in self.bags:
            for topic, type_name in bag.topics.items():
                self.topics.setdefault(topic, type_name)
        self.metadata = [m for bag in self.bags for m in bag.section.metadata]
        self.channels = [c for bag in self.bags for c in bag.channels.values()]
        self.integrity = self._merged()

    def _merged(self) -> Integrity:
        """The bags' integrity as one (each problem with its file's name when several)."""
        out, several = Integrity(), len(self.bags) > 1
        for bag in self.bags:
            for problem in bag.integrity.problems:
                out.problem(f"{bag.path.name}: {problem}" if several else problem)
            out.more += bag.integrity.more
            for topic, loss in bag.integrity.lost.items():
                out.lose(topic, loss.messages, loss.first_ns, loss.last_ns)
        return out

    def read(self, topics: Sequence[str], progress: Callable[[float], None] | None = None
             ) -> dict[str, TopicData]:
        parts = []
        for k, bag in enumerate(self.bags):
            def part(frac: float, k: int = k) -> None:
                if progress is not None:
                    progress((k + frac) / len(self.bags))
            with bag:
                parts.append(bag.read([t for t in topics if t in bag.topics], part))
        self.integrity = self._merged()
        return concatenated(parts, topics)

    def close(self) -> None:
        for bag in self.bags:
            bag.close()


def open_recording(files: Sequence[Path]) -> Streams | Whole:
    """The files as one stream if each is whole, else read whole."""
    try:
        return Streams(files)
    except (NotWhole, TruncatedBag):
        return Whole(files)


__all__ = ["Streams", "Whole", "concatenated", "label", "open_recording", "recording_files"]
