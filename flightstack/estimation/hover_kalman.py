"""The LQG's estimator stage: its Kalman filter (``kalman.py``) fed by the pipeline, one step per measurement.

**Inputs, explicitly.** The filter's time update over [t_{j}, t_{j+1}] needs the wrench the
actuators held over that interval and the reference point its deviation is taken from.
Both come from the pipeline's ``applied(time_usec, wrench, reference)`` after each mixer
call: the mixer's output (what the rotors were told to produce, not the controller's
request) held from ``time_usec`` on, and the reference the controller aimed at for that
time, which is the reference at the next measurement's time (a command is applied one
period after the measurement it answers). Before any report the wrench given to ``reset``
is in force (the hover when none was given).

**One time update per measurement** (``estimate``): from the posterior at t_{k-2} with the
wrench held over [t_{k-2}, t_{k-1}] to the measurement's time t_{k-1}, then the measurement
update. ``predict`` (the delay compensation) does not touch the filter: it returns the time
update's mean from t_{k-1} to t_k under the wrench it is given (the filter's linear model, its
reference moved on by its own derivatives); given another state than the filter's estimate it
falls back to the model's predictor.

**Yaw.** The filter's model is the hover linearization at psi = 0 (thesis 2.28); at a hover
with yaw psi_0 only its torque input changes, by N(psi_0) = J W(0, psi_0)^-1 J^-1
(``yaw_map``; derivation in ``control/lqg.py``), so an applied torque enters the filter as
N(psi_ref) (tau - tau_ref).
"""

from __future__ import annotations

import numpy as np

from flightstack.estimation.base import AppliedHistory, Estimator, Wrench, predict_state
from flightstack.estimation.kalman import (
    ATT,
    N_INPUT,
    POS,
    RATE,
    VEL,
    YAW,
    DeviationKalmanFilter,
    ReferencePoint,
    difference,
)
from flightstack.messages import Reference, SensorData, State
from flightstack.model.attitude import (
    body_rate_from_euler_rate,
    euler_from_quat,
    euler_rate_from_body_rate,
    euler_rate_matrix,
    wrap_angle,
)
from flightstack.params import VehicleParams


def yaw_map(inertia: np.ndarray, inertia_inv: np.ndarray, yaw: float) -> np.ndarray:
    """N(psi) = J W(0, psi)^-1 J^-1: body torque -> the torque of the psi = 0 model (W(0, psi) is orthogonal)."""
    return inertia @ euler_rate_matrix(0.0, yaw).T @ inertia_inv


def state_from_vector(x: np.ndarray, time_usec: int) -> State:
    """The ``State`` of a 12-state x = (xi, xi_dot, eta, eta_dot) at ``time_usec``, yaw wrapped to (-pi, pi]."""
    euler = x[ATT].copy()
    euler[2] = float(wrap_angle(euler[2]))
    return State(int(time_usec), x[POS].copy(), x[VEL].copy(), euler, x[RATE].copy(),
                 body_rate_from_euler_rate(euler, x[RATE]))


class KalmanEstimator(Estimator):
    """The estimator stage around a ``DeviationKalmanFilter`` (module docstring).

    ``initial_covariance`` (12, 12): the time-varying filter's covariance at a start (the steady
    filter keeps its stationary one)."""

    def __init__(self, params: VehicleParams, kalman_filter: DeviationKalmanFilter,
                 initial_covariance: np.ndarray):
        super().__init__(params)
        self.filter = kalman_filter
        self.initial_covariance = np.asarray(initial_covariance, float)
        self.inertia = params.inertia_kg_m2
        self.inertia_inv = np.linalg.inv(self.inertia)
        self._held = AppliedHistory((params.weight_n, np.zeros(3)))
        self._next_ref: tuple[int, ReferencePoint] | None = None

    def input_deviation(self, wrench: Wrench, ref: ReferencePoint) -> np.ndarray:
        """delta~u (2.42) of an applied wrench, relative to ``ref``, in the psi = 0 coordinates."""
        thrust, torque = wrench
        du = np.empty(N_INPUT)
        du[0] = thrust - ref.u[0]
        du[1:] = yaw_map(self.inertia, self.inertia_inv, ref.yaw) @ (np.asarray(torque, float) - ref.u[1:])
        return du

    def applied(self, time_usec: int, wrench: Wrench, reference: Reference) -> None:
        self._held.record(time_usec, wrench)
        self._next_ref = (int(time_usec), ReferencePoint.from_reference(reference))

    def _start(self, x: np.ndarray, time_usec: int, wrench: Wrench | None = None) -> None:
        """The filter at ``x``; ``wrench`` in force from then on (None: the one in force before any report)."""
        ref = ReferencePoint.hover(x[POS], float(x[YAW]), self.params.weight_n)
        self.filter.initialize(x, self.initial_covariance, ref, time_usec)
        self._held.start(wrench)
        self._next_ref = None

    def reset(self, state: State, wrench: Wrench) -> None:
        """Start the filter at ``state`` (relative to the hover trim there, until a reference arrives)."""
        self._start(state.vector(), state.time_usec, wrench)

    def estimate(self, measurement: SensorData) -> State:
        """Filter step: time update to the measurement's time (once), then the measurement update (2.42)."""
        m = measurement
        euler = euler_from_quat(np.asarray(m.quat, float))
        y = np.concatenate([m.pos, m.vel, euler])
        t = int(m.time_usec)
        f = self.filter
        if not f.initialized:
            rate = euler_rate_from_body_rate(euler, np.asarray(m.body_rate, float))
            self._start(np.concatenate([y, rate]), t)
        dt = t - f.time_usec
        if dt < 0:
            raise ValueError(f"measurement at {t} us is older than the filter's state at {f.time_usec} us")
        if dt > 0:
            u = self._held.at(f.time_usec)
            new_ref = self._next_ref[1] if self._next_ref is not None and self._next_ref[0] == t else None
            f.time_update(self.input_deviation(u, f.ref), dt, new_ref)
        f.measurement_update(y)
        return state_from_vector(f.mean, t)

    def predict(self, state: State, wrench: Wrench, dt_s: float) -> State:
        """Delay compensation: the filter's time update of the mean under ``wrench`` over dt_s (filter unchanged)."""
        f = self.filter
        dt_usec = round(dt_s * 1e6)
        if not f.initialized or state.time_usec != f.time_usec:
            return predict_state(self.params, state, wrench, dt_s)  # not the filter's estimate
        x = state.vector()
        dev = difference(x, f.ref.x)  # the filter's deviation when ``state`` is its estimate
        x_next = f.propagated(self.input_deviation(wrench, f.ref), dt_usec, dev)
        return state_from_vector(x_next, state.time_usec + dt_usec)
