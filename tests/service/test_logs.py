"""Loop statistics: quantiles in constant memory."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from offboard.service.logs import LoopStats, StreamingQuantiles


def test_streaming_quantiles_match_exact_percentiles_within_the_resolution() -> None:
    rng = np.random.default_rng(7)
    values = np.concatenate([rng.lognormal(np.log(150.0), 0.4, 50_000), rng.uniform(800.0, 5000.0, 500)])
    h = StreamingQuantiles()
    for v in values:
        h.add(float(v))
    assert h.count == values.size and h.max == values.max() and h.min == values.min()
    for q in (0.5, 0.9, 0.99):
        exact = float(np.quantile(values, q, method="inverted_cdf"))
        # within the resolution of the order statistics around rank q·n (the tail is sparse near p99)
        low = float(np.quantile(values, q - 2e-4, method="inverted_cdf")) * 0.995
        high = float(np.quantile(values, q + 2e-4, method="inverted_cdf")) * 1.005
        assert low <= h.quantile(q) <= high, (q, h.quantile(q), exact)
    assert h.quantile(0.5) == pytest.approx(float(np.median(values)), rel=0.005)


def test_streaming_quantiles_handle_zero_huge_and_nan_values() -> None:
    h = StreamingQuantiles()
    assert np.isnan(h.quantile(0.5))
    for v in (0.0, 0.0, 0.0, 1e12, float("nan")):
        h.add(v)
    assert h.count == 4 and h.quantile(0.5) == 0.0 and h.quantile(1.0) == 1e12


def test_loop_stats_memory_does_not_grow_with_the_number_of_steps() -> None:
    stats = LoopStats(period_s=0.004)

    def size() -> int:
        return sum(sys.getsizeof(h._counts) for h in (stats.latency_us, stats.jitter_us))

    for i in range(1000):
        stats.record(100.0 + i % 50, 3.0)
    before = size()
    for i in range(200_000):
        stats.record(100.0 + i % 50, 3.0 + i % 7)
    assert size() == before
    s = stats.summary()
    assert s["steps"] == 201_000 and s["latency_us_max"] == 149.0
    assert s["latency_us_p50"] == pytest.approx(124.5, rel=0.01) and s["jitter_us_p99"] == pytest.approx(9.0, rel=0.01)
    stats.record(5000.0, None)
    assert stats.overruns == 1 and stats.summary()["latency_us_max"] == 5000.0
