"""``sitl timing`` as a user runs it: both processes in real time, an impaired link, a report and a plot."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.exclusive  # both processes on the wall clock

HOP = "QGC WPL 110\n0\t0\t4\t16\t0\t0\t0\tnan\t0\t0\t2\t1\n1\t0\t4\t16\t0\t0\t0\tnan\t2\t1\t2.5\t1\n"


def sitl(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "sitl.cli", *args], capture_output=True, text=True, timeout=timeout,
                          check=False)


@pytest.mark.timeout(150)
def test_a_timing_run_over_an_impaired_link_reports_latency_drops_stages_and_tracking(tmp_path):
    mission = tmp_path / "hop.waypoints"
    mission.write_text(HOP)
    plot = tmp_path / "timing.png"
    proc = sitl("timing", "--mission", str(mission), "--duration", "3", "--link-latency", "2", "--link-jitter", "1",
                "--link-drop", "0.2", "--json", "--plot", str(plot))
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["ticks"] >= 3 * 250 and r["vehicle_reason"] == "duration reached"
    # each way 2..3 ms of link, so no answer can come back sooner than 4 ms after its sample
    assert r["latency_us"]["p50"] >= 4000
    assert 0.1 < r["dropped_down"] / r["ticks"] < 0.3 and r["dropped_up"] > 0
    assert r["missed_answers"] > 0.15 * r["ticks"]  # lost or later than one period
    assert set(r["stages_us"]) == {"estimate", "predict", "reference", "control", "mixer", "link"}
    assert r["tracking_rmse_m"] < 0.1  # degraded, not lost: the newest command still takes effect
    # the sitl keeps its 250 Hz: the median tick starts at its deadline, within one 4 ms period; the vehicle answers
    # each sample as it arrives (the default clock): it has no deadlines of its own
    assert 0.0 <= r["sitl_period_error_us"]["p50"] < 4000.0, r["sitl_period_error_us"]
    assert r["vehicle_clock"] == "sensors" and r["vehicle_period_error_us"]["p50"] is None
    assert plot.stat().st_size > 20_000 and plot.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.timeout(150)
def test_answering_each_sample_as_it_arrives_almost_every_answer_is_in_time_for_the_next_tick(tmp_path):
    """An answer is on its way within the vehicle's compute time (about 1 ms of the 4 ms period), so only a process
    that loses the CPU for most of a period misses a tick; on its own clock the vehicle keeps a phase offset to the
    sitl's and misses a large share (measured: 39 % over 10 minutes)."""
    mission = tmp_path / "hop.waypoints"
    mission.write_text(HOP)
    proc = sitl("timing", "--mission", str(mission), "--duration", "4", "--json")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["ticks"] >= 4 * 250 and r["vehicle_reason"] == "duration reached"
    assert r["missed_answers"] < 0.05 * r["ticks"], (r["missed_answers"], r["ticks"])
    assert r["latency_us"]["p50"] < 4000  # within the period: the answer is back before the next tick


def test_lockstep_refuses_an_impaired_link_and_bad_settings_are_named():
    proc = sitl("serve", "--link-drop", "0.1", timeout=60)
    assert proc.returncode == 2 and "need real time" in proc.stderr
    proc = sitl("timing", "--link-drop", "1.5", timeout=60)
    assert proc.returncode == 2 and "--link-drop" in proc.stderr and "Traceback" not in proc.stderr
