"""QoS override parameters in parameter files: ROS's own form accepted for the entities a node
has, checked for value; the lockstep overrides; windows of a lockstep recording by stamp."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.core.param_files import load_params_file
from nhsmc_ros.core.qos_overrides import (ENTITIES, LOCKSTEP_DEPTH, LOCKSTEP_STREAMS,
                                          check_override, lockstep_overrides, split_name)
from nhsmc_ros.resources import package_file


def test_names_split_into_topic_kind_and_policy():
    assert split_name("qos_overrides./state.publisher.reliability") == (
        "/state", "publisher", "reliability")
    assert split_name("qos_overrides./robot1/reference.subscription.depth") == (
        "/robot1/reference", "subscription", "depth")
    for bad in ("qos_overrides./state.publisher.durability", "qos_overrides./state.writer.depth",
                "qos_overrides.publisher.depth", "controller.smc.k", "qos_overrides."):
        assert split_name(bad) is None, bad


@pytest.mark.parametrize("name, value, message", [
    ("qos_overrides./state.publisher.reliability", "sometimes", "must be one of"),
    ("qos_overrides./state.publisher.depth", -1, "integer >= 0"),
    ("qos_overrides./state.publisher.depth", True, "integer >= 0"),
    ("qos_overrides./state.publisher.history", 3, "must be one of"),
    ("qos_overrides./state.publisher.durability", "volatile", "is not a QoS override"),
])
def test_a_bad_override_is_refused_saying_why(name, value, message):
    with pytest.raises(ConfigError, match=message):
        check_override("plant_node", name, value)


def test_a_node_without_such_entities_refuses_them():
    with pytest.raises(ConfigError, match="recorder has no publisher"):
        check_override("recorder", "qos_overrides./state.publisher.depth", 10)
    check_override("smc_node", "qos_overrides./state.subscription.reliability", "BEST_EFFORT")


def _file(tmp_path, sections):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(sections))
    return path


def test_a_parameter_file_with_overrides_is_read_as_the_nodes_read_it(tmp_path):
    """The README's form, and a `ros2 param dump`-like section (the node's full name, the
    overrides of every entity it declares), each on top of the shipped paper file."""
    base = yaml.safe_load(package_file("config/paper.yaml").read_text())
    base["/**/plant_node"]["ros__parameters"]["qos_overrides"] = {
        "/state": {"publisher": {"reliability": "reliable", "depth": 100}}}
    dump = {f"qos_overrides./{topic}.{kind}.{policy}": value
            for kind, topics in ENTITIES["reference_node"].items() for topic in topics
            for policy, value in (("depth", 1), ("history", "keep_last"),
                                  ("reliability", "reliable"))}
    base["/reference_node"] = {"ros__parameters": {"use_sim_time": False, **dump}}
    plain = load_params_file(package_file("config/paper.yaml"))
    assert load_params_file(_file(tmp_path, base)) == plain  # the scenario is unchanged


def test_a_parameter_file_with_a_bad_override_names_it(tmp_path):
    base = yaml.safe_load(package_file("config/paper.yaml").read_text())
    base["/**/smc_node"]["ros__parameters"]["qos_overrides"] = {
        "/wheel_torques": {"publisher": {"reliability": "lossless"}}}
    with pytest.raises(ConfigError, match=r"p.yaml: 'qos_overrides./wheel_torques.publisher."
                                          r"reliability': reliability must be one of"):
        load_params_file(_file(tmp_path, base))


def test_lockstep_makes_each_result_stream_reliable_with_a_deep_history():
    got = lockstep_overrides("smc_node", "/robot1")
    assert got == {"qos_overrides./robot1/wheel_torques.publisher.reliability": "reliable",
                   "qos_overrides./robot1/wheel_torques.publisher.depth": LOCKSTEP_DEPTH,
                   "qos_overrides./robot1/smc_state.publisher.reliability": "reliable",
                   "qos_overrides./robot1/smc_state.publisher.depth": LOCKSTEP_DEPTH}
    assert lockstep_overrides("recorder") == {}
    for node, topics in LOCKSTEP_STREAMS.items():
        assert set(topics) <= set(ENTITIES[node]["publisher"])
        for name, value in lockstep_overrides(node).items():
            check_override(node, name, value)


def test_stamped_windows_take_the_newest_window_started_by_each_state():
    from nhsmc_ros.analysis import stamped_windows

    starts = np.array([0.0, 0.5, 1.0, 3.0, 3.0])
    ends = np.array([1.0, 1.5, 2.0, 3.0, 4.0])
    t = np.array([0.0, 0.4, 0.5, 1.7, 2.5, 3.0, 3.5])
    assert stamped_windows(starts, ends, t).tolist() == [0, 0, 1, 2, -1, 4, 4]
