"""The plant's clocks: real time with catch-up, its own clock, lockstep with resend and
timeout, and the torque hold, without DDS."""

from __future__ import annotations

import numpy as np
import pytest

from nhsmc_ros.core.metrics import LoopHealth
from nhsmc_ros.core.plant_clock import (Lockstep, Next, RealTimeSteps, SimTimeSteps, Tick,
                                        TorqueHold)

MS = 1_000_000


def real_time(max_catch_up=50) -> RealTimeSteps:
    return RealTimeSteps(MS, max_catch_up, LoopHealth(0.95, 1e-3))


def test_holding_republishes_the_first_state_on_the_timers_grid():
    steps = real_time()
    assert steps.tick(10 * MS + 30_000, 10 * MS, holding=True) == Tick(0, 0, 10 * MS)
    assert steps.tick(11 * MS + 20_000, 11 * MS, holding=True) == Tick(0, 0, 11 * MS)
    assert steps.t_ns == 0  # no time passes while holding


def test_each_tick_advances_the_periods_due_and_counts_late_ones():
    steps = real_time()
    steps.tick(10 * MS, 10 * MS, holding=True)
    assert steps.tick(11 * MS + 50_000, 11 * MS, holding=False) == Tick(1, 0, 11 * MS)
    assert steps.tick(11 * MS + 900_000, 12 * MS, holding=False) == Tick(0, MS, None)  # early
    late = steps.tick(14 * MS + 100_000, 14 * MS, holding=False)
    assert late == Tick(3, MS, 14 * MS) and steps.counts["late_ticks"] == 1
    assert steps.t_ns == 4 * MS


def test_catch_up_is_bounded_and_the_rest_skipped():
    steps = real_time(max_catch_up=5)
    steps.tick(0, 0, holding=True)
    tick = steps.tick(20 * MS, 20 * MS, holding=False)
    assert tick.periods == 5 and steps.counts["skipped_periods"] == 15
    assert tick.stamp == 20 * MS  # the grid moved on: the state is stamped now
    assert steps.tick(21 * MS, 21 * MS, holding=False).periods == 1


def test_answers_in_time_are_counted_once_per_period_with_their_latency():
    health = LoopHealth(0.95, 1e-3)
    steps = RealTimeSteps(MS, 50, health)
    steps.tick(0, 0, holding=True)
    stamp = steps.tick(MS, MS, holding=False).stamp
    assert not steps.answers(stamp - MS, MS + 100_000)  # not the awaited state
    assert steps.answers(stamp, stamp + 300_000)
    assert not steps.answers(stamp, stamp + 400_000)  # a repeat answers nothing new
    steps.tick(2 * MS, 2 * MS, holding=False)  # answered in time
    steps.tick(3 * MS, 3 * MS, holding=False)  # the period of 2 ms was not answered
    health.close_window()
    summary = health.summary()
    assert summary["periods"] == 2 and summary["answered_in_time"] == 1
    assert summary["latency_max_ms"] == "0.300"


def test_the_sim_clock_plant_steps_once_per_tick_unless_holding():
    steps = SimTimeSteps(2 * MS)
    assert steps.tick(holding=True) == Tick(0, 0, 0)
    assert steps.tick(holding=False) == Tick(1, 0, 2 * MS)
    assert steps.tick(holding=False) == Tick(1, 2 * MS, 4 * MS)


def lockstep(**kw) -> Lockstep:
    args = {"dt_ns": MS, "timeout_s": 0.5, "retry_s": 0.02, "clock_period_ns": 20 * MS}
    return Lockstep(**{**args, **kw})


def test_lockstep_steps_on_the_answer_matched_by_stamp():
    ls = lockstep()
    assert ls.begin(100.0, holding=False)  # /clock goes out with the first state
    assert ls.poll(100.001, holding=False).next is Next.WAIT
    ls.answer(5 * MS, np.ones(2))  # an answer to another state is kept, not used
    tau = np.array([1.0, 2.0])
    ls.answer(0, tau)
    decision = ls.poll(100.002, holding=False)
    assert decision.next is Next.STEP and decision.tau is tau
    ls.stepped()
    assert not ls.done and ls.t_ns == MS and ls.counts["steps"] == 1
    assert not ls.begin(100.003, holding=False)  # /clock every 20 ms of simulated time


def test_lockstep_resends_then_says_the_controller_is_gone():
    ls = lockstep()
    ls.begin(0.0, holding=False)
    wait = ls.poll(0.005, holding=False)
    assert wait.next is Next.WAIT and wait.wait_s == pytest.approx(0.015)
    assert ls.poll(0.021, holding=False).next is Next.RESEND
    assert ls.poll(0.022, holding=False).next is Next.WAIT
    assert ls.poll(0.041, holding=False).next is Next.RESEND
    assert ls.poll(0.5, holding=False).next is Next.GONE  # never a step without its torque
    assert ls.counts == {"steps": 0, "lockstep_timeouts": 1, "lockstep_retries": 2}


def test_lockstep_holding_repeats_the_first_state_and_never_waits_negative():
    ls = lockstep(timeout_s=10.0)
    ls.begin(0.0, holding=True)
    decision = ls.poll(0.1, holding=True)  # past the retry time: no resend while holding
    assert decision.next is Next.WAIT and decision.wait_s == pytest.approx(0.4)
    assert ls.poll(0.6, holding=True).next is Next.REPEAT  # hold_repeat_s, not timeout_s
    assert ls.counts["lockstep_timeouts"] == 0 and ls.t_ns == 0
    assert ls.begin(0.6, holding=True)  # /clock again with every repeat while holding


def test_lockstep_stops_after_the_given_time_and_drops_old_answers():
    ls = lockstep(stop_ns=2 * MS)
    ls.begin(0.0, holding=False)
    ls.answer(0, np.zeros(2))
    ls.answer(MS, np.zeros(2))
    ls.poll(0.0, holding=False)
    ls.stepped()
    assert not ls.done
    ls.begin(0.0, holding=False)
    assert ls.poll(0.0, holding=False).next is Next.STEP
    ls.stepped()
    assert ls.done and ls.t_ns == 2 * MS  # the state at 2 ms is published and answered, last
    ls.begin(0.0, holding=False)
    assert ls.poll(0.0, holding=False).next is Next.WAIT


def test_torque_hold_refuses_implausible_torques_and_times_out():
    hold = TorqueHold(2, max_torque=10.0, timeout_s=0.05, holding=True)
    assert hold.problem([11.0, 0.0])[0] == "out_of_range"
    assert hold.problem([10.0, -10.0]) is None
    assert hold.accept([1.0, 2.0], 100 * MS) and not hold.holding
    assert not hold.accept([1.0, 3.0], 110 * MS)
    assert hold.current(150 * MS).tolist() == [1.0, 3.0]
    assert hold.current(161 * MS).tolist() == [0.0, 0.0]
    forever = TorqueHold(2, 10.0, 0.0, holding=False)
    forever.accept([4.0, 4.0], 0)
    assert forever.current(10**12).tolist() == [4.0, 4.0]


def test_a_refused_answer_ends_the_lockstep_run_at_once():
    """A torque the plant refuses (out of range) answers its state with nothing it may use;
    waiting for another would only end in GONE: REFUSED says why, at once."""
    ls = lockstep(timeout_s=10.0)
    ls.begin(0.0, holding=False)
    ls.refuse(-MS, "too old: ignored")
    ls.refuse(0, "|tau| > max_torque 1e+06")
    refused = ls.poll(0.001, holding=False)
    assert refused.next is Next.REFUSED and refused.reason == "|tau| > max_torque 1e+06"
    ls.refuse(MS, "refused, then answered again within range")
    ls.answer(MS, np.ones(2))
    ls.answer(0, np.zeros(2))
    assert ls.poll(0.002, holding=False).next is Next.STEP
    ls.stepped()
    ls.begin(0.003, holding=False)
    assert ls.poll(0.003, holding=False).next is Next.STEP  # the answer within range counts
