"""Fault injection: SIGKILL of each node in turn, resent, refused and unstamped input
(fuzzed subscriptions: test_fuzz.py)."""

from __future__ import annotations

import json
import subprocess
import time

from conftest import probe_cmd
from rosbag_tools import read_decoded
from test_loop import paper_params, start_loop, start_reference

def test_sigkill_each_node_then_restart_recovers(group, tmp_path, ros_env):
    out = tmp_path / "faults.mcap"
    ros = ["--ros-args", "--params-file", paper_params()]
    start_loop(group, out)
    time.sleep(1.5)
    for name in ("smc_node", "plant_node"):
        group.kill(name)
        time.sleep(0.7)
        proc = group.start_module(name + "_again", f"nhsmc_ros.nodes.{name}",
                                  [*ros, "-r", f"__node:={name}"])
        assert group.wait_ready({f"/{name}": "active"}).ready, proc.log()
        time.sleep(2.5)
    group.kill("reference_node")
    time.sleep(0.7)
    start_reference(group, "reference_node_again")
    time.sleep(3.0)
    t_kill = time.time_ns()
    group.kill("recorder")
    codes = group.stop([n for n, p in group.procs.items() if p.returncode is None])
    assert all(c == 0 for c in codes.values()), codes
    fixed = tmp_path / "fixed.mcap"
    rec = subprocess.run([*probe_cmd()[:1], "-m", "nhsmc_ros.cli", "recover", str(out),
                          str(fixed)], capture_output=True, text=True, timeout=60, env=ros_env)
    assert rec.returncode == 0, rec.stderr
    msgs = read_decoded(fixed, ["/smc_state", "/wheel_torques"])
    assert t_kill - msgs[-1][1] < 0.5e9  # flushed every 100 ms (later on a loaded machine)
    sliding = [m for topic, _, m in msgs if topic == "/smc_state"]
    assert len(sliding) > 3000
    norms = sorted(abs(m.position[4]) + abs(m.position[5]) for m in sliding[-500:])
    assert norms[len(norms) // 2] < 0.3  # back near s = 0 (s(0) = 4.5; late answers add to it)


def smc_with_reference(group):
    """smc_node and reference_node (the paper's), ready: the SMC has received a reference
    (its own count on /diagnostics) before the probe starts feeding states."""
    ros = ["--ros-args", "--params-file", paper_params()]
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [*ros])
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                             [*ros, "-p", "wait_for_subscribers:=1"])
    ready = group.wait_ready({"/reference_node": "active"},
                             reached={"/smc_node": {"references": 1}})  # discovery can lag
    assert ready.ready, ready.describe() + ref.log() + smc.log()
    return smc


def test_a_state_sent_again_is_answered_again_and_a_changed_one_dropped(group):
    """A lockstep plant sends a state again when its answer may have been lost: the controller
    answers it with the same torque; the same stamp with other values is refused."""
    smc_with_reference(group)
    probe = subprocess.run(probe_cmd("resend"), capture_output=True, text=True, timeout=60,
                           env=group.env)
    assert probe.returncode == 0, probe.stderr
    out = json.loads(probe.stdout)
    answers = out["answers"]
    assert len(answers) == 2 and answers[0] == answers[1] and any(answers[0]), answers
    smc_diag = out["diagnostics"]["smc_node"]
    assert smc_diag["repeated_answers"] == "1" and smc_diag["state_drop.duplicate"] == "1"


def test_states_without_a_stamp_are_each_answered_at_their_receipt(group):
    """`ros2 topic pub` of a JointState without a header: every state is answered, stamped
    with its receipt time (never taken for a repeat of the first), counted and said once."""
    smc = smc_with_reference(group)
    probe = subprocess.run(probe_cmd("unstamped", "10"), capture_output=True, text=True,
                           timeout=60, env=group.env)
    assert probe.returncode == 0, probe.stderr
    out = json.loads(probe.stdout)
    answered = [a for a in out["answers"] if a > 0]
    assert len(answered) >= 10 and len(set(answered)) == len(answered), out["answers"]
    assert answered[0] >= out["sent"][0], (answered[0], out["sent"][0])
    smc_diag = out["diagnostics"]["smc_node"]
    assert smc_diag["unstamped_states"] == "10" and smc_diag["repeated_answers"] == "0", smc_diag
    assert smc.log().count("a state with a zero stamp") == 1, smc.log()
