"""Loop health from stamps and receive times (the figures of bench_loop.py and soak.py)."""

import numpy as np

from nhsmc_ros.analysis import answer_latency, loop_health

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
