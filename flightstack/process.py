"""Process setup for the simulator and the vehicle: a clean stop on signals, a CPU to run on, compiled kernels
loaded before anything waits on them."""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable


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


SUPERVISOR_ENV = "FLIGHTSTACK_SUPERVISOR_PID"
"""set by a program that starts ``sitl serve`` and ``flightstack run`` and stops them (``gcs demo``, ``sitl demo``)"""


def supervised(env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a child this process supervises: ``env`` (default: this one's) naming this process."""
    return {**(os.environ if env is None else env), SUPERVISOR_ENV: str(os.getpid())}


def stop_with_supervisor() -> None:
    """A child of a supervisor (``SUPERVISOR_ENV`` set) asks Linux for SIGTERM when the supervisor ends, however it
    ends (``prctl(PR_SET_PDEATHSIG)``): a ``kill -9`` of ``gcs demo`` would otherwise leave the simulator and the
    vehicle flying on in lockstep with nobody to stop them. A supervisor already gone by then stops it at once.
    Nothing happens without the variable, or off Linux."""
    pid = os.environ.get(SUPERVISOR_ENV)
    if not pid or not sys.platform.startswith("linux"):
        return
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != int(pid):
        os.kill(os.getpid(), signal.SIGTERM)


def load_kernels(prog: str, what: str, cached: bool | None, warm_up: Callable[[], None]) -> None:
    """Run ``warm_up`` (load ``what``'s compiled kernels, or compile them), saying so on stderr with how long it took
    when numba's cache had to be filled first (``cached`` False): ``PROG: compiling WHAT, first run only ...``.
    Run before anything waits on them, so that a cold cache costs startup time, never a timeout."""
    if cached is False:
        print(f"{prog}: compiling {what}, first run only ...", file=sys.stderr, flush=True)
        t0 = time.monotonic()
        warm_up()
        print(f"{prog}: compiled {what} in {time.monotonic() - t0:.1f} s; later runs load them from numba's cache",
              file=sys.stderr, flush=True)
    else:
        warm_up()


def load_link_kernels(prog: str) -> None:
    """``load_kernels`` for the compiled HIL codec (``link/hil_codec.py``): each end of the link runs it before it
    opens its port."""
    from flightstack.link import hil_codec

    load_kernels(prog, "the HIL link's kernels", hil_codec.kernels_cached(), hil_codec.warm)
