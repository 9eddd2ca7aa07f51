"""The absolute-deadline scheduler, on a simulated clock (deterministic) and briefly on the real one."""

import time

import pytest

from flightstack.scheduler import MARGIN_WINDOW, MAX_SPIN_S, DeadlineScheduler


class FakeClock:
    """A clock that sleeping advances, with an oversleep (fixed, or a function of the sleep's number), and that
    spinning advances by 1 us."""

    def __init__(self, oversleep_s=0.0):
        self.t, self.oversleep, self.sleeps = 100.0, oversleep_s, 0

    def now(self):
        self.t += 1e-6  # every look at the clock costs a microsecond
        return self.t

    def sleep(self, s):
        over = self.oversleep(self.sleeps) if callable(self.oversleep) else self.oversleep
        self.sleeps += 1
        self.t += s + over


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


def test_the_margin_is_measured_from_the_wake_ups_and_only_it_is_spun():
    """Woken 100 us late every time (plus the microsecond a look at the clock costs), the margin becomes that plus
    the 20 us pad, and each tick spins only the rest: about 20 us of each 4 ms period where a fixed 300 us
    margin spins 200 us; every tick still starts on time."""
    measured, fixed = FakeClock(oversleep_s=100e-6), FakeClock(oversleep_s=100e-6)
    s = DeadlineScheduler(250.0, clock=measured.now, sleep=measured.sleep)
    f = DeadlineScheduler(250.0, spin_s=300e-6, clock=fixed.now, sleep=fixed.sleep)
    assert s.spin_s == pytest.approx(300e-6)  # before anything is measured
    for _ in range(2000):
        s.wait()
        f.wait()
    summary, fixed_summary = s.stats.summary(), f.stats.summary()
    assert summary["spin_margin_us"] == pytest.approx(121.0, rel=0.02)  # 100 + 1 us of clock reads + 20 us pad
    assert summary["period_error_us_max"] < 10 and s.stats.overruns == 0
    assert summary["wake_late_us_p50"] == pytest.approx(101.0, rel=0.02)
    assert summary["spin_us_p50"] == pytest.approx(20.0, abs=3.0)
    assert fixed_summary["spin_us_p50"] == pytest.approx(200.0, rel=0.02)
    # the fraction of the run spent spinning: 200 us of each 4000 us period over the first window (the initial
    # 300 us margin), then about 20 us
    assert summary["spin_fraction"] == pytest.approx(
        (MARGIN_WINDOW * 200.0 + (2000 - MARGIN_WINDOW) * 20.0) / (2000 * 4000.0), rel=0.1)
    assert fixed_summary["spin_fraction"] == pytest.approx(200.0 / 4000.0, rel=0.05)


def test_a_margin_covering_the_wake_ups_it_measured_starts_every_tick_on_time():
    """Wake-ups spread evenly over 0..200 us: the margin becomes their 99th percentile (about 198 us) plus the pad,
    more than the latest wake-up, so no tick starts late; wake-ups of 2 ms (a preempted virtual CPU) are not
    chased: the margin stops at MAX_SPIN_S and those ticks start late."""
    spread = FakeClock(oversleep_s=lambda n: (n * 37 % 201) * 1e-6)
    s = DeadlineScheduler(250.0, clock=spread.now, sleep=spread.sleep)
    for _ in range(2000):
        s.wait()
    assert 198 + 20 <= s.stats.margin_us <= 1.03 * (200 + 1 + 20)
    assert s.stats.period_error_us.max < 10 and s.stats.overruns == 0

    slow = FakeClock(oversleep_s=2e-3)
    s = DeadlineScheduler(250.0, clock=slow.now, sleep=slow.sleep)
    for _ in range(1000):
        s.wait()
    assert s.stats.margin_us == pytest.approx(MAX_SPIN_S * 1e6)
    assert s.stats.period_error_us.last == pytest.approx(2000 - 500, rel=0.02)


def test_a_fixed_margin_is_kept_and_a_negative_one_is_refused():
    clock = FakeClock(oversleep_s=100e-6)
    s = DeadlineScheduler(250.0, spin_s=150e-6, clock=clock.now, sleep=clock.sleep)
    for _ in range(600):
        s.wait()
    assert s.spin_s == 150e-6 and s.stats.margin_us == pytest.approx(150.0)
    with pytest.raises(ValueError, match="spin margin"):
        DeadlineScheduler(250.0, spin_s=-1e-6)
