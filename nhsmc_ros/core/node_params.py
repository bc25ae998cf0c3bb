"""Parameters of each node beyond the scenario's (config.py): declared here once, so the
command line checks a ROS parameter file exactly as the nodes will read it."""

from __future__ import annotations

from .robot_state import SOURCES
from .param_table import PLANT_PARAMS, REFERENCE_PARAMS, with_presets
from .systems import SYSTEM_TYPE, output_param_specs, system_param_specs
from .controller import controller_specs
from .specs import ParamSpec

AUTOSTART = ParamSpec("autostart", True, "configure and activate at start-up (false: stay "
                      "unconfigured until a lifecycle manager drives the node)", read_only=True)

THREAD_PRIORITY = ParamSpec(
    "thread_priority", 50, "SCHED_FIFO priority of the process's threads (1-99, as "
    "controller_manager's; 0 = normal scheduling), applied at start-up when permitted, else "
    "one warning naming the fix", min_value=0, max_value=99, read_only=True)
REALTIME_PARAMS = (
    THREAD_PRIORITY,
    ParamSpec("lock_memory", False, "lock the process's pages in RAM (mlockall) at start-up, "
              "as controller_manager's lock_memory", read_only=True),
    ParamSpec("cpu_affinity", [], "CPUs the process's threads may run on (empty = all)",
              item=int, min_value=0, read_only=True),
    ParamSpec("cpu_dma_latency", -1, "us within which idle CPUs must wake while the process "
              "runs (PM QoS, /dev/cpu_dma_latency, as cyclictest; 0 = they poll, never halt; "
              "-1 = the system's own)", min_value=-1, max_value=2_000_000_000, read_only=True),
)
"""The loop's processes only (plant_node, smc_node): see nhsmc_ros.realtime."""

WHEEL_JOINTS = ParamSpec(
    "wheel_joints", [], "the robot's joint of each actuator, in the system's actuator order "
    "(diffdrive: right, left): the entries of wheel_torques, and the joints smc_node reads "
    "from joint_states (empty = the actuator names)", item=str, read_only=True)

COMMAND_JOINTS = ParamSpec(
    "command_joints", [], "the order of the effort commands' values (Float64MultiArray): the "
    "effort controller's `joints` parameter, each wheel joint once (empty = wheel_joints)",
    item=str, read_only=True)

STATE_SOURCE = ParamSpec(
    "state_source", "state", "where the robot's state comes from (smc_node: every state; "
    "reference_node: navigation's start pose). state: q and q' on `state` "
    "(sensor_msgs/JointState, every coordinate, as plant_node publishes); robot: from the "
    "robot's own `joint_states` (wheel_joints) and `odom` (nav_msgs/Odometry), and `imu` with "
    "use_imu, as ros2_control's joint_state_broadcaster and diff_drive_controller publish "
    "them", SOURCES, read_only=True)
ODOM_PARAMS = (
    ParamSpec("odom_frame", "odom", "state_source robot: odom's frame_id (REP-105; '' is "
              "taken as this)", read_only=True),
    ParamSpec("base_frame", "base_link", "state_source robot: odom's child_frame_id "
              "(REP-105; '' is taken as this)", read_only=True),
    ParamSpec("odom_max_lag", 0.1, "state_source robot: most s between a joint_states stamp "
              "and the odom (and IMU) whose pose is carried to it with its twist; a state "
              "further apart is dropped (odom_stale)", min_value=1e-4, max_value=10.0),
)
ROBOT_INTERFACE_PARAMS = (
    STATE_SOURCE,
    WHEEL_JOINTS,
    COMMAND_JOINTS,
    *ODOM_PARAMS,
    ParamSpec("use_imu", False, "state_source robot: the yaw rate from `imu` "
              "(sensor_msgs/Imu angular_velocity.z, its z axis the body's) instead of odom's",
              read_only=True),
)
"""How smc_node meets a robot it did not simulate (core/robot_state.py)."""

ROBOT_SHAPED_PARAMS = (
    ParamSpec("interface", "state", "state: publish `state` (q, q' of every coordinate) and "
              "`odom` (the truth), take `wheel_torques`; robot: only what a ros2_control "
              "diffdrive offers: `joint_states` (wheel_joints: encoder angles, drive "
              "velocities, applied efforts), `odom` dead-reckoned from the encoders as "
              "diff_drive_controller does, the truth on `ground_truth` (for analysis), and "
              "effort commands (std_msgs/Float64MultiArray, command_joints order) on "
              "command_topic", ("state", "robot"), read_only=True),
    COMMAND_JOINTS,
    ParamSpec("command_topic", "effort_controller/commands", "interface robot: the effort "
              "commands' topic, as a JointGroupEffortController named effort_controller",
              read_only=True),
    ParamSpec("encoder_ticks", 4096, "interface robot: encoder counts per wheel revolution "
              "(0 = exact angles)", min_value=0, max_value=2 ** 31 - 1, read_only=True),
    ParamSpec("velocity_window", 0.01, "interface robot: a drive's velocity is its encoder "
              "angle's change over this many s (0 = the exact rate)", min_value=0.0,
              max_value=1.0, read_only=True),
    ParamSpec("velocity_rolling_window_size", 10, "interface robot: odometry updates its "
              "twist is averaged over (diff_drive_controller's parameter)", min_value=1,
              max_value=10000, read_only=True),
    *(ParamSpec(f"{name}_multiplier", 1.0, f"interface robot: the odometry's {what} is the "
                "system's times this (diff_drive_controller's parameter: the calibration of "
                "a real robot's odometry; `nhsmc analyze` of a recording with its ground truth "
                "says what it should be)", min_value=0.5, max_value=2.0, read_only=True)
      for name, what in (("wheel_separation", "wheel separation"),
                         ("right_wheel_radius", "right wheel radius"),
                         ("left_wheel_radius", "left wheel radius"))),
)
"""plant_node as a robot it did not write itself (core/robot_sensors.py)."""

PLANT_NODE_PARAMS = (
    AUTOSTART,
    *REALTIME_PARAMS,
    WHEEL_JOINTS,
    *ROBOT_SHAPED_PARAMS,
    ParamSpec("rate", 1000.0, "integration and publishing rate in Hz", min_value=1.0,
              max_value=100000.0),
    ParamSpec("publish_clock", False, "publish /clock; stamps become simulation time"),
    ParamSpec("lockstep", False, "own time: publish /clock and the state, wait for the torque "
              "answering it (matched by stamp), then step"),
    ParamSpec("clock_period", 0.001, "s of simulated time between /clock messages",
              min_value=0.0),
    ParamSpec("stop_after", 0.0, "lockstep: exit once the state at this simulated time "
              "is answered (0 = run until stopped)", min_value=0.0),
    ParamSpec("lockstep_timeout", 10.0, "wall s without the torque answering a state "
              "after which the controller is taken as gone and the lockstep run ends with an "
              "error (a late answer is waited for: it never changes the result)",
              min_value=0.001),
    ParamSpec("lockstep_retry", 0.02, "wall s after which an unanswered state is sent again "
              "(best-effort streams may lose a sample; the controller re-sends its answer)",
              min_value=0.0005),
    ParamSpec("wait_for_command", True, "hold the initial state until the first torque"),
    ParamSpec("command_timeout", 0.0, "s without a torque before zero torque (0 = hold)",
              min_value=0.0),
    ParamSpec("max_catch_up", 50, "most integration periods made up in one tick", min_value=1),
    ParamSpec("max_torque", 1e6, "torques above this (N m) are refused as implausible",
              min_value=0.0),
    ParamSpec("odom_rate", 50.0, "odom messages per second (<= rate)", min_value=0.1),
    ParamSpec("frame_id", "odom", "odometry frame (REP-105)"),
    ParamSpec("child_frame_id", "base_link", "body frame (REP-105)"),
    ParamSpec("diagnostics_period", 1.0, "s between /diagnostics messages", min_value=0.01),
    ParamSpec("on_time_warn", 0.95, "warn (log and diagnostics) when fewer periods of a "
              "diagnostics period are answered before the next tick (0 = off)", min_value=0.0,
              max_value=1.0),
    ParamSpec("latency_warn", 0.0, "warn when the p99 stamp-to-torque latency of a diagnostics "
              "period exceeds this many s (0 = one integration period)", min_value=0.0),
)

SMC_NODE_PARAMS = (
    AUTOSTART,
    *REALTIME_PARAMS,
    ParamSpec("state_timeout", 0.05, "s without a state before zero torque (0 = off)",
              min_value=0.0),
    ParamSpec("reference_timeout", 1.5, "s past the last point of a multi-point reference "
              "(a streamed trajectory that ran out) before zero torque; a one-point setpoint "
              "is held until replaced (0 = hold every reference's last point)", min_value=0.0),
    ParamSpec("max_state_age", 0.02, "drop states whose stamp is older than this on "
              "arrival, s (20 periods of a 1 kHz loop: a torque computed on an older state "
              "answers a robot that is no longer there; 0 = off)", min_value=0.0),
    ParamSpec("reference_wait", False, "lockstep: answer a state past the end of the current "
              "trajectory only once a reference covering it arrives (else hold its last point), "
              "and take reference stamps as they are (else stamp 0 means: from receipt)"),
    ParamSpec("max_future_stamp", 0.5, "drop states stamped this far ahead of the clock "
              "(0 = off)", min_value=0.0),
    ParamSpec("effort_topic", "", "also publish tau as Float64MultiArray here, in "
              "command_joints order, e.g. a JointGroupEffortController's `<name>/commands` "
              "('' = off)"),
    *ROBOT_INTERFACE_PARAMS,
    ParamSpec("diagnostics_period", 1.0, "s between /diagnostics messages", min_value=0.01),
    ParamSpec("watchdog_period", 0.01, "s between staleness checks", min_value=0.001),
)

REFERENCE_NODE_PARAMS = (
    AUTOSTART,
    STATE_SOURCE,
    WHEEL_JOINTS,
    *ODOM_PARAMS,
    ParamSpec("rate", 50.0, "messages per second", min_value=0.01, max_value=10000.0),
    ParamSpec("horizon", 0.5, "s of trajectory per message (0 = one point)", min_value=0.0),
    ParamSpec("point_spacing", 0.02, "s between points", min_value=1e-4),
    ParamSpec("wait_for_subscribers", 0, "start z_d's time only once this many subscribers "
              "are matched", min_value=0),
    ParamSpec("duration", 0.0, "stop after this many s of trajectory (0 = run forever)",
              min_value=0.0),
    ParamSpec("cmd_vel_timeout", 0.5, "navigation: s after the last velocity command before "
              "the robot decelerates to a stop and holds (0 = never), as diff_drive_controller",
              min_value=0.0),
    ParamSpec("cmd_vel_stamped", True, "navigation: cmd_vel is geometry_msgs/TwistStamped (as "
              "Jazzy's diff_drive_controller; Nav2 with enable_stamped_cmd_vel); false: Twist "
              "(Nav2 Jazzy's default)", read_only=True),
    ParamSpec("frame_id", "odom", "navigation: the frame of Path messages (REP-105; a path in "
              "another frame is refused, '' is taken as this one)"),
    ParamSpec("diagnostics_period", 1.0, "s between /diagnostics messages", min_value=0.01),
)

RECORDER_PARAMS = (
    ParamSpec("output", "", "MCAP file to write ('' = nhsmc_<date>-<time>.mcap, as rosbag2 "
              "names its bags)"),
    ParamSpec("overwrite", False, "replace an existing output file (else it is refused)"),
    ParamSpec("flush_period", 0.1, "s between flushes to disk (bounds loss on a crash)",
              min_value=0.001),
    ParamSpec("discovery_period", 0.2, "s between looks for new topics", min_value=0.01),
    ParamSpec("compression", "zstd", "chunk compression", ("zstd", "none")),
    ParamSpec("max_bag_duration", 0.0, "s of log time after which the recording goes on in a "
              "new file, <output stem>_<i>.mcap (rosbag2's --max-bag-duration; 0 = one file)",
              min_value=0.0, read_only=True),
    ParamSpec("max_bag_size", 0, "bytes after which the recording goes on in a new file "
              "(rosbag2's --max-bag-size; 0 = one file)", min_value=0, read_only=True),
    ParamSpec("queue_depth", 1000, "subscription queue depth", min_value=1),
    ParamSpec("stop_drain", 0.3, "wall s after a stop for which what is still queued is "
              "recorded (it ends sooner once nothing has come for 0.3 s): a recorder behind "
              "its reliable writers, as in a lockstep run on a loaded machine, needs more",
              min_value=0.0, max_value=3600.0),
    ParamSpec("topics", [], "topics to record (empty = all, see own_namespace)", item=str,
              read_only=True),
    ParamSpec("own_namespace", True, "with topics empty and the recorder in a namespace: "
              "record only the topics under it and the global /diagnostics, /rosout, /tf, "
              "/tf_static and /clock (one robot's recorder does not record the others'); "
              "false: every topic", read_only=True),
    ParamSpec("configuration_topic", "configuration", "where the managed nodes say their "
              "resolved configuration, written into the recording's nhsmc_ros.configuration "
              "metadata ('' = off)", read_only=True),
    ParamSpec("exclude", ["/parameter_events"], "topics never recorded", item=str,
              read_only=True),
)

PLAYER_PARAMS = (
    ParamSpec("bag", "", "MCAP file to play"),
    ParamSpec("rate", 1.0, "playback speed factor", min_value=1e-3, max_value=1000.0),
    ParamSpec("start", 0.0, "skip this many s from the start of the recording", min_value=0.0),
    ParamSpec("loop", False, "play again from the start when done"),
    ParamSpec("clock", False, "publish /clock from the log times"),
    ParamSpec("wait_for_subscribers", 2.0, "s to wait for a subscriber on each topic",
              min_value=0.0),
    ParamSpec("topics", [], "topics to play (empty = all)", item=str, read_only=True),
)


NODE_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    "plant_node": PLANT_NODE_PARAMS, "smc_node": SMC_NODE_PARAMS,
    "reference_node": REFERENCE_NODE_PARAMS, "recorder": RECORDER_PARAMS, "player": PLAYER_PARAMS}
ROS_BUILTIN = ("use_sim_time", "start_type_description_service")


def node_specs(node: str, kind: str) -> dict[str, ParamSpec]:
    """Every ParamSpec `node` declares for a system of `kind`, with that system's defaults
    (SYSTEM_PRESETS): the one list each node declares, the CLI checks and the docs show."""
    scenario: tuple[ParamSpec, ...] = {
        "plant_node": (SYSTEM_TYPE, *system_param_specs(kind), *PLANT_PARAMS),
        "smc_node": (SYSTEM_TYPE, *system_param_specs(kind), *output_param_specs(kind),
                     *controller_specs()),
        "reference_node": (SYSTEM_TYPE, *output_param_specs(kind), *REFERENCE_PARAMS),
    }.get(node, ())
    return {s.name: s for s in with_presets((*scenario, *NODE_PARAMS[node]), kind)}


def declared_names(node: str, kind: str) -> set[str]:
    """The names `node` declares (a parameter given to it under any other name is unknown)."""
    return set(node_specs(node, kind)) | set(ROS_BUILTIN)


def usage(node: str, kind: str = SYSTEM_TYPE.default) -> str:
    """`<node> --help`: how to run it, its parameters (defaults of system `kind`) and the
    topics it takes QoS overrides on."""
    from .qos_overrides import ENTITIES

    lines = [f"usage: ros2 run nhsmc_ros {node} [--ros-args --params-file FILE.yaml "
             "-p NAME:=VALUE -r FROM:=TO ...]", "",
             f"parameters (system.type {kind}; `ros2 param describe` gives the ranges):"]
    for spec in node_specs(node, kind).values():
        ro = ", read-only" if spec.read_only else ""
        lines.append(f"  {spec.name} [{spec.default!r}{ro}]: {spec.description}")
    for kind_name, topics in ENTITIES.get(node, {}).items():
        lines.append(f"{kind_name}s (relative names, remappable): {', '.join(topics)}")
    return "\n".join(lines)
