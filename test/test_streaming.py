"""The analysis streams a whole recording chunk by chunk (issue 27): its figures equal those
of the analysis before it streamed (to 1e-12, test/data/streaming_golden.json) on the sample
recording, a damaged one, a MuJoCo lockstep recording (planar output, slip, reference_wait),
and each rewritten in small chunks (with and without its configuration metadata); read
chunk by chunk or whole, they are the same to the last bit, and so are the CSV columns."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test" / "helpers"))
import corruption as cc  # noqa: E402
from rechunk import rechunk  # noqa: E402

from nhsmc_ros.analysis import load_run, run_metrics  # noqa: E402
from nhsmc_ros.outputs import dumps  # noqa: E402

DATA = ROOT / "test" / "data"
NAMES = ("damaged", "mujoco_lockstep", "mujoco_small_chunks", "mujoco_small_chunks_no_metadata",
         "sample", "sample_small_chunks")


@pytest.fixture(scope="module")
def files() -> dict[str, tuple[bytes, bool]]:
    """name -> (file, whether it streams)."""
    sample = (ROOT / "bags" / "paper_demo.mcap").read_bytes()
    mujoco = (DATA / "mujoco_lockstep.mcap").read_bytes()
    damaged = next(c for c in cc.structural(cc.with_data_crc(sample))
                   if c.name == "chunk CRC wrong").data
    return {"sample": (sample, True), "mujoco_lockstep": (mujoco, True),
            "damaged": (damaged, False),
            "sample_small_chunks": (rechunk(sample, 3000), True),
            "mujoco_small_chunks": (rechunk(mujoco, 3000), True),
            "mujoco_small_chunks_no_metadata": (rechunk(mujoco, 3000, metadata=False), True)}


def _close(want, got, path=""):
    if isinstance(want, dict):
        assert set(want) == set(got), path
        for k in want:
            _close(want[k], got[k], f"{path}/{k}")
    elif isinstance(want, list):
        assert len(want) == len(got), path
        for i, (a, b) in enumerate(zip(want, got)):
            _close(a, b, f"{path}[{i}]")
    elif isinstance(want, float) and isinstance(got, float):
        assert abs(want - got) <= 1e-12 * max(1.0, abs(want)), (path, want, got)
    else:
        assert want == got, (path, want, got)


@pytest.mark.parametrize("name", NAMES)
def test_streamed_figures_equal_those_before_streaming(name, files, tmp_path):
    data, streams = files[name]
    path = tmp_path / f"{name}.mcap"
    path.write_bytes(data)
    run = load_run(str(path))
    assert run.streamed == streams
    golden = json.loads((DATA / "streaming_golden.json").read_text())
    _close(golden[name], json.loads(dumps(run_metrics(run))))
    whole = load_run(str(path), stream=False)
    assert not whole.streamed
    assert dumps(run_metrics(whole)) == dumps(run_metrics(run))
    for key in ("t", "q", "qd", "zd", "zd_dot", "e", "e_dot", "s", "t_tau", "tau", "slip"):
        a, b = getattr(run.record, key), getattr(whole.record, key)
        assert (a is None and b is None) or np.array_equal(a, b, equal_nan=True), key


def test_the_csv_and_the_plot_of_a_recording_read_chunk_by_chunk(files, tmp_path):
    from nhsmc_ros.cli import main
    from nhsmc_ros.run_outputs import PlotSamples

    path = tmp_path / "small.mcap"
    path.write_bytes(files["mujoco_small_chunks"][0])
    assert main(["analyze", str(path), "--csv", str(tmp_path / "csv"), "--plot",
                 str(tmp_path / "fig.png")]) == 0
    record = load_run(str(path), stream=False).record
    for name, cols in (("small_tracking.csv", record.tracking_columns()),
                       ("small_torques.csv", record.torque_columns())):
        rows = (tmp_path / "csv" / name).read_text().splitlines()
        assert rows[0].split(",") == list(cols) and len(rows) == 1 + len(cols["t"])
        got = np.loadtxt(tmp_path / "csv" / name, delimiter=",", skiprows=1, ndmin=2)
        np.testing.assert_array_equal(got, np.column_stack(list(cols.values())))
    assert (tmp_path / "fig.png").stat().st_size > 10_000
    plot = PlotSamples(limit=500)
    load_run(str(path), series=False, sinks=[plot])
    kept = plot.series()
    assert plot.every == 8 and len(kept["t"]) <= 500
    np.testing.assert_array_equal(kept["t"], record.t[::8])
    assert plot.label("run") == f"run (every 8th of {len(record.t)} samples)"
