"""Recordings are rosbag2-compatible: three independent readers decode identical values."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import yaml
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "nodes"))
from rosbag_tools import read_decoded  # noqa: E402
from tracking import metrics_outside_interruptions  # noqa: E402

TOPICS = ["/state", "/wheel_torques", "/reference", "/smc_state", "/diagnostics", "/odom"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from conftest import next_domain_id
    from nhsmc_ros.launcher import ros_environment

    tmp = tmp_path_factory.mktemp("rec")
    env = ros_environment(log_dir=tmp / "ros", domain_id=next_domain_id())
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    out = tmp / "demo.mcap"
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration", "2",
                           "--json", "--out", str(out), "--log-dir", str(tmp / "logs")],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    return out


def test_layout_is_rosbag2_mcap(recording):
    with open(recording, "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    assert header.profile == "ros2"
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        assert schema.name.count("/msg/") == 1
    state_schema = next(s for s in summary.schemas.values()
                        if s.name == "sensor_msgs/msg/JointState").data.decode()
    assert "=" * 80 + "\nMSG: std_msgs/Header\n" in state_schema
    assert "MSG: builtin_interfaces/Time" in state_schema
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos and {"reliability", "durability", "history", "depth"} <= set(qos[0])
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)
    bag_meta = [m for m in metadata if m.name == "rosbag2"]
    assert bag_meta
    info = yaml.safe_load(bag_meta[0].metadata["serialized_metadata"])
    info = info["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    assert info["message_count"] == summary.statistics.message_count
    topics = {c.topic for c in summary.channels.values()}
    assert {"/state", "/wheel_torques", "/reference", "/smc_state"} <= topics
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    with open(recording, "rb") as fh:  # the mcap library checks every CRC on the way
        ends = [r for r in StreamReader(fh, validate_crcs=True).records
                if isinstance(r, DataEnd)]
    assert len(ends) == 1 and ends[0].data_section_crc != 0


def _rclpy_class(type_name):
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def test_three_independent_readers_agree(recording):
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader

    ours = read_decoded(recording, ["/state", "/wheel_torques", "/reference"])
    with AnyReader([Path(recording)]) as reader:
        conns = [c for c in reader.connections
                 if c.topic in ("/state", "/wheel_torques", "/reference")]
        theirs = [(c.topic, t, reader.deserialize(raw, c.msgtype))
                  for c, t, raw in reader.messages(connections=conns)]
    with open(recording, "rb") as fh:
        raw = [(ch.topic, m.log_time, deserialize_message(m.data, _rclpy_class(s.name)))
               for s, ch, m in make_reader(fh).iter_messages(
                   topics=["/state", "/wheel_torques", "/reference"], log_time_order=True)]
    assert len(ours) == len(theirs) == len(raw) > 1000
    for (t1, l1, a), (t2, l2, b), (t3, l3, c) in zip(ours, theirs, raw):
        assert t1 == t2 == t3 and l1 == l2 == l3
        if t1 == "/reference":
            for pa, pb, pc in zip(a.points, b.points, c.points):
                assert list(pa.positions) == list(pb.positions) == list(pc.positions)
                assert list(pa.accelerations) == list(pb.accelerations) == list(
                    pc.accelerations)
            continue
        assert list(a.name) == list(b.name) == list(c.name)
        assert a.header.stamp.sec == b.header.stamp.sec == c.header.stamp.sec
        assert a.header.stamp.nanosec == b.header.stamp.nanosec == c.header.stamp.nanosec
        for field in ("position", "velocity", "effort"):
            va, vb, vc = (list(getattr(x, field)) for x in (a, b, c))
            assert va == list(np.asarray(vb)) == vc


def test_bulk_decoder_matches_reference_decoder(recording):
    from nhsmc_ros.mcap_io.bag import Bag
    from nhsmc_ros.wire.cdr import decode_joint_states

    raw = Bag(recording).read(["/state"])["/state"]
    bulk = decode_joint_states(raw.data)
    ref = read_decoded(recording, ["/state"])
    assert len(ref) == len(raw)
    assert raw.log_ns.tolist() == [t for _, t, _ in ref]
    pos = bulk.matrix("position", ["x", "y", "theta"])
    vel = bulk.matrix("velocity", ["theta", "x", "y"])
    for i, (_, _, msg) in enumerate(ref):
        assert bulk.stamp_ns[i] == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert pos[i].tolist() == list(msg.position)
        assert vel[i].tolist() == [msg.velocity[2], msg.velocity[0], msg.velocity[1]]


def test_analyze_json_plot_csv_and_compare(recording, tmp_path):
    png = tmp_path / "fig.png"
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(recording),
                           "--json", "--plot", str(png), "--csv", str(tmp_path / "csv")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout)
    from nhsmc_ros.analysis import load_run, run_metrics
    from nhsmc_ros.outputs import dumps

    assert m == json.loads(dumps(run_metrics(load_run(str(recording)))))
    loop = m["loop"]
    if loop["interruptions"]:  # a stalled process (CI once reached only at 0.42 s)
        assert f"interrupted {loop['interruptions']} time(s)" in proc.stderr, proc.stderr
    else:
        assert "interrupted" not in proc.stderr, proc.stderr
    tracked = metrics_outside_interruptions(str(recording))
    assert tracked["reaching_time_s"] is not None and tracked["reaching_time_s"] <= 0.3, loop
    assert loop["latency_p50_ms"] > 0.0
    assert png.read_bytes()[:4] == b"\x89PNG"
    header = (tmp_path / "csv" / "demo_tracking.csv").read_text().splitlines()[0]
    assert header.startswith("t,q_x,q_y,q_theta,") and ",e_y,e_theta," in header
    assert (tmp_path / "csv" / "demo_torques.csv").read_text().startswith(
        "t,tau_wheel_1,tau_wheel_2")
    assert m["configuration"] == "recording (/smc_node)"
    table = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(recording),
                            "--compare", str(recording)], capture_output=True, text=True,
                           timeout=120)
    assert table.returncode == 0, table.stderr
    assert "latency_p99_ms" in table.stdout and table.stdout.count("demo.mcap") == 2


def test_killed_recorder_file_is_salvaged(tmp_path, group):
    from nhsmc_ros.resources import package_file

    out = tmp_path / "killed.mcap"
    ros = ["--ros-args", "--params-file", str(package_file("config/paper.yaml"))]
    group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                       [*ros, "-p", f"output:={out}", "-p", "topics:=['/state']"])
    group.start_module("plant_node", "nhsmc_ros.nodes.plant_node", ros)
    ready = group.wait_ready({"/plant_node": "active"}, {"/recorder": ["/state"]})
    assert ready.ready, ready.describe()
    time.sleep(2.0)
    t_kill = time.time_ns()
    group.kill("recorder")
    group.stop(["plant_node"])
    # the analysis reads the intact part with a warning (it has no reference and no torque
    # here, so it then says that), --strict refuses the file for its damage
    read = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(out)],
                          capture_output=True, text=True, timeout=60)
    assert read.returncode != 0 and "Traceback" not in read.stderr
    assert "has no /reference, /wheel_torques" in read.stderr, read.stderr
    strict = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(out),
                             "--strict"], capture_output=True, text=True, timeout=60)
    assert strict.returncode != 0 and "Traceback" not in strict.stderr
    fixed = tmp_path / "fixed.mcap"
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "recover", str(out),
                           str(fixed)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    msgs = read_decoded(fixed, ["/state"])
    assert len(msgs) > 1000
    assert t_kill - msgs[-1][1] < 0.5e9  # flushed every 100 ms (later on a loaded machine)


@pytest.mark.parametrize("content,needle", [
    (b"hello world, not a bag", "not an MCAP file"),
    (b"\x89MCAP0\r\n" + b"\x01" * 40, "truncated"),
])
def test_bad_files_give_one_clear_error(tmp_path, content, needle):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    for cmd in (["analyze", str(path)], ["analyze", str(path), "--json"],
                ["replay", str(path)]):
        proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", *cmd],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode != 0
        assert needle in proc.stderr and str(path) in proc.stderr
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_corrupt_chunk_is_dropped_and_reported(recording, tmp_path):
    with open(recording, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    chunk = max(chunks, key=lambda c: c.chunk_length)  # a chunk holding /state and torques
    data = bytearray(recording.read_bytes())
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[mid:mid + 64] = b"\xff" * 64
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(path),
                           "--json"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    assert f"warning: {path} is damaged" in proc.stderr
    damage = json.loads(proc.stdout)["damage"]
    assert any(f"chunk at offset {chunk.chunk_start_offset} dropped" in p
               for p in damage["problems"])
    assert damage["lost"]["/state"]["messages"] > 0
    strict = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(path),
                             "--strict"], capture_output=True, text=True, timeout=60)
    assert strict.returncode == 1 and len(strict.stderr.strip().splitlines()) == 1


def test_replay_into_a_fresh_controller_reproduces_the_torques(recording, tmp_path, group):
    from nhsmc_ros.resources import package_file

    out = tmp_path / "replayed.mcap"
    ros = ["--ros-args", "--params-file", str(package_file("config/paper.yaml"))]
    group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                       [*ros, "-p", f"output:={out}", "-p", "topics:=['/wheel_torques']"])
    # on the recording's clock: on wall time each replayed state is older than max_state_age
    group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [*ros, "-p", "use_sim_time:=true"])
    ready = group.wait_ready({"/smc_node": "active"},
                             {"/recorder": ["/wheel_torques"]})
    assert ready.ready, ready.describe()
    # the player starts once it sees the SMC's subscriptions; the SMC's side of the match can
    # come later, and a first window missed moves eps(t)'s time origin (as before this wait)
    time.sleep(0.5)
    player = group.start(
        "player", [sys.executable, "-m", "nhsmc_ros.cli", "replay", str(recording), "--clock",
                   "--topics", "/state", "/reference"])
    player.popen.wait(timeout=60)
    assert player.returncode == 0, player.log()
    done = next(line for line in player.log().splitlines() if "done: played" in line)
    assert "/reference" in done and "/state" in done, done  # what it played, per topic
    time.sleep(0.3)
    group.stop(["smc_node"])
    group.stop(["recorder"], timeout=10)
    original = {}
    for _, _, m in read_decoded(recording, ["/wheel_torques"]):
        original[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = list(m.effort)
    replayed = {}
    for _, _, m in read_decoded(out, ["/wheel_torques"]):
        replayed[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = list(m.effort)
    common = sorted(set(original) & set(replayed))
    assert len(common) > 0.5 * len(original)  # best effort: a loaded machine loses some
    diff = np.array([np.abs(np.subtract(original[k], replayed[k])).max() for k in common])
    scale = np.array([np.abs(original[k]).max() for k in common]) + 1.0
    assert np.mean(diff <= 1e-9 * scale) > 0.99, np.sort(diff)[-10:]


def test_recorder_names_its_file_by_time_and_never_overwrites(tmp_path, group):
    work = tmp_path / "work"
    work.mkdir()
    ros = ["--ros-args", "-p", "topics:=['/state']"]
    rec = group.start_module("rec1", "nhsmc_ros.nodes.recorder", ros, cwd=work)
    assert group.wait_ready(exists=["/recorder"]).ready, rec.log()
    assert group.stop(["rec1"], timeout=10)["rec1"] == 0
    made = list(work.glob("nhsmc_*.mcap"))
    assert len(made) == 1 and re.fullmatch(r"nhsmc_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d\.mcap",
                                           made[0].name), made
    existing = work / "keep.mcap"
    existing.write_bytes(b"an earlier recording")
    rec = group.start_module("rec2", "nhsmc_ros.nodes.recorder",
                             [*ros, "-p", "output:=keep.mcap"], cwd=work)
    rec.popen.wait(timeout=30)
    assert rec.returncode == 1, rec.log()
    assert "keep.mcap exists: refusing to overwrite it" in rec.log()
    assert "Traceback" not in rec.log()
    assert existing.read_bytes() == b"an earlier recording"
    rec = group.start_module("rec3", "nhsmc_ros.nodes.recorder",
                             [*ros, "-p", "output:=keep.mcap", "-p", "overwrite:=true"], cwd=work)
    assert group.wait_ready(exists=["/recorder"]).ready, rec.log()
    assert group.stop(["rec3"], timeout=10)["rec3"] == 0
    assert existing.read_bytes().startswith(b"\x89MCAP0\r\n")


def test_demo_refuses_an_existing_output(tmp_path, ros_env):
    out = tmp_path / "demo.mcap"
    out.write_bytes(b"keep me")
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration", "1",
                           "--out", str(out)], capture_output=True, text=True, timeout=60,
                          env=ros_env)
    assert proc.returncode == 2 and "refusing to overwrite" in proc.stderr, proc.stderr
    assert out.read_bytes() == b"keep me"


def test_a_recording_cut_in_half_is_analysed_from_its_intact_part_with_a_warning(tmp_path):
    """As the README promises for a damaged file: the intact part (what `recover` keeps) is
    analysed, the damage said in the warning and the JSON; --strict refuses the file."""
    from nhsmc_ros.resources import package_file

    data = package_file("bags/paper_demo.mcap").read_bytes()
    half = tmp_path / "half.mcap"
    half.write_bytes(data[:len(data) // 2])
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(half),
                           "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    assert "is truncated" in metrics["damage"]["problems"][0]
    assert "read from its intact part" in metrics["damage"]["problems"][0]
    assert "warning" in proc.stderr and str(half) in proc.stderr
    whole = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze",
                            str(package_file("bags/paper_demo.mcap")), "--json"],
                           capture_output=True, text=True, timeout=120)
    assert 1000 < metrics["samples"] < json.loads(whole.stdout)["samples"]
    strict = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(half),
                             "--strict"], capture_output=True, text=True, timeout=120)
    assert strict.returncode == 1 and "--strict" in strict.stderr, strict.stderr


def test_the_recorder_splits_without_losing_a_message_at_a_boundary(tmp_path, group, ros_env):
    """max_bag_duration: a new complete file every 0.4 s of log time; the 1500 reliable
    messages of a 1 kHz publisher are each in exactly one of them, in order."""
    from nhsmc_ros.mcap_io.bag import Bag
    from nhsmc_ros.mcap_io.info import bag_info
    from nhsmc_ros.mcap_io.split import written_files
    from nhsmc_ros.wire.cdr import decode_joint_states

    out = tmp_path / "split.mcap"
    rec = group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                             ["--ros-args", "-p", f"output:={out}", "-p", "topics:=['/bench']",
                              "-p", "max_bag_duration:=0.4"])
    assert group.wait_ready(exists=["/recorder"]).ready, rec.log()
    flood = subprocess.run([sys.executable, str(Path(__file__).resolve().parents[2] /
                                                "benchmarks" / "flood.py"), "1500", "1000"],
                           capture_output=True, text=True, timeout=120, env=ros_env)
    assert flood.returncode == 0, flood.stderr
    time.sleep(0.5)
    assert group.stop(["recorder"], timeout=20)["recorder"] == 0, rec.log()
    files = written_files(out)
    assert len(files) >= 3 and files[0] == tmp_path / "split" / "split_0.mcap", files
    stamps = []
    for f in files:
        assert bag_info(f, verify=True).integrity.whole, f
        with Bag(f) as bag:
            stamps += decode_joint_states(bag.read(["/bench"])["/bench"].data).stamp_ns.tolist()
    assert stamps == list(range(1500))
    assert f"wrote 1500 messages to {len(files)} files" in rec.log()
