"""The thesis's piecewise-linear trajectory (section 3.2), with the corrected profile.

Straight segments between waypoints, a stop at each one. On a segment of length s_i
and duration t_i the speed rises over t_a = t_i / 2 and falls mirrored. With
t_h = t_a / 2 and u = tau / t_h, the accelerating half is (ERRATA 12)::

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
speed at 21/8 of the segment's mean (ERRATA 13-14).
"""

from __future__ import annotations

import math

import numpy as np

from flightstack.messages import FlatSample

# v'(u) / a_max = 0.6 u^5 - 2.8 u^4 + 3.2 u^3; coefficients of S, v, v', v'', v''' in u
_S = np.polynomial.Polynomial([0, 0, 0, 0, 0, 0.8 / 5, -0.56 / 6, 0.1 / 7])  # S / (a t_h^2)
_DERIVS = [_S.deriv(n) for n in range(5)]  # S, v, a, jerk, snap in units a t_h^(2-n)
HALF_DISTANCE = float(_S(2.0))  # S(t_a) / (a_max t_h^2)


class PiecewiseLinear:
    """Rest-to-rest straight segments through ``waypoints`` (N, 3) in ``total_time_s``."""

    def __init__(self, waypoints, total_time_s: float, yaw_rad: float = 0.0):
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ValueError("need at least two waypoints of three coordinates each")
        if not np.all(np.isfinite(pts)):
            raise ValueError("waypoints must be finite")
        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        if np.any(lengths == 0):
            i = int(np.argmin(lengths))
            raise ValueError(f"waypoints {i + 1} and {i + 2} are the same point")
        if not (math.isfinite(total_time_s) and total_time_s > 0):
            raise ValueError(f"total time must be positive, got {total_time_s!r}")
        self.waypoints = pts
        self.lengths = lengths
        self.directions = seg / lengths[:, None]
        self.a_max = (525.0 / 64.0) * float(np.sum(np.sqrt(lengths))) ** 2 / total_time_s**2
        self.segment_times = (5.0 / 8.0) * np.sqrt(21.0 * lengths / self.a_max)
        self.starts = np.concatenate([[0.0], np.cumsum(self.segment_times)])
        self.duration = float(self.starts[-1])
        self.yaw = float(yaw_rad)

    def _along(self, i: int, tau: float) -> np.ndarray:
        """(s, v, a, jerk, snap) along segment i at local time tau.

        The decelerating half mirrors the accelerating one: s(tau) = s_i - S(t_i - tau),
        so its n-th derivative is (-1)^(n+1) S^(n)(t_i - tau) for n >= 1.
        """
        t_i = self.segment_times[i]
        t_h = t_i / 4.0
        mirrored = tau > t_i / 2
        u = (t_i - tau if mirrored else tau) / t_h
        out = np.array([self.a_max * t_h ** (2 - n) * d(u) for n, d in enumerate(_DERIVS)])
        if mirrored:
            out[0] = self.lengths[i] - out[0]
            out[2::2] *= -1.0  # (-1)^(n+1) < 0 for n = 2, 4: acceleration and snap
        return out

    def sample(self, t: float) -> FlatSample:
        z = np.zeros(3)
        if t >= self.duration:
            return FlatSample(t, self.waypoints[-1].copy(), z, z, z, z, self.yaw, 0.0, 0.0)
        t = max(t, 0.0)
        i = min(int(np.searchsorted(self.starts, t, side="right")) - 1, len(self.lengths) - 1)
        s, v, a, j, sn = self._along(i, t - self.starts[i])
        d = self.directions[i]
        return FlatSample(t, self.waypoints[i] + s * d, v * d, a * d, j * d, sn * d, self.yaw, 0.0, 0.0)
