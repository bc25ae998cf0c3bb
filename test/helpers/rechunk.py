"""A recording rewritten by the `mcap` library's Writer in small chunks (many batches for a
streaming reader), with every message's channel, times and sequence number as recorded, and
its metadata records unless `metadata` is False."""

from __future__ import annotations

import io

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def rechunk(buf: bytes, chunk_size: int, metadata: bool = True) -> bytes:
    reader = make_reader(io.BytesIO(buf))
    summary = reader.get_summary()
    out = io.BytesIO()
    w = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    w.start(profile="ros2", library="test rechunk")
    sids = {sid: w.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()}
    cids = {cid: w.register_channel(c.topic, c.message_encoding, sids.get(c.schema_id, 0),
                                    dict(c.metadata)) for cid, c in summary.channels.items()}
    for _, channel, msg in reader.iter_messages(log_time_order=False):
        w.add_message(cids[channel.id], msg.log_time, msg.data, msg.publish_time,
                      msg.sequence)
    if metadata:
        for record in reader.iter_metadata():
            w.add_metadata(record.name, dict(record.metadata))
    w.finish()
    return out.getvalue()
