"""Slow work off the control tick: one worker, jobs submitted and collected without waiting.

The vehicle's tick must never wait on planning a mission (seconds for a long spline, under a
second for most). :class:`BackgroundWork` runs one job at a time on a worker; the tick submits
a job with :meth:`submit` and picks up what has finished with :meth:`finished`, each call
returning at once. A job is a module-level pure function of picklable arguments (planning,
computing references), and what it returns is handed over whole. As with every spawned
process, the program's main module must guard its entry point (``if __name__ == "__main__"``):
the worker imports it again.

The worker is a process of its own by default (``multiprocessing``, spawned, a daemon). A
thread would share the interpreter's lock with the tick, and a planner spends long stretches
in compiled code that holds it: measured, a 1000-item spline held single ticks for up to
105 ms (``tests/ground_station/test_large_mission.py`` flies that case). The process runs on
every CPU this machine has, whatever CPU the vehicle was pinned to, at a lower priority
(nice 10), so that where it shares a CPU with the loop the loop comes first. ``in_thread=True``
runs the same jobs on a thread instead, for tests that stand in for a job.

The worker reports when its warm-up is done (:meth:`BackgroundWork.wait_warm`); the vehicle
waits for that before its first tick, while it starts anyway: a cold worker imports numpy,
scipy, python-control and the planners, seconds at its low priority while the vehicle and the
simulator start, and a client that uploads and starts a mission the moment it sees the
vehicle (MAVSDK does) found its first plan still on the way.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any

NICE = 10
"""how much lower the worker process's priority is than the vehicle's"""


class WarmedUp:
    """The key of the Done the worker sends once its warm-up is over (a class: it unpickles as itself, and no job
    has it as its key)."""


@dataclass(frozen=True)
class Done:
    """A finished job: its ``key``, and its ``result`` or the ``error`` it raised."""

    key: Hashable
    result: Any = None
    error: Exception | None = None


def _work(todo, done, in_process: bool, warm_up) -> None:
    """The worker's loop: run each job, hand back its Done; None ends it."""
    if in_process:
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
        os.nice(NICE)
        threading.Thread(target=_end_with, args=(os.getppid(),), daemon=True).start()
    if warm_up is not None:
        warm_up()
    done.put(Done(WarmedUp))
    while (job := todo.get()) is not None:
        key, fn, args = job
        try:
            done.put(Done(key, fn(*args)))
        except Exception as exc:  # noqa: BLE001 - handed to the tick, which reports it
            done.put(Done(key, None, exc))


def _end_with(parent_pid: int) -> None:
    """In the worker process: end it as soon as the vehicle is gone (killed, it could not end its daemon)."""
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    os._exit(0)


class BackgroundWork:
    """``warm_up`` (a module-level function) runs on the worker before its first job: a new process imports
    the jobs' modules (numpy, scipy, the planners) when it first unpickles one, about a second, which
    would otherwise fall on the first job."""

    def __init__(self, *, in_thread: bool = False, warm_up: Callable[[], Any] | None = None) -> None:
        if in_thread:
            self._todo, self._done = queue.Queue(), queue.Queue()
            self._worker = threading.Thread(target=_work, args=(self._todo, self._done, False, warm_up),
                                            daemon=True)
        else:
            spawn = multiprocessing.get_context("spawn")  # no fork of a process with threads and sockets
            self._todo, self._done = spawn.Queue(), spawn.Queue()
            self._worker = spawn.Process(target=_work, args=(self._todo, self._done, True, warm_up), daemon=True,
                                         name="flightstack-planner")
        self._worker.start()
        self._keys: list[Hashable] = []
        """the jobs submitted and not yet collected, in order"""
        self._ready: list[Done] = []
        """finished jobs taken off the queue by :meth:`wait_idle`, for the next :meth:`finished`"""
        self.warm = False
        """the worker has done its warm-up (it has imported the jobs' modules)"""

    def _take(self, item: Done) -> None:
        if item.key is WarmedUp:
            self.warm = True
        else:
            self._ready.append(item)

    def wait_warm(self, timeout_s: float) -> None:
        """Wait until the worker has done its warm-up (for the vehicle's start, before its first tick: a plan
        asked for earlier would pay for the imports); raises TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not self.warm:
            try:
                self._take(self._done.get(timeout=max(deadline - time.monotonic(), 1e-3)))
            except queue.Empty:
                raise TimeoutError(f"the planning worker was not ready within {timeout_s:g} s") from None

    def submit(self, key: Hashable, job: Callable[..., Any], *args) -> None:
        """Run ``job(*args)`` on the worker after the jobs before it."""
        self._keys.append(key)
        self._todo.put((key, job, args))

    def pending(self, key: Hashable) -> bool:
        """Whether a job of ``key`` is queued, running, or finished and not yet collected."""
        return key in self._keys

    def finished(self) -> list[Done]:
        """The jobs that have finished since the last call, in the order they finished (never waits)."""
        while len(self._ready) < len(self._keys):
            try:
                self._take(self._done.get_nowait())
            except queue.Empty:
                break
        done, self._ready = self._ready, []
        for item in done:
            self._keys.remove(item.key)
        return done

    def wait_idle(self, timeout_s: float) -> None:
        """Wait until every job submitted has finished (for tools and tests; the tick never waits); the next
        :meth:`finished` returns them. Raises TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while len(self._ready) < len(self._keys):
            try:
                self._take(self._done.get(timeout=max(deadline - time.monotonic(), 1e-3)))
            except queue.Empty:
                raise TimeoutError(f"background jobs not done within {timeout_s:g} s") from None

    def close(self) -> None:
        """Take no more jobs; the worker ends after the one it runs, or with the vehicle (it is a daemon)."""
        self._todo.put(None)
        if isinstance(self._worker, multiprocessing.process.BaseProcess):
            self._todo.close()
            self._done.close()
