"""Start-up: before tracking has begun nothing releases the plant's hold, and a one-point
setpoint is held until it is replaced."""

from __future__ import annotations

import time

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
        first_ref = min(t for topic, t, _ in msgs if topic == "/reference")
        torques = [t for topic, t, _ in msgs if topic == "/wheel_torques"]
        assert torques and min(torques) >= first_ref - 5_000_000, (start, min(torques) - first_ref)
        states = [(t, m) for topic, t, m in msgs if topic == "/state"]
        moved = next(t for t, m in states if any(m.position) or any(m.velocity))
        assert moved >= first_ref, (start, moved - first_ref)  # released by tracking only
        assert sum(t < moved for t, _ in states) > 1000  # after > 1 s of holding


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
    assert "'controller.k' is not" not in smc.log()
    assert group.stop([smc.name]) == {smc.name: 0}
