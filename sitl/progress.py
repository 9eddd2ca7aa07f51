"""A progress line for long batches of flights (``sitl reproduce``, ``sitl sweep``): done of all, failed, elapsed
and the estimated time left; redrawn in place on a terminal, a line per tenth otherwise (a log stays short)."""

from __future__ import annotations

import math
import sys
from typing import TextIO


class ProgressLine:
    def __init__(self, prog: str, unit: str = "flights", stream: TextIO | None = None):
        self.prog = prog
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self._tty = self.stream.isatty()
        self._tenth = -1

    def show(self, done: int, total: int, elapsed_s: float, failed: int | None = None, *, already: int = 0) -> None:
        """``done`` of ``total`` finished (``already`` of them before this session: they do not count towards the
        rate the time left is estimated from), ``failed`` of them failed (None: not counted)."""
        fresh = done - already
        left = elapsed_s / fresh * (total - done) if fresh > 0 else math.nan
        filled = 30 * done // total if total else 30
        bar = "#" * filled + "-" * (30 - filled)
        failures = "" if failed is None else f", {failed} failed"
        eta = "" if math.isnan(left) else f", about {left:.0f} s left"
        line = f"{self.prog}: [{bar}] {done}/{total} {self.unit}{failures}, {elapsed_s:.0f} s{eta}"
        if self._tty:
            print("\r" + line + "\033[K", end="\n" if done == total else "", file=self.stream, flush=True)
        elif done == total or (10 * done // total if total else 10) > self._tenth:
            self._tenth = 10 * done // total if total else 10
            print(line, file=self.stream, flush=True)
