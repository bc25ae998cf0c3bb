"""The parameter table: every module's specs (systems.py, controller.py and core/laws/,
plant.py, disturbances.py, sensor.py, mjcf.py, references.py, navigation.py, simulation.py,
metrics.py) assembled per system, with that system's presets, and the values of a run
resolved against them (checked by specs.check_value)."""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Mapping

from . import disturbances, metrics, mjcf, navigation, plant, references, sensor, simulation
from .controller import controller_specs
from .errors import ConfigError
from .specs import ParamSpec, check_value
from .systems import SYSTEM_TYPE, SYSTEMS, output_param_specs, system_param_specs

PLANT_PARAMS = (*plant.SPECS, *disturbances.SPECS, *sensor.NOISE_SPECS, plant.ENGINE_SPEC,
                *mjcf.SPECS, sensor.DELAY_SPEC)
"""plant_node's own (beside the system's parameters)."""
REFERENCE_PARAMS = (*references.SPECS, *navigation.SPECS)
RUN_PARAMS = (*simulation.SPECS, *metrics.SPECS)
"""An offline run's length and rate, and how it is measured."""


def with_presets(specs: Iterable[ParamSpec], kind: str) -> tuple[ParamSpec, ...]:
    """`specs` with the defaults of system `kind` (its `parameter_presets`): every node, the CLI and
    `simulate` see the same defaults."""
    cls = SYSTEMS.get(kind)
    preset = cls.parameter_presets if cls is not None else {}
    return tuple(dataclasses.replace(s, default=preset[s.name]) if s.name in preset else s
                 for s in specs)


def all_specs(kind: str) -> dict[str, ParamSpec]:
    specs = [SYSTEM_TYPE, *system_param_specs(kind), *output_param_specs(kind),
             *system_param_specs(kind, "plant.system."),
             *controller_specs(), *PLANT_PARAMS, *REFERENCE_PARAMS, *RUN_PARAMS]
    return {s.name: s for s in with_presets(specs, kind)}


def former_names() -> dict[str, str]:
    """Each renamed parameter's former name -> its name (`ParamSpec.formerly`)."""
    return {s.formerly: s.name for kind in SYSTEMS for s in all_specs(kind).values()
            if s.formerly}


def renamed_message(names: Iterable[str]) -> str | None:
    """What to say of former names among `names` (None: there are none)."""
    former = former_names()
    found = sorted(n for n in names if n in former)
    if not found:
        return None
    return "renamed parameter(s): " + ", ".join(f"{n} is now {former[n]}" for n in found)


def current_names(params: Mapping[str, Any]) -> dict[str, Any]:
    """`params` (an older recording's configuration) by today's names."""
    former = former_names()
    return {former.get(k, k): v for k, v in params.items()}


def resolve(params: Mapping[str, Any], kind: str | None = None) -> dict[str, Any]:
    """Defaults merged with `params`, every value checked against its spec."""
    kind = kind or str(params.get("system.type", SYSTEM_TYPE.default))
    specs = all_specs(kind)
    unknown = sorted(set(params) - set(specs))
    if unknown:
        renamed = renamed_message(unknown)
        if renamed:
            raise ConfigError(renamed)
        raise ConfigError(f"unknown parameter(s) {unknown} for system {kind!r}")
    if kind not in SYSTEMS:
        raise ConfigError(f"system.type must be one of {tuple(SYSTEMS)}, got {kind!r}")
    values = {name: spec.default for name, spec in specs.items()}
    values["system.type"] = kind
    for name, value in params.items():
        if name != "system.type":
            values[name] = check_value(specs[name], value)
    return values


def scenario_names() -> set[str]:
    """Every scenario parameter name, of any built-in system (and any registered law)."""
    return set().union(*(all_specs(kind) for kind in SYSTEMS))
