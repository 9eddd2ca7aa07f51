"""The absolute-deadline scheduler, on a simulated clock (deterministic) and briefly on the real one."""

import time

import pytest

from flightstack.scheduler import DeadlineScheduler


class FakeClock:
    """A clock that sleeping advances, with a fixed oversleep, and that spinning advances by 1 us."""

    def __init__(self, oversleep_s=0.0):
        self.t, self.oversleep = 100.0, oversleep_s

    def now(self):
        self.t += 1e-6  # every look at the clock costs a microsecond
        return self.t

    def sleep(self, s):
        self.t += s + self.oversleep


def test_deadlines_are_absolute_so_errors_do_not_accumulate():
    clock = FakeClock(oversleep_s=100e-6)  # the OS wakes us 100 us late, inside the 300 us spin window
    s = DeadlineScheduler(250.0, spin_s=300e-6, clock=clock.now, sleep=clock.sleep)
    starts = []
    for _ in range(1000):
        s.wait()
        starts.append(clock.t)
    # tick k starts at t0 + k / 250 within a few microseconds, also at the end
    assert starts[-1] - starts[0] == pytest.approx(999 / 250.0, abs=10e-6)
    assert s.stats.summary()["period_error_us_max"] < 10 and s.stats.overruns == 0


def test_a_long_stall_counts_as_an_overrun_and_skips_the_missed_deadlines():
    clock = FakeClock()
    s = DeadlineScheduler(250.0, clock=clock.now, sleep=clock.sleep)
    for _ in range(5):
        s.wait()
    clock.t += 0.0105  # a 10.5 ms stall: two and a half periods
    s.wait()
    assert s.stats.overruns == 1
    s.wait()  # the next tick is on the original grid again, not bunched behind the stall
    assert s.stats.period_error_us.last < 10


def test_on_the_real_clock_it_ticks_at_the_rate():
    s = DeadlineScheduler(500.0)
    t0 = time.monotonic()
    for _ in range(100):
        s.wait()
        s.record_compute(0.0)
    elapsed = time.monotonic() - t0
    assert 99 / 500.0 <= elapsed  # never early: tick 99 is not before its deadline
    summary = s.stats.summary()
    assert summary["ticks"] == 100 and summary["period_error_us_p50"] >= 0.0
