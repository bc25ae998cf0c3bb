"""smc_node on a robot's own interfaces (state_source robot): joint_states and odom in, wheel
torques named by the robot's joints and a JointGroupEffortController's commands out, with
real nodes over loopback DDS."""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest

from calm_runs import on_a_calm_run
from conftest import probe_cmd
from rosbag_tools import read_decoded, stamp_ns

ROBOT = ["-p", "state_source:=robot",
         "-p", "wheel_joints:=[right_wheel_joint, left_wheel_joint]",
         "-p", "command_joints:=[left_wheel_joint, right_wheel_joint]",
         "-p", "effort_topic:=effort_controller/commands"]


def figure8():
    from nhsmc_ros.resources import package_file

    return str(package_file("config/diffdrive_figure8.yaml"))


def robot_smc_answers(group, probe: str, *args: str):
    """smc_node on the robot's interfaces (and `args`) with the figure-eight's reference node,
    answering the probe command `probe`: (the smc process, the probe's JSON)."""
    ros = ["--ros-args", "--params-file", figure8()]
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node",
                             [*ros, *ROBOT, *args, "-p", "state_timeout:=0.0",
                              "-p", "max_state_age:=0.0"])  # a loaded host delivers late
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                             [*ros, "-p", "wait_for_subscribers:=1"])
    ready = group.wait_ready({"/reference_node": "active"},
                             reached={"/smc_node": {"references": 1}})  # discovery can lag
    assert ready.ready, ready.describe() + ref.log() + smc.log()
    done = subprocess.run(probe_cmd(probe), capture_output=True, text=True, timeout=90,
                          env=group.env)
    assert done.returncode == 0, done.stderr + smc.log()
    return smc, json.loads(done.stdout)


def test_joint_states_and_odom_are_answered_in_the_robots_joint_order_and_bad_ones_dropped(
        group):
    """Wheels picked by name from joint_states with a caster joint and the wheels reversed;
    each answered on wheel_torques named [right, left] at its stamp, and on the effort
    controller's topic in command_joints order [left, right]; each bad input is counted under
    its reason on /diagnostics and the node keeps answering."""
    smc, out = robot_smc_answers(group, "robot_inputs")
    torques, efforts = out["torques"], out["efforts"]
    assert len(torques) == 10, (len(torques), smc.log())  # the 10 good joint_states
    assert all(t["name"] == ["right_wheel_joint", "left_wheel_joint"] for t in torques)
    assert all(any(t["effort"]) for t in torques)
    assert efforts == [t["effort"][::-1] for t in torques]
    diag = out["diagnostics"]["smc_node"]
    expected = {"joint_states_drop.missing_joint": "1", "joint_states_drop.duplicate_joint": "1",
                "joint_states_drop.non_finite": "1", "joint_states_drop.wrong_size": "1",
                "joint_states_drop.odom_stale": "1", "odom_drop.frame": "2",
                "odom_drop.non_finite": "1", "odom_drop.orientation": "1",
                "joint_states_drops": "5", "odom_drops": "4"}
    assert {k: diag.get(k) for k in expected} == expected, diag
    assert diag["torques"] == "10" and "callback_errors" not in diag, diag
    assert "states from joint_states ['right_wheel_joint', 'left_wheel_joint'] and odom" in \
        smc.log()


def test_the_imu_yaw_rate_is_read_and_a_bad_or_missing_imu_is_a_counted_drop(group):
    """use_imu: smc_node subscribes `imu` beside joint_states and odom. A joint_states message
    is answered, or dropped as imu_stale once no IMU yaw rate has come for odom_max_lag; a
    non-finite yaw rate is counted under imu; the node keeps answering."""
    smc, out = robot_smc_answers(group, "robot_imu", "-p", "use_imu:=true")
    diag = out["diagnostics"]["smc_node"]
    stale = int(diag.get("joint_states_drop.imu_stale", "0"))
    assert diag.get("imu_drop.non_finite") == "1", diag
    assert stale >= 1, diag
    answered = int(diag["torques"])  # the node's own counts: best effort may lose a message
    assert answered + stale <= out["joint_states_sent"] and answered >= 10, diag
    assert diag["states"] == diag["torques"], diag  # every state assembled was answered
    assert all(any(t["effort"]) for t in out["torques"][-5:])  # answering again at the end
    assert "and imu" in smc.log() and "callback_errors" not in diag, diag


def test_a_lockstep_loop_closed_through_joint_states_and_odom_tracks_as_the_full_state(
        group, tmp_path):
    """The diffdrive figure-eight (look-ahead output) with the controller reading the
    plant's wheel joints from joint_states (the state topic, whose x, y, theta entries it
    ignores) and its pose from the 50 Hz odom, carried to each joint-state stamp: the
    tracking equals the full-state run's within 1 mm."""
    from nhsmc_ros.analysis import load_run, run_metrics
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.core.qos_overrides import LOCKSTEP_STREAMS, lockstep_overrides
    from nhsmc_ros.loop import Loop

    wheels = {"wheel_joints": ["phi_r", "phi_l"]}
    extra = {"plant_node": {"lockstep": True, "stop_after": 8.0, "clock_period": 0.02,
                            **wheels},
             "smc_node": {"reference_wait": True, "reference_timeout": 0.0,
                          "state_source": "robot", **wheels},
             "recorder": {"topics": ["/state", "/odom", "/reference", "/wheel_torques",
                                     "/smc_state", "/configuration"],
                          "queue_depth": 10000, "stop_drain": 30.0}}
    for node in LOCKSTEP_STREAMS:
        extra.setdefault(node, {}).update(lockstep_overrides(node))
    out = tmp_path / "robot.mcap"
    loop = Loop(group, figure8(), lockstep=True, output=str(out), extra=extra,
                extra_args={"smc_node": ["-r", "joint_states:=state"]})
    loop.start(tracking=False)
    plant = group.procs["plant_node"]
    end = time.monotonic() + 240.0
    while plant.returncode is None and time.monotonic() < end and not group.crashed():
        time.sleep(0.05)
    assert plant.returncode == 0, plant.log()
    plant.stopped = True
    codes = loop.stop()
    assert all(c in (0, None) for c in codes.values()), codes
    run = load_run(str(out))
    got = run_metrics(run)
    offline = scenario_from_params({**load_params_file(figure8()),
                                    "simulation.duration": 8.0}).simulate().metrics()
    print({k: (got.get(k), offline.get(k)) for k in
           ("max_cross_track_after_settle", "rms_cross_track_after_settle")})
    for key in ("max_cross_track_after_settle", "rms_cross_track_after_settle"):
        assert abs(got[key] - offline[key]) < 1e-3, (key, got[key], offline[key])
    names = {tuple(m.name) for _, _, m in read_decoded(out, ["/wheel_torques"])}
    assert names == {("phi_r", "phi_l")}
    states = np.array([stamp_ns(m) for _, _, m in read_decoded(out, ["/state"])])
    assert len(states) >= 8000


def test_the_model_is_read_from_a_latched_robot_description(group):
    """`nhsmc model --from-topic robot_description` reads what robot_state_publisher
    latched (published before the command started); with nobody publishing, it says so."""
    import sys

    from nhsmc_ros.resources import package_file

    urdf = str(package_file("config/robot/diffbot.urdf"))
    rsp = group.start("robot_state_publisher", probe_cmd("robot_description", urdf, "30"))
    cli = [sys.executable, "-m", "nhsmc_ros.cli", "model"]
    end = time.monotonic() + 20.0
    while "published" not in rsp.log() and time.monotonic() < end:
        time.sleep(0.1)
    done = subprocess.run([*cli, "--from-topic", "robot_description", "--json"],
                          capture_output=True, text=True, timeout=60, env=group.env)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["wheel_joints"] == ["right_wheel_joint", "left_wheel_joint"]
    missing = subprocess.run([*cli, "--from-topic", "no_description"], capture_output=True,
                             text=True, timeout=60, env=group.env)
    assert missing.returncode == 2 and "nothing on /no_description within 10 s" in \
        missing.stderr, missing.stderr


ESTIMATOR = {"controller.estimator.type": "kalman",
             "controller.estimator.q_std": [1e-4, 1e-4, 1e-4, 4.43e-4, 4.43e-4],
             "controller.estimator.bias_drift": [10.0]}
"""Positions only: odometry's pose, and 4096-tick wheels (a quantum / sqrt(12))."""


def diffbot():
    from nhsmc_ros.resources import package_file

    return str(package_file("config/robot/diffbot.yaml"))


@pytest.mark.parametrize("engine", ["exact", "mujoco"])
def test_a_robot_shaped_plant_is_driven_through_its_ros2_control_topics_alone(
        group, tmp_path, engine):
    """config/robot/diffbot.yaml: plant_node as a ros2_control robot (4096-count encoders,
    wheel odometry, the truth on ground_truth, effort commands on
    effort_controller/commands; on MuJoCo with mu 1), smc_node on joint_states and odom:
    the look-ahead figure-eight's cross-track error against the truth after settling is at
    most twice the full-state run's offline (`nhsmc simulate` of the same file); the analysis
    reports the error the controller believed and the odometry's drift. On MuJoCo the soft
    contact rolls the wheels on a radius 0.1 % short of the model's: the odometry is first
    calibrated, as a real robot's is, from a run's analysis against its ground truth."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    from nhsmc_ros.analysis import load_run, run_metrics
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.loop import Loop

    topics = ["/joint_states", "/odom", "/ground_truth", "/reference", "/wheel_torques",
              "/smc_state", "/configuration", "/diagnostics", "/effort_controller/commands"]
    plant = {"plant.engine": engine}

    def run(out):
        loop = Loop(group, diffbot(), output=str(out),
                    extra={"plant_node": plant, "recorder": {"topics": topics}},
                    wait_subscribed=["/joint_states", "/ground_truth", "/wheel_torques"])
        loop.start()
        time.sleep(20.0)
        codes = loop.stop()
        assert all(c == 0 for c in codes.values()), codes
        return run_metrics(load_run(str(out)))

    def check(out, metrics):
        odometry = metrics["odometry"]
        print({"truth": metrics["max_cross_track_after_settle"], "offline": offline,
               "believed": odometry["believed"]["max_cross_track_after_settle"],
               "drift": odometry["drift_max_m"], "loop": metrics["loop"]["answered_share"],
               "calibration": odometry["calibration"]})
        assert metrics["max_cross_track_after_settle"] <= 2 * offline
        assert odometry["samples"] >= 500  # ground_truth and odom at 50 Hz, paired by stamp
        assert odometry["drift_max_m"] < (1e-3 if engine == "exact" else 0.5 * drift[0])
        assert metrics["loop"]["state_period_s"] == pytest.approx(0.001)
        commands = read_decoded(out, ["/effort_controller/commands"])
        assert len(commands) > 10000 and all(len(m.data) == 2 for _, _, m in commands[:10])
        if engine == "exact":  # the CLI on it: JSON with the odometry, the three paths drawn
            import sys

            plot = out.with_suffix(".png")
            done = subprocess.run([sys.executable, "-m", "nhsmc_ros.cli", "analyze", str(out),
                                   "--json", "--plot", str(plot)], capture_output=True,
                                  text=True, timeout=120, env=group.env)
            assert done.returncode == 0, done.stderr
            said = json.loads(done.stdout)
            said = said.get("runs", [said])[0] if isinstance(said, dict) else said[0]
            assert "odometry" in json.dumps(said) and plot.stat().st_size > 10000

    offline = scenario_from_params({**load_params_file(diffbot()), "plant.engine": engine,
                                    "simulation.duration": 20.0}).simulate().metrics()[
        "max_cross_track_after_settle"]
    drift = [0.0]
    if engine == "mujoco":
        first = run(tmp_path / "uncalibrated.mcap")["odometry"]
        factors = first["calibration"]
        print("uncalibrated:", first["drift_max_m"], factors)
        drift[0] = first["drift_max_m"]
        assert drift[0] > 5e-3  # it drifts as a real robot's odometry does (17 mm in 20 s)
        assert 0.99 < factors["wheel_radius_factor"] < 1.0
        plant.update({f"{side}_wheel_radius_multiplier": factors["wheel_radius_factor"]
                      for side in ("right", "left")})
        plant["wheel_separation_multiplier"] = factors["wheel_separation_factor"]
    on_a_calm_run(tmp_path, f"diffbot_{engine}", run, check, states="/joint_states")


def test_teleop_on_a_robot_shaped_plant_starts_from_its_joint_states_and_odom(group, tmp_path):
    """config/teleop.yaml with every node on the robot's interfaces: the reference node takes
    its start pose from joint_states and odom (no `state` exists), the robot drives forward
    at the commanded 0.3 m/s, and stops. The drive reports its speed as a 10 ms encoder
    difference (the default velocity_window): on those speeds the wheel outputs' law (K = 5)
    holds the robot in a limit cycle of +-0.25 m/s at rest; smc_node therefore reads the
    wheels through the model-aided Kalman filter on positions only (ESTIMATOR)."""
    from nhsmc_ros.loop import Loop
    from nhsmc_ros.resources import package_file

    robot = {"state_source": "robot"}

    def run(out):
        loop = Loop(group, str(package_file("config/teleop.yaml")), output=str(out),
                    extra={"plant_node": {"interface": "robot"},
                           "smc_node": {**robot, "effort_topic": "effort_controller/commands",
                                        **ESTIMATOR},
                           "reference_node": robot,
                           "recorder": {"topics": ["/joint_states", "/ground_truth", "/cmd_vel",
                                                   "/plan", "/wheel_torques", "/reference"]}},
                    wait_subscribed=["/joint_states", "/wheel_torques"], timeout=60.0)
        loop.start()
        steps = [{"at": 0.5, "twists": [[2.0, 0.3, 0.0]]}]
        proc = subprocess.run(probe_cmd("navigate", json.dumps(steps), "stamped"),
                              capture_output=True, text=True, timeout=90, env=group.env)
        assert proc.returncode == 0, proc.stderr
        time.sleep(2.5)
        codes = loop.stop()
        assert all(c == 0 for c in codes.values()), codes

    def check(out, _):
        truth = [m for _, _, m in read_decoded(out, ["/ground_truth"])]
        assert not any(t == "/state" for t, _, _ in read_decoded(out))
        speed = np.array([m.twist.twist.linear.x for m in truth])
        cruise = speed[speed > 0.2]  # past the 0.5 m/s^2 ramp (a hiccup's push is a moment)
        moved = truth[-1].pose.pose.position.x - truth[0].pose.pose.position.x
        print({"cruise": np.median(cruise) if len(cruise) else None, "samples": len(cruise),
               "moved": moved, "final_speed": truth[-1].twist.twist.linear.x,
               "at_rest_max": np.abs(speed[-25:]).max()})
        assert len(cruise) > 40 and abs(np.median(cruise) - 0.3) < 0.02, cruise
        assert 0.4 < moved < 0.9, moved
        assert abs(truth[-1].twist.twist.linear.x) < 0.01  # stopped after cmd_vel_timeout
        rest = np.abs(speed[-25:]).max()  # the last 0.5 s (ground_truth at 50 Hz)
        assert rest < 0.02, rest  # no limit cycle at rest

    on_a_calm_run(tmp_path, "teleop_robot", run, check, states="/joint_states")
