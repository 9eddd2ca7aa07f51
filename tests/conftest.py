"""Shared test settings: hypothesis profiles, and how tests share the machine when pytest-xdist runs them in parallel.

``pytest -q`` runs the suite on as many workers as the machine has CPUs (``-n auto`` in
``pyproject.toml``). Most tests only compute, or run lockstep processes that wait on each other
and on no clock, and may run side by side. A test marked ``exclusive`` measures or depends on the
wall clock (real-time flights, timing runs, retries through a lossy link, the largest tick of a
loop) and runs alone: every test holds a shared lock while it runs and an exclusive test holds it
exclusively, so that it waits for the test on the other worker to end and none starts meanwhile.
The lock is taken outside pytest-timeout's timer (the test's timeout counts from when it runs).
A second lock, taken briefly by every test before the first, makes a waiting exclusive test go
next instead of waiting behind a stream of short shared ones.

Each worker runs on a CPU of its own, and the processes its tests start inherit it: a lockstep
flight's two processes then share one CPU, as ``sitl demo`` and ``gcs demo`` pin them
(``sitl.processes.lockstep_cpu``), instead of every worker's flights piling onto the first CPU.
An exclusive test has the machine to itself and runs on every CPU.
"""

import fcntl
import os
import tempfile
from contextlib import ExitStack
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", max_examples=200, deadline=None)
settings.register_profile("dev", max_examples=100, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))


ALL_CPUS = frozenset(os.sched_getaffinity(0))


def pytest_configure(config):
    worker = os.environ.get("PYTEST_XDIST_WORKER")  # gw0, gw1, ...
    if worker is not None:
        cpus = sorted(ALL_CPUS)
        os.sched_setaffinity(0, {cpus[int(worker.removeprefix("gw")) % len(cpus)]})


def _lock_file(stack: ExitStack, name: str):
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID", "serial")
    return stack.enter_context(open(Path(tempfile.gettempdir()) / f"flightstack-tests-{run}.{name}", "a"))


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    if "PYTEST_XDIST_WORKER" not in os.environ:  # one process: nothing runs beside a test
        yield
        return
    exclusive = item.get_closest_marker("exclusive") is not None
    own_cpus = os.sched_getaffinity(0)
    with ExitStack() as stack:
        turn, machine = _lock_file(stack, "turn"), _lock_file(stack, "machine")
        fcntl.flock(turn, fcntl.LOCK_EX)
        fcntl.flock(machine, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        fcntl.flock(turn, fcntl.LOCK_UN)
        if exclusive:
            os.sched_setaffinity(0, ALL_CPUS)
        try:
            yield  # the files close, and the locks go, when the test and its teardown are done
        finally:
            os.sched_setaffinity(0, own_cpus)
