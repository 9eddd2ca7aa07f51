"""The worker that takes planning off the tick: results and errors handed back, nothing waits, nothing outlives the
vehicle."""

import math
import os
import subprocess
import sys
import time

import pytest

from flightstack.link.background import BackgroundWork, Done


def collect(work, n, timeout_s=30.0):
    deadline, done = time.monotonic() + timeout_s, []
    while len(done) < n:
        assert time.monotonic() < deadline, "no result"
        done += work.finished()
        time.sleep(0.01)
    return done


@pytest.mark.timeout(60)
@pytest.mark.parametrize("in_thread", [False, True])
def test_jobs_run_in_order_and_hand_back_their_results_and_errors(in_thread):
    work = BackgroundWork(in_thread=in_thread)
    try:
        t0 = time.perf_counter()
        assert work.finished() == []  # nothing yet, at once
        work.submit("sqrt", math.sqrt, 16.0)
        work.submit("bad", math.sqrt, -1.0)
        assert work.pending("sqrt") and work.pending("bad") and time.perf_counter() - t0 < 0.5
        done = collect(work, 2)
        assert [d.key for d in done] == ["sqrt", "bad"] and done[0] == Done("sqrt", 4.0)
        assert isinstance(done[1].error, ValueError) and done[1].result is None
        assert not work.pending("sqrt") and work.finished() == []
    finally:
        work.close()


@pytest.mark.timeout(60)
def test_the_worker_process_runs_on_every_cpu_at_a_lower_priority():
    work = BackgroundWork()
    try:
        work.submit("where", os.sched_getaffinity, 0)
        work.submit("nice", os.nice, 0)
        done = {d.key: d.result for d in collect(work, 2)}
    finally:
        work.close()
    assert done["where"] == set(range(os.cpu_count())) and done["nice"] == os.nice(0) + 10


@pytest.mark.timeout(60)
def test_the_worker_process_ends_when_the_vehicle_is_killed(tmp_path):
    """A killed vehicle cannot stop its daemon: the worker notices and ends, even in the middle of a long job."""
    script = tmp_path / "vehicle.py"
    script.write_text(  # guarded: a spawned worker imports the main module again
        "import os, sys, time\n"
        "from flightstack.link.background import BackgroundWork\n"
        "if __name__ == '__main__':\n"
        "    work = BackgroundWork()\n"
        "    work.submit('pid', os.getpid)\n"
        "    while not (done := work.finished()):\n"
        "        time.sleep(0.01)\n"
        "    print(done[0].result, flush=True)\n"
        "    work.submit('long', time.sleep, 600)\n"
        "    time.sleep(600)\n")
    vehicle = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(vehicle.stdout.readline())
        os.kill(vehicle.pid, 9)
        vehicle.wait(10)
        deadline = time.monotonic() + 10
        while os.path.exists(f"/proc/{worker}") and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not os.path.exists(f"/proc/{worker}")
    finally:
        if vehicle.poll() is None:
            vehicle.kill()


def _slow_warm_up() -> None:
    time.sleep(0.5)


@pytest.mark.timeout(60)
def test_the_vehicle_can_wait_for_the_warm_up_and_it_is_never_taken_for_a_job():
    """flightstack run waits for it before its first tick (a client's first upload otherwise paid for the worker's
    imports, and MAVSDK's START right after was refused)."""
    work = BackgroundWork(warm_up=_slow_warm_up)
    try:
        work.submit("early", math.sqrt, 9.0)  # queued behind the warm-up
        assert not work.warm
        work.wait_warm(30)
        assert work.warm
        assert [d.key for d in collect(work, 1)] == ["early"] and work.finished() == []
        with pytest.raises(TimeoutError, match="not ready within"):
            BackgroundWork(in_thread=True, warm_up=lambda: time.sleep(5)).wait_warm(0.1)
    finally:
        work.close()
