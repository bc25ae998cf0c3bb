"""The README's ways of driving smc_node with a custom reference topic."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

from calm_runs import on_a_calm_run
from conftest import probe_cmd
from rosbag_tools import read_decoded
from test_loop import start_loop, stop_loop

README = Path(__file__).resolve().parents[2] / "README.md"


def smc_modes(path):
    """The modes the SMC said on /diagnostics (each change is said at once)."""
    return {kv.value for _, _, m in read_decoded(path, ["/diagnostics"]) for s in m.status
            if s.name.startswith("smc_node") for kv in s.values if kv.key == "mode"}


def final_errors(path):
    """Median |e| per output over the last 200 answers (a late answer may spike one). The
    tests bound it by 0.05: it tracks (held still, y -> 1.0 and theta -> 0.5 leave e = 1.0 and
    0.5); a loaded machine's late answers add to it (0.03 with a busy loop on one of the two
    cores), and its precision is the lockstep tests' and the benchmarks'."""
    sliding = [m for _, _, m in read_decoded(path, ["/smc_state"])]
    assert len(sliding) > 500
    return [sorted(abs(m.position[i]) for m in sliding[-200:])[100] for i in (0, 1)]


def test_one_point_setpoint_like_ros2_topic_pub(group, tmp_path, ros_env):
    out = tmp_path / "setpoint.mcap"
    start_loop(group, out, reference=False)
    proc = subprocess.run(probe_cmd("setpoint", "6"), capture_output=True, text=True,
                          timeout=60, env=ros_env)
    assert proc.returncode == 0, proc.stderr
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    assert max(final_errors(out)) < 0.05
    assert "tracking" in smc_modes(out) and "stale_reference" not in smc_modes(out)


def test_a_setpoint_sent_once_is_held_until_replaced(group, tmp_path, ros_env):
    out = tmp_path / "once.mcap"
    start_loop(group, out, reference=False)  # sent once the SMC and the recorder listen
    proc = subprocess.run(probe_cmd("setpoint", "0.1", "2"), capture_output=True, text=True,
                          timeout=60, env=ros_env)
    assert proc.returncode == 0, proc.stderr
    time.sleep(4.0)  # well past reference_timeout (1.5 s)
    codes = stop_loop(group)
    assert all(c == 0 for c in codes.values()), codes
    assert "tracking" in smc_modes(out) and "stale_reference" not in smc_modes(out)
    assert max(final_errors(out)) < 0.05


def test_readme_rclpy_publisher_drives_the_controller(group, tmp_path, ros_env):
    code = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    script = tmp_path / "my_reference.py"
    script.write_text(code)

    def run(out):
        start_loop(group, out, reference=False)
        pub = group.start("my_reference", [sys.executable, str(script)])
        ready = group.wait_ready(modes={"/smc_node": "tracking"}, timeout=60)
        assert ready.ready, ready.describe() + pub.log()
        # 3 s of the loop's own time: the SMC's count of answers, not wall time
        ran = group.wait_ready(reached={"/smc_node": {"torques": 3000}}, timeout=90.0)
        assert ran.ready, ran.describe() + pub.log()
        assert pub.returncode is None, pub.log()
        # Ctrl-C ends the snippet cleanly, however long a loaded host takes to shut DDS down
        # (more than the loop's 5 s once: SIGTERM, exit -15)
        codes = group.stop(["my_reference"], timeout=30.0)
        codes.update(stop_loop(group))
        return codes, pub.log()

    def check(out, result):
        codes, log = result
        assert all(c == 0 for c in codes.values()), codes
        assert "Traceback" not in log, log
        assert "tracking" in smc_modes(out)
        assert max(final_errors(out)) < 0.05

    # theta's ramp follows the snippet's clock: a host that held the loop up once left it
    # 0.097 behind (CI), a run to be made again
    on_a_calm_run(tmp_path, "custom", run, check)
