"""A test probe process: publishes malformed messages, or sets a parameter, and prints JSON."""

from __future__ import annotations

import json
import math
import sys
import time

import rclpy
from rclpy.parameter import Parameter
from rcl_interfaces.srv import GetParameters, SetParameters
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from diagnostic_msgs.msg import DiagnosticArray

from nhsmc_ros.nodes.clocks import ns_to_stamp
from nhsmc_ros.nodes.qos import CONTROL_QOS, STREAM_QOS

NAN, INF = math.nan, math.inf


def bad_states(now_ns: int) -> list[JointState]:
    def js(names, pos, vel, stamp=now_ns):
        m = JointState()
        m.header.stamp = ns_to_stamp(stamp)
        m.name, m.position, m.velocity = names, pos, vel
        return m

    good = ["x", "y", "theta"]
    return [
        js(good, [0.0, NAN, 0.0], [0.0, 0.0, 0.0]),
        js(good, [0.0, 0.0, INF], [0.0, 0.0, 0.0]),
        js(good, [0.0, 0.0, 0.0], [-INF, 0.0, 0.0]),
        js(good, [0.0, 0.0], [0.0, 0.0]),
        js(good, [0.0, 0.0, 0.0], [0.0]),
        js(["a", "b", "c"], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        js(["x", "x", "theta"], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        js([], [], []),
        js(good, [1e308, 1e308, 1e308], [1e308, 1e308, 1e308]),
        js(good, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], stamp=1),
        js(good, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], stamp=now_ns + 5_000_000_000),
    ]


def bad_torques() -> list[JointState]:
    def js(names, effort):
        m = JointState()
        m.name, m.effort = names, effort
        return m

    wheels = ["wheel_1", "wheel_2"]
    return [js(wheels, [NAN, 0.0]), js(wheels, [0.0, INF]), js(wheels, [1.0]),
            js(["left", "right"], [0.0, 0.0]), js([], []), js(["wheel_1", "wheel_1"], [0.0, 0.0])]


def bad_references() -> list[JointTrajectory]:
    def traj(names, points):
        m = JointTrajectory()
        m.joint_names = names
        out = []
        for k, (pos, vel) in enumerate(points):
            pt = JointTrajectoryPoint()
            pt.positions, pt.velocities = pos, vel
            pt.time_from_start.nanosec = 10_000_000 * k
            out.append(pt)
        m.points = out
        return m

    return [
        traj(["y", "theta"], [([NAN, 0.0], [])]),
        traj(["y", "theta"], [([INF, 0.0], [0.0, 0.0])]),
        traj(["y"], [([0.0], [])]),
        traj(["y", "theta"], [([0.0], [])]),
        traj(["y", "theta"], [([0.0, 0.0], [1.0])]),
        traj(["a", "b"], [([0.0, 0.0], [])]),
        traj([], []),
        traj(["y", "theta"], []),
    ]


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def lossy_controller(node, drop_every: int, steps: int) -> dict:
    """A lockstep controller that answers every state with zero torque but ignores the first
    copy of every `drop_every`-th one, as if the stream had lost it."""
    pub = node.create_publisher(JointState, "wheel_torques", STREAM_QOS)
    seen: set[int] = set()
    ignored = []

    def on_state(msg: JointState) -> None:
        stamp = stamp_of(msg)
        if (stamp // 1_000_000) % drop_every == 1 and stamp not in seen:
            seen.add(stamp)
            ignored.append(stamp)
            return
        seen.add(stamp)
        pub.publish(JointState(header=msg.header, name=["wheel_1", "wheel_2"],
                               effort=[0.0, 0.0]))

    node.create_subscription(JointState, "state", on_state, STREAM_QOS)
    end = time.monotonic() + 60.0
    while len(seen) < steps and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return {"states": len(seen), "ignored": len(ignored)}


def resend(node) -> dict:
    """One state sent twice, then once more with the same stamp and other values: the torques
    answering that stamp."""
    answers = []
    stamp = None
    node.create_subscription(JointState, "wheel_torques",
                             lambda m: answers.append(list(m.effort))
                             if stamp_of(m) == stamp else None, STREAM_QOS)
    pub = node.create_publisher(JointState, "state", STREAM_QOS)
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # the controller's side of the match, too
    stamp = node.get_clock().now().nanoseconds
    msg = JointState(name=["x", "y", "theta"], position=[0.0, 0.2, 0.1],
                     velocity=[0.1, 0.0, 0.0])
    msg.header.stamp = ns_to_stamp(stamp)
    changed = JointState(header=msg.header, name=msg.name, position=[0.0, 0.3, 0.1],
                         velocity=[0.1, 0.0, 0.0])
    for m in (msg, msg, changed):
        pub.publish(m)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
    return {"answers": answers}


def unstamped(node, count: int) -> dict:
    """`count` states without a stamp (as `ros2 topic pub` sends a JointState given no
    header) at 10 Hz: the torques answering them and their stamps."""
    answers = []
    node.create_subscription(JointState, "wheel_torques",
                             lambda m: answers.append(stamp_of(m)), STREAM_QOS)
    pub = node.create_publisher(JointState, "state", STREAM_QOS)
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # the controller's side of the match, too
    sent = []
    for _ in range(count):
        sent.append(node.get_clock().now().nanoseconds)
        pub.publish(JointState(name=["x", "y", "theta"], position=[0.0, 0.0, 0.0],
                               velocity=[0.0, 0.0, 0.0]))
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)
    return {"answers": answers, "sent": sent}


def robot_inputs(node) -> dict:
    """As a ros2_control robot: joint_states (a caster joint first, the wheels reversed) and
    odom at the same instants, then one of each bad input, then good ones again: the
    wheel_torques and effort commands that answered them."""
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray

    torques, efforts = [], []
    node.create_subscription(JointState, "wheel_torques", lambda m: torques.append(
        {"stamp": stamp_of(m), "name": list(m.name), "effort": list(m.effort)}), STREAM_QOS)
    node.create_subscription(Float64MultiArray, "effort_controller/commands",
                             lambda m: efforts.append(list(m.data)), CONTROL_QOS)
    joints = node.create_publisher(JointState, "joint_states", STREAM_QOS)
    odom = node.create_publisher(Odometry, "odom", STREAM_QOS)
    end = time.monotonic() + 10.0
    while (joints.get_subscription_count() < 1 or odom.get_subscription_count() < 1) and \
            time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # the controller's side of the match, too

    def js(now, names=("caster_joint", "left_wheel_joint", "right_wheel_joint"),
           pos=(0.0, 0.1, 0.2), vel=(0.0, 1.0, 2.0)):
        m = JointState(name=list(names), position=list(pos), velocity=list(vel))
        m.header.stamp = ns_to_stamp(now)
        return m

    def od(now, frame="odom", child="base_link", v=0.1, qw=1.0):
        m = Odometry()
        m.header.stamp = ns_to_stamp(now)
        m.header.frame_id, m.child_frame_id = frame, child
        m.pose.pose.orientation.w = qw
        m.twist.twist.linear.x = v
        return m

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)

    def good(count):
        for _ in range(count):
            odom.publish(od(node.get_clock().now().nanoseconds))
            spin(0.005)
            joints.publish(js(node.get_clock().now().nanoseconds))  # stamped as measured
            spin(0.05)

    good(5)
    now = node.get_clock().now().nanoseconds
    bad = [(odom, od(now, frame="map")), (odom, od(now, child="base_footprint")),
           (odom, od(now, v=NAN)), (odom, od(now, qw=2.0)),
           (joints, js(now, names=("caster_joint", "left_wheel_joint"), pos=(0, 0),
                       vel=(0, 0))),
           (joints, js(now, names=("left_wheel_joint", "right_wheel_joint",
                                   "left_wheel_joint"))),
           (joints, js(now, pos=(0.0, NAN, 0.0))), (joints, js(now, vel=(0.0, 1.0))),
           (joints, js(now + 1_000_000_000))]  # a second past the odom: odom_stale
    for pub, m in bad:
        pub.publish(m)
        spin(0.05)
    good(5)
    return {"torques": torques, "efforts": efforts}


def robot_imu(node) -> dict:
    """As a robot with an IMU: joint_states, odom and imu at the same instants; then one imu
    with a non-finite yaw rate, then joint_states and odom without imu for 0.3 s (longer than
    odom_max_lag), then all three again: the wheel_torques that answered them."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu

    torques, sent = [], [0]
    node.create_subscription(JointState, "wheel_torques", lambda m: torques.append(
        {"stamp": stamp_of(m), "effort": list(m.effort)}), STREAM_QOS)
    pubs = [node.create_publisher(kind, topic, STREAM_QOS) for kind, topic in (
        (JointState, "joint_states"), (Odometry, "odom"), (Imu, "imu"))]
    joints, odom, imu = pubs
    end = time.monotonic() + 10.0
    while min(p.get_subscription_count() for p in pubs) < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.0)  # the controller's side of the match, too

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)

    def cycle(with_imu: bool = True, yaw_rate: float = 0.2):
        now = node.get_clock().now().nanoseconds
        o = Odometry()
        o.header.stamp = ns_to_stamp(now)
        o.header.frame_id, o.child_frame_id = "odom", "base_link"
        o.pose.pose.orientation.w = 1.0
        odom.publish(o)
        if with_imu:
            m = Imu()
            m.header.stamp = ns_to_stamp(now)
            m.angular_velocity.z = yaw_rate
            imu.publish(m)
        spin(0.005)
        j = JointState(name=["right_wheel_joint", "left_wheel_joint"], position=[0.1, 0.2],
                       velocity=[1.0, 2.0])
        j.header.stamp = ns_to_stamp(node.get_clock().now().nanoseconds)
        joints.publish(j)
        sent[0] += 1
        spin(0.05)

    for _ in range(5):
        cycle()
    cycle(yaw_rate=NAN)  # counted under imu, and that state lacks a fresh IMU yaw rate too
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        cycle(with_imu=False)
    for _ in range(5):
        cycle()
    return {"torques": torques, "joint_states_sent": sent[0]}


def bad_start_pose(node) -> dict:
    """Before navigation starts: a state of other coordinates and one with too few positions
    on `state` (the reference node's start pose): each must be counted."""
    state = node.create_publisher(JointState, "state", STREAM_QOS)
    end = time.monotonic() + 10.0
    while state.get_subscription_count() < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    names = ["x", "y", "theta", "phi_r", "phi_l"]
    state.publish(JointState(name=["a", "b"], position=[0.0, 0.0], velocity=[0.0, 0.0]))
    time.sleep(0.05)
    state.publish(JointState(name=names, position=[0.0] * 3, velocity=[0.0] * 5))
    return {}


def param_dump(node, names: list[str]) -> dict:
    """What `ros2 param dump` writes for each named node: {'/name': {'ros__parameters':
    nested values}}, from its list_parameters and get_parameters services."""
    from rcl_interfaces.srv import ListParameters
    from rclpy.parameter import parameter_value_to_python

    def call(client, request):
        assert client.wait_for_service(timeout_sec=20.0), client.srv_name
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=20.0)
        assert future.done(), client.srv_name
        return future.result()

    out = {}
    for name in names:
        listed = call(node.create_client(ListParameters, f"/{name}/list_parameters"),
                      ListParameters.Request()).result.names
        values = call(node.create_client(GetParameters, f"/{name}/get_parameters"),
                      GetParameters.Request(names=listed)).values
        nested: dict = {}
        for key, value in sorted(zip(listed, values)):
            *path, leaf = key.split(".")
            level = nested
            for part in path:
                level = level.setdefault(part, {})
            python = parameter_value_to_python(value)
            level[leaf] = python.tolist() if hasattr(python, "tolist") else python
        out[f"/{name}"] = {"ros__parameters": nested}
    return out


def wait_for_loop(node, pubs, subscribers: int = 2, timeout: float = 10.0) -> None:
    """Until each topic has the loop's node and the recorder as subscribers: with only one of
    them matched (DDS discovery can be seconds late) the other would miss every message."""
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() < subscribers for p in pubs) \
            and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)


def lifecycle_call(node, name: str, transition: str | None = None):
    """GetState of node `name`, or (transition) ChangeState then GetState: (success, label)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    success = True
    if transition is not None:
        change = node.create_client(ChangeState, f"/{name}/change_state")
        assert change.wait_for_service(timeout_sec=20.0), f"no /{name}/change_state"
        req = ChangeState.Request()
        req.transition.id = getattr(Transition, f"TRANSITION_{transition.upper()}")
        fut = change.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=20.0)
        success = bool(fut.result().success)
        node.destroy_client(change)
    get = node.create_client(GetState, f"/{name}/get_state")
    assert get.wait_for_service(timeout_sec=20.0), f"no /{name}/get_state"
    fut = get.call_async(GetState.Request())
    rclpy.spin_until_future_complete(node, fut, timeout_sec=20.0)
    node.destroy_client(get)
    return success, fut.result().current_state.label


def drive_smc_lifecycle(node) -> dict:
    """smc_node started with autostart:=false, through every transition with plain rclpy
    clients, feeding states and a setpoint: what it publishes in each state."""
    from lifecycle_msgs.msg import TransitionEvent

    seen = {"torques": []}
    events = []
    node.create_subscription(JointState, "wheel_torques",
                             lambda m: seen["torques"].append(list(m.effort)), STREAM_QOS)
    node.create_subscription(TransitionEvent, "/smc_node/transition_event",
                             lambda m: events.append([m.start_state.label,
                                                      m.goal_state.label]), 10)
    states = node.create_publisher(JointState, "state", STREAM_QOS)
    refs = node.create_publisher(JointTrajectory, "reference", CONTROL_QOS)
    setpoint = JointTrajectory(joint_names=["y", "theta"])
    setpoint.points = [JointTrajectoryPoint(positions=[0.5, 0.2])]

    def feed(seconds: float) -> int:
        """States at 200 Hz (and the setpoint at 5 Hz): the torques that came meanwhile."""
        before = len(seen["torques"])
        end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < end:
            m = JointState(name=["x", "y", "theta"], position=[0.0, 0.0, 0.0],
                           velocity=[0.0, 0.0, 0.0])
            m.header.stamp = ns_to_stamp(node.get_clock().now().nanoseconds)
            states.publish(m)
            if k % 40 == 0:
                refs.publish(setpoint)
            k += 1
            rclpy.spin_once(node, timeout_sec=0.005)
        return len(seen["torques"]) - before

    out: dict = {"steps": []}

    def step(transition: str | None, seconds: float = 0.5, **extra) -> None:
        before = len(seen["torques"])
        ok, label = lifecycle_call(node, "smc_node", transition)
        spin_until(node, 0.3)
        during = seen["torques"][before:]
        out["steps"].append({"transition": transition, "success": ok, "state": label,
                             "during": during, "torques_after": feed(seconds), **extra})

    step(None)
    set_parameter(node, "smc_node", "controller.smc.k", [-1.0, 10.0])
    step("configure")  # fails: the gains are checked at configure
    set_parameter(node, "smc_node", "controller.smc.k", [10.0, 10.0])
    step("configure")
    step("activate", 1.0)
    step("deactivate")
    step("cleanup")
    step("unconfigured_shutdown", 0.3)
    spin_until(node, 0.5)
    out["events"] = events
    return out


def spin_until(node, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def set_parameter(node, target: str, name: str, value) -> bool:
    cli = node.create_client(SetParameters, f"/{target}/set_parameters")
    assert cli.wait_for_service(timeout_sec=20.0)
    req = SetParameters.Request()
    req.parameters = [Parameter(name, value=value).to_parameter_msg()]
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
    node.destroy_client(cli)
    return bool(fut.result().results[0].successful)


def drive_plant_lifecycle(node) -> dict:
    """plant_node with autostart:=false: the states it publishes in each lifecycle state."""
    count = {"states": 0}
    node.create_subscription(JointState, "state",
                             lambda m: count.__setitem__("states", count["states"] + 1),
                             STREAM_QOS)
    out = []
    for transition in (None, "configure", "activate", "deactivate", "activate",
                       "active_shutdown"):
        ok, label = lifecycle_call(node, "plant_node", transition)
        spin_until(node, 0.3)
        before = count["states"]
        spin_until(node, 0.5)
        out.append({"transition": transition, "success": ok, "state": label,
                    "states_per_s": 2 * (count["states"] - before)})
    return {"steps": out}


def lifecycle_cycles(node, name: str, cycles: int) -> dict:
    """`cycles` deactivate-activate pairs of an active node, back to back, then its
    /diagnostics status for two diagnostics periods: callbacks still queued at a transition
    must find the node as they expect."""
    from diagnostic_msgs.msg import DiagnosticArray

    said: list[dict[str, str]] = []

    def on_diag(msg: DiagnosticArray) -> None:
        said.extend({kv.key: kv.value for kv in st.values} for st in msg.status
                    if st.name.split(":")[0] == name)

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    labels = []
    for _ in range(cycles):
        for transition in ("deactivate", "activate"):
            labels.append(lifecycle_call(node, name, transition)[1])
            spin_until(node, 0.05)
    spin_until(node, 2.5)
    return {"states": labels, "diagnostics": said[-1] if said else {}}


def configurations(node, count: int, timeout: float = 20.0) -> dict:
    """The latched `configuration` of `count` nodes (node name -> parameters)."""
    from std_msgs.msg import String

    from nhsmc_ros.nodes.lifecycle import CONFIGURATION_READER_QOS

    found: dict = {}
    def on_configuration(msg: String) -> None:
        config = json.loads(msg.data)
        found[config["node"]] = config

    node.create_subscription(String, "configuration", on_configuration,
                             CONFIGURATION_READER_QOS)
    end = time.monotonic() + timeout
    while len(found) < count and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return found


def odd_qos_publisher(node, seconds: float) -> dict:
    """A topic offered with QoS values a recorder rarely meets (keep-all, a 1 ns lifespan
    and deadline, manual liveliness with a 1 ns lease): it must be recorded all the same."""
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, LivelinessPolicy, QoSProfile
    from std_msgs.msg import String

    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=0,
                     deadline=Duration(nanoseconds=1),
                     lifespan=Duration(seconds=3600),
                     liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                     liveliness_lease_duration=Duration(nanoseconds=1))
    pub = node.create_publisher(String, "odd_qos", qos)
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    sent = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(String(data=f"odd {sent}"))
        pub.assert_liveliness()
        sent += 1
        rclpy.spin_once(node, timeout_sec=0.02)
    return {"sent": sent, "matched": pub.get_subscription_count()}


def navigate(node, steps: list, stamped: bool = True) -> dict:
    """A scripted navigation client, as a plain rclpy user writes one: once the reference
    node and the recorder listen on `plan` and `cmd_vel`, each step at `at` s from then:
    {"path": [[x, y], ...], "times": [s from its publication, ...] (absent: all stamps zero, as
    Nav2's planners send)}, published once; or {"twists": [[seconds, v, omega], ...]} at 20 Hz,
    then nothing (the robot stops by itself after cmd_vel_timeout)."""
    from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
    from nav_msgs.msg import Path

    plan = node.create_publisher(Path, "plan", CONTROL_QOS)
    cmd = node.create_publisher(TwistStamped if stamped else Twist, "cmd_vel", CONTROL_QOS)
    wait_for_loop(node, [plan, cmd])
    begin = time.monotonic()
    sent = []
    for step in steps:
        time.sleep(max(0.0, begin + step["at"] - time.monotonic()))
        now = node.get_clock().now().nanoseconds
        if "path" in step:
            msg = Path()
            msg.header.frame_id = "odom"
            msg.header.stamp = ns_to_stamp(now)
            times = step.get("times")
            for i, (x, y) in enumerate(step["path"]):
                pose = PoseStamped()
                pose.header.frame_id = "odom"
                if times is not None:
                    pose.header.stamp = ns_to_stamp(now + int(times[i] * 1e9))
                pose.pose.position.x, pose.pose.position.y = float(x), float(y)
                pose.pose.orientation.w = 1.0
                msg.poses.append(pose)
            plan.publish(msg)
            sent.append({"path_ns": now})
            continue
        published = 0
        for seconds, v, omega in step["twists"]:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                msg = TwistStamped() if stamped else Twist()
                twist = msg.twist if stamped else msg
                if stamped:
                    msg.header.stamp = node.get_clock().now().to_msg()
                    msg.header.frame_id = "base_link"
                twist.linear.x, twist.angular.z = float(v), float(omega)
                cmd.publish(msg)
                published += 1
                time.sleep(0.05)
        sent.append({"last_twist_ns": node.get_clock().now().nanoseconds,
                     "twists": published})  # fewer than 20 Hz on a loaded machine
    time.sleep(0.5)  # a reliable sample sent just before exiting may not be delivered
    return {"sent": sent, "matched": [plan.get_subscription_count(),
                                      cmd.get_subscription_count()]}


def failed_configure(node, name: str) -> dict:
    """Configure node `name` (started with autostart:=false) and report the outcome and the
    status it says on /diagnostics."""
    said: list[dict] = []

    def on_diag(msg: DiagnosticArray) -> None:
        said.extend({"message": st.message, "level": st.level[0] if isinstance(
            st.level, bytes) else st.level} for st in msg.status if st.name.startswith(name))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    spin_until(node, 1.0)  # matched before the transition
    success, label = lifecycle_call(node, name, "configure")
    spin_until(node, 1.0)
    return {"success": success, "label": label, "said": said}


def bad_navigation(node) -> dict:
    """Malformed Paths and velocity commands: each must be dropped and counted."""
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Path

    plan = node.create_publisher(Path, "plan", CONTROL_QOS)
    cmd = node.create_publisher(TwistStamped, "cmd_vel", CONTROL_QOS)
    wait_for_loop(node, [plan, cmd])
    now = node.get_clock().now().nanoseconds

    def path(points, stamps=None, frame="odom"):
        msg = Path()
        msg.header.frame_id = frame
        for i, (x, y) in enumerate(points):
            pose = PoseStamped()
            if stamps is not None:
                pose.header.stamp = ns_to_stamp(stamps[i])
            pose.pose.position.x, pose.pose.position.y = x, y
            msg.poses.append(pose)
        return msg

    paths = [path([]), path([(1.0, NAN)]), path([(INF, 0.0)]),
             path([(1.0, 0.0), (2.0, 0.0)], [now + 2_000_000_000, now + 1_000_000_000]),
             path([(1.0, 0.0), (2.0, 0.0)], [now + 2_000_000_000, 0]),
             path([(1.0, 0.0), (50.0, 0.0)], [now + 2_000_000_000, now + 2_100_000_000]),
             path([(1.0, 0.0)], frame="map")]
    twists = []
    for v, w in ((NAN, 0.0), (0.0, INF), (1e6, 0.0)):
        msg = TwistStamped()
        msg.twist.linear.x, msg.twist.angular.z = v, w
        twists.append(msg)
    for msg in paths:
        plan.publish(msg)
        time.sleep(0.05)
    for msg in twists:
        cmd.publish(msg)
        time.sleep(0.05)
    time.sleep(0.5)
    return {"paths": len(paths), "twists": len(twists)}


def main() -> int:
    rclpy.init()
    node = rclpy.create_node("probe")
    cmd = sys.argv[1]
    try:
        if cmd == "malformed":
            repeat = int(sys.argv[2])
            states = node.create_publisher(JointState, "state", CONTROL_QOS)
            refs = node.create_publisher(JointTrajectory, "reference", 10)
            torques = node.create_publisher(JointState, "wheel_torques", CONTROL_QOS)
            wait_for_loop(node, (states, refs, torques))
            sent = 0
            for _ in range(repeat):  # paced: the controller keeps only the newest state
                for pub, msgs in ((states, bad_states(node.get_clock().now().nanoseconds)),
                                  (refs, bad_references()), (torques, bad_torques())):
                    for m in msgs:
                        pub.publish(m)
                        sent += 1
                        time.sleep(0.003)
            time.sleep(0.5)
            print(json.dumps({"sent": sent}))
        elif cmd == "fuzz":  # publish the messages a hypothesis strategy drew (a JSON file)
            specs = json.loads(open(sys.argv[2]).read())
            pubs = {"state": node.create_publisher(JointState, "state", CONTROL_QOS),
                    "torque": node.create_publisher(JointState, "wheel_torques", CONTROL_QOS),
                    "reference": node.create_publisher(JointTrajectory, "reference", 10)}
            wait_for_loop(node, pubs.values())
            last = node.get_clock().now().nanoseconds
            for spec in specs:
                now = node.get_clock().now().nanoseconds
                stamp = {"now": now, "zero": 0, "repeat": last, "old": now - 50_000_000,
                         "stale": now - 10_000_000_000, "future": now + 5_000_000_000}[
                    spec["stamp"]]
                last = stamp
                values = [float(v) for v in spec["values"]]
                if spec["kind"] == "reference":
                    m = JointTrajectory(joint_names=spec["names"])
                    m.header.stamp = ns_to_stamp(max(stamp, 0))
                    for k in range(spec["points"]):
                        pt = JointTrajectoryPoint(positions=values,
                                                  velocities=values[:spec["vel"]])
                        pt.time_from_start.nanosec = 10_000_000 * k
                        m.points.append(pt)
                else:
                    m = JointState(name=spec["names"])
                    m.header.stamp = ns_to_stamp(max(stamp, 0))
                    if spec["kind"] == "state":
                        m.position, m.velocity = values, values[:spec["vel"]]
                    else:
                        m.effort = values
                pubs[spec["kind"]].publish(m)
                time.sleep(0.002)
            time.sleep(0.5)
            print(json.dumps({"sent": len(specs)}))
        elif cmd == "setpoint":  # what the README's `ros2 topic pub --rate 2` line sends
            seconds = float(sys.argv[2])
            subscribers = int(sys.argv[3]) if len(sys.argv) > 3 else 1
            pub = node.create_publisher(JointTrajectory, "reference", 10)
            msg = JointTrajectory(joint_names=["y", "theta"])
            msg.points = [JointTrajectoryPoint(positions=[1.0, 0.5])]
            end = time.monotonic() + 10.0
            while pub.get_subscription_count() < subscribers and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                pub.publish(msg)
                time.sleep(0.5)
            time.sleep(0.5)  # a reliable sample sent just before exiting may not be delivered
            print(json.dumps({"sent": True}))
        elif cmd == "navigate":
            print(json.dumps(navigate(node, json.loads(sys.argv[2]),
                                      sys.argv[3] != "plain" if len(sys.argv) > 3 else True)))
        elif cmd == "failed_configure":
            print(json.dumps(failed_configure(node, sys.argv[2])))
        elif cmd == "bad_navigation":
            print(json.dumps(bad_navigation(node)))
        elif cmd == "smc_lifecycle":
            print(json.dumps(drive_smc_lifecycle(node)))
        elif cmd == "plant_lifecycle":
            print(json.dumps(drive_plant_lifecycle(node)))
        elif cmd == "dump":  # ros2 param dump of each named node, into one file
            import yaml

            with open(sys.argv[2], "w") as fh:
                yaml.safe_dump(param_dump(node, sys.argv[3:]), fh)
            print(json.dumps({"written": sys.argv[2]}))
        elif cmd == "offer":  # a publisher of TYPE on TOPIC for SECONDS: NAME's statuses
            import importlib

            from diagnostic_msgs.msg import DiagnosticArray as Diag

            topic, type_name, seconds, watched = sys.argv[2], sys.argv[3], float(sys.argv[4]), \
                sys.argv[5]
            pkg, kind, name = type_name.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
            node.create_publisher(cls, topic, 10)
            seen: list[dict[str, str]] = []
            node.create_subscription(Diag, "/diagnostics", lambda m: seen.extend(
                {kv.key: kv.value for kv in st.values} for st in m.status
                if st.name.split(":")[0] == watched), 10)
            spin_until(node, seconds)
            print(json.dumps({"last": seen[-1] if seen else {}}))
        elif cmd == "transition":  # one lifecycle transition of a node: when, its new state
            called = time.time()
            ok, label = lifecycle_call(node, sys.argv[2], sys.argv[3])
            print(json.dumps({"called": called, "done": time.time(), "ok": ok, "state": label}))
        elif cmd == "cycles":
            print(json.dumps(lifecycle_cycles(node, sys.argv[2], int(sys.argv[3]))))
        elif cmd == "configurations":
            print(json.dumps(configurations(node, int(sys.argv[2]))))
        elif cmd == "robot_description":  # as robot_state_publisher: latched, then idle
            from rclpy.qos import DurabilityPolicy, QoSProfile
            from std_msgs.msg import String

            pub = node.create_publisher(String, "robot_description", QoSProfile(
                depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
            pub.publish(String(data=open(sys.argv[2]).read()))
            print(json.dumps({"published": True}), flush=True)
            spin_until(node, float(sys.argv[3]))
        elif cmd == "odd_qos":
            print(json.dumps(odd_qos_publisher(node, float(sys.argv[2]))))
        elif cmd == "qos":  # the reliability offered on each topic by its publishers
            end = time.monotonic() + 10.0
            topics = sys.argv[2:]
            while time.monotonic() < end and not all(
                    node.get_publishers_info_by_topic(t) for t in topics):
                rclpy.spin_once(node, timeout_sec=0.1)
            print(json.dumps({t: sorted(i.qos_profile.reliability.name.lower()
                                        for i in node.get_publishers_info_by_topic(t))
                              for t in topics}))
        elif cmd in ("lossy_controller", "resend", "unstamped", "robot_inputs", "robot_imu",
                     "bad_start_pose"):
            diagnostics: dict[str, dict[str, str]] = {}

            def on_diag(msg: DiagnosticArray) -> None:
                for st in msg.status:
                    diagnostics[st.name.split(":")[0]] = {kv.key: kv.value for kv in st.values}

            node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
            if cmd == "lossy_controller":
                result = lossy_controller(node, int(sys.argv[2]), int(sys.argv[3]))
            elif cmd == "unstamped":
                result = unstamped(node, int(sys.argv[2]))
            elif cmd == "robot_inputs":
                result = robot_inputs(node)
            elif cmd == "robot_imu":
                result = robot_imu(node)
            elif cmd == "bad_start_pose":
                result = bad_start_pose(node)
            else:
                result = resend(node)
            end = time.monotonic() + 2.5  # two diagnostics periods after the last answer
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            print(json.dumps({**result, "diagnostics": diagnostics}))
        elif cmd == "statuses":  # the first /diagnostics status of each named node
            names, said = sys.argv[2:], {}

            def on_status(msg: DiagnosticArray) -> None:
                for st in msg.status:
                    said.setdefault(st.name.split(":")[0], {kv.key: kv.value
                                                            for kv in st.values})

            node.create_subscription(DiagnosticArray, "/diagnostics", on_status, 10)
            end = time.monotonic() + 15.0
            while time.monotonic() < end and not all(n in said for n in names):
                rclpy.spin_once(node, timeout_sec=0.1)
            print(json.dumps(said))
        elif cmd == "set":
            target, name, value = sys.argv[2], sys.argv[3], json.loads(sys.argv[4])
            cli = node.create_client(SetParameters, f"/{target}/set_parameters")
            get = node.create_client(GetParameters, f"/{target}/get_parameters")
            if not cli.wait_for_service(timeout_sec=10.0):
                print(json.dumps({"error": "no service"}))
                return 1
            req = SetParameters.Request()
            req.parameters = [Parameter(name, value=value).to_parameter_msg()]
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
            result = fut.result().results[0]
            g = GetParameters.Request(names=[name])
            fut2 = get.call_async(g)
            rclpy.spin_until_future_complete(node, fut2, timeout_sec=10.0)
            pv = fut2.result().values[0]
            current = Parameter.from_parameter_msg(
                __import__("rcl_interfaces.msg", fromlist=["Parameter"]).Parameter(
                    name=name, value=pv)).value
            if hasattr(current, "tolist"):
                current = current.tolist()
            print(json.dumps({"successful": result.successful, "reason": result.reason,
                              "value": list(current) if isinstance(current, (list, tuple))
                              else current}))
    finally:
        node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
