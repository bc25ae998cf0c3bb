"""What `ros2 launch nhsmc_ros nhsmc.launch.py` starts, decided without the launch package:
the launch file, `nhsmc demo` and the tests share it.

The plant owns time: with `use_sim_time:=true` it publishes `/clock` (publish_clock) and the
other nodes run on it; the plant itself never waits for a `/clock`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .core.param_files import load_params_files
from .core.errors import ConfigError


def parse_bool(name: str, text: str | bool) -> bool:
    """A launch argument's boolean ('true'/'false', as launch's conditions read them)."""
    if isinstance(text, bool):
        return text
    value = str(text).strip().lower()
    if value in ("true", "1", "yes", "on"):
        return True
    if value in ("false", "0", "no", "off"):
        return False
    raise ConfigError(f"{name}:={text!r} is not true or false")


@dataclass(frozen=True)
class NodePlan:
    """One node: executable (= node name), namespace, parameter files (each over the one
    before, as several --params-file) and overrides."""

    executable: str
    namespace: str
    params_files: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def parameters(self) -> list[Any]:
        """launch_ros.actions.Node's `parameters`: the files, then the overrides."""
        return [*self.params_files, *([self.overrides] if self.overrides else [])]

    def ros_args(self, extra: dict[str, Any] | None = None) -> list[str]:
        """The same as command-line arguments of the executable."""
        args = ["--ros-args"]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        for path in self.params_files:
            args += ["--params-file", path]
        for name, value in {**self.overrides, **(extra or {})}.items():
            args += ["-p", f"{name}:={_ros_value(value)}"]
        return args


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_ros_value(v) if not isinstance(v, str) else repr(v)
                              for v in value) + "]"
    return str(value)


def normalize_namespace(namespace: str) -> str:
    ns = namespace.strip().strip("/")
    if not ns:
        return ""
    parts = ns.split("/")
    if not all(p and (p[0].isalpha() or p[0] == "_") and p.replace("_", "").isalnum()
               for p in parts):
        raise ConfigError(f"namespace:={namespace!r} is not a valid ROS namespace")
    return "/" + ns


def exit_reason(name: str, returncode: int | None) -> str:
    """Why a launch ends when one of its nodes exits: the loop needs every one of them (as
    ros2_control's spawners end theirs), so the others are stopped rather than left waiting."""
    from .exit_codes import FAILURE, OK, USAGE

    how = {OK: "stopped", USAGE: "refused its configuration", FAILURE: "failed"}.get(
        returncode if returncode is not None else FAILURE,
        f"was killed by signal {-returncode}" if returncode is not None and returncode < 0
        else "failed")
    return (f"{name} {how} (exit code {returncode}): the loop cannot run without it, so the "
            "launch ends (its log above says why)")


def launch_plan(params: str, use_sim_time: str | bool = False, record: str | bool = True,
                output: str = "", namespace: str = "", realtime: str | bool = True,
                overwrite: str | bool = False, plant: str | bool = True,
                more_params: str = "") -> list[NodePlan]:
    """The nodes of the launch file; ValueError (which launch reports) for a parameter file
    that is missing or unusable, or a bad argument. `more_params`: a second file over
    `params` for every node (the recommended law's config/super_twisting.yaml). `realtime`
    false: the plant and the SMC at normal priority (thread_priority 0) whatever the file
    says; true: as the file says (the parameter's default is SCHED_FIFO 50, applied when
    permitted). `plant` false: no plant_node, the controller drives a robot of its own (its
    ros2_control, or its simulator, which then publishes /clock with use_sim_time)."""
    files = []
    for name, given in [("params", params), *([("more_params", more_params)]
                                              if more_params else [])]:
        path = Path(given).expanduser()
        if not path.is_file():
            raise ConfigError(f"{name}:={given}: no such file")
        files.append(str(path))
    load_params_files(files)
    sim = parse_bool("use_sim_time", use_sim_time)
    ns = normalize_namespace(namespace)
    recording = parse_bool("record", record)
    follow = {"use_sim_time": True} if sim else {}
    normal = {} if parse_bool("realtime", realtime) else {"thread_priority": 0}
    # z_d starts once the SMC (and the recorder) listen to it
    plans = [NodePlan("plant_node", ns, tuple(files),
                      {**({"publish_clock": True} if sim else {}), **normal}),
             NodePlan("smc_node", ns, tuple(files), {**follow, **normal}),
             NodePlan("reference_node", ns, tuple(files),
                      {**follow, "wait_for_subscribers": 2 if recording else 1})]
    if not parse_bool("plant", plant):
        plans = plans[1:]
    if recording:
        plans.insert(0, NodePlan("recorder", ns, tuple(files),
                                 {**follow, **({"output": output} if output else {}),
                                  **({"overwrite": True} if parse_bool("overwrite", overwrite)
                                     else {})}))
    return plans
