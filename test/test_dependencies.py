"""Every third-party import of the package is declared where a ROS user gets it (package.xml,
rosdep keys) and a pip user gets it (setup.py), and each node starts with only those."""

from __future__ import annotations

import ast
import importlib.metadata as md
import json
import re
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import HELPERS

REPO = Path(__file__).resolve().parent.parent
ROS_PREFIX = "ros-"  # the PyPI wheels: ros-<package> (ros-jazzy-rclpy is the meta-package)

# rosdep key -> the PyPI distribution it installs (rosdistro rosdep/python.yaml, Ubuntu 24.04)
KEY_DISTRIBUTIONS = {
    "python3-numpy": "numpy", "python3-scipy": "scipy", "python3-yaml": "PyYAML",
    "python3-matplotlib": "matplotlib", "mcap-ros2-support": "mcap-ros2-support",
    "python3-pytest": "pytest", "python3-hypothesis": "hypothesis",
    "python3-rosbags-pip": "rosbags", "python3-colcon-common-extensions":
    "colcon-common-extensions",
}
OPTIONAL = {"mujoco": "mujoco", "dask": "sweep", "pyarrow": "sweep"}
"""Modules imported only when a feature is chosen (plant.engine: mujoco, nhsmc sweep on Dask,
Parquet output): the setup.py extra that installs each, never a requirement of package.xml or
install_requires."""
RECORDING = {"recorder", "player"}
STORAGE = ["mcap", "zstandard", "lz4", "nhsmc_ros.mcap_io.bag", "nhsmc_ros.mcap_io.writer",
           "nhsmc_ros.mcap_io.recover", "nhsmc_ros.analysis"]


def package_xml_keys(*tags: str) -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for e in root if e.tag in tags and e.text}


def imported_modules(folder: Path) -> set[str]:
    """Top-level names of the absolute imports in every .py file under `folder`."""
    names: set[str] = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"nhsmc_ros", "__future__"} - set(OPTIONAL)


def test_optional_modules_are_extras_imported_only_inside_functions():
    tree = ast.parse((REPO / "setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "setup")
    extras = next(ast.literal_eval(k.value) for k in call.keywords if k.arg == "extras_require")
    found = set()
    for path in (REPO / "nhsmc_ros").rglob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        top = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            for name in names:
                root = name.split(".")[0]
                if root in OPTIONAL:
                    found.add(root)
                    assert id(node) not in top, f"{path}: {root} imported at module level"
    assert found == set(OPTIONAL)
    for module, extra in OPTIONAL.items():
        assert module in {_norm(e.split("[")[0]) for e in extras[extra]}, \
            f"{module} is not in the {extra!r} extra"
    assert not set(OPTIONAL) & package_xml_keys("exec_depend", "depend")


def _norm(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


def requirement_closure(dists: set[str]) -> set[str]:
    """The distributions and everything they require (installed, without extras)."""
    todo, seen = [_norm(d) for d in dists], set()
    while todo:
        d = todo.pop()
        if d in seen:
            continue
        seen.add(d)
        try:
            reqs = md.requires(d) or []
        except md.PackageNotFoundError:
            continue
        for r in reqs:
            if "extra ==" in r:
                continue
            todo.append(_norm(re.split(r"[ ;<>=!~\[(]", r, maxsplit=1)[0]))
    return seen


def distributions_of(module: str) -> set[str]:
    return {_norm(d) for d in md.packages_distributions().get(module, [])}


def provided_modules(dists: set[str]) -> set[str]:
    closure = requirement_closure(dists)
    return {m for m, ds in md.packages_distributions().items()
            if any(_norm(d) in closure for d in ds)}


def ros_package(dists: set[str]) -> str | None:
    ros = [d for d in dists if d.startswith(ROS_PREFIX)]
    return ros[0][len(ROS_PREFIX):].replace("-", "_") if ros else None


def check_declared(modules: set[str], keys: set[str]) -> list[str]:
    problems = []
    unknown = {k for k in keys if "-" in k and k not in KEY_DISTRIBUTIONS}
    assert not unknown, f"system keys this test cannot map to a distribution: {unknown}"
    provided = provided_modules({KEY_DISTRIBUTIONS[k] for k in keys if k in KEY_DISTRIBUTIONS})
    for module in sorted(modules):
        dists = distributions_of(module)
        assert dists, f"{module} is not installed here: cannot check it"
        pkg = ros_package(dists)
        if pkg is not None:
            if pkg not in keys:
                problems.append(f"{module}: ROS package {pkg} not in package.xml")
        elif module not in provided:
            problems.append(f"{module} ({sorted(dists)}): no declared rosdep key provides it")
    return problems


def test_runtime_imports_are_declared_in_package_xml():
    keys = package_xml_keys("exec_depend", "depend")
    assert "python3-zstandard" not in keys  # no such rosdep key: rosdep install would fail
    assert check_declared(imported_modules(REPO / "nhsmc_ros"), keys) == []
    assert imported_modules(REPO / "launch") <= keys  # ROS packages, not installed here


def test_test_imports_are_declared_in_package_xml():
    keys = package_xml_keys("exec_depend", "depend", "test_depend")
    local = {p.stem for p in (REPO / "test").rglob("*.py")}
    modules = imported_modules(REPO / "test") - local
    assert check_declared(modules, keys) == []


def test_the_check_finds_an_undeclared_dependency():
    keys = package_xml_keys("exec_depend")
    assert check_declared({"hypothesis", "rosbags"}, keys) == [
        "hypothesis (['hypothesis']): no declared rosdep key provides it",
        "rosbags (['rosbags']): no declared rosdep key provides it"]
    assert check_declared({"rclpy", "lifecycle_msgs"}, keys - {"rclpy"}) != []


def test_runtime_imports_are_install_requires():
    tree = ast.parse((REPO / "setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "setup")
    requires = next(ast.literal_eval(k.value) for k in call.keywords
                    if k.arg == "install_requires")
    provided = provided_modules(set(requires))
    for module in imported_modules(REPO / "nhsmc_ros"):
        if ros_package(distributions_of(module)) is None:
            assert module in provided, f"{module} missing from install_requires"
            assert distributions_of(module) & {_norm(r) for r in requires}, \
                f"{module} is only installed by a dependency of a dependency"


def declared_environment(recording: bool) -> tuple[list[str], list[str]]:
    """(allowed top-level modules, forbidden modules) for a node on a ROS install that has
    what package.xml declares."""
    keys = package_xml_keys("exec_depend", "depend")
    ros = {d.metadata["Name"] for d in md.distributions()
           if _norm(d.metadata["Name"]).startswith(ROS_PREFIX)}
    allowed = provided_modules(ros | {KEY_DISTRIBUTIONS[k] for k in keys
                                      if k in KEY_DISTRIBUTIONS})
    return sorted(allowed), ([] if recording else STORAGE)


@pytest.mark.parametrize("node", ["plant_node", "smc_node", "reference_node", "recorder",
                                  "player"])
def test_node_starts_with_only_declared_dependencies(group, tmp_path, node):
    allowed, forbidden = declared_environment(node in RECORDING)
    assert "hypothesis" not in allowed and "rosbags" not in allowed
    args = {"recorder": ["-p", f"output:={tmp_path / 'x.mcap'}"],
            "player": ["-p", f"bag:={REPO / 'bags' / 'paper_demo.mcap'}", "-p", "loop:=true",
                       "-p", "wait_for_subscribers:=0.0"]}.get(node, [])
    proc = group.start(node, [sys.executable, str(HELPERS / "declared_only.py"),
                              json.dumps(allowed), json.dumps(forbidden),
                              f"nhsmc_ros.nodes.{node}", "--ros-args", *args])
    managed = node in ("plant_node", "smc_node", "reference_node")
    ready = group.wait_ready({f"/{node}": "active"} if managed else None,
                             exists=[] if managed else [f"/{node}"])
    assert ready.ready, ready.describe() + proc.log()
    time.sleep(1.0)
    assert proc.returncode is None, proc.log()
    assert group.stop([node])[node] == 0, proc.log()
    assert "Error" not in proc.log(), proc.log()


def test_the_declared_environment_refuses_what_is_not_declared(group):
    allowed, forbidden = declared_environment(False)
    proc = group.start("x", [sys.executable, str(HELPERS / "declared_only.py"),
                             json.dumps(allowed), json.dumps(forbidden), "nhsmc_ros.analysis"])
    proc.popen.wait(timeout=60)
    assert proc.returncode != 0
    assert "must not be imported" in proc.log()


def test_the_suite_is_collected_without_hypothesis_skipping_only_the_fuzz_test(tmp_path):
    """`colcon test` on a machine without python3-hypothesis (and so without its pytest
    plugin): collection succeeds and the fuzz test is skipped saying which package is
    missing."""
    import os
    import subprocess

    code = ("import sys; sys.modules['hypothesis'] = None; import pytest; "
            "sys.exit(pytest.main(['-q', '-p', 'no:cacheprovider', '-rs', "
            "'test/nodes/test_fuzz.py', 'test/nodes/test_faults.py', '--collect-only']))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=REPO,
                          env={**os.environ, "PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "python3-hypothesis (a test_depend) is not installed" in proc.stdout, proc.stdout
    assert "test_faults.py::test_sigkill_each_node_then_restart_recovers" in proc.stdout
