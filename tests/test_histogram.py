"""The streaming histogram against the samples it summarizes: numpy's order statistics and percentiles."""

import math
import tracemalloc

import numpy as np
import pytest

from flightstack.histogram import LogHistogram

R = 0.01
BOUND = math.sqrt(1 + R) - 1
"""a bin's centre is within this of every value in the bin, relatively: the widest bin [a, a (1 + R)) about its
geometric mean"""


def filled(values, **kw) -> LogHistogram:
    h = LogHistogram(resolution=R, **kw)
    for v in values:
        h.add(float(v))
    return h


@pytest.mark.parametrize("seed", range(4))
def test_quantiles_are_the_order_statistic_within_half_a_bin(seed):
    rng = np.random.default_rng(seed)
    x = rng.lognormal(mean=math.log(1500.0), sigma=1.5, size=int(rng.integers(1, 5000)))  # timings [us]
    h = filled(x)
    s = np.sort(x)
    for q in (0.0, 0.1, 0.5, 0.9, 0.99, 1.0):
        exact = s[math.floor(q * (len(s) - 1))]
        assert h.quantile(q) == pytest.approx(exact, rel=BOUND * (1 + 1e-9))
    assert h.max == s[-1] and h.min == s[0] and h.count == len(x) and h.last == x[-1]


def test_on_a_timing_run_it_reports_what_numpy_percentile_does():
    x = np.random.default_rng(7).gamma(2.0, 400.0, size=100_000)  # 100 000 ticks' period error [us]
    s = filled(x).summary()
    for key, q in (("p50", 50), ("p99", 99)):
        assert s[key] == pytest.approx(np.percentile(x, q), rel=BOUND + 1e-3)
    assert s["max"] == x.max()


def test_values_below_lo_are_within_lo_and_above_hi_are_clamped_to_the_max():
    h = filled([0.0, 0.01, 0.05], lo=0.1, hi=10.0)
    assert abs(h.quantile(0.5) - 0.01) <= 0.1 and h.quantile(0.0) == 0.0
    h = filled([50.0, 60.0, 70.0], lo=0.1, hi=10.0)
    assert h.quantile(0.5) == 70.0 and h.max == 70.0  # one bin above hi: its values read as the largest


def test_non_finite_values_are_not_counted_and_an_empty_histogram_says_so():
    h = filled([math.nan, math.inf, -math.inf])
    assert h.count == 0 and math.isnan(h.quantile(0.5)) and math.isinf(h.last)
    assert h.summary(None) == {"p50": None, "p99": None, "max": None}
    h.add(5.0)
    assert h.summary() == {"p50": 5.0, "p99": 5.0, "max": 5.0}


def test_bad_arguments_are_refused():
    for kw in ({"lo": 0.0}, {"lo": 2.0, "hi": 1.0}, {"resolution": 0.0}, {"resolution": 1.0}):
        with pytest.raises(ValueError):
            LogHistogram(**kw)
    with pytest.raises(ValueError):
        LogHistogram().quantile(1.5)


def test_memory_does_not_grow_with_the_samples():
    h = LogHistogram()
    values = np.random.default_rng(1).lognormal(7.0, 2.0, size=200_000).tolist()
    for v in values[:1000]:
        h.add(v)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for v in values[1000:]:
        h.add(v)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    # at most one int object per bin (a count past 256 is an object of its own): bounded by the bins, not the
    # 199 000 samples, whose list alone would hold 1.6 MB of pointers
    assert grown <= 32 * len(h.counts)
