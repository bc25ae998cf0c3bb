"""Latency percentiles in constant memory (the plant's /diagnostics)."""

import numpy as np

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
