"""Process setup for the simulator and the vehicle: a clean stop on signals, and a CPU to run on."""

from __future__ import annotations

import os
import signal


def stop_on_signals() -> None:
    """SIGTERM and SIGINT raise KeyboardInterrupt (naming the signal) in the main thread; after the first,
    both are ignored, so a second signal (a supervisor forwarding it again) cannot break the cleanup."""

    def stop(signum, _frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)


def pin_to_cpu(cpu: int) -> None:
    """Run this process on CPU ``cpu`` only (Linux). In lockstep the sitl and the vehicle take turns, never
    running at once, and on one CPU a hand-over is a plain context switch; on two, each hand-over wakes
    an idle CPU, which on a virtual machine costs more than the switch (``docs/results.md``)."""
    allowed = os.sched_getaffinity(0)
    if cpu not in allowed:
        raise ValueError(f"--cpu {cpu}: this process may run on CPUs {sorted(allowed)} only")
    os.sched_setaffinity(0, {cpu})
