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

import math

import numpy as np

from flightstack.estimation.noise import SensorNoise
from flightstack.messages import SensorData
from flightstack.model.attitude import quat_multiply, rotation_from_quat
from sitl.plant import Plant


class SensorModel:
    """Samples the plant's true state into ``SensorData``."""

    def __init__(self, noise: SensorNoise, rng: np.random.Generator):
        self.noise = noise
        self.rng = rng
        self.gyro_bias = self._noise(noise.gyro_bias_std_rad_s)
        self.accel_bias = self._noise(noise.accel_bias_std_m_s2)

    def _noise(self, std: float) -> np.ndarray:
        return self.rng.normal(0.0, std, 3) if std > 0 else np.zeros(3)

    def sample(self, plant: Plant) -> SensorData:
        n = self.noise
        q = plant.quat
        R = rotation_from_quat(q)
        omega = plant.body_rate
        specific_force = R.T @ (plant.acceleration() + np.array([0.0, 0.0, plant.params.gravity_m_s2]))
        dtheta = self._noise(n.att_std_rad)
        angle = float(np.linalg.norm(dtheta))
        if angle > 0:
            dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * dtheta / angle])
            q = quat_multiply(q, dq)
        return SensorData(
            time_usec=plant.time_usec,
            gyro=omega + self.gyro_bias + self._noise(n.gyro_std_rad_s),
            accel=specific_force + self.accel_bias + self._noise(n.accel_std_m_s2),
            pos=plant.pos + self._noise(n.pos_std_m),
            vel=plant.vel + self._noise(n.vel_std_m_s),
            quat=q,
            body_rate=omega + self._noise(n.rate_std_rad_s),
        )
