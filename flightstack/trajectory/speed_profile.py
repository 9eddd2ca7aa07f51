"""Scalar speed profiles along a path: the thesis's ramp-cruise-ramp (3.1.1) and a constant speed.

The ramp is eqs. 3.11-3.12: with u = t / t_s,

    v(t) = v_max h(u),   h(u) = 35 u^4 - 84 u^5 + 70 u^6 - 20 u^7

(A = -20 v/t_s^7, B = 70 v/t_s^6, C = -84 v/t_s^5, D = 35 v/t_s^4), which meets v = 0 and
v = v_max with v', v'', v''' = 0 at both ends, so the distance s(t) is C4 at the
junctions with the cruise. The distance covered by one ramp is v_max t_s H(1) with
H(u) = int_0^u h = v_max t_s / 2. The ramp down mirrors the ramp up:
s(t) = L - s_up(T - t), whose n-th derivative is (-1)^(n+1) s_up^(n)(T - t).
A path of length L then takes T = L / v_max + t_s, which needs v_max t_s <= L.
"""

from __future__ import annotations

import math

import numpy as np

SMOOTHSTEP7 = np.polynomial.Polynomial([0, 0, 0, 0, 35, -84, 70, -20])
"""h(u) of eq. 3.12: 0 -> 1 on [0, 1], first three derivatives zero at both ends"""
_RAMP_DISTANCE = SMOOTHSTEP7.integ()  # H(u), H(1) = 1/2
_RAMP = [_RAMP_DISTANCE] + [SMOOTHSTEP7.deriv(n) for n in range(4)]  # H, h, h', h'', h'''


class RampCruise:
    """Rest, 7th-order ramp to ``v_max`` over ``t_s``, cruise, mirrored ramp, rest at ``length``."""

    def __init__(self, length_m: float, v_max_m_s: float, ramp_time_s: float):
        if not (math.isfinite(length_m) and length_m > 0):
            raise ValueError(f"path length must be positive, got {length_m!r}")
        if not (math.isfinite(v_max_m_s) and v_max_m_s > 0):
            raise ValueError(f"cruise speed must be positive, got {v_max_m_s!r}")
        if not (math.isfinite(ramp_time_s) and ramp_time_s > 0):
            raise ValueError(f"ramp time must be positive, got {ramp_time_s!r}")
        if v_max_m_s * ramp_time_s > length_m * (1 + 1e-12):
            raise ValueError(
                f"two ramps of {ramp_time_s:.4g} s at {v_max_m_s:.4g} m/s cover {v_max_m_s * ramp_time_s:.4g} m, "
                f"more than the path's {length_m:.4g} m"
            )
        self.length = float(length_m)
        self.v_max = float(v_max_m_s)
        self.ramp_time = float(ramp_time_s)
        self.duration = self.length / self.v_max + self.ramp_time

    def _ramp_up(self, tau: np.ndarray) -> np.ndarray:
        """(s, v, a, jerk, snap) (5, N) of the ramp up at times tau in [0, t_s]."""
        u = np.clip(tau / self.ramp_time, 0.0, 1.0)
        return np.array([self.v_max * self.ramp_time ** (1 - n) * p(u) for n, p in enumerate(_RAMP)])

    def time_at_distance(self, s: np.ndarray) -> np.ndarray:
        """The first times [s] at which distances ``s`` are covered: closed form while cruising,
        bisection on the ramp's distance polynomial H on the ramps."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        ts, v = self.ramp_time, self.v_max
        ramp = v * ts / 2  # distance of one ramp
        t = ts + (s - ramp) / v
        mirrored = s > self.length - ramp
        on_ramp = (s < ramp) | mirrored
        target = np.where(mirrored, self.length - s, s)[on_ramp] / (v * ts)  # H(u) = target, H(1) = 1/2
        lo, hi = np.zeros(target.shape), np.ones(target.shape)
        for _ in range(53):
            mid = (lo + hi) / 2
            below = _RAMP_DISTANCE(mid) < target
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        u = np.where(mirrored[on_ramp], 1.0 - lo, hi)  # the mirrored ramp runs backwards in u
        t[on_ramp] = np.where(mirrored[on_ramp], self.duration - ts + u * ts, u * ts)
        return t

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """(s, v, a, jerk, snap) (5, N) at times t; rests at 0 before and at ``length`` after."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        ts, v = self.ramp_time, self.v_max
        out = np.zeros((5, len(t)))
        up = t < ts
        down = t > self.duration - ts
        cruise = ~(up | down)
        out[:, up] = self._ramp_up(t[up])
        out[0, cruise] = v * ts / 2 + v * (t[cruise] - ts)
        out[1, cruise] = v
        mirrored = self._ramp_up(self.duration - t[down])
        mirrored[0] = self.length - mirrored[0]
        mirrored[2::2] *= -1.0  # (-1)^(n+1): acceleration and snap change sign
        out[:, down] = mirrored
        return out


class ConstantSpeed:
    """s = v t over the whole path: what the cruise asks of the vehicle, for the v_max search."""

    def __init__(self, length_m: float, speed_m_s: float):
        self.length, self.v_max = float(length_m), float(speed_m_s)
        self.duration = self.length / self.v_max

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        out = np.zeros((5, len(t)))
        out[0], out[1] = self.v_max * t, self.v_max
        return out

    def time_at_distance(self, s: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(s, dtype=float), 0.0, self.length) / self.v_max


def time_at_distance(profile, s: np.ndarray) -> np.ndarray:
    """The first times [s] at which ``profile`` has covered the distances ``s``."""
    return profile.time_at_distance(np.asarray(s, dtype=float))
