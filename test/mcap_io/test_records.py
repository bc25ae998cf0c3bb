"""The bounded record layer: a lying size, length or label is a RecordError, never an
allocation of what it claims, a traceback or a read past the buffer."""

from __future__ import annotations

import os
import struct

import lz4.frame
import pytest
import zstandard

from nhsmc_ros.mcap_io import records as rec

RAW = os.urandom(1000) * 3000


@pytest.mark.parametrize("label,data", [("zstd", zstandard.ZstdCompressor().compress(RAW)),
                                        ("lz4", lz4.frame.compress(RAW)), ("", RAW)])
def test_decompress_gives_exactly_the_declared_size_or_refuses(label, data):
    assert rec.decompress(label, data, len(RAW)) == RAW
    for lie in (len(RAW) - 1, len(RAW) + 1, rec.MAX_CHUNK_BYTES):
        with pytest.raises(rec.RecordError, match="declares"):
            rec.decompress(label, data, lie)
    with pytest.raises(rec.RecordError, match="limit"):
        rec.decompress(label, data, 1 << 40)


def test_wrong_labels_and_garbage_are_record_errors():
    z = zstandard.ZstdCompressor().compress(RAW)
    for label, data in (("lz4", z), ("zstd", lz4.frame.compress(RAW)), ("zstx", z),
                        ("zstd", os.urandom(5000)), ("lz4", os.urandom(5000))):
        with pytest.raises(rec.RecordError):
            rec.decompress(label, data, len(RAW))


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _schema(sid: int, name: bytes) -> bytes:
    return _record(rec.OP_SCHEMA, struct.pack("<H", sid) + struct.pack("<I", len(name)) + name
                   + struct.pack("<I", 7) + b"ros2msg" + struct.pack("<I", 0))


def test_a_lying_length_field_is_repaired_from_the_fields_and_resync_skips_garbage():
    good = _schema(1, b"a/msg/B") + _schema(2, b"c/msg/D")
    bad = bytearray(good)
    struct.pack_into("<Q", bad, 1, 1 << 40)  # the first record's length lies
    f, note = rec.frame_checked(bytes(bad), 0, len(bad))
    assert "repaired" in note and f.end == len(_schema(1, b"a/msg/B"))
    assert rec.parse_schema(f, bytes(bad)).name == "a/msg/B"
    junk = bytes(1000) + os.urandom(3) + good
    found = rec.resync(junk, 0, len(junk))
    assert found is not None and found.offset == 1003
    assert rec.resync(bytes(10_000), 0, 10_000) is None


def test_fields_that_overrun_their_record_are_refused():
    body = struct.pack("<H", 1) + struct.pack("<I", 1000) + b"short"
    buf = _record(rec.OP_SCHEMA, body)
    with pytest.raises(rec.RecordError, match="overruns"):
        rec.parse_schema(rec.frame_at(buf, 0, len(buf)), buf)
    with pytest.raises(rec.RecordError, match="claims"):
        rec.frame_at(buf[:-2], 0, len(buf) - 2)


def test_a_bag_is_a_context_manager_that_lets_go_of_the_file():
    from pathlib import Path

    from nhsmc_ros.mcap_io.bag import Bag
    from nhsmc_ros.mcap_io.errors import BagError

    path = Path(__file__).resolve().parents[2] / "bags" / "paper_demo.mcap"
    with Bag(path) as bag:
        n = len(bag.read(["/state"])["/state"])
        assert n > 1000 and not bag.closed
    assert bag.closed and "/state" in bag.topics and bag.integrity.whole
    with pytest.raises(BagError, match="is closed"):
        bag.read(["/state"])
    with pytest.raises(BagError, match="is closed"):
        next(bag.messages())
