"""Salvage of a damaged, truncated or crashed MCAP file (e.g. a SIGKILLed recorder).

Every record of the file is walked; after a damaged record the walk resynchronises on the next
plausible one, so one bad byte costs at most the record it is in. A chunk is kept whole when it
decompresses to the size it declares and passes its CRC, else dropped and counted from its
message index. A topic whose schema is lost keeps its messages when its type is known from its
type hash or the rosbag2 metadata.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from . import records as rec
from .bag import chunk_messages, lose_chunk, map_file, sort_chunks, walk
from .errors import BagError
from .integrity import Integrity, Loss
from ..wire.msgdefs import DefinitionNotFound, message_definition, type_of_hash
from .records import MAGIC, Channel, RecordError, Schema
from .writer import BagWriter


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


def same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def recover(src: str | Path, dst: str | Path, file_name: str | None = None) -> Salvage:
    """Write every intact message of `src` into a complete file `dst` (replaced if it exists;
    `file_name`: the name its rosbag2 metadata gives it); BagError if `src` is unusable."""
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
    good, bad = sort_chunks(buf, sec, integrity)
    schemas, channels = sec.schemas, sec.channels
    for f, why in bad:
        integrity.problem(f"chunk at offset {f.offset} dropped: {why}")
        lose_chunk(buf, f, sec.message_indexes.get(f.offset, []),
                   lambda c: channels[c].topic if c in channels else f"(channel {c})", integrity)
    types = _types(schemas, channels, sec.metadata, integrity)
    with BagWriter(dst, overwrite=True, file_name=file_name) as writer:
        for f in good:  # decompressed again: one chunk in memory at a time
            records = rec.chunk_records(rec.parse_chunk(f, buf), f.offset)
            msgs = chunk_messages(records)
            for cid, log, pub, a, b in zip(msgs.cid.tolist(), msgs.log_ns.tolist(),
                                           msgs.publish_ns.tolist(), msgs.start.tolist(),
                                           msgs.stop.tolist()):
                _write(writer, cid, log, pub, records[a:b], channels, types, out)
        for f in sec.messages:
            try:
                cid, log, pub, data = rec.message_header(f, buf)
            except RecordError as exc:
                integrity.problem(str(exc))
                continue
            _write(writer, cid, log, pub, bytes(buf[data:f.end]), channels, types, out)
        for name, meta in sec.metadata:
            if name != "rosbag2":
                writer.add_metadata(name, meta)
    return out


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
    buf = map_file(src)
    if buf[:8] != MAGIC and not (_near_magic(buf[:8]) or buf[-8:] == MAGIC):
        raise BagError(f"{src} is not an MCAP file (no MCAP magic at either end)")
    return buf


def _near_magic(head: bytes) -> bool:
    return sum(a == b for a, b in zip(head, MAGIC)) >= 6


def _types(schemas: dict[int, Schema], channels: dict[int, Channel],
           metadata: list[tuple[str, dict[str, str]]], integrity: Integrity
           ) -> dict[int, tuple[str, bytes] | None]:
    """Per channel: (type name, definition), from its schema, else from its type hash or the
    rosbag2 metadata and the installed definitions; None where no source is left."""
    by_topic: dict[str, str] = {}
    for name, data in metadata:
        if name == "rosbag2":
            try:
                info = yaml.safe_load(data.get("serialized_metadata", ""))
                for entry in info["rosbag2_bagfile_information"]["topics_with_message_count"]:
                    meta = entry["topic_metadata"]
                    by_topic[str(meta["name"])] = str(meta["type"])
            except (yaml.YAMLError, KeyError, TypeError):
                pass
    out: dict[int, tuple[str, bytes] | None] = {}
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        if schema is not None and schema.name:
            out[cid] = (schema.name, schema.data)
            continue
        type_name = type_of_hash(ch.metadata.get("topic_type_hash", "")) or by_topic.get(ch.topic)
        try:
            definition = message_definition(type_name).encode() if type_name else None
        except (DefinitionNotFound, ValueError):
            definition = None
        if type_name and definition is not None:
            integrity.problem(f"topic {ch.topic}: schema {ch.schema_id} is lost; its type "
                              f"{type_name} was restored from the installed definition")
            out[cid] = (type_name, definition)
        else:
            integrity.problem(f"topic {ch.topic}: schema {ch.schema_id} is lost and its type is "
                              "unknown; its messages are dropped")
            out[cid] = None
    return out


def _write(writer: BagWriter, cid: int, log: int, pub: int, data: bytes,
           channels: dict[int, Channel], types: dict[int, tuple[str, bytes] | None],
           out: Salvage) -> None:
    ch = channels.get(cid)
    kind = types.get(cid)
    if ch is None or kind is None:
        topic = ch.topic if ch is not None else f"(channel {cid})"
        if ch is None:
            out.integrity.problem(f"messages on channel {cid}, which the file does not define, "
                                  "are dropped")
        out.integrity.lose(topic, 1, log, log)
        return
    if ch.topic not in writer.topics:
        writer.add_topic(ch.topic, kind[0], definition=kind[1], metadata=dict(ch.metadata))
    writer.write(ch.topic, data, log, pub)
    out.kept.setdefault(ch.topic, Loss()).add(1, log, log)
