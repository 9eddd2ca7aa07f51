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
    for side in ("sitl_period_error_us", "vehicle_period_error_us"):  # both keep their 250 Hz: the median tick
        assert 0.0 <= r[side]["p50"] < 4000.0, (side, r[side])  # starts at its deadline, within one 4 ms period
    assert plot.stat().st_size > 20_000 and plot.read_bytes()[:4] == b"\x89PNG"


def test_lockstep_refuses_an_impaired_link_and_bad_settings_are_named():
    proc = sitl("serve", "--link-drop", "0.1", timeout=60)
    assert proc.returncode == 2 and "need real time" in proc.stderr
    proc = sitl("timing", "--link-drop", "1.5", timeout=60)
    assert proc.returncode == 2 and "--link-drop" in proc.stderr and "Traceback" not in proc.stderr
