"""Salvage of a damaged, truncated or crashed MCAP file (e.g. a SIGKILLed recorder).

Every record of the file is walked; after a damaged record the walk resynchronises on the next
plausible one, so one bad byte costs at most the record it is in. A chunk is kept whole when it
decompresses to the size it declares and passes its CRC, else dropped and counted from its
message index. A topic whose schema is lost keeps its messages when its type is known from its
type hash or the rosbag2 metadata.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import yaml

from . import records as rec
from .bag import Bag, Section, chunk_messages, lose_chunk, read_file, sort_chunks, walk
from .errors import BagError, TruncatedBag
from .integrity import Integrity, Loss
from ..wire.msgdefs import DefinitionNotFound, message_definition, type_of_hash
from .records import MAGIC, Channel, Frame, RecordError, Schema
from .writer import BagWriter, SchemaDef


@dataclass
class Salvage:
    """What `recover` kept (per topic: count and log-time range) and what it could not."""

    kept: dict[str, Loss] = field(default_factory=dict)
    integrity: Integrity = field(default_factory=Integrity)

    @property
    def messages(self) -> int:
        return sum(k.messages or 0 for k in self.kept.values())

    def as_dict(self) -> dict[str, Any]:
        return {"messages": self.messages,
                "kept": {t: {"messages": k.messages, "first_log_ns": k.first_ns,
                             "last_log_ns": k.last_ns} for t, k in sorted(self.kept.items())},
                "damage": self.integrity.as_dict()}


def recover(src: str | Path, dst: str | Path, file_name: str | None = None,
            progress: Callable[[float], None] | None = None) -> Salvage:
    """Write every intact message of `src` into a complete file `dst` (replaced if it exists;
    `file_name`: the name its rosbag2 metadata gives it); BagError if `src` is unusable.
    Every channel and schema is kept as written (its encodings, its metadata); a message
    stored twice is written once."""
    src = Path(src)
    buf = _open(src)
    out = Salvage()
    integrity = out.integrity
    if buf[:8] != MAGIC:
        integrity.problem("the MCAP magic at the start is damaged")
    stop = len(buf) - (8 if buf[-8:] == MAGIC and len(buf) >= 16 else 0)
    try:
        header, _ = rec.frame_checked(buf, 8, stop)
        start = header.end if header.op == rec.OP_HEADER else 8
    except RecordError:
        start = 8
    sec = walk(buf, start, stop, integrity, src.name)
    good, bad = sort_chunks(buf, sec, integrity, stop)
    schemas, channels = sec.schemas, sec.channels
    for f, why in bad:
        integrity.problem(f"chunk at offset {f.offset} dropped: {why}")
        lose_chunk(buf, f, sec.message_indexes.get(f.offset, []),
                   lambda c: channels[c].topic if c in channels else f"(channel {c})", integrity)
    info = rosbag2_info(sec.metadata)
    types = _types(schemas, channels, info, integrity)
    suspects = _repeated_keys(_messages(buf, good, sec, Integrity()))
    written: dict[int, list[tuple[int, int, int, int, bytes]]] = {}
    twice: dict[str, int] = {}
    new_ids: dict[int, int] = {}
    with BagWriter(dst, overwrite=True, file_name=file_name,
                   message_compression=info.compression) as writer:
        for message in _messages(buf, good, sec, integrity, progress):
            cid, _seq, log, pub, data = message
            key = hash(message)
            if key in suspects:
                same = written.setdefault(key, [])
                if message in same:
                    topic = channels[cid].topic if cid in channels else f"(channel {cid})"
                    twice[topic] = twice.get(topic, 0) + 1
                    continue
                same.append(message)
            _write(writer, cid, log, pub, data, channels, types, new_ids, out)
        for name, meta in sec.metadata:
            if name != "rosbag2":
                writer.add_metadata(name, meta)
    for topic, n in sorted(twice.items()):
        integrity.problem(f"{n} {topic} message(s) were stored twice (the same channel, "
                          "sequence, times and bytes): each is kept once")
    return out


def _messages(buf, good: list[Frame], sec: Section, integrity: Integrity,
              progress: Callable[[float], None] | None = None
              ) -> Iterator[tuple[int, int, int, int, bytes]]:
    """(channel id, sequence, log ns, publish ns, data) of every message of the good chunks
    (one chunk decompressed at a time; `progress(done_fraction)` after each) and of every
    message outside chunks."""
    for k, f in enumerate(good):
        if progress is not None:
            progress(k / len(good))
        records = rec.chunk_records(rec.parse_chunk(f, buf), f.offset)
        msgs = chunk_messages(records)
        for cid, seq, log, pub, a, b in zip(msgs.cid.tolist(), msgs.sequence.tolist(),
                                            msgs.log_ns.tolist(), msgs.publish_ns.tolist(),
                                            msgs.start.tolist(), msgs.stop.tolist()):
            yield cid, seq, log, pub, records[a:b]
    for f in sec.messages:
        try:
            cid, seq, log, pub, data = rec.message_header(f, buf)
        except RecordError as exc:
            integrity.problem(str(exc))
            continue
        yield cid, seq, log, pub, bytes(buf[data:f.end])


def _repeated_keys(messages: Iterator[tuple[int, int, int, int, bytes]]) -> set[int]:
    """The hashes that more than one message has (8 bytes a message while counting): only
    their messages can be stored twice, and only they are compared byte by byte."""
    keys = np.fromiter((hash(m) for m in messages), dtype=np.int64)
    values, counts = np.unique(keys, return_counts=True)
    return set(values[counts > 1].tolist())


def _open(src: Path):
    try:
        st = src.stat()
    except OSError as exc:
        raise BagError(f"{src}: {exc.strerror}") from None
    import stat

    if not stat.S_ISREG(st.st_mode):
        raise BagError(f"{src} is not a regular file")
    if st.st_size < 8:
        raise BagError(f"{src} is not an MCAP file (shorter than the MCAP magic)")
    buf = read_file(src)
    if buf[:8] != MAGIC and not (_near_magic(buf[:8]) or buf[-8:] == MAGIC):
        raise BagError(f"{src} is not an MCAP file (no MCAP magic at either end)")
    return buf


def _near_magic(head: bytes) -> bool:
    return sum(a == b for a, b in zip(head, MAGIC)) >= 6


@dataclass
class Rosbag2Info:
    """What a file's rosbag2 metadata record says that recover keeps: each topic's type, and
    how the messages' bytes are compressed (format, mode)."""

    types: dict[str, str] = field(default_factory=dict)
    compression: tuple[str, str] = ("", "")


def rosbag2_info(metadata: list[tuple[str, dict[str, str]]]) -> Rosbag2Info:
    out = Rosbag2Info()
    for name, data in metadata:
        if name != "rosbag2":
            continue
        try:
            info = yaml.safe_load(data.get("serialized_metadata", ""))[
                "rosbag2_bagfile_information"]
            out.compression = (str(info.get("compression_format") or ""),
                               str(info.get("compression_mode") or ""))
            for entry in info["topics_with_message_count"]:
                meta = entry["topic_metadata"]
                out.types[str(meta["name"])] = str(meta["type"])
        except (yaml.YAMLError, KeyError, TypeError, AttributeError):
            pass
    return out


def _types(schemas: dict[int, Schema], channels: dict[int, Channel], info: Rosbag2Info,
           integrity: Integrity) -> dict[int, SchemaDef | None]:
    """Per channel: its schema as written, else one restored from its type hash or the
    rosbag2 metadata and the installed definitions; None for a channel written without one
    (schema id 0, e.g. JSON); no entry where its schema is lost and no source is left."""
    out: dict[int, SchemaDef | None] = {}
    for cid, ch in channels.items():
        if ch.schema_id == 0:
            out[cid] = None
            continue
        schema = schemas.get(ch.schema_id)
        if schema is not None:
            out[cid] = SchemaDef(schema.name, schema.encoding, schema.data)
            continue
        type_name = type_of_hash(ch.metadata.get("topic_type_hash", "")) or info.types.get(
            ch.topic)
        try:
            definition = message_definition(type_name).encode() if type_name else None
        except (DefinitionNotFound, ValueError):
            definition = None
        if type_name and definition is not None:
            integrity.problem(f"topic {ch.topic}: schema {ch.schema_id} is lost; its type "
                              f"{type_name} was restored from the installed definition")
            out[cid] = SchemaDef(type_name, "ros2msg", definition)
        else:
            integrity.problem(f"topic {ch.topic}: schema {ch.schema_id} is lost and its type is "
                              "unknown; its messages are dropped")
    return out


def _write(writer: BagWriter, cid: int, log: int, pub: int, data: bytes,
           channels: dict[int, Channel], types: dict[int, SchemaDef | None],
           new_ids: dict[int, int], out: Salvage) -> None:
    ch = channels.get(cid)
    if ch is None or cid not in types:
        topic = ch.topic if ch is not None else f"(channel {cid})"
        if ch is None:
            out.integrity.problem(f"messages on channel {cid}, which the file does not define, "
                                  "are dropped")
        out.integrity.lose(topic, 1, log, log)
        return
    if cid not in new_ids:
        new_ids[cid] = writer.add_channel(ch.topic, types[cid], ch.message_encoding,
                                          dict(ch.metadata))
    writer.write_channel(new_ids[cid], data, log, pub)
    out.kept.setdefault(ch.topic, Loss()).add(1, log, log)


def open_salvaged(path: str | Path) -> Bag:
    """The recording at `path`; a truncated one (TruncatedBag) read from the intact part
    that `recover` keeps of it, its damage in `integrity` (what was lost, and that the file
    has no end)."""
    try:
        return Bag(path)
    except TruncatedBag as exc:
        why = str(exc).split(";")[0]
        with tempfile.TemporaryDirectory(prefix="nhsmc_salvage_") as tmp:
            fixed = Path(tmp) / Path(path).name
            kept = recover(path, fixed)
            if not kept.messages:
                raise
            bag = Bag(fixed)  # in memory from here on
    bag.path = Path(path)
    found = bag.integrity
    found.problem(f"{why}: read from its intact part "
                  f"({kept.messages} messages, as nhsmc recover keeps them)")
    for text in kept.integrity.problems:
        found.problem(text)
    for topic, loss in kept.integrity.lost.items():
        found.lose(topic, loss.messages, loss.first_ns, loss.last_ns)
    bag.keep_integrity(found)
    return bag
