"""Loop health from stamps and receive times (the figures of bench_loop.py and soak.py)."""

import numpy as np

from nhsmc_ros.analysis import answer_latency, loop_health, newer_than_before

MS = 1_000_000


def test_latency_is_per_state_first_answer_and_missing_is_nan():
    states = np.arange(10, dtype=np.int64) * MS
    answered = [0, 1, 2, 2, 4, 5, 6, 7, 8, 9]  # state 3 unanswered, state 2 answered twice
    torque_stamps = np.array(answered, dtype=np.int64) * MS
    delay = np.full(len(answered), 400_000)
    delay[3] = 100_000  # the second answer of state 2 came first
    delay[4] = 1_500_000  # state 4 answered after the next state
    torque_log = torque_stamps + delay
    order = np.argsort(torque_log, kind="stable")
    lat = answer_latency(states, torque_stamps[order], torque_log[order])
    assert np.isnan(lat[3]) and np.count_nonzero(np.isnan(lat)) == 1
    np.testing.assert_allclose(lat[[0, 2, 4, 9]], [0.4e-3, 0.1e-3, 1.5e-3, 0.4e-3])
    health = loop_health(states, torque_stamps[order], torque_log[order], np.zeros((10, 2)))
    assert health["answered_share"] == 0.9 and health["unanswered_states"] == 1
    assert health["on_time_share"] == 0.8 and health["late_torques"] == 1
    assert health["latency_max_ms"] == 1.5


def test_no_torque_at_all():
    states = np.arange(5, dtype=np.int64) * MS
    none = np.zeros(0, dtype=np.int64)
    assert np.isnan(answer_latency(states, none, none)).all()


def test_a_stalled_process_is_an_interruption():
    """More than INTERRUPTION_PERIODS without a state (stalled plant) or without a torque
    answering one (stalled controller), or a first answer that late, counts; a few late
    periods do not, nor a recorder that received the torques late (its receive times have the
    gap, the stamps do not)."""
    from nhsmc_ros.analysis import INTERRUPTION_PERIODS

    states = np.arange(200, dtype=np.int64) * MS
    states[100:] += 300 * MS  # the plant stood still for 0.3 s
    torque_log = states + 400_000
    torque_log[150:] += 5 * MS  # answers 5 periods late
    health = loop_health(states, states, torque_log, np.ones((200, 2)))
    assert health["interruptions"] == 1 and abs(health["max_state_gap_s"] - 0.301) < 1e-12
    assert abs(health["longest_interruption_s"] - 0.301) < 1e-12
    assert np.allclose(health["interruption_spans_s"], [[0.099, 0.4]])
    answered = np.r_[states[:50], states[50 + INTERRUPTION_PERIODS + 1:]]
    health = loop_health(states, answered, answered + 400_000, np.ones((len(answered), 2)))
    assert health["interruptions"] == 2  # the controller skipped 21 states too
    calm = loop_health(states[:100], states[:100], states[:100] + 400_000, np.ones((100, 2)))
    assert calm["interruptions"] == 0 and calm["longest_interruption_s"] == 0.0
    late_recorder = states[:100] + 400_000
    late_recorder[50:] += 200 * MS
    assert loop_health(states[:100], states[:100], late_recorder,
                       np.ones((100, 2)))["interruptions"] == 0
    stalled_start = loop_health(states[:100], states[:100], states[:100] + 300 * MS,
                                np.ones((100, 2)), first_state_ns=0)
    assert stalled_start["interruptions"] == 1  # the first state answered 0.3 s late
    assert np.allclose(stalled_start["interruption_spans_s"], [[0.0, 0.3]])
    refused = loop_health(states[30:100], states[30:100], states[30:100] + 400_000,
                          np.ones((70, 2)), first_state_ns=0, origin_ns=30 * MS)
    assert refused["interruptions"] == 1  # old states refused: the first answer came late
    assert np.allclose(refused["interruption_spans_s"], [[-0.03, 0.0004]])


def test_one_sample_per_stamp_the_first_and_none_older_than_one_before():
    """A resent state, the first state repeated while a lockstep plant holds, and the SMC's
    zero torque at deactivation (stamped with the last /clock, older than its last answer or
    equal to it) are no samples; an unusable message does not move the bar."""
    stamps = np.array([0, 0, 0, 1, 2, 2, 5, 3, 5, 9, 6, 7])
    usable = np.ones(len(stamps), dtype=bool)
    usable[9] = False  # e.g. a non-finite value
    keep = newer_than_before(stamps, usable) & usable
    assert stamps[keep].tolist() == [0, 1, 2, 5, 6, 7]
    assert np.flatnonzero(keep).tolist() == [0, 3, 4, 6, 10, 11]
    assert newer_than_before(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)).size == 0
