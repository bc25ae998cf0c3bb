"""Decoding of the loop's messages from CDR (little-endian XCDR1, as rmw_fastrtps writes it).

`decode_joint_states` decodes many sensor_msgs/JointState buffers at once with numpy: messages
of the same layout (same names and frame) are stacked and their stamps and double arrays read
as strided views, not one Python object per message.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np

_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")


class CdrError(ValueError):
    pass


ENCAPSULATIONS = {b"\x00\x00": "big-endian CDR", b"\x00\x01": "little-endian CDR",
                  b"\x00\x02": "big-endian PL_CDR", b"\x00\x03": "little-endian PL_CDR",
                  b"\x00\x06": "big-endian XCDR2", b"\x00\x07": "little-endian XCDR2",
                  b"\x00\x08": "big-endian delimited XCDR2",
                  b"\x00\x09": "little-endian delimited XCDR2",
                  b"\x00\x0a": "big-endian PL_CDR2", b"\x00\x0b": "little-endian PL_CDR2"}
"""The encapsulations of RTPS serialized data; this module decodes little-endian CDR (what
every ROS 2 middleware writes) only."""


def unsupported_encapsulation(buffers: Sequence[bytes]) -> str | None:
    """The name of the encapsulation every buffer shares when it is a valid one this module
    does not decode (a writer's choice, not damage); None otherwise."""
    heads = {bytes(b[:2]) for b in buffers}
    if len(heads) != 1:
        return None
    (head,) = heads
    return None if head == b"\x00\x01" else ENCAPSULATIONS.get(head)


def padding(pos: int, align: int) -> int:
    """Bytes before a field of alignment `align` at byte `pos`: CDR aligns relative to the
    byte after the 4-byte encapsulation header."""
    return (-(pos - 4)) % align


class FixedLayout:
    """The struct format of a message whose layout is fixed (names, array lengths): fields are
    appended in order, each after its alignment padding, and their byte offsets kept."""

    def __init__(self, head: str, pos: int) -> None:
        self.fmt = [head]
        self.pos = pos

    def raw(self, size: int) -> None:
        """Bytes of a known content (the names), no padding."""
        self.fmt.append(f"{size}s")
        self.pos += size

    def u32(self) -> int:
        pad = padding(self.pos, 4)
        self.fmt.append(f"{pad}xI")
        self.pos += pad + 4
        return self.pos - 4

    def doubles(self, count: int) -> int:
        """`count` float64 (a sequence's values after its u32 length)."""
        pad = padding(self.pos, 8)
        self.fmt.append(f"{pad}x{count}d")
        self.pos += pad + 8 * count
        return self.pos - 8 * count

    def duration(self) -> int:
        """builtin_interfaces/Duration: int32 sec, uint32 nanosec."""
        pad = padding(self.pos, 4)
        self.fmt.append(f"{pad}xiI")
        self.pos += pad + 8
        return self.pos - 8

    def struct(self) -> struct.Struct:
        return struct.Struct("".join(self.fmt))


class CdrReader:
    """Sequential reader; alignment is relative to the byte after the 4-byte encapsulation."""

    def __init__(self, data: bytes | memoryview) -> None:
        if len(data) < 4 or data[0] != 0 or data[1] not in (1,):
            raise CdrError("not little-endian CDR (encapsulation header "
                           f"{bytes(data[:4]).hex() if len(data) >= 4 else 'missing'})")
        self.data = data
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += padding(self.pos, n)

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.data):
            raise CdrError(f"message truncated at byte {self.pos} (needs {n} more)")

    def u32(self) -> int:
        self.align(4)
        self._need(4)
        (v,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return v

    def u8(self) -> int:
        self._need(1)
        self.pos += 1
        return self.data[self.pos - 1]

    def time_ns(self) -> int:
        self.align(4)
        self._need(8)
        sec, nsec = _I32U32.unpack_from(self.data, self.pos)
        self.pos += 8
        return sec * 1_000_000_000 + nsec

    def string(self) -> str:
        n = self.u32()
        self._need(n)
        raw = bytes(self.data[self.pos:self.pos + n])
        self.pos += n
        return raw[:-1].decode() if raw.endswith(b"\0") else raw.decode()

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.u32())]

    def doubles_at(self) -> tuple[int, int]:
        """(offset, count) of a sequence<float64>, advancing past it."""
        n = self.u32()
        if n:
            self.align(8)
        self._need(8 * n)
        off = self.pos
        self.pos += 8 * n
        return off, n

    def doubles(self) -> np.ndarray:
        off, n = self.doubles_at()
        return np.frombuffer(self.data, "<f8", count=n, offset=off).copy()


def decode_odometry(data: bytes | memoryview) -> tuple[int, str, str, np.ndarray]:
    """nav_msgs/Odometry -> (stamp ns, frame_id, child_frame_id, [x, y, qx, qy, qz, qw,
    v, omega]): the planar pose and twist (the covariances are skipped)."""
    r = CdrReader(data)
    stamp = r.time_ns()
    frame, child = r.string(), r.string()
    r.align(8)
    r._need(8 * (7 + 36 + 6 + 36))
    values = np.frombuffer(r.data, "<f8", count=7 + 36 + 6, offset=r.pos)
    return stamp, frame, child, np.concatenate([values[[0, 1, 3, 4, 5, 6]],
                                                values[[43, 48]]])


@dataclass
class _Group:
    rows: np.ndarray  # indices into the stream
    names: tuple[str, ...]
    fields: tuple[np.ndarray, np.ndarray, np.ndarray]  # (len(rows), count) each


@dataclass
class JointStates:
    """Decoded sensor_msgs/JointState stream: stamps per message, values in blocks of messages
    that share one layout (same names), so no Python object is made per message."""

    stamp_ns: np.ndarray
    groups: list[_Group]

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def matrix(self, field: str, wanted: Sequence[str]) -> np.ndarray:
        """(N, len(wanted)) array of `field` ("position", "velocity", "effort") by joint name;
        NaN where a message lacks the joint or the field (or could not be decoded)."""
        f = ("position", "velocity", "effort").index(field)
        out = np.full((len(self.stamp_ns), len(wanted)), np.nan)
        for g in self.groups:
            block = g.fields[f]
            if block.shape[1] != len(g.names):
                continue
            for k, name in enumerate(wanted):
                if name in g.names:
                    out[g.rows, k] = block[:, g.names.index(name)]
        return out


def _joint_state_layout(data: bytes) -> tuple[list[tuple[int, int]], list[tuple[int, int]],
                                              tuple[str, ...]]:
    """Byte ranges that must match for stacking (lengths and characters, not padding), the
    (offset, count) of the three double arrays, and the names."""
    r = CdrReader(data)
    r.time_ns()
    fixed = [(0, 4)]
    p = r.pos
    r.string()
    fixed.append((p, r.pos - p))
    fixed.append((r.pos + padding(r.pos, 4), 4))
    names = []
    for _ in range(r.u32()):
        r.align(4)
        p = r.pos
        names.append(r.string())
        fixed.append((p, r.pos - p))
    arrays = []
    for _ in range(3):
        r.align(4)
        fixed.append((r.pos, 4))
        arrays.append(r.doubles_at())
    return fixed, arrays, tuple(names)


def decode_joint_state(data: bytes) -> tuple[int, tuple[str, ...], np.ndarray, np.ndarray,
                                             np.ndarray]:
    r = CdrReader(data)
    stamp = r.time_ns()
    r.string()
    names = tuple(r.strings())
    return stamp, names, r.doubles(), r.doubles(), r.doubles()


def decode_joint_states(buffers: Sequence[bytes]) -> JointStates:
    """Bulk decode: buffers grouped by (length, layout), each group read with numpy views."""
    n = len(buffers)
    stamps = np.full(n, -1, dtype=np.int64)
    groups: list[_Group] = []
    by_length: dict[int, list[int]] = {}
    for i, buf in enumerate(buffers):
        by_length.setdefault(len(buf), []).append(i)
    for length, idx in by_length.items():
        try:
            fixed, arrays, names = _joint_state_layout(buffers[idx[0]])
        except (CdrError, UnicodeDecodeError, struct.error):
            fixed = None
        if fixed is None:
            singles = idx
        else:
            block = np.frombuffer(b"".join([buffers[i] for i in idx]), np.uint8).reshape(
                len(idx), length)
            mask = np.zeros(length, dtype=bool)
            for off, size in fixed:
                mask[off:off + size] = True
            same = (block[:, mask] == block[0, mask]).all(axis=1)
            rows = np.asarray(idx)[same]
            good = block[same]
            stamps[rows] = (good[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
                            * 1_000_000_000 + good[:, 8:12].copy().view("<u4")[:, 0])
            position, velocity, effort = (good[:, off:off + 8 * count].copy().view("<f8")
                                          if count else np.empty((len(rows), 0))
                                          for off, count in arrays)
            groups.append(_Group(rows, names, (position, velocity, effort)))
            singles = np.asarray(idx)[~same].tolist()
        for i in singles:
            try:
                stamp, nm, pos, vel, eff = decode_joint_state(buffers[i])
            except (CdrError, UnicodeDecodeError, struct.error):
                continue
            stamps[i] = stamp
            groups.append(_Group(np.array([i]), nm, (pos[None, :], vel[None, :], eff[None, :])))
    return JointStates(stamps, groups)


@dataclass
class Trajectory:
    """Decoded trajectory_msgs/JointTrajectory. `sizes` holds each point's lengths of positions,
    velocities, accelerations and effort; an array field is given only where every point has
    one value per joint (positions: else shape (0, k))."""

    stamp_ns: int
    joint_names: tuple[str, ...]
    time_from_start_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    accelerations: np.ndarray | None
    sizes: np.ndarray
    frame_id: str = ""


def decode_joint_trajectory(data: bytes) -> Trajectory:
    """Any trajectory_msgs/JointTrajectory, field by field (see JointTrajectoryEncoder for the
    one-step decoding of a known layout)."""
    r = CdrReader(data)
    stamp = r.time_ns()
    frame_id = r.string()
    names = tuple(r.strings())
    count = r.u32()
    t, pos, vel, acc, sizes = [], [], [], [], []
    for _ in range(count):
        pos.append(r.doubles())
        vel.append(r.doubles())
        acc.append(r.doubles())
        effort = r.doubles_at()[1]
        t.append(r.time_ns())
        sizes.append((len(pos[-1]), len(vel[-1]), len(acc[-1]), effort))
    k = len(names)
    p = np.array(pos) if pos and all(len(x) == k for x in pos) else np.empty((0, k))
    v = np.array(vel) if vel and all(len(x) == k for x in vel) else None
    a = np.array(acc) if acc and all(len(x) == k for x in acc) else None
    return Trajectory(stamp, names, np.array(t, dtype=np.int64), p, v, a,
                      np.array(sizes, dtype=np.int64).reshape(count, 4), frame_id)


def decode_diagnostic_array(data: bytes) -> list[tuple[int, str, str, str, dict[str, str]]]:
    """diagnostic_msgs/DiagnosticArray: (level, name, message, hardware_id, values) per
    status."""
    r = CdrReader(data)
    r.time_ns()
    r.string()
    out = []
    for _ in range(r.u32()):
        level = r.u8()
        name, message, hardware_id = r.string(), r.string(), r.string()
        values = {}
        for _ in range(r.u32()):
            key = r.string()
            values[key] = r.string()
        out.append((level, name, message, hardware_id, values))
    return out


def _cdr_string(s: str, pos: int) -> tuple[bytes, int]:
    """A CDR string starting at payload offset `pos` (padding first): (bytes, new offset)."""
    pad = b"\0" * padding(pos, 4)
    raw = s.encode() + b"\0"
    return pad + struct.pack("<I", len(raw)) + raw, pos + len(pad) + 4 + len(raw)


class _Names:
    """The bytes after the stamp: frame_id and the name sequence. `matches` compares them with
    a buffer, ignoring the padding (rclpy's serializer leaves junk there)."""

    def __init__(self, frame_id: str, names: Sequence[str]) -> None:
        self.bytes, self.end = _cdr_string(frame_id, 12)
        pad = b"\0" * padding(self.end, 4)
        self.bytes += pad + struct.pack("<I", len(names))
        self.end += len(pad) + 4
        for name in names:
            part, self.end = _cdr_string(name, self.end)
            self.bytes += part
        self._segments = []
        at = 12
        for chunk in [frame_id, None, *names]:
            at += padding(at, 4)
            size = 4 if chunk is None else 5 + len(chunk.encode())
            self._segments.append((at, at + size, self.bytes[at - 12:at - 12 + size]))
            at += size

    def matches(self, data: bytes) -> bool:
        if data[12:self.end] == self.bytes:
            return True
        return all(data[a:b] == seg for a, b, seg in self._segments)


_HEAD = b"\x00\x01\x00\x00"
_DURATION = np.dtype([("sec", "<i4"), ("nanosec", "<u4")])


class JointTrajectoryEncoder:
    """trajectory_msgs/JointTrajectory windows of one layout (names, number of points, with or
    without velocities and accelerations, no effort): encoded with one struct call, decoded with
    numpy gathers. A 26-point window took 340 us to build and serialize as message objects here
    and 450 us to deserialize with rclpy; 40 us to encode and 30 us to decode this way."""

    def __init__(self, names: Sequence[str], n_points: int, velocities: bool = True,
                 accelerations: bool = True, frame_id: str = "") -> None:
        self.names = tuple(names)
        if not self.names or n_points < 1:
            raise ValueError("a trajectory layout needs joint names and at least one point")
        self.n_points = n_points
        self.frame_id = frame_id
        k = len(self.names)
        self.counts = (k, k * bool(velocities), k * bool(accelerations))
        self._names = _Names(frame_id, self.names)
        mid = self._names.bytes
        layout = FixedLayout("<4siI", 12)
        layout.raw(len(mid))
        count_at: list[int] = []  # byte offsets of the u32 lengths, the point count first
        value_at: list[list[int]] = [[] for c in self.counts if c]  # of each array, per point
        time_at: list[int] = []  # of each time_from_start
        for count in (None, *(*self.counts, 0) * n_points):
            count_at.append(layout.u32())
            if count:
                filled = [len(v) for v in value_at]
                value_at[filled.index(min(filled))].append(layout.doubles(count))  # p, v, a
            if count is not None and len(count_at) % 4 == 1:  # after effort: time_from_start
                time_at.append(layout.duration())
        self._struct = layout.struct()
        self._mid = mid
        self._count_bytes = (np.array(count_at)[:, None] + np.arange(4)).ravel()
        self._expected = np.array([n_points, *((*self.counts, 0) * n_points)], "<u4")
        self._value_bytes = [(np.array(at)[:, None] + np.arange(8 * k)).ravel()
                             for at in value_at]
        self._time_bytes = (np.array(time_at)[:, None] + np.arange(8)).ravel()
        self._sizes = np.tile(np.array((*self.counts, 0), dtype=np.int64), (n_points, 1))

    @classmethod
    def layout_of(cls, tr: Trajectory) -> "JointTrajectoryEncoder | None":
        """The encoder of `tr`'s layout, or None if its points differ in shape or have effort."""
        k = len(tr.joint_names)
        if (not k or not len(tr.sizes) or tr.positions.shape[0] != len(tr.sizes)
                or tr.sizes[:, 3].any()):
            return None
        has_v, has_a = tr.velocities is not None, tr.accelerations is not None
        if (tr.sizes[:, 1:3] != (k * has_v, k * has_a)).any():
            return None
        return cls(tr.joint_names, len(tr.sizes), has_v, has_a, tr.frame_id)

    def encode(self, stamp_ns: int, times_ns: Sequence[int], positions: Sequence[Sequence[float]],
               velocities: Sequence[Sequence[float]] | None = None,
               accelerations: Sequence[Sequence[float]] | None = None) -> bytes:
        """One window: per point its time from start (ns) and its values per joint."""
        k, kv, ka = self.counts
        args: list = [_HEAD, *divmod(stamp_ns, 1_000_000_000), self._mid, self.n_points]
        for i in range(self.n_points):
            args += (k, *positions[i])
            args += (kv, *velocities[i]) if kv and velocities is not None else (0,)
            args += (ka, *accelerations[i]) if ka and accelerations is not None else (0,)
            args += (0, *divmod(int(times_ns[i]), 1_000_000_000))
        return self._struct.pack(*args)

    def decode(self, data: bytes) -> Trajectory | None:
        """The trajectory if `data` has this layout, else None (decode it generically). Bytes
        after the message (rclpy's serializer leaves some) are ignored, as CDR readers do."""
        if (len(data) < self._struct.size or data[:2] != _HEAD[:2]
                or not self._names.matches(data)):
            return None
        buf = np.frombuffer(data, np.uint8)
        if not np.array_equal(buf[self._count_bytes].view("<u4"), self._expected):
            return None
        n, k = self.n_points, len(self.names)
        arrays = [buf[at].view("<f8").reshape(n, k) for at in self._value_bytes]
        times = buf[self._time_bytes].view(_DURATION)
        sec, nsec = _I32U32.unpack_from(data, 4)
        return Trajectory(sec * 1_000_000_000 + nsec, self.names,
                          times["sec"].astype(np.int64) * 1_000_000_000 + times["nanosec"],
                          arrays[0], arrays[1] if self.counts[1] else None,
                          arrays[-1] if self.counts[2] else None, self._sizes, self.frame_id)


class JointStateEncoder:
    """Serializes sensor_msgs/JointState with fixed names and array lengths straight to CDR
    (one struct.pack): publishing these bytes costs a third of publishing a message object."""

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int, n_effort: int,
                 frame_id: str = "") -> None:
        self._names = _Names(frame_id, names)
        mid = self._names.bytes
        layout = FixedLayout("<4siI", 12)
        layout.raw(len(mid))
        self.counts = (n_position, n_velocity, n_effort)
        for count in self.counts:
            layout.u32()
            if count:
                layout.doubles(count)
        self._struct = layout.struct()
        self._head = _HEAD
        self._mid = mid

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp_ns, positions + velocities + efforts) if `data` has this layout (same names
        and lengths; trailing bytes ignored), else None (decode it generically)."""
        if len(data) < self._struct.size or not self._names.matches(data):
            return None
        fields = self._struct.unpack_from(data)
        if fields[0][:2] != self._head[:2]:
            return None
        n_p, n_v, n_e = self.counts
        p0 = 4
        if (fields[p0], fields[p0 + 1 + n_p], fields[p0 + 2 + n_p + n_v]) != (n_p, n_v, n_e):
            return None
        values = (fields[p0 + 1:p0 + 1 + n_p] + fields[p0 + 2 + n_p:p0 + 2 + n_p + n_v]
                  + fields[p0 + 3 + n_p + n_v:])
        return fields[1] * 1_000_000_000 + fields[2], values

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """`values`: positions, then velocities, then efforts (the lengths given at creation)."""
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        n_p, n_v, n_e = self.counts
        return self._struct.pack(self._head, sec, nsec, self._mid, n_p,
                                 *values[:n_p], n_v, *values[n_p:n_p + n_v], n_e,
                                 *values[n_p + n_v:])
