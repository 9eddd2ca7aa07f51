"""Jacobian linearization at hover with LQG, tracking by the thesis's scheme (thesis 2.2), in discrete time.

**Linearization (2.19-2.28).** The 12-state x = (xi, xi_dot, eta, eta_dot) with
u = (F, tau) moves by the model's right-hand side (2.26 with docs/errata.md item 4, exact rotational
dynamics: ``base.model_accelerations``)::

    xi_ddot  = (F / m) [sin th, -sin ph cos th, cos ph cos th] - g e_z
    eta_ddot = W^-1 (J^-1 (tau - Omega x J Omega) - W_dot eta_dot)

At the trim point (2.27) x_0 = 0, u_0 = (m g, 0, 0, 0) its Jacobians are computed here by
central differences (``hover_jacobians``); ``tests/control/test_lqg.py`` checks them
against (2.28) written out by hand::

    xi_ddot  = [g theta, -g phi, dF / m],   eta_ddot = J^-1 dtau

The thesis's controlled model is the 9-state (xi_dot, eta, eta_dot) part (A_9, B_9), the
filter's the 12-state (A~, B~) with the position integrators (2.42).

**Checks (2.2.2).** rank ctrb(A_9, B_9) = 9, rank obsv(A_9, C_9) = 9 with C_9 of (2.29)
(velocity and angles), rank obsv(A~, C~) = 12 for the filter's outputs (position,
velocity, angles); the constructor raises ValueError otherwise.

**Regulator.** K (4 x 9) from ``dlqr`` on the ZOH model at the loop rate (``dlqr_zoh``:
A_9d - B_9d K stable), weights ``q`` (9) and ``r`` (4).

**Tracking (2.40, 2.41, 2.2.4).** The controlled state is the deviation from the flatness
reference with the position folded into the velocity error::

    v_ref   = xi_d_dot + k (xi_d - xi)
    delta^x = (xi_dot - v_ref, eta - eta_ref, eta_dot - eta_ref_dot) = T delta~x
    T       = [[k I, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I]]
    u       = u_ref - K delta^x,   u_ref = (F_ref, tau_ref)

with delta~x the filter's state (2.42). The thesis prints T with -k I; that contradicts
its own v_ref (xi_dot - v_ref = (xi_dot - xi_d_dot) + k (xi - xi_d)) and would feed the
position error back with the wrong sign, so the T here follows v_ref (a test shows both).
The reference (eta_ref, eta_ref_dot, F_ref, tau_ref) is the flatness map's (3.10 with
docs/errata.md item 7, exact tau_ref): it is the operating-point feedforward of (2.41), what lets the
hover-designed gain track at speed. Since the position enters only through v_ref, the
real closed loop is the 12-state A~_d - B~_d K T; the constructor checks that it is stable
too (too large a k breaks it, as the thesis warns). There is no integral action: a
model error in mass leaves an altitude offset e_z = -dF / (K_F,vz k) (thesis 4.1.3, docs/errata.md item 9).

**Yaw.** (2.28) is the linearization at psi = 0. At a hover with yaw psi_0 only B changes:
its torque block is W(0, psi_0)^-1 J^-1 = J^-1 N(psi_0) with N = J W(0, psi_0)^-1 J^-1
(A does not depend on psi_0). The torque channel therefore works in the psi = 0
coordinates: tau - tau_ref = N(psi_ref)^-1 (-K delta^x)_tau in the control law and
N(psi_ref) (tau - tau_ref) into the filter. At psi_ref = 0 (the thesis's runs) N = I.

**Estimation and the one-step delay.** The estimator is the pipeline's first stage, built by
``estimator()``: the Kalman filter of (2.42) (``estimation/kalman.py``) fed by the pipeline with
what the actuators held and the reference aimed at (``estimation/hover_kalman.py``: one time
update per measurement, the delay compensation as the time update's mean). ``control`` is a
function of (state, reference) alone.
"""

from __future__ import annotations

import control as ct
import numpy as np

from flightstack import compiled
from flightstack.control.base import Controller
from flightstack.control.discretize import DiscreteDesign, dlqr_zoh, zoh
from flightstack.estimation.base import Wrench, model_accelerations
from flightstack.estimation.hover_kalman import KalmanEstimator, yaw_map
from flightstack.estimation.kalman import (
    ATT,
    N_INPUT,
    N_STATE,
    POS,
    RATE,
    VEL,
    YAW,
    DeviationKalmanFilter,
    ProcessNoise,
    augment,
    measurement_covariance,
    output_matrix,
)
from flightstack.estimation.noise import SensorNoise
from flightstack.messages import Reference, State
from flightstack.params import VehicleParams

DEFAULT_Q = (10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 0.1, 0.1, 0.1)
"""weights on delta^x = (xi_dot - v_ref [m/s] x3, eta - eta_ref [rad] x3, eta_dot - eta_ref_dot [rad/s] x3).
With ``DEFAULT_R`` and k = 2 the slowest closed-loop poles (A~d - B~d K T, as s = ln z / dt) are the
horizontal position pair at -1.8 +- 3.1j rad/s, the vertical velocity gain K_F,vz = 3.1 N/(m/s).
Stiffer weights (20 on every velocity and angle) track no better under the default noise and lose
the spiral at 4 m/s with mass and inertia +50 % (thrust saturates on the first ramp and the mixer
gives up roll and pitch torque); these keep it."""
DEFAULT_R = (1.0, 400.0, 400.0, 400.0)
"""weights on (F - F_ref [N], tau - tau_ref [N m] x3)"""
DEFAULT_K_REF = 2.0
"""k of v_ref [1/s]: the position error's rate of return (thesis 2.2.4 leaves it free)"""
C9 = np.hstack([np.eye(6), np.zeros((6, 3))])
"""(2.29): velocity and angles measured, of (xi_dot, eta, eta_dot)"""


def rhs(params: VehicleParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """F(x, u) of (2.19) for the 12-state, from the model (2.26 with docs/errata.md item 4, exact rotation)."""
    state = State(0, x[POS], x[VEL], x[ATT], x[RATE], np.zeros(3))
    acc, eta_acc = model_accelerations(params, state, (float(u[0]), u[1:]))
    return np.concatenate([x[VEL], acc, x[RATE], eta_acc])


def hover_jacobians(params: VehicleParams, yaw: float = 0.0, step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) = (dF/dx, dF/du) (2.24) at the hover trim (2.27) with yaw ``yaw``, by central differences.

    Steps are ``step`` times the variable's scale (1 for states, m g for the thrust, m g l for torques)."""
    x0 = np.zeros(N_STATE)
    x0[YAW] = yaw
    u0 = np.array([params.weight_n, 0.0, 0.0, 0.0])
    A = np.empty((N_STATE, N_STATE))
    for i in range(N_STATE):
        e = np.zeros(N_STATE)
        e[i] = step
        A[:, i] = (rhs(params, x0 + e, u0) - rhs(params, x0 - e, u0)) / (2 * step)
    B = np.empty((N_STATE, N_INPUT))
    scales = [params.weight_n] + [params.weight_n * params.arm_length_m] * 3
    for i in range(N_INPUT):
        e = np.zeros(N_INPUT)
        e[i] = step * scales[i]
        B[:, i] = (rhs(params, x0, u0 + e) - rhs(params, x0, u0 - e)) / (2 * e[i])
    return A, B


def tracking_transform(k_ref) -> np.ndarray:
    """T (9 x 12) with delta^x = T delta~x, from v_ref = xi_d_dot + k (xi_d - xi) (2.2.4; see the module docstring)."""
    k = np.broadcast_to(np.asarray(k_ref, float), (3,))
    T = np.zeros((9, N_STATE))
    T[0:3, POS] = np.diag(k)
    T[0:3, VEL] = np.eye(3)
    T[3:9, 6:12] = np.eye(6)
    return T


KALMAN_FILTERS = ("steady", "time-varying")


def _rank_check(name: str, M: np.ndarray, n: int) -> None:
    rank = np.linalg.matrix_rank(M)
    if rank < n:
        raise ValueError(f"{name} has rank {rank} < {n}: the linearized model is not usable for LQG")


class LQG(Controller):
    """Thesis 2.2: hover Jacobians, discrete LQR on (2.40), Kalman filter on (2.42), tracking by (2.41).

    Keywords: ``q`` (9) and ``r`` (4) the LQR weights (``DEFAULT_Q``, ``DEFAULT_R``),
    ``k_ref`` k of v_ref [1/s] (scalar or per axis), ``noise`` the ``SensorNoise`` the
    measurement covariance comes from (default ``SensorNoise()``), ``process_noise`` a
    :class:`ProcessNoise` (densities of V), ``kalman`` "steady" (the stationary gain from the
    discrete Riccati equation, computed once: the default) or "time-varying" (filterpy's filter).
    """

    name = "lqg"

    def __init__(self, params: VehicleParams, rate_hz: float, *, q=DEFAULT_Q, r=DEFAULT_R, k_ref=DEFAULT_K_REF,
                 noise=None, process_noise: ProcessNoise | None = None, kalman: str = "steady"):
        super().__init__(params, rate_hz)
        if kalman not in KALMAN_FILTERS:
            raise ValueError(f"kalman must be one of {', '.join(KALMAN_FILTERS)}, got {kalman!r}")
        if noise is None:
            noise = SensorNoise()
        k = np.broadcast_to(np.asarray(k_ref, float), (3,)).copy()
        if not np.all(np.isfinite(k) & (k > 0)):
            raise ValueError(f"k_ref must be positive, got {k_ref!r}")
        self.noise = noise
        self.process_noise = process_noise if process_noise is not None else ProcessNoise()

        # linearization (2.24-2.28) and the checks of 2.2.2
        A, B = hover_jacobians(params)
        self.A, self.B = A, B
        self.A9, self.B9 = A[3:, 3:], B[3:]
        _rank_check("ctrb(A, B) of (2.28)", ct.ctrb(self.A9, self.B9), 9)
        _rank_check("obsv(A, C) of (2.28, 2.29)", ct.obsv(self.A9, C9), 9)
        self.A_aug, self.B_aug = augment(self.A9, self.B9)
        _rank_check("obsv(A~, C~) of (2.42)", ct.obsv(self.A_aug, output_matrix()), N_STATE)

        # regulator and tracking (2.40, 2.41)
        self.lqr: DiscreteDesign = dlqr_zoh(self.A9, self.B9, np.diag(q), np.diag(r), self.period_s)
        self.K = self.lqr.K
        self.T = tracking_transform(k)
        self.k_ref = k
        self.KT = self.K @ self.T
        Ad, Bd = zoh(self.A_aug, self.B_aug, self.period_s)
        self.tracking_poles = np.linalg.eigvals(Ad - Bd @ self.KT)
        radius = float(np.max(np.abs(self.tracking_poles)))
        if radius >= 1.0:
            raise ValueError(f"tracking closed loop A~d - B~d K T unstable (spectral radius {radius:.6f}): lower k_ref")

        # the Kalman filter (2.42), built by estimator()
        self.period_usec = round(self.period_s * 1e6)
        self.R_meas = measurement_covariance(noise)
        self.kalman = kalman
        self.inertia = params.inertia_kg_m2
        self.inertia_inv = np.linalg.inv(self.inertia)

    def yaw_map(self, yaw: float) -> np.ndarray:
        """N(psi) = J W(0, psi)^-1 J^-1: body torque -> the torque of the psi = 0 model."""
        return yaw_map(self.inertia, self.inertia_inv, yaw)

    @staticmethod
    def map_yaw(reference_yaw: float) -> float:
        """The yaw [rad] of the hover the law's torque channel is mapped at: the reference's (module docstring)."""
        return reference_yaw

    def initial_covariance(self) -> np.ndarray:
        """The time-varying filter's covariance at a start: the measurement's, and the Euler rates' from the
        rate noise (at least 0.05 rad/s)."""
        rate_std = max(getattr(self.noise, "rate_std_rad_s", 0.0), 0.05)
        return np.diag(np.concatenate([np.diag(self.R_meas), np.full(3, rate_std**2)]))

    def estimator(self) -> KalmanEstimator:
        """A new Kalman filter of (2.42) as the pipeline's estimator stage."""
        kf = DeviationKalmanFilter(self.A_aug, self.B_aug, self.process_noise.density(), self.R_meas,
                                   self.period_usec, steady=self.kalman == "steady")
        return KalmanEstimator(self.params, kf, self.initial_covariance())

    # --- the control law (2.40, 2.41) ---------------------------------------------------
    def control(self, state: State, reference: Reference) -> Wrench:
        """u = u_ref - K T delta~x (2.40, 2.41), the torque back from the psi = 0 coordinates; compiled
        (``compiled.lqg_law``)."""
        s = reference.sample
        x = state.vector()
        ref_x = np.concatenate([s.pos, s.vel, reference.euler, reference.euler_rate])
        torque = np.empty(3)
        thrust = compiled.lqg_law(self.KT, self.inertia, self.inertia_inv, x, ref_x, float(reference.thrust),
                                  np.asarray(reference.torque, dtype=float), self.map_yaw(float(ref_x[YAW])), torque)
        return thrust, torque
