"""Fixed-rate ticks on absolute deadlines, with timing statistics (the real-time mode's clock).

Tick k is due at t_0 + k T on the monotonic clock. ``wait()`` sleeps until ``spin_s``
before the deadline, then spins (the OS wakes a sleeper late by tens to hundreds of
microseconds; the last stretch is spent polling the clock). Deadlines are absolute, so
an error does not accumulate: a late tick does not push the next ones back. A tick that
starts more than a whole period late is an overrun; the schedule then skips the missed
deadlines rather than running them back to back.

``TimingStats`` keeps the period error (actual start minus deadline) and the compute time
of the ticks in fixed memory (``histogram.LogHistogram``: a day-long run does not grow it),
and summarizes them as p50 / p99 / max and the overrun count.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from flightstack.histogram import LogHistogram


def distribution(values, empty=math.nan) -> dict[str, float]:
    """{"p50", "p99", "max"} of the finite ``values``; each ``empty`` when there are none."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"p50": empty, "p99": empty, "max": empty}
    return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)), "max": float(x.max())}


@dataclass
class TimingStats:
    period_error_us: LogHistogram = field(default_factory=LogHistogram)
    """actual tick start minus its deadline [us]; ``.last``: the last tick's"""
    compute_us: LogHistogram = field(default_factory=LogHistogram)
    overruns: int = 0

    def summary(self) -> dict:
        return {
            "ticks": self.period_error_us.count,
            **{f"period_error_us_{k}": v for k, v in self.period_error_us.summary().items()},
            "overruns": self.overruns,
            **{f"compute_us_{k}": v for k, v in self.compute_us.summary().items()},
        }


class DeadlineScheduler:
    def __init__(self, rate_hz: float, spin_s: float = 300e-6, clock=time.monotonic, sleep=time.sleep):
        if not rate_hz > 0:
            raise ValueError(f"rate must be positive, got {rate_hz!r}")
        self.period_s = 1.0 / rate_hz
        self.spin_s = spin_s
        self._clock, self._sleep = clock, sleep
        self._start: float | None = None
        self.k = 0
        self.stats = TimingStats()

    def wait(self, idle=None) -> float:
        """Block until the next tick's deadline; return how late it started [s] (>= 0).

        ``idle(until)``, when given, is called instead of sleeping: it may do work (read a
        socket) but must return by the monotonic time ``until``."""
        now = self._clock()
        if self._start is None:
            self._start = now
        deadline = self._start + self.k * self.period_s
        if deadline - now > self.spin_s:
            if idle is None:
                self._sleep(deadline - now - self.spin_s)
            else:
                idle(deadline - self.spin_s)
        while self._clock() < deadline:
            pass
        late = self._clock() - deadline
        if late > self.period_s:  # missed whole periods: count it, skip ahead instead of bunching up
            self.stats.overruns += 1
            self.k += int(late // self.period_s)
        self.stats.period_error_us.add(late * 1e6)
        self.k += 1
        return late

    def record_compute(self, seconds: float) -> None:
        self.stats.compute_us.add(seconds * 1e6)
