"""Bulk CDR decoding against rclpy's own serializer, including mixed and broken buffers."""

import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from nhsmc_ros.wire.cdr import decode_joint_states, decode_joint_trajectory


def js(stamp, names, pos, vel, eff=(), frame=""):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 10**9)
    m.header.frame_id = frame
    m.name, m.position, m.velocity, m.effort = list(names), list(pos), list(vel), list(eff)
    return serialize_message(m)


def test_bulk_decode_mixed_layouts_and_garbage():
    bufs = [js(10**9 * k + k, ["x", "y", "theta"], [k, 2.0, 3.0], [4.0, 5.0, 0.5 * k])
            for k in range(50)]
    bufs.insert(7, js(5, ["theta", "x", "y"], [3.0, 1.0, 2.0], [0.0, 0.0, 0.0], frame="odom"))
    bufs.insert(9, js(6, ["wheel_1", "wheel_2"], [], [], [1.5, -1.5]))
    bufs.insert(11, b"\x00\x01\x00\x00\x05")
    bufs.insert(12, b"not cdr at all")
    out = decode_joint_states(bufs)
    assert len(out) == len(bufs)
    pos = out.matrix("position", ["x", "y", "theta"])
    assert pos[7].tolist() == [1.0, 2.0, 3.0] and out.stamp_ns[7] == 5
    assert np.isnan(pos[9]).all() and out.matrix("effort", ["wheel_2"])[9, 0] == -1.5
    assert out.stamp_ns[11] == -1 and out.stamp_ns[12] == -1 and np.isnan(pos[11]).all()
    assert pos[0].tolist() == [0.0, 2.0, 3.0] and pos[-1].tolist() == [49.0, 2.0, 3.0]
    assert out.stamp_ns[-1] == 49 * 10**9 + 49


def test_trajectory_decode():
    m = JointTrajectory()
    m.header.stamp.sec = 3
    m.joint_names = ["y", "theta"]
    for k in range(3):
        pt = JointTrajectoryPoint()
        pt.positions = [k * 1.0, -k * 1.0]
        pt.velocities = [1.0, -1.0]
        pt.time_from_start.nanosec = 20_000_000 * k
        m.points.append(pt)
    tr = decode_joint_trajectory(serialize_message(m))
    assert tr.stamp_ns == 3 * 10**9 and tr.joint_names == ("y", "theta")
    assert tr.positions.tolist() == [[0.0, -0.0], [1.0, -1.0], [2.0, -2.0]]
    assert tr.velocities.shape == (3, 2) and tr.accelerations is None
    assert tr.time_from_start_ns.tolist() == [0, 20_000_000, 40_000_000]


def test_joint_state_encoder_round_trips_through_rclpy_and_rosbags():
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import Stores, get_typestore

    from nhsmc_ros.wire.cdr import JointStateEncoder

    store = get_typestore(Stores.ROS2_JAZZY)
    cases = [(["wheel_1", "wheel_2"], (0, 0, 2)), (["x", "y", "theta"], (3, 3, 0)),
             (["x", "y", "theta", "phi_r", "phi_l"], (5, 5, 0)), (["e/y", "eta", "ab"], (3, 0, 0))]
    for names, counts in cases:
        enc = JointStateEncoder(names, *counts)
        values = [0.25 * i - 1.0 for i in range(sum(counts))]
        data = enc.encode(1_797_138_000_123_456_789, values)
        msg = deserialize_message(data, JointState)
        assert list(msg.name) == names
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_797_138_000, 123_456_789)
        assert list(msg.position) + list(msg.velocity) + list(msg.effort) == values
        strict = store.deserialize_cdr(data, "sensor_msgs/msg/JointState")
        assert list(strict.name) == names
        assert enc.decode(data) == (1_797_138_000_123_456_789, tuple(values))
        other = js(5, names, [1.0] * counts[0], [2.0] * counts[1], [3.0] * counts[2], "odom")
        assert enc.decode(other) is None  # another layout: decoded generically instead
        rclpy_bytes = js(7, names, [1.0] * counts[0], [2.0] * counts[1], [3.0] * counts[2])
        assert enc.decode(rclpy_bytes) == (7, (1.0,) * counts[0] + (2.0,) * counts[1]
                                           + (3.0,) * counts[2])  # junk padding ignored


TRAJECTORY_LAYOUTS = [(["y", "theta"], 26, True, True, ""), (["y"], 1, False, False, "odom"),
                      (["a", "bb", "ccc"], 5, True, False, "map1"), (["q"], 3, False, True, "")]


def test_trajectory_encoder_round_trips_through_rclpy_and_rosbags():
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import Stores, get_typestore

    from nhsmc_ros.wire.cdr import JointTrajectoryEncoder

    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(1)
    for names, count, with_v, with_a, frame in TRAJECTORY_LAYOUTS:
        enc = JointTrajectoryEncoder(names, count, with_v, with_a, frame)
        pos, vel, acc = (rng.normal(size=(count, len(names))).tolist() for _ in range(3))
        times = sorted(int(x) for x in rng.integers(0, 5 * 10**9, count))
        data = enc.encode(1_797_138_000_123_456_789, times, pos, vel if with_v else None,
                          acc if with_a else None)
        msg = deserialize_message(data, JointTrajectory)
        assert list(msg.joint_names) == names and msg.header.frame_id == frame
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_797_138_000, 123_456_789)
        assert [list(p.positions) for p in msg.points] == pos
        assert [list(p.velocities) for p in msg.points] == (vel if with_v else [[]] * count)
        assert [list(p.accelerations) for p in msg.points] == (acc if with_a else [[]] * count)
        assert [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                for p in msg.points] == times
        strict = store.deserialize_cdr(data, "trajectory_msgs/msg/JointTrajectory")
        assert len(strict.points) == count and list(strict.joint_names) == names

        rclpy_bytes = serialize_message(msg)  # same message, junk in the padding
        generic = decode_joint_trajectory(rclpy_bytes)
        fast = enc.decode(rclpy_bytes)
        assert fast is not None
        for field in ("stamp_ns", "joint_names", "frame_id"):
            assert getattr(fast, field) == getattr(generic, field)
        for field in ("time_from_start_ns", "positions", "velocities", "accelerations", "sizes"):
            a, b = getattr(fast, field), getattr(generic, field)
            assert (a is None and b is None) or np.array_equal(a, b), field
        assert JointTrajectoryEncoder.layout_of(generic)._struct.format == enc._struct.format


def test_trajectory_encoder_refuses_other_layouts():
    from nhsmc_ros.wire.cdr import JointTrajectoryEncoder

    enc = JointTrajectoryEncoder(["y", "theta"], 3)
    three = [[0.0, 1.0]] * 3
    good = enc.encode(5, [0, 1, 2], three, three, three)
    assert enc.decode(good) is not None
    others = [JointTrajectoryEncoder(["y", "theta"], 4).encode(5, [0, 1, 2, 3], three + three[:1],
                                                              three * 2, three * 2),
              JointTrajectoryEncoder(["y", "thetb"], 3).encode(5, [0, 1, 2], three, three, three),
              JointTrajectoryEncoder(["y", "theta"], 3, True, False).encode(5, [0, 1, 2], three,
                                                                            three),
              good[:-1], b"", b"\x00\x01\x00\x00"]
    assert all(enc.decode(o) is None for o in others)
    m = JointTrajectory(joint_names=["y", "theta"])
    for k in range(3):
        m.points.append(JointTrajectoryPoint(positions=[0.0, 1.0], velocities=[0.0, 1.0],
                                             accelerations=[0.0] if k == 1 else [0.0, 1.0]))
    mixed = decode_joint_trajectory(serialize_message(m))
    assert mixed.sizes[:, 2].tolist() == [2, 1, 2] and mixed.accelerations is None
    assert enc.decode(serialize_message(m)) is None
    assert JointTrajectoryEncoder.layout_of(mixed) is None  # irregular: always field by field


def test_diagnostic_array_decode():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from nhsmc_ros.wire.cdr import decode_diagnostic_array

    arr = DiagnosticArray()
    arr.status = [DiagnosticStatus(level=b"\x02", name="plant_node: status", message="m",
                                   hardware_id="/plant_node",
                                   values=[KeyValue(key="periods", value="10"),
                                           KeyValue(key="answered_in_time", value="9")]),
                  DiagnosticStatus(level=b"\x00", name="x")]
    out = decode_diagnostic_array(serialize_message(arr))
    assert out == [(2, "plant_node: status", "m", "/plant_node",
                    {"periods": "10", "answered_in_time": "9"}), (0, "x", "", "", {})]
