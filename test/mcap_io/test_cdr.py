"""Bulk CDR decoding against rclpy's own serializer, including mixed and broken buffers."""

import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from nhsmc_ros.mcap_io.cdr import decode_joint_states, decode_joint_trajectory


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

    from nhsmc_ros.mcap_io.cdr import JointStateEncoder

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
