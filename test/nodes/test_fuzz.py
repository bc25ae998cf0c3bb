"""Fuzzed subscriptions (hypothesis): no message kills a node. Skipped, saying so, where
hypothesis (package.xml's test_depend python3-hypothesis) is not installed."""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path

import pytest

pytest.importorskip("hypothesis", reason="python3-hypothesis (a test_depend) is not installed: "
                    "rosdep install --from-paths src -i -y, or pip install hypothesis")

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from conftest import next_domain_id, probe_cmd  # noqa: E402
from rosbag_tools import read_decoded  # noqa: E402
from test_loop import start_loop, stop_loop  # noqa: E402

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
