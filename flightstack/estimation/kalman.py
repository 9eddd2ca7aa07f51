"""The LQG's Kalman filter: the position-augmented hover model in deviations from the reference.

**State and model (thesis 2.42).** The filter's state is the deviation of the vehicle's
12-state x = (xi, xi_dot, eta, eta_dot) from the reference (flatness) trajectory::

    delta_x~ = (xi - xi_d, xi_dot - xi_d_dot, eta - eta_ref, eta_dot - eta_ref_dot)
    delta_u~ = (F - F_ref, tau - tau_ref)

and it moves with the hover Jacobians augmented by the position integrators,
A~ = [[0, I, 0, 0], [0, A_9]] and B~ = [[0], [B_9]] (2.28 with docs/errata.md item 4 and an extra
line of integrators / zeros, 2.42). ZOH at the loop period gives A_d, B_d. The
reference itself moves along its own (flat, nonlinear) trajectory; only the deviation
is propagated by the linear model. Per time update, with the reference point r_j at the
interval's start (its state x_r, derivatives and input u_r)::

    delta_x~^-_{j+1} = A_d delta_x~_j + B_d delta_u~_j                       (2.42, discrete)
    x^-_{j+1}       = r_j(t_j + dt) + delta_x~^-_{j+1}

r_j(t_j + dt) is the reference point moved on by a second-order Taylor step of its own
derivatives (the flatness reference's vel, acc, jerk, euler_rate and euler_acc; an
equilibrium stays put). When the true reference at t_{j+1} is known the deviation is
re-expressed relative to it (``rebase``): the two differ by O(dt^3).

**Measurement (2.42, appendix A.2.3).** y = (xi, xi_dot, eta) as the motion-capture system
reports them (position, velocity, and the Euler angles of the measured quaternion),
delta_y~ = y - C~ x_ref with C~ = [I_9, 0_(9x3)]; the angular velocity is not measured,
as in (2.29). The yaw innovation is wrapped to (-pi, pi].

**Covariances.** W (measurement, 2.34) = diag(sigma_pos^2 I3, sigma_vel^2 I3, sigma_att^2 I3)
from the sensor settings (``flightstack.estimation.noise.SensorNoise``): the attitude noise is a small
rotation with per-axis std sigma_att about body axes, and near hover (theta = 0, where
W(theta, psi) is orthogonal) each Euler angle then has std sigma_att. The thesis
requires W strictly positive definite ("no sensor without noise"); a zero std is floored
at ``MIN_STD``. The process noise V (2.34) enters every state (the thesis's identity
transfer matrix, 2.2.3), white in continuous time with the densities of
:class:`ProcessNoise`, and is discretized exactly over the period (Van Loan):
Q_d = int_0^dt exp(A~ s) V exp(A~' s) ds.

**Steady state (the default of the LQG).** The model is time-invariant (A_d, C~, Q_d, W fixed at
the loop period), so the filter's gain converges to the stationary one: P^- solves the
discrete Riccati equation P = A_d P A_d' - A_d P C' (C P C' + W)^-1 C P A_d' + Q_d and
K = P^- C' (C P^- C' + W)^-1 (``steady_state``, scipy's ``solve_discrete_are``). With
``steady=True`` that gain is computed once and every step is two matrix-vector products,
x^- = A_d x + B_d u and x = x^- + K (z - C x^-), as an embedded target runs it; the
covariance stays at the stationary posterior (I - K C) P^-. A step of another length
(a sample dropped in real time) is propagated with its own A_d and B_d and keeps the gain. ``tests/control/test_lqg.py``
checks that K equals the gain filterpy's filter converges to and that the two filters'
estimates meet. Without it (``steady=False``) the filter is
``filterpy.kalman.KalmanFilter`` (predict: x = F x + B u, P = F P F' + Q; update in
Joseph form), its gain starting from the initial covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import scipy.linalg
from filterpy.kalman import KalmanFilter

from flightstack.control.discretize import zoh
from flightstack.model.attitude import wrap_angle

POS, VEL, ATT, RATE = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
"""index ranges of xi, xi_dot, eta, eta_dot in the 12-state"""
YAW = 8
"""index of psi in the 12-state (and in the measurement)"""
N_STATE, N_OUTPUT, N_INPUT = 12, 9, 4

MIN_STD = (1e-4, 1e-3, 1e-4)
"""floors of the measurement stds (position [m], velocity [m/s], attitude [rad])"""


def output_matrix() -> np.ndarray:
    """C~ (9, 12): position, velocity and Euler angles measured, Euler rates not (2.42)."""
    return np.hstack([np.eye(N_OUTPUT), np.zeros((N_OUTPUT, 3))])


def augment(A9: np.ndarray, B9: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A~, B~) of (2.42): the 9-state (xi_dot, eta, eta_dot) model with the position integrators."""
    A = np.zeros((N_STATE, N_STATE))
    A[POS, VEL] = np.eye(3)
    A[3:, 3:] = A9
    B = np.zeros((N_STATE, B9.shape[1]))
    B[3:] = B9
    return A, B


@dataclass(frozen=True)
class ProcessNoise:
    """Continuous white process noise densities V (2.34), one per state group, per axis.

    Defaults: the deviation model is exact for a flat reference at hover, so what it
    misses is the hover linearization's error at tilt (a few tenths of m/s^2 at 20-30
    deg), unmodelled rotor lag and, in the robustness runs, the mass and inertia errors.
    Those enter as accelerations; position and angle get a small density so that the
    filter never trusts its integrators blindly. The defaults were chosen in closed loop
    (spiral at 4 m/s, default sensor noise) as a compromise: higher densities pass more
    measurement noise into the rotor commands, lower ones trust the model more and make
    the altitude offset under a mass error larger (the model's thrust-to-acceleration gain
    is then wrong and the filter's velocity is biased).
    """

    pos_m_sqrt_s: float = 0.01
    """position density [m / sqrt(s)]"""
    vel_m_s_sqrt_s: float = 0.3
    """velocity (acceleration noise) density [m/s / sqrt(s)] = [m/s^2 / sqrt(Hz)]"""
    att_rad_sqrt_s: float = 0.01
    """Euler-angle density [rad / sqrt(s)]"""
    rate_rad_s_sqrt_s: float = 1.0
    """Euler-rate (angular acceleration noise) density [rad/s / sqrt(s)]"""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ProcessNoise.{f.name} must be finite and > 0, got {v!r}")

    def density(self) -> np.ndarray:
        """V (12, 12), diagonal."""
        return np.diag(np.repeat([self.pos_m_sqrt_s, self.vel_m_s_sqrt_s, self.att_rad_sqrt_s,
                                  self.rate_rad_s_sqrt_s], 3) ** 2)


def measurement_covariance(noise) -> np.ndarray:
    """W (9, 9) from a ``SensorNoise``'s position, velocity and attitude stds (floored at ``MIN_STD``)."""
    stds = (max(noise.pos_std_m, MIN_STD[0]), max(noise.vel_std_m_s, MIN_STD[1]), max(noise.att_std_rad, MIN_STD[2]))
    return np.diag(np.repeat(stds, 3) ** 2)


def discrete_process_covariance(A: np.ndarray, V: np.ndarray, dt_s: float) -> np.ndarray:
    """Q_d = int_0^dt exp(A s) V exp(A' s) ds (Van Loan's method)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = V
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt_s)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    return 0.5 * (Q + Q.T)


def steady_state(Ad: np.ndarray, C: np.ndarray, Qd: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P^-, K) of the stationary filter: P^- solves the discrete Riccati equation
    P = A P A' - A P C' (C P C' + R)^-1 C P A' + Q, and K = P C' (C P C' + R)^-1 (update gain)."""
    P = scipy.linalg.solve_discrete_are(Ad.T, C.T, Qd, R)
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return P, K


@dataclass(frozen=True)
class ReferencePoint:
    """The reference at one time, as the filter and the controller need it."""

    x: np.ndarray
    """(12,) (xi_d, xi_d_dot, eta_ref, eta_ref_dot)"""
    x_dot: np.ndarray
    """(12,) its time derivative"""
    x_ddot: np.ndarray
    """(12,) its second time derivative (eta_ref_dddot is not available: 0)"""
    u: np.ndarray
    """(4,) (F_ref [N], tau_ref [N m])"""

    @classmethod
    def hover(cls, pos, yaw: float, thrust_n: float) -> ReferencePoint:
        """The trim point (2.27) at ``pos`` with yaw ``yaw``: an equilibrium."""
        x = np.zeros(N_STATE)
        x[POS] = pos
        x[YAW] = yaw
        u = np.zeros(N_INPUT)
        u[0] = thrust_n
        return cls(x, np.zeros(N_STATE), np.zeros(N_STATE), u)

    @classmethod
    def from_reference(cls, ref) -> ReferencePoint:
        """From a ``flightstack.messages.Reference`` (the flatness map's output)."""
        s = ref.sample
        zero = np.zeros(3)
        x = np.concatenate([s.pos, s.vel, ref.euler, ref.euler_rate])
        x_dot = np.concatenate([s.vel, s.acc, ref.euler_rate, ref.euler_acc])
        x_ddot = np.concatenate([s.acc, s.jerk, ref.euler_acc, zero])
        u = np.concatenate([[ref.thrust], ref.torque])
        return cls(x, x_dot, x_ddot, u)

    def moved(self, dt_s: float) -> np.ndarray:
        """The reference state dt_s later by its own second-order Taylor step."""
        return self.x + self.x_dot * dt_s + 0.5 * self.x_ddot * dt_s**2

    @property
    def yaw(self) -> float:
        return float(self.x[YAW])


def difference(x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """x - x_ref (12,) with the yaw difference wrapped."""
    d = x - x_ref
    d[YAW] = wrap_angle(d[YAW])
    return d


class DeviationKalmanFilter:
    """Discrete Kalman filter (filterpy) on (2.42): the state is the deviation from a reference point.

    ``time_update`` and ``measurement_update`` are the two halves of a filter step;
    ``propagated`` is the time update's mean without touching the filter (for the delay
    compensation). Times are integer microseconds.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, V: np.ndarray, R: np.ndarray, period_usec: int,
                 steady: bool = False):
        self.A, self.B, self.V = np.asarray(A, float), np.asarray(B, float), np.asarray(V, float)
        self.C = output_matrix()
        self.period_usec = int(period_usec)
        self._models: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        Ad, Bd, Qd = self.model(self.period_usec)
        self.kf = KalmanFilter(dim_x=N_STATE, dim_z=N_OUTPUT, dim_u=self.B.shape[1])
        self.kf.F, self.kf.B, self.kf.Q = Ad, Bd, Qd
        self.kf.H, self.kf.R = self.C, np.asarray(R, float)
        self.kf.x = np.zeros(N_STATE)
        self.steady = bool(steady)
        """the stationary gain, computed once (else filterpy's time-varying filter)"""
        if self.steady:
            P_prior, K = steady_state(Ad, self.C, Qd, self.kf.R)
            self.kf.K, self.kf.P_prior = K, P_prior
            self._P_steady = (np.eye(N_STATE) - K @ self.C) @ P_prior
            self.kf.P = self._P_steady.copy()
        self.ref: ReferencePoint | None = None
        self.time_usec: int | None = None

    def model(self, dt_usec: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_d, B_d, Q_d) over dt_usec (ZOH); the loop period's is kept, any other computed when asked."""
        if dt_usec in self._models:
            return self._models[dt_usec]
        dt = dt_usec * 1e-6
        Ad, Bd = zoh(self.A, self.B, dt)
        model = (Ad, Bd, discrete_process_covariance(self.A, self.V, dt))
        if dt_usec == self.period_usec:
            self._models[dt_usec] = model
        return model

    @property
    def initialized(self) -> bool:
        return self.time_usec is not None

    def initialize(self, x: np.ndarray, P: np.ndarray, ref: ReferencePoint, time_usec: int) -> None:
        """Start at the absolute 12-state ``x`` with covariance ``P`` (the steady filter keeps its stationary one),
        relative to ``ref`` at ``time_usec``."""
        self.ref = ref
        self.kf.x = difference(np.asarray(x, float), ref.x)
        self.kf.P = self._P_steady.copy() if self.steady else np.array(P, dtype=float)
        self.time_usec = int(time_usec)

    @property
    def deviation(self) -> np.ndarray:
        """delta_x~ (12,) relative to ``ref``."""
        return self.kf.x

    @property
    def mean(self) -> np.ndarray:
        """The absolute 12-state estimate x_ref + delta_x~ (yaw continuous with the reference's)."""
        return self.ref.x + self.kf.x

    @property
    def covariance(self) -> np.ndarray:
        return self.kf.P

    def propagated(self, du: np.ndarray, dt_usec: int, deviation: np.ndarray | None = None) -> np.ndarray:
        """The absolute mean dt_usec later under delta_u~ = ``du`` from ``deviation`` (default: the
        filter's own); the time update's mean, but the filter is unchanged."""
        Ad, Bd, _ = self.model(dt_usec)
        dev = self.kf.x if deviation is None else deviation
        return self.ref.moved(dt_usec * 1e-6) + Ad @ dev + Bd @ du

    def time_update(self, du: np.ndarray, dt_usec: int, new_ref: ReferencePoint | None = None) -> None:
        """Prior at time_usec + dt_usec: (2.42) over the step, then re-expressed relative to ``new_ref``."""
        Ad, Bd, Qd = self.model(dt_usec)
        if self.steady:
            self.kf.x = Ad @ self.kf.x + Bd @ du
        else:
            self.kf.predict(u=du, B=Bd, F=Ad, Q=Qd)
        moved = self.ref.moved(dt_usec * 1e-6)
        if new_ref is None:
            new_ref = ReferencePoint(moved, self.ref.x_dot + self.ref.x_ddot * dt_usec * 1e-6, self.ref.x_ddot,
                                     self.ref.u)
        else:
            self.kf.x = self.kf.x + difference(moved, new_ref.x)
            self.kf.x_prior = self.kf.x.copy()
        self.ref = new_ref
        self.time_usec += int(dt_usec)

    def measurement_update(self, y: np.ndarray) -> None:
        """Posterior from y = (xi, xi_dot, eta) measured at ``time_usec``."""
        z = np.asarray(y, float) - self.C @ self.ref.x
        prior_yaw = self.kf.x[YAW]
        z[YAW] = prior_yaw + wrap_angle(z[YAW] - prior_yaw)
        if self.steady:
            self.kf.x = self.kf.x + self.kf.K @ (z - self.C @ self.kf.x)
        else:
            self.kf.update(z)
