"""Test harness: every ROS process gets loopback-only discovery, its own ROS_DOMAIN_ID, a
ROS_LOG_DIR in a temporary folder and a hard timeout (signalled as a process group)."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("HOME", "/tmp")

HELPERS = Path(__file__).parent / "helpers"
sys.path.insert(0, str(HELPERS))  # tracking, corruption, other_writers: importable by tests


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


# SIGTERM ends the session like Ctrl-C: fixtures stop their processes; and a node started by
# nhsmc_ros.launcher gets SIGTERM itself if this process dies any other way (SIGKILL)
signal.signal(signal.SIGTERM, _interrupt)
_counter = [0]


def default_sigint() -> None:
    """preexec_fn of a child that must take Ctrl-C as a terminal gives it: a shell's background
    job (nohup make test &) ignores SIGINT, and an ignored signal stays ignored across exec."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


DOMAIN_IDS = [d for d in range(1, 102) if d not in (42, 43, 44)]
"""1..101 without the domains of `make demo`, `make bench` and `make bag`."""


CALLERS_DOMAIN = os.environ.get("ROS_DOMAIN_ID", "").strip()
"""A caller's ROS_DOMAIN_ID (a lab's per-user domain, `colcon test` in a shared workspace): every
test then runs on it alone, one after the other (each test's processes are gone before the
next starts); unset, each test takes its own domain."""
if CALLERS_DOMAIN and not (CALLERS_DOMAIN.isdigit() and int(CALLERS_DOMAIN) <= 232):
    raise pytest.UsageError(f"ROS_DOMAIN_ID={CALLERS_DOMAIN!r} is not a domain id (0-232)")


def next_domain_id() -> int:
    """The caller's ROS_DOMAIN_ID if set, else one of DOMAIN_IDS, distinct per test within a
    run and (by pid) across parallel runs."""
    if CALLERS_DOMAIN:
        return int(CALLERS_DOMAIN)
    _counter[0] += 1
    return DOMAIN_IDS[(os.getpid() * 7 + _counter[0]) % len(DOMAIN_IDS)]


@pytest.fixture
def ros_env(tmp_path):
    from nhsmc_ros.launcher import ros_environment

    env = ros_environment(log_dir=tmp_path / "ros_log", domain_id=next_domain_id())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    repo = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = repo + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture
def group(tmp_path, ros_env):
    from nhsmc_ros.launcher import ProcessGroup

    with ProcessGroup(tmp_path / "logs", ros_env) as g:
        yield g


def probe_cmd(*args: str) -> list[str]:
    return [sys.executable, str(HELPERS / "probe.py"), *args]


DDS_FIXTURES = {"ros_env", "group", "recording", "two_runs", "cluster"}
SLOW_MODULES = {"test_corruption.py", "test_other_writers.py", "test_never_destroy.py",
                "test_sweep.py", "test_sweep_dask.py", "test_bad_input.py", "test_compare.py",
                "test_sample_bag.py", "test_dependencies.py", "test_process_cleanup.py",
                "test_mujoco_plant.py", "test_batch.py", "test_code_checks.py",
                "test_packaging.py", "test_cli_simulate.py"}


def pytest_configure(config):
    config.addinivalue_line("markers", "dds: starts ROS processes (real nodes over loopback "
                            "DDS) or Dask clusters")
    config.addinivalue_line("markers", "slow: takes seconds to minutes (campaigns, sweeps, "
                            "CLI processes)")


def pytest_collection_modifyitems(config, items):
    """`dds` for every test that starts ROS processes or a cluster (by its fixtures, or being
    under test/nodes), `slow` for the modules of long campaigns and CLI runs: `pytest -m "not
    dds and not slow"` is the fast tier."""
    for item in items:
        path = Path(str(item.fspath))
        if DDS_FIXTURES & set(getattr(item, "fixturenames", ())) or path.parent.name == "nodes":
            item.add_marker(pytest.mark.dds)
        if path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
