"""A straight move from rest to rest: the pieces of takeoff, transit and landing.

The vehicle moves along the segment from ``start`` to ``end`` with the thesis's
ramp-cruise-ramp speed profile (eqs. 3.11-3.12, ``speed_profile.RampCruise``): from rest
a 7th-order ramp to ``speed_m_s`` over ``ramp_s``, a cruise, the mirrored ramp, rest at
``end``. Position is C4 in time, so the flatness map's references (which need snap) are
continuous, and a move joins a trajectory that starts or ends at rest without a jump.
A move shorter than one ramp at full speed ramps to a lower peak instead (two ramps and
no cruise). Yaw blends from ``yaw_start_rad`` to ``yaw_end_rad`` over the move with the
same polynomial (``yaw.WaypointYaw``).
"""

from __future__ import annotations

import math

import numpy as np

from flightstack.messages import FlatSample
from flightstack.trajectory.base import as_times, flat_sample, rest_after_end
from flightstack.trajectory.speed_profile import RampCruise
from flightstack.trajectory.yaw import ConstantYaw, WaypointYaw

MIN_MOVE_S = 0.1
"""shortest move [s]: a pure yaw turn takes at least this long"""


class StraightMove:
    def __init__(self, start, end, speed_m_s: float, ramp_s: float, yaw_start_rad: float = 0.0,
                 yaw_end_rad: float | None = None):
        self.start = np.asarray(start, dtype=float)
        self.end = np.asarray(end, dtype=float)
        if self.start.shape != (3,) or self.end.shape != (3,) or not np.all(np.isfinite([*self.start, *self.end])):
            raise ValueError("a move needs finite 3-vector start and end points [m]")
        if not (math.isfinite(speed_m_s) and speed_m_s > 0 and math.isfinite(ramp_s) and ramp_s > 0):
            raise ValueError(f"speed and ramp time must be positive, got {speed_m_s!r} m/s and {ramp_s!r} s")
        delta = self.end - self.start
        self.length_m = float(np.linalg.norm(delta))
        self._direction = delta / self.length_m if self.length_m > 0 else np.zeros(3)
        if self.length_m > 0:
            # two ramps at the full speed cover speed * ramp_s; a shorter move peaks lower
            peak = min(speed_m_s, self.length_m / ramp_s)
            self._profile: RampCruise | None = RampCruise(self.length_m, peak, ramp_s)
            self.duration = max(self._profile.duration, MIN_MOVE_S)
        else:
            self._profile, self.duration = None, MIN_MOVE_S
        yaw_end = yaw_start_rad if yaw_end_rad is None else yaw_end_rad
        self._yaw = (ConstantYaw(yaw_start_rad) if yaw_end == yaw_start_rad
                     else WaypointYaw([0.0, self.duration], [yaw_start_rad, yaw_end]))

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        derivs = np.zeros((5, len(times), 3))
        derivs[0] = self.start
        if self._profile is not None:
            s = self._profile.evaluate(times)  # (s, v, a, jerk, snap) along the segment
            derivs += s[:, :, None] * self._direction
        derivs = rest_after_end(times, self.duration, derivs, self.end)
        return flat_sample(times, derivs, self._yaw, scalar)
