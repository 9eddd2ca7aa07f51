"""The estimate straight from a motion-capture-class measurement (pose and twist).

Position and velocity as measured; the Euler angles from the measured quaternion; the
Euler rates from the measured body rate through W^-1 (ERRATA 2). No filtering: the
controllers that take it (successive, feedback_lin, geometric) assume full state
measurement, as the thesis does; ``lqg`` carries its own Kalman filter instead.
"""

from __future__ import annotations

import numpy as np

from flightstack.messages import SensorData, State
from flightstack.model.attitude import euler_from_quat, euler_rate_from_body_rate


def state_from_measurement(m: SensorData) -> State:
    euler = euler_from_quat(np.asarray(m.quat, dtype=float))
    body_rate = np.asarray(m.body_rate, dtype=float)
    return State(m.time_usec, np.asarray(m.pos, float), np.asarray(m.vel, float), euler,
                 euler_rate_from_body_rate(euler, body_rate), body_rate)
