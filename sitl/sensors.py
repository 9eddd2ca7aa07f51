"""Sensor models: a pose/twist system (motion-capture class) and an IMU with noise and bias.

All noise comes from the one seeded ``numpy.random.Generator`` the simulation owns, so a
seed reproduces a run exactly. Defaults (standard deviations per axis, per sample):

=====================  ==========  ==============================================
quantity               default     note
=====================  ==========  ==============================================
position               1 cm        motion capture
velocity               5 cm/s
attitude               0.5 deg     small rotation about a random body axis
body rate (pose sys.)  0.01 rad/s
gyro white noise       0.01 rad/s  MEMS IMU at 250 Hz
gyro bias              0.002 rad/s drawn once at start (turn-on bias)
accel white noise      0.05 m/s^2
accel bias             0.02 m/s^2  drawn once at start
=====================  ==========  ==============================================

The accelerometer measures specific force, R^T (a + g e_z) in body FLU: at rest it
reads +g along body z.

The noise settings (``SensorNoise``) live in ``flightstack.estimation.noise``: the vehicle's
filters are designed from the same figures. They are imported here for the plant's use.
"""

from __future__ import annotations

import numpy as np

from flightstack.estimation.noise import SensorNoise
from flightstack.messages import SensorData
from sitl.physics import (
    SAMPLE_ACCEL,
    SAMPLE_GYRO,
    SAMPLE_POS,
    SAMPLE_QUAT,
    SAMPLE_RATE,
    SAMPLE_SIZE,
    SAMPLE_VEL,
    sample_sensors,
)
from sitl.plant import Plant


class SensorModel:
    """Samples the plant's true state into ``SensorData``: the noise drawn here, the sample computed by the
    compiled ``sitl.physics.sample_sensors``."""

    def __init__(self, noise: SensorNoise, rng: np.random.Generator):
        self.noise = noise
        self.rng = rng
        self.gyro_bias = self._noise(noise.gyro_bias_std_rad_s)
        self.accel_bias = self._noise(noise.accel_bias_std_m_s2)
        self._stds = np.array([noise.att_std_rad, noise.gyro_std_rad_s, noise.accel_std_m_s2, noise.pos_std_m,
                               noise.vel_std_m_s, noise.rate_std_rad_s], dtype=float)
        """the white noises' standard deviations, in the order they are drawn (``physics.SENSOR_NOISES``)"""
        self._draws = 3 * int(np.count_nonzero(self._stds > 0))

    @property
    def stds(self) -> np.ndarray:
        """The white noises' standard deviations (6,), in the order they are drawn (``physics.SENSOR_NOISES``)."""
        return self._stds.copy()

    @property
    def draws(self) -> int:
        """How many standard normals one sample draws (3 per nonzero white noise)."""
        return self._draws

    def _noise(self, std: float) -> np.ndarray:
        return self.rng.normal(0.0, std, 3) if std > 0 else np.zeros(3)

    def sample(self, plant: Plant) -> SensorData:
        out = np.empty(SAMPLE_SIZE)  # a new one each sample: the SensorData's arrays are views of it
        sample_sensors(plant.x, plant.consts, plant.wind.force, plant.on_ground, self._stds,
                       self.rng.standard_normal(self._draws), self.gyro_bias, self.accel_bias, out)
        return SensorData(time_usec=plant.time_usec, gyro=out[SAMPLE_GYRO], accel=out[SAMPLE_ACCEL],
                          pos=out[SAMPLE_POS], vel=out[SAMPLE_VEL], quat=out[SAMPLE_QUAT], body_rate=out[SAMPLE_RATE])
