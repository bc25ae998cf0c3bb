"""The README, the parameter files and the parameter declarations say the same."""

from __future__ import annotations

import math
import re
from pathlib import Path

import yaml

from nhsmc_ros.core.specs import ParamSpec, flatten, node_of_section
from nhsmc_ros.core.node_params import node_specs

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()

NODE_SPECS = {node: list(node_specs(node, "wmr").values())
              for node in ("smc_node", "plant_node", "reference_node", "recorder")}


def parse_default(text: str):
    """A README default cell: number with unit, true/false, `string`, `[a,b]`, zeros."""
    text = text.strip()
    if text.startswith("`") and text.endswith("`"):
        inner = text.strip("`")
        if inner.startswith("["):
            return [float(v) for v in inner.strip("[]").split(",")]
        return inner
    if text in ("true", "false"):
        return text == "true"
    if text == "zeros":
        return "zeros"
    m = re.fullmatch(r"([-+0-9.e]+)\s*(ms|s|Hz|N m)?", text)
    if m:
        value = float(m.group(1))
        return value / 1000.0 if m.group(2) == "ms" else value
    return None


def readme_defaults() -> list[tuple[ParamSpec, object]]:
    out = []
    for line in README.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 4 or not cells[0].startswith("`"):
            continue
        names = re.findall(r"`([a-z0-9_.]+)`", cells[0].split("(+")[0])
        defaults = re.split(r",\s*(?![^\[]*\])", cells[2])
        node = {"smc": "smc_node", "plant": "plant_node", "reference": "reference_node"}.get(
            cells[1].split()[0], "smc_node")
        specs = {s.name: s for s in NODE_SPECS[node]}
        if len(names) != len(defaults) or not all(n in specs for n in names):
            continue
        if len(defaults) > 1 and re.fullmatch(r"[-+0-9.e]+ s", defaults[-1].strip()):
            defaults = [d if re.search(r"[a-zA-Z`]", d) else d + " s" for d in defaults]
        out += [(specs[n], parse_default(d)) for n, d in zip(names, defaults)]
    return out


def same(spec_default, documented) -> bool:
    if documented == "zeros" or (spec_default == [] and isinstance(documented, list)):
        return not any(documented if spec_default == [] else spec_default)  # [] means zeros
    if isinstance(spec_default, list) and isinstance(documented, list):
        return len(spec_default) == len(documented) and all(
            a == b or (math.isinf(a) and math.isinf(b)) for a, b in zip(spec_default, documented))
    if isinstance(spec_default, bool) or isinstance(documented, str):
        return spec_default == documented
    return math.isclose(float(spec_default), float(documented))


def test_readme_parameter_table_gives_the_declared_defaults():
    rows = readme_defaults()
    assert len(rows) >= 20, rows
    wrong = [(spec.name, d, spec.default) for spec, d in rows if d is not None and
             not same(spec.default, d)]
    assert wrong == []


def test_paper_yaml_is_the_declared_defaults():
    """config/paper.yaml reproduces Section IV, which the defaults are: nothing in it may
    differ from what the README documents."""
    data = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())
    checked = 0
    for key, section in data.items():
        specs = {s.name: s for s in NODE_SPECS[node_of_section(key)]}
        for name, value in flatten(section["ros__parameters"]).items():
            assert name in specs, f"{key}: {name} is not a parameter of the node"
            assert same(specs[name].default, value), (key, name, value)
            checked += 1
    assert checked >= 30


def test_readme_reference_timeout_sentence_matches():
    assert "reference_timeout" in README
    timeout = node_specs("smc_node", "wmr")["reference_timeout"].default
    assert f"default {timeout:g} s" in README


def test_documents_cite_only_files_the_repository_has():
    """The steering notes (NOTES.md) are not the user's: the package's own account is
    docs/paper-notes.md, and every relative link of the README resolves."""
    files = [REPO / "README.md", REPO / "BENCHMARKS.md", REPO / "package.xml"]
    for folder in ("nhsmc_ros", "config", "launch", "docs", "benchmarks", "test", "bags"):
        files += [p for p in (REPO / folder).rglob("*") if p.suffix in (".py", ".md", ".yaml")]
    for path in files:
        if path.name != "test_docs.py":
            assert "NOTES.md" not in path.read_text(errors="replace"), path
    for target in re.findall(r"\]\(([^)#:]+)\)", README):
        assert (REPO / target).exists(), target
    notes = (REPO / "docs" / "paper-notes.md").read_text()
    for needed in ("Ebar(q) tau", "-omega V + eps(t)", "beta6 (beta1 beta7 + beta3 beta6)",
                   "d = [0, sin t, cos t]", "without the wheels"):
        assert needed in notes, needed
