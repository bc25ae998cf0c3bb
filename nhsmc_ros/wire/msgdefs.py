"""Message definitions and type hashes as rosbag2 stores them in MCAP (QoS: qos.py).

Definitions come from the installed `.msg` files (`share/<pkg>/msg/<Type>.msg`), found through
AMENT_PREFIX_PATH, or through `sys.prefix` in a virtual environment with the PyPI wheels.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80


class DefinitionNotFound(LookupError):
    pass


def _prefixes() -> list[Path]:
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    out.append(Path(sys.prefix))
    return out


@functools.lru_cache(maxsize=None)
def share_dir(package: str) -> Path:
    """`share/<package>` of an installed package."""
    for prefix in _prefixes():
        candidate = prefix / "share" / package
        if candidate.is_dir():
            return candidate
    raise DefinitionNotFound(f"package {package!r} not found in AMENT_PREFIX_PATH or "
                             f"{sys.prefix}/share")


def split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> (pkg, Type)."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a message type name: {type_name!r}")


@functools.lru_cache(maxsize=None)
def msg_text(package: str, name: str) -> str:
    path = share_dir(package) / "msg" / f"{name}.msg"
    try:
        return path.read_text()
    except OSError:
        raise DefinitionNotFound(f"no definition {path}") from None


_FIELD = re.compile(r"^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s+[A-Za-z0-9_]+")


def dependencies(package: str, text: str) -> list[tuple[str, str]]:
    """The message types a .msg text uses directly, in order of first use."""
    out: list[tuple[str, str]] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        m = _FIELD.match(line)
        if not m or m.group(1) in PRIMITIVES:
            continue  # constants are always of primitive types
        base = m.group(1)
        dep = split_type(base) if "/" in base else (
            ("std_msgs", "Header") if base == "Header" else (package, base))
        if dep not in out:
            out.append(dep)
    return out


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """The complete `ros2msg` definition: the type's text, then each dependency after a line of
    80 '=' and `MSG: pkg/Type`, as rosbag2 writes it."""
    package, name = split_type(type_name)
    root = msg_text(package, name)
    seen: list[tuple[str, str]] = []
    stack = list(reversed(dependencies(package, root)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.append(dep)
        stack.extend(reversed([d for d in dependencies(dep[0], msg_text(*dep)) if d not in seen]))
    parts = [root.rstrip("\n")]
    for pkg, dep_name in seen:
        text = msg_text(pkg, dep_name).rstrip("\n")
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{dep_name}\n{text}")
    return "\n".join(parts) + "\n"


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash from the installed type description (empty when unknown)."""
    try:
        package, name = split_type(type_name)
        data = json.loads((share_dir(package) / "msg" / f"{name}.json").read_text())
    except (OSError, ValueError, DefinitionNotFound):
        return ""
    full = f"{package}/msg/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


def type_of_hash(rihs: str) -> str | None:
    """The installed message type whose RIHS01 hash is `rihs` (None if none is)."""
    if not rihs.startswith("RIHS01_"):
        return None
    for prefix in _prefixes():
        for path in sorted((prefix / "share").glob("*/msg/*.json")):
            if rihs in path.read_text(errors="replace"):
                name = f"{path.parent.parent.name}/msg/{path.stem}"
                if type_hash(name) == rihs:
                    return name
    return None
