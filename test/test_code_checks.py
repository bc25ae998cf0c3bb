"""ruff and mypy keep the code as README's "How we want the code" says: the repository's own
configuration (ruff.toml, mypy.ini), run by the test command, so a failing check fails CI.
They are development tools, installed by `make test` (the `test` extra); a ROS workspace
without them skips these two tests."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def run(tool: str, *args: str) -> subprocess.CompletedProcess:
    pytest.importorskip(tool, reason=f"{tool} is a development tool (pip install {tool})")
    return subprocess.run([sys.executable, "-m", tool, *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_ruff_finds_nothing():
    proc = run("ruff", "check", "--no-cache", ".")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_mypy_finds_nothing(tmp_path):
    proc = run("mypy", "--cache-dir", str(tmp_path / "mypy"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "no issues found" in proc.stdout


def _imports() -> dict[str, set[str]]:
    """Each module of the package and the package modules it imports, at module level or
    inside a function alike."""
    root = REPO / "nhsmc_ros"
    modules = {".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__"): p
               for p in root.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[:len(package.split(".")) - node.level + 1] \
                    if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                found = [f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target
                         for a in node.names]
            elif isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            else:
                continue
            graph[name] |= {m for m in found if m in modules and m != name}
    return graph


def test_no_import_circle_in_the_package():
    """No module imports, directly or through others, one that imports it: an import moved
    inside a function to break a circle counts as an import."""
    graph = _imports()
    assert len(graph) > 50 and "nhsmc_ros.core.systems" in graph["nhsmc_ros.core.controller"]

    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), [start]
        while todo:
            m = todo.pop()
            if m == goal:
                return True
            if m not in seen:
                seen.add(m)
                todo += graph[m]
        return False

    circles = sorted((a, b) for a in graph for b in graph[a] if reaches(b, a))
    assert circles == []


def test_type_ignores_stay_few():
    """Issue 26 cut the package's `# type: ignore` comments from 46 to 7; a new one needs a
    reason the types cannot give (at most 11, a quarter of the 46)."""
    found = [f"{path.relative_to(REPO)}:{n}" for path in sorted((REPO / "nhsmc_ros").rglob("*.py"))
             for n, line in enumerate(path.read_text().splitlines(), 1) if "type: ignore" in line]
    assert len(found) <= 11, found
