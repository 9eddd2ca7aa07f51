"""Streaming p50 / p99 / max in fixed memory: a histogram with log-spaced bins.

A day-long real-time run takes millions of samples of each timing figure (period error, compute time per stage,
latency); keeping them all grows the processes by megabytes a minute. ``LogHistogram`` keeps a count per bin
instead, the bins growing by ``1 + resolution`` each from ``lo`` to ``hi`` (about 1850 counts for the defaults,
whatever the run's length), and the exact count, minimum, maximum and last value.

A quantile is the centre of the bin that holds the order statistic at rank floor(q (n - 1)) (the geometric mean of
the bin's edges), clamped to the exact minimum and maximum: within ``resolution / 2`` of that order statistic,
relatively, for values in [``lo``, ``hi``), and within ``lo`` of it below ``lo`` (those share one bin).
``numpy.percentile`` interpolates between that order statistic and the next, so for the many samples of a timing
run the two agree to about ``resolution / 2`` (``tests/test_histogram.py``). Values at or above
``hi`` share the last bin. Non-finite values are not counted, as ``scheduler.distribution`` leaves them out.
"""

from __future__ import annotations

import math
from itertools import accumulate


class LogHistogram:
    def __init__(self, lo: float = 0.1, hi: float = 1e8, resolution: float = 0.01):
        """Bins of relative width ``resolution`` over [``lo``, ``hi``), one below ``lo`` and one from ``hi`` up."""
        if not (0.0 < lo < hi and 0.0 < resolution < 1.0):
            raise ValueError(f"need 0 < lo < hi and 0 < resolution < 1, got lo={lo!r}, hi={hi!r}, "
                             f"resolution={resolution!r}")
        self.lo, self.hi = float(lo), float(hi)
        self._log_step = math.log1p(resolution)
        self._inner = math.ceil(math.log(hi / lo) / self._log_step)
        self.counts = [0] * (self._inner + 2)
        """counts[0]: below ``lo``; counts[i], 1 <= i <= inner: [lo (1 + r)^(i - 1), lo (1 + r)^i); the last: the rest"""
        self.count = 0
        self.min = math.inf
        self.max = -math.inf
        self.last = math.nan
        """the value added last (NaN and infinities too); NaN before the first"""

    def add(self, value: float) -> None:
        self.last = value
        if not math.isfinite(value):
            return
        if value < self.lo:
            i = 0
        elif value >= self.hi:
            i = self._inner + 1
        else:
            i = min(int(math.log(value / self.lo) / self._log_step) + 1, self._inner)
        self.counts[i] += 1
        self.count += 1
        self.min = min(self.min, value)
        self.max = max(self.max, value)

    def quantile(self, q: float) -> float:
        """The ``q`` quantile (0 <= q <= 1) of the finite values added; NaN when there are none."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"a quantile lies in [0, 1], got {q!r}")
        if self.count == 0:
            return math.nan
        rank = q * (self.count - 1)  # numpy's default: between the order statistics floor(rank) and ceil(rank)
        below = math.floor(rank)
        i = next(i for i, c in enumerate(accumulate(self.counts)) if c > below)
        if i == 0:
            centre = self.min
        elif i > self._inner:
            centre = self.max
        else:
            centre = self.lo * math.exp((i - 0.5) * self._log_step)
        return min(max(centre, self.min), self.max)

    def summary(self, empty: float | None = math.nan) -> dict[str, float | None]:
        """{"p50", "p99", "max"}, as ``scheduler.distribution`` gives them; each ``empty`` when nothing was added."""
        if self.count == 0:
            return {"p50": empty, "p99": empty, "max": empty}
        return {"p50": self.quantile(0.5), "p99": self.quantile(0.99), "max": self.max}
