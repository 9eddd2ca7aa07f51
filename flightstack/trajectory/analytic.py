"""Closed-form test trajectories with exact derivatives up to snap.

``Sinusoid`` moves each axis as ``center + amplitude sin(2 pi f t + phase)`` and yaw as
``yaw0 + yaw_amplitude sin(2 pi f_yaw t)``; every derivative is exact. It is the smooth,
aggressive reference of the plant and flatness tests and of ``sitl openloop``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightstack.messages import FlatSample
from flightstack.trajectory.base import as_times, flat_sample


@dataclass(frozen=True)
class Sinusoid:
    center_m: tuple[float, float, float] = (0.0, 0.0, 2.0)
    amplitude_m: tuple[float, float, float] = (1.5, 1.0, 0.3)
    frequency_hz: tuple[float, float, float] = (0.32, 0.45, 0.25)
    phase_rad: tuple[float, float, float] = (0.0, 0.5, 1.0)
    yaw0_rad: float = 0.2
    yaw_amplitude_rad: float = 0.6
    yaw_frequency_hz: float = 0.2
    duration: float = 3.0

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        w = 2 * math.pi * np.asarray(self.frequency_hz)
        arg = w * times[:, None] + np.asarray(self.phase_rad)
        A = np.asarray(self.amplitude_m)
        s, c = np.sin(arg), np.cos(arg)
        derivs = np.array([np.asarray(self.center_m) + A * s, A * w * c, -A * w**2 * s, -A * w**3 * c, A * w**4 * s])
        return flat_sample(times, derivs, self, scalar)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The yaw terms: this trajectory is its own yaw profile."""
        wy = 2 * math.pi * self.yaw_frequency_hz
        ys, yc = np.sin(wy * t), np.cos(wy * t)
        Ay = self.yaw_amplitude_rad
        return self.yaw0_rad + Ay * ys, Ay * wy * yc, -Ay * wy**2 * ys
