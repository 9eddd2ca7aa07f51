"""Smooth yaw profiles: constant, or through waypoint yaws with a rest at each.

Between two yaw targets psi_a at t_a and psi_b at t_b the yaw follows the 7th-order
rest-to-rest blend (the same polynomial as the thesis's speed ramp, eq. 3.12)::

    psi(t) = psi_a + (psi_b - psi_a) h(u),   u = (t - t_a) / (t_b - t_a)
    h(u) = 35 u^4 - 84 u^5 + 70 u^6 - 20 u^7

h has h(0) = 0, h(1) = 1 and its first three derivatives zero at both ends, so yaw is
C3 (the flatness map needs C2) and rests at every target. Targets are unwrapped so each
turn is the short way round (at most pi).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightstack.trajectory.base import YawProfile
from flightstack.trajectory.speed_profile import SMOOTHSTEP7


@dataclass(frozen=True)
class ConstantYaw:
    yaw_rad: float = 0.0

    def evaluate(self, t: np.ndarray):
        t = np.asarray(t, dtype=float)
        return np.full(t.shape, float(self.yaw_rad)), np.zeros(t.shape), np.zeros(t.shape)


class WaypointYaw:
    """Yaw moving from ``yaws_rad[i]`` at ``times_s[i]`` to the next, at rest at each time.

    Before the first time the first yaw holds, after the last time the last one.
    """

    def __init__(self, times_s, yaws_rad):
        times = np.asarray(times_s, dtype=float)
        yaws = np.asarray(yaws_rad, dtype=float)
        if times.ndim != 1 or times.shape != yaws.shape or len(times) < 1:
            raise ValueError("need matching 1-D arrays of yaw times and yaws")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(yaws))):
            raise ValueError("yaw times and yaws must be finite")
        if np.any(np.diff(times) <= 0):
            raise ValueError("yaw times must increase strictly")
        self.times = times
        step = (np.diff(yaws) + np.pi) % (2 * np.pi) - np.pi  # the short way round
        self.yaws = yaws[0] + np.concatenate([[0.0], np.cumsum(step)])

    def evaluate(self, t: np.ndarray):
        t = np.asarray(t, dtype=float)
        if len(self.times) == 1:
            return ConstantYaw(self.yaws[0]).evaluate(t)
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        dt = self.times[i + 1] - self.times[i]
        u = np.clip((t - self.times[i]) / dt, 0.0, 1.0)
        dpsi = self.yaws[i + 1] - self.yaws[i]
        h = SMOOTHSTEP7
        return (
            self.yaws[i] + dpsi * h(u),
            dpsi * h.deriv(1)(u) / dt,
            dpsi * h.deriv(2)(u) / dt**2,
        )


def filled_yaws(waypoint_yaws_rad) -> np.ndarray | None:
    """Waypoint yaws with the gaps filled: a NaN keeps the yaw before, leading NaNs take the first
    given yaw; None when no yaw is given at all."""
    yaws = np.asarray(waypoint_yaws_rad, dtype=float) if waypoint_yaws_rad is not None else np.array([np.nan])
    given = np.flatnonzero(np.isfinite(yaws))
    if len(given) == 0:
        return None
    filled = yaws.copy()
    filled[: given[0]] = yaws[given[0]]
    for i in range(given[0] + 1, len(filled)):
        if not np.isfinite(filled[i]):
            filled[i] = filled[i - 1]
    return filled


def initial_yaw(waypoint_yaws_rad) -> float:
    """The yaw [rad] a flight through these waypoint yaws starts with (0, facing east, when none is given)."""
    filled = filled_yaws(waypoint_yaws_rad)
    return 0.0 if filled is None else float(filled[0])


def yaw_through(waypoint_yaws_rad) -> Callable[[np.ndarray], YawProfile]:
    """A yaw profile maker for waypoint yaws (NaN: none given), to call with the times each waypoint is reached.

    Gaps are filled as ``filled_yaws`` says; with no yaw given at all the yaw stays 0 (facing
    east, the thesis's convention).
    """
    filled = filled_yaws(waypoint_yaws_rad)
    if filled is None:
        return lambda times: ConstantYaw(0.0)
    if np.all(filled == filled[0]):
        return lambda times: ConstantYaw(float(filled[0]))
    return lambda times: WaypointYaw(times, filled)
