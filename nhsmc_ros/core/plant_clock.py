"""How the plant's time advances, without ROS: on a real-time timer (catching up late ticks),
on its own simulation clock, or in lockstep with the controller (publish a state, wait for the
torque answering it, resend, time out). `plant_node` publishes and integrates what these
decide; their inputs are clock readings, so every case is a unit test.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .metrics import LoopHealth


class TorqueHold:
    """Zero-order hold of the last accepted torque, zero after `timeout_s` without one
    (0 = hold it for ever); `holding` until the first torque (wait_for_command)."""

    def __init__(self, r: int, max_torque: float, timeout_s: float, holding: bool) -> None:
        self.tau = np.zeros(r)
        self.max_torque = max_torque
        self.timeout_ns = int(timeout_s * 1e9)
        self.holding = holding
        self.last_rx: int | None = None

    def problem(self, tau: list[float]) -> tuple[str, str] | None:
        """Why a (finite) torque is refused, or None."""
        if max(map(abs, tau), default=0.0) > self.max_torque:
            return "out_of_range", f"|tau| > max_torque {self.max_torque:g}"
        return None

    def accept(self, tau: list[float], rx_ns: int) -> bool:
        """Hold `tau`; True if it ends the initial hold."""
        self.tau = np.array(tau)
        self.last_rx = rx_ns
        released, self.holding = self.holding, False
        return released

    def current(self, now_ns: int) -> np.ndarray:
        if self.timeout_ns > 0 and self.last_rx is not None and (
                now_ns - self.last_rx > self.timeout_ns):
            self.tau = np.zeros(len(self.tau))
        return self.tau


class Tick(NamedTuple):
    """Integrate `periods` periods from `from_ns`, then publish the state stamped `stamp`
    (None: publish nothing)."""

    periods: int
    from_ns: int
    stamp: int | None


class RealTimeSteps:
    """The wall-time plant: a state every `dt_ns` on the timer's own grid (a state is never
    published before its stamp), at most `max_catch_up` periods made up per tick; a period
    is answered in time when the torque carrying its state's stamp arrives before the next
    tick (recorded in `health`)."""

    def __init__(self, dt_ns: int, max_catch_up: int, health: LoopHealth) -> None:
        self.dt_ns = dt_ns
        self.max_catch_up = max_catch_up
        self.health = health
        self.t_ns = 0
        """Simulated time of the plant state."""
        self.start_ns: int | None = None
        self.awaiting: int | None = None
        """Stamp of the last state published on the grid ..."""
        self.answered = False
        """... and whether its torque has come."""
        self.counts = {"skipped_periods": 0, "late_ticks": 0}

    def tick(self, now_ns: int, scheduled_ns: int, holding: bool) -> Tick:
        """A timer tick at `now_ns` that was due at `scheduled_ns`."""
        if self.start_ns is None or holding:
            self.start_ns = min(scheduled_ns, now_ns) - self.t_ns
            return Tick(0, self.t_ns, self.start_ns + self.t_ns)
        due = (now_ns - self.start_ns - self.t_ns) // self.dt_ns
        if due > self.max_catch_up:
            self.counts["skipped_periods"] += due - self.max_catch_up
            self.start_ns += (due - self.max_catch_up) * self.dt_ns
            due = self.max_catch_up
        if due <= 0:
            return Tick(0, self.t_ns, None)
        if due > 1:
            self.counts["late_ticks"] += 1
        if self.awaiting is not None:  # a period ends: was its state answered before?
            self.health.add_periods(int(due), self.answered)
        start = self.t_ns
        self.t_ns += int(due) * self.dt_ns
        self.awaiting, self.answered = self.start_ns + self.t_ns, False
        return Tick(int(due), start, self.awaiting)

    def answers(self, stamp: int, rx_ns: int) -> bool:
        """A torque stamped `stamp` arrived at `rx_ns`: True if it is the first answer to the
        state awaiting one (the coming period can be integrated ahead)."""
        if stamp != self.awaiting or self.answered:
            return False
        self.answered = True
        self.health.add_latency(rx_ns - stamp)
        return True


class SimTimeSteps:
    """The plant that publishes /clock: one period per tick, none while holding."""

    def __init__(self, dt_ns: int) -> None:
        self.dt_ns = dt_ns
        self.t_ns = 0

    def tick(self, holding: bool) -> Tick:
        start = self.t_ns
        if not holding:
            self.t_ns += self.dt_ns
        return Tick(0 if holding else 1, start, self.t_ns)


class Next(enum.Enum):
    WAIT = "wait"
    """Spin for `wait_s`, then ask again."""
    RESEND = "resend"
    """Publish the state again (a best-effort sample may be lost)."""
    STEP = "step"
    """Integrate one period with `tau`."""
    GONE = "gone"
    """No answer within `timeout_s`: the controller is gone; the run ends with an error (a
    torque that was not computed never enters a lockstep result)."""
    REFUSED = "refused"
    """The answer was refused (`reason`: e.g. out of range): no other torque answers this
    state, so the run ends with an error at once."""
    REPEAT = "repeat"
    """Holding: publish the first state again and wait for its answer anew."""


@dataclass
class Decision:
    next: Next
    wait_s: float = 0.0
    tau: Any = None
    reason: str = ""


@dataclass
class Lockstep:
    """The plant owns time: publish the state at t, wait (wall time) for the torque stamped
    t, resending the state every `retry_s`, however long it takes; after `timeout_s` without
    it the controller is gone (GONE). While holding, the first state is repeated every
    `hold_repeat_s` until it is answered. The run ends once the state at `stop_ns` is answered
    (`done`): its record ends on the sample `simulate`'s does. The result never depends on how
    fast the computer is."""

    dt_ns: int
    timeout_s: float
    retry_s: float
    clock_period_ns: int
    stop_ns: int = 0
    hold_repeat_s: float = 0.5
    t_ns: int = 0
    counts: dict[str, int] = field(default_factory=lambda: {
        "steps": 0, "lockstep_timeouts": 0, "lockstep_retries": 0})
    _answers: dict[int, Any] = field(default_factory=dict)
    _refused: dict[int, str] = field(default_factory=dict)
    _next_clock: int = 0
    _deadline: float = 0.0
    _resend: float = 0.0

    def begin(self, now_s: float, holding: bool) -> bool:
        """The state at t_ns is published now: True if /clock is due with it."""
        self._deadline, self._resend = now_s + self.timeout_s, now_s + self.retry_s
        if holding:
            self._deadline = now_s + min(self.timeout_s, self.hold_repeat_s)
        if self.t_ns >= self._next_clock or holding:
            self._next_clock = self.t_ns + self.clock_period_ns
            return True
        return False

    def answer(self, stamp: int, tau: Any) -> None:
        self._answers[stamp] = tau

    def refuse(self, stamp: int, reason: str) -> None:
        """The answer stamped `stamp` was refused (the plant says why in `reason`)."""
        if stamp >= self.t_ns:
            self._refused[stamp] = reason

    def poll(self, now_s: float, holding: bool) -> Decision:
        tau = self._answers.get(self.t_ns)
        refused = self._refused.pop(self.t_ns, None)
        if tau is None and refused is not None:
            return Decision(Next.REFUSED, reason=refused)
        if tau is not None or now_s >= self._deadline:
            self._answers.pop(self.t_ns, None)
            if tau is None and holding:
                return Decision(Next.REPEAT)
            if tau is None:
                self.counts["lockstep_timeouts"] += 1
                return Decision(Next.GONE)
            if self._answers or self._refused:
                self._answers = {k: v for k, v in self._answers.items() if k > self.t_ns}
                self._refused = {k: v for k, v in self._refused.items() if k > self.t_ns}
            return Decision(Next.STEP, tau=tau)
        if now_s >= self._resend and not holding:
            self._resend = now_s + self.retry_s
            self.counts["lockstep_retries"] += 1
            return Decision(Next.RESEND)
        until = self._deadline if holding else min(self._deadline, self._resend)
        return Decision(Next.WAIT, max(0.0, until - now_s))

    def stepped(self) -> None:
        """One period was integrated."""
        self.t_ns += self.dt_ns
        self.counts["steps"] += 1

    @property
    def done(self) -> bool:
        """The state at t_ns is the last (stop_after): its answer ends the run."""
        return bool(self.stop_ns) and self.t_ns >= self.stop_ns
