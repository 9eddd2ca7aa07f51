"""What every controller is, and the model they share for the one-step delay compensation.

A controller is built from the vehicle parameters (its model, not the truth), the loop
rate and its weights, and per tick does three things, in this order (``pipeline.py``):

1. ``estimate(measurement)``: the state at the measurement's time t_{k-1}. The default
   converts the pose/twist measurement directly (``estimation/direct.py``); ``lqg``
   runs its Kalman filter instead.
2. ``predict(state, wrench, dt)``: the state one period later, at t_k, under the wrench
   that is being applied meanwhile (chapter 4's compensation; only when switched on).
   The default propagates the rigid-body model in Euler angles (below); ``lqg``
   propagates its filter with its linear model.
3. ``control(state, reference)``: the wrench (collective thrust [N], body torque [N m])
   to apply from t_k, for the reference at t_k. The mixer then makes rotor speeds of it.

The model (thesis eqs. 1.1 and 1.2, corrected: W(theta, psi) and the gyroscopic term)::

    xi_ddot  = (F / m) R(eta) e_z - g e_z
    eta_ddot = W^-1 (J^-1 (tau - Omega x J Omega) - W_dot eta_dot)

Over one period it is advanced by a second-order Taylor step with the accelerations at
the start: the wrench is held (zero-order hold) and the period is short against the
attitude dynamics, so the step's error (O(dt^3) in position and angle) is far below
the sensor noise; ``tests/control/test_base.py`` measures it against a fine integration.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from flightstack.estimation.direct import state_from_measurement
from flightstack.messages import Reference, SensorData, State
from flightstack.model.attitude import body_rate_from_euler_rate
from flightstack.model.dynamics import euler_acc_from_torque
from flightstack.params import VehicleParams

Wrench = tuple[float, np.ndarray]
"""(collective thrust F [N] along body z, body torque tau [N m] body FLU (3,))"""


def model_accelerations(params: VehicleParams, state: State, wrench: Wrench) -> tuple[np.ndarray, np.ndarray]:
    """(xi_ddot [m/s^2] world ENU, eta_ddot [rad/s^2]) of the model under ``wrench``."""
    thrust, torque = wrench
    phi, theta = state.euler[0], state.euler[1]
    z_body = np.array([math.sin(theta), -math.sin(phi) * math.cos(theta), math.cos(phi) * math.cos(theta)])  # (1.5)
    acc = thrust / params.mass_kg * z_body - np.array([0.0, 0.0, params.gravity_m_s2])
    eta_acc = euler_acc_from_torque(params.inertia_kg_m2, state.euler, state.euler_rate, np.asarray(torque),
                                    params.inertia_inv_1_kg_m2)
    return acc, eta_acc


def predict_state(params: VehicleParams, state: State, wrench: Wrench, dt_s: float) -> State:
    """The model's state ``dt_s`` later under the held ``wrench`` (second-order Taylor step)."""
    acc, eta_acc = model_accelerations(params, state, wrench)
    euler = state.euler + state.euler_rate * dt_s + 0.5 * eta_acc * dt_s**2
    euler_rate = state.euler_rate + eta_acc * dt_s
    return State(
        time_usec=state.time_usec + round(dt_s * 1e6),
        pos=state.pos + state.vel * dt_s + 0.5 * acc * dt_s**2,
        vel=state.vel + acc * dt_s,
        euler=euler,
        euler_rate=euler_rate,
        body_rate=body_rate_from_euler_rate(euler, euler_rate),
    )


class Controller(ABC):
    """Base of the controllers; subclasses set ``name`` and implement ``control``."""

    name: str = ""

    def __init__(self, params: VehicleParams, rate_hz: float):
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"loop rate must be positive, got {rate_hz!r}")
        self.params = params
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz

    def reset(self, state: State) -> None:
        """Start from ``state`` (at rest at the trajectory's first point, in the thesis's runs)."""

    def estimate(self, measurement: SensorData) -> State:
        return state_from_measurement(measurement)

    def predict(self, state: State, wrench: Wrench, dt_s: float) -> State:
        return predict_state(self.params, state, wrench, dt_s)

    def applied(self, time_usec: int, wrench: Wrench) -> None:
        """Told by the pipeline: the actuators hold ``wrench`` (what the mixer made of the request) from
        ``time_usec`` on. The default has no use for it; a filter (``lqg``) needs it for its time update."""

    @abstractmethod
    def control(self, state: State, reference: Reference) -> Wrench:
        """The wrench to apply for ``reference`` from the state ``state``."""
