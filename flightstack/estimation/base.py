"""What every estimator is, and the model step of the one-step delay compensation they share.

The estimator is the control pipeline's first stage (``control/pipeline.py``). Per tick,
in this order:

1. ``estimate(measurement)``: the state at the measurement's time t_{k-1}; called exactly
   once per measurement (a filter makes its time update there).
2. ``predict(state, wrench, dt_s)``: the state one period later, at t_k, under the wrench
   the actuators hold meanwhile (chapter 4's compensation; only when it is switched on).
   It leaves the estimator as it was.
3. ``applied(time_usec, wrench, reference)``: told by the pipeline after the mixer, what
   the actuators hold from ``time_usec`` on (the mixer's output, not the controller's
   request) and the reference the controller aimed at for that time. This is the only way
   an estimator learns the input; a filter's next time update uses it.

``reset(state, wrench)`` starts it at ``state`` with ``wrench`` in force.

The model (thesis eqs. 1.1 and 1.2, corrected: W(theta, psi) and the gyroscopic term)::

    xi_ddot  = (F / m) R(eta) e_z - g e_z
    eta_ddot = W^-1 (J^-1 (tau - Omega x J Omega) - W_dot eta_dot)

Over one period it is advanced by a second-order Taylor step with the accelerations at
the start (``predict_state``): the wrench is held (zero-order hold) and the period is short
against the attitude dynamics, so the step's error (O(dt^3) in position and angle) is far
below the sensor noise; ``tests/estimation/test_estimators.py`` measures it against a fine
integration.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from flightstack import compiled
from flightstack.messages import Reference, SensorData, State
from flightstack.model.attitude import body_rate_from_euler_rate, singular
from flightstack.model.dynamics import euler_acc_from_torque
from flightstack.params import VehicleParams

Wrench = tuple[float, np.ndarray]
"""(collective thrust F [N] along body z, body torque tau [N m] body FLU (3,))"""


def model_accelerations(params: VehicleParams, state: State, wrench: Wrench,
                        mass_kg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(xi_ddot [m/s^2] world ENU, eta_ddot [rad/s^2]) of the model under ``wrench``; ``mass_kg`` in place
    of the model's mass when given."""
    thrust, torque = wrench
    phi, theta = state.euler[0], state.euler[1]
    z_body = np.array([math.sin(theta), -math.sin(phi) * math.cos(theta), math.cos(phi) * math.cos(theta)])  # (1.5)
    mass = params.mass_kg if mass_kg is None else mass_kg
    acc = thrust / mass * z_body - np.array([0.0, 0.0, params.gravity_m_s2])
    eta_acc = euler_acc_from_torque(params.inertia_kg_m2, state.euler, state.euler_rate, np.asarray(torque),
                                    params.inertia_inv_1_kg_m2)
    return acc, eta_acc


def predict_state(params: VehicleParams, state: State, wrench: Wrench, dt_s: float) -> State:
    """The model's state ``dt_s`` later under the held ``wrench`` (second-order Taylor step, compiled:
    ``compiled.predict``); the mass the state carries (an estimate) in place of the model's when it has one."""
    x = state.vector()
    out = np.empty(12)
    mass = params.mass_kg if state.mass_kg is None else state.mass_kg
    if not compiled.predict(mass, params.gravity_m_s2, params.inertia_kg_m2, params.inertia_inv_1_kg_m2, x,
                            float(wrench[0]), np.asarray(wrench[1], dtype=float), dt_s, out):
        raise singular(float(state.euler[1]))
    euler, euler_rate = out[6:9], out[9:12]
    return State(state.time_usec + round(dt_s * 1e6), out[0:3], out[3:6], euler, euler_rate,
                 body_rate_from_euler_rate(euler, euler_rate), state.mass_kg)


class AppliedHistory:
    """What the actuators held, as the pipeline reported it: the wrenches applied from their times on, and the
    one in force before any report (given at ``start``). Only the newest records are kept: a query drops those
    older than the one it returns (estimators ask in time order)."""

    def __init__(self, wrench: Wrench):
        self.start(wrench)

    def start(self, wrench: Wrench | None = None) -> None:
        """Forget every record; ``wrench`` (None: the one given last) is in force until the first."""
        if wrench is not None:
            self._before = (float(wrench[0]), np.asarray(wrench[1], float))
        self._records: list[tuple[int, Wrench]] = []

    def record(self, time_usec: int, wrench: Wrench) -> None:
        """``wrench`` is held from ``time_usec`` [us] on (times reported in increasing order)."""
        self._records.append((int(time_usec), (float(wrench[0]), np.asarray(wrench[1], float))))

    def at(self, time_usec: int) -> Wrench:
        """The wrench in force at ``time_usec``: the latest applied at or before it (the start's before any)."""
        records = self._records
        i = len(records) - 1
        while i >= 0 and records[i][0] > time_usec:
            i -= 1
        if i < 0:
            return self._before
        del records[:i]
        return records[0][1]


class Estimator(ABC):
    """Base of the estimators; subclasses implement ``estimate``. The default predictor is the model's."""

    def __init__(self, params: VehicleParams):
        self.params = params

    def reset(self, state: State, wrench: Wrench) -> None:
        """Start from ``state``, with ``wrench`` in force at its time."""

    @abstractmethod
    def estimate(self, measurement: SensorData) -> State:
        """The state at ``measurement``'s time."""

    def predict(self, state: State, wrench: Wrench, dt_s: float) -> State:
        return predict_state(self.params, state, wrench, dt_s)

    def applied(self, time_usec: int, wrench: Wrench, reference: Reference) -> None:
        """The actuators hold ``wrench`` from ``time_usec`` on, aimed at ``reference`` (the default has no use
        for it)."""
