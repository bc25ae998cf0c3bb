"""A recording split into files (the recorder's max_bag_duration / max_bag_size, as rosbag2's
--max-bag-duration / --max-bag-size): every message in exactly one complete file, each with
the configuration, and the files, or their folder, analysed as one recording give exactly
the figures of the unsplit one, whatever the cut and the order they are given in."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nhsmc_ros.analysis import load_run, run_metrics
from nhsmc_ros.cli import main
from nhsmc_ros.mcap_io.bag import Bag
from nhsmc_ros.mcap_io.errors import BagError
from nhsmc_ros.mcap_io.info import bag_info
from nhsmc_ros.mcap_io.split import SplitWriter, written_files
from nhsmc_ros.outputs import dumps
from nhsmc_ros.wire.configuration import METADATA_NAME

BAG = Path(__file__).resolve().parents[2] / "bags" / "paper_demo.mcap"


@pytest.fixture(scope="module")
def sample():
    with Bag(BAG) as bag:
        raw = bag.read()
        topics = dict(bag.topics)
        config = dict(bag.section.metadata)[METADATA_NAME]
    stream = sorted(((int(log), int(pub), topic, data) for topic, td in raw.items()
                     for log, pub, data in zip(td.log_ns, td.publish_ns, td.data)),
                    key=lambda m: m[0])
    return topics, config, stream


def _write(sample, folder: Path, **limits) -> list[Path]:
    topics, config, stream = sample
    writer = SplitWriter(folder / "run.mcap", metadata=lambda: {METADATA_NAME: config},
                         **limits)
    for topic, type_name in topics.items():
        writer.add_topic(topic, type_name)
    for log, pub, topic, data in stream:
        writer.write(topic, data, log, pub)
    writer.close()
    return writer.files


@pytest.mark.parametrize("limits", [{"max_duration_s": 0.5}, {"max_duration_s": 3.0},
                                    {"max_bytes": 300_000}])
def test_a_split_recording_is_analysed_as_the_unsplit_one(sample, limits, tmp_path):
    one = _write(sample, tmp_path / "one")
    assert one == [tmp_path / "one" / "run.mcap"]
    files = _write(sample, tmp_path / "split", **limits)
    assert len(files) > 2 and files[0] == tmp_path / "split" / "run" / "run_0.mcap"
    assert written_files(tmp_path / "split" / "run.mcap") == files
    infos = [bag_info(f, verify=True) for f in files]
    assert all(i.integrity.whole for i in infos)
    assert sum(i.messages for i in infos) == len(sample[2])
    for info in infos:
        assert any(name == METADATA_NAME for name, _ in info.metadata)
    if "max_duration_s" in limits:
        assert all(i.end_ns - i.start_ns < limits["max_duration_s"] * 1e9 for i in infos)
    want = load_run(str(one[0]))
    assert want.streamed
    for given in ([str(files[0].parent)], [str(f) for f in reversed(files)]):
        got = load_run(given)
        assert got.streamed
        assert dumps(run_metrics(got)) == dumps(run_metrics(want))
        assert np.array_equal(got.record.t, want.record.t)
        assert np.array_equal(got.record.tau, want.record.tau)
    whole = load_run([str(f) for f in files], stream=False)
    assert dumps(run_metrics(whole)) == dumps(run_metrics(want))


def test_the_command_line_takes_a_folder_or_several_files_and_refuses_one_twice(
        sample, tmp_path, capsys):
    files = _write(sample, tmp_path, max_duration_s=4.0)
    assert main(["analyze", str(files[0].parent), "--json"]) == 0
    folder = json.loads(capsys.readouterr().out)
    assert main(["analyze", *map(str, files), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == folder
    assert main(["analyze", str(files[0]), str(files[0]), "--json"]) == 1
    assert "is given twice" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError, match="holds no .mcap file"):
        load_run(str(empty))
