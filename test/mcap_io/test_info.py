"""`nhsmc info`: the summary's figures equal what the independent mcap library counts in the
data; every kind of file of the corruption tests gets an answer or one line; --verify finds
the damage the summary cannot show."""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "test" / "helpers"))
import corruption as cc  # noqa: E402

BAG = ROOT / "bags" / "paper_demo.mcap"
CONTENT_ONLY = ("schema names lack a package", "payloads are garbage")
"""Damage inside valid records (what a message means): the analysis finds it, not the file."""


def _info(path: Path, *flags: str) -> tuple[int | str, dict | None, str]:
    code, out, err = cc.run_cli(["info", str(path), "--json", *flags])
    return code, (json.loads(out)["files"][0] if code == 0 else None), err


def _counts(info: dict) -> Counter:
    return Counter({t["topic"]: t["messages"] for t in info["topics"] if t["messages"]})


def test_info_of_the_sample_bag_is_what_the_mcap_library_reads(tmp_path):
    from mcap.reader import make_reader

    data = BAG.read_bytes()
    messages = cc.messages_of(data)
    by_topic = Counter()
    for (topic, _, _), n in messages.items():
        by_topic[topic] += n
    logs = [log for (_, log, _) in messages]
    with BAG.open("rb") as fh:
        channels = make_reader(fh).get_summary()
        types = {c.topic: channels.schemas[c.schema_id].name for c in channels.channels.values()}
    for flags in ((), ("--verify",)):
        code, info, err = _info(BAG, *flags)
        assert code == 0 and not err, err
        assert info["whole"] and info["damage"] is None
        assert info["checked"] == ("verified" if flags else "summary")
        assert _counts(info) == by_topic and info["messages"] == sum(by_topic.values())
        assert (info["start_ns"], info["end_ns"]) == (min(logs), max(logs))
        assert {t["topic"]: t["type"] for t in info["topics"]} == types
        assert info["size_bytes"] == len(data) and info["compression"] == {"zstd": 140}
        assert info["configuration"]["/smc_node"] == {
            "role": "controller", "system.type": "wmr", "system.output": "paper",
            "controller.law": "smc"}
        state = next(t for t in info["topics"] if t["topic"] == "/state")
        assert state["rate_hz"] == pytest.approx(by_topic["/state"] / info["duration_s"])
    verified = {t["topic"]: t for t in _info(BAG, "--verify")[1]["topics"]}
    sizes = Counter()
    for (topic, _, payload), n in messages.items():
        sizes[topic] += n * len(payload)
    assert {t: v["bytes"] for t, v in verified.items()} == sizes
    code, out, err = cc.run_cli(["info", str(BAG)])
    assert code == 0 and "Whole:         yes" in out and "/wheel_torques" in out, out


def test_every_kind_of_file_gets_an_answer_or_one_line_and_verify_finds_the_damage(tmp_path):
    buf = cc.with_data_crc(BAG.read_bytes())
    cases = cc.all_cases(buf, n_flips=8, n_truncations=3, seed=19, folder=tmp_path / "w",
                         n_swaps=2)
    found = Counter()
    problems = []
    for i, case in enumerate(cases):
        folder = tmp_path / f"case{i}"
        folder.mkdir()
        data = case.data
        path = cc.materialise(case, data, folder)
        for flags in ((), ("--verify",)):
            code, info, err = _info(path, *flags)
            said = "whole" if info and info["whole"] else "damaged" if info else "refused"
            found[case.kind, said] += 1
            if code not in (0, 1) or (code == 1 and not cc._one_line(err)):
                problems.append(f"{case.name} {flags}: exit {code}: {err}")
            if case.kind == "valid" and (said != "whole" or _counts(info) != Counter(
                    t for t, _, _ in cc.messages_of(data))):
                problems.append(f"{case.name} {flags}: a valid file said {said}")
            if flags and case.kind not in ("valid", "special") and said == "whole" \
                    and not any(c in case.name for c in CONTENT_ONLY):
                problems.append(f"{case.name}: --verify found no damage")
    assert not problems, "\n".join(problems)
    assert found["special", "refused"] == 10 and found["truncation", "damaged"] == 6


def test_fast_info_reads_the_summary_only_and_verify_reads_the_data(tmp_path):
    buf = bytearray(cc.with_data_crc(BAG.read_bytes()))
    lay = cc.Layout.of(bytes(buf))
    chunk = lay.of_op(0x06)[len(lay.of_op(0x06)) // 2]
    buf[chunk[0] + 200] ^= 0xFF  # inside a chunk's compressed records
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(buf))
    code, info, _ = _info(path)
    assert code == 0 and info["whole"] and info["checked"] == "summary"
    code, verified, _ = _info(path, "--verify")
    assert code == 0 and not verified["whole"]
    assert sum(_counts(verified).values()) < sum(_counts(info).values())
    assert any("summary counts" in p for p in verified["damage"]["problems"])


def test_several_files_each_answered_and_one_that_cannot_be_read_is_one_line(tmp_path):
    missing = tmp_path / "missing.mcap"
    code, out, err = cc.run_cli(["info", str(BAG), str(missing), str(BAG), "--json"])
    assert code == 1 and cc._one_line(err) and str(missing) in err
    assert [f["path"] for f in json.loads(out)["files"]] == [str(BAG), str(BAG)]
