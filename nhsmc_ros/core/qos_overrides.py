"""ROS's standard QoS override parameters, `qos_overrides.<topic>.<publisher|subscription>.
<policy>` (rclpy's QoSOverridingOptions.with_default_policies: history, depth, reliability):
which entities of each node take them, how one is checked before a node runs, and the
overrides that make a lockstep loop's streams lossless.

rclpy declares these parameters when the entity is created (at configure, for a managed
node), under the entity's resolved topic name, which a namespace or a remap changes: a file
is checked here for form and value, a node checks the names once its entities exist."""

from __future__ import annotations

from typing import Any

from .errors import ConfigError

PREFIX = "qos_overrides."
POLICIES: dict[str, tuple[str, ...] | None] = {
    "history": ("keep_last", "keep_all", "system_default"),
    "reliability": ("reliable", "best_effort", "best_available", "system_default"),
    "depth": None,
}
"""The overridable policies and their values (depth: an integer >= 0)."""

ENTITIES: dict[str, dict[str, tuple[str, ...]]] = {
    "plant_node": {"publisher": ("state", "odom", "slip", "joint_states", "ground_truth"),
                   "subscription": ("wheel_torques", "effort_controller/commands")},
    "smc_node": {"publisher": ("wheel_torques", "smc_state"),
                 "subscription": ("state", "joint_states", "odom", "imu", "reference")},
    "reference_node": {"publisher": ("reference",),
                       "subscription": ("state", "joint_states", "odom", "plan", "cmd_vel")},
}
"""Per node, the topics (before namespace and remapping) each kind of entity is created on
with QoS overrides; slip (MuJoCo plant), plan and cmd_vel (navigation references),
joint_states, odom and imu (smc_node's state_source robot), and the plant's joint_states,
ground_truth and command_topic (its interface robot; the default name here) exist only in
those configurations."""

LOCKSTEP_STREAMS: dict[str, tuple[str, ...]] = {
    "plant_node": ("state", "odom"), "smc_node": ("wheel_torques", "smc_state"),
    "reference_node": ("reference",)}
"""The publishers whose every sample is part of a lockstep run's result."""

LOCKSTEP_DRAIN_S = 30.0
"""The recorder's stop_drain in a lockstep run: time to record its backlog."""

LOCKSTEP_DEPTH = 10000
"""Samples a lockstep stream's writer keeps for a reader that is held up (10 s of simulated
time; a recorder stopped for 1.5 s lost 32 % of a best-effort /state, none of a reliable one
with this history)."""


def split_name(name: str) -> tuple[str, str, str] | None:
    """(topic, kind, policy) of a QoS override parameter name; None if it is not one."""
    if not name.startswith(PREFIX):
        return None
    topic, _, rest = name[len(PREFIX):].rpartition(".")
    topic, _, kind = topic.rpartition(".")
    if not topic or kind not in ("publisher", "subscription") or rest not in POLICIES:
        return None
    return topic, kind, rest


def check_override(node: str, name: str, value: Any) -> None:
    """ConfigError unless `name` is a QoS override `node` can take, with a valid value."""
    parts = split_name(name)
    kinds = ENTITIES.get(node, {})
    if parts is None:
        raise ConfigError(f"{name!r} is not a QoS override: qos_overrides.<topic>."
                          f"<publisher|subscription>.<{'|'.join(POLICIES)}>")
    topic, kind, policy = parts
    if kind not in kinds:
        raise ConfigError(f"{name!r}: {node} has no {kind} whose QoS can be overridden")
    choices = POLICIES[policy]
    if choices is None:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigError(f"{name!r}: depth must be an integer >= 0, got {value!r}")
    elif not isinstance(value, str) or value.lower() not in choices:
        raise ConfigError(f"{name!r}: {policy} must be one of {', '.join(choices)}, "
                          f"got {value!r}")


def lockstep_overrides(node: str, namespace: str = "",
                       depth: int = LOCKSTEP_DEPTH) -> dict[str, Any]:
    """The parameters that make `node`'s lockstep streams reliable with `depth` samples of
    history: a recorder held up by a loaded machine then loses none of them (a best-effort
    stream drops what a reader's transport cannot take, and the run's result with it)."""
    prefix = namespace.rstrip("/")
    out: dict[str, Any] = {}
    for topic in LOCKSTEP_STREAMS.get(node, ()):
        base = f"{PREFIX}{prefix}/{topic}.publisher."
        out[base + "reliability"] = "reliable"
        out[base + "depth"] = depth
    return out
