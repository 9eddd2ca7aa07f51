"""The estimate straight from a motion-capture-class measurement (pose and twist).

Position and velocity as measured; the Euler angles from the measured quaternion; the
Euler rates from the measured body rate through W^-1 (docs/errata.md item 2). No filtering: the
controllers that take it (successive, feedback_lin, geometric) assume full state
measurement, as the thesis does; ``lqg`` has its Kalman filter (``hover_kalman.py``).

**Online mass from the accelerometer** (``mass_tau_s``, off by default; feedback
linearization's option). The IMU measures the specific force along body z,
f_z = F_true / m_true: per newton of the thrust the actuators held just before the
sample (the mixer's output the pipeline reported, ``applied``), f_z / F is a sample of
1 / m. Low-passed with time constant ``mass_tau_s`` and kept within ``MASS_RANGE`` of the
model's mass, it is the ``mass_kg`` of every estimate, which the predictor and a controller
that reads it use in place of the model's. Samples are skipped while the held thrust is
below ``min_thrust_n`` (rotors stopped, free fall), where f_z / F says nothing.

**A known mass** (``known_mass_kg``): every estimate carries that mass instead, for a study that
tells the controller the plant's (``FeedbackLinearization``'s ``plant_mass_kg``).
"""

from __future__ import annotations

import math

import numpy as np

from flightstack.estimation.base import AppliedHistory, Estimator, Wrench
from flightstack.messages import Reference, SensorData, State
from flightstack.model.attitude import euler_from_quat, euler_rate_from_body_rate
from flightstack.params import VehicleParams

MASS_RANGE = (0.5, 2.0)
"""the online mass estimate stays within these multiples of the model's mass"""


def state_from_measurement(m: SensorData) -> State:
    """The estimate straight from ``m`` (module docstring; compiled: ``compiled.euler_from_quat`` and
    ``compiled.euler_rate_from_body_rate``)."""
    euler = euler_from_quat(m.quat)
    body_rate = np.asarray(m.body_rate, dtype=float)
    return State(m.time_usec, np.asarray(m.pos, float), np.asarray(m.vel, float), euler,
                 euler_rate_from_body_rate(euler, body_rate), body_rate)


class DirectEstimator(Estimator):
    """The measurement read directly, the model's predictor; with ``mass_tau_s`` [s] > 0 the online mass
    estimate (module docstring) from ``period_s``'s samples, skipped below ``min_thrust_n`` [N]."""

    def __init__(self, params: VehicleParams, period_s: float, *, mass_tau_s: float | None = None,
                 min_thrust_n: float = 0.0, known_mass_kg: float | None = None):
        super().__init__(params)
        if mass_tau_s is not None and not (math.isfinite(mass_tau_s) and mass_tau_s > 0):
            raise ValueError(f"mass_tau_s must be a positive time [s] or None, got {mass_tau_s!r}")
        if known_mass_kg is not None and not (math.isfinite(known_mass_kg) and known_mass_kg > 0):
            raise ValueError(f"known_mass_kg must be a positive mass [kg] or None, got {known_mass_kg!r}")
        if known_mass_kg is not None and mass_tau_s is not None:
            raise ValueError("a known mass and an online mass estimate exclude each other")
        self.known_mass_kg = known_mass_kg
        """the mass every estimate carries when it is known (a study's), None otherwise"""
        self.mass_gain = None if mass_tau_s is None else 1.0 - math.exp(-period_s / mass_tau_s)
        """low-pass gain per sample of the online mass estimate, None when it is off"""
        self.min_thrust_n = float(min_thrust_n)
        self._held = AppliedHistory((params.weight_n, np.zeros(3)))
        self.reset(None, (params.weight_n, np.zeros(3)))

    def reset(self, state: State | None, wrench: Wrench) -> None:
        """The mass estimate back to the model's; ``wrench`` held until the pipeline reports another."""
        self.inv_mass = 1.0 / self.params.mass_kg
        """1 / m [1/kg] of the estimate (the model's, or the online estimate)"""
        self._held.start(wrench)

    @property
    def mass_kg(self) -> float:
        return 1.0 / self.inv_mass

    def applied(self, time_usec: int, wrench: Wrench, reference: Reference) -> None:
        if self.mass_gain is not None:
            self._held.record(time_usec, wrench)

    def estimate(self, measurement: SensorData) -> State:
        state = state_from_measurement(measurement)
        if self.known_mass_kg is not None:
            return State(state.time_usec, state.pos, state.vel, state.euler, state.euler_rate, state.body_rate,
                         self.known_mass_kg)
        if self.mass_gain is None:
            return state
        held = self._held.at(measurement.time_usec - 1)[0]  # the thrust held just before the sample (integer us)
        if held > self.min_thrust_n:
            sample = float(measurement.accel[2]) / held  # body-z specific force per newton: 1 / m
            inv = self.inv_mass + self.mass_gain * (sample - self.inv_mass)
            lo, hi = MASS_RANGE
            m = self.params.mass_kg
            self.inv_mass = min(max(inv, 1.0 / (hi * m)), 1.0 / (lo * m))
        return State(state.time_usec, state.pos, state.vel, state.euler, state.euler_rate, state.body_rate,
                     self.mass_kg)
