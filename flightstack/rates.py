"""The loop's rates table: one base tick, and every periodic task a whole number of ticks apart.

Like Crazyflie's ``RATE_DO_EXECUTE``: a task of rate r at a base rate R runs every
n = R / r ticks, and n must be a whole number (a rate that does not divide the base rate
is refused, naming the task). Tasks of the same period are staggered (the task with
index i in the table runs at ticks i, i + n, i + 2n, ...) so that they do not all fall on
one tick; each keeps its exact rate. A rate of 0 turns a task off.

The vehicle's table (``flightstack run``; the rates are configurable):

| task | default | where |
| --- | --- | --- |
| sensor sample / control tick (the base) | 250 Hz | ``[loop] rate_hz``, ``--rate`` |
| onboard log row | every tick | (the issue's "every tick") |
| progress line on stderr (without ``--json``) | 1 Hz | ``[loop] progress_hz`` |

The ground-station link runs its telemetry streams on a table of the same base
(``TelemetryRates.table``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType


def period_ticks(name: str, rate_hz: float, base_rate_hz: float) -> int:
    """Ticks between two runs of a task of ``rate_hz`` at ``base_rate_hz``; 0 for a task that is off."""
    if isinstance(base_rate_hz, bool) or not (math.isfinite(base_rate_hz) and base_rate_hz > 0.0):
        raise ValueError(f"base rate must be a positive finite number [Hz], got {base_rate_hz!r}")
    if isinstance(rate_hz, bool) or not (math.isfinite(rate_hz) and rate_hz >= 0.0):
        raise ValueError(f"{name} rate must be a finite number >= 0 [Hz], got {rate_hz!r}")
    if rate_hz == 0.0:
        return 0
    ratio = base_rate_hz / rate_hz
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"{name} at {rate_hz:g} Hz does not divide the loop rate {base_rate_hz:g} Hz: "
                         f"{base_rate_hz:g} / {rate_hz:g} = {ratio:.6g} ticks is not a whole number >= 1")
    return n


class RateTable:
    def __init__(self, base_rate_hz: float, rates_hz: Mapping[str, float]):
        self.base_rate_hz = float(base_rate_hz)
        self.periods = MappingProxyType({name: period_ticks(name, hz, base_rate_hz) for name, hz in rates_hz.items()})
        """task name -> ticks between two runs (0: off)"""
        self._index = {name: i for i, name in enumerate(self.periods)}
        self._staggered = tuple((name, i, n) for i, (name, n) in enumerate(self.periods.items()) if n)

    def due(self, tick: int) -> tuple[str, ...]:
        """The tasks due at ``tick`` (0, 1, 2, ...), in the table's order."""
        if isinstance(tick, bool) or int(tick) != tick or tick < 0:
            raise ValueError(f"tick must be a non-negative integer, got {tick!r}")
        return tuple(name for name, i, n in self._staggered if (tick - i) % n == 0)

    def is_due(self, name: str, tick: int) -> bool:
        n = self.periods[name]
        return n > 0 and (tick - self._index[name]) % n == 0
