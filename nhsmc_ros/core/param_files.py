"""Parameter files: small, plain YAML read safely (no key twice, bounded size, depth and alias
expansion).

A file may hold the names flat (`controller.smc.k: [10, 10]`), nested (`controller: {smc:
{k: [10, 10]}}`), or as a ROS 2 parameter file (`/**/smc_node: {ros__parameters: ...}`, any
namespace), checked as the nodes will read it; in that form `system.*` of the plant_node
section is the true plant (`plant.system.*`), so `nhsmc simulate --params config/paper.yaml`
reads the nodes' own file. A parameter's former name (`controller.k`) is refused with its new
one.
"""

from __future__ import annotations

import re
import stat
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from .param_table import renamed_message, scenario_names
from .systems import SYSTEM_TYPE, output_param_specs
from .specs import check_value, flatten, node_of_section
from .node_params import NODE_PARAMS, declared_names, node_specs
from .qos_overrides import ENTITIES, PREFIX, check_override
from .errors import ConfigError

MAX_FILE_BYTES = 1 << 20
MAX_YAML_NODES = 100_000
MAX_YAML_DEPTH = 32
NODES = tuple(NODE_PARAMS)


_SafeLoader: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's loader where PyYAML has it."""


class _Loader(_SafeLoader):
    """Safe YAML that refuses a key given twice in one mapping."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(
                    None, None, f"unhashable key {key!r}", key_node.start_mark) from None
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} is given twice (line {key_node.start_mark.line + 1})",
                    key_node.start_mark)
        return super().construct_mapping(node, deep)


_Loader.add_constructor("tag:yaml.org,2002:map", _Loader.construct_mapping)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))
"""1e-3 and 1.0e308 are numbers, as in ROS 2's parameter files (YAML 1.1 wants 1.0e-3 and
1.0e+308): a quoted "2" stays a string."""


def _check_graph(root: yaml.Node) -> None:
    """ValueError if the document nests deeper than MAX_YAML_DEPTH, refers to itself, or
    expands (through aliases) to more than MAX_YAML_NODES values; linear in distinct nodes."""
    size: dict[int, int] = {}
    stack: list[tuple[yaml.Node, int, bool]] = [(root, 0, False)]
    active: set[int] = set()
    while stack:
        node, depth, done = stack.pop()
        key = id(node)
        children = ([c for kv in node.value for c in kv] if isinstance(node, yaml.MappingNode)
                    else list(node.value) if isinstance(node, yaml.SequenceNode) else [])
        if done:
            active.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in children)
            if size[key] > MAX_YAML_NODES:
                raise ConfigError(f"expands to more than {MAX_YAML_NODES} values (aliases?)")
            continue
        if key in size:
            continue
        if key in active:
            raise ConfigError("refers to itself (a recursive alias)")
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"nests deeper than {MAX_YAML_DEPTH} levels")
        active.add(key)
        stack.append((node, depth, True))
        stack.extend((c, depth + 1, False) for c in children if id(c) not in size)


def read_yaml(path: str | Path) -> Any:
    """A small YAML document of plain data (a parameter file), or ValueError saying why not:
    not a regular file, over MAX_FILE_BYTES, invalid, a key twice, recursive or explosive."""
    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"cannot read {path}: not a regular file")
        if st.st_size > MAX_FILE_BYTES:
            raise ConfigError(f"{path} is {st.st_size} bytes: a parameter file is at most "
                             f"{MAX_FILE_BYTES}")
        text = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        try:
            _check_graph(node)
        except ValueError as exc:
            raise ConfigError(f"{path}: the YAML {exc}") from None
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}".replace("\n", " ")) from None
    except RecursionError:
        raise ConfigError(f"{path}: the YAML nests too deeply") from None
    finally:
        loader.dispose()


def load_params_file(path: str | Path) -> dict[str, Any]:
    """Flat scenario parameters from a YAML file (flat, nested, or a ROS 2 parameter file).

    A ROS parameter file is checked as the nodes will read it: every section names a node of
    this package (or `/**`) and holds only `ros__parameters`; every parameter is one its node
    declares, with a valid value; plant_node, smc_node and reference_node agree on
    system.type, smc_node and reference_node on system.output and its look-ahead distance.
    Anything else is a ValueError."""
    path = Path(path)
    data = read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: top level must be a mapping, got {type(data).__name__}")
    if not any(isinstance(v, Mapping) and "ros__parameters" in v for v in data.values()):
        return flatten(data)
    return _ros_file_params(path, data)


def load_params_files(paths: Sequence[str | Path]) -> dict[str, Any]:
    """Several files' parameters, each over the one before (as ROS reads several
    --params-file): each checked by `load_params_file`."""
    params: dict[str, Any] = {}
    for path in paths:
        params.update(load_params_file(path))
    return params


def _ros_file_params(path: Path, data: Mapping[str, Any]) -> dict[str, Any]:
    sections: list[tuple[str, dict[str, Any]]] = []
    for key, section in data.items():
        node = node_of_section(str(key))
        if not (isinstance(section, Mapping) and list(section) == ["ros__parameters"]
                and isinstance(section["ros__parameters"], Mapping)):
            raise ConfigError(f"{path}: section {key!r} must hold one ros__parameters mapping")
        if node not in (*NODES, "**"):
            raise ConfigError(f"{path}: section {key!r} names no node of nhsmc_ros "
                             f"(one of {', '.join(NODES)}, or /**)")
        sections.append((node, flatten(section["ros__parameters"])))
    kinds = {node: str(params["system.type"]) for node, params in sections
             if "system.type" in params}
    common = kinds.get("**", SYSTEM_TYPE.default)
    for node in ("plant_node", "smc_node", "reference_node"):
        kinds.setdefault(node, common)
    plant_kind = kinds["plant_node"]
    for node in ("smc_node", "reference_node"):
        if kinds[node] != plant_kind:
            raise ConfigError(f"{path}: system.type {kinds[node]!r} of {node} contradicts "
                             f"{plant_kind!r} of plant_node")
    defaults = {s.name: s.default for s in output_param_specs(plant_kind)}
    for name, default in defaults.items():
        given = {node: params[name] for node, params in sections if name in params}
        smc, ref = (given.get(n, given.get("**", default)) for n in ("smc_node",
                                                                      "reference_node"))
        if smc != ref:
            raise ConfigError(f"{path}: {name} {ref!r} of reference_node contradicts {smc!r} "
                              "of smc_node (z_d must be of the outputs the controller tracks)")
    specs = {t: node_specs(t, kinds.get(t, common)) for t in NODES}
    names = {t: declared_names(t, kinds.get(t, common)) for t in NODES}
    merged: dict[str, Any] = {}
    scenario = scenario_names()
    for node, params in sections:
        targets = NODES if node == "**" else (node,)
        for name, value in params.items():
            if name.startswith(PREFIX):  # checked for form here, by name in the node
                for t in (t for t in targets if node != "**" or t in ENTITIES):
                    try:
                        check_override(t, name, value)
                    except ConfigError as exc:
                        raise ConfigError(f"{path}: {exc}") from None
                continue
            owners = [t for t in targets if name in names[t]]
            if not owners:
                renamed = renamed_message([name])
                if renamed:
                    raise ConfigError(f"{path}: {renamed}")
                raise ConfigError(f"{path}: {name!r} is not a parameter of "
                                 f"{node if node != '**' else 'any node'} (a typo?)")
            for t in owners:
                if name in specs[t]:
                    check_value(specs[t][name], value)
        if node == "plant_node":
            params = {("plant." + k if k.startswith("system.") and k != "system.type" else k): v
                      for k, v in params.items()}
        merged.update({k: v for k, v in params.items() if k in scenario or
                       k.startswith(("system.", "plant.system."))})
    return merged
