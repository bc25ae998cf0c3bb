"""Latency percentiles in constant memory (the plant's /diagnostics); the tracking metrics
against numpy."""

import numpy as np
import pytest

from nhsmc_ros.core.metrics import LatencyHistogram


def test_histogram_percentiles_match_numpy_within_one_bin():
    rng = np.random.default_rng(3)
    values = (rng.gamma(4.0, 100_000.0, 20_000)).astype(int)  # ns, median near 0.37 ms
    hist = LatencyHistogram()
    for v in values.tolist():
        hist.add(v)
    for q in (50, 99):
        assert abs(hist.percentile_ms(q) - np.percentile(values, q) * 1e-6) <= 0.01
    assert hist.max_ns == values.max()
    summary = hist.summary()
    assert set(summary) == {"latency_p50_ms", "latency_p99_ms", "latency_max_ms"}


def test_histogram_clamps_and_empty():
    hist = LatencyHistogram(bins=10)
    assert hist.percentile_ms(50) is None and hist.summary() == {}
    hist.add(-5)
    hist.add(10**9)
    assert hist.counts[0] == 1 and hist.counts[-1] == 1 and hist.max_ns == 10**9


def test_loop_health_judges_each_window_alone():
    from nhsmc_ros.core.metrics import LoopHealth

    health = LoopHealth(0.95, 0.001)
    health.add_periods(100, False)  # the start: not judged
    assert health.close_window() == []
    for _ in range(1000):
        health.add_periods(1, True)
        health.add_latency(400_000)
    assert health.close_window() == []
    for k in range(1000):
        health.add_periods(1, k % 10 != 0)  # 90 % in time
        health.add_latency(400_000 if k % 10 else 3_000_000)
    problems = health.close_window()
    assert len(problems) == 2
    assert problems[0].startswith("90.0% of 1000 periods answered in time (< 95%)")
    assert problems[1] == "p99 latency 3.005 ms (> 1 ms)"  # 10 us bins: the bin centre
    assert health.close_window() == []  # an empty window judges nothing
    health.add_periods(336, False)  # one stall of 336 periods
    health.add_periods(664, True)
    assert health.close_window() == ["0.1% of 1000 periods answered in time (< 95%)"]


def test_loop_health_threshold_zero_share_is_off():
    from nhsmc_ros.core.metrics import LoopHealth

    health = LoopHealth(0.0, 1.0)
    health.close_window()
    health.add_periods(1, True)
    health.close_window()
    health.add_periods(100, False)
    health.add_latency(5_000_000)  # answered, late
    assert health.close_window() == []


def test_loop_health_tells_no_answer_at_all_from_late_answers():
    """A window without a single torque: no controller answers (a deactivated one), said as
    such and not as a share answered in time; late answers stay a share."""
    from nhsmc_ros.core.metrics import LoopHealth

    for share in (0.95, 0.0):
        health = LoopHealth(share, 1.0)
        health.add_periods(10, True)
        health.close_window()
        health.add_periods(1000, False)
        assert health.close_window() == ["no torque for 1000 periods"] and health.unanswered
        health.add_periods(300, False)  # still absent, then back: not judged
        health.add_latency(300_000)
        for _ in range(700):
            health.add_periods(1, False)
            health.add_latency(3_000_000)  # answered, late
        said = health.close_window()
        assert not health.unanswered
        assert said == (["0.0% of 700 periods answered in time (< 95%)"] if share else []), said


def test_loop_health_judges_a_controller_leaving_by_its_absence_not_as_lateness():
    from nhsmc_ros.core.metrics import LoopHealth

    health = LoopHealth(0.95, 1.0)
    health.add_periods(10, True)
    health.close_window()
    for k in range(1000):  # answered until it is deactivated at k = 600
        health.add_periods(1, k < 600)
        if k < 600:
            health.add_latency(300_000)
    assert health.close_window() == []
    health.add_periods(1000, False)
    assert health.close_window() == ["no torque for 1000 periods"]
    for k in range(1000):  # back at k = 250
        health.add_periods(1, k >= 250)
        if k >= 250:
            health.add_latency(300_000)
    assert health.close_window() == [] and not health.unanswered
    for k in range(1000):  # a stall across the boundary is judged in the next window
        health.add_periods(1, k < 800)
        if k < 800:
            health.add_latency(300_000)
    assert health.close_window() == []
    for k in range(1000):
        health.add_periods(1, k >= 100)
        if k >= 100:
            health.add_latency(300_000)
    assert health.close_window() == ["75.0% of 1200 periods answered in time (< 95%)"]


def test_loop_health_adds_every_window_to_the_run_totals():
    from nhsmc_ros.core.metrics import LoopHealth

    health = LoopHealth(0.95, 0.001)
    assert health.summary() == {"periods": 0, "answered_in_time": 0, "on_time_share": "n/a"}
    for window in range(3):
        for k in range(100):
            health.add_periods(1, k % 4 != 0)
            health.add_latency(500_000 + 1_000_000 * window)
        health.close_window()
    summary = health.summary()
    assert (summary["periods"], summary["answered_in_time"]) == (300, 225)
    assert summary["on_time_share"] == "0.75000"
    assert summary["latency_p50_ms"] == "1.505" and summary["latency_max_ms"] == "2.500"


def test_tracking_and_torque_metrics_against_numpy_on_a_simulated_run():
    """The metrics of a run recomputed here from its series: e' over t >= settle_s (and e'
    is the derivative of e: its integral), tau^2 dt and |d tau| / s with tau held
    between its samples."""
    from nhsmc_ros.core.config import scenario_from_params
    from nhsmc_ros.core.param_files import load_params_file
    from nhsmc_ros.resources import package_file

    sc = scenario_from_params({**load_params_file(package_file("config/paper.yaml")),
                               "simulation.duration": 2.0})
    rec = sc.simulate()
    m = sc.metrics(rec)
    after = rec.t >= rec.t[0] + m["settle_s"]
    assert after.any() and not after.all() and m["samples"] == len(rec.t)
    names = list(m["max_abs_edot_after_settle"])
    for i, z in enumerate(names):
        assert m["max_abs_edot_after_settle"][z] == np.abs(rec.e_dot[after, i]).max()
        assert m["max_abs_e_after_settle"][z] == np.abs(rec.e[after, i]).max()
        assert m["rms_e"][z] == pytest.approx(np.sqrt(np.mean(rec.e[after, i] ** 2)), rel=1e-12)
        ed = rec.e_dot[:, i]  # e' integrates to e (trapezoids; measured 1e-7 and 2.4e-7)
        integral = np.concatenate([[0.0], np.cumsum((ed[1:] + ed[:-1]) / 2 * np.diff(rec.t))])
        assert np.abs(rec.e[:, i] - rec.e[0, i] - integral).max() < 1e-6, z
    dt = np.diff(rec.t_tau)
    span = rec.t_tau[-1] - rec.t_tau[0]
    for j, a in enumerate(m["control_energy"]):
        assert m["control_energy"][a] == pytest.approx(np.sum(rec.tau[:-1, j] ** 2 * dt),
                                                       rel=1e-12)
        assert m["chattering_tv_per_s"][a] == pytest.approx(
            np.abs(np.diff(rec.tau[:, j])).sum() / span, rel=1e-12)
        assert m["max_abs_tau"][a] == np.abs(rec.tau[:, j]).max()
