"""A lossy, late link: what ``sitl serve --realtime --link-latency/--link-jitter/--link-drop`` adds.

Each datagram, in each direction, is dropped with probability ``drop`` or else delivered
``latency_s + U(0, jitter_s)`` after it was sent (a uniform jitter, so datagrams can
overtake each other when the jitter exceeds the period). One seeded generator: the same
seed gives the same drops and delays.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class LinkImpairment:
    latency_s: float = 0.0
    """added one-way delay [s], each direction"""
    jitter_s: float = 0.0
    """width [s] of the uniform random delay on top"""
    drop: float = 0.0
    """probability that a datagram is lost"""
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("latency_s", "jitter_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"link {name.split('_')[0]} must be >= 0, got {value!r}")
        if not (0.0 <= self.drop < 1.0):
            raise ValueError(f"link drop must be a probability in [0, 1), got {self.drop!r}")
        self._rng = np.random.default_rng(self.seed)

    @property
    def active(self) -> bool:
        return self.latency_s > 0 or self.jitter_s > 0 or self.drop > 0

    def delay_s(self) -> float | None:
        """The delay of the next datagram [s], or None when it is dropped."""
        if self.drop > 0 and self._rng.random() < self.drop:
            return None
        return self.latency_s + (self._rng.random() * self.jitter_s if self.jitter_s > 0 else 0.0)


class DelayLine:
    """Datagrams held until their delivery time, through one direction of an impaired link."""

    def __init__(self, impairment: LinkImpairment):
        self.impairment = impairment
        self._queue: list[tuple[float, int, bytes]] = []
        self._count = 0
        self.dropped = 0

    def push(self, data: bytes, now: float) -> None:
        delay = self.impairment.delay_s()
        if delay is None:
            self.dropped += 1
            return
        self._count += 1
        heapq.heappush(self._queue, (now + delay, self._count, data))

    def due(self, now: float) -> list[tuple[float, bytes]]:
        """(delivery time, datagram) of everything due by ``now``, in delivery order."""
        out = []
        while self._queue and self._queue[0][0] <= now:
            t, _, data = heapq.heappop(self._queue)
            out.append((t, data))
        return out

    @property
    def next_due(self) -> float:
        return self._queue[0][0] if self._queue else math.inf
