"""The loop's latency histogram: exact to its bin, bounded, and NaN-proof."""

import math

from smlc_rover.service.latency import BIN_US, TOP_US, LatencyHistogram


def test_percentiles_are_exact_to_a_bin_and_the_maximum_is_kept():
    hist = LatencyHistogram()
    for us in range(1, 101):  # 1..100 us
        hist.add(float(us) - 0.5)
    assert hist.summary() == {"steps": 100, "p50_us": 50.0, "p99_us": 99.0, "max_us": 99.5}


def test_outliers_share_the_last_bin_and_bad_values_are_ignored():
    hist = LatencyHistogram()
    for value in (10.0, 3 * TOP_US, math.nan, -1.0, math.inf):
        hist.add(value)
    assert hist.count == 2 and hist.max_us == 3 * TOP_US
    assert hist.percentile(50) == 10.0 + BIN_US and hist.percentile(100) == 3 * TOP_US
    assert math.isnan(LatencyHistogram().percentile(50))
