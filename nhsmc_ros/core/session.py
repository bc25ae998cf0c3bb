"""The controller's run-time policy, without ROS: which states and references are used, how
reference windows are placed in time, when input is stale, and what each state is answered
with (a torque of law (14), the same torque again, zero torque, or nothing) and why.

`smc_node` decodes, calls these methods and publishes what they return; `analysis` places the
recorded windows in time with the same `WindowClock`.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from .controller import ControlStep, NonFiniteInput, TrackingController
from .references import PointsTrajectory


class Mode(str, enum.Enum):
    INACTIVE = "inactive"
    """Not active (lifecycle): states are not answered."""
    WAITING = "waiting"
    """Active, but no state or no reference yet."""
    TRACKING = "tracking"
    STALE_STATE = "stale_state"
    STALE_REFERENCE = "stale_reference"


class Kind(enum.Enum):
    TORQUE = "torque"
    """tau of law (14) answering the state."""
    REPEAT = "repeat"
    """The state was sent again: the torque that answered it, again."""
    ZERO = "zero"
    """Zero torque (stale input, or a state law (14) cannot use after tracking began)."""
    NOTHING = "nothing"
    """No torque: see `reason`."""


class Window(NamedTuple):
    """One reference message: points at stamp + time_from_start, columns = the outputs z."""

    stamp_ns: int
    time_from_start_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    accelerations: np.ndarray | None


@dataclass(frozen=True)
class Answer:
    """What to publish for one input. `drop` names the reason an input was refused (the node
    counts it); `answers` is False when the state was not used, so a repeat of it is taken as
    new (no reference yet)."""

    kind: Kind
    stamp: int = 0
    tau: list[float] = field(default_factory=list)
    step: ControlStep | None = None
    t: float = 0.0
    reason: str = ""
    drop: tuple[str, str] | None = None
    answers: bool = True
    publish_as_answer: bool = True
    """False for a zero torque not tied to a state (the watchdog's): a repeat of the last
    state still gets the torque that answered it."""


NOTHING = Kind.NOTHING


@dataclass(frozen=True)
class SessionPolicy:
    """smc_node's input policy parameters (core/node_params.py SMC_NODE_PARAMS)."""

    state_timeout: float = 0.05
    reference_timeout: float = 1.5
    max_state_age: float = 0.02
    reference_wait: bool = False
    max_future_stamp: float = 0.5

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> "SessionPolicy":
        return cls(**{f: values[f] for f in cls.__dataclass_fields__})


class WindowClock:
    """Places reference windows on the controller's time axis: a window's points are at
    base + time_from_start, base = its stamp, or its receive time when the stamp is 0 ('from
    now') unless `take_stamps`; t = 0 is the first window's base."""

    def __init__(self, take_stamps: bool = False) -> None:
        self.take_stamps = take_stamps
        self.origin_ns: int | None = None

    def times(self, stamp_ns: int, time_from_start_ns: np.ndarray, rx_ns: int) -> np.ndarray:
        base = stamp_ns if stamp_ns or self.take_stamps else rx_ns
        if self.origin_ns is None:
            self.origin_ns = base
        return (base - self.origin_ns + time_from_start_ns) * 1e-9

    def t(self, stamp_ns: int) -> float:
        """Controller time of a state stamp (the origin must be set)."""
        assert self.origin_ns is not None, "the origin is set"
        return (stamp_ns - self.origin_ns) * 1e-9


class ReferenceResult(NamedTuple):
    drop: tuple[str, str] | None
    answer: Answer | None
    """The answer to a pending state that this window covers."""
    derived: tuple[str, ...]
    """Derivatives this window lacks (first time such a window arrives), to be said once."""


class TrackingSession:
    """Run-time policy of law (14) over a stream of states and reference windows.

    `on_mode(old, new, started)` is called on every mode change (the node logs it)."""

    def __init__(self, controller: TrackingController, policy: SessionPolicy,
                 on_mode: Callable[[Mode, Mode, bool], None] | None = None) -> None:
        self.controller = controller
        self.policy = policy
        self.r = controller.system.r
        self.on_mode = on_mode
        self.mode = Mode.INACTIVE
        self.started = False
        """Tracking has begun: the first torque of law (14) went out."""
        self.windows = WindowClock(policy.reference_wait)
        self.trajectory: PointsTrajectory | None = None
        self.last_state_rx: int | None = None
        self.last_reference_rx: int | None = None
        self.compute_us = 0.0
        self.counts = {"states": 0, "references": 0, "torques": 0, "zero_torques": 0,
                       "saturated": 0, "repeated_answers": 0, "unstamped_states": 0}
        self._pending: tuple[int, int, list[float], list[float]] | None = None
        self._last_stamp: int | None = None
        self._last_values: tuple[list[float], list[float]] = ([], [])
        self._answer: tuple[int, list[float]] | None = None
        self._said_derived: set[tuple[bool, bool]] = set()

    # -- lifecycle --------------------------------------------------------------------------
    def activate(self) -> None:
        """Start answering states (a state of before is not answered again), the law's
        integral states cleared."""
        self._pending = None
        self.controller.reset()
        self._enter(Mode.WAITING)

    def deactivate(self, now_ns: int) -> Answer:
        """Stop answering: one zero torque if tracking had begun (before, nothing: a torque
        would release a holding plant)."""
        answer = self._zero(now_ns, as_answer=False)
        self._pending = None
        self._enter(Mode.INACTIVE)
        return answer

    @property
    def active(self) -> bool:
        return self.mode is not Mode.INACTIVE

    # -- inputs -----------------------------------------------------------------------------
    def on_reference(self, window: Window, rx_ns: int) -> ReferenceResult:
        times = self.windows.times(window.stamp_ns, window.time_from_start_ns, rx_ns)
        try:
            trajectory = PointsTrajectory(times, window.positions, window.velocities,
                                          window.accelerations)
        except ValueError as exc:
            return ReferenceResult(("invalid", str(exc)), None, ())
        derived: tuple[str, ...] = ()
        if len(times) > 1 and any(trajectory.derived) and (
                trajectory.derived not in self._said_derived):
            self._said_derived.add(trajectory.derived)
            derived = tuple(k for k, d in zip(("velocities", "accelerations"),
                                               trajectory.derived) if d)
        self.trajectory = trajectory
        self.last_reference_rx = rx_ns
        self.counts["references"] += 1
        answer = None
        pending = self._pending
        if pending is not None and self.active and \
                self.windows.t(pending[0]) <= trajectory.t[-1]:
            self._pending = None
            answer = self._control(*pending)
        return ReferenceResult(None, answer, derived)

    def on_state(self, stamp: int, rx_ns: int, q: list[float], qd: list[float]) -> Answer:
        """A finite state stamped `stamp`, received at `rx_ns` (node clock, ns). A zero stamp
        (a state published by hand, e.g. `ros2 topic pub` without a header) is taken as its
        receipt time, as joint_trajectory_controller takes a zero stamp as "now", and
        counted (`unstamped_states`): its measurement latency is then unknown."""
        if not self.active:
            return Answer(NOTHING, stamp, reason="inactive", answers=False)
        if stamp == 0 and rx_ns > 0:
            stamp = rx_ns
            self.counts["unstamped_states"] += 1
        p = self.policy
        if rx_ns > 0 and p.max_future_stamp > 0.0 and stamp - rx_ns > p.max_future_stamp * 1e9:
            return self._refuse("future", f"stamp {(stamp - rx_ns) * 1e-9:.3f} s ahead of the "
                                "clock")
        last = self._last_stamp
        if last is not None and stamp <= last:
            if (q, qd) == self._last_values:  # sent again: answer again unless pending
                if self._answer is not None and self._answer[0] == stamp:
                    self.counts["repeated_answers"] += 1
                    return Answer(Kind.REPEAT, stamp, self._answer[1])
                return Answer(NOTHING, stamp, reason="pending")
            return self._refuse("out_of_order" if stamp < last else "duplicate")
        if p.max_state_age > 0.0 and rx_ns - stamp > p.max_state_age * 1e9:
            return self._refuse("stale", f"{(rx_ns - stamp) * 1e-9:.3f} s old")
        self.last_state_rx = rx_ns
        self.counts["states"] += 1
        answer = self._control(stamp, rx_ns, q, qd)
        if answer.answers:
            self._last_stamp = stamp
            self._last_values = (q, qd)
        return answer

    def check_stale(self, now_ns: int) -> Answer | None:
        """The watchdog: zero torque while no state has come for state_timeout (once tracking
        has begun); None when states are fresh."""
        timeout = self.policy.state_timeout
        if (timeout <= 0.0 or self.last_state_rx is None or not self.started
                or not self.active):
            return None
        if now_ns - self.last_state_rx > timeout * 1e9:
            self._enter(Mode.STALE_STATE)
            return self._zero(now_ns, as_answer=False)
        return None

    def fail_safe(self, now_ns: int) -> Answer:
        """After an unexpected error: zero torque once tracking has begun."""
        return self._zero(now_ns, as_answer=False)

    # -- law (14) ---------------------------------------------------------------------------
    def _control(self, stamp: int, rx: int, q: list[float], qd: list[float]) -> Answer:
        """Answer one state, or keep it pending (reference_wait) until a reference covers it."""
        trajectory = self.trajectory
        if trajectory is None:
            self._enter(Mode.WAITING)
            if self.policy.reference_wait:  # answered by the first reference
                self._pending = (stamp, rx, q, qd)
                return Answer(NOTHING, stamp, reason="pending")
            return Answer(NOTHING, stamp, reason="no_reference", answers=False)
        t0 = time.perf_counter()
        t = self.windows.t(stamp)
        if len(trajectory.t) > 1 and t > trajectory.t[-1]:  # a setpoint never ends
            timeout = self.policy.reference_timeout
            if timeout > 0.0 and t > trajectory.t[-1] + timeout:
                self._enter(Mode.STALE_REFERENCE)  # a streamed trajectory ran out
                return self._zero(stamp)
            if self.policy.reference_wait:
                self._pending = (stamp, rx, q, qd)
                return Answer(NOTHING, stamp, reason="pending")
        ref = trajectory(t)
        if self.mode in (Mode.STALE_STATE, Mode.STALE_REFERENCE):
            self.controller.reset()  # what the integrals held no longer applies
        try:
            step = self.controller.step(t, q, qd, ref.zd, ref.zd_dot, ref.zd_ddot)
        except NonFiniteInput as exc:
            return self._zero(stamp, drop=("non_finite_result", str(exc)))
        self.compute_us = (time.perf_counter() - t0) * 1e6
        self._enter(Mode.TRACKING)
        self.started = True
        tau = [float(v) for v in step.tau]
        self._answer = (stamp, tau)
        self.counts["torques"] += 1
        if step.saturated:
            self.counts["saturated"] += 1
        return Answer(Kind.TORQUE, stamp, tau, step, t)

    def _zero(self, stamp: int, as_answer: bool = True,
              drop: tuple[str, str] | None = None) -> Answer:
        """Zero torque once tracking has begun; before, nothing (a torque would release a
        holding plant with nothing to track)."""
        if not self.started:
            return Answer(NOTHING, stamp, reason="not_started", drop=drop)
        tau = [0.0] * self.r
        if as_answer:
            self._answer = (stamp, tau)
        self.counts["torques"] += 1
        self.counts["zero_torques"] += 1
        return Answer(Kind.ZERO, stamp, tau, drop=drop, publish_as_answer=as_answer)

    def _refuse(self, reason: str, detail: str = "") -> Answer:
        return Answer(NOTHING, reason=reason, drop=(reason, detail), answers=False)

    def _enter(self, mode: Mode) -> None:
        if mode is not self.mode:
            old, self.mode = self.mode, mode
            if self.on_mode is not None:
                self.on_mode(old, mode, self.started)
