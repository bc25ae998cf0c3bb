"""The launch file's plan run as real processes: sim time, namespaces, and what a waiting node
says."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from rosbag_tools import read_decoded, stamp_ns
from test_loop import paper_params, ran_for

from nhsmc_ros.core.errors import ConfigError
from nhsmc_ros.launch_plan import launch_plan
from nhsmc_ros.resources import package_file

def start_plan(group, plans, name_prefix="", extra=None, tracking=True):
    """The plan's processes, ready by ROS: the managed nodes active, the recorder in the
    graph, and (`tracking`) the SMC tracking."""
    procs = []
    for p in plans:
        name = name_prefix + p.executable
        procs.append(group.start_module(name, f"nhsmc_ros.nodes.{p.executable}",
                                        p.ros_args((extra or {}).get(p.executable))))
    fqn = {p.executable: f"{p.namespace}/{p.executable}" for p in plans}
    ready = group.wait_ready(
        {n: "active" for e, n in fqn.items() if e != "recorder"},
        modes={fqn["smc_node"]: "tracking"} if tracking else None,
        exists=[n for e, n in fqn.items() if e == "recorder"])
    assert ready.ready, ready.describe() + "".join(p.log() for p in procs)
    return procs


def test_use_sim_time_runs_every_node_on_the_plants_clock(group, tmp_path):
    out = tmp_path / "sim.mcap"
    plans = launch_plan(paper_params(), use_sim_time="true", output=str(out))
    plant = next(p for p in plans if p.executable == "plant_node")
    assert "use_sim_time" not in plant.overrides and plant.overrides["publish_clock"] is True
    assert all(p.overrides.get("use_sim_time") is True for p in plans if p is not plant)
    assert next(p for p in plans if p.executable == "reference_node").overrides[
        "wait_for_subscribers"] == 2  # the SMC and the recorder
    # a user who sets use_sim_time on every node, the plant too, gets the same loop
    start_plan(group, plans, extra={"plant_node": {"use_sim_time": True}})
    ran_for(group, 2000)
    codes = group.stop(["reference_node", "smc_node", "plant_node"])
    codes.update(group.stop(["recorder"], timeout=10.0))
    assert all(c == 0 for c in codes.values()), codes
    msgs = read_decoded(out, ["/state", "/clock", "/smc_state"])
    states = [(t, m) for topic, t, m in msgs if topic == "/state"]
    assert len(states) > 1000
    assert stamp_ns(states[0][1]) < 1e9  # simulation time starts at 0, not the epoch
    assert all(t < 1e12 for t, _ in states)  # the recorder's log time is the /clock too
    assert any(topic == "/clock" for topic, _, _ in msgs)
    sliding = [m for topic, _, m in msgs if topic == "/smc_state"]
    errors = sorted(abs(v) for m in sliding[-500:] for v in m.position[:2])
    assert errors[len(errors) // 2] < 0.05  # tracking (untracked: ~2); late answers add error


def test_waiting_nodes_say_what_they_wait_for(group):
    ros = ["--ros-args", "--params-file", paper_params()]
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", ros)
    plant = group.start_module("plant_node", "nhsmc_ros.nodes.plant_node",
                               [*ros, "-r", "__ns:=/elsewhere", "-p", "use_sim_time:=true"])
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                             [*ros, "-r", "__ns:=/other", "-p", "wait_for_subscribers:=1"])
    assert smc.wait_for_log("waiting", 20.0), smc.log()
    assert plant.wait_for_log("waiting", 20.0), plant.log()
    assert ref.wait_for_log("waiting", 20.0), ref.log()
    assert "for a state on /state (0 publishers) and a reference on /reference (0 " \
        "publishers)" in smc.log(), smc.log()
    assert "for /clock (use_sim_time is true and this plant does not publish it" in plant.log()
    assert "for 1 subscribers of /other/reference (0 matched)" in ref.log(), ref.log()
    group.stop()


def test_launch_plan_refuses_a_missing_parameter_file(tmp_path):
    import pytest

    with pytest.raises(ValueError, match="no such file"):
        launch_plan(str(tmp_path / "missing.yaml"))
    with pytest.raises(ValueError, match="not true or false"):
        launch_plan(str(package_file("config/paper.yaml")), use_sim_time="ture")


def test_more_params_is_a_second_file_over_params_for_every_node(tmp_path):
    """more_params:=config/super_twisting.yaml: every node gets both files in that order (as
    ros2 run with two --params-file); a missing one is refused naming the argument."""
    overlay = str(package_file("config/super_twisting.yaml"))
    figure8 = str(package_file("config/diffdrive_figure8.yaml"))
    for p in launch_plan(figure8, more_params=overlay, record=False):
        assert p.params_files == (figure8, overlay), p
        args = p.ros_args()
        assert args.index(figure8) < args.index(overlay) and args.count("--params-file") == 2
    assert all(p.params_files == (figure8,) for p in launch_plan(figure8))
    with pytest.raises(ConfigError, match="more_params:=.*missing.yaml: no such file"):
        launch_plan(figure8, more_params=str(tmp_path / "missing.yaml"))
    text = (Path(__file__).resolve().parents[2] / "launch" / "nhsmc.launch.py").read_text()
    assert 'DeclareLaunchArgument("more_params"' in text and '"more_params"' in text


def test_the_recommended_law_over_a_robots_file_runs_on_its_robot(group):
    """smc_node given diffdrive_figure8.yaml and then super_twisting.yaml (the plan's two
    --params-file) runs the look-ahead robot's super-twisting law in acceleration units."""
    plans = launch_plan(str(package_file("config/diffdrive_figure8.yaml")),
                        more_params=str(package_file("config/super_twisting.yaml")),
                        record=False)
    procs = start_plan(group, plans)
    smc = next(p for p in procs if p.name == "smc_node")
    assert "SMC for diffdrive" in smc.log() and "law super_twisting" in smc.log(), smc.log()
    assert "gains in acceleration units (u times the output inertia 16.55)" in smc.log()


def test_plant_false_leaves_the_plant_to_the_users_robot():
    plans = launch_plan(str(package_file("config/robot/diffbot.yaml")), plant="false")
    assert [p.executable for p in plans] == ["recorder", "smc_node", "reference_node"]
    sim = {p.executable: p for p in launch_plan(paper_params(), plant=False,
                                                use_sim_time=True)}
    assert sim["smc_node"].overrides["use_sim_time"] is True  # the robot's simulator's /clock
    text = (Path(__file__).resolve().parents[2] / "launch" / "nhsmc.launch.py").read_text()
    assert '"plant"' in text and 'DeclareLaunchArgument("plant"' in text


def test_the_launch_ends_saying_which_node_exited_and_why():
    from nhsmc_ros.launch_plan import exit_reason

    assert exit_reason("plant_node", 2).startswith(
        "plant_node refused its configuration (exit code 2): the loop cannot run without it")
    assert exit_reason("recorder", 1).startswith("recorder failed (exit code 1)")
    assert exit_reason("smc_node", -9).startswith("smc_node was killed by signal 9")
    assert exit_reason("reference_node", 0).startswith("reference_node stopped")
    launch_file = (Path(__file__).resolve().parents[2] / "launch" / "nhsmc.launch.py")
    text = launch_file.read_text()
    assert "OnProcessExit" in text and "exit_reason(name, event.returncode)" in text


def test_overwrite_is_a_launch_argument_of_the_recorder(tmp_path):
    plans = {p.executable: p for p in launch_plan(paper_params(), output="x.mcap",
                                                   overwrite="true")}
    assert plans["recorder"].overrides == {"output": "x.mcap", "overwrite": True}
    plans = {p.executable: p for p in launch_plan(paper_params(), output="x.mcap")}
    assert "overwrite" not in plans["recorder"].overrides
    with pytest.raises(ConfigError, match="overwrite:='maybe' is not true or false"):
        launch_plan(paper_params(), overwrite="maybe")


def test_two_robots_in_two_namespaces_each_run_their_parameter_file(group, tmp_path):
    out = tmp_path / "two.mcap"
    diffdrive = str(package_file("config/diffdrive.yaml"))
    robot1 = launch_plan(diffdrive, record=False, namespace="robot1")
    robot2 = launch_plan(paper_params(), record=False, namespace="/robot2/")
    assert {p.namespace for p in robot1} == {"/robot1"}
    assert {p.namespace for p in robot2} == {"/robot2"}
    topics = "[" + ",".join(f"'/robot{i}/{t}'" for i in (1, 2)
                            for t in ("wheel_torques", "smc_state")) + "]"
    rec = group.start_module("recorder", "nhsmc_ros.nodes.recorder",
                             ["--ros-args", "-p", f"output:={out}", "-p", f"topics:={topics}"])
    assert group.wait_ready(exists=["/recorder"]).ready, rec.log()
    start_plan(group, robot1, "robot1_")
    start_plan(group, robot2, "robot2_")
    ran_for(group, 2000, "/robot1", "/robot2")
    codes = group.stop([n for n in group.procs if n != "recorder"])
    codes.update(group.stop(["recorder"], timeout=10.0))
    assert all(c == 0 for c in codes.values()), codes
    msgs = read_decoded(out)
    names = {topic: list(m.name) for topic, _, m in msgs if topic.endswith("wheel_torques")}
    assert names == {"/robot1/wheel_torques": ["wheel_right", "wheel_left"],
                     "/robot2/wheel_torques": ["wheel_1", "wheel_2"]}
    # each controller runs its own file's section (how well seven 1 kHz processes track on
    # 2 cores is a benchmark matter): diffdrive.yaml limits the torques to 20 N m
    efforts = [abs(v) for topic, _, m in msgs if topic == "/robot1/wheel_torques"
               for v in m.effort]
    assert len(efforts) > 1000 and max(efforts) <= 20.0
    for robot, first in (("robot1", "e/phi_r"), ("robot2", "e/y")):
        sliding = [m for topic, _, m in msgs if topic == f"/{robot}/smc_state"]
        assert len(sliding) > 500 and sliding[0].name[0] == first, robot


def test_each_namespaced_launch_records_its_own_robot_and_the_recording_is_analysed(
        group, tmp_path):
    """Two robots, each launched with its recorder in its namespace: robot1.mcap holds
    /robot1's topics and the global ones, none of /robot2's, and `analyze` finds its loop
    under /robot1 with the configuration of /robot1/smc_node."""
    from nhsmc_ros.analysis import load_run

    outs = {i: tmp_path / f"robot{i}.mcap" for i in (1, 2)}
    plans = {i: launch_plan(paper_params(), output=str(outs[i]), namespace=f"robot{i}",
                            realtime=False) for i in (1, 2)}
    for i in (1, 2):
        start_plan(group, plans[i], f"robot{i}_")
    ran_for(group, 2000, "/robot1", "/robot2")
    running = [n for n in group.procs if "recorder" not in n]
    codes = group.stop(running)
    codes.update(group.stop([n for n in group.procs if "recorder" in n], timeout=10.0))
    assert all(c == 0 for c in codes.values()), codes
    for i, other in ((1, 2), (2, 1)):
        topics = {topic for topic, _, _ in read_decoded(outs[i])}
        assert f"/robot{i}/state" in topics and "/diagnostics" in topics, topics
        assert not any(t.startswith(f"/robot{other}/") for t in topics), topics
        run = load_run(str(outs[i]))
        assert run.configuration_source == f"recording (/robot{i}/smc_node)"
        assert len(run.record.t) > 1000


def test_a_node_refuses_a_missing_or_broken_parameter_file(group, tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("a: [\n")
    for name, path, says in (("missing", tmp_path / "missing.yaml", "no such file"),
                             ("broken", broken, "Couldn't parse params file")):
        proc = group.start_module(name, "nhsmc_ros.nodes.smc_node",
                                  ["--ros-args", "--params-file", str(path)])
        proc.popen.wait(timeout=30)
        assert proc.returncode == 2, proc.log()
        assert "[FATAL]" in proc.log() and says in proc.log() and str(path) in proc.log()
        assert "Traceback" not in proc.log()


def test_ctrl_c_twice_as_under_ros2_launch_is_a_clean_exit(group):
    """In a terminal Ctrl-C reaches each node from the terminal and again from launch, a few ms
    apart: the second one must not turn a clean stop into a death by SIGINT (exit -2)."""
    import os
    import signal

    for k, gap in enumerate((0.0, 0.005, 0.01, 0.02, 0.04, 0.08)):
        proc = group.start_module(f"smc{k}", "nhsmc_ros.nodes.smc_node")
        assert group.wait_ready({"/smc_node": "active"}).ready, proc.log()
        time.sleep(0.5)
        os.kill(proc.popen.pid, signal.SIGINT)
        time.sleep(gap)
        try:
            os.kill(proc.popen.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        assert proc.popen.wait(timeout=10) == 0, (gap, proc.log())
