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
"""shortest move [s]: a standstill lasts this long"""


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
        yaw_end = yaw_start_rad if yaw_end_rad is None else yaw_end_rad
        if self.length_m == 0:  # a standstill, or a turn in place: as long as two ramps, like a short move
            self._profile = None
            self.duration = MIN_MOVE_S if yaw_end == yaw_start_rad else 2.0 * ramp_s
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


class Stop:
    """From a moving state to rest, smoothly: the brake a HOLD, LAND or RTL starts with mid-flight.

    Per axis the 7th-order polynomial p(tau) on [0, T] that starts with the given position,
    velocity, acceleration and jerk and ends at rest (velocity, acceleration, jerk zero) at
    p0 + v0 T / 2 + a0 T^2 / 12 (where a constant deceleration from v0, a0 would stop). The
    time T = max(2 |v0| / decel, MIN_STOP_S): a mean deceleration near ``decel_m_s2``.
    Yaw holds ``yaw_rad``.
    """

    MIN_STOP_S = 0.5

    def __init__(self, pos, vel, acc, jerk, yaw_rad: float, decel_m_s2: float = 2.0):
        p0, v0, a0, j0 = (np.asarray(x, dtype=float) for x in (pos, vel, acc, jerk))
        speed = float(np.linalg.norm(v0))
        self.duration = max(2.0 * speed / decel_m_s2, self.MIN_STOP_S)
        T = self.duration
        self.end = p0 + v0 * T / 2 + a0 * T**2 / 12
        # p(u T) = sum c_n u^n, u in [0, 1]: c0..c3 from the start, c4..c7 from the rest at the end
        c = np.zeros((8, 3))
        c[0], c[1], c[2], c[3] = p0, v0 * T, a0 * T**2 / 2, j0 * T**3 / 6
        # end conditions: sum c_n = p1, sum n c_n = 0, sum n(n-1) c_n = 0, sum n(n-1)(n-2) c_n = 0
        n = np.arange(8)
        rows = np.array([np.ones(8), n, n * (n - 1), n * (n - 1) * (n - 2)])
        rhs = np.array([self.end, np.zeros(3), np.zeros(3), np.zeros(3)]) - rows[:, :4] @ c[:4]
        c[4:] = np.linalg.solve(rows[:, 4:], rhs)
        self._poly = [np.polynomial.Polynomial(c[:, i]) for i in range(3)]
        self._yaw = ConstantYaw(yaw_rad)

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        u = np.clip(times / self.duration, 0.0, 1.0)
        derivs = np.zeros((5, len(times), 3))
        for i, poly in enumerate(self._poly):
            for k in range(5):
                derivs[k, :, i] = poly.deriv(k)(u) / self.duration**k if k else poly(u)
        derivs = rest_after_end(times, self.duration, derivs, self.end)
        return flat_sample(times, derivs, self._yaw, scalar)
