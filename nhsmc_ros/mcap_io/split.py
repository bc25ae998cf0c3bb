"""A recording written as a sequence of files, as rosbag2 splits a bag (--max-bag-duration,
--max-bag-size): for the output `<stem><suffix>`, the folder `<stem>` holding
`<stem>_<i><suffix>`, a new file once the current one holds `max_duration_s` of log time or
`max_bytes`, each a complete MCAP file with every topic and the metadata the recorder gives
it, and every message in exactly one of them."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Callable, Iterable

from .writer import BagWriter


class SplitWriter:
    """`BagWriter`'s interface over the files of one recording; with no limit, one file at
    `path` itself. `metadata()` gives the metadata records each file is closed with."""

    def __init__(self, path: str | Path, compression: str = "zstd", overwrite: bool = False,
                 max_duration_s: float = 0.0, max_bytes: int = 0,
                 metadata: Callable[[], dict[str, dict[str, str]]] = dict) -> None:
        self.base = Path(path)
        self.compression, self.overwrite = compression, overwrite
        self.max_ns, self.max_bytes = int(max_duration_s * 1e9), int(max_bytes)
        self.split = bool(self.max_ns or self.max_bytes)
        self.metadata = metadata
        self._topics: list[tuple[str, str, list[dict[str, Any]]]] = []
        self.files: list[Path] = []
        self._written = 0
        self._first_ns: int | None = None
        self.bag = self._open()

    def _open(self) -> BagWriter:
        stem = self.base.stem
        path = (self.base.parent / stem / f"{stem}_{len(self.files)}{self.base.suffix}"
                if self.split else self.base)
        bag = BagWriter(path, self.compression, overwrite=self.overwrite)
        for topic, type_name, profiles in self._topics:
            bag.add_topic(topic, type_name, profiles)
        self.files.append(bag.path)
        self._first_ns = None
        return bag

    @property
    def path(self) -> Path:
        """The file being written."""
        return self.bag.path

    @property
    def message_count(self) -> int:
        return self._written + self.bag.message_count

    def add_topic(self, topic: str, type_name: str,
                  qos_profiles: Iterable[dict[str, Any]] = ()) -> None:
        profiles = list(qos_profiles)
        if topic not in self.bag.topics:
            self.bag.add_topic(topic, type_name, profiles)
            self._topics.append((topic, type_name, profiles))

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        if self._first_ns is None:
            self._first_ns = log_time_ns
        elif (self.max_ns and log_time_ns - self._first_ns >= self.max_ns) or (
                self.max_bytes and self.bag.size >= self.max_bytes):
            self._next()
            self._first_ns = log_time_ns
        self.bag.write(topic, data, log_time_ns, publish_time_ns)

    def _next(self) -> None:
        """Close the current file and open the next; the message that called for it goes
        into the new one."""
        self._close_current()
        self._written += self.bag.message_count
        self.bag = self._open()

    def _close_current(self) -> None:
        for name, data in self.metadata().items():
            self.bag.add_metadata(name, data)
        self.bag.close()

    def flush(self) -> None:
        self.bag.flush()

    def close(self) -> None:
        self._close_current()


def written_files(path: str | Path) -> list[Path]:
    """The files a recorder told to write `path` wrote: `path`, else its split files
    `<stem>/<stem>_<i><suffix>` in order (empty: none)."""
    path = Path(path)
    if path.exists():
        return [path]
    pattern = re.compile(re.escape(path.stem) + r"_(\d+)" + re.escape(path.suffix) + "$")
    folder = path.parent / path.stem
    found = [(int(m.group(1)), p) for p in folder.glob(f"{path.stem}_*{path.suffix}")
             if (m := pattern.match(p.name))]
    return [p for _, p in sorted(found)]
