"""Managed (lifecycle) nodes, as ros2_control controllers and Nav2 servers are: parameters are
declared at construction, `configure` reads and validates them and creates the entities,
`activate` starts the work, `deactivate` stops it, `cleanup` and `shutdown` release everything.
The standard lifecycle_msgs services and `~/transition_event` come from rclpy.

With `autostart` (the default) run_node configures and activates the node at start-up, so
`ros2 run nhsmc_ros smc_node` works as an unmanaged node does.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, TypeVar

from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import (LifecycleNode, LifecyclePublisher, LifecycleState,
                             TransitionCallbackReturn)
from rclpy.parameter import Parameter
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from std_msgs.msg import String

from ..core.systems import SYSTEM_TYPE
from ..core.specs import ParamSpec, check_value
from ..core.node_params import REALTIME_PARAMS, node_specs
from ..realtime import RealtimeReport, RealtimeSettings, apply
from ..wire.configuration import CONFIGURATION_TOPIC, configuration_text
from ..core.errors import ConfigError
from .clocks import steady_clock
from .guard import CallbackGuard
from .parameters import (accept, declare_spec, descriptor, parameter_updates, read_value, reject,
                         warn_undeclared)
from .qos import reliable_qos

TYPE_CHECK_PERIOD_S = 1.0
"""Wall s between looks at the types offered on the input topics."""


def type_name(msg_type: Any) -> str:
    """'pkg/msg/Name' of a message class, as the graph names types."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


CONFIGURATION_QOS = reliable_qos(1, latched=True)
"""The `configuration` publisher: each node's last configuration, for late subscribers."""
CONFIGURATION_READER_QOS = reliable_qos(100, latched=True)
"""Its subscribers: the topic has one writer per node, and their samples (one instance of an
unkeyed type) arrive together; a reader keeping the last one only would lose all but one."""

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
E = TypeVar("E")


class ManagedNode(LifecycleNode):
    """A lifecycle node whose subclass gives `configure()`, `activate()`, `deactivate()` and
    `release()`; a ConfigError in configure fails the transition (the node stays
    unconfigured and says why), any other exception is logged and fails it too. What a
    transition creates it `keep`s: the node destroys it when it leaves that state."""

    autostart = True
    """Configure and activate at start-up (the `autostart` parameter)."""
    role = ""
    """The node's role in the loop (core.diagnostic_keys): in its status and configuration."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.guard = CallbackGuard(self)
        self._kept: dict[str, list[Any]] = {"deactivate": [], "cleanup": []}
        self.configure_error: str | None = None
        self.realtime: RealtimeReport | None = None
        """What `apply_realtime` applied (None: the node has no real-time parameters)."""
        self._pub_configuration = self.create_publisher(String, CONFIGURATION_TOPIC,
                                                        CONFIGURATION_QOS)
        self.type_mismatches: dict[str, str] = {}
        """Input topic -> the other type a publisher on it offers (said once, and on
        /diagnostics through `health_values`)."""
        self.guard.timer(TYPE_CHECK_PERIOD_S, self._check_input_types, steady_clock())

    starting = False
    """In start_managed's configure (autostart): a configuration error is the FATAL line."""
    type_hints: Mapping[str, str] = {}
    """Input topic (before namespace) -> the parameter that chooses its type."""

    def _check_input_types(self) -> None:
        """A publisher of another type on a subscribed topic delivers nothing to this node,
        and DDS says nothing: say it once per topic and type, naming what to change."""
        for sub in list(self.subscriptions):
            topic, wanted = sub.topic_name, type_name(sub.msg_type)
            others = sorted({i.topic_type for i in self.get_publishers_info_by_topic(topic)
                             if i.topic_type != wanted})
            if not others:
                self.type_mismatches.pop(topic, None)
                continue
            said = ", ".join(others)
            if self.type_mismatches.get(topic) != said:
                base = topic.rsplit("/", 1)[-1]
                hint = self.type_hints.get(base)
                fix = (f"set {hint} to match, or publish {wanted}" if hint else
                       f"publish {wanted}, or remap {base} to a topic of that type")
                self.get_logger().warning(
                    f"{topic} has a publisher of {said}, but this node subscribes {wanted}: "
                    f"it receives nothing from it ({fix})")
            self.type_mismatches[topic] = said

    def health_values(self) -> dict[str, Any]:
        """The diagnostics every managed node adds: callback errors, input type mismatches."""
        values: dict[str, Any] = {f"type_mismatch.{t}": v
                                  for t, v in sorted(self.type_mismatches.items())}
        if self.guard.total:
            values["callback_errors"] = self.guard.total
        return values

    def publish_configuration(self, values: Mapping[str, Any]) -> None:
        """Say the resolved configuration (every parameter as the node applies it) on the
        latched `configuration` topic: the recorder writes it into the recording."""
        self._pub_configuration.publish(String(data=configuration_text(
            self.get_fully_qualified_name(), self.role, values)))

    # -- parameters -------------------------------------------------------------------------
    def declare_parameters_of(self, node: str) -> None:
        """`system.type` first (it chooses the system's parameters and their defaults), then
        every other parameter of `node` (core.node_params.node_specs) into `self.specs`;
        `autostart` is read at once."""
        kind = self.declare_parameter(SYSTEM_TYPE.name, SYSTEM_TYPE.default,
                                      descriptor(SYSTEM_TYPE)).value
        self.kind = check_value(SYSTEM_TYPE, kind)
        self.specs = node_specs(node, self.kind)
        self.declare(s for s in self.specs.values() if s.name != SYSTEM_TYPE.name)
        self.autostart = bool(self.get_parameter("autostart").value)
        self.add_on_set_parameters_callback(self.guard(
            self._on_set_parameters, lambda _params: reject("internal error: see the log")))

    def apply_parameters(self, changes: dict[str, Any]) -> None:
        """Apply an update of the node's parameters while it is configured (`changes`, checked
        against their specs), or raise ConfigError saying why not. By default the node reads
        its parameters at configure only."""
        raise ConfigError(f"{self.get_name()}'s parameters are read at configure: cleanup, set "
                          "them, then configure again (or restart the node)")

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """ros2 param set / load: every value checked against its spec; unconfigured, kept for
        configure; configured, applied by `apply_parameters` or refused with its reason."""
        try:
            changes = parameter_updates(params, self.specs)
            if changes and self.state_label in ("inactive", "active"):
                self.apply_parameters(changes)
                self.get_logger().info(f"parameters updated: {sorted(changes)}")
        except ConfigError as exc:
            self.get_logger().warning(f"rejected parameter update: {exc}")
            return reject(str(exc))
        return accept()

    def declare(self, specs: Iterable[ParamSpec]) -> None:
        """Declare every spec (values are read and checked by `read`, at configure)."""
        for spec in specs:
            declare_spec(self, spec)

    def read(self, specs: Mapping[str, ParamSpec]) -> dict[str, Any]:
        """The checked values of the declared `specs` (ConfigError naming a bad one; an empty
        string list, declared typed without a value, is its default)."""
        def value(name: str) -> Any:
            try:
                return self.get_parameter(name).value
            except ParameterUninitializedException:
                return None
        return {name: read_value(spec, value(name)) for name, spec in specs.items()}

    def apply_realtime(self) -> None:
        """The process's real-time settings (nhsmc_ros.realtime), for a node that declares
        them, before configure creates its publishers and subscriptions; one warning per
        setting that may not be applied. A bad value is left to configure, which refuses it."""
        names = {s.name for s in REALTIME_PARAMS}
        if not names <= set(getattr(self, "specs", {})):
            return
        try:
            values = self.read({n: self.specs[n] for n in names})
        except (ConfigError, ParameterException):
            return
        self.realtime = report = apply(self.realtime_settings(values))
        log = self.get_logger()
        for warning in report.warnings:
            log.warning(warning)
        log.info(f"real-time: {report.said} ({report.threads} threads)")

    def realtime_settings(self, values: Mapping[str, Any]) -> RealtimeSettings:
        """The settings to apply (a node may decide it needs none)."""
        return RealtimeSettings.from_values(values)

    @property
    def state_label(self) -> str:
        """unconfigured, inactive, active or finalized (or a transition's name)."""
        return str(self._state_machine.current_state[1])

    # -- entities of a state ----------------------------------------------------------------
    def keep(self, entity: E, until: str = "cleanup") -> E:
        """`entity` (a subscription, a publisher, a lifecycle publisher or a `guard.timer`),
        destroyed by the node at `until`: "deactivate" (what activate made) or "cleanup"
        (what configure made; also after a failed configure, an error and at shutdown)."""
        self._kept[until].append(entity)
        return entity

    def discard(self, entity: Any) -> None:
        """Destroy a kept entity now (it is no longer needed in this state)."""
        for kept in self._kept.values():
            if entity in kept:
                kept.remove(entity)
        self._destroy(entity)

    def _destroy_kept(self, until: str) -> None:
        kept, self._kept[until] = self._kept[until], []
        for entity in reversed(kept):
            self._destroy(entity)

    def _destroy(self, entity: Any) -> None:
        if isinstance(entity, Timer):
            self.guard.destroy(entity)
        elif isinstance(entity, Subscription):
            self.destroy_subscription(entity)
        elif isinstance(entity, LifecyclePublisher):
            self.destroy_lifecycle_publisher(entity)
        else:
            self.destroy_publisher(entity)

    def _leave(self, what: str, action: Any, *kept: str) -> None:
        """The subclass's `action`, then the entities kept until `kept`."""
        self._run(what, action)
        for until in kept:
            self._run(f"destroying what {until} ends", lambda u=until: self._destroy_kept(u))

    # -- to implement -----------------------------------------------------------------------
    def configure(self) -> None:
        raise NotImplementedError

    def activate(self) -> None:
        pass

    def deactivate(self) -> None:
        pass

    def release(self) -> None:
        pass

    def say_configure_error(self) -> None:
        """After a failed configure: say `configure_error` in the node's status (if it has
        one)."""

    # -- transitions ------------------------------------------------------------------------
    def _run(self, what: str, action: Any) -> bool:
        try:
            action()
            return True
        except (ConfigError, ParameterException) as exc:
            self.configure_error = str(exc)
            if not self.starting:  # at autostart the process's one FATAL line says it
                self.get_logger().error(f"{what} failed: {exc}")
        except Exception as exc:  # noqa: BLE001 - a failed transition, never a dead node
            self.configure_error = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"{what} failed with an internal error: "
                                    f"{type(exc).__name__}: {exc}")
        return False

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.configure_error = None
        if not self._run("configure", self.configure):
            self._leave("cleanup after a failed configure", self.release, "cleanup")
            self._run("saying why on /diagnostics", self.say_configure_error)
            return FAILURE
        warn_undeclared(self, qos=True)  # its entities, and their QoS overrides, exist now
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_activate(state)  # enables the lifecycle publishers
        if result != SUCCESS or not self._run("activate", self.activate):
            return FAILURE
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._leave("deactivate", self.deactivate, "deactivate")  # its last messages go out
        return super().on_deactivate(state)  # before the lifecycle publishers are disabled

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._leave("cleanup", self.release, "cleanup")
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if state.label == "active":
            self._leave("deactivate", self.deactivate, "deactivate")
        self._leave("shutdown", self.release, "cleanup")
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._leave("cleanup after an error", self.release, "deactivate", "cleanup")
        return SUCCESS  # back to unconfigured


def start_managed(node: ManagedNode) -> str | None:
    """Configure and activate (autostart); the reason if the node could not be configured."""
    node.starting = True
    try:
        node.trigger_configure()
    finally:
        node.starting = False
    if node.state_label != "inactive":
        return node.configure_error or f"configure left the node {node.state_label}"
    node.trigger_activate()
    if node.state_label != "active":
        return node.configure_error or f"activate left the node {node.state_label}"
    return None
