"""Start-up: before tracking has begun nothing releases the plant's hold, and a one-point
setpoint is held until it is replaced."""

from __future__ import annotations

import subprocess
import time

from conftest import probe_cmd
from rosbag_tools import read_decoded
from test_loop import paper_params, start_reference


def test_nothing_releases_the_plant_before_tracking_begins(group, tmp_path):
    """The SMC's stale-state watchdog fires constantly here (0.5 ms timeout) while it waits
    for a reference: it must not publish the zero torque that would start the plant."""
    ros = ["--ros-args", "--params-file", paper_params()]
    for start in range(3):
        out = tmp_path / f"start{start}.mcap"
        rec = group.start_module(f"recorder{start}", "nhsmc_ros.nodes.recorder", [
            *ros, "-p", f"output:={out}",
            "-p", "topics:=['/state','/wheel_torques','/reference']"])
        plant = group.start_module(f"plant{start}", "nhsmc_ros.nodes.plant_node", ros)
        smc = group.start_module(f"smc{start}", "nhsmc_ros.nodes.smc_node", [
            *ros, "-p", "state_timeout:=0.0005", "-p", "watchdog_period:=0.001"])
        ready = group.wait_ready({"/plant_node": "active", "/smc_node": "active"},
                                 {"/recorder": ["/state", "/wheel_torques"]})
        assert ready.ready, ready.describe() + rec.log() + plant.log() + smc.log()
        assert smc.wait_for_log("waiting", 20.0), smc.log()  # says what it waits for
        time.sleep(0.5)
        ref = start_reference(group, f"reference{start}")
        time.sleep(1.0)
        codes = group.stop([ref.name, smc.name, plant.name])
        codes.update(group.stop([rec.name], timeout=10.0))
        assert all(c == 0 for c in codes.values()), codes
        msgs = read_decoded(out)
        # receive times at the recorder, one subscription per topic: under load their order
        # across topics may swap by some ms (a CI run: a moved state 2.9 ms before the first
        # window). A torque sent while waiting would come at least the 0.5 s slept before the
        # reference started, so 0.1 s of slack still catches it
        slack = 100_000_000
        first_ref = min(t for topic, t, _ in msgs if topic == "/reference")
        torques = [t for topic, t, _ in msgs if topic == "/wheel_torques"]
        assert torques and min(torques) >= first_ref - slack, (start, min(torques) - first_ref)
        states = [(t, m) for topic, t, m in msgs if topic == "/state"]
        moved = next(t for t, m in states if any(m.position) or any(m.velocity))
        assert moved >= first_ref - slack, (start, moved - first_ref)  # released by tracking
        assert sum(t < moved for t, _ in states) > 1000  # after > 1 s of holding


def test_qos_overrides_in_a_parameter_file_are_applied_and_a_wrong_one_is_warned_about(
        group, tmp_path):
    """ROS's `qos_overrides.<topic>.publisher.<policy>` (the README's form, and what
    `ros2 param dump` writes) is applied without a word; one naming a topic the node has no
    entity on is warned about once the node's entities exist (after configure)."""
    from mcap.reader import make_reader

    qos = tmp_path / "qos.yaml"
    qos.write_text("/**/plant_node:\n  ros__parameters:\n    qos_overrides:\n"
                   "      /state:\n        publisher:\n          reliability: reliable\n"
                   "          depth: 50\n"
                   "      /stat:\n        publisher:\n          depth: 5\n")
    out = tmp_path / "qos.mcap"
    ros = ["--ros-args", "--params-file", paper_params(), "--params-file", str(qos)]
    rec = group.start_module("recorder", "nhsmc_ros.nodes.recorder", [
        *ros, "-p", f"output:={out}", "-p", "topics:=['/state']"])
    plant = group.start_module("plant", "nhsmc_ros.nodes.plant_node", ros)
    ready = group.wait_ready({"/plant_node": "active"}, {"/recorder": ["/state"]})
    assert ready.ready, ready.describe() + plant.log() + rec.log()
    assert plant.wait_for_log("'qos_overrides./stat.publisher.depth' is not a parameter of "
                              "plant_node", 10.0), plant.log()
    assert "/state.publisher" not in plant.log() and "not a parameter" not in rec.log()
    codes = group.stop([plant.name])
    codes.update(group.stop([rec.name], timeout=10.0))
    assert all(c == 0 for c in codes.values()), codes
    with open(out, "rb") as fh:
        channels = make_reader(fh).get_summary().channels.values()
    offered = next(c for c in channels if c.topic == "/state").metadata["offered_qos_profiles"]
    assert "reliability: reliable" in offered, offered


def test_a_dump_of_the_running_nodes_starts_them_again_without_a_word(group, tmp_path):
    """A user's habit: tune, `ros2 param dump` every node, launch with the dump. The dump
    (QoS overrides of every entity included) is accepted by the launch plan and `simulate`'s
    check, and the nodes started from it alone come up active with no unknown parameter."""
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.launch_plan import launch_plan

    names = ("plant_node", "smc_node", "reference_node")
    ros = ["--ros-args", "--params-file", paper_params(), "-p", "thread_priority:=0"]
    for name in names:
        group.start_module(name, f"nhsmc_ros.nodes.{name}", ros)
    assert group.wait_ready({f"/{n}": "active" for n in names}).ready
    dump = tmp_path / "dump.yaml"
    proc = subprocess.run(probe_cmd("dump", str(dump), *names), capture_output=True,
                          text=True, timeout=120, env=group.env)
    assert proc.returncode == 0, proc.stderr
    text = dump.read_text()
    assert "qos_overrides:" in text and "/reference:" in text and "/wheel_torques:" in text
    load_params_file(dump)
    assert [p.executable for p in launch_plan(str(dump), record=False)] == list(names)
    codes = group.stop(list(names))
    assert all(c == 0 for c in codes.values()), codes
    again = {name: group.start_module(f"{name}_again", f"nhsmc_ros.nodes.{name}",
                                      ["--ros-args", "--params-file", str(dump)])
             for name in names}
    assert group.wait_ready({f"/{n}": "active" for n in names}).ready
    codes = group.stop([p.name for p in again.values()])
    assert all(c == 0 for c in codes.values()), codes
    for name, proc in again.items():
        assert "not a parameter" not in proc.log() and "typo" not in proc.log(), proc.log()


def test_every_parameter_a_node_does_not_declare_is_warned_about(group, tmp_path):
    """rclpy ignores an override of an undeclared parameter: a typo'd gain would pass."""
    typo = tmp_path / "typo.yaml"
    typo.write_text("/**/smc_node:\n  ros__parameters:\n    controller:\n      kk: [1.0, 1.0]\n")
    smc = group.start_module("smc", "nhsmc_ros.nodes.smc_node", [
        "--ros-args", "--params-file", paper_params(), "--params-file", str(typo),
        "-p", "state_timout:=0.1", "-p", "state_timeout:=0.1"])
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()
    assert smc.wait_for_log("'controller.kk' is not a parameter of smc_node", 10.0), smc.log()
    assert smc.wait_for_log("'state_timout' is not a parameter of smc_node", 10.0), smc.log()
    assert "'state_timeout' is not" not in smc.log()
    assert "'controller.smc.k' is not" not in smc.log()
    assert group.stop([smc.name]) == {smc.name: 0}


def test_a_node_given_a_former_parameter_name_refuses_to_start_naming_the_new_one(group,
                                                                                    tmp_path):
    """Run on the default gains instead of the user's, never: a file or -p with law (14)'s
    old flat names stops the node at start-up (exit 2), naming the new names."""
    old = tmp_path / "old.yaml"
    old.write_text("/**/smc_node:\n  ros__parameters:\n    controller:\n      k: [12.0, 12.0]\n")
    smc = group.start_module("smc", "nhsmc_ros.nodes.smc_node", [
        "--ros-args", "--params-file", paper_params(), "--params-file", str(old),
        "-p", "controller.switching:=tanh"])
    smc.popen.wait(timeout=60)
    assert smc.returncode == 2, smc.log()
    assert ("[FATAL] invalid configuration: renamed parameter(s): controller.k is now "
            "controller.smc.k, controller.switching is now controller.smc.switching") in smc.log()
    assert "Traceback" not in smc.log()
