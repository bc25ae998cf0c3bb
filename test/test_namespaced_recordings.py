"""Recordings of a namespaced loop (`ros2 launch ... namespace:=robot1`), and of several robots
in one file: the analysis finds the loop's topics under their namespace, and refuses only a
file of several loops without a choice, naming them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from nhsmc_ros.analysis import load_run, loop_namespace, run_metrics
from nhsmc_ros.mcap_io.errors import BagError

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "paper_demo.mcap"


def renamed(out: Path, prefixes: list[str], config_node: str | None = None) -> Path:
    """The sample recording with each of its topics under each prefix (the mcap library's
    Writer, as another recorder would write it); `config_node`: the recorder's configuration
    metadata naming that controller."""
    with open(BAG, "rb") as fh, open(out, "wb") as dst:
        reader = make_reader(fh)
        writer = Writer(dst)
        writer.start(profile="ros2", library="test")
        schemas: dict[int, int] = {}
        channels: dict[tuple[int, str], int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding,
                                                            schema.data)
            for prefix in prefixes:
                topic = channel.topic if channel.topic == "/diagnostics" else \
                    prefix + channel.topic
                key = (channel.id, prefix)
                if key not in channels:
                    channels[key] = writer.register_channel(
                        topic, channel.message_encoding,
                        schemas.get(schema.id, 0) if schema is not None else 0,
                        dict(channel.metadata))
                writer.add_message(channels[key], message.log_time, message.data,
                                   message.publish_time, message.sequence)
        if config_node is not None:
            from nhsmc_ros.wire.configuration import METADATA_NAME, configuration_text
            from nhsmc_ros.core.param_table import resolve
            from nhsmc_ros.core.param_files import load_params_file

            values = resolve(load_params_file(ROOT / "config" / "paper.yaml"))
            writer.add_metadata(METADATA_NAME, {config_node: configuration_text(
                config_node, "controller", values)})
        writer.finish()
    return out


@pytest.fixture(scope="module")
def plain():
    return run_metrics(load_run(str(BAG)))


def test_a_namespaced_recording_gives_the_metrics_of_the_same_loop_unnamespaced(tmp_path,
                                                                               plain):
    got = run_metrics(load_run(str(renamed(tmp_path / "robot1.mcap", ["/robot1"]))))
    assert got["rms_e"] == plain["rms_e"] and got["samples"] == plain["samples"]


def test_several_loops_are_refused_naming_them_unless_one_is_chosen(tmp_path, plain):
    both = renamed(tmp_path / "both.mcap", ["/robot1", "/robot2"])
    with pytest.raises(BagError, match=r"holds the loops of namespaces /robot1, /robot2: "
                                       r"choose one \(--namespace\)"):
        load_run(str(both))
    got = run_metrics(load_run(str(both), namespace="robot2"))
    assert got["rms_e"] == plain["rms_e"]
    with pytest.raises(BagError, match="holds no loop under namespace /robot3"):
        load_run(str(both), namespace="/robot3")


def test_the_recorded_controller_chooses_its_own_loop(tmp_path, plain):
    both = renamed(tmp_path / "both.mcap", ["/robot1", "/robot2"], "/robot2/smc_node")
    run = load_run(str(both))
    assert run.configuration_source == "recording (/robot2/smc_node)"
    assert run_metrics(run)["rms_e"] == plain["rms_e"]


def test_namespaces_from_topics_alone():
    topics = ["/a/state", "/a/reference", "/a/wheel_torques", "/a/smc_state", "/b/state",
              "/state", "/reference", "/wheel_torques"]
    with pytest.raises(BagError, match="namespaces /, /a"):
        loop_namespace("f", topics, {})
    assert loop_namespace("f", topics, {}, "/") == ""
    assert loop_namespace("f", topics[:4], {}) == "/a"


def test_nhsmc_analyze_takes_namespace(tmp_path, plain):
    import subprocess
    import sys

    both = renamed(tmp_path / "both.mcap", ["/robot1", "/robot2"])
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(both),
                           "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "/robot1, /robot2" in proc.stderr, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(both),
                           "--json", "--namespace", "/robot1"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["rms_e"] == plain["rms_e"]
