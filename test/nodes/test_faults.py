"""Fault injection: fuzzed subscriptions (hypothesis), and SIGKILL of each node in turn."""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from conftest import next_domain_id, probe_cmd
from rosbag_tools import read_decoded
from test_loop import paper_params, start_loop, start_reference, stop_loop

NAMES = {
    "state": [["x", "y", "theta"], ["theta", "y", "x"], ["x", "y"], [], ["x", "x", "theta"],
              ["a", "b", "c"], ["x", "y", "theta", "extra"]],
    "torque": [["wheel_1", "wheel_2"], ["wheel_2", "wheel_1"], ["wheel_1"], [],
               ["wheel_1", "wheel_1"], ["left", "right"]],
    "reference": [["y", "theta"], ["theta", "y"], ["y"], [], ["y", "y"], ["a", "b"]],
}
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, 1e308, -1e308, 1e-320, float("nan"), float("inf")]),
                   st.floats(-10, 10))


@st.composite
def message(draw):
    kind = draw(st.sampled_from(sorted(NAMES)))
    return {"kind": kind, "names": draw(st.sampled_from(NAMES[kind])),
            "values": draw(st.lists(VALUES, min_size=0, max_size=5)),
            "vel": draw(st.integers(0, 5)), "points": draw(st.integers(0, 3)),
            "stamp": draw(st.sampled_from(["now", "zero", "repeat", "old", "stale", "future"]))}


LIMIT = 30.0


@settings(max_examples=2, deadline=None, derandomize=True,
          phases=[Phase.explicit, Phase.reuse, Phase.generate],
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(batch=st.lists(message(), min_size=150, max_size=250))
def test_fuzzed_subscriptions_never_kill_a_node(batch, tmp_path_factory):
    from nhsmc_ros.launcher import ProcessGroup, ros_environment

    tmp = tmp_path_factory.mktemp("fuzz")
    env = ros_environment(log_dir=tmp / "ros", domain_id=next_domain_id())
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    spec_file = tmp / "batch.json"
    spec_file.write_text(json.dumps(batch, allow_nan=True))
    out = tmp / "fuzz.mcap"
    with ProcessGroup(tmp / "logs", env) as group:
        start_loop(group, out, smc_args=["-p", f"controller.torque_limit:=[{LIMIT}, {LIMIT}]"])
        time.sleep(0.5)
        probe = subprocess.run(probe_cmd("fuzz", str(spec_file)), capture_output=True,
                               text=True, timeout=120, env=env)
        assert probe.returncode == 0, probe.stderr
        time.sleep(2.5)  # at least two /diagnostics periods after the last fuzzed message
        for name, proc in group.procs.items():
            assert proc.returncode is None, f"{name} died:\n{proc.log()[-2000:]}"
        codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    msgs = read_decoded(out, ["/wheel_torques", "/diagnostics"])
    ours = [m for topic, _, m in msgs if topic == "/wheel_torques"
            and list(m.name) == ["wheel_1", "wheel_2"] and len(m.effort) == 2
            and m.header.stamp.sec > 0 and all(math.isfinite(v) and abs(v) <= LIMIT
                                               for v in m.effort)]
    assert len(ours) > 500
    last: dict[str, dict[str, str]] = {}
    for topic, _, m in msgs:
        if topic == "/diagnostics":
            for s in m.status:
                last[s.name.split(":")[0]] = {kv.key: kv.value for kv in s.values}

    def has_bad_names(kind, good):  # names the nodes must refuse (missing or repeated joints)
        return any(m["kind"] == kind and not (set(good) <= set(m["names"]) and len(
            set(m["names"])) == len(m["names"])) for m in batch)

    if has_bad_names("state", ["theta", "x", "y"]):
        assert int(last["smc_node"]["state_drops"]) > 0, last["smc_node"]
    if has_bad_names("reference", ["theta", "y"]):
        assert int(last["smc_node"]["reference_drops"]) > 0, last["smc_node"]
    if has_bad_names("torque", ["wheel_1", "wheel_2"]):
        assert int(last["plant_node"]["torque_drops"]) > 0, last["plant_node"]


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


def test_a_state_sent_again_is_answered_again_and_a_changed_one_dropped(group):
    """A lockstep plant sends a state again when its answer may have been lost: the controller
    answers it with the same torque; the same stamp with other values is refused."""
    ros = ["--ros-args", "--params-file", paper_params()]
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [*ros])
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                             [*ros, "-p", "wait_for_subscribers:=1"])
    ready = group.wait_ready({"/reference_node": "active"},
                             {"/smc_node": ["/reference"]})
    assert ready.ready, ready.describe() + ref.log()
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
    ros = ["--ros-args", "--params-file", paper_params()]
    smc = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node", [*ros])
    assert group.wait_ready({"/smc_node": "active"}).ready, smc.log()
    ref = group.start_module("reference_node", "nhsmc_ros.nodes.reference_node",
                             [*ros, "-p", "wait_for_subscribers:=1"])
    ready = group.wait_ready({"/reference_node": "active"},
                             {"/smc_node": ["/reference"]})
    assert ready.ready, ready.describe() + ref.log()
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
