"""The closed loop over loopback DDS with real nodes in real processes."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time


from conftest import probe_cmd
from rosbag_tools import read_decoded, stamp_ns
from tracking import metrics_outside_interruptions  # noqa: E402

def paper_params():
    from nhsmc_ros.resources import package_file

    return str(package_file("config/paper.yaml"))


RECORDED = ["/state", "/reference", "/wheel_torques", "/smc_state", "/diagnostics",
            "/configuration"]


def ran_for(group, steps, *namespaces):
    """Until the plant of each namespace says it has simulated `steps` periods: the loop's own
    count, not wall time (eight processes at 1 kHz on 2 cores run slower than real time on a
    busy host: 866 states in 3 s once)."""
    ran = group.wait_ready(reached={f"{ns}/plant_node": {"steps": steps}
                                    for ns in namespaces or ("",)}, timeout=90.0)
    assert ran.ready, ran.describe()


def start_loop(group, out, smc_args=(), plant_args=(), reference=True):
    """The loop of the launch plan with the paper's parameters, ready (by ROS) once it
    returns: what is asserted must be recorded, so the recorder has subscribed first."""
    from nhsmc_ros.loop import Loop

    loop = Loop(group, paper_params(), output=str(out), extra={"recorder": {
        "topics": RECORDED}}, extra_args={"smc_node": list(smc_args),
                                          "plant_node": list(plant_args)},
        wait_subscribed=["/state", "/wheel_torques", "/smc_state", "/diagnostics"])
    loop.start(reference=reference)
    return loop


def start_reference(group, name="reference_node"):
    """A reference node (process `name`) with the paper's parameters, started once the SMC
    and the recorder listen; returns once the SMC says it tracks."""
    ref = group.start_module(name, "nhsmc_ros.nodes.reference_node", [
        "--ros-args", "--params-file", paper_params(), "-r", "__node:=reference_node", "-p",
        "wait_for_subscribers:=2"])
    ready = group.wait_ready({"/reference_node": "active"},
                             modes={"/reference_node": "publishing"})
    assert ready.ready, ready.describe() + ref.log()
    ready = group.wait_ready(modes={"/smc_node": "tracking"})  # not the windows of before
    assert ready.ready, ready.describe() + ref.log()
    return ref


def stop_loop(group):
    from nhsmc_ros.loop import Loop

    return Loop(group, paper_params()).stop()


def test_demo_tracks_the_paper_reference(tmp_path, ros_env):
    """The real-time loop's error grows with late answers on a loaded machine, so the bounds
    here only say it tracks (untracked, |e| reaches ~2); the lockstep tests compare it with the
    offline simulation to 1e-9, and BENCHMARKS.md has the real-time figures. A stalled process
    (a shared machine can stop one for most of a second: |e| then reached 1.2 in CI) is an
    interruption the analysis finds and the demo warns of; the bounds hold on the rest of the
    run (at most 30 % of it may be left out)."""
    out = tmp_path / "demo.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration", "4", "--json",
         "--out", str(out), "--log-dir", str(tmp_path / "logs")],
        capture_output=True, text=True, timeout=120, env=ros_env)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout)
    loop = m["loop"]
    if loop["interruptions"]:
        assert f"interrupted {loop['interruptions']} time(s)" in proc.stderr, proc.stderr
    else:
        assert "interrupted" not in proc.stderr, proc.stderr
    tracked = metrics_outside_interruptions(str(out))  # = m without an interruption
    assert tracked["reaching_time_s"] is not None and tracked["reaching_time_s"] <= 0.3
    for z in ("y", "theta"):
        assert tracked["max_abs_e_after_settle"][z] < 0.5, tracked
        assert tracked["rms_e"][z] < 0.1, tracked
    # wall-clock figures are the benchmarks': here only that they are there
    assert 0.0 <= loop["answered_share"] <= 1.0 and 0.0 <= loop["plant_on_time_share"] <= 1.0
    assert loop["plant_periods"] > 2000
    assert 0.0 < loop["plant_latency_p50_ms"] <= loop["plant_latency_max_ms"]
    assert m["configuration"] == "recording (/smc_node)"
    assert m["duration_s"] > 3.5
    assert out.stat().st_size > 10_000


def test_demo_exits_non_zero_when_a_node_fails(tmp_path, ros_env):
    bad = tmp_path / "bad.yaml"
    bad.write_text(open(paper_params()).read().replace("k: [10.0, 10.0]", "k: [10.0, -1.0]"))
    proc = subprocess.run(
        [sys.executable, "-m", "nhsmc_ros.cli", "demo", "--duration", "1", "--params", str(bad),
         "--out", str(tmp_path / "x.mcap"), "--log-dir", str(tmp_path / "logs")],
        capture_output=True, text=True, timeout=120, env=ros_env)
    assert proc.returncode == 1
    assert "smc_node" in proc.stderr and "positive definite" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_reference_loss_gives_zero_torque_then_tracking_resumes(group, tmp_path):
    out = tmp_path / "run.mcap"
    loop = start_loop(group, out, smc_args=["-p", "reference_timeout:=0.3"])
    time.sleep(2.0)
    t_kill = time.time_ns()
    group.kill("reference_node")
    time.sleep(2.0)  # its last window reaches 0.5 s ahead: stale 0.8 s after the kill
    t_restart = time.time_ns()
    loop.start_reference(process="reference_node_2")
    time.sleep(3.5)
    codes = stop_loop(group)
    assert all(c == 0 for n, c in codes.items() if n != "reference_node"), codes
    msgs = read_decoded(out, ["/wheel_torques", "/smc_state", "/diagnostics"])
    torques = [(t, m) for topic, t, m in msgs if topic == "/wheel_torques"]
    assert torques
    stale = [m for t, m in torques if t_kill + 0.95e9 < t < t_restart]
    assert len(stale) > 100
    assert all(list(m.effort) == [0.0, 0.0] for m in stale)
    resumed = [m for t, m in torques if t > t_restart + 1.0e9]
    assert len(resumed) > 500 and any(abs(v) > 0.0 for m in resumed for v in m.effort)
    sliding = [m for topic, t, m in msgs if topic == "/smc_state"][-800:]
    norms = sorted(abs(m.position[4]) + abs(m.position[5]) for m in sliding)
    assert norms[len(norms) // 2] < 0.05  # s back to ~0 (late answers spike it on a busy machine)
    errors = [m for topic, t, m in msgs if topic == "/diagnostics"
              and t_kill < t < t_restart + 0.2e9
              for s in m.status if s.name.startswith("smc_node") and s.level in (2, b"\x02")]
    assert errors, "no ERROR diagnostics while the reference was stale"


def test_malformed_messages_are_dropped_and_counted(group, tmp_path, ros_env):
    out = tmp_path / "run.mcap"
    start_loop(group, out, smc_args=["-p", "controller.torque_limit:=[30.0, 30.0]"])
    time.sleep(1.0)
    probe = subprocess.run(probe_cmd("malformed", "20"), capture_output=True, text=True,
                           timeout=60, env=ros_env)
    assert probe.returncode == 0, probe.stderr
    probe_end = time.time_ns()
    time.sleep(1.5)
    for name in ("plant_node", "smc_node", "reference_node", "recorder"):
        assert group.procs[name].returncode is None, group.procs[name].log()
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    msgs = read_decoded(out, ["/wheel_torques", "/diagnostics"])
    # the probe's own malformed torques (stamp 0) are on the same topic: keep the SMC's
    efforts = [v for topic, _, m in msgs if topic == "/wheel_torques"
               and m.header.stamp.sec > 0 for v in m.effort]
    assert len(efforts) > 1000
    assert all(math.isfinite(v) and abs(v) <= 30.0 for v in efforts)
    last = {}
    for topic, _, m in msgs:
        if topic == "/diagnostics":
            for s in m.status:
                last[s.name.split(":")[0]] = {kv.key: kv.value for kv in s.values}
    smc, plant = last["smc_node"], last["plant_node"]
    # keep-last QoS may coalesce a burst, so each kind is counted at least once, not 20 times
    for reason in ("non_finite", "wrong_size", "wrong_names", "empty"):
        assert int(smc.get(f"state_drop.{reason}", 0)) >= 1, smc
        assert int(plant.get(f"torque_drop.{reason}", 0)) >= 1, plant
        assert int(smc.get(f"reference_drop.{reason}", 0)) >= 1, smc
    assert int(smc["state_drops"]) >= 40 and int(smc["reference_drops"]) >= 40, smc
    assert int(smc.get("state_drop.future", 0)) >= 1, smc
    after = [t for topic, t, m in msgs if topic == "/wheel_torques" and t > probe_end + 0.2e9]
    assert len(after) > 500  # a state stamped in the future did not block the loop
    assert "Traceback" not in group.procs["smc_node"].log()


def test_bad_parameter_update_is_rejected_and_old_value_kept(group, ros_env):
    ros = ["--ros-args", "--params-file", paper_params()]
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", ros)
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()

    def set_param(name, value):
        proc = subprocess.run(probe_cmd("set", "smc_node", name, json.dumps(value)),
                              capture_output=True, text=True, timeout=60, env=ros_env)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.strip().splitlines()[-1])

    bad = set_param("controller.smc.k", [-1.0, 10.0])
    assert not bad["successful"] and bad["reason"].startswith(
        "controller.smc.k must be positive definite"), bad
    assert bad["value"] == [10.0, 10.0]
    assert not set_param("controller.smc.switching", "bang")["successful"]
    assert not set_param("controller.smc.eta", float("nan"))["successful"]
    assert not set_param("controller.lambda", [1.0, 2.0, 3.0])["successful"]
    good = set_param("controller.smc.k", [12.0, 12.0])
    assert good["successful"] and good["value"] == [12.0, 12.0]
    # integers would turn the parameter into an integer array: refused, the type kept
    ints = set_param("controller.smc.k", [13, 13])
    assert not ints["successful"] and "DOUBLE_ARRAY" in ints["reason"], ints
    assert ints["value"] == [12.0, 12.0]
    assert not set_param("controller.gain_units", "newton")["successful"]
    assert set_param("controller.gain_units", "acceleration")["successful"]  # (14): no state
    assert smc.returncode is None


def test_each_node_applies_or_refuses_an_update_by_its_own_rule(group, ros_env):
    """ManagedNode's one path for `ros2 param set`: every value checked against its spec,
    even unconfigured; configured, the reference node takes its reference's parameters at
    once but not reference.type, and the plant refuses any of its own (read at configure)."""
    ros = ["--ros-args", "--params-file", paper_params()]
    plant = group.start_module("plant_node", "nhsmc_ros.nodes.plant_node",
                               [*ros, "-p", "autostart:=false"])
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node", ros)
    assert group.wait_ready({"/reference_node": "active"}).ready, ref.log()

    def set_param(node, name, value):
        proc = subprocess.run(probe_cmd("set", node, name, json.dumps(value)),
                              capture_output=True, text=True, timeout=60, env=ros_env)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.strip().splitlines()[-1])

    unconfigured = set_param("plant_node", "rate", 500.0)
    assert unconfigured["successful"], unconfigured  # kept for configure
    bad = set_param("plant_node", "rate", -1.0)
    assert not bad["successful"] and "rate" in bad["reason"], bad
    assert set_param("reference_node", "reference.offset", [0.1, 0.0])["successful"]
    kind = set_param("reference_node", "reference.type", "circle")
    assert not kind["successful"] and "read at configure" in kind["reason"], kind
    assert kind["value"] == "paper"
    done = subprocess.run(probe_cmd("transition", "plant_node", "configure"),
                          capture_output=True, text=True, timeout=60, env=ros_env)
    assert json.loads(done.stdout)["state"] == "inactive", done.stdout + plant.log()
    configured = set_param("plant_node", "rate", 250.0)
    assert not configured["successful"] and "read at configure" in configured["reason"]
    assert configured["value"] == 500.0 and "rejected parameter update" in plant.log()


def test_integers_in_a_file_are_taken_as_floats(group, tmp_path):
    """`k: [10, 10]` and `state_timeout: 1` (YAML integers) configure the floats they mean,
    so the parameters keep their types (ros2 param describe: double array, double)."""
    ints = tmp_path / "ints.yaml"
    ints.write_text("/**/smc_node:\n  ros__parameters:\n    controller:\n      smc:\n"
                    "        k: [11, 11]\n"
                    "    state_timeout: 1\n")
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [
        "--ros-args", "--params-file", paper_params(), "--params-file", str(ints)])
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()
    proc = subprocess.run(probe_cmd("set", "smc_node", "controller.smc.k", json.dumps([12, 12])),
                          capture_output=True, text=True, timeout=60, env=group.env)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not out["successful"] and out["value"] == [11.0, 11.0], out
    assert group.stop(["smc_node"]) == {"smc_node": 0}


def test_streams_are_best_effort_and_ros_qos_overrides_apply(group):
    ros = ["--ros-args", "--params-file", paper_params()]
    group.start_module("plant_node", "nhsmc_ros.nodes.plant_node",
                       [*ros, "-p", "qos_overrides./state.publisher.reliability:=reliable"])
    group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", ros)
    probe = subprocess.run(probe_cmd("qos", "/state", "/odom", "/wheel_torques", "/smc_state"),
                           capture_output=True, text=True, timeout=60, env=group.env)
    assert probe.returncode == 0, probe.stderr
    assert json.loads(probe.stdout) == {"/state": ["reliable"], "/odom": ["best_effort"],
                                        "/wheel_torques": ["best_effort"],
                                        "/smc_state": ["best_effort"]}


def test_a_degraded_loop_is_said_in_the_log_and_diagnostics(group, tmp_path):
    """Thresholds no real loop meets (p99 latency under 1 us) stand in for a loaded machine."""
    out = tmp_path / "degraded.mcap"
    start_loop(group, out, plant_args=["-p", "latency_warn:=0.000001"])
    plant = group.procs["plant_node"]
    assert plant.wait_for_log("loop degraded", 30.0), plant.log()
    assert "p99 latency" in plant.log()
    time.sleep(1.5)
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    assert "CPU" in plant.log()
    statuses = [s for _, _, m in read_decoded(out, ["/diagnostics"]) for s in m.status
                if s.name.startswith("plant_node")]
    degraded = [s for s in statuses if s.message.startswith("loop degraded")]
    assert degraded and all(s.level in (1, b"\x01") for s in degraded)
    assert any(kv.key == "loop_degraded" for kv in degraded[-1].values)


def test_readiness_waits_for_the_plant_to_have_simulated_so_many_steps(group, tmp_path, ros_env):
    """`reached`: a number of the plant's /diagnostics status (its `steps`: periods simulated) at
    least so; one never reached is named with what the node last said, by the group's checker
    and by the command line."""
    start_loop(group, tmp_path / "reached.mcap")
    ran = group.wait_ready(reached={"/plant_node": {"steps": 1500}}, timeout=60.0)
    assert ran.ready, ran.describe()
    never = group.wait_ready(reached={"/plant_node": {"steps": 1e12}}, timeout=2.5)
    assert not never.ready
    (said,) = never.missing
    head, _, tail = said.partition(" says steps ")
    assert head == "/plant_node" and tail.endswith(", not yet 1e+12"), said
    assert 1500 <= float(tail.split(",")[0]) < 1e12, said
    cli = subprocess.run([sys.executable, "-m", "nhsmc_ros.readiness", "--reached",
                          "/plant_node=steps:1e12", "--reached", "/no_node=steps:1",
                          "--timeout", "2.5"], capture_output=True, text=True, timeout=60,
                         env=ros_env)
    assert cli.returncode == 1, cli.stderr
    missing = json.loads(cli.stdout)["missing"]
    assert missing[1] == "/no_node says steps (nothing yet), not yet 1", missing
    assert missing[0].startswith("/plant_node says steps "), missing
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes


def test_a_deactivated_controller_is_not_taken_for_a_late_one(group, tmp_path):
    """`lifecycle set /smc_node deactivate`: the plant says once that no controller answers
    (and what it does with the torque), never that the loop is degraded by CPU load; it says
    so again when the controller is back."""
    out = tmp_path / "deactivated.mcap"
    start_loop(group, out, plant_args=["-p", "diagnostics_period:=0.5"])
    plant = group.procs["plant_node"]
    proc = subprocess.run(probe_cmd("transition", "smc_node", "deactivate"),
                          capture_output=True, text=True, timeout=60, env=group.env)
    assert proc.returncode == 0, proc.stderr
    off = json.loads(proc.stdout)
    assert off["ok"] and off["state"] == "inactive", off
    assert plant.wait_for_log("no controller answers", 20.0), plant.log()
    time.sleep(1.5)
    proc = subprocess.run(probe_cmd("transition", "smc_node", "activate"),
                          capture_output=True, text=True, timeout=60, env=group.env)
    assert proc.returncode == 0, proc.stderr
    assert plant.wait_for_log("a controller answers again", 20.0), plant.log()
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    assert plant.log().count("no controller answers") == 1, plant.log()
    lines = [(float(line.split("[")[2].split("]")[0]), line)
             for line in plant.log().splitlines() if line.count("[") >= 3]
    back = next(t for t, line in lines if "a controller answers again" in line)
    gone = next(t for t, line in lines if "no controller answers" in line)
    # from the first window wholly after the last answer (the one before it may say that the
    # answers it had came late on a loaded machine) to the return (whose own window may be
    # late too on a slow host): the absence, never lateness. That window ends 0.5-1.0 s after
    # the last answer, as its phase falls: a fixed "deactivation + 0.6 s" missed it 1 run in 5.
    absent = [line for t, line in lines if max(off["done"], gone) <= t < back]
    assert absent and not any("degraded" in line or "CPU" in line for line in absent), absent
    statuses = [s for _, _, m in read_decoded(out, ["/diagnostics"]) for s in m.status
                if s.name.startswith("plant_node")]
    silent = [s for s in statuses if s.message.startswith("no controller answers")]
    assert len(silent) >= 2 and all(s.level in (1, b"\x01") for s in silent), statuses
    assert "holding the last torque" in silent[0].message
    assert any(kv.key == "loop_unanswered" for kv in silent[-1].values)


def test_the_readme_lower_rate_runs_the_loop(group, tmp_path):
    """The README's parameters for a slower loop, as a second parameter file."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme[readme.index("### Real-time priority: a loop that keeps time on a busy"):]
    slower = tmp_path / "slower.yaml"
    slower.write_text(re.search(r"```yaml\n(.*?)```", section, re.S).group(1))
    out = tmp_path / "slower.mcap"
    extra = ["--params-file", str(slower)]
    start_loop(group, out, smc_args=extra, plant_args=extra)
    ran_for(group, 500)
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    assert "at 250 Hz" in group.procs["plant_node"].log()
    msgs = read_decoded(out, ["/state", "/smc_state"])
    states = [m for topic, _, m in msgs if topic == "/state"]
    sliding = [m for topic, _, m in msgs if topic == "/smc_state"]
    periods = sorted(stamp_ns(b) - stamp_ns(a) for a, b in zip(states, states[1:]))
    assert periods[len(periods) // 2] == 4_000_000
    errors = sorted(abs(v) for m in sliding[-200:] for v in m.position[:2])
    assert errors[len(errors) // 2] < 0.05  # tracking (untracked: ~2); late answers add error
