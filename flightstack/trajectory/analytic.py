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

    def sample(self, t: float) -> FlatSample:
        w = 2 * math.pi * np.asarray(self.frequency_hz)
        arg = w * t + np.asarray(self.phase_rad)
        A = np.asarray(self.amplitude_m)
        s, c = np.sin(arg), np.cos(arg)
        wy = 2 * math.pi * self.yaw_frequency_hz
        ys, yc = math.sin(wy * t), math.cos(wy * t)
        Ay = self.yaw_amplitude_rad
        return FlatSample(
            t=t,
            pos=np.asarray(self.center_m) + A * s,
            vel=A * w * c,
            acc=-A * w**2 * s,
            jerk=-A * w**3 * c,
            snap=A * w**4 * s,
            yaw=self.yaw0_rad + Ay * ys,
            yaw_rate=Ay * wy * yc,
            yaw_acc=-Ay * wy**2 * ys,
        )
