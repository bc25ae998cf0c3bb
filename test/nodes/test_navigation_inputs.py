"""Telling the robot where to go, with real nodes: nav_msgs/Path on `plan` and velocity
commands on `cmd_vel` from a plain rclpy client process, over loopback DDS, recorded and
checked on the recording. The loop runs in real time: a shared machine may stall a process
(an interruption, which the analysis reports) or hold one up for a few periods; speeds are
judged away from those."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from calm_runs import on_a_calm_run
from conftest import probe_cmd
from rosbag_tools import read_decoded, stamp_ns

TOPICS = ["/state", "/reference", "/wheel_torques", "/smc_state", "/diagnostics",
          "/configuration", "/plan", "/cmd_vel"]


def start(group, out, params, reference=None):
    from nhsmc_ros.loop import Loop
    from nhsmc_ros.resources import package_file

    loop = Loop(group, str(package_file(params)), output=str(out),
                extra={"recorder": {"topics": TOPICS}, "reference_node": reference or {}},
                wait_subscribed=["/state", "/wheel_torques", "/diagnostics"], timeout=60.0)
    # /plan and /cmd_vel: the client waits until the recorder has subscribed them too; 60 s:
    # a loaded host once took 24 s to start the reference node and 7 s more to discover /state
    loop.start()
    return loop


def drive(group, env, steps, seconds_after, message="stamped", timeout=90):
    """Run the navigation client's `steps`, then let the loop run `seconds_after` more."""
    import time

    proc = subprocess.run(probe_cmd("navigate", json.dumps(steps), message),
                          capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stderr
    sent = json.loads(proc.stdout)
    assert sent["matched"] == [2, 2], sent
    time.sleep(seconds_after)
    return sent


def states(path, system):
    """t (ns stamps), planar pose (x, y, yaw) and body speed (v, omega) of every state."""
    t, pose, twist = [], [], []
    for _, _, m in read_decoded(path, ["/state"]):
        q, qd = np.array(m.position), np.array(m.velocity)
        t.append(stamp_ns(m))
        pose.append(system.planar_pose(q))
        twist.append(system.body_twist(q, qd))
    return np.array(t), np.array(pose), np.array(twist)


def reference_diagnostics(path):
    last = {}
    for _, _, m in read_decoded(path, ["/diagnostics"]):
        for st in m.status:
            if st.name.startswith("reference_node"):
                last = {kv.key: kv.value for kv in st.values}
    return last


def diffdrive(output="lookahead"):
    from nhsmc_ros.core.systems import make_system, with_output

    return with_output(make_system("diffdrive"), output, 0.2)


def undisturbed(path, t, recover_s=0.5, gap_ns=5_000_000, min_share=0.5):
    """Which of the state stamps `t` are away from a hiccup of the loop (more than 5 periods
    without a state or a torque answering one: a process held up on a shared machine; the
    robot feels the held torque, e.g. a yaw-rate spike of 0.46 rad/s after 10 ms gaps), and
    `recover_s` after; at least `min_share` of them must be (else the checks on the rest would
    say little)."""
    from nhsmc_ros.analysis import interruptions

    torques = np.sort([stamp_ns(m) for _, _, m in read_decoded(path, ["/wheel_torques"])])
    keep = np.ones(len(t), bool)
    for start, end in interruptions([t, torques], gap_ns * 1e-9):
        keep &= ~((t >= start - 100_000_000) & (t <= end + recover_s * 1e9))
    assert keep.mean() >= min_share, f"only {keep.mean():.0%} of the run is undisturbed"
    return keep


def test_paths_timed_and_untimed_are_followed_to_their_end_and_held(group, tmp_path,
                                                                     ros_env):
    """An untimed path (as Nav2's planners send), re-planned mid-run, then a timed one: the
    axle midpoint ends at each path's last pose within 2 cm and holds there (speed below
    1e-3 m/s); the timed path's poses are reached at their stamps within 3 cm; z_d and z_d'
    stay continuous through every splice."""
    from nhsmc_ros.analysis import load_run

    def run(out):
        loop = start(group, out, "config/path_following.yaml")
        steps = [{"at": 1.0, "path": [[0.6, 0.0], [1.0, 0.3], [1.5, 0.3]]},
                 {"at": 3.0, "path": [[0.8, 0.1], [1.2, -0.2], [1.6, -0.2]]},  # re-plan
                 {"at": 11.0, "path": [[2.0, -0.2], [2.5, 0.1]], "times": [2.5, 5.0]}]
        sent = drive(group, ros_env, steps, seconds_after=6.0)["sent"]
        codes = loop.stop()
        assert all(c == 0 for c in codes.values()), codes
        return sent

    def check(out, sent):
        system = diffdrive()
        t, pose, twist = states(out, system)
        calm = undisturbed(out, t)

        def at_rest_at(goal, before_ns):
            # the last 300 calm samples of the 3 s before `before_ns`: a loaded host's hiccups
            # can take most of the last second (0 of 804 once), and a window of 3 s would reach
            # back into the last millimetres of the approach (3.5e-3 m/s)
            sel = (t > before_ns - 1e9) & (t < before_ns)
            recent = np.flatnonzero(calm & (t > before_ns - 3e9) & (t < before_ns))[-300:]
            assert len(recent) == 300, len(recent)
            calm_sel = np.zeros(len(t), bool)
            calm_sel[recent] = True
            print(f"at rest at {goal}: pose {pose[sel][-1]}, max speed "
                  f"{np.abs(twist[calm_sel, 0]).max(initial=0.0):.2e} m/s")
            assert np.hypot(*(pose[sel][-1, :2] - goal)) < 0.02, pose[sel][-1]
            speed = np.abs(twist[calm_sel, 0])  # as at rest after the commands, below
            assert np.percentile(speed, 95) < 1e-3 and speed.max() < 1e-2, (
                np.percentile(speed, 95), speed.max())

        at_rest_at([1.6, -0.2], sent[2]["path_ns"])  # the re-planned path, to its end
        at_rest_at([2.5, 0.1], t[-1] + 1)
        timed = sent[2]["path_ns"]
        for (x, y), dt in ((2.0, -0.2), 2.5), ((2.5, 0.1), 5.0):
            k = np.searchsorted(t, timed + dt * 1e9)
            print(f"timed pose ({x}, {y}) at +{dt} s: {pose[k, :2]}")
            assert np.hypot(pose[k, 0] - x, pose[k, 1] - y) < 0.03, (pose[k], x, y)
        record = load_run(str(out)).record  # z_d as the controller saw it, from the windows
        dt = np.diff(record.t)
        speed = np.linalg.norm(np.diff(record.zd, axis=0), axis=1) / dt
        step = np.linalg.norm(np.diff(record.zd_dot, axis=0), axis=1)
        print(f"z_d: max speed {speed.max():.3f} m/s, largest step of z_d' {step.max():.4f} m/s")
        assert speed.max() < 1.0, speed.max()  # a jump of z_d would be metres per second
        # a re-plan's window reaching the controller some ms late steps z_d' by its blend's
        # acceleration times that lateness (0.012-0.021 m/s seen under load); a splice without
        # the blend would step it by the speed (0.3 m/s)
        assert step.max() < 0.05, step.max()
        assert [m.header.frame_id for _, _, m in read_decoded(out, ["/plan"])] == ["odom"] * 3
        errors = next(m for _, _, m in read_decoded(out, ["/smc_state"]))
        assert list(errors.name[:4]) == ["e/x", "e/y", "e_dot/x", "e_dot/y"]  # planar errors
        diag = reference_diagnostics(out)
        assert diag["paths"] == "3" and not any(k.startswith("plan_drop") for k in diag), diag

    on_a_calm_run(tmp_path, "paths", run, check)


@pytest.mark.parametrize("message", ["stamped", "plain"])
def test_velocity_commands_are_followed_within_the_limits_then_the_robot_stops(
        group, tmp_path, ros_env, message):
    """TwistStamped (or Twist, cmd_vel_stamped:=false) forward, turn, stop from a teleop-like
    client (wheel outputs): the body
    twist follows the command as limited by the speed limiter (recomputed here from the
    recorded commands) within 0.03 m/s and 0.08 rad/s; once the commands stop the robot is at
    rest by cmd_vel_timeout plus the deceleration time and stays at rest."""
    from nhsmc_ros.core.navigation import NavigationReference, NavigationSettings

    def run(out):
        loop = start(group, out, "config/teleop.yaml",
                     {"cmd_vel_stamped": message == "stamped"})
        steps = [{"at": 1.0, "twists": [[2.0, 0.3, 0.0], [2.0, 0.2, 0.6], [0.5, 0.0, 0.0]]}]
        sent = drive(group, ros_env, steps, seconds_after=5.0, message=message)["sent"]
        codes = loop.stop()
        assert all(c == 0 for c in codes.values()), codes
        return sent

    def check(out, sent):
        system = diffdrive("wheels")
        t, pose, twist = states(out, system)
        commands = [(log, tw.linear.x, tw.angular.z)
                    for _, log, m in read_decoded(out, ["/cmd_vel"])
                    for tw in [m.twist if message == "stamped" else m]]
        published = sum(step.get("twists", 0) for step in sent)
        assert len(commands) >= 0.95 * published >= 20, (len(commands), published)
        origin = commands[0][0]
        limited = NavigationReference(system, NavigationSettings.from_values(
            _reference_values("config/teleop.yaml"), 0.5))
        limited.start(0.0, np.zeros(5))
        expected = []
        pending = list(commands)
        for stamp in t[t >= origin]:
            x = (stamp - origin) * 1e-9
            while pending and (pending[0][0] - origin) * 1e-9 <= x:
                log, v, w = pending.pop(0)
                limited.on_twist((log - origin) * 1e-9, v, w)
            u = limited._segment.at(x)
            expected.append((u.v, u.omega))
        expected = np.array(expected)
        calm = undisturbed(out, t)[t >= origin]  # how much is calm depends on the host's load
        assert calm.mean() >= 0.5, calm.mean()
        err = np.abs(twist[t >= origin] - expected)[calm]
        print(f"twist error max {err.max(axis=0, initial=0.0)} over {calm.mean():.0%} of the "
              "run")
        assert err[:, 0].max(initial=0.0) < 0.03 and err[:, 1].max(initial=0.0) < 0.08, err.max(
            axis=0, initial=0.0)
        last = sent[0]["last_twist_ns"]
        rest = last + (0.5 + 0.3 / 0.5 + 0.6 / 2.0 + 0.5) * 1e9  # timeout, decelerations, margin
        after = t > rest
        assert after.any()
        steady = after & undisturbed(out, t)
        # about 4 s at rest; one hiccup on a loaded machine takes 0.6 s of it (a CI run: 848 of
        # 1953 samples calm in a 2 s window): at least 0.5 s must be calm
        assert steady.sum() >= 500, (steady.sum(), after.sum())
        # at rest: late answers under 5 ms (not hiccups) still make the held torque nudge it (a
        # slow host: 2.5e-3 m/s in one sample, every torque a period late), so 95 % of the calm
        # samples within the bound and none ten times over it
        for axis, bound in ((0, 1e-3), (1, 5e-3)):
            speed = np.abs(twist[steady, axis])
            assert np.percentile(speed, 95) < bound and speed.max() < 10 * bound, (
                axis, np.percentile(speed, 95), speed.max())
        assert np.hypot(*(pose[after][-1, :2] - pose[after][0, :2])) < 1e-3  # and stays

    on_a_calm_run(tmp_path, "teleop", run, check)


def _reference_values(params):
    from nhsmc_ros.core.param_table import resolve
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    return resolve(load_params_file(package_file(params)))


def test_malformed_paths_and_commands_are_dropped_and_counted(group, tmp_path, ros_env):
    """Empty, NaN, infinite, non-increasing or mixed stamps, too fast, another frame; a NaN,
    an infinite and an absurd command: each dropped and counted on /diagnostics, the nodes
    keep running and the torques stay finite and within their limit."""
    import time

    out = tmp_path / "bad.mcap"
    loop = start(group, out, "config/path_following.yaml")
    proc = subprocess.run(probe_cmd("bad_navigation"), capture_output=True, text=True,
                          timeout=60, env=ros_env)
    assert proc.returncode == 0, proc.stderr
    time.sleep(1.5)  # a diagnostics period
    codes = loop.stop()
    assert all(c == 0 for c in codes.values()), codes
    diag = reference_diagnostics(out)
    assert diag.get("plan_drop.invalid") == "6" and diag.get("plan_drop.frame") == "1", diag
    assert diag.get("cmd_vel_drop.invalid") == "3" and diag["paths"] == "0", diag
    efforts = np.array([m.effort for _, _, m in read_decoded(out, ["/wheel_torques"])])
    assert len(efforts) > 1000 and np.isfinite(efforts).all()
    assert np.abs(efforts).max() <= 20.0


def test_a_bad_start_pose_is_counted_and_navigation_waits_for_a_good_one(group):
    """The reference node takes navigation's start pose from `state`: a state of other
    coordinates and one with too few positions are counted on /diagnostics
    (start_pose_drop.*), and it keeps waiting."""
    from nhsmc_ros.resources import package_file

    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node", [
        "--ros-args", "--params-file", str(package_file("config/path_following.yaml"))])
    assert group.wait_ready({"/reference_node": "active"}).ready, ref.log()
    proc = subprocess.run(probe_cmd("bad_start_pose"), capture_output=True, text=True,
                          timeout=60, env=group.env)
    assert proc.returncode == 0, proc.stderr
    diag = json.loads(proc.stdout)["diagnostics"]["reference_node"]
    drops = {k: v for k, v in diag.items() if k.startswith("start_pose_drop.")}
    assert sum(map(int, drops.values())) == 2, diag
    assert "callback_errors" not in diag and ref.returncode is None, diag


REFUSAL = "needs planar outputs (system.output: lookahead) or wheel outputs"


def test_a_managed_node_says_the_refusal_in_its_status(group):
    group.start_module("reference_node", "nhsmc_ros.nodes.reference_node", [
        "--ros-args", "-p", "reference.type:=navigation", "-p", "autostart:=false"])
    proc = subprocess.run(probe_cmd("failed_configure", "reference_node"), capture_output=True,
                          text=True, timeout=60, env=group.env)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert not result["success"] and result["label"] == "unconfigured", result
    assert len(result["said"]) == 1 and REFUSAL in result["said"][0]["message"], result
    assert result["said"][0]["level"] == 2  # ERROR: not running, and why
    assert group.procs["reference_node"].log().count(REFUSAL) == 1


@pytest.mark.parametrize("how", ["node", "simulate"])
def test_navigation_with_the_papers_outputs_is_refused_with_the_reason(tmp_path, ros_env,
                                                                        how):
    if how == "node":
        cmd = [sys.executable, "-m", "nhsmc_ros.nodes.reference_node", "--ros-args", "-p",
               "reference.type:=navigation"]
    else:
        (tmp_path / "p.yaml").write_text("reference.type: navigation\n")
        cmd = [sys.executable, "-m", "nhsmc_ros.cli", "simulate", "--params",
               str(tmp_path / "p.yaml")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=ros_env)
    assert proc.returncode == 2, proc.stderr
    assert REFUSAL in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_readme_path_publisher_drives_the_robot_to_its_end(group, tmp_path):
    """The README's short rclpy Path publisher, run as written: the robot drives the path and
    stops at its last pose."""
    import re
    import time
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    code = next(c for c in re.findall(r"```python\n(.*?)```", readme, re.S)
                if "from nav_msgs.msg import Path" in c)
    script = tmp_path / "my_planner.py"
    script.write_text(code)
    out = tmp_path / "readme_path.mcap"
    loop = start(group, out, "config/path_following.yaml")
    planner = group.start("my_planner", [sys.executable, str(script)])
    deadline = time.monotonic() + 30.0
    while planner.returncode is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert planner.returncode == 0, planner.log()
    planner.stopped = True  # it ended by itself
    time.sleep(9.0)  # 1.7 m at 0.3 m/s with its accelerations
    codes = loop.stop()
    assert all(c == 0 for c in codes.values()), codes
    t, pose, _ = states(out, diffdrive())
    assert np.hypot(pose[-1, 0] - 1.5, pose[-1, 1] - 0.5) < 0.02, pose[-1]
    assert reference_diagnostics(out)["paths"] == "1"


def test_a_publisher_of_the_other_twist_type_is_said_naming_the_parameter(group):
    """Nav2 Jazzy's default is a plain Twist on cmd_vel; the reference node subscribes
    TwistStamped by default: nothing arrives, and DDS says nothing. The node says it once in
    its log, with the parameter to change, and on /diagnostics while it lasts."""
    from nhsmc_ros.resources import package_file

    ros = ["--ros-args", "--params-file", str(package_file("config/teleop.yaml")),
           "-p", "diagnostics_period:=0.5"]
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node", ros)
    assert group.wait_ready({"/reference_node": "active"}).ready, ref.log()
    proc = subprocess.run(probe_cmd("offer", "cmd_vel", "geometry_msgs/msg/Twist", "4",
                                    "reference_node"),
                          capture_output=True, text=True, timeout=60, env=group.env)
    assert proc.returncode == 0, proc.stderr
    last = json.loads(proc.stdout)["last"]
    assert last.get("type_mismatch./cmd_vel") == "geometry_msgs/msg/Twist", last
    assert ref.wait_for_log("/cmd_vel has a publisher of geometry_msgs/msg/Twist, but this "
                            "node subscribes geometry_msgs/msg/TwistStamped", 5.0), ref.log()
    assert "set cmd_vel_stamped to match" in ref.log()
    assert ref.log().count("has a publisher of") == 1, ref.log()
    assert group.stop(["reference_node"]) == {"reference_node": 0}
