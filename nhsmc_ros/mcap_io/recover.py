"""Salvage of a truncated or crashed MCAP file (e.g. a SIGKILLed recorder)."""

from __future__ import annotations

from pathlib import Path

from mcap.records import Channel, Message, Metadata, Schema

from .bag import MAGIC, BagError, stream_records
from .writer import BagWriter


def recover(src: str | Path, dst: str | Path) -> dict[str, int]:
    """Rewrite every complete record of `src` into a complete file `dst`; returns counts."""
    src, dst = Path(src), Path(dst)
    try:
        with src.open("rb") as fh:
            if fh.read(8) != MAGIC:
                raise BagError(f"{src} is not an MCAP file (no MCAP magic at the start)")
    except OSError as exc:
        raise BagError(f"{src}: {exc.strerror}") from None
    if src.resolve() == dst.resolve():
        raise BagError("recover writes a new file: OUT must differ from IN")
    schemas: dict[int, Schema] = {}
    channels: dict[int, str] = {}
    pending: dict[int, Channel] = {}
    counts = {"messages": 0, "channels": 0, "metadata": 0}
    had_bag_metadata = False
    out = BagWriter(dst, overwrite=True)
    for record in stream_records(src):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            pending[record.id] = record
        elif isinstance(record, Message):
            topic = channels.get(record.channel_id)
            if topic is None:
                ch = pending.get(record.channel_id)
                if ch is None or ch.schema_id not in schemas:
                    continue
                schema = schemas[ch.schema_id]
                out.add_topic(ch.topic, schema.name, definition=schema.data,
                              metadata=dict(ch.metadata))
                channels[record.channel_id] = topic = ch.topic
                counts["channels"] += 1
            out.write(topic, record.data, record.log_time, record.publish_time)
            counts["messages"] += 1
        elif isinstance(record, Metadata):
            had_bag_metadata |= record.name == "rosbag2"
            out.add_metadata(record.name, dict(record.metadata))
            counts["metadata"] += 1
    out.close(bag_metadata=not had_bag_metadata)
    return counts
