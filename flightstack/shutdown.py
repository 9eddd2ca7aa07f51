"""Stopping a process cleanly: SIGTERM and SIGINT end it like Ctrl-C, once."""

from __future__ import annotations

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
