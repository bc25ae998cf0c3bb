"""TrackingSession: the controller's run-time policy, in milliseconds and without DDS."""

from __future__ import annotations

import numpy as np
import pytest

from nhsmc_ros.core.controller import TrackingController
from nhsmc_ros.core.session import (Kind, Mode, SessionPolicy, TrackingSession, Window,
                                    WindowClock)
from nhsmc_ros.core.systems import make_system

MS = 1_000_000
Q0, QD0 = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]


def session(**policy) -> tuple[TrackingSession, list]:
    modes: list = []
    s = TrackingSession(TrackingController(make_system("wmr")), SessionPolicy(**policy),
                        lambda old, new, started: modes.append((new, started)))
    s.activate()
    return s, modes


def window(stamp_ns=0, times_s=(0.0, 0.5, 1.0), z=0.1, derivatives=True) -> Window:
    t = (np.asarray(times_s) * 1e9).astype(np.int64)
    pos = np.full((len(t), 2), z)
    vel = np.zeros_like(pos) if derivatives else None
    return Window(stamp_ns, t, pos, vel, vel)


def test_no_torque_before_a_reference_and_a_repeat_is_then_taken_as_new():
    s, _ = session()
    first = s.on_state(10 * MS, 10 * MS, Q0, QD0)
    assert first.kind is Kind.NOTHING and first.reason == "no_reference" and not first.answers
    assert s.mode is Mode.WAITING
    s.on_reference(window(), 10 * MS)
    again = s.on_state(10 * MS, 11 * MS, Q0, QD0)  # the same state, sent again
    assert again.kind is Kind.TORQUE and again.stamp == 10 * MS and again.t == 0.0
    assert s.mode is Mode.TRACKING and s.started


def test_order_duplicates_and_repeats_of_states():
    s, _ = session()
    s.on_reference(window(), 0)
    assert s.on_state(5 * MS, 5 * MS, Q0, QD0).kind is Kind.TORQUE
    repeat = s.on_state(5 * MS, 6 * MS, Q0, QD0)
    assert repeat.kind is Kind.REPEAT and repeat.tau == s.on_state(5 * MS, 6 * MS, Q0, QD0).tau
    assert s.counts["repeated_answers"] == 2 and s.counts["torques"] == 1
    moved = [0.1, 0.0, 0.0]
    assert s.on_state(5 * MS, 6 * MS, moved, QD0).drop == ("duplicate", "")
    assert s.on_state(4 * MS, 6 * MS, moved, QD0).drop == ("out_of_order", "")
    assert s.on_state(6 * MS, 6 * MS, moved, QD0).kind is Kind.TORQUE


def test_future_and_old_stamps_are_dropped():
    s, _ = session(max_future_stamp=0.5, max_state_age=0.1)
    s.on_reference(window(), 0)
    future = s.on_state(2000 * MS, 1000 * MS, Q0, QD0)
    assert future.drop[0] == "future" and "1.000 s ahead" in future.drop[1]
    old = s.on_state(800 * MS, 1000 * MS, Q0, QD0)
    assert old.drop[0] == "stale" and "0.200 s old" in old.drop[1]
    assert s.on_state(950 * MS, 1000 * MS, Q0, QD0).kind is Kind.TORQUE
    s0, _ = session(max_future_stamp=0.0)
    s0.on_reference(window(), 0)
    assert s0.on_state(2000 * MS, 1000 * MS, Q0, QD0).kind is Kind.TORQUE  # check off


def test_a_state_with_a_zero_stamp_is_taken_as_measured_at_its_receipt():
    """A hand-published state (no header stamp): each one answered at its receipt time, with
    the default age check on, never taken for a repeat of the one before; counted."""
    s, _ = session(max_state_age=0.02)
    s.on_reference(window(), 1000 * MS)
    answers = [s.on_state(0, (1000 + 100 * k) * MS, Q0, QD0) for k in range(3)]
    assert [a.kind for a in answers] == [Kind.TORQUE] * 3
    assert [a.stamp for a in answers] == [1000 * MS, 1100 * MS, 1200 * MS]
    assert s.counts["unstamped_states"] == 3 and s.counts["repeated_answers"] == 0
    assert s.on_state(1300 * MS, 1300 * MS, Q0, QD0).kind is Kind.TORQUE
    assert s.counts["unstamped_states"] == 3


def test_window_time_origin_stamp_zero_means_from_receipt():
    clock = WindowClock()
    t = np.array([0, 500 * MS])
    assert clock.times(0, t, 7000 * MS).tolist() == [0.0, 0.5]
    assert clock.times(7200 * MS, t, 9000 * MS).tolist() == pytest.approx([0.2, 0.7])
    assert clock.times(0, t, 7300 * MS).tolist() == pytest.approx([0.3, 0.8])
    assert clock.t(7100 * MS) == pytest.approx(0.1)
    taken = WindowClock(take_stamps=True)
    assert taken.times(0, t, 7000 * MS).tolist() == [0.0, 0.5]  # stamp 0 is time 0
    assert taken.times(0, t, 9000 * MS).tolist() == [0.0, 0.5]


def test_a_stream_that_ran_out_gives_zero_torque_a_setpoint_never_ends():
    s, modes = session(reference_timeout=1.5)
    s.on_reference(window(times_s=(0.0, 1.0)), 0)
    assert s.on_state(2000 * MS, 2000 * MS, Q0, QD0).kind is Kind.TORQUE  # holds the end
    stale = s.on_state(2600 * MS, 2600 * MS, Q0, QD0)
    assert stale.kind is Kind.ZERO and stale.tau == [0.0, 0.0]
    assert s.mode is Mode.STALE_REFERENCE and modes[-1] == (Mode.STALE_REFERENCE, True)
    point, _ = session(reference_timeout=1.5)
    point.on_reference(window(times_s=(0.0,)), 0)
    assert point.on_state(60_000 * MS, 60_000 * MS, Q0, QD0).kind is Kind.TORQUE


def test_stale_reference_before_tracking_gives_nothing():
    s, modes = session(reference_timeout=0.5)
    s.on_reference(window(times_s=(0.0, 1.0)), 0)
    answer = s.on_state(3000 * MS, 3000 * MS, Q0, QD0)
    assert answer.kind is Kind.NOTHING and answer.reason == "not_started"
    assert modes[-1] == (Mode.STALE_REFERENCE, False)


def test_the_watchdog_zeroes_a_stale_state_only_once_tracking_began():
    s, _ = session(state_timeout=0.05)
    assert s.check_stale(10_000 * MS) is None  # no state yet
    s.on_reference(window(), 0)
    s.on_state(10 * MS, 10 * MS, Q0, QD0)
    assert s.check_stale(50 * MS) is None
    zero = s.check_stale(61 * MS)
    assert zero.kind is Kind.ZERO and not zero.publish_as_answer and s.mode is Mode.STALE_STATE
    assert s.on_state(10 * MS, 62 * MS, Q0, QD0).kind is Kind.REPEAT  # the torque, not zero
    assert s.on_state(70 * MS, 70 * MS, Q0, QD0).kind is Kind.TORQUE
    assert s.mode is Mode.TRACKING
    off, _ = session(state_timeout=0.0)
    off.on_reference(window(), 0)
    off.on_state(10 * MS, 10 * MS, Q0, QD0)
    assert off.check_stale(10_000 * MS) is None


def test_lockstep_pending_states_are_answered_by_the_reference_that_covers_them():
    s, _ = session(reference_wait=True, reference_timeout=0.0)
    pending = s.on_state(0, 0, Q0, QD0)
    assert pending.kind is Kind.NOTHING and pending.reason == "pending" and pending.answers
    assert s.on_state(0, 0, Q0, QD0).reason == "pending"  # sent again: still pending
    first = s.on_reference(window(0, (0.0, 0.5)), 123 * MS)
    assert first.answer is not None and first.answer.kind is Kind.TORQUE
    assert first.answer.stamp == 0 and first.answer.t == 0.0  # stamps as they are
    beyond = s.on_state(700 * MS, 0, Q0, QD0)
    assert beyond.reason == "pending"
    short = s.on_reference(window(200 * MS, (0.0, 0.4)), 0)
    assert short.answer is None  # ends at 0.6 s: 0.7 s still pending
    covering = s.on_reference(window(400 * MS, (0.0, 0.4)), 0)
    assert covering.answer.kind is Kind.TORQUE and covering.answer.t == pytest.approx(0.7)


def test_inactive_sessions_answer_nothing_and_deactivate_sends_one_zero():
    s, _ = session()
    s.on_reference(window(), 0)
    quiet = s.deactivate(0)
    assert quiet.kind is Kind.NOTHING  # nothing went out yet: the plant keeps holding
    assert s.on_state(10 * MS, 10 * MS, Q0, QD0).reason == "inactive"
    s.activate()
    assert s.on_state(10 * MS, 10 * MS, Q0, QD0).kind is Kind.TORQUE
    zero = s.deactivate(20 * MS)
    assert zero.kind is Kind.ZERO and zero.tau == [0.0, 0.0] and s.mode is Mode.INACTIVE
    assert s.check_stale(10_000 * MS) is None


def test_a_state_law_14_cannot_use_is_a_drop_with_zero_torque_after_tracking_began():
    s, _ = session()
    s.on_reference(window(), 0)
    s.on_state(10 * MS, 10 * MS, Q0, QD0)
    bad = s.on_state(20 * MS, 20 * MS, [1e308, 1e308, 1e308], [1e308, 1e308, 1e308])
    assert bad.kind is Kind.ZERO and bad.drop[0] == "non_finite_result"
    fresh, _ = session()
    fresh.on_reference(window(), 0)
    early = fresh.on_state(20 * MS, 20 * MS, [1e308] * 3, [1e308] * 3)
    assert early.kind is Kind.NOTHING and early.drop[0] == "non_finite_result"


def test_invalid_windows_are_dropped_and_missing_derivatives_said_once():
    s, _ = session()
    bad = s.on_reference(window(times_s=(0.0, 0.0)), 0)
    assert bad.drop[0] == "invalid" and s.trajectory is None
    first = s.on_reference(window(derivatives=False), 0)
    assert first.derived == ("velocities", "accelerations")
    assert s.on_reference(window(derivatives=False), 0).derived == ()
    assert s.counts["references"] == 2


def test_policy_from_parameter_values():
    from nhsmc_ros.core.node_params import node_specs

    values = {name: spec.default for name, spec in node_specs("smc_node", "wmr").items()}
    assert SessionPolicy.from_values(values) == SessionPolicy()
