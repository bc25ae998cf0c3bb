"""No process a test starts outlives the test session, however the session ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import default_sigint

INNER = '''
import os, time
def test_runs_a_node(group):
    p = group.start_module("smc_node", "nhsmc_ros.nodes.smc_node")
    assert group.wait_ready({"/smc_node": "active"}).ready
    open(os.environ["PIDFILE"], "w").write(str(p.popen.pid))
    time.sleep(120)
'''


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL],
                         ids=["ctrl-c", "sigterm", "sigkill"])
def test_no_node_outlives_an_interrupted_session(tmp_path, ros_env, how):
    (tmp_path / "test_inner.py").write_text(INNER)
    pidfile = tmp_path / "pid"
    env = {**ros_env, "PIDFILE": str(pidfile),
           "PYTHONPATH": str(Path(__file__).parent) + os.pathsep + ros_env["PYTHONPATH"]}
    session = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                                "-p", "conftest", str(tmp_path / "test_inner.py")],
                               cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, start_new_session=True,
                               preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + 60
        while not pidfile.exists() or not pidfile.read_text():
            assert session.poll() is None, session.stdout.read().decode()
            assert time.monotonic() < deadline, "the inner test did not start its node"
            time.sleep(0.05)
        pid = int(pidfile.read_text())
        assert alive(pid)
        session.send_signal(how)
        session.wait(timeout=30)
        deadline = time.monotonic() + 10
        while alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(pid), f"node {pid} outlived the session ended by {how!r}"
    finally:
        if session.poll() is None:
            os.killpg(session.pid, signal.SIGKILL)
            session.wait()


def test_a_readiness_process_that_hangs_is_replaced_and_asked_again(ros_env):
    """A readiness process that does not answer by its deadline (a hung DDS participant;
    here SIGSTOP) is killed and a new one answers the same wait."""
    from nhsmc_ros.launcher import ReadinessChecker

    checker = ReadinessChecker(ros_env)
    checker.answer_slack_s = 2.0
    try:
        first = checker.wait(exists=["/nobody"], timeout=0.5)
        assert not first.ready and "/nobody is not in the ROS graph" in first.describe()
        hung = checker._proc
        assert hung is not None
        os.kill(hung.pid, signal.SIGSTOP)
        again = checker.wait(exists=["/nobody"], timeout=0.5)
        assert hung.poll() is not None  # killed
        assert "/nobody is not in the ROS graph" in again.describe(), again.describe()
        assert checker._proc is not None and checker._proc.pid != hung.pid
    finally:
        checker.close()
