"""Valid files of other writers, files that hold messages twice, pages moved by damage, and
files that shrink under the reader (the corruption campaign's newer kinds; the full campaign:
benchmarks/corruption_campaign.py)."""

from __future__ import annotations

import json
import struct
import sys
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "test" / "helpers"))
import corruption as cc  # noqa: E402
import other_writers as ow  # noqa: E402

BAG = ROOT / "bags" / "paper_demo.mcap"


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    return cc.Reference.of(BAG.read_bytes(), tmp_path_factory.mktemp("ref"))


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    return {c.name: c for c in cc.valid_files(BAG.read_bytes(), tmp_path_factory.mktemp("w"))}


def test_every_valid_file_of_another_writer_is_read_whole_and_recovered_as_written(
        valid, ref, tmp_path):
    """The mcap Writer with each option a valid file may use, rosbags with zstd per message,
    and channels of other encodings: analyze gives the original's result and no damage;
    recover keeps every message and every channel and schema as written."""
    assert len(valid) == len(ow.VARIANTS) + 2
    bad = []
    for i, case in enumerate(valid.values()):
        out = cc.run_case(case, ref, tmp_path / f"c{i}")
        if not (out.ok and out.analyze == "equal" and out.recover == "kept whole"):
            bad.append(f"{case.name}: {out.analyze} / {out.recover}: {out.detail}")
    assert not bad, "\n".join(bad)


def test_recover_keeps_encodings_schemaless_channels_and_two_types_on_one_topic(valid,
                                                                                  tmp_path):
    data = valid["other writer: ros2idl, protobuf, JSON without schema, two types on a "
                 "topic"].data
    src, dst = tmp_path / "in.mcap", tmp_path / "out.mcap"
    src.write_bytes(data)
    code, out, err = cc.run_cli(["recover", str(src), str(dst), "--json"])
    assert code == 0 and json.loads(out)["damage"] is None, err
    channels = ow.channels_of(dst.read_bytes())
    assert channels == ow.channels_of(data)
    by_topic = Counter(c[0] for c in channels)
    assert by_topic["/mixed"] == 2
    encodings = {c[0]: (c[1], c[4]) for c in channels}
    assert encodings["/idl"] == ("cdr", "ros2idl") and encodings["/json"] == ("json", "")
    assert encodings["/proto"] == ("protobuf", "protobuf")
    mixed = [m for m in ow.messages_of(dst.read_bytes()) if m[0] == "/mixed"]
    assert Counter(m[1] for m in mixed) == {"std_msgs/msg/String": 5,
                                            "diagnostic_msgs/msg/DiagnosticArray": 5}


@pytest.mark.parametrize("how", ["glued", "chunk twice"])
def test_messages_stored_twice_are_damage_used_once_and_recovered_once(ref, tmp_path, how):
    buf = BAG.read_bytes()
    data = buf + buf if how == "glued" else ow.chunk_after_itself(buf)
    path = tmp_path / "twice.mcap"
    path.write_bytes(data)
    code, out, err = cc.run_cli(["analyze", str(path), "--json"])
    assert code == 0 and "warning" in err
    metrics = json.loads(out)
    assert cc._result(metrics) == ref.metrics
    assert any("stored twice" in p for p in metrics["damage"]["problems"])
    code, out, err = cc.run_cli(["recover", str(path), str(tmp_path / "fixed.mcap"), "--json"])
    assert code == 0, err
    assert any("stored twice" in p for p in json.loads(out)["damage"]["problems"])
    fixed = (tmp_path / "fixed.mcap").read_bytes()
    assert cc.messages_of(fixed) == ref.messages
    code, out, err = cc.run_cli(["analyze", str(tmp_path / "fixed.mcap"), "--json"])
    assert code == 0 and not err and json.loads(out)["damage"] is None
    assert cc._result(json.loads(out)) == ref.metrics


def test_pages_swapped_lose_no_intact_chunk(tmp_path):
    """Whole chunks moved into another chunk's span are found by analyze and recover."""
    bad = []
    for i, case in enumerate(cc.swapped_pages(BAG.read_bytes(), 3, seed=1)):
        out = cc.run_case(case, cc.Reference.of(case.original), tmp_path / f"c{i}")
        if not out.ok:
            bad.append(f"{case.name}: {out.analyze} / {out.recover}: {out.detail}")
    assert not bad, "\n".join(bad)


def test_a_damaged_message_header_in_an_unchunked_file_costs_that_message_only(tmp_path):
    msgs = ow.messages_of(BAG.read_bytes())
    buf = bytearray(ow.write(msgs, use_chunking=False))
    starts, pos = [], 8
    while True:
        op, length = struct.unpack_from("<BQ", buf, pos)
        if op == 0x02:
            break
        if op == 0x05:
            starts.append(pos)
        pos += 9 + length
    for k in (10, 1000, len(starts) - 5):
        buf[starts[k]:starts[k] + 9] = bytes(9)
    path = tmp_path / "zeroed.mcap"
    path.write_bytes(buf)
    code, out, err = cc.run_cli(["recover", str(path), str(tmp_path / "fixed.mcap"), "--json"])
    assert code == 0, err
    assert json.loads(out)["messages"] == len(msgs) - 3
    kept = cc.messages_of((tmp_path / "fixed.mcap").read_bytes())
    assert not set(kept) - set(cc.messages_of(bytes(ow.write(msgs, use_chunking=False))))


def test_big_endian_cdr_is_refused_as_unsupported_not_called_damaged(tmp_path):
    msgs = ow.messages_of(BAG.read_bytes())
    path = tmp_path / "be.mcap"
    path.write_bytes(ow.write([m[:8] + (ow.big_endian(m[8]),) for m in msgs]))
    code, _, err = cc.run_cli(["analyze", str(path)])
    assert code == 1 and "big-endian CDR" in err and "damage" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["analyze", "recover"])
def test_a_file_that_shrinks_under_the_reader_never_kills_it(tmp_path, command):
    buf = BAG.read_bytes() * 4
    bad = []
    for i, (delay, size) in enumerate([(0.0, 100), (0.3, len(buf) // 2), (0.6, 4096),
                                       (0.9, len(buf) - 1)]):
        out = cc.shrinking(buf, tmp_path / f"c{i}", command, delay, size)
        if not out.ok:
            bad.append(f"{out.case}: {out.analyze} / {out.recover}: {out.detail}")
    assert not bad, "\n".join(bad)
