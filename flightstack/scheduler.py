"""Fixed-rate ticks on absolute deadlines, with timing statistics (the real-time mode's clock).

Tick k is due at t_0 + k T on the monotonic clock. ``wait()`` sleeps until a margin
before the deadline, then spins through the margin polling the clock: the OS wakes a
sleeper late by tens to hundreds of microseconds, and the spin absorbs that. The margin is
measured (``spin_s=None``, the default): it starts at ``INITIAL_SPIN_S`` and, every
``MARGIN_WINDOW`` ticks, becomes the 99th percentile of how late the sleeps of that window
woke plus ``MARGIN_PAD_S``, within [``MIN_SPIN_S``, ``MAX_SPIN_S``] and a quarter period, so a loop spins no
longer than this machine's wake-ups need and leaves the rest of the CPU to the other
process; a number fixes it. Deadlines are absolute, so an error does not accumulate: a
late tick does not push the next ones back. A tick that starts more than a whole period
late is an overrun; the schedule then skips the missed deadlines rather than running them
back to back.

``TimingStats`` keeps the period error (actual start minus deadline), the compute time of
the ticks, the time each wait spun and how late each sleep woke in fixed memory
(``histogram.LogHistogram``: a day-long run does not grow it), and summarizes them as
p50 / p99 / max, the overrun count, the fraction of the run spent spinning and the margin.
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


INITIAL_SPIN_S = 300e-6
"""the spin margin until the first window of wake-ups is measured [s]"""
MIN_SPIN_S = 50e-6
MAX_SPIN_S = 500e-6
"""the margin's bounds [s] (and at most a quarter period): wake-ups later than the upper one are a preempted
virtual CPU, which no spinning catches"""
MARGIN_PAD_S = 20e-6
"""added to the measured 99th percentile of the wake-up lateness [s]"""
MARGIN_WINDOW = 250
"""wake-ups between two measurements of the margin"""


@dataclass
class TimingStats:
    period_error_us: LogHistogram = field(default_factory=LogHistogram)
    """actual tick start minus its deadline [us]; ``.last``: the last tick's"""
    compute_us: LogHistogram = field(default_factory=LogHistogram)
    spin_us: LogHistogram = field(default_factory=LogHistogram)
    """per tick, how long the wait polled the clock before the deadline [us]"""
    wake_late_us: LogHistogram = field(default_factory=LogHistogram)
    """per sleep, how late it woke against the time it was asked to end [us]"""
    overruns: int = 0
    spin_s: float = 0.0
    """the time spent spinning in all [s]"""
    elapsed_s: float = 0.0
    """from the first tick's start to the last's [s]"""
    margin_us: float = math.nan
    """the spin margin in force at the end [us]"""

    def summary(self) -> dict:
        return {
            "ticks": self.period_error_us.count,
            **{f"period_error_us_{k}": v for k, v in self.period_error_us.summary().items()},
            "overruns": self.overruns,
            **{f"compute_us_{k}": v for k, v in self.compute_us.summary().items()},
            **{f"spin_us_{k}": v for k, v in self.spin_us.summary().items()},
            **{f"wake_late_us_{k}": v for k, v in self.wake_late_us.summary().items()},
            "spin_fraction": self.spin_s / self.elapsed_s if self.elapsed_s > 0 else math.nan,
            "spin_margin_us": self.margin_us,
        }


class DeadlineScheduler:
    def __init__(self, rate_hz: float, spin_s: float | None = None, clock=time.monotonic, sleep=time.sleep):
        """``spin_s``: the margin before each deadline spent polling the clock [s]; None measures it."""
        if not rate_hz > 0:
            raise ValueError(f"rate must be positive, got {rate_hz!r}")
        if spin_s is not None and not spin_s >= 0:
            raise ValueError(f"the spin margin must be >= 0 s, got {spin_s!r}")
        self.period_s = 1.0 / rate_hz
        self.measured = spin_s is None
        """the margin is measured from the wake-ups (else fixed at ``spin_s``)"""
        self.spin_s = min(INITIAL_SPIN_S, self.period_s / 4) if spin_s is None else spin_s
        self._clock, self._sleep = clock, sleep
        self._start: float | None = None
        self._window = LogHistogram()
        """this window's wake-up lateness [us]"""
        self.k = 0
        self.stats = TimingStats(margin_us=self.spin_s * 1e6)

    def wait(self, idle=None) -> float:
        """Block until the next tick's deadline; return how late it started [s] (>= 0).

        ``idle(until)``, when given, is called instead of sleeping: it may do work (read a
        socket) but must return by the monotonic time ``until``."""
        now = self._clock()
        if self._start is None:
            self._start = now
        deadline = self._start + self.k * self.period_s
        if deadline - now > self.spin_s:
            until = deadline - self.spin_s
            if idle is None:
                self._sleep(until - now)
            else:
                idle(until)
            woke_late_us = max(self._clock() - until, 0.0) * 1e6
            self.stats.wake_late_us.add(woke_late_us)
            self._window.add(woke_late_us)
        spin_from = t = self._clock()
        while t < deadline:
            t = self._clock()
        late, spun = t - deadline, t - spin_from
        self.stats.spin_us.add(spun * 1e6)
        self.stats.spin_s += spun
        self.stats.elapsed_s = t - self._start
        if late > self.period_s:  # missed whole periods: count it, skip ahead instead of bunching up
            self.stats.overruns += 1
            self.k += int(late // self.period_s)
        self.stats.period_error_us.add(late * 1e6)
        self.k += 1
        if self.measured and self._window.count >= MARGIN_WINDOW:
            self._measure_margin()
        return late

    def _measure_margin(self) -> None:
        """The margin from this window's wake-ups: their 99th percentile plus the pad, within its bounds."""
        margin = self._window.quantile(0.99) * 1e-6 + MARGIN_PAD_S
        self.spin_s = min(max(margin, MIN_SPIN_S), MAX_SPIN_S, self.period_s / 4)
        self.stats.margin_us = self.spin_s * 1e6
        self._window = LogHistogram()

    def record_compute(self, seconds: float) -> None:
        self.stats.compute_us.add(seconds * 1e6)
