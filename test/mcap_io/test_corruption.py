"""The corruption campaign, reduced (the full one: benchmarks/corruption_campaign.py, results in
docs/corruption-campaign.md): no traceback, no hang, no silent wrong answer, and recover keeps
every message of every intact chunk (counted by the independent mcap library)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "test" / "helpers"))
import corruption as cc  # noqa: E402

BAG = ROOT / "bags" / "paper_demo.mcap"


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    base = BAG.read_bytes()
    tmp = tmp_path_factory.mktemp("refs")
    return {name: (buf, cc.Reference.of(buf, tmp / name)) for name, buf in
            (("rosbag2", base), ("datacrc", cc.with_data_crc(base)))}


def _campaign(variant: str, seed: int) -> list[cc.Case]:
    buf = BAG.read_bytes() if variant == "rosbag2" else cc.with_data_crc(BAG.read_bytes())
    return cc.all_cases(buf, n_flips=16, n_truncations=5, seed=seed)


@pytest.mark.parametrize("variant,seed", [("rosbag2", 11), ("datacrc", 12)])
@pytest.mark.parametrize("kind", ["truncation", "flip", "structural", "special"])
def test_damaged_file_is_never_a_silent_wrong_answer(variant, seed, kind, variants, tmp_path):
    _, ref = variants[variant]
    cases = [c for c in _campaign(variant, seed) if c.kind == kind]
    assert cases
    bad = []
    for i, case in enumerate(cases):
        out = cc.run_case(case, ref, tmp_path / f"case{i}")
        if not out.ok:
            bad.append(f"{case.name}: {out.analyze} / {out.recover}: {out.detail}")
    assert not bad, "\n".join(bad)


def test_a_dropped_chunk_is_counted_per_topic_with_its_time_range(variants, tmp_path):
    buf, ref = variants["datacrc"]
    case = next(c for c in cc.structural(buf) if c.name == "chunk CRC wrong")
    path = tmp_path / "bad.mcap"
    path.write_bytes(case.data)
    code, out, err = cc.run_cli(["analyze", str(path), "--json"])
    assert code == 0 and "warning" in err and str(path) in err
    damage = json.loads(out)["damage"]
    lay = cc.Layout.of(buf)
    mid = lay.of_op(0x06)[len(lay.of_op(0x06)) // 2]
    lost_in_chunk = ref.chunks[mid[0]][1]
    per_topic = {}
    for topic, _, _ in lost_in_chunk.elements():
        per_topic[topic] = per_topic.get(topic, 0) + 1
    assert damage["lost_messages"] == sum(per_topic.values())
    assert {t: v["messages"] for t, v in damage["lost"].items()} == per_topic
    times = [t for _, t, _ in lost_in_chunk]
    for v in damage["lost"].values():
        assert min(times) <= v["first_log_ns"] <= v["last_log_ns"] <= max(times)
    code, out, err = cc.run_cli(["analyze", str(path), "--strict"])
    assert code == 1 and "damaged" in err
    code, out, err = cc.run_cli(["recover", str(path), str(tmp_path / "fixed.mcap"), "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["messages"] == sum(ref.messages.values()) - sum(per_topic.values())
    assert {t: v["messages"] for t, v in report["damage"]["lost"].items()} == per_topic


def test_recover_refuses_to_overwrite_its_input_or_an_existing_file(tmp_path):
    src = tmp_path / "in.mcap"
    src.write_bytes(BAG.read_bytes())
    link = tmp_path / "link.mcap"
    link.symlink_to(src)
    for dst in (src, link):
        code, _, err = cc.run_cli(["recover", str(src), str(dst)])
        assert code == 2 and "is IN" in err
    other = tmp_path / "other.mcap"
    other.write_bytes(b"keep")
    code, _, err = cc.run_cli(["recover", str(src), str(other)])
    assert code == 2 and "exists" in err and other.read_bytes() == b"keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mcap", "link.mcap", "other.mcap"]


def test_a_damaged_summary_of_a_file_with_schemas_inside_its_chunks_loses_nothing(tmp_path):
    """mcap's writers (C++, so rosbag2; Python) put schemas and channels inside the chunks: with
    the summary unusable they must be found there, by analysis and by recover alike."""
    from mcap.writer import Writer

    from nhsmc_ros.mcap_io.bag import Bag

    path = tmp_path / "inside.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=2000)
        w.start("ros2", "test")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        cids = [w.register_channel(f"/t{i}", "cdr", sid) for i in range(2)]
        for k in range(300):
            w.add_message(cids[k % 2], log_time=k, publish_time=k, data=bytes([k % 256]) * 12)
        w.finish()
    data = bytearray(path.read_bytes())
    lay = cc.Layout.of(bytes(data))
    assert not lay.of_op(0x04, summary=False)  # no channel record outside the chunks
    data[lay.summary_start + 20] ^= 0xFF  # the summary no longer passes its CRC
    path.write_bytes(bytes(data))
    bag = Bag(path)
    got = bag.read()
    assert {t: len(d) for t, d in got.items()} == {"/t0": 150, "/t1": 150}
    assert bag.topics == {"/t0": "std_msgs/msg/String", "/t1": "std_msgs/msg/String"}
    assert any("summary section fails its CRC" in p for p in bag.integrity.problems)
    code, out, err = cc.run_cli(["recover", str(path), str(tmp_path / "fixed.mcap"), "--json"])
    assert code == 0, err
    assert json.loads(out)["messages"] == 300
