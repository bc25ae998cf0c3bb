"""Parameter specs (`ParamSpec`: name, type by its default, range, description) and the one
check of a value against its spec, shared by the modules that own the specs (each of what
it configures), the parameter table (param_table.py), the nodes and the CLI."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    choices: tuple[str, ...] = ()
    min_value: float | None = None
    max_value: float | None = None
    allow_inf: bool = False
    """A list entry may be inf (a limit that is off)."""
    max_len: int = 10_000
    """Most entries of a list parameter."""
    read_only: bool = False
    """Fixed once the node has started (ROS refuses a change)."""
    item: type = float
    """Type of a list parameter's entries: float, int (CPU numbers) or str (topic names)."""
    formerly: str = ""
    """Its name before it was renamed: translated in an older recording's configuration,
    refused with the new name in a file, on the command line and in a node."""


SEED_MAX = 2 ** 62
"""Largest seed: the upper end of a node's integer range (nodes/parameters.py)."""


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def node_of_section(key: str) -> str:
    """The node name of a ROS parameter-file section: `/**/smc_node`, `/robot1/smc_node` and
    `smc_node` all name smc_node (`/**` alone: every node)."""
    return key.rstrip("/").rsplit("/", 1)[-1]


def check_value(spec: ParamSpec, value: Any) -> Any:
    """value converted to the type of spec.default, or ValueError naming the parameter."""
    default = spec.default
    name = spec.name
    if isinstance(default, list):
        if not isinstance(value, (list, tuple, np.ndarray)):
            value = [value]
        if len(value) > spec.max_len:
            raise ConfigError(f"{name} has {len(value)} entries, at most {spec.max_len}")
        if spec.item is str:
            if not all(isinstance(v, str) for v in value):
                raise ConfigError(f"{name} must be a list of strings, got {_short(value)}")
            return list(value)
        if spec.item is int:
            if not all(_is_number(v) and float(v).is_integer() for v in value):
                raise ConfigError(f"{name} must be a list of integers, got {_short(value)}")
            ints = [int(v) for v in value]
            if spec.min_value is not None and any(v < spec.min_value for v in ints):
                raise ConfigError(f"{name} entries must be >= {spec.min_value:g}, got {ints}")
            return ints
        if not all(_is_number(v) for v in value):
            raise ConfigError(f"{name} must be a list of numbers, got {_short(value)}")
        out = [float(v) for v in value]
        if any(math.isnan(v) for v in out):
            raise ConfigError(f"{name} must not contain NaN, got {_short(out)}")
        if not spec.allow_inf and not all(math.isfinite(v) for v in out):
            raise ConfigError(f"{name} must be finite, got {_short(out)}")
        return out
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {_short(value)}")
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"{name} must be one of {spec.choices}, got {value!r}")
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if not _is_number(value):
        raise ConfigError(f"{name} must be a number, got {_short(value)}")
    if isinstance(default, int):
        if not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name} must be finite, got {value!r}")
    if spec.min_value is not None and value < spec.min_value:
        raise ConfigError(f"{name} must be >= {spec.min_value}, got {value!r}")
    if spec.max_value is not None and value > spec.max_value:
        raise ConfigError(f"{name} must be <= {spec.max_value}, got {value!r}")
    return value


def _is_number(value: Any) -> bool:
    """An int or a float (numpy's too), never a bool, a string or bytes: YAML's `true`, "2"
    and !!binary are not numbers."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 5] + " ...]"
