"""Managed nodes driven with plain rclpy lifecycle clients (lifecycle_msgs services and the
transition_event topic), the presets every node applies, and a recorder meeting unusual
QoS."""

from __future__ import annotations

import json
import subprocess

from conftest import probe_cmd
from rosbag_tools import read_decoded
from test_loop import paper_params

from nhsmc_ros.core.param_table import resolve, scenario_names

def probe(group, *args, timeout=120):
    proc = subprocess.run(probe_cmd(*args), capture_output=True, text=True, timeout=timeout,
                          env=group.env)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_smc_node_through_every_transition(group):
    """The stale-state watchdog is off (state_timeout 0): the probe feeds no state while it
    calls a transition, and the only zero torque is then deactivate's own."""
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [
        "--ros-args", "--params-file", paper_params(), "-p", "autostart:=false",
        "-p", "state_timeout:=0.0"])
    out = probe(group, "smc_lifecycle")
    steps = {(s["transition"], s["success"]): s for s in out["steps"]}
    assert [(s["transition"], s["success"], s["state"]) for s in out["steps"]] == [
        (None, True, "unconfigured"), ("configure", False, "unconfigured"),
        ("configure", True, "inactive"), ("activate", True, "active"),
        ("deactivate", True, "inactive"), ("cleanup", True, "unconfigured"),
        ("unconfigured_shutdown", True, "finalized")], out["steps"]
    assert steps[(None, True)]["torques_after"] == 0  # unconfigured: nothing
    assert steps[("configure", True)]["torques_after"] == 0  # inactive: nothing
    assert steps[("activate", True)]["torques_after"] > 50  # active: law (14)
    deactivated = steps[("deactivate", True)]
    # answers to the last states fed may still be in flight; the last torque is one zero
    assert deactivated["during"][-1] == [0.0, 0.0], deactivated["during"]
    assert deactivated["during"].count([0.0, 0.0]) == 1, deactivated["during"]
    assert deactivated["torques_after"] == 0  # ... then silence
    assert steps[("cleanup", True)]["torques_after"] == 0
    assert "configure failed: controller.smc.k must be positive definite" in smc.log()
    assert ["unconfigured", "configuring"] in out["events"]
    assert ["active", "deactivating"] in out["events"] and ["inactive", "cleaningup"] in \
        out["events"] and ["unconfigured", "shuttingdown"] in out["events"]
    assert smc.returncode is None  # finalized, still answering services until stopped
    assert group.stop(["smc_node"])["smc_node"] == 0


def test_plant_node_steps_only_while_active(group):
    group.start_module("plant_node", "nhsmc_ros.nodes.plant_node", [
        "--ros-args", "--params-file", paper_params(), "-p", "autostart:=false",
        "-p", "wait_for_command:=false"])
    steps = probe(group, "plant_lifecycle")["steps"]
    assert [(s["transition"], s["state"]) for s in steps] == [
        (None, "unconfigured"), ("configure", "inactive"), ("activate", "active"),
        ("deactivate", "inactive"), ("activate", "active"), ("active_shutdown", "finalized")]
    rates = [s["states_per_s"] for s in steps]
    assert rates[0] == rates[1] == rates[3] == rates[5] == 0, rates
    assert rates[2] > 300 and rates[4] > 300, rates  # 1 kHz less a loaded machine's losses
    assert group.stop(["plant_node"])["plant_node"] == 0


def test_transitions_never_meet_a_callback_still_queued(group):
    """Twenty deactivate-activate pairs of each loop node while it runs (a plant's tick queued
    before its deactivation once ran after it, with its timer gone, 3 times in 9): no
    callback fails."""
    ros = ["--ros-args", "--params-file", paper_params()]
    group.start_module("plant_node", "nhsmc_ros.nodes.plant_node",
                       [*ros, "-p", "wait_for_command:=false", "-p", "thread_priority:=0",
                        "-p", "diagnostics_period:=0.5"])
    group.start_module("smc_node", "nhsmc_ros.nodes.smc_node",
                       [*ros, "-p", "thread_priority:=0", "-p", "diagnostics_period:=0.5"])
    group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                       [*ros, "-p", "diagnostics_period:=0.5"])
    ready = group.wait_ready({"/plant_node": "active", "/smc_node": "active",
                              "/reference_node": "active"})
    assert ready.ready, ready.describe()
    for name in ("plant_node", "smc_node", "reference_node"):
        out = probe(group, "cycles", name, "20")
        assert out["states"] == ["inactive", "active"] * 20, out["states"]
        assert out["diagnostics"].get("lifecycle") == "active", out
        assert int(out["diagnostics"].get("callback_errors", 0)) == 0, (name, out)
    codes = group.stop()
    assert all(c == 0 for c in codes.values()), codes


def test_system_type_alone_gives_every_node_the_systems_preset(group):
    """`system.type:=diffdrive` and nothing else: each node runs what `nhsmc simulate
    --system diffdrive` runs (the resolved configuration each publishes)."""
    args = ["--ros-args", "-p", "system.type:=diffdrive"]
    for name in ("plant_node", "smc_node", "reference_node"):
        group.start_module(name, f"nhsmc_ros.nodes.{name}", args)
    found = probe(group, "configurations", "3")
    simulate = resolve({"system.type": "diffdrive"})
    assert simulate["controller.smc.k"] == [5.0, 5.0]  # the preset, not the wmr default
    assert set(found) == {"/plant_node", "/smc_node", "/reference_node"}
    checked = 0
    for node, config in found.items():
        for name, value in config["parameters"].items():
            if name in scenario_names():
                assert value == simulate[name], (node, name, value, simulate[name])
                checked += 1
    assert found["/smc_node"]["parameters"]["controller.smc.switching"] == "saturation"
    assert found["/smc_node"]["parameters"]["controller.torque_limit"] == [20.0, 20.0]
    assert found["/reference_node"]["parameters"]["reference.type"] == "sinusoid"
    assert found["/smc_node"]["role"] == "controller"
    assert checked > 30
    group.stop()


def test_the_recorder_records_a_topic_of_unusual_qos(group, tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "odd.mcap"
    rec = group.start_module("recorder", "nhsmc_ros.nodes.recorder", [
        "--ros-args", "-p", f"output:={out}", "-p", "topics:=['/odd_qos']"])
    assert group.wait_ready(exists=["/recorder"]).ready, rec.log()
    sent = probe(group, "odd_qos", "1.5")
    assert sent["matched"] == 1
    assert rec.returncode is None, rec.log()
    assert group.stop(["recorder"], timeout=10.0) == {"recorder": 0}
    assert "failed" not in rec.log() and "Traceback" not in rec.log()
    got = [m.data for _, _, m in read_decoded(out, ["/odd_qos"])]
    assert len(got) > 0.5 * sent["sent"]
    with open(out, "rb") as fh:
        channel = next(iter(make_reader(fh).get_summary().channels.values()))
    import yaml

    offered = yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]
    assert offered["liveliness"] == "manual_by_topic" and offered["lifespan"]["sec"] == 3600
