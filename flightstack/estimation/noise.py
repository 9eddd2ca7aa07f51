"""The sensor noise settings, shared by the simulated sensors and the vehicle's filters.

Standard deviations per axis and per sample (defaults: a motion-capture-class pose/twist
system and a MEMS IMU at 250 Hz); ``sitl/sensors.py`` documents how each is applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class SensorNoise:
    pos_std_m: float = 0.01
    vel_std_m_s: float = 0.05
    att_std_rad: float = math.radians(0.5)
    rate_std_rad_s: float = 0.01
    gyro_std_rad_s: float = 0.01
    gyro_bias_std_rad_s: float = 0.002
    accel_std_m_s2: float = 0.05
    accel_bias_std_m_s2: float = 0.02

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorNoise.{f.name} must be finite and >= 0, got {v!r}")

    @classmethod
    def off(cls) -> SensorNoise:
        return cls(**{f.name: 0.0 for f in fields(cls)})

    def scaled(self, *, white: float = 1.0, bias: float = 1.0) -> SensorNoise:
        """A copy with every white noise's standard deviation multiplied by ``white`` and the turn-on biases' by
        ``bias`` (robustness studies: the sensors noisier than the filters were designed for)."""
        for name, value in (("white", white), ("bias", bias)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SensorNoise.scaled: {name} must be finite and >= 0, got {value!r}")
        return SensorNoise(**{f.name: getattr(self, f.name) * (bias if "_bias_" in f.name else white)
                              for f in fields(self)})
