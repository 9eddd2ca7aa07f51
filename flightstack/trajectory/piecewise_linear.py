"""The thesis's piecewise-linear trajectory (section 3.2), with the corrected profile.

Straight segments between waypoints, a stop at each one. On a segment of length s_i
and duration t_i the speed rises over t_a = t_i / 2 and falls mirrored. With
t_h = t_a / 2 and u = tau / t_h, the accelerating half is (docs/errata.md item 12)::

    v(tau) = A tau^6 + B tau^5 + C tau^4,
    A = a_max / (10 t_h^5),  B = -14 a_max / (25 t_h^4),  C = 4 a_max / (5 t_h^3)

which meets v = v' = v'' = v''' = 0 at the start, v'(t_h) = a_max, v'(t_a) = 0 and
v'''(t_a) = 0 (so v'(u) = a_max (0.6 u^5 - 2.8 u^4 + 3.2 u^3), zero at u = 2). The
distance of a half is S(t_a) = a_max t_h^2 (0.1 * 2^7/7 - 0.56 * 2^6/6 + 0.8 * 2^5/5)
= (512/525) a_max t_h^2, so s_i = 2 S(t_a) with t_h = t_i / 4 gives eq. 3.17,
t_i = (5/8) sqrt(21 s_i / a_max), and the total time T gives eq. 3.19,
a_max = (525/64) (sum sqrt(s_i))^2 / T^2. The mirrored half makes the position C4 at
the segment midpoint, and the stops make it C4 at the waypoints (all derivatives up to
snap vanish there). The acceleration peaks at 512/405 a_max at t = 2 t_a / 3 and the
speed at 21/8 of the segment's mean (docs/errata.md items 13-14).
"""

from __future__ import annotations

import math

import numpy as np

from flightstack.messages import FlatSample
from flightstack.trajectory.base import (
    YawProfile,
    as_times,
    flat_sample,
    rest_after_end,
    validated_waypoints,
)
from flightstack.trajectory.yaw import ConstantYaw

# v'(u) / a_max = 0.6 u^5 - 2.8 u^4 + 3.2 u^3; coefficients of S, v, v', v'', v''' in u
_S = np.polynomial.Polynomial([0, 0, 0, 0, 0, 0.8 / 5, -0.56 / 6, 0.1 / 7])  # S / (a t_h^2)
_DERIVS = [_S.deriv(n) for n in range(5)]  # S, v, a, jerk, snap in units a t_h^(2-n)
HALF_DISTANCE = float(_S(2.0))  # S(t_a) / (a_max t_h^2)


class PiecewiseLinear:
    """Rest-to-rest straight segments through ``waypoints`` (N, 3) in ``total_time_s``."""

    def __init__(self, waypoints, total_time_s: float, yaw: YawProfile | None = None):
        pts = validated_waypoints(waypoints)
        if not (math.isfinite(total_time_s) and total_time_s > 0):
            raise ValueError(f"total time must be positive, got {total_time_s!r}")
        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        self.waypoints = pts
        self.lengths = lengths
        self.directions = seg / lengths[:, None]
        self.a_max = (525.0 / 64.0) * float(np.sum(np.sqrt(lengths))) ** 2 / total_time_s**2
        self.segment_times = (5.0 / 8.0) * np.sqrt(21.0 * lengths / self.a_max)
        self.starts = np.concatenate([[0.0], np.cumsum(self.segment_times)])
        self.duration = float(self.starts[-1])
        self.yaw = yaw if yaw is not None else ConstantYaw()

    @property
    def breakpoints(self) -> np.ndarray:
        """Times [s] where pieces meet: each waypoint and each segment's midpoint."""
        return np.sort(np.concatenate([self.starts, self.starts[:-1] + self.segment_times / 2]))

    def _along(self, i: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(s, v, a, jerk, snap) (5, N) along segments i at local times tau.

        The decelerating half mirrors the accelerating one: s(tau) = s_i - S(t_i - tau),
        so its n-th derivative is (-1)^(n+1) S^(n)(t_i - tau) for n >= 1.
        """
        t_i = self.segment_times[i]
        t_h = t_i / 4.0
        mirrored = tau > t_i / 2
        u = np.where(mirrored, t_i - tau, tau) / t_h
        out = np.array([self.a_max * t_h ** (2 - n) * d(u) for n, d in enumerate(_DERIVS)])
        out[0] = np.where(mirrored, self.lengths[i] - out[0], out[0])
        out[2::2] *= np.where(mirrored, -1.0, 1.0)  # (-1)^(n+1) < 0 for n = 2, 4: acceleration and snap
        return out

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        clamped = np.clip(times, 0.0, self.duration)
        i = np.clip(np.searchsorted(self.starts, clamped, side="right") - 1, 0, len(self.lengths) - 1)
        along = self._along(i, clamped - self.starts[i])  # (5, N)
        d = self.directions[i]  # (N, 3)
        derivs = along[:, :, None] * d[None, :, :]
        derivs[0] += self.waypoints[i]
        derivs = rest_after_end(times, self.duration, derivs, self.waypoints[-1])
        return flat_sample(times, derivs, self.yaw, scalar)
