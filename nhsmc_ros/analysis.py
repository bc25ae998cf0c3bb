"""Offline analysis of a recording: e, e', s rebuilt from `state` and `reference`, the core's
metrics, and loop health from the stamps (latency, unanswered and late periods, stale time)."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .core import diagnostic_keys as keys
from .core.config import build_controller_settings, build_system
from .core.param_table import current_names, resolve, scenario_names
from .core.systems import SYSTEM_TYPE
from .core.controller import TrackingController
from .core.record import RunMetrics, RunRecord
from .core.robot_state import unwrap, wheel_joints, yaw_of
from .core.references import PointsTrajectory, window_samples
from .core.session import WindowClock
from .mcap_io.bag import BagError, TopicData
from .mcap_io.errors import TruncatedBag, UnsupportedEncoding
from .mcap_io.integrity import Integrity
from .mcap_io.recording import Streams, Whole, label, recording_files
from .mcap_io.stream import NotWhole
from .progress import Progress
from .wire.cdr import (CdrError, decode_diagnostic_array, decode_joint_states,
                       decode_odometry, unsupported_encapsulation)
from .wire.configuration import METADATA_NAME, TYPE_NAME, decode_string, parse_configuration
from .wire.readers import Drop, WindowReader


@dataclass
class Run:
    """One recorded run: its metric object, loop health, damage, the configuration it was
    analysed with (and where that came from), and its record (t = 0 at the first torque) when
    its series were kept."""

    record: RunRecord | None
    health: dict[str, Any]
    messages: int
    integrity: Integrity
    values: dict[str, Any]
    configuration_source: str
    system: Any
    metrics: dict[str, Any]
    streamed: bool = False
    """Read chunk by chunk in bounded memory (else whole, in memory)."""


CONFIG_TOPIC_SUFFIX = "/configuration"


def recorded_configuration(metadata: Iterable[tuple[str, Mapping[str, str]]],
                           raw: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """node -> {node, role, parameters} as the recording holds them: the recorder's
    `nhsmc_ros.configuration` metadata, else (a crashed or recovered recording) the last
    message of each node on a `configuration` topic."""
    found: dict[str, dict[str, Any]] = {}
    for name, data in metadata:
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


class _Unstreamable(Exception):
    """The recording is analysed whole (in memory): a file `ChunkStream` cannot show to be
    whole, a robot-shaped recording, or one whose order streaming cannot follow."""


@dataclass
class _Prepared:
    ns: str
    names: dict[str, str]
    robot: bool
    wanted: list[str]


def _prepare(path: str, topics: Mapping[str, str], metadata: Sequence[Any],
             given: Mapping[str, str] | None, namespace: str | None,
             integrity: Integrity) -> _Prepared:
    ns = loop_namespace(path, topics, recorded_configuration(metadata), namespace)
    names = {"state": f"{ns}/state", "reference": f"{ns}/reference",
             "torque": f"{ns}/wheel_torques", "slip": f"{ns}/slip",
             "truth": f"{ns}/ground_truth", "joints": f"{ns}/joint_states",
             "odom": f"{ns}/odom", **(given or {})}
    robot = names["state"] not in topics and all(names[k] in topics for k in ("truth", "joints"))
    """A robot-shaped plant's recording: the truth from ground_truth and joint_states."""
    if robot:
        names["state"] = names["truth"]
    missing = [t for t in (names["state"], names["reference"], names["torque"])
               if t not in topics]
    if missing:
        raise BagError(f"{path} has no {', '.join(missing)} (topics: {sorted(topics)})"
                       + _damage_note(integrity))
    wanted = [names["state"], names["reference"], names["torque"], "/diagnostics",
              *([names["slip"]] if names["slip"] in topics else []),
              *([names["joints"]] + ([names["odom"]] if names["odom"] in topics else [])
                if robot else []),
              *(t for t in topics if t.endswith(CONFIG_TOPIC_SUFFIX)
                and topics[t] == TYPE_NAME)]
    return _Prepared(ns, names, robot, wanted)


class Sink:
    """Receives a run's time series piece by piece (`load_run`): each piece a RunRecord of
    consecutive tracking samples and the torques received with them."""

    def add(self, piece: RunRecord) -> None:
        raise NotImplementedError

    def restart(self) -> None:
        """Forget what was received: the recording is read again, whole."""
        raise NotImplementedError


def load_run(path: str | Sequence[str], params: Mapping[str, Any] | None = None,
             topics: Mapping[str, str] | None = None, namespace: str | None = None,
             series: bool = True, sinks: Sequence[Sink] = (), stream: bool = True) -> Run:
    """Decode a recording (one file, or the files or folder of a split one: `recording_files`)
    and rebuild the tracking signals (BagError if it cannot), with the configuration of
    `run_configuration`; the loop's topics are those of `loop_namespace`.

    A whole recording is read chunk by chunk and analysed as it goes, in bounded memory
    (README, "Long recordings"); any other is read whole, with the same computation.
    `series` keeps the run's time series in `Run.record`; each of `sinks` receives them piece
    by piece. `stream` False reads even a whole recording whole."""
    files = recording_files(path)
    name = label(files)
    progress = Progress(f"reading {name}")
    try:
        if stream:
            return _streamed(files, name, params, topics, namespace, series, sinks, progress)
    except _Unstreamable:
        for sink in sinks:
            sink.restart()
    finally:
        progress.close()
    progress = Progress(f"reading {name}")
    whole = Whole(files)
    try:
        prep = _prepare(name, whole.topics, whole.metadata, topics, namespace,
                        whole.integrity)
        raw = whole.read(prep.wanted, progress)
    finally:
        whole.close()
        progress.close()
    values, source = run_configuration(recorded_configuration(whole.metadata, raw), params,
                                       prep.ns)
    run = _Analysis(name, prep, values, whole.integrity, series, sinks, streaming=False)
    run.add(raw)
    return run.finish(source)


def _streamed(files: Sequence[Path], name: str, params: Mapping[str, Any] | None,
              topics: Mapping[str, str] | None, namespace: str | None, series: bool,
              sinks: Sequence[Sink], progress: Progress) -> Run:
    try:
        stream = Streams(files)
    except (NotWhole, TruncatedBag):
        raise _Unstreamable from None
    with stream:
        prep = _prepare(name, stream.topics, stream.metadata, topics, namespace, Integrity())
        if prep.robot:
            raise _Unstreamable
        try:
            recorded = recorded_configuration(stream.metadata)
            if params is None and not recorded:  # a crashed or rewritten recording's topics
                recorded = recorded_configuration((), stream.topic_messages(
                    [t for t in prep.wanted if t.endswith(CONFIG_TOPIC_SUFFIX)]))
            values, source = run_configuration(recorded, params, prep.ns)
            run = _Analysis(name, prep, values, Integrity(), series, sinks, streaming=True)
            for batch in stream.batches(prep.wanted, progress):
                run.add(batch)
        except NotWhole:
            raise _Unstreamable from None
        return run.finish(source)


SLIP_HORIZON_NS = 1_000_000_000
"""A state's slip sample is taken as missing once slip samples 1 s newer have arrived."""


class _Column:
    """A growing 1-D array."""

    def __init__(self, dtype: Any) -> None:
        self._data = np.zeros(64, dtype)
        self.n = 0

    def extend(self, values: Any) -> None:
        values = np.asarray(values, self._data.dtype)
        need = self.n + len(values)
        if need > len(self._data):
            grown = np.zeros(max(need, 2 * len(self._data)), self._data.dtype)
            grown[:self.n] = self._data[:self.n]
            self._data = grown
        self._data[self.n:need] = values
        self.n = need

    @property
    def values(self) -> np.ndarray:
        return self._data[:self.n]


def _cat(parts: list[np.ndarray], empty: np.ndarray) -> np.ndarray:
    return np.concatenate(parts) if parts else empty


class _Analysis:
    """The tracking signals, metrics and loop health of one recorded run, from batches of its
    messages in log-time order (one batch: the whole recording). A state is done once nothing
    still to come can change what it is compared with: the reference window (SEARCH_WINDOWS
    later windows, or with reference_wait one that starts after it), the torque answering it
    (a torque of a later stamp has arrived: valid stamps only grow) and its slip sample (one
    SLIP_HORIZON_NS newer has arrived). What streaming cannot follow (a window that starts
    before a state already done, a slip sample for one) is `_Unstreamable`."""

    def __init__(self, path: str, prep: _Prepared, values: dict[str, Any],
                 integrity: Integrity, series: bool, sinks: Sequence[Sink],
                 streaming: bool) -> None:
        self.path, self.prep, self.values, self.integrity = path, prep, values, integrity
        self.system = system = build_system(values)
        self.controller = TrackingController(system, build_controller_settings(values, system))
        self.actuators = wheel_joints({"wheel_joints": values.get("wheel_joints", [])}, system)
        names = prep.names
        self.slip_names = ("lateral", *system.actuator_names)
        self.metrics = RunMetrics(system, values["metrics.threshold"], values["metrics.settle_s"],
                                  values["metrics.slip_tolerance"], self.slip_names,
                                  prep.robot and names["odom"] in prep.wanted)
        self.series, self.sinks, self.streaming = series, sinks, streaming
        self.windows = WindowClock(take_stamps=values.get("reference_wait", False))
        self.reader = WindowReader(system.output_names)
        self.counts = {"state": 0, "reference": 0, "torque": 0}
        self.decoded: dict[str, list[Any]] = {"state": [None, False], "torque": [None, False]}
        """Per stream: the joint names of its first decoded message, and whether a decoded
        message carries the system's."""
        self.bad: dict[tuple[str, str], int] = {}
        self.ref_problems: list[str] = []
        self.early = Integrity()  # a robot recording's pairing problem, said first
        self.carry = {"state": -1, "torque": -1}
        self.pending: list[tuple[np.ndarray, ...]] = []
        self.ref_log, self.starts, self.ends = (_Column(np.int64), _Column(float),
                                                _Column(float))
        self.trajs: dict[int, PointsTrajectory] = {}
        self.start_ns: int | None = None
        self.last_torque = -1
        self.join: list[tuple[np.ndarray, np.ndarray]] = []
        self.h_state, self.h_latency = _Column(np.int64), _Column(float)
        self.h_tstamp, self.h_tlog = _Column(np.int64), _Column(np.int64)
        self.zero_ns = 0
        self.prev_torque: tuple[int, bool] | None = None
        self.first_state: int | None = None
        self._chosen = 0  # the newest window a done state was compared with
        self.done_t = -np.inf
        self.slip_parts: list[tuple[np.ndarray, np.ndarray]] = []
        self.slip_seen = 0
        self.slip_max = -1
        self.slip_done = -1
        self.timing = PlantTiming(prep.ns)
        self.torque_piece: list[tuple[np.ndarray, np.ndarray]] = []
        self.kept: list[RunRecord] = []
        self.robot: _RobotStates | None = None
        self.tracked = 0

    # -- decoding ---------------------------------------------------------------------------
    def add(self, batch: Mapping[str, Any]) -> None:
        names, empty = self.prep.names, TopicData(np.zeros(0, np.int64), np.zeros(0, np.int64), [])
        streams = {key: batch.get(names[key], empty) for key in self.counts}
        for key, stream in streams.items():
            self.counts[key] += len(stream)
            encoding = unsupported_encapsulation(stream.data)
            if encoding is not None:
                raise UnsupportedEncoding(f"{self.path}: {names[key]} is {encoding}, which nhsmc "
                                          "does not decode (it reads the little-endian CDR that "
                                          "ROS 2 middlewares write): convert the recording first")
        self._torques(streams["torque"])
        if self.prep.robot:
            if self.robot is not None:
                raise _Unstreamable  # a robot-shaped recording is analysed in one batch
            self.robot = _RobotStates(batch, names, self.system, self.actuators, self.early)
            r = self.robot
            self._states(streams["state"], r.stamp_ns, r.q, r.qd, r.q_odom)
        else:
            states = decode_joint_states(streams["state"].data)
            coords = self.system.coordinate_names
            self._seen("state", states, coords)
            self._states(streams["state"], states.stamp_ns, states.matrix("position", coords),
                         states.matrix("velocity", coords), None)
        self._references(streams["reference"])
        if names["slip"] in batch:
            self._slips(batch[names["slip"]])
        self.timing.add(batch.get("/diagnostics"))
        if self.streaming:
            self._finish_states(final=False)

    def _seen(self, key: str, stream: Any, wanted: Sequence[str]) -> None:
        for g in stream.groups:
            if len(g.rows):
                if self.decoded[key][0] is None:
                    self.decoded[key][0] = list(g.names)
                self.decoded[key][1] |= set(wanted) <= set(g.names)

    def _usable(self, topic: str, stamps: np.ndarray, log: np.ndarray, values: np.ndarray
                ) -> np.ndarray:
        """Messages that decoded, with every wanted joint and finite values; the rest are
        lost (said in `finish`)."""
        decoded = stamps >= 0
        complete = decoded & np.all(np.isfinite(values), axis=1)
        for mask, why in ((~decoded, DECODE_WHY), (decoded & ~complete, INCOMPLETE_WHY)):
            if mask.any():
                self.bad[topic, why] = self.bad.get((topic, why), 0) + int(mask.sum())
                self.integrity.lose(topic, int(mask.sum()), int(log[mask].min()),
                                    int(log[mask].max()))
        return complete

    def _newer(self, key: str, stamps: np.ndarray, usable: np.ndarray) -> np.ndarray:
        """`usable` and `newer_than_before`, the newest usable stamp carried over batches."""
        valid = usable & newer_than_before(stamps, usable, self.carry[key])
        if usable.any():
            self.carry[key] = max(self.carry[key], int(stamps[usable].max()))
        return valid

    def _torques(self, stream: Any) -> None:
        torques = decode_joint_states(stream.data)
        tau = torques.matrix("effort", self.actuators)
        self._seen("torque", torques, self.actuators)
        usable = self._usable(self.prep.names["torque"], torques.stamp_ns, stream.log_ns, tau)
        valid = self._newer("torque", torques.stamp_ns, usable)
        stamps, log, tau = torques.stamp_ns[valid], stream.log_ns[valid], tau[valid]
        if not len(stamps):
            return
        if self.start_ns is None:
            self.start_ns = int(stamps[0])
        self.last_torque = int(stamps[-1])
        zero = np.all(tau == 0.0, axis=1)
        if self.prev_torque is not None and self.prev_torque[1]:
            self.zero_ns += int(log[0]) - self.prev_torque[0]
        self.zero_ns += int(np.diff(log)[zero[:-1]].sum())
        self.prev_torque = (int(log[-1]), bool(zero[-1]))
        self.h_tstamp.extend(stamps)
        self.h_tlog.extend(log)
        self.join.append((stamps, log))
        t_tau = (stamps - self.start_ns) * 1e-9
        self.metrics.add_torque(t_tau, tau)
        if self.series or self.sinks:
            self.torque_piece.append((t_tau, tau))

    def _states(self, stream: Any, stamps: np.ndarray, q: np.ndarray, qd: np.ndarray,
                q_odom: np.ndarray | None) -> None:
        usable = self._usable(self.prep.names["state"], stamps, stream.log_ns, np.hstack([q, qd]))
        valid = self._newer("state", stamps, usable)
        if valid.any():
            self.pending.append((stamps[valid], stream.log_ns[valid], q[valid], qd[valid],
                                 *(() if q_odom is None else (q_odom[valid],))))

    def _references(self, stream: Any) -> None:
        topic, outputs = self.prep.names["reference"], list(self.system.output_names)
        for log_ns, data in zip(stream.log_ns.tolist(), stream.data):
            window = self.reader.read(data)
            if isinstance(window, Drop):
                self.integrity.lose(topic, 1, log_ns, log_ns)
                self.ref_problems.append(f"{topic}: a message is not a trajectory of {outputs} "
                                         f"({window.reason})")
                continue
            times = self.windows.times(window.stamp_ns, window.time_from_start_ns, log_ns)
            try:
                traj = PointsTrajectory(times, window.positions, window.velocities,
                                        window.accelerations)
            except ValueError as exc:
                self.integrity.lose(topic, 1, log_ns, log_ns)
                self.ref_problems.append(f"{topic}: a trajectory is unusable ({exc})")
                continue
            if self.windows.take_stamps and traj.t[0] <= self.done_t:
                raise _Unstreamable  # it may be the window of a state already done
            self.trajs[self.ref_log.n] = traj
            self.ref_log.extend([log_ns])
            self.starts.extend([traj.t[0]])
            self.ends.extend([traj.t[-1]])

    def _slips(self, stream: Any) -> None:
        decoded = decode_joint_states(stream.data)
        if not len(decoded.stamp_ns):
            return
        if decoded.stamp_ns.min() <= self.slip_done:
            raise _Unstreamable  # it may be the slip of a state already done
        self.slip_seen += len(decoded.stamp_ns)
        self.slip_max = max(self.slip_max, int(decoded.stamp_ns.max()))
        self.slip_parts.append((decoded.stamp_ns, decoded.matrix("velocity", self.slip_names)))

    # -- states done -----------------------------------------------------------------------
    def _finish_states(self, final: bool) -> None:
        if not self.pending:
            return
        cols = [np.concatenate(c) for c in zip(*self.pending)]
        stamps, log = cols[0], cols[1]
        origin = self.windows.origin_ns
        if origin is None or self.start_ns is None:
            if final:
                self.pending = []
            return
        ref_log, starts, ends = self.ref_log.values, self.starts.values, self.ends.values
        t_ctrl = (stamps - origin) * 1e-9
        w = np.searchsorted(ref_log, log, side="right") - 1
        if final:
            k = len(stamps)
        else:
            ok = stamps <= self.last_torque
            if self.windows.take_stamps:
                ok &= t_ctrl < starts.max()
            else:
                ok &= (w < 0) | (len(ref_log) >= w + SEARCH_WINDOWS)
            if self.prep.names["slip"] in self.prep.wanted:
                ok &= stamps + SLIP_HORIZON_NS <= self.slip_max
            k = len(stamps) if ok.all() else int(np.argmin(ok))
        if k == 0:
            return
        done, rest = [c[:k] for c in cols], [c[k:] for c in cols]
        self.pending = [tuple(rest)] if len(rest[0]) else []
        self._done(done, t_ctrl[:k], ref_log, starts, ends)
        if self.pending:
            keep_from = int(w[k]) - SEARCH_WINDOWS
        else:
            keep_from = self.ref_log.n - 1 - SEARCH_WINDOWS
        if self.windows.take_stamps:
            keep_from = min(keep_from, self._chosen - SEARCH_WINDOWS)
        if not final:
            for i in [i for i in self.trajs if i < keep_from]:
                del self.trajs[i]


    def _done(self, cols: list[np.ndarray], t_ctrl: np.ndarray, ref_log: np.ndarray,
              starts: np.ndarray, ends: np.ndarray) -> None:
        stamps, log, q, qd = cols[:4]
        q_odom = cols[4] if len(cols) > 4 else None
        assert self.start_ns is not None
        which = (stamped_windows(starts, ends, t_ctrl) if self.windows.take_stamps
                 else covering_windows(ref_log, starts, ends, log, t_ctrl))
        covered = which >= 0
        if self.first_state is None and covered.any():
            self.first_state = int(stamps[covered][0])
        self.done_t = float(t_ctrl[-1])
        if covered.any():
            self._chosen = max(self._chosen, int(which[covered].max()))
        sel = covered & (stamps >= self.start_ns) & (stamps <= self.last_torque)
        idx = np.flatnonzero(sel)
        jst, jlog = (_cat([j[k] for j in self.join], np.zeros(0, np.int64)) for k in (0, 1))
        if not self.prep.robot:
            answered = stamps[sel]
            self.h_state.extend(answered)
            self.h_latency.extend(_latency(answered, jst, jlog))
            keep = jst > stamps[-1]
            self.join = [(jst[keep], jlog[keep])]
        slip = None
        if self.prep.names["slip"] in self.prep.wanted:
            sst, srows = (_cat([p[k] for p in self.slip_parts],
                               np.zeros((0,) if k == 0 else (0, len(self.slip_names))))
                          for k in (0, 1))
            row, hit = first_at(sst, stamps[idx])
            slip = srows[row] if len(sst) else np.full((len(idx), len(self.slip_names)), np.nan)
            slip[~hit] = np.nan
            self.slip_done = int(stamps[-1])
            keep = sst > self.slip_done
            self.slip_parts = [(sst[keep], srows[keep])]
        if not len(idx):
            return
        try:
            zd, zd_dot = window_samples(self.trajs, which[idx], t_ctrl[idx])
        except KeyError:
            raise _Unstreamable from None  # a window let go of
        e, e_dot, s = (x.T for x in self.controller.batch.sliding(q[idx].T, qd[idx].T, zd.T,
                                                                   zd_dot.T))
        t = (stamps[idx] - self.start_ns) * 1e-9
        odom = None if q_odom is None else q_odom[idx]
        self.metrics.add_tracking(t, q[idx], zd, zd_dot, e, e_dot, s, slip, odom)
        self.tracked += len(idx)
        t_tau, tau = self._torques_since()
        self._piece(RunRecord(self.system, t, q[idx], qd[idx], zd, zd_dot, e, e_dot, s,
                              t_tau, tau, slip=slip,
                              slip_names=self.slip_names if slip is not None else (),
                              q_odom=odom))

    def _torques_since(self) -> tuple[np.ndarray, np.ndarray]:
        """The torques received since the last piece (t_tau, tau)."""
        out = (_cat([p[0] for p in self.torque_piece], np.zeros(0)),
               _cat([p[1] for p in self.torque_piece], np.zeros((0, self.system.r))))
        self.torque_piece = []
        return out

    def _piece(self, piece: RunRecord) -> None:
        if self.series:
            self.kept.append(piece)
        for sink in self.sinks:
            sink.add(piece)

    # -- the run ---------------------------------------------------------------------------
    def finish(self, source: str) -> Run:
        self._finish_states(final=True)
        names, path, integrity = self.prep.names, self.path, self.integrity
        for problem in self.early.problems:
            integrity.problem(problem)
        if not all(self.counts.values()):
            raise BagError(f"{path}: state, reference or torque stream is empty"
                           + _damage_note(integrity))
        system = self.system
        for key, wanted in ((("torque", self.actuators),) if self.prep.robot else
                            (("state", system.coordinate_names), ("torque", self.actuators))):
            first, matched = self.decoded[key]
            if first is not None and not matched:
                raise BagError(f"{path}: {names[key]} carries joints {first}, not the "
                               f"{list(wanted)} of system {system.name!r}: give the run's "
                               "parameters (--params)")
        for topic in (names["state"], names["torque"]):
            for why in (DECODE_WHY, INCOMPLETE_WHY):
                if (topic, why) in self.bad:
                    integrity.problem(f"{self.bad[topic, why]} {topic} message(s) {why}")
        if self.start_ns is None:
            raise BagError(f"{path}: no valid torque message" + _damage_note(integrity))
        for problem in self.ref_problems:
            integrity.problem(problem)
        if not self.ref_log.n:
            raise BagError(f"{path}: no usable reference message" + _damage_note(integrity))
        if not self.tracked:
            raise BagError(f"{path}: no tracking sample (no valid state between the first and "
                           "the last torque that a reference covers)" + _damage_note(integrity))
        first_state = self.first_state if self.first_state is not None else self.start_ns
        if self.robot is not None:  # the controller answers joint_states
            loop = self.robot.loop_stamps
            answered = loop[(loop >= max(first_state, self.start_ns)) & (loop <= self.last_torque)]
            self.h_state.extend(answered)
            self.h_latency.extend(_latency(answered, self.h_tstamp.values, self.h_tlog.values))
        health = health_of(self.h_state.values, self.h_latency.values, self.h_tstamp.values,
                           self.h_tlog.values, self.zero_ns, first_state, self.start_ns)
        health.update(self.timing.result(integrity))
        if self.torque_piece:  # torques after the last tracking sample
            n, p = system.n, system.p
            t_tau, tau = self._torques_since()
            odom = self.robot is not None and self.robot.q_odom is not None
            self._piece(RunRecord(system, np.zeros(0), np.zeros((0, n)), np.zeros((0, n)),
                                  np.zeros((0, p)), np.zeros((0, p)), np.zeros((0, p)),
                                  np.zeros((0, p)), np.zeros((0, p)), t_tau, tau,
                                  slip=np.zeros((0, len(self.slip_names))) if self.slip_seen
                                  else None, slip_names=self.slip_names if self.slip_seen
                                  else (), q_odom=np.zeros((0, n)) if odom else None))
        if not self.slip_seen:
            self.metrics.slip = None
        record = joined_record(system, self.kept, self.slip_seen > 0) if self.series else None
        return Run(record, health, sum(self.counts.values()), integrity, self.values, source,
                   system, self.metrics.result(), self.streaming)


DECODE_WHY = "do not decode as sensor_msgs/JointState"
INCOMPLETE_WHY = "lack a joint or carry a non-finite value"


def _latency(stamps: np.ndarray, torque_stamps: np.ndarray, torque_log: np.ndarray
             ) -> np.ndarray:
    """`answer_latency` for torque stamps that only grow (each stamp once)."""
    at = np.minimum(np.searchsorted(torque_stamps, stamps), max(len(torque_stamps) - 1, 0))
    out = np.full(len(stamps), np.nan)
    if len(torque_stamps):
        hit = torque_stamps[at] == stamps
        out[hit] = (torque_log[at[hit]] - stamps[hit]) * 1e-9
    return out


def joined_record(system: Any, pieces: Sequence[RunRecord], slip: bool) -> RunRecord:
    """One record of consecutive pieces (`slip`: the recording has the plant's slip)."""
    def cat(key: str) -> Any:
        parts = [getattr(p, key) for p in pieces]
        return None if any(x is None for x in parts) else np.concatenate(parts)

    return RunRecord(system, cat("t"), cat("q"), cat("qd"), cat("zd"), cat("zd_dot"), cat("e"),
                     cat("e_dot"), cat("s"), cat("t_tau"), cat("tau"),
                     slip=cat("slip") if slip else None,
                     slip_names=pieces[0].slip_names if slip else (), q_odom=cat("q_odom"))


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


def newer_than_before(stamps: np.ndarray, usable: np.ndarray, newest: int = -1) -> np.ndarray:
    """Messages stamped later than every usable one received before them: one sample per
    stamp, the first. A state sent again (a lockstep resend, the first state repeated while
    the plant holds) is no new sample; nor is a torque answering no state of the stream (the
    SMC's zero at deactivation carries its clock: in lockstep the last /clock, the stamp of an
    answered state or older)."""
    s = np.where(usable, stamps, -1)
    before = np.maximum.accumulate(np.concatenate([[newest], s[:-1]])) if len(s) else s
    return stamps > before


class PlantTiming:
    """The plant's own count of control periods whose state was answered before its next
    tick, and its stamp-to-arrival latency of those answers (its last /diagnostics), where it
    was recorded; the scheduling the plant's and the controller's processes had
    (`plant_realtime`, `controller_realtime`). Only the nodes in `namespace` count (by the
    status's hardware_id, the node's full name; one without one counts too)."""

    def __init__(self, namespace: str = "") -> None:
        self.namespace = namespace
        self.last: dict[str, str] = {}
        self.realtime: dict[str, str] = {}
        self.unreadable: list[int] = []

    def add(self, diagnostics: Any) -> None:
        for log_ns, data in (zip(diagnostics.log_ns.tolist(), diagnostics.data)
                             if diagnostics is not None else []):
            try:
                statuses = decode_diagnostic_array(data)
            except (CdrError, UnicodeDecodeError, struct.error):
                self.unreadable.append(log_ns)
                continue
            for _, name, _, hardware_id, values in statuses:
                if hardware_id and _namespace_of(hardware_id) != self.namespace:
                    continue
                plant = values.get(keys.ROLE) == keys.PLANT or (
                    keys.ROLE not in values and name.split(":")[0] == "plant_node")  # before 0.5
                if plant and keys.PERIODS in values:
                    self.last = values
                if keys.REALTIME in values and values.get(keys.ROLE) in (keys.PLANT,
                                                                         keys.CONTROLLER):
                    self.realtime[f"{values[keys.ROLE]}_realtime"] = values[keys.REALTIME]

    def result(self, integrity: Integrity) -> dict[str, Any]:
        for log_ns in self.unreadable:
            integrity.problem("a /diagnostics message does not decode")
            integrity.lose("/diagnostics", 1, log_ns, log_ns)
        last = self.last
        try:
            periods, in_time = int(last[keys.PERIODS]), int(last[keys.ANSWERED_IN_TIME])
        except (KeyError, ValueError):
            return dict(self.realtime)
        out: dict[str, Any] = {**self.realtime, "plant_periods": periods,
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
    """`health_of` the states (stamps), and the torques (stamps, receive times and values)
    that answer them."""
    zero = np.all(tau == 0.0, axis=1)
    zero_ns = int(np.sum(np.diff(torque_log)[zero[:-1]])) if len(torque_log) > 1 else 0
    return health_of(state_stamps, answer_latency(state_stamps, torque_stamps, torque_log),
                     torque_stamps, torque_log, zero_ns, first_state_ns, origin_ns)


def health_of(state_stamps: np.ndarray, latency: np.ndarray, torque_stamps: np.ndarray,
              torque_log: np.ndarray, zero_ns: int, first_state_ns: int | None = None,
              origin_ns: int = 0) -> dict[str, Any]:
    """Latency (torque receive time - the state stamp it answers), unanswered and late periods,
    the time spent on zero torque (stale input) or without any torque, and interruptions: a
    gap in the state stamps or in the stamps the torques answer (the stamps, not the
    recorder's receive times, so a slow recorder is not taken for a stalled loop), and a start
    in which the first state a reference covered (`first_state_ns`) was answered, or a later
    one first, more than INTERRUPTION_PERIODS late (a controller that stalled at its start).
    `interruption_spans_s`: each one's [start, end] on the run's time axis (0 = `origin_ns`,
    the first torque's stamp)."""
    period = float(np.median(np.diff(state_stamps))) * 1e-9 if len(state_stamps) > 2 else 0.0
    answered = ~np.isnan(latency)
    lat_ans = latency[answered]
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
    zero_time = float(zero_ns * 1e-9)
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


def run_metrics(run: Run) -> dict[str, Any]:
    """The core's metric object for a recorded run (its metric window from the run's
    configuration), plus loop health, damage and the configuration's source."""
    metrics = dict(run.metrics)
    metrics["loop"] = run.health
    metrics["damage"] = run.integrity.as_dict()
    metrics["configuration"] = run.configuration_source
    return metrics
