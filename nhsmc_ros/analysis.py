"""Offline analysis of a recording: e, e', s rebuilt from `state` and `reference`, the core's
metrics, and loop health from the stamps (latency, unanswered and late periods, stale time)."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .core import diagnostic_keys as keys
from .core.config import build_controller_settings, build_system
from .core.param_table import current_names, resolve, scenario_names
from .core.systems import SYSTEM_TYPE
from .core.controller import TrackingController
from .core.record import RunRecord
from .core.robot_state import unwrap, wheel_joints, yaw_of
from .core.references import PointsTrajectory
from .core.session import WindowClock
from .mcap_io.bag import Bag, BagError
from .mcap_io.errors import UnsupportedEncoding
from .mcap_io.integrity import Integrity
from .mcap_io.recover import open_salvaged
from .progress import Progress
from .wire.cdr import (CdrError, decode_diagnostic_array, decode_joint_states,
                       decode_odometry, unsupported_encapsulation)
from .wire.configuration import METADATA_NAME, TYPE_NAME, decode_string, parse_configuration
from .wire.readers import Drop, WindowReader


@dataclass
class Run:
    """One recorded run: its record (t = 0 at the first torque), loop health, damage, and the
    configuration it was analysed with (and where that came from)."""

    record: RunRecord
    health: dict[str, Any]
    messages: int
    integrity: Integrity
    values: dict[str, Any]
    configuration_source: str

    @property
    def system(self):
        return self.record.system


CONFIG_TOPIC_SUFFIX = "/configuration"


def recorded_configuration(bag: Bag, raw: Mapping[str, Any] | None = None
                           ) -> dict[str, dict[str, Any]]:
    """node -> {node, role, parameters} as the recording holds them: the recorder's
    `nhsmc_ros.configuration` metadata, else (a crashed or recovered recording) the last
    message of each node on a `configuration` topic."""
    found: dict[str, dict[str, Any]] = {}
    for name, data in bag.section.metadata:
        if name == METADATA_NAME:
            for text in data.values():
                config = parse_configuration(text)
                if config is not None:
                    found[config["node"]] = config
    if found or raw is None:
        return found
    for topic, stream in raw.items():
        if not topic.endswith(CONFIG_TOPIC_SUFFIX):
            continue
        for data in stream.data:
            decoded = decode_string(data)
            config = parse_configuration(decoded) if decoded is not None else None
            if config is not None:
                found[config["node"]] = config
    return found


LOOP_TOPICS = ("state", "reference", "wheel_torques")


def _namespace_of(node: str) -> str:
    return node.rstrip("/").rsplit("/", 1)[0]


def loop_namespace(path: str, topics: Iterable[str], recorded: Mapping[str, Mapping[str, Any]],
                   namespace: str | None = None) -> str:
    """The namespace ('' = none) whose state, reference and wheel_torques the recording holds:
    `namespace` if given, else the recorded controller's, else the only one; BagError naming
    them when several loops are recorded and none is chosen."""
    topics = set(topics)
    holds = sorted({t[:-len("/" + name)] for t in topics for name in LOOP_TOPICS
                    if t.endswith("/" + name)
                    and all(t[:-len(name)] + other in topics for other in LOOP_TOPICS)})
    if namespace is not None:
        ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
        if ns not in holds:
            raise BagError(f"{path} holds no loop under namespace {ns or '/'} (it holds "
                           f"{', '.join(h or '/' for h in holds) or 'none'})")
        return ns
    controllers = {_namespace_of(c["node"]) for c in recorded.values()
                   if c.get("role") == keys.CONTROLLER and "node" in c}
    mine = [ns for ns in holds if ns in controllers]
    if len(mine) == 1:
        return mine[0]
    if len(holds) > 1:
        raise BagError(f"{path} holds the loops of namespaces "
                       f"{', '.join(h or '/' for h in holds)}: choose one (--namespace)")
    return holds[0] if holds else ""


def run_configuration(recorded: Mapping[str, Mapping[str, Any]],
                      params: Mapping[str, Any] | None, namespace: str = ""
                      ) -> tuple[dict[str, Any], str]:
    """The resolved parameters to analyse a run with, and where they come from: `params`
    if given (--params), else the configuration of the controller in `namespace` in the
    recording, else the paper's file."""
    if params is not None:
        return resolve(params), "--params"
    controllers = [c for c in recorded.values() if c.get("role") == keys.CONTROLLER
                   and _namespace_of(str(c.get("node", ""))) == namespace]
    if len(controllers) == 1:
        given = current_names(controllers[0]["parameters"])  # an older recording's too
        values = resolve({k: v for k, v in given.items() if k in scenario_names()},
                         str(given.get("system.type", SYSTEM_TYPE.default)))
        values["reference_wait"] = bool(given.get("reference_wait", False))
        values["wheel_joints"] = list(given.get("wheel_joints", []))
        return values, f"recording ({controllers[0]['node']})"
    from .core.param_files import load_params_file
    from .resources import package_file

    why = "holds no" if not controllers else f"holds {len(controllers)} controllers'"
    return resolve(load_params_file(package_file("config/paper.yaml"))), \
        f"config/paper.yaml (the recording {why} configuration)"


def load_run(path: str, params: Mapping[str, Any] | None = None,
             topics: Mapping[str, str] | None = None, namespace: str | None = None) -> Run:
    """Decode a recording and rebuild the tracking signals (BagError if it cannot), with the
    configuration of `run_configuration`; the loop's topics are those of `loop_namespace`."""
    bag = open_salvaged(path)
    ns = loop_namespace(path, bag.topics, recorded_configuration(bag), namespace)
    names = {"state": f"{ns}/state", "reference": f"{ns}/reference",
             "torque": f"{ns}/wheel_torques", "slip": f"{ns}/slip",
             "truth": f"{ns}/ground_truth", "joints": f"{ns}/joint_states",
             "odom": f"{ns}/odom", **(topics or {})}
    robot = names["state"] not in bag.topics and all(
        names[k] in bag.topics for k in ("truth", "joints"))
    """A robot-shaped plant's recording: the truth from ground_truth and joint_states."""
    if robot:
        names["state"] = names["truth"]
    missing = [t for t in (names["state"], names["reference"], names["torque"])
               if t not in bag.topics]
    if missing:
        raise BagError(f"{path} has no {', '.join(missing)} (topics: {sorted(bag.topics)})"
                       + _damage_note(bag.integrity))
    progress = Progress(f"reading {path}")
    wanted = [names["state"], names["reference"], names["torque"], "/diagnostics",
              *([names["slip"]] if names["slip"] in bag.topics else []),
              *([names["joints"]] + ([names["odom"]] if names["odom"] in bag.topics else [])
                if robot else []),
              *(t for t in bag.topics if t.endswith(CONFIG_TOPIC_SUFFIX)
                and bag.topics[t] == TYPE_NAME)]
    with bag:
        raw = bag.read(wanted, progress)
    progress.close()
    values, source = run_configuration(recorded_configuration(bag, raw), params, ns)
    system = build_system(values)
    controller = TrackingController(system, build_controller_settings(values, system))
    states_raw, refs_raw, torques_raw = (raw[names[k]] for k in ("state", "reference", "torque"))
    if not len(states_raw) or not len(refs_raw) or not len(torques_raw):
        raise BagError(f"{path}: state, reference or torque stream is empty"
                       + _damage_note(bag.integrity))
    integrity = bag.integrity
    for key, stream in (("state", states_raw), ("reference", refs_raw), ("torque", torques_raw)):
        encoding = unsupported_encapsulation(stream.data)
        if encoding is not None:
            raise UnsupportedEncoding(f"{path}: {names[key]} is {encoding}, which nhsmc does "
                                      "not decode (it reads the little-endian CDR that ROS 2 "
                                      "middlewares write): convert the recording first")
    torques = decode_joint_states(torques_raw.data)
    st_log, tq_log = states_raw.log_ns, torques_raw.log_ns
    actuators = wheel_joints({"wheel_joints": values.get("wheel_joints", [])}, system)
    tau = torques.matrix("effort", actuators)
    q_odom = None
    if robot:
        truth = _RobotStates(raw, names, system, actuators, integrity)
        stamps, q, qd, q_odom = truth.stamp_ns, truth.q, truth.qd, truth.q_odom
    else:
        states = decode_joint_states(states_raw.data)
        stamps = states.stamp_ns
        q = states.matrix("position", system.coordinate_names)
        qd = states.matrix("velocity", system.coordinate_names)
        _match_names(path, names["state"], states, system.coordinate_names, system.name)
    _match_names(path, names["torque"], torques, actuators, system.name)
    valid = _usable(integrity, names["state"], stamps, st_log, np.hstack([q, qd]))
    valid &= newer_than_before(stamps, valid)
    tq_valid = _usable(integrity, names["torque"], torques.stamp_ns, tq_log, tau)
    tq_valid &= newer_than_before(torques.stamp_ns, tq_valid)
    if not tq_valid.any():
        raise BagError(f"{path}: no valid torque message" + _damage_note(integrity))
    start_ns = int(torques.stamp_ns[tq_valid][0])

    trajectories = []
    windows = WindowClock(take_stamps=values.get("reference_wait", False))
    reader = WindowReader(system.output_names)
    for log_ns, data in zip(refs_raw.log_ns.tolist(), refs_raw.data):
        window = reader.read(data)
        if isinstance(window, Drop):
            integrity.lose(names["reference"], 1, log_ns, log_ns)
            integrity.problem(f"{names['reference']}: a message is not a trajectory of "
                              f"{list(system.output_names)} ({window.reason})")
            continue
        times = windows.times(window.stamp_ns, window.time_from_start_ns, log_ns)
        try:
            traj = PointsTrajectory(times, window.positions, window.velocities,
                                    window.accelerations)
        except ValueError as exc:
            integrity.lose(names["reference"], 1, log_ns, log_ns)
            integrity.problem(f"{names['reference']}: a trajectory is unusable ({exc})")
            continue
        trajectories.append((log_ns, traj))
    if not trajectories:
        raise BagError(f"{path}: no usable reference message" + _damage_note(integrity))
    ref_log = np.array([lt for lt, _ in trajectories], dtype=np.int64)

    end_ns = int(torques.stamp_ns[tq_valid].max())
    sel = valid & (stamps >= start_ns) & (stamps <= end_ns)
    t_ctrl = (stamps - windows.origin_ns) * 1e-9
    starts = np.array([tr.t[0] for _, tr in trajectories])
    ends = np.array([tr.t[-1] for _, tr in trajectories])
    which = (stamped_windows(starts, ends, t_ctrl) if windows.take_stamps
             else covering_windows(ref_log, starts, ends, st_log, t_ctrl))
    sel &= which >= 0
    idx_states = np.flatnonzero(sel)
    if not len(idx_states):
        raise BagError(f"{path}: no tracking sample (no valid state between the first and the "
                       "last torque that a reference covers)" + _damage_note(integrity))
    zd, zd_dot = reference_samples([tr for _, tr in trajectories], which[idx_states],
                                   t_ctrl[idx_states], system.p)
    e, e_dot, s = (x.T for x in controller.batch.sliding(q[idx_states].T, qd[idx_states].T,
                                                          zd.T, zd_dot.T))
    t = (stamps[idx_states] - start_ns) * 1e-9
    t_tau = (torques.stamp_ns[tq_valid] - start_ns) * 1e-9
    covered = valid & (which >= 0)
    first_state = int(stamps[covered].min()) if covered.any() else start_ns
    answered = stamps[sel]
    if robot:  # the controller answers joint_states; the truth is sampled at odom's rate
        answered = truth.loop_stamps[(truth.loop_stamps >= max(first_state, start_ns))
                                     & (truth.loop_stamps <= end_ns)]
    health = loop_health(answered, torques.stamp_ns[tq_valid], tq_log[tq_valid],
                         tau[tq_valid], first_state, start_ns)
    health.update(plant_timing(raw.get("/diagnostics"), integrity, ns))
    slip, slip_names = _slip_at(raw.get(names["slip"]), stamps[idx_states],
                                system.actuator_names)
    record = RunRecord(system, t, q[idx_states], qd[idx_states], zd, zd_dot, e, e_dot, s,
                       t_tau, tau[tq_valid], slip=slip, slip_names=slip_names,
                       q_odom=None if q_odom is None else q_odom[idx_states])
    return Run(record, health, len(states_raw) + len(refs_raw) + len(torques_raw), integrity,
               values, source)


def reference_samples(windows: Sequence[PointsTrajectory], which: np.ndarray, t: np.ndarray,
                      p: int) -> tuple[np.ndarray, np.ndarray]:
    """z_d and z_d' (N, p) of each sample from its window `which` at its time t."""
    zd, zd_dot = np.empty((len(t), p)), np.empty((len(t), p))
    order = np.argsort(which, kind="stable")
    bounds = np.flatnonzero(np.diff(which[order])) + 1
    for rows in np.split(order, bounds) if len(order) else ():
        zd[rows], zd_dot[rows] = windows[int(which[rows[0]])].samples(t[rows])
    return zd, zd_dot


def covering_windows(ref_log: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                     state_log: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per state, the reference window it is compared with (-1: none): the last one recorded
    before it, as the controller takes the newest; if that one does not reach back to the
    state's time t, the newest earlier one that does, else the first later one (the recorder
    may receive a window and a state in another order than the controller did: under load,
    and with log times on a simulated clock that moves in steps of its period). A state past
    the end of its window came after the reference stopped (the controller was then on zero
    torque): none, unless the window is a setpoint (one point, held)."""
    which = np.searchsorted(ref_log, state_log, side="right") - 1
    setpoint = starts == ends

    def covers(w: int, tt: float) -> bool:
        return bool(starts[w] <= tt and (tt <= ends[w] or setpoint[w]))

    at = np.maximum(which, 0)
    early = (which >= 0) & (t < starts[at])
    which[(which >= 0) & ~early & (t > ends[at]) & ~setpoint[at]] = -1
    for i in np.flatnonzero(early).tolist():
        w = int(which[i])
        near = [*range(w - 1, max(w - SEARCH_WINDOWS, 0) - 1, -1),
                *range(w + 1, min(w + SEARCH_WINDOWS, len(starts)))]
        which[i] = next((j for j in near if covers(j, t[i])), -1)
    return which


def stamped_windows(starts: np.ndarray, ends: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per state, the window it is compared with when the controller waits for the window
    covering each state's stamp (reference_wait, as in lockstep): the newest that has started
    by t and covers it (-1: none), by the stamps alone. Receive times say nothing there: a
    recorder behind its reliable writers logs a backlog of seconds at one time."""
    order = np.argsort(starts, kind="stable")
    at = np.searchsorted(starts[order], t, side="right") - 1
    which = np.where(at >= 0, order[np.maximum(at, 0)], -1)
    setpoint = starts == ends
    late = (which >= 0) & (t > ends[np.maximum(which, 0)]) & ~setpoint[np.maximum(which, 0)]
    which[late] = -1
    return which


SEARCH_WINDOWS = 50
"""How many windows before and after the recorded order `covering_windows` looks through."""


def _slip_at(stream: Any, stamps: np.ndarray, actuators: Sequence[str]
             ) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """The plant's recorded slip (a MuJoCo plant's `slip`) at the state stamps (NaN where a
    sample is missing), or None without one."""
    if stream is None or not len(stream):
        return None, ()
    names = ("lateral", *actuators)
    decoded = decode_joint_states(stream.data)
    row, hit = first_at(decoded.stamp_ns, stamps)
    out = decoded.matrix("velocity", names)[row]
    out[~hit] = np.nan
    return out, names


def first_at(stamps: np.ndarray, wanted: np.ndarray, by: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """For each wanted stamp, the index of the first message carrying it (first by `by`, e.g.
    receive time, else in order) and whether there is one (False: the index is meaningless)."""
    if not len(stamps):
        return np.zeros(len(wanted), dtype=int), np.zeros(len(wanted), dtype=bool)
    order = np.lexsort((np.arange(len(stamps)) if by is None else by, stamps))
    unique, first = np.unique(stamps[order], return_index=True)
    at = np.clip(np.searchsorted(unique, wanted), 0, len(unique) - 1)
    return order[first][at], unique[at] == wanted


def _damage_note(integrity: Integrity) -> str:
    return "" if integrity.whole else f" (the file is damaged: {integrity.describe()})"


class _RobotStates:
    """The truth of a robot-shaped plant's recording (plant_node interface robot) at each
    ground_truth stamp: its pose and twist, with the wheel angles and rates of the
    joint_states message of the same stamp; and the pose the odometry gave at that stamp
    (`q_odom`, the state the controller believed, NaN where no odom shares the stamp)."""

    def __init__(self, raw: Mapping[str, Any], names: Mapping[str, str],
                 system: Any, actuators: Sequence[str], integrity: Integrity) -> None:
        truth = _odometry(raw[names["truth"]].data)
        self.stamp_ns = truth[0]
        joints = decode_joint_states(raw[names["joints"]].data)
        pos, vel = (joints.matrix(f, actuators) for f in ("position", "velocity"))
        order = np.argsort(joints.stamp_ns, kind="stable")
        k = order[np.minimum(np.searchsorted(joints.stamp_ns[order], self.stamp_ns),
                             len(order) - 1)]
        paired = joints.stamp_ns[k] == self.stamp_ns
        self.loop_stamps = np.unique(joints.stamp_ns[joints.stamp_ns >= 0])
        """The stamps of the states the controller answered (joint_states)."""
        self.q, self.qd = _robot_q(system, truth[1], pos[k], vel[k], paired)
        self.q_odom: np.ndarray | None = None
        if names["odom"] in raw:
            odom = _odometry(raw[names["odom"]].data)
            j = np.minimum(np.searchsorted(odom[0], self.stamp_ns), len(odom[0]) - 1)
            same = odom[0][j] == self.stamp_ns
            self.q_odom = _robot_q(system, odom[1][j], pos[k], vel[k], paired & same)[0]
        if (~paired).any():
            integrity.problem(f"{int((~paired).sum())} {names['truth']} message(s) have no "
                              f"{names['joints']} message of their stamp")


def _odometry(buffers: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and (x, y, yaw unwrapped, v, omega) of nav_msgs/Odometry messages in log order
    (stamp -1 and NaN where one does not decode)."""
    stamps = np.full(len(buffers), -1, dtype=np.int64)
    rows = np.full((len(buffers), 5), np.nan)
    yaw = None
    for i, data in enumerate(buffers):
        try:
            stamp, _, _, v = decode_odometry(data)
        except (CdrError, UnicodeDecodeError):
            continue
        yaw = unwrap(yaw_of(*v[2:6]), yaw)
        stamps[i], rows[i] = stamp, (v[0], v[1], yaw, v[6], v[7])
    return stamps, rows


def _robot_q(system: Any, pose_twist: np.ndarray, pos: np.ndarray, vel: np.ndarray,
             usable: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.full((len(pose_twist), system.n), np.nan)
    qd = np.full_like(q, np.nan)
    for i in np.flatnonzero(usable & np.isfinite(pose_twist).all(axis=1)):
        x, y, yaw, v, w = pose_twist[i]
        q[i], qd[i] = system.from_robot((x, y, yaw), (v, w), pos[i], vel[i])
    return q, qd


def _match_names(path: str, topic: str, stream: Any, wanted: Any, system: str) -> None:
    """BagError when no decoded message of `topic` carries the system's joint names."""
    decoded = [g for g in stream.groups if len(g.rows)]
    if decoded and not any(set(wanted) <= set(g.names) for g in decoded):
        raise BagError(f"{path}: {topic} carries joints {list(decoded[0].names)}, not the "
                       f"{list(wanted)} of system {system!r}: give the run's parameters "
                       "(--params)")


def newer_than_before(stamps: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """Messages stamped later than every usable one received before them: one sample per
    stamp, the first. A state sent again (a lockstep resend, the first state repeated while
    the plant holds) is no new sample; nor is a torque answering no state of the stream (the
    SMC's zero at deactivation carries its clock: in lockstep the last /clock, the stamp of an
    answered state or older)."""
    s = np.where(usable, stamps, -1)
    before = np.maximum.accumulate(np.concatenate([[-1], s[:-1]])) if len(s) else s
    return stamps > before


def _usable(integrity: Integrity, topic: str, stamps: np.ndarray, log: np.ndarray,
            values: np.ndarray) -> np.ndarray:
    """Messages that decoded, with every wanted joint and finite values; the rest are lost."""
    decoded = stamps >= 0
    complete = decoded & np.all(np.isfinite(values), axis=1)
    for mask, why in ((~decoded, "do not decode as sensor_msgs/JointState"),
                      (decoded & ~complete, "lack a joint or carry a non-finite value")):
        if mask.any():
            integrity.problem(f"{int(mask.sum())} {topic} message(s) {why}")
            integrity.lose(topic, int(mask.sum()), int(log[mask].min()), int(log[mask].max()))
    return complete


def plant_timing(diagnostics: Any, integrity: Integrity, namespace: str = "") -> dict[str, Any]:
    """The plant's own count of control periods whose state was answered before its next
    tick, and its stamp-to-arrival latency of those answers (its last /diagnostics), where it
    was recorded; the scheduling the plant's and the controller's processes had
    (`plant_realtime`, `controller_realtime`). Only the nodes in `namespace` count (by the
    status's hardware_id, the node's full name; one without one counts too)."""
    last: dict[str, str] = {}
    realtime: dict[str, str] = {}
    for log_ns, data in (zip(diagnostics.log_ns.tolist(), diagnostics.data)
                         if diagnostics is not None else []):
        try:
            statuses = decode_diagnostic_array(data)
        except (CdrError, UnicodeDecodeError, struct.error):
            integrity.problem("a /diagnostics message does not decode")
            integrity.lose("/diagnostics", 1, log_ns, log_ns)
            continue
        for _, name, _, hardware_id, values in statuses:
            if hardware_id and _namespace_of(hardware_id) != namespace:
                continue
            plant = values.get(keys.ROLE) == keys.PLANT or (
                keys.ROLE not in values and name.split(":")[0] == "plant_node")  # before 0.5
            if plant and keys.PERIODS in values:
                last = values
            if keys.REALTIME in values and values.get(keys.ROLE) in (keys.PLANT,
                                                                     keys.CONTROLLER):
                realtime[f"{values[keys.ROLE]}_realtime"] = values[keys.REALTIME]
    try:
        periods, in_time = int(last[keys.PERIODS]), int(last[keys.ANSWERED_IN_TIME])
    except (KeyError, ValueError):
        return dict(realtime)
    out: dict[str, Any] = {**realtime, "plant_periods": periods,
                           "plant_on_time_share": in_time / periods if periods else None}
    for key in keys.LATENCY_KEYS:
        if key in last:
            out[f"plant_{key}"] = float(last[key])
    return out


def answer_latency(state_stamps: np.ndarray, torque_stamps: np.ndarray,
                   torque_log: np.ndarray) -> np.ndarray:
    """Per state: the receive time of the first torque answering it (same stamp) minus its
    stamp, in s; NaN where no torque answers it."""
    row, hit = first_at(torque_stamps, state_stamps, torque_log)
    out = np.full(len(state_stamps), np.nan)
    out[hit] = (torque_log[row[hit]] - state_stamps[hit]) * 1e-9
    return out


INTERRUPTION_PERIODS = 20
"""A gap of more than this many state periods without a state or without a torque is an
interruption of the loop (a stalled process): the tracking figures then include its effect."""


def interruptions(streams: Sequence[np.ndarray], longer_than_s: float,
                  extra: Sequence[tuple[int, int]] = ()) -> list[tuple[int, int]]:
    """The spans (start, end in ns) in which some stream (sorted times, ns) has a gap longer
    than `longer_than_s`, and the `extra` spans, overlapping ones merged: a stalled plant
    leaves a gap in the states and in the torques answering them, one interruption."""
    spans = sorted([(int(times[i]), int(times[i + 1])) for times in streams
                    for i in np.flatnonzero(np.diff(times) * 1e-9 > longer_than_s)]
                   + [(int(a), int(b)) for a, b in extra])
    merged: list[tuple[int, int]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def loop_health(state_stamps: np.ndarray, torque_stamps: np.ndarray, torque_log: np.ndarray,
                tau: np.ndarray, first_state_ns: int | None = None, origin_ns: int = 0
                ) -> dict[str, Any]:
    """Latency (torque receive time - the state stamp it answers), unanswered and late periods,
    the time spent on zero torque (stale input) or without any torque, and interruptions: a
    gap in the state stamps or in the stamps the torques answer (the stamps, not the
    recorder's receive times, so a slow recorder is not taken for a stalled loop), and a start
    in which the first state a reference covered (`first_state_ns`) was answered, or a later
    one first, more than INTERRUPTION_PERIODS late (a controller that stalled at its start).
    `interruption_spans_s`: each one's [start, end] on the run's time axis (0 = `origin_ns`,
    the first torque's stamp)."""
    period = float(np.median(np.diff(state_stamps))) * 1e-9 if len(state_stamps) > 2 else 0.0
    latency = answer_latency(state_stamps, torque_stamps, torque_log)
    answered = ~np.isnan(latency)
    lat_ans = latency[answered]
    zero = np.all(tau == 0.0, axis=1)
    gaps = np.diff(torque_log) * 1e-9 if len(torque_log) > 1 else np.zeros(0)
    big = gaps[gaps > 3.0 * period] if period > 0 else np.zeros(0)
    state_gaps = np.diff(state_stamps) * 1e-9 if len(state_stamps) > 1 else np.zeros(0)
    late = INTERRUPTION_PERIODS * period
    start = first_state_ns if first_state_ns is not None else (
        int(state_stamps[0]) if len(state_stamps) else 0)
    first_answer = start
    if len(state_stamps) and len(lat_ans):
        at = int(np.flatnonzero(answered)[0])
        first_answer = max(int(state_stamps[at]), int(state_stamps[at] + latency[at] * 1e9))
    extra = [(start, first_answer)] if period > 0 and (first_answer - start) * 1e-9 > late \
        else []
    spans = interruptions([state_stamps, np.sort(torque_stamps)], late, extra) \
        if period > 0 else []
    stalls = [(b - a) * 1e-9 for a, b in spans]
    zero_time = float(np.sum(np.diff(torque_log)[zero[:-1]]) * 1e-9) if len(torque_log) > 1 \
        else 0.0
    return {
        "state_period_s": period,
        "states": int(len(state_stamps)),
        "torques": int(len(torque_stamps)),
        "answered_share": float(answered.mean()) if len(answered) else 0.0,
        "on_time_share": float((lat_ans <= period).sum() / len(state_stamps))
        if len(state_stamps) and period > 0 else 0.0,
        "unanswered_states": int((~answered).sum()),
        "late_torques": int((lat_ans > period).sum()) if period > 0 else 0,
        "latency_p50_ms": _pct(lat_ans, 50),
        "latency_p99_ms": _pct(lat_ans, 99),
        "latency_max_ms": float(lat_ans.max() * 1e3) if len(lat_ans) else None,
        "zero_torque_s": zero_time,
        "torque_gap_s": float(big.sum()),
        "max_torque_gap_s": float(gaps.max()) if len(gaps) else 0.0,
        "max_state_gap_s": float(state_gaps.max()) if len(state_gaps) else 0.0,
        "interruptions": len(stalls),
        "longest_interruption_s": max(stalls, default=0.0),
        "interruption_spans_s": [[(a - origin_ns) * 1e-9, (b - origin_ns) * 1e-9]
                                 for a, b in spans],
    }


ON_TIME_WARN = 0.95
"""The on-time share below which a run's loop is said to be degraded (plant_node's
on_time_warn default); its p99 latency must stay within one period."""


def degradation(health: Mapping[str, Any]) -> str | None:
    """One line when the loop's on-time share or p99 latency was past the thresholds, with the
    figure and the advice (None: within them, or a loop not on real time, as in lockstep).
    Judged on the plant's own figures, where the torques act: the recorder's (its receive
    times) include its own lateness, and it runs at normal priority."""
    period = health.get("state_period_s") or 0.0
    if not health.get("plant_periods"):
        return None  # no plant figures, or lockstep / simulated time: time waits for answers
    share, p99 = health.get("plant_on_time_share"), health.get("plant_latency_p99_ms")
    problems = []
    if share is not None and share < ON_TIME_WARN:
        problems.append(f"{share:.1%} of the periods answered in time (< {ON_TIME_WARN:.0%})")
    if p99 is not None and period > 0 and p99 * 1e-3 > period:
        problems.append(f"p99 latency {p99:.2f} ms (> one period, {period * 1e3:.3g} ms)")
    if not problems:
        return None
    said = {k: health[k] for k in ("plant_realtime", "controller_realtime") if k in health}
    normal = [k.split("_")[0] for k, v in said.items() if not v.startswith("SCHED_FIFO")]
    if normal:
        advice = (f"the {' and the '.join(normal)} ran at normal priority: give them real-time "
                  "priority (thread_priority, permitted by `ulimit -r 99` or a realtime group "
                  "in /etc/security/limits.conf; README, Real-time), or lower the rate")
    elif said:
        advice = ("the loop already ran at real-time priority: lower the rate or the load on "
                  "this computer")
    else:
        advice = "give the loop real-time priority (thread_priority) or lower the rate"
    return f"the loop kept time poorly at the plant: {'; '.join(problems)}; {advice}"


def _pct(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q) * 1e3) if len(values) else None


def run_metrics(run: Run, threshold: float | None = None, settle_s: float | None = None
                ) -> dict[str, Any]:
    """The core's metric object for a recorded run (its metric window from the run's
    configuration unless given), plus loop health, damage and the configuration's source."""
    metrics = run.record.metrics(
        run.values["metrics.threshold"] if threshold is None else threshold,
        run.values["metrics.settle_s"] if settle_s is None else settle_s,
        run.values["metrics.slip_tolerance"])
    metrics["loop"] = run.health
    metrics["damage"] = run.integrity.as_dict()
    metrics["configuration"] = run.configuration_source
    return metrics
