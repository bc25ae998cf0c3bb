"""colcon builds the package into the ament layout that `ros2 run` and `ros2 launch` use."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
EXECUTABLES = ("plant_node", "reference_node", "smc_node", "recorder", "player", "nhsmc")


def colcon() -> str:
    exe = Path(sys.executable).parent / "colcon"
    if not exe.exists():
        pytest.skip("colcon is not installed (pip install colcon-common-extensions)")
    return str(exe)


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    base = tmp_path_factory.mktemp("colcon")
    src = base / "src" / "nhsmc_ros"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "install", "log", "*.mcap", "__pycache__", ".ros_log"))
    proc = subprocess.run([colcon(), "build", "--base-paths", str(base / "src"),
                           "--build-base", str(base / "build"),
                           "--install-base", str(base / "install")],
                          cwd=base, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return base / "install"


def test_package_xml_is_format_3_ament_python_without_pypi_names():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "nhsmc_ros"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.iter() if e.tag.endswith("depend")}
    for needed in ("rclpy", "std_msgs", "sensor_msgs", "nav_msgs", "trajectory_msgs",
                   "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs", "python3-numpy"):
        assert needed in deps
    assert not any(d.startswith("ros-jazzy") for d in deps)


def test_installed_layout(install):
    prefix = install / "nhsmc_ros"
    share = prefix / "share" / "nhsmc_ros"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" /
            "nhsmc_ros").is_file()
    assert (share / "package.xml").is_file()
    assert (share / "config" / "paper.yaml").is_file()
    for name in ("diffbot.urdf", "diffbot.yaml", "diffbot_controllers.yaml"):
        assert (share / "config" / "robot" / name).is_file(), name
    assert (share / "launch" / "nhsmc.launch.py").is_file()
    compile(Path(share / "launch" / "nhsmc.launch.py").read_text(), "launch", "exec")
    for exe in EXECUTABLES:
        path = prefix / "lib" / "nhsmc_ros" / exe
        assert path.is_file() and os.access(path, os.X_OK), exe


def test_executables_resolve_through_ament_index_like_ros2_run(install, ros_env):
    env = dict(ros_env)
    env["AMENT_PREFIX_PATH"] = str(install / "nhsmc_ros")
    site = next((install / "nhsmc_ros" / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = str(site)
    code = (
        "import os\n"
        "from ament_index_python.packages import get_package_prefix, get_package_share_directory\n"
        "prefix = get_package_prefix('nhsmc_ros')\n"
        "print(os.path.join(prefix, 'lib', 'nhsmc_ros', 'smc_node'))\n"
        "print(get_package_share_directory('nhsmc_ros'))\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    exe, share = out.stdout.split()
    assert Path(exe) == install / "nhsmc_ros" / "lib" / "nhsmc_ros" / "smc_node"
    assert Path(share, "config", "paper.yaml").is_file()
    log = install.parent / "smc_node.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([exe, "--ros-args", "--params-file",
                                 str(Path(share, "config", "paper.yaml"))], env=env,
                                stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        from nhsmc_ros.launcher import wait_until_ready

        ready = wait_until_ready(env, {"/smc_node": "active"})
        assert ready.ready, ready.describe() + log.read_text()
        import signal

        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
            proc.wait()


def test_colcon_test_collects_every_test(install):
    """`colcon test` runs pytest on the package: collection needs every test dependency,
    which package.xml declares (test_dependencies.py checks the declaration)."""
    base = install.parent
    proc = subprocess.run([colcon(), "test", "--base-paths", str(base / "src"),
                           "--build-base", str(base / "build"),
                           "--install-base", str(base / "install"),
                           "--event-handlers", "console_direct+",
                           "--pytest-args", "--collect-only", "-q"],
                          cwd=base, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "errors during collection" not in proc.stdout, proc.stdout
    counted = [int(n) for n in re.findall(r"^(\d+) tests? collected", proc.stdout, re.M)]
    assert counted and counted[0] > 100, proc.stdout[-2000:]


def test_the_suite_runs_on_the_callers_domain_when_one_is_set():
    root = Path(__file__).resolve().parent
    code = "import conftest; print(conftest.next_domain_id(), conftest.next_domain_id())"

    def ids(domain):
        env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
        if domain is not None:
            env["ROS_DOMAIN_ID"] = domain
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              cwd=root, env=env, timeout=60)

    assert ids("57").stdout.split() == ["57", "57"]
    unset = ids(None).stdout.split()
    assert len(set(unset)) == 2 and not {"42", "43", "44"} & set(unset), unset
    bad = ids("lab")
    assert bad.returncode != 0 and "is not a domain id" in bad.stderr, bad.stderr
